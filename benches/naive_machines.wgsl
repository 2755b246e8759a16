// The yardstick kernels of benches/naive_machines.rs: the equations of a machine with
// dynamics (MODEL.md sections 1b, 1c, 2, 3) written the naive way: fixed-step RK4 with four
// evaluations of the whole right-hand side per step, the state in a private array indexed by
// layer, no events, no metrics but the transport speed. Contacts are compliant (a rigid lump
// has no naive form), friction Coulomb regularised over V_EPS, a half-wave magnet's flux held
// at zero by a clamp after each step. It measures what this machine's adapter gives such a
// kernel; it is not a model (the engine's physics is shaders/*.wgsl). Two forms of the same
// equations: `integrate_column` keeps the state in registers (vec4s of layers, those beyond K
// masked; a lump is K = 1), `integrate` in an array indexed by layer, which llvmpipe keeps in
// scratch memory: 5-30x slower here, the cost of dynamically indexed private arrays.

struct Run {
    step0: u32,
    steps: u32,
    kind: u32,      // 0 one_mass, 1 two_mass
    drive: u32,     // 0 force, 1 electromagnetic ac, 2 electromagnetic half-wave
}

// Per instance, 8 x vec4:
// a: (omega, sin beta, cos beta, dt)
// b: (g_u, g_w, settle steps, total steps)
// one_mass  c: (m, c_x+, c_x-, n_x)       d: (c_y+, c_y-, n_y, 0)
// two_mass  c: (m1, m2, c, n)             d: (c1, n1, c2, n2)
// e: force (F0, 0, 0, 0); electromagnetic (b, c0, k, delta)
// f: (m_t, layers, c_tray, d_tray)        g: (c_layer, d_layer, f_s, 0)   h: unused
struct Lane {
    a: vec4<f32>, b: vec4<f32>, c: vec4<f32>, d: vec4<f32>,
    e: vec4<f32>, f: vec4<f32>, g: vec4<f32>, h: vec4<f32>,
}

const MAX_LAYERS: u32 = 8u;
// q0..q3 (x, x', y, y' or s1, s1', s2, s2'), phi, u, u', w_1..w_8, w_1'..w_8'.
const N: u32 = 23u;
const W0: u32 = 7u;
const WV0: u32 = 15u;
const V_EPS: f32 = 1e-3;

@group(0) @binding(0) var<uniform> run: Run;
@group(0) @binding(1) var<storage, read> lanes: array<Lane>;
// The state (N floats), then u at the window's start and the speed: 32 floats per instance.
@group(0) @binding(2) var<storage, read_write> states: array<array<f32, 32>>;

fn spring(q: f32, c_pos: f32, c_neg: f32) -> f32 {
    return select(c_neg, c_pos, q >= 0.0) * q;
}

fn rhs(s: array<f32, N>, a: f32, p: Lane) -> array<f32, N> {
    var r: array<f32, N>;
    let sb = p.a.y;
    let cb = p.a.z;
    // The tray's displacement and velocity in the tray frame, and the magnet's gap.
    var x = s[0];
    var xv = s[1];
    var y = s[2];
    var yv = s[3];
    var gap = p.e.w - (x * cb + y * sb);
    if (run.kind == 1u) {
        x = s[0] * cb;
        xv = s[1] * cb;
        y = s[0] * sb;
        yv = s[1] * sb;
        gap = p.e.w - (s[0] - s[2]);
    }
    var force = p.e.x * sin(a);
    if (run.drive != 0u) {
        force = p.e.z * s[4] * s[4];
        let supply = select(cos(0.5 * a), cos(a), run.drive == 2u);
        r[4] = p.e.x * supply - p.e.y * gap * s[4];
    }
    // The column: layer j presses on what is under it (the tray for j = 1).
    let m_t = p.f.x;
    let layers = u32(p.f.y);
    let m_l = m_t / f32(layers);
    var below = y;
    var below_v = yv;
    var n_prev = 0.0;
    var n1 = 0.0;
    for (var j = 0u; j < MAX_LAYERS; j++) {
        if (j >= layers) {
            break;
        }
        let pen = below - s[W0 + j];
        let pen_v = below_v - s[WV0 + j];
        let c = select(p.g.x, p.f.z, j == 0u);
        let d = select(p.g.y, p.f.w, j == 0u);
        var nj = 0.0;
        if (pen > 0.0) {
            nj = max(0.0, c * pen + d * pen_v);
        }
        if (j == 0u) {
            n1 = nj;
        } else {
            // The contact under layer j pushes layer j-1 down.
            r[WV0 + j - 1u] -= nj / m_l;
        }
        r[W0 + j] = s[WV0 + j];
        r[WV0 + j] += nj / m_l + p.b.y;
        below = s[W0 + j];
        below_v = s[WV0 + j];
    }
    let ft = -p.g.z * n1 * clamp((s[6] - xv) / V_EPS, -1.0, 1.0);
    r[5] = s[6];
    r[6] = ft / m_t + p.b.x;
    r[0] = s[1];
    r[2] = s[3];
    if (run.kind == 0u) {
        r[1] = (force * cb - p.c.w * s[1] - spring(s[0], p.c.y, p.c.z) - ft) / p.c.x;
        r[3] = (force * sb - p.d.z * s[3] - spring(s[2], p.d.x, p.d.y) - n1) / p.c.x;
    } else {
        let rs = ft * cb + n1 * sb;
        let spring_main = p.c.z * (s[0] - s[2]) + p.c.w * (s[1] - s[3]);
        r[1] = (force - spring_main - p.d.y * s[1] - p.d.x * s[0] - rs) / p.c.x;
        r[3] = (-force + spring_main - p.d.w * s[3] - p.d.z * s[2]) / p.c.y;
    }
    return r;
}

fn axpy(s: array<f32, N>, h: f32, k: array<f32, N>) -> array<f32, N> {
    var out: array<f32, N>;
    for (var i = 0u; i < N; i++) {
        out[i] = s[i] + h * k[i];
    }
    return out;
}

@compute @workgroup_size(64)
fn integrate(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    if (i >= arrayLength(&lanes)) {
        return;
    }
    let p = lanes[i];
    var st = states[i];
    var s: array<f32, N>;
    for (var k = 0u; k < N; k++) {
        s[k] = st[k];
    }
    let h = p.a.w;
    let da = p.a.x * h;
    let settle = u32(p.b.z);
    let total = u32(p.b.w);
    for (var k = 0u; k < run.steps; k++) {
        let n = run.step0 + k;
        if (n >= total) {
            break;
        }
        if (n == settle) {
            st[30] = s[5];
        }
        let a = da * f32(n);
        let k1 = rhs(s, a, p);
        let k2 = rhs(axpy(s, 0.5 * h, k1), a + 0.5 * da, p);
        let k3 = rhs(axpy(s, 0.5 * h, k2), a + 0.5 * da, p);
        let k4 = rhs(axpy(s, h, k3), a + da, p);
        for (var j = 0u; j < N; j++) {
            s[j] += h / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j]);
        }
        if (run.drive == 2u) {
            s[4] = max(s[4], 0.0);
        }
        if (n + 1u == total) {
            st[31] = (s[5] - st[30]) / (f32(total - settle) * h);
        }
    }
    for (var k = 0u; k < N; k++) {
        st[k] = s[k];
    }
    states[i] = st;
}

// A column of up to 8 layers in registers: positions and velocities of layers 1-4 and 5-8 as
// vec4s, what is under each layer a shifted copy, layers beyond K masked out.
struct Column {
    q: vec4<f32>,
    uu: vec2<f32>,   // u, u'
    phi: f32,
    w_lo: vec4<f32>,
    w_hi: vec4<f32>,
    v_lo: vec4<f32>,
    v_hi: vec4<f32>,
}

fn rhs_column(s: Column, a: f32, p: Lane) -> Column {
    var r: Column;
    let sb = p.a.y;
    let cb = p.a.z;
    var x = s.q.x;
    var xv = s.q.y;
    var y = s.q.z;
    var yv = s.q.w;
    var gap = p.e.w - (x * cb + y * sb);
    if (run.kind == 1u) {
        x = s.q.x * cb;
        xv = s.q.y * cb;
        y = s.q.x * sb;
        yv = s.q.y * sb;
        gap = p.e.w - (s.q.x - s.q.z);
    }
    var force = p.e.x * sin(a);
    if (run.drive != 0u) {
        force = p.e.z * s.phi * s.phi;
        let supply = select(cos(0.5 * a), cos(a), run.drive == 2u);
        r.phi = p.e.x * supply - p.e.y * gap * s.phi;
    }
    let m_t = p.f.x;
    let k = p.f.y;
    let m_l = m_t / k;
    let below_lo = vec4<f32>(y, s.w_lo.xyz);
    let below_hi = vec4<f32>(s.w_lo.w, s.w_hi.xyz);
    let below_v_lo = vec4<f32>(yv, s.v_lo.xyz);
    let below_v_hi = vec4<f32>(s.v_lo.w, s.v_hi.xyz);
    let pen_lo = below_lo - s.w_lo;
    let pen_hi = below_hi - s.w_hi;
    let c_lo = vec4<f32>(p.f.z, p.g.x, p.g.x, p.g.x);
    let d_lo = vec4<f32>(p.f.w, p.g.y, p.g.y, p.g.y);
    let on_lo = (pen_lo > vec4<f32>(0.0)) & (vec4<f32>(0.0, 1.0, 2.0, 3.0) < vec4<f32>(k));
    let on_hi = (pen_hi > vec4<f32>(0.0)) & (vec4<f32>(4.0, 5.0, 6.0, 7.0) < vec4<f32>(k));
    let n_lo = select(vec4<f32>(0.0), max(vec4<f32>(0.0), c_lo * pen_lo + d_lo * (below_v_lo - s.v_lo)), on_lo);
    let n_hi = select(vec4<f32>(0.0), max(vec4<f32>(0.0), p.g.x * pen_hi + p.g.y * (below_v_hi - s.v_hi)), on_hi);
    // Layer j feels N_j from below and -N_{j+1} from above.
    let above_lo = vec4<f32>(n_lo.yzw, n_hi.x);
    let above_hi = vec4<f32>(n_hi.yzw, 0.0);
    r.w_lo = s.v_lo;
    r.w_hi = s.v_hi;
    r.v_lo = (n_lo - above_lo) / m_l + p.b.y;
    r.v_hi = (n_hi - above_hi) / m_l + p.b.y;
    let n1 = n_lo.x;
    let ft = -p.g.z * n1 * clamp((s.uu.y - xv) / V_EPS, -1.0, 1.0);
    r.uu = vec2<f32>(s.uu.y, ft / m_t + p.b.x);
    if (run.kind == 0u) {
        r.q = vec4<f32>(
            s.q.y,
            (force * cb - p.c.w * s.q.y - spring(s.q.x, p.c.y, p.c.z) - ft) / p.c.x,
            s.q.w,
            (force * sb - p.d.z * s.q.w - spring(s.q.z, p.d.x, p.d.y) - n1) / p.c.x,
        );
    } else {
        let rs = ft * cb + n1 * sb;
        let spring_main = p.c.z * (s.q.x - s.q.z) + p.c.w * (s.q.y - s.q.w);
        r.q = vec4<f32>(
            s.q.y,
            (force - spring_main - p.d.y * s.q.y - p.d.x * s.q.x - rs) / p.c.x,
            s.q.w,
            (-force + spring_main - p.d.w * s.q.w - p.d.z * s.q.z) / p.c.y,
        );
    }
    return r;
}

fn column_axpy(s: Column, h: f32, k: Column) -> Column {
    return Column(
        s.q + h * k.q, s.uu + h * k.uu, s.phi + h * k.phi,
        s.w_lo + h * k.w_lo, s.w_hi + h * k.w_hi, s.v_lo + h * k.v_lo, s.v_hi + h * k.v_hi,
    );
}

fn rk4_sum(k1: Column, k2: Column, k3: Column, k4: Column) -> Column {
    return column_axpy(column_axpy(column_axpy(k1, 2.0, k2), 2.0, k3), 1.0, k4);
}

@compute @workgroup_size(64)
fn integrate_column(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    if (i >= arrayLength(&lanes)) {
        return;
    }
    let p = lanes[i];
    var st = states[i];
    var s = Column(
        vec4<f32>(st[0], st[1], st[2], st[3]), vec2<f32>(st[5], st[6]), st[4],
        vec4<f32>(st[7], st[8], st[9], st[10]), vec4<f32>(st[11], st[12], st[13], st[14]),
        vec4<f32>(st[15], st[16], st[17], st[18]), vec4<f32>(st[19], st[20], st[21], st[22]),
    );
    let h = p.a.w;
    let da = p.a.x * h;
    let settle = u32(p.b.z);
    let total = u32(p.b.w);
    for (var k = 0u; k < run.steps; k++) {
        let n = run.step0 + k;
        if (n >= total) {
            break;
        }
        if (n == settle) {
            st[30] = s.uu.x;
        }
        let a = da * f32(n);
        let k1 = rhs_column(s, a, p);
        let k2 = rhs_column(column_axpy(s, 0.5 * h, k1), a + 0.5 * da, p);
        let k3 = rhs_column(column_axpy(s, 0.5 * h, k2), a + 0.5 * da, p);
        let k4 = rhs_column(column_axpy(s, h, k3), a + da, p);
        s = column_axpy(s, h / 6.0, rk4_sum(k1, k2, k3, k4));
        if (run.drive == 2u) {
            s.phi = max(s.phi, 0.0);
        }
        if (n + 1u == total) {
            st[31] = (s.uu.x - st[30]) / (f32(total - settle) * h);
        }
    }
    st[0] = s.q.x;
    st[1] = s.q.y;
    st[2] = s.q.z;
    st[3] = s.q.w;
    st[4] = s.phi;
    st[5] = s.uu.x;
    st[6] = s.uu.y;
    for (var j = 0u; j < 4u; j++) {
        st[7u + j] = s.w_lo[j];
        st[11u + j] = s.w_hi[j];
        st[15u + j] = s.v_lo[j];
        st[19u + j] = s.v_hi[j];
    }
    states[i] = st;
}
