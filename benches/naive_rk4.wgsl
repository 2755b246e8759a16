// The yardstick kernel of benches/naive_kernel.rs: the bench sweep's equations written the
// naive way (issue 3's "naive WGSL kernel"): a lump on a horizontal kinematic tray, compliant
// contact, Coulomb friction regularised over V_EPS, fixed-step RK4 with four force evaluations
// per step, no events, no metrics but the transport speed. It measures what this machine's
// adapter gives such a kernel, so that the engine's figure can be read against it here; it is
// not a model (the engine's physics is shaders/*.wgsl).

struct Run {
    // First step of this submission, steps in it, the step that starts the measured window,
    // and the total.
    step0: u32,
    steps: u32,
    settle: u32,
    total: u32,
    dt: f32,
    t_meas: f32,
    _pad0: f32,
    _pad1: f32,
}

// Gap r = w - y (r < 0: pressed), its rate, the position along the tray relative to it, its
// rate; then the relative position where the measured window began.
struct Lump {
    r: f32,
    rv: f32,
    u: f32,
    uv: f32,
    u0: f32,
    speed: f32,
    _pad0: f32,
    _pad1: f32,
}

@group(0) @binding(0) var<uniform> run: Run;
// (omega, A cos(beta), A sin(beta), f_s) per instance.
@group(0) @binding(1) var<storage, read> drive: array<vec4<f32>>;
@group(0) @binding(2) var<storage, read_write> lumps: array<Lump>;

const G: f32 = 9.81;
const M: f32 = 1.0;
// (2 pi 1000)^2 N/m and 2 zeta sqrt(c m), zeta = 0.2155.
const C: f32 = 39478417.6;
const D: f32 = 2708.0;
const V_EPS: f32 = 1e-3;

// (r'', u'') at phase angle a (= omega t) for state s = (r, r', u, u').
fn rhs(s: vec4<f32>, a: f32, p: vec4<f32>) -> vec4<f32> {
    let w2 = p.x * p.x;
    let sn = sin(a);
    // Tray acceleration: x'' = -A_x w^2 sin, y'' = -A_y w^2 sin.
    let ax = -p.y * w2 * sn;
    let ay = -p.z * w2 * sn;
    var n = 0.0;
    if (s.x < 0.0) {
        n = max(0.0, -C * s.x - D * s.y);
    }
    let ft = -p.w * n * clamp(s.w / V_EPS, -1.0, 1.0);
    return vec4<f32>(s.y, n / M - G - ay, s.w, ft / M - ax);
}

@compute @workgroup_size(64)
fn integrate(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    if (i >= arrayLength(&lumps)) {
        return;
    }
    let p = drive[i];
    var l = lumps[i];
    var s = vec4<f32>(l.r, l.rv, l.u, l.uv);
    let h = run.dt;
    // The phase per step, and the step's own phase from its index (never accumulated).
    let da = p.x * h;
    for (var k = 0u; k < run.steps; k++) {
        let n = run.step0 + k;
        if (n == run.settle) {
            l.u0 = s.z;
        }
        let a = da * f32(n);
        let k1 = rhs(s, a, p);
        let k2 = rhs(s + 0.5 * h * k1, a + 0.5 * da, p);
        let k3 = rhs(s + 0.5 * h * k2, a + 0.5 * da, p);
        let k4 = rhs(s + h * k3, a + da, p);
        s += h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
    }
    if (run.step0 + run.steps == run.total) {
        l.speed = (s.z - l.u0) / run.t_meas;
    }
    l.r = s.x;
    l.rv = s.y;
    l.u = s.z;
    l.uv = s.w;
    lumps[i] = l;
}
