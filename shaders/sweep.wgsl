// The f32 integrator of MODEL.md: one invocation integrates one instance of a sweep.
//
// Written from MODEL.md (sections 1-5), independently of the f64 reference in src/cpu.
// A generated header (src/gpu/shaders.rs, `Variant::header`) precedes this text: the option
// set (MACHINE, DRIVE, CONTACT, KMAX, DRAG, IMPULSE, BILINEAR, EM, CF), the packed offsets of
// the private state (I_*, Q_*, NS) and the index tables of src/gpu/layout.rs (A_*, F_*, S_*).
//
// Host-shared structs (layout checked by tests/gpu.rs against src/gpu/layout.rs):
//   `Params`   <-> `GpuParams`,   `State` <-> `GpuState`,   `Dispatch` <-> `GpuDispatch`.
//
// Control: each iteration of the hot loop integrates one trial in straight-line code (see
// `hot`); rare work (marks, cycle ends, rigid impacts) runs in a phase of its own (`rare_phase`).
// Over a kinematic tray a lump's piece may span several grid points where nothing can happen:
// in closed-form flight before it can land (`flight_skip`), and pressed on the tray on the
// periodic response of its contact (`pressed_skip`); the steps still count.
//
// f32 hazards handled here:
// - time is never accumulated: the clock is (cycle index, time into the cycle); grid points
//   are (offset + i) dt from the cycle start, the offset advanced per cycle in two floats;
// - phases are reduced to [-1/2, 1/2] cycle before sin/cos;
// - u is kept relative to the cycle start and the cycles are summed in two floats;
// - layer positions and velocities are integrated relative to the tray (w_j - y, w_j' - y');
// - a lump without drag flies in closed form from its lift-off state;
// - every event (touchdown, lift-off, clamp/open, stick/slip, gap, diode, bilinear kink) is
//   located inside the step, so no step integrates across a kink.

/// Mirror of src/gpu/layout.rs `GpuParams`.
struct Params {
    dt: f32,
    freq: f32,
    period: f32,
    cyc_int: u32,
    cyc_frac_hi: f32,
    cyc_frac_lo: f32,
    layers: u32,
    period_max: u32,
    settle_k: u32,
    settle_tau: f32,
    end_k: u32,
    end_tau: f32,
    imp_k: u32,
    imp_tau: f32,
    imp_j: f32,
    has_imp: u32,
    sb: f32,
    cb: f32,
    g_u: f32,
    g_w: f32,
    mach0: vec4<f32>,
    mach1: vec4<f32>,
    drv: vec4<f32>,
    m_t: f32,
    m_l: f32,
    c_tray: f32,
    d_tray: f32,
    c_layer: f32,
    d_layer: f32,
    e: f32,
    f_k: f32,
    f_s: f32,
    kappa_l: f32,
    w00: f32,
    w01: f32,
    w11: f32,
    chatter_t: f32,
    _pad0: u32,
    _pad1: u32,
    fly: vec4<f32>,
    qs: vec4<f32>,
    qs_n: vec4<f32>,
    tr: vec4<f32>,
}

/// Mirror of src/gpu/layout.rs `GpuState`.
struct State {
    y: array<f32, 48>,
    phase: array<u32, 16>,
    acc: array<f32, 56>,
    cyc: u32,
    i_next: u32,
    tau: f32,
    a_hi: f32,
    a_lo: f32,
    flags: u32,
    status: u32,
    fric: u32,
    sigma: f32,
    kink_x: f32,
    kink_y: f32,
    u_hi: f32,
    u_lo: f32,
    fl_k: u32,
    fl_tau: f32,
    fl_w0: f32,
    fl_vw0: f32,
    fl_u0: f32,
    fl_vu0: f32,
    impacts: u32,
    n_cycles: u32,
    n_points: u32,
    comp: array<f32, 48>,
    events_here: u32,
    pieces: u32,
    k1: array<f32, 48>,
    g0: array<f32, 40>,
}

/// Mirror of src/gpu/layout.rs `GpuDispatch`.
struct Dispatch {
    n: u32,
    budget: u32,
    ring_stride: u32,
    ring_lags: u32,
    work_limit: u32,
    hot_iters: u32,
    opaque_zero: u32,
    skip: u32,
    cut_after: u32,
    _pad0: u32,
    _pad1: u32,
    _pad2: u32,
}

@group(0) @binding(0) var<uniform> disp: Dispatch;
@group(0) @binding(1) var<storage, read> params: array<Params>;
@group(0) @binding(2) var<storage, read_write> states: array<State>;
@group(0) @binding(3) var<storage, read_write> ring: array<f32>;
/// What the host reads after each submission instead of every state: [0] instances not done,
/// [1] and [2] grid steps taken (low word, carries), [3] 1 + the index of an instance the loop
/// limiter cut (0: none). Zeroed by the host before each submission.
@group(0) @binding(4) var<storage, read_write> progress: array<atomic<u32>, 4>;

const PI: f32 = 3.14159265358979;
const TWO_PI: f32 = 6.28318530717959;
/// Grid points, marks and cycle ends closer than this (in steps) are one point.
const MERGE: f32 = 1e-4;
/// Rounding noise of an event function, in f32 ulps of the values it is computed from.
const EV_ULPS: f32 = 4.8e-7;
/// Friction states.
const FREE: u32 = 0u;
const STICK: u32 = 1u;
const SLIDE: u32 = 2u;
/// Compliant contact phases.
const OPEN: u32 = 0u;
const PRESSING: u32 = 1u;
const CLAMPED: u32 = 2u;
/// Event slots after the per-layer ones.
const EV_FR: u32 = 2u * KARR;
const EV_GAP: u32 = EV_FR + 1u;
const EV_FLUX: u32 = EV_FR + 2u;
const EV_KX: u32 = EV_FR + 3u;
const EV_KY: u32 = EV_FR + 4u;


// The integrator is a small program run by a loop: each iteration of its hot loop integrates
// one trial (a piece of the grid, a fraction of one while an event is located, or length 0 to
// evaluate s0 after a change of mode); rare work waits for a phase of its own. On a SIMD
// adapter that runs both sides of every branch (llvmpipe) the loop body then holds one copy of
// the stages, and every lane advances at its own pace.
// What an evaluation at s0 has to decide once it has the forces of the tentative mode.
const PD_NONE: u32 = 0u;
/// Friction tentatively STICK: kept if the needed friction is within f_k N.
const PD_STICK: u32 = 1u;
/// Rigid contact just made: the Painleve and N < 0 checks.
const PD_SETTLE: u32 = 2u;
/// Rigid impact: would the chatter run out within the threshold (persistent contact tried)?
const PD_CHATTER: u32 = 3u;
/// The first evaluation of a run: settle the material placed on the tray.
const PD_INIT: u32 = 4u;

var<private> P: Params;
var<private> idx: u32;

// Integrated state: s0 at the current time, s1 a trial end, st the argument of rhs, dv its
// result, k1 the rhs at s0, kacc the RK4 stage sum, saved s0 before a rigid impact.
var<private> s0: array<f32, NSARR>;
var<private> s1: array<f32, NSARR>;
var<private> st: array<f32, NSARR>;
var<private> dv: array<f32, NSARR>;
var<private> k1: array<f32, NSARR>;
var<private> kacc: array<f32, NSARR>;
var<private> saved: array<f32, NSARR>;
// The RK4 increment of the last trial, and the compensation of s0 (Kahan): accepted steps add
// the increment with its rounding carried over, so f32 rounding does not accumulate over the
// tens of thousands of steps of a run (it would act as noise on sensitive trajectories).
var<private> inc: array<f32, NSARR>;
var<private> cmp: array<f32, NSARR>;
var<private> saved_imp: vec3<f32>;
// Event functions at s0 and at the argument of the last rhs.
var<private> g0: array<f32, NEV>;
var<private> gev: array<f32, NEV>;
// The rounding noise of each event function at the argument of the last rhs: a function within
// it of zero is on its boundary, neither side.
var<private> gno: array<f32, NEV>;

// Mode.
var<private> fric: u32;
var<private> sigma: f32;
var<private> phase: array<u32, KARR>;
var<private> flags: u32;
var<private> status: u32;
var<private> kink_x: f32;
var<private> kink_y: f32;

// Clock: cycle, index of the next grid point, time into the cycle, grid offset (steps).
var<private> cyc: u32;
var<private> i_next: u32;
var<private> tau: f32;
var<private> a_hi: f32;
var<private> a_lo: f32;

// Material bookkeeping.
var<private> u_hi: f32;
var<private> u_lo: f32;
var<private> fl_k: u32;
var<private> fl_tau: f32;
var<private> fl_w0: f32;
var<private> fl_vw0: f32;
var<private> fl_u0: f32;
var<private> fl_vu0: f32;
var<private> impacts: u32;
var<private> n_cycles: u32;
var<private> n_points: u32;
var<private> acc: array<f32, ACC_SLOTS>;
var<private> last_stuck: bool;
var<private> td_vn: f32;

// The micro-program (never live across submissions: a lane stops only where it is ready to
// plan its next piece).
var<private> pend: u32;
var<private> settle_next: bool;
var<private> need_eval: bool;
var<private> cf_patch: bool;
var<private> trial_pl: bool;
var<private> trial_req: f32;
// The piece being integrated: its end (grid point, mark or cycle end) and what that end is.
var<private> t_piece: f32;
var<private> h_piece: f32;
var<private> pc_grid: bool;
var<private> pc_mark: bool;
var<private> pc_end: bool;
/// Grid steps the piece spans (more than 1 only for a piece that skips grid points).
var<private> pc_n: u32;
/// The piece skips grid points of a lump pressed on a kinematic tray.
var<private> pc_qs: bool;
// The trial in progress: its length and end time.
var<private> h_trial: f32;
var<private> t_end: f32;
// Event location (Illinois) on the fraction of the piece: bracket [la, lb], the event lbi.
var<private> loc: bool;
var<private> loc_final: bool;
var<private> la: f32;
var<private> lga: f32;
var<private> lb: f32;
var<private> lgb: f32;
var<private> lc: f32;
var<private> lside: i32;
var<private> lbi: u32;
var<private> lit: u32;
// Requests within one iteration.
var<private> do_marks: bool;
var<private> at_start: bool;
var<private> imp_td: bool;
var<private> events_here: u32;
var<private> pieces: u32;
var<private> steps: u32;
var<private> work: u32;

// Forces and tray kinematics of the last rhs call.
var<private> ax_x: f32;
var<private> ax_y: f32;
var<private> ax_vx: f32;
var<private> ax_vy: f32;
var<private> ax_ay: f32;
var<private> ax_gap: f32;
var<private> ax_u: f32;
var<private> ax_star: f32;
var<private> ax_vr: f32;
var<private> ax_n: array<f32, KARR>;
var<private> ax_pl: bool;

/// The sum s an f32 addition gives, and what it lost. `s` passes through `opaque` so that the
/// compiler cannot simplify (s - a) - b to 0 (llvmpipe's NIR does, WGSL has no exact math).
fn two_sum(a: f32, b: f32) -> vec2<f32> {
    let s = opaque(a + b);
    let bb = s - a;
    return vec2<f32>(s, (a - (s - bb)) + (b - bb));
}

/// x, as the compiler must assume it may have changed (an xor with a runtime zero).
fn opaque(x: f32) -> f32 {
    return bitcast<f32>(bitcast<u32>(x) ^ disp.opaque_zero);
}

/// (hi, lo) + x, renormalised.
fn df_add(hi: f32, lo: f32, x: f32) -> vec2<f32> {
    let s = two_sum(hi, x);
    return two_sum(s.x, s.y + lo);
}

/// The drive angle 2 pi f t for the phase ph = f t, reduced to [-pi, pi] before sin/cos.
fn drive_angle(ph: f32) -> f32 {
    return TWO_PI * (ph - round(ph));
}

fn nonfinite(x: f32) -> bool {
    return (bitcast<u32>(x) & 0x7f800000u) == 0x7f800000u;
}

fn sgn(x: f32) -> f32 {
    return select(-1.0, 1.0, x > 0.0);
}

fn contact_c(j: u32) -> f32 {
    return select(P.c_layer, P.c_tray, j == 0u);
}

fn contact_d(j: u32) -> f32 {
    return select(P.d_layer, P.d_tray, j == 0u);
}

/// Penetration p_j and its rate from the relative coordinates in st.
fn pen(j: u32) -> vec2<f32> {
    if (j == 0u) {
        return vec2<f32>(-st[I_R], -st[I_RV]);
    }
    return vec2<f32>(st[I_R + j - 1u] - st[I_R + j], st[I_RV + j - 1u] - st[I_RV + j]);
}

fn rigid_contact() -> bool {
    return (flags & F_RIGID_CONTACT) != 0u;
}

fn flux_blocked() -> bool {
    return (flags & F_FLUX_BLOCKED) != 0u;
}

fn started() -> bool {
    return (flags & F_STARTED) != 0u;
}

/// Right-hand side at time `t` into the cycle for the state in st: writes dv and the aux.
fn rhs(t: f32) {
    ax_pl = false;
    let ph = P.freq * t;
    let ang = drive_angle(ph);
    let sn = sin(ang);
    let cs = cos(ang);
    let om = TWO_PI * P.freq;
    var force = 0.0;
    var uu = 0.0;
    var gap = 0.0;
    if (DRIVE == 1u) {
        force = P.drv.x * sn;
    }
    var x = 0.0;
    var vx = 0.0;
    var y = 0.0;
    var vy = 0.0;
    var a0x = 0.0;
    var a0y = 0.0;
    var a2 = 0.0;
    if (MACHINE == 0u) {
        let sy = sn * P.mach0.w + cs * P.mach0.z;
        let cy = cs * P.mach0.w - sn * P.mach0.z;
        x = P.mach0.x * sn;
        vx = P.mach0.x * om * cs;
        a0x = -P.mach0.x * om * om * sn;
        y = P.mach0.y * sy;
        vy = P.mach0.y * om * cy;
        a0y = -P.mach0.y * om * om * sy;
        if (CF && cf_patch) {
            // The end of a closed-form flight over the kinematic tray: the lump's state at t
            // from its lift-off state, relative to the tray computed just above.
            let f = flight_at(t);
            st[I_R] = f.x - y;
            st[I_RV] = f.y - vy;
            st[I_U] = f.z;
            st[I_VU] = f.w;
        }
    } else {
        let q0 = st[I_M];
        let q1 = st[I_M + 1u];
        let q2 = st[I_M + 2u];
        let q3 = st[I_M + 3u];
        if (EM) {
            let stroke = select(q0 * P.cb + q2 * P.sb, q0 - q2, MACHINE == 2u);
            gap = P.drv.w - stroke;
            let phi = st[I_PHI];
            if (DRIVE == 2u) {
                // ac: U0 cos(omega t / 2) = (-1)^k cos(pi * phase) in cycle k.
                let hc = cos(PI * ph);
                uu = select(hc, -hc, (cyc & 1u) == 1u);
            } else {
                uu = cs;
            }
            force = P.drv.z * phi * phi;
            if (flux_blocked()) {
                dv[I_PHI] = 0.0;
            } else {
                dv[I_PHI] = P.drv.x * uu - P.drv.y * gap * phi;
            }
        }
        if (MACHINE == 1u) {
            x = q0;
            vx = q1;
            y = q2;
            vy = q3;
            let kx = select(P.mach0.z, P.mach0.y, q0 >= 0.0) * q0;
            let ky = select(P.mach1.y, P.mach1.x, q2 >= 0.0) * q2;
            a0x = (force * P.cb - P.mach0.w * q1 - kx) / P.mach0.x;
            a0y = (force * P.sb - P.mach1.z * q3 - ky) / P.mach0.x;
        } else {
            let spring = P.mach0.w * (q1 - q3) + P.mach0.z * (q0 - q2);
            let p1 = force - spring - P.mach1.y * q1 - P.mach1.x * q0;
            a2 = (-force + spring - P.mach1.w * q3 - P.mach1.z * q2) / P.mach0.y;
            let a1 = p1 / P.mach0.x;
            x = q0 * P.cb;
            y = q0 * P.sb;
            vx = q1 * P.cb;
            vy = q1 * P.sb;
            a0x = a1 * P.cb;
            a0y = a1 * P.sb;
        }
    }

    var ft = 0.0;
    var n1 = 0.0;
    var wacc: array<f32, KARR>;
    if (KMAX > 0u) {
        let k = P.layers;
        // Constrained coordinates are taken from their constraint, so a snapped and an
        // unsnapped state give the same derivatives (and a resumed run the same steps).
        var vu = st[I_VU];
        if (fric == STICK) {
            vu = vx;
        }
        if (CONTACT == 2u && rigid_contact()) {
            st[I_R] = 0.0;
            st[I_RV] = 0.0;
        }
        dv[I_U] = vu;
        var du = 0.0;
        var dw: array<f32, KARR>;
        if (DRAG) {
            var pdrag = 0.0;
            for (var j = 0u; j < KMAX; j++) {
                if (j >= k) {
                    // continue, not break: a constant trip count lets the compiler unroll.
                    continue;
                }
                let vwj = st[I_RV + j] + vy;
                let sp = sqrt(vu * vu + vwj * vwj);
                du -= P.kappa_l * sp * vu;
                dw[j] = -P.kappa_l * sp * vwj;
                pdrag += P.kappa_l * sp * sp * sp;
            }
            dv[Q_DRAG] = pdrag;
        }
        let gut = P.m_t * P.g_u + du;
        let b0 = gut / P.m_t - a0x;
        if (CONTACT == 2u) {
            let gwt = P.m_t * P.g_w + dw[0];
            let b1 = gwt / P.m_t - a0y;
            ax_star = 0.0;
            if (rigid_contact()) {
                let det = P.w00 * P.w11 - P.w01 * P.w01;
                let fst = (-P.w11 * b0 + P.w01 * b1) / det;
                let nst = (P.w01 * b0 - P.w00 * b1) / det;
                ax_star = fst;
                if (fric == SLIDE) {
                    let den = P.w11 - P.f_s * sigma * P.w01;
                    if (den <= 0.0) {
                        ax_pl = true;
                    } else {
                        n1 = -b1 / den;
                        ft = -P.f_s * sigma * n1;
                    }
                } else {
                    ft = fst;
                    n1 = nst;
                }
            }
            ax_n[0] = n1;
            wacc[0] = (n1 + gwt) / P.m_t;
        } else {
            var pc = 0.0;
            for (var j = 0u; j < KMAX; j++) {
                if (j >= k) {
                    // continue, not break: a constant trip count lets the compiler unroll.
                    continue;
                }
                let c = contact_c(j);
                let d = contact_d(j);
                let p = pen(j);
                var nj = 0.0;
                if (phase[j] == PRESSING) {
                    nj = c * p.x + d * p.y;
                    pc += d * p.y * p.y;
                } else if (phase[j] == CLAMPED) {
                    pc -= c * p.x * p.y;
                }
                ax_n[j] = nj;
            }
            dv[Q_CONTACT] = pc;
            n1 = ax_n[0];
            ax_star = -(b0 + P.w01 * n1) / P.w00;
            if (fric == STICK) {
                ft = ax_star;
            } else if (fric == SLIDE) {
                ft = -P.f_s * sigma * n1;
            }
            for (var j = 0u; j < KMAX; j++) {
                if (j >= k) {
                    // continue, not break: a constant trip count lets the compiler unroll.
                    continue;
                }
                var above = 0.0;
                if (j + 1u < k) {
                    above = ax_n[j + 1u];
                }
                wacc[j] = (ax_n[j] - above + P.m_l * P.g_w + dw[j]) / P.m_l;
            }
        }
        dv[I_VU] = (ft + gut) / P.m_t;
        ax_vr = vu - vx;
        if (fric == SLIDE) {
            dv[Q_FRICTION] = -ft * ax_vr;
        } else {
            dv[Q_FRICTION] = 0.0;
        }
    }

    // The machine, loaded by minus the contact force.
    var ay = a0y;
    if (MACHINE == 0u) {
        dv[Q_DRIVE] = ft * vx + n1 * vy;
    } else if (MACHINE == 1u) {
        let m = P.mach0.x;
        let axx = a0x - ft / m;
        ay = a0y - n1 / m;
        dv[I_M] = vx;
        dv[I_M + 1u] = axx;
        dv[I_M + 2u] = vy;
        dv[I_M + 3u] = ay;
        dv[Q_DRIVE] = force * (vx * P.cb + vy * P.sb);
        dv[Q_DAMPING] = P.mach0.w * vx * vx + P.mach1.z * vy * vy;
    } else {
        let a1 = (a0x * P.cb + a0y * P.sb) - (ft * P.cb + n1 * P.sb) / P.mach0.x;
        ay = a1 * P.sb;
        let v1 = st[I_M + 1u];
        let v2 = st[I_M + 3u];
        dv[I_M] = v1;
        dv[I_M + 1u] = a1;
        dv[I_M + 2u] = v2;
        dv[I_M + 3u] = a2;
        dv[Q_DRIVE] = force * (v1 - v2);
        dv[Q_DAMPING] = P.mach0.w * (v1 - v2) * (v1 - v2) + P.mach1.y * v1 * v1 + P.mach1.w * v2 * v2;
    }
    dv[Q_DRIVE_ABS] = abs(dv[Q_DRIVE]);
    if (KMAX > 0u) {
        for (var j = 0u; j < KMAX; j++) {
            if (j >= P.layers) {
                // continue, not break: a constant trip count lets the compiler unroll.
                continue;
            }
            dv[I_R + j] = st[I_RV + j];
            dv[I_RV + j] = wacc[j] - ay;
        }
    }
    if (EM) {
        let phi = st[I_PHI];
        if (flux_blocked()) {
            dv[Q_ELECTRICAL] = 0.0;
        } else {
            dv[Q_ELECTRICAL] = P.drv.x * uu * 2.0 * P.drv.z * gap * phi;
        }
        dv[Q_COPPER] = 2.0 * P.drv.y * P.drv.z * gap * gap * phi * phi;
    }
    ax_x = x;
    ax_y = y;
    ax_vx = vx;
    ax_vy = vy;
    ax_ay = ay;
    ax_gap = gap;
    ax_u = uu;
}

/// Event functions of the mode for the state in st (after rhs on it) into gev; an event
/// fires when its value goes from > 0 to <= 0. Unused slots stay at 1.

fn events() {
    for (var i = 0u; i < NEV; i++) {
        gev[i] = 1.0;
        gno[i] = 0.0;
    }
    if (KMAX > 0u) {
        if (CONTACT == 2u) {
            gev[0] = select(st[I_R], ax_n[0], rigid_contact());
        } else {
            for (var j = 0u; j < KMAX; j++) {
                if (j >= P.layers) {
                    // continue, not break: a constant trip count lets the compiler unroll.
                    continue;
                }
                let p = pen(j);
                let f = contact_c(j) * p.x + contact_d(j) * p.y;
                // Rounding scale of the penetration and of the force: a few f32 ulps of the
                // coordinates it is the difference of (layer 0 against the tray, whose
                // absolute position enters after a closed-form flight).
                var ps = abs(st[I_R + j]);
                var vs = abs(st[I_RV + j]);
                if (j == 0u) {
                    ps += abs(ax_y);
                    vs += abs(ax_vy);
                } else {
                    ps += abs(st[I_R + j - 1u]);
                    vs += abs(st[I_RV + j - 1u]);
                }
                let np = EV_ULPS * ps;
                let nf = EV_ULPS * (contact_c(j) * ps + contact_d(j) * vs);
                if (phase[j] == OPEN) {
                    gev[2u * j] = -p.x;
                    gno[2u * j] = np;
                } else if (phase[j] == PRESSING) {
                    gev[2u * j] = f;
                    gno[2u * j] = nf;
                } else {
                    gev[2u * j] = p.x;
                    gev[2u * j + 1u] = -f;
                    gno[2u * j] = np;
                    gno[2u * j + 1u] = nf;
                }
            }
        }
        if (fric == STICK) {
            gev[EV_FR] = P.f_k * ax_n[0] - abs(ax_star);
            gno[EV_FR] = EV_ULPS * (P.f_k * abs(ax_n[0]) + abs(ax_star));
        } else if (fric == SLIDE) {
            gev[EV_FR] = sigma * ax_vr;
            gno[EV_FR] = EV_ULPS * (abs(ax_vr + ax_vx) + abs(ax_vx));
        }
    }
    if (EM) {
        gev[EV_GAP] = ax_gap;
        if (DRIVE == 3u) {
            gev[EV_FLUX] = select(st[I_PHI], -ax_u, flux_blocked());
        }
    }
    if (BILINEAR) {
        gev[EV_KX] = kink_x * st[I_M];
        gev[EV_KY] = kink_y * st[I_M + 2u];
    }
}


fn ballistic() -> bool {
    if (CONTACT == 2u) {
        return !rigid_contact();
    }
    return phase[0] == OPEN;
}

/// Remember the lift-off state of a lump (s0 and the aux at s0) for closed-form flight.
fn record_flight() {
    fl_k = cyc;
    fl_tau = tau;
    fl_w0 = s0[I_R] + ax_y;
    fl_vw0 = s0[I_RV] + ax_vy;
    fl_u0 = s0[I_U];
    fl_vu0 = s0[I_VU];
    flags |= F_FLIGHT;
}

/// After any change of mode: start or end the closed-form flight (aux must be at s0).
fn sync_flight() {
    if (!CF) {
        return;
    }
    let b = ballistic();
    if (b && (flags & F_FLIGHT) == 0u) {
        record_flight();
    }
    if (!b) {
        flags &= ~F_FLIGHT;
    }
}

/// Advance from (tau, s0) over h into s1; returns true on a Painleve case.

fn halt(bits: u32) {
    status |= bits | S_DONE;
}

/// Time fractions and samples of the piece that ends at s0 (aux at s0, mode of the piece).
fn segment(h: f32) {
    impact_scale_sample();
    if (!started()) {
        return;
    }
    if (KMAX > 0u) {
        var loaded = phase[0] == PRESSING;
        if (CONTACT == 2u) {
            loaded = rigid_contact();
        }
        if (!loaded || fric == FREE) {
            acc[A_FL_C] += h;
        } else if (fric == SLIDE) {
            acc[A_SL_C] += h;
        } else {
            acc[A_ST_C] += h;
        }
    }
    take_sample();
}

fn along() -> f32 {
    if (MACHINE == 2u) {
        return s0[I_M];
    }
    return ax_x * P.cb + ax_y * P.sb;
}

fn take_sample() {
    acc[A_X_LO] = min(acc[A_X_LO], ax_x);
    acc[A_X_HI] = max(acc[A_X_HI], ax_x);
    acc[A_Y_LO] = min(acc[A_Y_LO], ax_y);
    acc[A_Y_HI] = max(acc[A_Y_HI], ax_y);
    if (MACHINE == 2u) {
        let s = s0[I_M] - s0[I_M + 2u];
        acc[A_S_LO] = min(acc[A_S_LO], s);
        acc[A_S_HI] = max(acc[A_S_HI], s);
    }
    if ((flags & F_IN_CYCLE) != 0u) {
        acc[A_CX_LO] = min(acc[A_CX_LO], ax_x);
        acc[A_CX_HI] = max(acc[A_CX_HI], ax_x);
        acc[A_CY_LO] = min(acc[A_CY_LO], ax_y);
        acc[A_CY_HI] = max(acc[A_CY_HI], ax_y);
        let d = along();
        acc[A_CD_LO] = min(acc[A_CD_LO], d);
        acc[A_CD_HI] = max(acc[A_CD_HI], d);
    }
    acc[A_MAX_NEG_AY] = max(acc[A_MAX_NEG_AY], -ax_ay);
    if (EM) {
        acc[A_PHI_MAX] = max(acc[A_PHI_MAX], abs(s0[I_PHI]));
    }
    if (KMAX > 0u) {
        acc[A_MAX_LIFT] = max(acc[A_MAX_LIFT], s0[I_R]);
        acc[A_PEAK_N] = max(acc[A_PEAK_N], ax_n[0]);
    }
}

/// Mechanical energy at s0 (aux at s0): machine, material, contact springs, normal gravity.
fn energy() -> f32 {
    var e = 0.0;
    if (MACHINE == 1u) {
        let q0 = s0[I_M];
        let q2 = s0[I_M + 2u];
        let kx = select(P.mach0.z, P.mach0.y, q0 >= 0.0);
        let ky = select(P.mach1.y, P.mach1.x, q2 >= 0.0);
        e = 0.5 * P.mach0.x * (s0[I_M + 1u] * s0[I_M + 1u] + s0[I_M + 3u] * s0[I_M + 3u])
            + 0.5 * kx * q0 * q0 + 0.5 * ky * q2 * q2;
    } else if (MACHINE == 2u) {
        let s1_ = s0[I_M];
        let v1 = s0[I_M + 1u];
        let s2 = s0[I_M + 2u];
        let v2 = s0[I_M + 3u];
        e = 0.5 * (P.mach0.x * v1 * v1 + P.mach0.y * v2 * v2 + P.mach0.z * (s1_ - s2) * (s1_ - s2)
            + P.mach1.x * s1_ * s1_ + P.mach1.z * s2 * s2);
    }
    if (KMAX > 0u) {
        e += 0.5 * P.m_t * s0[I_VU] * s0[I_VU];
        for (var i = 0u; i < NS; i++) {
            st[i] = s0[i];
        }
        for (var j = 0u; j < KMAX; j++) {
            if (j >= P.layers) {
                // continue, not break: a constant trip count lets the compiler unroll.
                continue;
            }
            let vw = s0[I_RV + j] + ax_vy;
            let w = s0[I_R + j] + ax_y;
            e += 0.5 * P.m_l * vw * vw - P.m_l * P.g_w * w;
            if (CONTACT == 1u) {
                let p = pen(j);
                if (p.x > 0.0) {
                    e += 0.5 * contact_c(j) * p.x * p.x;
                }
            }
        }
    }
    return e;
}

fn magnetic_energy() -> f32 {
    if (EM) {
        return P.drv.z * ax_gap * s0[I_PHI] * s0[I_PHI];
    }
    return 0.0;
}

fn window_start() {
    flags |= F_STARTED | F_SETTLE_DONE;
    var u = 0.0;
    if (KMAX > 0u) {
        u = s0[I_U];
    }
    let u0 = df_add(u_hi, u_lo, u);
    acc[A_U0_HI] = u0.x;
    acc[A_U0_LO] = u0.y;
    acc[A_E_START] = energy();
    acc[A_WM_START] = magnetic_energy();
    // Discard what the quadratures and time fractions gathered before the window.
    for (var q = 0u; q < NQ; q++) {
        acc[A_QW + q] = 0.0;
    }
    zero_cycle_quads();
    acc[A_FL_C] = 0.0;
    acc[A_SL_C] = 0.0;
    acc[A_ST_C] = 0.0;
    take_sample();
}

fn zero_cycle_quads() {
    s0[Q_DRIVE] = 0.0;
    cmp[Q_DRIVE] = 0.0;
    s0[Q_DRIVE_ABS] = 0.0;
    cmp[Q_DRIVE_ABS] = 0.0;
    if (HAS_Q_DAMPING) {
        s0[Q_DAMPING] = 0.0;
        cmp[Q_DAMPING] = 0.0;
    }
    if (HAS_Q_FRICTION) {
        s0[Q_FRICTION] = 0.0;
        cmp[Q_FRICTION] = 0.0;
    }
    if (HAS_Q_CONTACT) {
        s0[Q_CONTACT] = 0.0;
        cmp[Q_CONTACT] = 0.0;
    }
    if (HAS_Q_DRAG) {
        s0[Q_DRAG] = 0.0;
        cmp[Q_DRAG] = 0.0;
    }
    if (HAS_Q_ELECTRICAL) {
        s0[Q_ELECTRICAL] = 0.0;
        cmp[Q_ELECTRICAL] = 0.0;
    }
    if (HAS_Q_COPPER) {
        s0[Q_COPPER] = 0.0;
        cmp[Q_COPPER] = 0.0;
    }
}

/// Move the quadratures and time fractions of the running cycle into the window totals.
fn fold_cycle() {
    acc[A_QW + QQ_DRIVE] += s0[Q_DRIVE];
    acc[A_QW + QQ_DRIVE_ABS] += s0[Q_DRIVE_ABS];
    if (HAS_Q_DAMPING) {
        acc[A_QW + QQ_DAMPING] += s0[Q_DAMPING];
    }
    if (HAS_Q_FRICTION) {
        acc[A_QW + QQ_FRICTION] += s0[Q_FRICTION];
    }
    if (HAS_Q_CONTACT) {
        acc[A_QW + QQ_CONTACT] += s0[Q_CONTACT];
    }
    if (HAS_Q_DRAG) {
        acc[A_QW + QQ_DRAG] += s0[Q_DRAG];
    }
    if (HAS_Q_ELECTRICAL) {
        acc[A_QW + QQ_ELECTRICAL] += s0[Q_ELECTRICAL];
    }
    if (HAS_Q_COPPER) {
        acc[A_QW + QQ_COPPER] += s0[Q_COPPER];
    }
    zero_cycle_quads();
    acc[A_FL_W] += acc[A_FL_C];
    acc[A_SL_W] += acc[A_SL_C];
    acc[A_ST_W] += acc[A_ST_C];
    acc[A_FL_C] = 0.0;
    acc[A_SL_C] = 0.0;
    acc[A_ST_C] = 0.0;
}

fn finish_window() {
    fold_cycle();
    acc[A_E_END] = energy();
    acc[A_WM_END] = magnetic_energy();
    var u = 0.0;
    if (KMAX > 0u) {
        u = s0[I_U];
    }
    let ue = df_add(u_hi, u_lo, u);
    acc[A_UE_HI] = ue.x;
    acc[A_UE_LO] = ue.y;
    status |= S_DONE;
}

/// Class of Poincare component c: 0 position, 1 velocity, 2 flux.
fn pclass(c: u32) -> u32 {
    var i = c;
    if (MACHINE != 0u) {
        if (i < 4u) {
            return i & 1u;
        }
        i -= 4u;
    }
    if (EM) {
        if (i == 0u) {
            return 2u;
        }
        i -= 1u;
    }
    if (i == 0u) {
        return 1u;
    }
    return (i - 1u) & 1u;
}

fn poincare() {
    var p: array<f32, PDARR>;
    var n = 0u;
    if (MACHINE != 0u) {
        for (var i = 0u; i < 4u; i++) {
            p[i] = s0[I_M + i];
        }
        n = 4u;
    }
    if (EM) {
        p[n] = abs(s0[I_PHI]);
        n += 1u;
    }
    if (KMAX > 0u) {
        p[n] = s0[I_VU] - ax_vx;
        n += 1u;
        for (var j = 0u; j < KMAX; j++) {
            if (j < P.layers) {
                p[n + 2u * j] = s0[I_R + j];
                p[n + 2u * j + 1u] = s0[I_RV + j];
            }
        }
    }
    let lags = disp.ring_lags;
    let base = idx * disp.ring_stride;
    let slots = lags + 1u;
    let ring0 = base + 3u * lags;
    let here = n_points % slots;
    let top = min(min(P.period_max, lags), n_points);
    // llvmpipe counts every iteration of this loop against its per-invocation limit.
    work += top;
    for (var lag = 1u; lag <= top; lag++) {
        let old = ring0 + ((n_points - lag) % slots) * PD;
        for (var c = 0u; c < PD; c++) {
            let d = abs(p[c] - ring[old + c]);
            let m = base + (lag - 1u) * 3u + pclass(c);
            if (d > ring[m] || d != d) {
                ring[m] = select(d, EMPTY, d != d);
            }
        }
    }
    for (var c = 0u; c < PD; c++) {
        ring[ring0 + here * PD + c] = p[c];
    }
    n_points += 1u;
}

fn half_range(lo: f32, hi: f32) -> f32 {
    return 0.5 * (hi - lo);
}

/// The boundary t = cyc / f (cyc >= 1), after the clock moved on (aux at s0).
fn cycle_boundary() {
    if (MACHINE != 0u) {
        acc[A_TD_AMP] = max(half_range(acc[A_TD_X_LO], acc[A_TD_X_HI]),
            half_range(acc[A_TD_Y_LO], acc[A_TD_Y_HI]));
        acc[A_TD_X_LO] = ax_x;
        acc[A_TD_X_HI] = ax_x;
        acc[A_TD_Y_LO] = ax_y;
        acc[A_TD_Y_HI] = ax_y;
    }
    if (!started()) {
        // Keep the pre-window partials bounded; they are discarded at the window start.
        zero_cycle_quads();
        return;
    }
    fold_cycle();
    if ((flags & F_IN_CYCLE) != 0u) {
        n_cycles += 1u;
        acc[A_SUM_X] += half_range(acc[A_CX_LO], acc[A_CX_HI]);
        acc[A_SUM_Y] += half_range(acc[A_CY_LO], acc[A_CY_HI]);
        let d = half_range(acc[A_CD_LO], acc[A_CD_HI]);
        acc[A_SUM_DIR] += d;
        acc[A_DA_LO] = min(acc[A_DA_LO], d);
        acc[A_DA_HI] = max(acc[A_DA_HI], d);
    }
    flags |= F_IN_CYCLE;
    acc[A_CX_LO] = ax_x;
    acc[A_CX_HI] = ax_x;
    acc[A_CY_LO] = ax_y;
    acc[A_CY_HI] = ax_y;
    let d = along();
    acc[A_CD_LO] = d;
    acc[A_CD_HI] = d;
    // Impacts at the first boundaries (after the Poincare ring) and at the last: the count
    // over whole periods (src/metrics.rs, impacts_per_cycle).
    let lags = disp.ring_lags;
    if (n_points <= min(P.period_max, lags)) {
        ring[idx * disp.ring_stride + 3u * lags + (lags + 1u) * PD + n_points] = f32(impacts);
    }
    acc[A_IMP_LAST] = f32(impacts);
    poincare();
}

/// Choose stick or slide once the bottom layer carries a normal force (s0, tau).

fn impact(e: f32) -> bool {
    let v = tray_v();
    let vx = v.x;
    let vy = v.y;
    let vm_t = s0[I_VU] - vx;
    let vm_n = s0[I_RV];
    let rt = -vm_t;
    let rn = -(1.0 + e) * vm_n;
    let det = P.w00 * P.w11 - P.w01 * P.w01;
    var jt = (P.w11 * rt - P.w01 * rn) / det;
    var jn = (-P.w01 * rt + P.w00 * rn) / det;
    var stuck = true;
    if (abs(jt) > P.f_s * jn) {
        stuck = false;
        var sg = -sgn(jt);
        if (vm_t != 0.0) {
            sg = sgn(vm_t);
        }
        let den = P.w11 - P.f_s * sg * P.w01;
        if (den <= 0.0) {
            return false;
        }
        jn = -(1.0 + e) * vm_n / den;
        jt = -P.f_s * sg * jn;
    }
    var dvx = 0.0;
    var dvy = 0.0;
    if (MACHINE == 1u) {
        dvx = -jt / P.mach0.x;
        dvy = -jn / P.mach0.x;
        s0[I_M + 1u] += dvx;
        s0[I_M + 3u] += dvy;
    } else if (MACHINE == 2u) {
        let dv1 = -(jn * P.sb + jt * P.cb) / P.mach0.x;
        s0[I_M + 1u] += dv1;
        dvx = dv1 * P.cb;
        dvy = dv1 * P.sb;
    }
    s0[I_VU] += jt / P.m_t;
    var vp_t = s0[I_VU] - (vx + dvx);
    let vp_n = vm_n + jn / P.m_t - dvy;
    s0[I_RV] = vp_n;
    if (stuck) {
        vp_t = 0.0;
        s0[I_VU] = vx + dvx;
    }
    if (started()) {
        acc[A_IMP_FRIC] -= jt * 0.5 * (vm_t + vp_t);
        acc[A_IMP_CONT] -= jn * 0.5 * (vm_n + vp_n);
        acc[A_IMP_DRIVE] += jt * vx + jn * vy;
    }
    last_stuck = stuck;
    return true;
}

/// A touchdown with normal relative speed v_n counts as an impact when |v_n| >= IMPACT_SPEED
/// A_ref omega (MODEL.md section 4). A_ref: a kinematic tray's prescribed amplitude; on a
/// machine with dynamics max(half range of x, of y) over the last whole cycle (the running
/// cycle's before the first), as the reference takes it.
fn count_impact(v_n: f32) {
    if (started() && abs(v_n) >= impact_speed()) {
        impacts += 1u;
    }
}

/// The least normal speed of a touchdown that counts as an impact.
fn impact_speed() -> f32 {
    var a = max(abs(P.mach0.x), abs(P.mach0.y));
    if (MACHINE != 0u) {
        a = acc[A_TD_AMP];
        if (a < 0.0) {
            a = max(half_range(acc[A_TD_X_LO], acc[A_TD_X_HI]),
                half_range(acc[A_TD_Y_LO], acc[A_TD_Y_HI]));
        }
    }
    return IMPACT_SPEED * a * TWO_PI * P.freq;
}

/// A chatter taken as plastic at a touchdown of speed v_n: the impacts its rebounds would
/// have counted, e^k |v_n| >= the impact speed for k >= 1 (src/metrics.rs,
/// chatter_rebounds), so that the count does not depend on where the chatter is cut off.
fn count_chatter_tail(v_n: f32) {
    let v = abs(v_n);
    let v_min = impact_speed();
    if (started() && P.e > 0.0 && P.e < 1.0 && v_min > 0.0 && v >= v_min) {
        impacts += u32(floor(log(v / v_min) / log(1.0 / P.e)));
    }
}

/// The tray's range over the running cycle for the impact rule, over the whole run.
fn impact_scale_sample() {
    if (MACHINE != 0u) {
        acc[A_TD_X_LO] = min(acc[A_TD_X_LO], ax_x);
        acc[A_TD_X_HI] = max(acc[A_TD_X_HI], ax_x);
        acc[A_TD_Y_LO] = min(acc[A_TD_Y_LO], ax_y);
        acc[A_TD_Y_HI] = max(acc[A_TD_Y_HI], ax_y);
    }
}

/// Rigid touchdown at s0: impact law, chatter-to-plastic rule, persistent contact.

fn time_tol() -> f32 {
    return max(MERGE * P.dt, 5e-7 * P.period);
}

/// A pending mark is due at the current time: it belongs to this cycle and its time has come,
/// or to an earlier cycle (a mark at the very end of a cycle, processed at the next start).
fn due(kt: u32, tt: f32) -> bool {
    return kt < cyc || (kt == cyc && tt <= tau + time_tol());
}

/// Process the marks due now, in order: window start, cycle boundary (`at_start`, the time
/// cyc / f), impulse, end. The aux are at s0.
fn marks(at_start: bool) {
    if ((flags & F_SETTLE_DONE) == 0u && due(P.settle_k, P.settle_tau)) {
        window_start();
    }
    if (at_start && cyc > 0u) {
        cycle_boundary();
    }
    if (IMPULSE && P.has_imp == 1u && (flags & F_IMPULSE_DONE) == 0u && due(P.imp_k, P.imp_tau)) {
        apply_impulse();
        need_eval = true;
    }
    if ((status & S_DONE) == 0u && due(P.end_k, P.end_tau)) {
        finish_window();
    }
}

/// The earliest pending mark of this cycle (or a large number); it may already be due.
fn next_mark() -> f32 {
    var m = 3.0e38;
    if ((flags & F_SETTLE_DONE) == 0u && P.settle_k == cyc) {
        m = min(m, P.settle_tau);
    }
    if (IMPULSE && P.has_imp == 1u && (flags & F_IMPULSE_DONE) == 0u && P.imp_k == cyc) {
        m = min(m, P.imp_tau);
    }
    if (P.end_k == cyc) {
        m = min(m, P.end_tau);
    }
    return m;
}

/// The clock reached the end of the cycle: start the next one.
fn end_cycle() {
    if (KMAX > 0u) {
        let u = df_add(u_hi, u_lo, s0[I_U]);
        u_hi = u.x;
        u_lo = u.y;
        fl_u0 -= s0[I_U];
        s0[I_U] = 0.0;
        cmp[I_U] = 0.0;
    }
    cyc += 1u;
    tau = 0.0;
    // Offset of the first grid point: a' = frac(a - frac(T / dt)), in two floats.
    var a = two_sum(a_hi, -P.cyc_frac_hi);
    a = two_sum(a.x, a.y + (a_lo - P.cyc_frac_lo));
    if (a.x + a.y < 0.0) {
        a = two_sum(a.x + 1.0, a.y);
    }
    a_hi = a.x;
    a_lo = a.y;
    i_next = select(0u, 1u, a_hi + a_lo <= MERGE);
}

/// Integrate from tau over h towards a target; stops early at the first event.
/// Returns the fraction of h covered.

fn load() {
    let s = &states[idx];
    for (var i = 0u; i < NS; i++) {
        s0[i] = 0.0;
    }
    if (MACHINE != 0u) {
        for (var i = 0u; i < 4u; i++) {
            s0[I_M + i] = (*s).y[SL_M + i];
        }
    }
    if (EM) {
        s0[I_PHI] = (*s).y[SL_PHI];
    }
    if (KMAX > 0u) {
        s0[I_U] = (*s).y[SL_U];
        s0[I_VU] = (*s).y[SL_VU];
        for (var j = 0u; j < KMAX; j++) {
            s0[I_R + j] = (*s).y[SL_R + j];
            s0[I_RV + j] = (*s).y[SL_RV + j];
            phase[j] = (*s).phase[j];
        }
    }
    s0[Q_DRIVE] = (*s).y[SL_Q + QQ_DRIVE];
    s0[Q_DRIVE_ABS] = (*s).y[SL_Q + QQ_DRIVE_ABS];
    if (HAS_Q_DAMPING) {
        s0[Q_DAMPING] = (*s).y[SL_Q + QQ_DAMPING];
    }
    if (HAS_Q_FRICTION) {
        s0[Q_FRICTION] = (*s).y[SL_Q + QQ_FRICTION];
    }
    if (HAS_Q_CONTACT) {
        s0[Q_CONTACT] = (*s).y[SL_Q + QQ_CONTACT];
    }
    if (HAS_Q_DRAG) {
        s0[Q_DRAG] = (*s).y[SL_Q + QQ_DRAG];
    }
    if (HAS_Q_ELECTRICAL) {
        s0[Q_ELECTRICAL] = (*s).y[SL_Q + QQ_ELECTRICAL];
    }
    if (HAS_Q_COPPER) {
        s0[Q_COPPER] = (*s).y[SL_Q + QQ_COPPER];
    }
    load_comp();
    // Whole-array copies: every element gets a constant index (registers, not scratch).
    acc = (*s).acc;
    cyc = (*s).cyc;
    i_next = (*s).i_next;
    tau = (*s).tau;
    a_hi = (*s).a_hi;
    a_lo = (*s).a_lo;
    flags = (*s).flags;
    status = (*s).status;
    fric = (*s).fric;
    sigma = (*s).sigma;
    kink_x = (*s).kink_x;
    kink_y = (*s).kink_y;
    u_hi = (*s).u_hi;
    u_lo = (*s).u_lo;
    fl_k = (*s).fl_k;
    fl_tau = (*s).fl_tau;
    fl_w0 = (*s).fl_w0;
    fl_vw0 = (*s).fl_vw0;
    fl_u0 = (*s).fl_u0;
    fl_vu0 = (*s).fl_vu0;
    impacts = (*s).impacts;
    n_cycles = (*s).n_cycles;
    n_points = (*s).n_points;
    events_here = (*s).events_here;
    pieces = (*s).pieces;
}

fn store() {
    let s = &states[idx];
    if (MACHINE != 0u) {
        for (var i = 0u; i < 4u; i++) {
            (*s).y[SL_M + i] = s0[I_M + i];
        }
    }
    if (EM) {
        (*s).y[SL_PHI] = s0[I_PHI];
    }
    if (KMAX > 0u) {
        (*s).y[SL_U] = s0[I_U];
        (*s).y[SL_VU] = s0[I_VU];
        for (var j = 0u; j < KMAX; j++) {
            (*s).y[SL_R + j] = s0[I_R + j];
            (*s).y[SL_RV + j] = s0[I_RV + j];
            (*s).phase[j] = phase[j];
        }
    }
    (*s).y[SL_Q + QQ_DRIVE] = s0[Q_DRIVE];
    (*s).y[SL_Q + QQ_DRIVE_ABS] = s0[Q_DRIVE_ABS];
    if (HAS_Q_DAMPING) {
        (*s).y[SL_Q + QQ_DAMPING] = s0[Q_DAMPING];
    }
    if (HAS_Q_FRICTION) {
        (*s).y[SL_Q + QQ_FRICTION] = s0[Q_FRICTION];
    }
    if (HAS_Q_CONTACT) {
        (*s).y[SL_Q + QQ_CONTACT] = s0[Q_CONTACT];
    }
    if (HAS_Q_DRAG) {
        (*s).y[SL_Q + QQ_DRAG] = s0[Q_DRAG];
    }
    if (HAS_Q_ELECTRICAL) {
        (*s).y[SL_Q + QQ_ELECTRICAL] = s0[Q_ELECTRICAL];
    }
    if (HAS_Q_COPPER) {
        (*s).y[SL_Q + QQ_COPPER] = s0[Q_COPPER];
    }
    store_comp();
    (*s).acc = acc;
    (*s).cyc = cyc;
    (*s).i_next = i_next;
    (*s).tau = tau;
    (*s).a_hi = a_hi;
    (*s).a_lo = a_lo;
    (*s).flags = flags;
    (*s).status = status;
    (*s).fric = fric;
    (*s).sigma = sigma;
    (*s).kink_x = kink_x;
    (*s).kink_y = kink_y;
    (*s).u_hi = u_hi;
    (*s).u_lo = u_lo;
    (*s).fl_k = fl_k;
    (*s).fl_tau = fl_tau;
    (*s).fl_w0 = fl_w0;
    (*s).fl_vw0 = fl_vw0;
    (*s).fl_u0 = fl_u0;
    (*s).fl_vu0 = fl_vu0;
    (*s).impacts = impacts;
    (*s).n_cycles = n_cycles;
    (*s).n_points = n_points;
    (*s).events_here = events_here;
    (*s).pieces = pieces;
    if ((flags & F_K1_VALID) != 0u) {
        store_k1();
        store_g0();
    }
}


/// Tray velocity (x', y') at s0. The kinematic tray's comes from the aux, which are at s0's
/// time wherever this is called (after an evaluation at s0 or at the end of the trial that
/// became s0); a machine's comes from its state, so it sees an impact's or impulse's jump.
fn tray_v() -> vec2<f32> {
    if (MACHINE == 1u) {
        return vec2<f32>(s0[I_M + 1u], s0[I_M + 3u]);
    }
    if (MACHINE == 2u) {
        return vec2<f32>(s0[I_M + 1u] * P.cb, s0[I_M + 1u] * P.sb);
    }
    return vec2<f32>(ax_vx, ax_vy);
}

/// Choose stick or slide once the bottom layer carries a normal force (s0, tau). Sliding is
/// decided here; sticking is tentative and confirmed by the next evaluation (PD_STICK).
fn resolve_friction(stuck: bool) {
    let v_r = s0[I_VU] - tray_v().x;
    if (!stuck && v_r != 0.0) {
        fric = SLIDE;
        sigma = sgn(v_r);
        if (settle_next) {
            pend = PD_SETTLE;
            settle_next = false;
        }
    } else {
        fric = STICK;
        pend = PD_STICK;
    }
}

/// Persistent contact begins: friction, then (rigid) the Painleve and N < 0 checks.
fn settle_contact(stuck: bool) {
    settle_next = CONTACT == 2u;
    resolve_friction(stuck);
}

/// A rigid lump comes to rest on the tray (plastic impact or chatter run out).
fn plastic() {
    flags |= F_RIGID_CONTACT;
    s0[I_R] = 0.0;
    s0[I_RV] = 0.0;
    settle_contact(last_stuck);
}

/// Rigid touchdown at s0: impact law; with restitution, the chatter test is decided by the
/// next evaluation (PD_CHATTER), made in the persistent contact it would end in.
fn touchdown() {
    // The flight that brought the lump here is over, whatever happens next.
    flags &= ~F_FLIGHT;
    s0[I_R] = 0.0;
    let v_n = s0[I_RV];
    if (v_n >= 0.0) {
        // A grazing touchdown, without approach speed (a rebound too small to leave the step
        // it started in): the lump rests on the tray unless the tray pulls away from it (the
        // settle's N < 0 check). Flying on would find the same touchdown again at once.
        last_stuck = false;
        plastic();
        return;
    }
    count_impact(v_n);
    copy_s0_saved();
    saved_imp = vec3<f32>(acc[A_IMP_FRIC], acc[A_IMP_CONT], acc[A_IMP_DRIVE]);
    if (!impact(P.e)) {
        halt(S_PAINLEVE);
        return;
    }
    if (P.e == 0.0) {
        plastic();
        return;
    }
    td_vn = v_n;
    flags |= F_RIGID_CONTACT;
    let vx = tray_v().x;
    if (last_stuck || s0[I_VU] == vx) {
        fric = STICK;
    } else {
        fric = SLIDE;
        sigma = sgn(s0[I_VU] - vx);
    }
    pend = PD_CHATTER;
}

/// The state after the event in slot i fired at s0 (aux at s0, mode before the event).
fn transition(i: u32) {
    var resolve = false;
    var resolve_stuck = false;
    if (i < EV_FR) {
        if (CONTACT == 2u) {
            if (rigid_contact()) {
                flags &= ~F_RIGID_CONTACT;
                fric = FREE;
            } else {
                touchdown();
            }
        } else {
            let jsel = i / 2u;
            let second = (i & 1u) == 1u;
            copy_s0_st();
            // Layer jsel changes phase; the loop gives every access a constant index.
            for (var j = 0u; j < KMAX; j++) {
                if (j != jsel) {
                    continue;
                }
                let p = pen(j);
                if (phase[j] == OPEN) {
                    if (contact_c(j) * max(p.x, 0.0) + contact_d(j) * p.y > 0.0) {
                        phase[j] = PRESSING;
                    } else {
                        phase[j] = CLAMPED;
                    }
                    if (j == 0u) {
                        count_impact(p.y);
                        resolve = phase[0] == PRESSING;
                    }
                } else if (phase[j] == PRESSING) {
                    phase[j] = CLAMPED;
                    if (j == 0u) {
                        fric = FREE;
                    }
                } else if (!second) {
                    phase[j] = OPEN;
                } else {
                    phase[j] = PRESSING;
                    resolve = j == 0u;
                }
            }
        }
    } else if (i == EV_FR) {
        if (fric == STICK) {
            fric = SLIDE;
            sigma = select(1.0, -1.0, ax_star > 0.0);
        } else {
            resolve = true;
            resolve_stuck = true;
        }
    } else if (i == EV_GAP) {
        halt(S_GAP_CLOSED);
    } else if (i == EV_FLUX) {
        if (flux_blocked()) {
            flags &= ~F_FLUX_BLOCKED;
        } else {
            flags |= F_FLUX_BLOCKED;
            s0[I_PHI] = 0.0;
        }
    } else if (i == EV_KX) {
        kink_x = -kink_x;
    } else if (i == EV_KY) {
        kink_y = -kink_y;
    }
    if (resolve) {
        resolve_friction(resolve_stuck);
    }
}

fn apply_impulse() {
    flags |= F_IMPULSE_DONE;
    let j = P.imp_j;
    var vb = 0.0;
    var va = 0.0;
    var dvy = 0.0;
    if (MACHINE == 1u) {
        let m = P.mach0.x;
        vb = s0[I_M + 1u] * P.cb + s0[I_M + 3u] * P.sb;
        s0[I_M + 1u] += j / m * P.cb;
        s0[I_M + 3u] += j / m * P.sb;
        va = vb + j / m;
        dvy = j / m * P.sb;
    } else if (MACHINE == 2u) {
        vb = s0[I_M + 1u];
        s0[I_M + 1u] += j / P.mach0.x;
        va = s0[I_M + 1u];
        dvy = j / P.mach0.x * P.sb;
    }
    if (started()) {
        acc[A_IMPULSE_WORK] += j * 0.5 * (vb + va);
    }
    if (KMAX > 0u) {
        // Absolute layer velocities are unchanged: the relative ones jump.
        for (var l = 0u; l < KMAX; l++) {
            if (l < P.layers) {
                s0[I_RV + l] -= dvy;
            }
        }
        if (CONTACT == 2u && rigid_contact()) {
            let v_n = s0[I_RV];
            if (v_n < 0.0) {
                // Driven into the lump: a touchdown, run as this iteration's transition.
                flags &= ~F_RIGID_CONTACT;
                imp_td = true;
            } else if (v_n > 0.0) {
                flags &= ~F_RIGID_CONTACT;
                fric = FREE;
            } else {
                settle_contact(false);
            }
        }
    }
}

/// The piece reached its end t_piece (a grid point counts as a step).
fn reach_piece_end() {
    events_here = 0u;
    pieces += 1u;
    tau = t_piece;
    if (pc_grid) {
        i_next += pc_n;
        steps += pc_n;
    } else {
        pass_grid_before(tau);
    }
}

/// Time in the cycle of grid point i.
fn grid_time(i: u32) -> f32 {
    return (f32(i) + a_hi) * P.dt + a_lo * P.dt;
}

/// A flight piece that skipped grid points ended before its last one (at an event or a
/// mark): count the grid points it passed, those before t.
fn pass_grid_before(t: f32) {
    if (pc_n <= 1u) {
        return;
    }
    var k = 0u;
    let t_first = grid_time(i_next);
    if (t > t_first) {
        k = min(u32(ceil((t - t_first) / P.dt)), pc_n - 1u);
        if (k > 0u && grid_time(i_next + k - 1u) >= t) {
            k -= 1u;
        }
        if (k < pc_n - 1u && grid_time(i_next + k) < t) {
            k += 1u;
        }
    }
    i_next += k;
    steps += k;
}

/// Grid points after the next one that a lump in closed-form flight over the kinematic tray
/// may pass without looking: the gap z = w - y cannot close before tau + t_safe, because
/// z'' = g_w - y'' >= -(g_w_abs + A_y omega^2) = -c_max, so z >= z0 + v0 t - c_max t^2 / 2.
/// Every grid point skipped is one at which stepping would have found z > 0, so the flight
/// (closed form from its lift-off state) is the same; the steps still count. `d` is the
/// distance in steps from the next grid point (at t_next) to the cycle end, m the next mark.
fn flight_skip(t_next: f32, d: f32, m: f32) -> u32 {
    let om = TWO_PI * P.freq;
    let c_max = abs(P.mach0.y) * om * om - P.g_w;
    let z = max(s0[I_R], 0.0);
    let v = s0[I_RV];
    // The positive root of z + v t - c_max t^2 / 2, with a margin for rounding.
    let t_safe = 0.99 * (v + sqrt(v * v + 2.0 * c_max * z)) / c_max;
    let room = tau + t_safe - t_next;
    if (!(room >= P.dt) || !(c_max > 0.0)) {
        return 0u;
    }
    // Grid points strictly before the cycle end, not after the next mark (the piece then ends
    // before it or merges with it), steps left in this submission, and at most 0.4 cycle (so
    // a piece holds at most one extreme of each tray coordinate, see `skipped_samples`).
    var n_safe = min(floor(room / P.dt), floor((m - t_next) / P.dt));
    if (P.fly.w >= 0.0) {
        // Not across a sign change of z'' (the ends of the arc around y's maximum where it is
        // positive), so z' is monotone in the piece and an apex in it is its only one.
        let fa = P.freq * tau;
        let q1 = next_phase(fa, P.fly.x - P.fly.w);
        let q2 = next_phase(fa, P.fly.x + P.fly.w);
        let t_q = (fa + min(q1, q2)) / P.freq;
        n_safe = min(n_safe, floor((t_q - t_next) / P.dt));
    }
    return skip_caps(n_safe, d);
}

/// The grid points a piece may skip, at most n_safe: strictly before the cycle end, and at
/// most 0.4 cycle (so a piece holds at most one extreme of each sinusoid, see
/// `skipped_samples`). Not cut at the submission's step budget: a piece may overrun it (the
/// lane stops at the next plan), so that the pieces, and the rows, do not depend on where
/// submissions end.
fn skip_caps(n_safe: f32, d: f32) -> u32 {
    let n_cycle = ceil(d - MERGE) - 1.0;
    let n_span = floor(0.4 * P.period / P.dt);
    return u32(max(min(min(n_safe, n_cycle), n_span), 0.0));
}

/// A lump pressed on the kinematic tray: a compliant contact pressing, or a rigid one held.
fn pressed() -> bool {
    if (CONTACT == 2u) {
        return rigid_contact();
    }
    return phase[0] == PRESSING;
}

/// The mean contact force of a lump pressed on the kinematic tray, -m_t g_w (= -c R0 for a
/// compliant contact).
fn pressed_n0() -> f32 {
    return -P.m_t * P.g_w;
}

/// Within this relative distance of its periodic response a pressed lump on an overdamped
/// contact is taken to be on it.
const QS_EPS: f32 = 1e-6;

/// An underdamped contact's transient (h = r - r_p, m h'' = -c h - d h' = N_h) is carried in
/// closed form through skipped spans, the events bounded with it. The maxima sampled in such a
/// span (peak N, max lift) leave it out: below this fraction of the contact force it is
/// negligible; above, a span ends before r or N could come near the window's maxima.
const TR_EPS: f32 = 1e-6;

/// Whether a compliant contact's transient is carried in closed form (underdamped).
fn transient_closed() -> bool {
    return P.tr.w > 0.0;
}

/// Time of the first root of g (value g0, slope g1, |g''| <= gmax) that its lower bound
/// g0 + g1 t - gmax t^2 / 2 allows, with a margin for rounding (0 when g0 <= 0).
fn safe_time(g0: f32, g1: f32, gmax: f32) -> f32 {
    if (!(g0 > 0.0)) {
        return 0.0;
    }
    if (!(gmax > 0.0)) {
        return select(3.0e38, g0 / -g1, g1 < 0.0);
    }
    return 0.99 * (g1 + sqrt(g1 * g1 + 2.0 * gmax * g0)) / gmax;
}

/// Sliding at sigma on the periodic response: v_r' = K0 + KS sin + KC cos of the drive angle,
/// as (K0, KS, KC) (F_t = -f_s sigma N, x = A_x sin).
fn slide_rates() -> vec3<f32> {
    let om = TWO_PI * P.freq;
    let a = -P.f_s * sigma / P.m_t;
    return vec3<f32>(
        a * pressed_n0() + P.g_u,
        a * P.qs_n.x + P.mach0.x * om * om,
        a * P.qs_n.y
    );
}

/// Grid points after the next one that a lump pressed on the kinematic tray, stuck or
/// sliding, may pass without looking. It follows the periodic response r_p of its contact
/// (GpuParams::qs; r = 0 for a rigid one) plus, on a compliant contact, a transient h (the
/// landing's ringing) that decays as RK4 would step it (`GpuParams::tr`). The lift-off (N = 0),
/// slip (f_k N = |F*|) and sticking (v_r = 0) functions are then sinusoids plus polynomials,
/// whose first roots a bound on their second derivatives keeps out of the skipped span, plus
/// the transient's share, bounded by its energy. Stepping would give the same state but for
/// rounding (and an overdamped contact's transient, dropped below QS_EPS).
fn pressed_skip(t_next: f32, d: f32, m: f32) -> u32 {
    let om = TWO_PI * P.freq;
    let ph = P.freq * tau;
    let ang = drive_angle(ph);
    let sn = sin(ang);
    let cs = cos(ang);
    let rp = P.qs.x + P.qs.y * sn + P.qs.z * cs;
    let vp = om * (P.qs.y * cs - P.qs.z * sn);
    let n0 = pressed_n0();
    // Bounds on the transient over the span (0 for a rigid contact): |h'| <= vt, |N_h| <= nt.
    var vt = 0.0;
    var nt = 0.0;
    var dr = 0.0;
    var dv = 0.0;
    var n_h = vec2<f32>(0.0);
    var quiet = true;
    if (CONTACT == 1u) {
        let kap = P.c_tray / P.m_t;
        dr = s0[I_R] - rp;
        dv = s0[I_RV] - vp;
        if (transient_closed()) {
            // h'^2 + kappa h^2 never grows (d/dt = -2 sg h'^2): |h| <= vt / sqrt(kappa),
            // |h'| <= vt, and N_h = m h'' = -m (kappa h + 2 sg h') is bounded by them.
            vt = sqrt(dv * dv + kap * dr * dr);
            nt = P.m_t * vt * (sqrt(kap) + 2.0 * P.tr.z);
            let n_top = n0 + sqrt(P.qs_n.x * P.qs_n.x + P.qs_n.y * P.qs_n.y);
            quiet = nt <= TR_EPS * (abs(n0) + abs(n_top));
            // N_h and its rate at the start (N_h' = -c h' - d N_h / m), for the contact force
            // sampled at the span's first grid point.
            let nh = -P.c_tray * dr - P.d_tray * dv;
            n_h = vec2<f32>(nh, -P.c_tray * dv - P.d_tray * nh / P.m_t);
        } else {
            // Overdamped: skipped only once the transient has died out, and then dropped.
            let tol = QS_EPS * (abs(P.qs.x) + P.qs.w);
            if (!(dr * dr + dv * dv / kap <= tol * tol)) {
                return 0u;
            }
            dr = 0.0;
            dv = 0.0;
        }
    }
    qs_quiet = quiet;
    let n = n0 + P.qs_n.x * sn + P.qs_n.y * cs;
    let n1 = om * (P.qs_n.x * cs - P.qs_n.y * sn);
    qs_n_first = (n + n_h.x) + (n1 + n_h.y) * (t_next - tau);
    let n_amp = sqrt(P.qs_n.x * P.qs_n.x + P.qs_n.y * P.qs_n.y);
    // F* = m_t (x'' - g_u), x = A_x sin.
    let fs = -P.m_t * P.mach0.x * om * om;
    let f = -P.m_t * P.g_u + fs * sn;
    let f1 = fs * om * cs;
    // Each function's first root is kept out by a bound on its periodic part's second
    // derivative, with the transient's share bounded by its size. (Bounding the whole
    // function by its value, slope and a Taylor bound on its curvature as well lets a large
    // ringing skip sooner, 7 % faster on bench.toml, but moved enough chaotic rows to fail
    // `check` on its fixed sample: docs/performance.md.)
    let gn = om * om * n_amp;
    var t_safe = safe_time(n - nt, n1, gn);
    if (fric == STICK) {
        let g2 = om * om * abs(fs) + P.f_k * gn;
        let fn0 = P.f_k * (n - nt);
        t_safe = min(t_safe, safe_time(fn0 - f, P.f_k * n1 - f1, g2));
        t_safe = min(t_safe, safe_time(fn0 + f, P.f_k * n1 + f1, g2));
    } else {
        // Sliding: sigma v_r until it reaches 0, with v_r' = K0 + KS sin + KC cos for the
        // periodic part; the transient adds -f_s sigma (h' - h'(start)).
        let k = slide_rates();
        let vr = s0[I_VU] - P.mach0.x * om * cs;
        let vr1 = k.x + k.y * sn + k.z * cs;
        let gv = om * sqrt(k.y * k.y + k.z * k.z);
        let g0 = sigma * vr - P.f_s * (vt + abs(dv));
        t_safe = min(t_safe, safe_time(g0, sigma * vr1, gv));
    }
    if (!quiet && started()) {
        // The maxima sampled in a skipped span would leave the transient out, so it samples
        // none (`qs_quiet`) and ends before N or r could reach the window's maxima so far.
        let ht = vt * inverseSqrt(P.c_tray / P.m_t);
        let gr = om * om * P.qs.w;
        t_safe = min(t_safe, safe_time(acc[A_PEAK_N] - nt - n, -n1, gn));
        t_safe = min(t_safe, safe_time(acc[A_MAX_LIFT] - ht - rp, -vp, gr));
    }
    let room = tau + t_safe - t_next;
    if (!(room >= P.dt)) {
        return 0u;
    }
    return skip_caps(min(floor(room / P.dt), floor((m - t_next) / P.dt)), d);
}

/// The end of a piece of a pressed lump that skipped grid points, into s1 (tau to te, in the
/// cycle): the periodic response plus the transient; u moved with the tray (stuck) or by
/// v_r' = K0 + KS sin + KC cos - f_s sigma h'' (sliding); the power integrals of the piece in
/// closed form (products of sinusoids and polynomials; the transient's by parts, see
/// `transient_moments`).
fn pressed_patch_s1(te: f32) {
    let om = TWO_PI * P.freq;
    let pa = P.freq * tau;
    let aa = drive_angle(pa);
    let pb = P.freq * te;
    let ab = drive_angle(pb);
    let s_a = sin(aa);
    let c_a = cos(aa);
    let s_b = sin(ab);
    let c_b = cos(ab);
    let h = te - tau;
    let vp_a = om * (P.qs.y * c_a - P.qs.z * s_a);
    let vp_b = om * (P.qs.y * c_b - P.qs.z * s_b);
    // The contact's transient h = r - r_p from the piece's start (0 when dropped), and its
    // integrals against the drive angle's sin and cos (`transient_moments`).
    var tra = vec4<f32>(0.0, 0.0, s_a, c_a);
    var trb = vec4<f32>(0.0, 0.0, s_b, c_b);
    var tm = vec2<f32>(0.0);
    if (CONTACT == 1u && transient_closed()) {
        let kap = P.c_tray / P.m_t;
        let sg = P.tr.z;
        let wd = P.tr.w;
        let h0 = s0[I_R] - (P.qs.x + P.qs.y * s_a + P.qs.z * c_a);
        let v0 = s0[I_RV] - vp_a;
        // exp(A h) = e^(-sg h) (cos(wd h) + sin(wd h) / wd (A + sg)), with the decay and the
        // turn per step that RK4 gives (GpuParams::tr): stepping would give the same.
        let ex = exp(P.tr.x * h);
        let cd = cos(P.tr.y * h);
        let sd = sin(P.tr.y * h);
        tra.x = h0;
        tra.y = v0;
        trb.x = ex * (h0 * cd + (v0 + sg * h0) / wd * sd);
        trb.y = ex * (v0 * cd - (sg * v0 + kap * h0) / wd * sd);
        tm = transient_moments(tra, trb, kap, sg, om);
    }
    let dh = trb.x - tra.x;
    let dhv = trb.y - tra.y;
    s1[Q_DRIVE_ABS] = s0[Q_DRIVE_ABS] + pressed_gross(h, s_a, c_a, tra);
    s1[I_R] = P.qs.x + P.qs.y * s_b + P.qs.z * c_b + trb.x;
    s1[I_RV] = vp_b + trb.y;
    let xa = P.mach0.x * s_a;
    let xb = P.mach0.x * s_b;
    let vxa = P.mach0.x * om * c_a;
    let vxb = P.mach0.x * om * c_b;
    // Integrals over the piece of sin, cos, sin cos, cos^2, sin^2, t sin, t cos of the drive
    // angle (t from the piece's start).
    let i_s = -(c_b - c_a) / om;
    let i_c = (s_b - s_a) / om;
    let i_sc = 0.5 * (s_b * s_b - s_a * s_a) / om;
    let i_x = 0.5 * (s_b * c_b - s_a * c_a) / om;
    let i_cc = 0.5 * h + i_x;
    let i_ss = 0.5 * h - i_x;
    let n0 = pressed_n0();
    let ns = P.qs_n.x;
    let nc = P.qs_n.y;
    let sw = P.mach0.z;
    let cw = P.mach0.w;
    // N y' with N = N0 + NS sin + NC cos, y' = A_y omega (cos(psi) cos - sin(psi) sin).
    let ay_om = P.mach0.y * om;
    let ny = ay_om * (n0 * (cw * i_c - sw * i_s)
        + ns * (cw * i_sc - sw * i_ss) + nc * (cw * i_cc - sw * i_sc))
        + P.m_t * transient_hpp(-ay_om * sw, ay_om * cw, tra, trb, tm, om);
    if (fric == STICK) {
        s1[I_U] = s0[I_U] + (xb - xa);
        s1[I_VU] = vxb;
        // <F_t x' + N y'>: F* x' = m_t (x'' - g_u) x' integrates to m_t [x'^2 / 2 - g_u x].
        let fx = P.m_t * (0.5 * (vxb * vxb - vxa * vxa) - P.g_u * (xb - xa));
        s1[Q_DRIVE] = s0[Q_DRIVE] + (fx + ny);
        if (HAS_Q_FRICTION) {
            s1[Q_FRICTION] = s0[Q_FRICTION];
        }
    } else {
        // v_r = W0 + K0 t + WS sin + WC cos, integrated from v_r at the start.
        let k = slide_rates();
        let ws = k.z / om;
        let wc = -k.y / om;
        let w0 = (s0[I_VU] - vxa) - ws * s_a - wc * c_a;
        let vr_b = w0 + k.x * h + ws * s_b + wc * c_b;
        // The transient's force N_h = m h'' adds -f_s sigma (h' - h'(start)) to v_r.
        let fsg = P.f_s * sigma;
        s1[I_VU] = vr_b + vxb - fsg * dhv;
        s1[I_U] = s0[I_U] + (xb - xa) + w0 * h + 0.5 * k.x * h * h + ws * i_s + wc * i_c
            - fsg * (dh - tra.y * h);
        // F_t x' = -f_s sigma N x', x' = A_x omega cos.
        let fx = -fsg * (P.mach0.x * om * (n0 * i_c + ns * i_sc + nc * i_cc)
            + P.m_t * transient_hpp(0.0, P.mach0.x * om, tra, trb, tm, om));
        s1[Q_DRIVE] = s0[Q_DRIVE] + (fx + ny);
        if (HAS_Q_FRICTION) {
            // -F_t v_r = f_s sigma N v_r.
            let i_ts = -h * c_b / om + (s_b - s_a) / (om * om);
            let i_tc = h * s_b / om + (c_b - c_a) / (om * om);
            let nv = n0 * (w0 * h + 0.5 * k.x * h * h + ws * i_s + wc * i_c)
                + w0 * (ns * i_s + nc * i_c) + k.x * (ns * i_ts + nc * i_tc)
                + ns * (ws * i_ss + wc * i_sc) + nc * (ws * i_sc + wc * i_cc);
            // The transient's share: N_h with the periodic v_r, N_p with the transient's
            // v_r (int N_p h' by parts), and N_h with it (m int h'' (h' - h'_a)).
            let e1 = P.m_t * (w0 * dhv + k.x * (h * trb.y - dh)
                + transient_hpp(ws, wc, tra, trb, tm, om));
            let n_int = n0 * h + ns * i_s + nc * i_c;
            let nph = n0 * dh + (trb.x * (ns * s_b + nc * c_b) - tra.x * (ns * s_a + nc * c_a))
                - om * (ns * tm.y - nc * tm.x);
            let e2 = -fsg * (nph - tra.y * n_int);
            let e3 = -fsg * P.m_t * 0.5 * dhv * dhv;
            s1[Q_FRICTION] = s0[Q_FRICTION] + fsg * (nv + e1 + e2 + e3);
        }
    }
    // Contact dissipation d p'^2 with p' = -r' = -omega (RS cos - RC sin).
    if (HAS_Q_CONTACT) {
        let rs = P.qs.y;
        let rc = P.qs.z;
        // The transient adds 2 d int r_p' h' (by parts) and d int h'^2 = -(the change of
        // m h'^2 / 2 + c h^2 / 2).
        let cross = vp_b * trb.x - vp_a * tra.x + om * om * (rs * tm.x + rc * tm.y);
        let own = 0.5 * (P.m_t * (trb.y * trb.y - tra.y * tra.y)
            + P.c_tray * (trb.x * trb.x - tra.x * tra.x));
        s1[Q_CONTACT] = s0[Q_CONTACT]
            + P.d_tray * om * om * (rs * rs * i_cc - 2.0 * rs * rc * i_sc + rc * rc * i_ss)
            + (2.0 * P.d_tray * cross - own);
    }
}

/// The gross drive power int |F_t x' + N y'| over a pressed piece of length h (drive angle's
/// sin and cos s_a, c_a at its start; the transient's h, h' there in tra.xy): |P| has kinks
/// where P changes sign, so it is sampled, by the trapezoid rule on 16 sub-intervals per
/// cycle (at least 2), rotations for the drive angle and the transient. It only scales the
/// energy residual: a few per cent of it change no verdict.
fn pressed_gross(h: f32, s_a: f32, c_a: f32, tra: vec4<f32>) -> f32 {
    let om = TWO_PI * P.freq;
    let m = clamp(u32(ceil(16.0 * h * P.freq)), 2u, 32u);
    work += m;
    let dt = h / f32(m);
    let rd = vec2<f32>(cos(om * dt), sin(om * dt));
    var tr_on = CONTACT == 1u && transient_closed();
    let kap = P.c_tray / P.m_t;
    let sg = P.tr.z;
    let wd = P.tr.w;
    let rt = vec2<f32>(cos(P.tr.y * dt), sin(P.tr.y * dt));
    let decay = exp(P.tr.x * dt);
    let n0 = pressed_n0();
    let ax_om = P.mach0.x * om;
    let ay_om = P.mach0.y * om;
    let stuck = fric == STICK;
    let fsg = P.f_s * sigma;
    var sc = vec2<f32>(s_a, c_a);
    // The transient as h(s) = ex (h0 cos + b sin), h'(s) = ex (v0 cos - c sin) of wd s.
    let h0 = tra.x;
    let v0 = tra.y;
    let bh = (v0 + sg * h0) / wd;
    let ch = (sg * v0 + kap * h0) / wd;
    var ct = vec2<f32>(1.0, 0.0);
    var ex = 1.0;
    var sum = 0.0;
    for (var i = 0u; i <= m; i++) {
        var nh = 0.0;
        if (tr_on) {
            let hh = ex * (h0 * ct.x + bh * ct.y);
            let hv = ex * (v0 * ct.x - ch * ct.y);
            nh = -P.m_t * (2.0 * sg * hv + kap * hh);
        }
        let n = n0 + P.qs_n.x * sc.x + P.qs_n.y * sc.y + nh;
        let vx = ax_om * sc.y;
        let vy = ay_om * (P.mach0.w * sc.y - P.mach0.z * sc.x);
        var ft = -fsg * n;
        if (stuck) {
            ft = P.m_t * (-ax_om * om * sc.x - P.g_u);
        }
        let w = select(1.0, 0.5, i == 0u || i == m);
        sum += w * abs(ft * vx + n * vy);
        sc = vec2<f32>(sc.x * rd.x + sc.y * rd.y, sc.y * rd.x - sc.x * rd.y);
        ct = vec2<f32>(ct.x * rt.x - ct.y * rt.y, ct.y * rt.x + ct.x * rt.y);
        ex *= decay;
    }
    return sum * dt;
}

/// Integrals over a piece (s from 0 to H) of h sin and h cos of the drive angle (om s plus its
/// start), for a transient h'' + 2 sg h' + kap h = 0, from its values (h, h', sin, cos) at the
/// ends a and b: integrating by parts twice and using the ODE gives a 2x2 system whose
/// determinant (kap - om^2)^2 + (2 sg om)^2 is that of the periodic response.
fn transient_moments(a: vec4<f32>, b: vec4<f32>, kap: f32, sg: f32, om: f32) -> vec2<f32> {
    let hs = b.x * b.z - a.x * a.z;
    let hc = b.x * b.w - a.x * a.w;
    let vs = b.y * b.z - a.y * a.z;
    let vc = b.y * b.w - a.y * a.w;
    let r1 = om * hc - vs - 2.0 * sg * hs;
    let r2 = -vc - om * hs - 2.0 * sg * hc;
    let dd = kap - om * om;
    let ee = 2.0 * sg * om;
    let den = dd * dd + ee * ee;
    return vec2<f32>(dd * r1 + ee * r2, dd * r2 - ee * r1) / den;
}

/// int h'' Y over the piece for Y = ys sin + yc cos of the drive angle: by parts,
/// [h' Y] - [h Y'] + int h Y'' with Y'' = -om^2 Y (a, b, tm as in `transient_moments`).
fn transient_hpp(ys: f32, yc: f32, a: vec4<f32>, b: vec4<f32>, tm: vec2<f32>, om: f32) -> f32 {
    let hv = b.y * (ys * b.z + yc * b.w) - a.y * (ys * a.z + yc * a.w);
    let hy = b.x * (ys * b.w - yc * b.z) - a.x * (ys * a.w - yc * a.z);
    return hv - om * hy - om * om * (ys * tm.x + yc * tm.y);
}

/// The samples a piece that skipped grid points would have taken: the tray's extremes where
/// they fell inside it (exact values of the prescribed sinusoids; the grid samples them up to
/// (omega dt)^2 / 8 relative); in flight the apex of the gap where z' changed sign (z' is
/// monotone in such a piece, see `flight_skip`); pressed, the maxima of r and N. ta..tb: the
/// piece, times in the cycle; va, vb: z' at its ends.
fn skipped_samples(ta: f32, tb: f32, va: f32, vb: f32) {
    let fa = P.freq * ta;
    let fb = P.freq * tb;
    let om = TWO_PI * P.freq;
    let in_cycle = (flags & F_IN_CYCLE) != 0u;
    for (var k = 0u; k < 2u; k++) {
        // k = 0: at the maxima of sin(2 pi f t), of y and of the along-tray displacement;
        // k = 1: half a cycle later.
        let sg = select(1.0, -1.0, k == 1u);
        let half = 0.5 * f32(k);
        if (contains_phase(fa, fb, 0.25 + half)) {
            let x = sg * P.mach0.x;
            acc[A_X_LO] = min(acc[A_X_LO], x);
            acc[A_X_HI] = max(acc[A_X_HI], x);
            if (in_cycle) {
                acc[A_CX_LO] = min(acc[A_CX_LO], x);
                acc[A_CX_HI] = max(acc[A_CX_HI], x);
            }
        }
        if (contains_phase(fa, fb, P.fly.x + half)) {
            let y = sg * abs(P.mach0.y);
            acc[A_Y_LO] = min(acc[A_Y_LO], y);
            acc[A_Y_HI] = max(acc[A_Y_HI], y);
            if (in_cycle) {
                acc[A_CY_LO] = min(acc[A_CY_LO], y);
                acc[A_CY_HI] = max(acc[A_CY_HI], y);
            }
            // -y'' = omega^2 y.
            acc[A_MAX_NEG_AY] = max(acc[A_MAX_NEG_AY], om * om * y);
        }
        if (in_cycle && contains_phase(fa, fb, P.fly.y + half)) {
            let d = sg * P.fly.z;
            acc[A_CD_LO] = min(acc[A_CD_LO], d);
            acc[A_CD_HI] = max(acc[A_CD_HI], d);
        }
    }
    if (trial_qs) {
        // A pressed lump on its periodic response: the maxima of r and of N (with a ringing
        // transient the span was kept below the maxima so far).
        if (qs_quiet) {
            if (contains_phase(fa, fb, P.qs_n.z)) {
                acc[A_MAX_LIFT] = max(acc[A_MAX_LIFT], P.qs.x + P.qs.w);
            }
            acc[A_PEAK_N] = max(acc[A_PEAK_N], qs_n_first);
            if (contains_phase(fa, fb, P.qs_n.w)) {
                let n_amp = sqrt(P.qs_n.x * P.qs_n.x + P.qs_n.y * P.qs_n.y);
                acc[A_PEAK_N] = max(acc[A_PEAK_N], pressed_n0() + n_amp);
            }
        }
    } else if (va > 0.0 && vb < 0.0) {
        // The apex: one Newton step on z' = 0 from the secant estimate, kept inside the piece,
        // then z there raised to the vertex of its local parabola.
        var t = ta + (tb - ta) * va / (va - vb);
        let f0 = fly_gap(t);
        t = clamp(t - f0.y / f0.z, ta, tb);
        let f1 = fly_gap(t);
        var top = f0.x;
        if (f1.z < 0.0) {
            top = max(top, f1.x - 0.5 * f1.y * f1.y / f1.z);
        }
        acc[A_MAX_LIFT] = max(acc[A_MAX_LIFT], top);
    }
}

/// How far (in cycles, in (0, 1]) the phase fraction `off` (modulo 1) lies ahead of fa.
fn next_phase(fa: f32, off: f32) -> f32 {
    let d = off - fa;
    let r = d - floor(d);
    return select(r, 1.0, r <= 0.0);
}

/// Whether the cycle fraction `off` (taken modulo 1) falls in (fa, fb], 0 <= fa < fb <= 1.
fn contains_phase(fa: f32, fb: f32, off: f32) -> bool {
    let o = off - floor(off);
    return (o > fa && o <= fb) || (o + 1.0 > fa && o + 1.0 <= fb);
}

/// The gap of a lump in closed-form flight over the kinematic tray at time t of the cycle:
/// (z, z', z'') with z = w - y.
fn fly_gap(t: f32) -> vec3<f32> {
    let ph = P.freq * t;
    let ang = drive_angle(ph);
    let sn = sin(ang);
    let cs = cos(ang);
    let om = TWO_PI * P.freq;
    let sy = sn * P.mach0.w + cs * P.mach0.z;
    let cy = cs * P.mach0.w - sn * P.mach0.z;
    let f = flight_at(t);
    let z = f.x - P.mach0.y * sy;
    let vz = f.y - P.mach0.y * om * cy;
    let az = P.g_w + P.mach0.y * om * om * sy;
    return vec3<f32>(z, vz, az);
}

/// The next piece from (tau, s0): to the next grid point, mark or end of the cycle.
fn plan() {
    pc_n = 1u;
    pc_qs = false;
    let df = (P.cyc_frac_hi - a_hi) + (P.cyc_frac_lo - a_lo);
    let d = f32(i32(P.cyc_int) - i32(i_next)) + df;
    var t_next = P.period;
    var on_grid = d >= -MERGE && d <= MERGE;
    var cyc_end = d <= MERGE;
    if (d > MERGE) {
        t_next = (f32(i_next) + a_hi) * P.dt + a_lo * P.dt;
        on_grid = true;
    }
    var on_mark = false;
    let m = next_mark();
    if (m <= tau + time_tol()) {
        // A mark is due right here (e.g. just after an event piece ended next to it).
        rare = R_MARK_NOW;
        return;
    }
    if (CF && MACHINE == 0u && disp.skip != 0u && d > MERGE) {
        var extra = 0u;
        if ((flags & F_FLIGHT) != 0u && (disp.skip & SKIP_FLIGHT) != 0u) {
            extra = flight_skip(t_next, d, m);
        } else if ((disp.skip & SKIP_PRESSED) != 0u && fric != FREE && pressed()) {
            extra = pressed_skip(t_next, d, m);
            pc_qs = extra > 0u;
        }
        if (extra > 0u) {
            t_next = (f32(i_next + extra) + a_hi) * P.dt + a_lo * P.dt;
            pc_n = 1u + extra;
        }
    }
    if (m < 1.0e38) {
        if (abs(m - t_next) <= time_tol()) {
            t_next = m;
            on_mark = true;
        } else if (m < t_next) {
            t_next = m;
            on_mark = true;
            on_grid = false;
            cyc_end = false;
        }
    }
    t_piece = t_next;
    pc_grid = on_grid;
    pc_mark = on_mark;
    pc_end = cyc_end;
    h_piece = t_next - tau;
    if (h_piece > 0.0) {
        trial_req = h_piece;
    } else {
        rare = R_ZERO;
    }
}

/// The next trial of the event location, or the final one at the bracket's end lb.
fn loc_next() -> f32 {
    if (lb - la <= 1e-6 || lit >= 16u) {
        loc_final = true;
        return lb * h_piece;
    }
    var c = lb - lgb * (lb - la) / (lgb - lga);
    if (!(c > la && c < lb)) {
        c = 0.5 * (la + lb);
    }
    lc = c;
    return c * h_piece;
}

/// A machine with dynamics in closed-form flight: the lump's state at the trial end from its
/// lift-off state, relative to the tray state s1 that RK4 gave.
fn flight_fix_s1() {
    var y = 0.0;
    var vy = 0.0;
    if (MACHINE == 1u) {
        y = s1[I_M + 2u];
        vy = s1[I_M + 3u];
    } else {
        y = s1[I_M] * P.sb;
        vy = s1[I_M + 1u] * P.sb;
    }
    let f = flight_at(t_end);
    s1[I_R] = f.x - y;
    s1[I_RV] = f.y - vy;
    s1[I_U] = f.z;
    s1[I_VU] = f.w;
}

/// A lump in closed-form flight at time t of the cycle, from its lift-off state: absolute
/// (w, w') and (u, u').
fn flight_at(t: f32) -> vec4<f32> {
    let tf = f32(cyc - fl_k) * P.period + (t - fl_tau);
    return vec4<f32>(
        fl_w0 + tf * (fl_vw0 + 0.5 * P.g_w * tf),
        fl_vw0 + P.g_w * tf,
        fl_u0 + tf * (fl_vu0 + 0.5 * P.g_u * tf),
        fl_vu0 + P.g_u * tf
    );
}

/// The rare part of deciding an evaluation at s0 (k1, g0 and the aux are those of s0 in the
/// current mode): the first settle, the rigid checks. Returns true when the mode changed and
/// s0 must be evaluated again.
fn decide_rare() -> bool {
    if (pend == PD_INIT) {
        pend = PD_NONE;
        if (KMAX > 0u) {
            // Material placed on the tray moves with it (v_r = 0) unless given a velocity.
            settle_contact((flags & F_INIT_STUCK) != 0u);
        }
        return true;
    }
    var again = false;
    if (CONTACT == 2u) {
        if (pend == PD_SETTLE) {
            pend = PD_NONE;
            if (ax_pl) {
                halt(S_PAINLEVE);
            } else if (ax_n[0] < 0.0) {
                flags &= ~F_RIGID_CONTACT;
                fric = FREE;
                again = true;
            }
        }
        if (pend == PD_CHATTER) {
            pend = PD_NONE;
            let a_n = ax_n[0] / P.m_t;
            flags &= ~F_RIGID_CONTACT;
            fric = FREE;
            if (a_n > 0.0 && 2.0 * P.e * abs(td_vn) / ((1.0 - P.e) * a_n) < P.chatter_t) {
                // The chatter would run out: a plastic impact instead (counted at the touchdown),
                // and the rebounds it cuts off.
                count_chatter_tail(td_vn);
                copy_saved_s0();
                acc[A_IMP_FRIC] = saved_imp.x;
                acc[A_IMP_CONT] = saved_imp.y;
                acc[A_IMP_DRIVE] = saved_imp.z;
                if (!impact(0.0)) {
                    halt(S_PAINLEVE);
                } else {
                    plastic();
                }
            }
            // Otherwise a rebound: a new flight from here (sync_flight records it).
            again = true;
        }
    }
    return again;
}

// Rare work a lane waits for (`rare`): done in the rare phase of the main loop, which runs once
// per HOT_ITERS integration iterations for all lanes of a SIMD group.
const R_NONE: u32 = 0u;
/// An evaluation to decide: the first settle, the rigid Painleve/N < 0 and chatter checks.
const R_DECIDE: u32 = 1u;
/// A rigid touchdown (impact law).
const R_TOUCHDOWN: u32 = 2u;
/// A piece ended at a mark or at the cycle end (tau, grid already advanced).
const R_COMPLETE: u32 = 3u;
/// A piece of zero length: complete it.
const R_ZERO: u32 = 4u;
/// A mark is due right now.
const R_MARK_NOW: u32 = 5u;
/// The marks of the run's first instant.
const R_START: u32 = 6u;

var<private> rare: u32;
var<private> ready: bool;
var<private> trial_fly: bool;
/// The trial is a skipping piece of a pressed lump (its end from `pressed_patch_s1`).
var<private> trial_qs: bool;
/// The contact force at the first grid point of that piece (to first order from its start;
/// after a rigid landing no sample is taken before: the piece begins at the landing).
var<private> qs_n_first: f32;
/// Its transient is negligible (TR_EPS): the span samples r and N.
var<private> qs_quiet: bool;

/// s0 moves to the end of the trial: RK4's increment added with compensation, the coordinates
/// of a closed-form flight taken as they are (their compensation void).
fn accept_step() {
    let closed = trial_fly || trial_qs;
    if (MACHINE == 0u && closed) {
        // Only the lump moved (the stages were not used): s1 is s0 with its closed-form state.
        copy_s1_s0();
    } else {
        accept_comp();
    }
    if (trial_fly) {
        s0[I_U] = s1[I_U];
        s0[I_VU] = s1[I_VU];
        s0[I_R] = s1[I_R];
        s0[I_RV] = s1[I_RV];
    }
    if (KMAX > 0u && (closed || fric == STICK)) {
        cmp[I_U] = select(cmp[I_U], 0.0, closed);
        cmp[I_VU] = 0.0;
        cmp[I_R] = select(cmp[I_R], 0.0, closed);
        cmp[I_RV] = select(cmp[I_RV], 0.0, closed);
    }
}

/// One integration iteration: plan a piece if ready, then one whole trial in straight-line
/// code (RK4 stages, the end evaluation, what it means). An evaluation at s0 after a change of
/// mode is a trial of length 0. Straight-line stages keep their values out of loop-carried
/// variables (every store to one costs a masked read-modify-write on llvmpipe), and stages at
/// equal times share their sin/cos.
fn hot() {
    if (ready) {
        ready = false;
        if (steps >= disp.budget || work >= stop_at) {
            stop = true;
            flags |= F_K1_VALID;
            return;
        }
        plan();
    }
    if (rare != R_NONE) {
        return;
    }
    if (trial_req >= 0.0) {
        h_trial = trial_req;
        t_end = select(tau + trial_req, t_piece, !loc);
        trial_req = -1.0;
    }
    let ev = need_eval;
    let h = select(h_trial, 0.0, ev);
    let te = select(t_end, tau, ev);
    // A lump in closed-form flight needs no stages for itself: its end comes from the
    // lift-off state (over a kinematic tray rhs patches st).
    let fly = CF && (flags & F_FLIGHT) != 0u && !ev;
    trial_fly = fly;
    let qs = CF && MACHINE == 0u && pc_qs && !ev;
    trial_qs = qs;
    cf_patch = false;
    // Trials that would discard their RK4 stages do not run them: an evaluation at s0 (it
    // uses the end evaluation only), and over a kinematic tray a closed-form trial, whose
    // lump's end state comes from its closed form and whose quadratures come from it too
    // (pressed) or stay as they are (in flight their rates are exactly zero: RK4 added zeros).
    // Where the driver skips a branch that no lane takes (llvmpipe of Mesa 25; 22.3 runs every
    // branch masked), a SIMD group of such lanes skips three evaluations. Rows are
    // bit-identical to running them (SKIP_STAGES off).
    let lean_ok = (disp.skip & SKIP_STAGES) != 0u;
    let closed = CF && MACHINE == 0u && (fly || qs) && lean_ok;
    var pl = false;
    if (!(closed || (ev && lean_ok))) {
        rk_stage1(h);
        rhs(tau + 0.5 * h);
        pl = ax_pl;
        rk_stage2(h);
        rhs(tau + 0.5 * h);
        pl = pl || ax_pl;
        rk_stage3(h);
        rhs(te);
        pl = pl || ax_pl;
        rk_final(h);
    }
    if (CF && MACHINE != 0u && fly) {
        flight_fix_s1();
    }
    if (qs) {
        pressed_patch_s1(te);
    }
    if (ev || (closed && fly)) {
        copy_s0_st();
    } else {
        copy_s1_st();
    }
    cf_patch = MACHINE == 0u && fly;
    rhs(te);
    if (cf_patch) {
        copy_st_s1();
        cf_patch = false;
    }
    trial_pl = (pl && !fly) || ax_pl;
    events();
    need_eval = false;
    if (!ev) {
        end_of_trial();
    } else {
        // k1, g0 and the aux are now those of s0 in the current mode.
        copy_dv_k1();
        copy_gev_g0();
        var again = false;
        if (KMAX > 0u && pend == PD_STICK) {
            pend = select(PD_NONE, PD_SETTLE, settle_next);
            settle_next = false;
            // N_1 = max(0, ...) (MODEL.md 3): a contact closing at N_1 = 0 rounds either way.
            if (abs(ax_star) <= P.f_k * max(ax_n[0], 0.0)) {
                s0[I_VU] = ax_vx;
                cmp[I_VU] = 0.0;
            } else {
                fric = SLIDE;
                sigma = select(1.0, -1.0, ax_star > 0.0);
                again = true;
            }
        }
        if (again) {
            need_eval = true;
        } else if (pend != PD_NONE) {
            rare = R_DECIDE;
        } else {
            sync_flight();
            if ((flags & F_CYCLE_START) != 0u) {
                flags &= ~F_CYCLE_START;
                rare = R_START;
            } else {
                ready = true;
            }
        }
    }
}

/// The trial reached its end s1 (events there in gev).
fn end_of_trial() {
    if (!loc) {
        if (trial_pl) {
            halt(S_PAINLEVE);
            return;
        }
        if (nonfinite(sum_s1())) {
            halt(S_NONFINITE);
            return;
        }
        // The first event of the trial, by the linear estimate of its crossing.
        var best = 2.0;
        var bi = NEV;
        var now = false;
        var ga = 0.0;
        var gb = 0.0;
        for (var i = 0u; i < NEV; i++) {
            // Armed: clearly positive at the start (beyond the rounding noise of the end).
            var armed = g0[i] > gno[i];
            if (CONTACT == 2u && i == 0u && !rigid_contact()) {
                // Right after a rebound the gap is 0 and opening.
                armed = g0[0] > 0.0 || (g0[0] == 0.0 && k1[I_R] > 0.0);
            }
            var est = 2.0;
            var due_now = false;
            if (armed && gev[i] <= 0.0) {
                est = g0[i] / (g0[i] - gev[i]);
            } else if (CONTACT == 1u && i <= EV_FR && !armed && gev[i] < -gno[i]
                && gev[i] < g0[i] && events_here < 4u) {
                // A contact or friction function that starts on or past its boundary and
                // ends clearly past it: due now (e.g. another event of the same step was
                // located first; without this a layer can fall through the one below). Not
                // after several events at one point: a stick/slip pair on its boundary would
                // fire each other without end (the reference's repeat guard).
                est = 0.0;
                due_now = true;
            }
            if (est < best) {
                best = est;
                now = due_now;
                bi = i;
                ga = g0[i];
                gb = gev[i];
            }
        }
        if (bi != NEV) {
            // Locate the root of event bi (Illinois), re-integrating from s0.
            loc = true;
            loc_final = false;
            lbi = bi;
            if (now) {
                // Due now: the final trial is of length 0.
                loc_final = true;
                lb = 0.0;
                trial_req = 0.0;
                return;
            }
            la = 0.0;
            lga = ga;
            lb = 1.0;
            lgb = gb;
            lside = 0;
            lit = 0u;
            trial_req = loc_next();
            return;
        }
    } else if (!loc_final) {
        var gc = 0.0;
        for (var i = 0u; i < NEV; i++) {
            if (i == lbi) {
                gc = gev[i];
            }
        }
        if (gc > 0.0) {
            la = lc;
            lga = gc;
            if (lside == -1) {
                lgb *= 0.5;
            }
            lside = -1;
        } else {
            lb = lc;
            lgb = gc;
            if (lside == 1) {
                lga *= 0.5;
            }
            lside = 1;
        }
        lit += 1u;
        trial_req = loc_next();
        // A final trial to lb right after this one ended there would repeat it bit for bit:
        // this trial's end is the event point.
        if (!(loc_final && gc <= 0.0)) {
            return;
        }
        trial_req = -1.0;
    }
    // s0 moves to the trial's end: the piece's end (no event), or the located event's time
    // (aux at the new s0, mode before the event). One place for both: on llvmpipe every
    // statement costs every iteration, whatever the branch.
    let at_event = loc;
    let skipped = CF && MACHINE == 0u && (trial_fly || trial_qs) && pc_n > 1u;
    let ta = tau;
    let va = s0[I_RV];
    accept_step();
    let h = select(h_trial, lb * h_piece, at_event);
    if (!at_event) {
        copy_dv_k1();
        copy_gev_g0();
        // Constrained coordinates stay on their constraint.
        if (KMAX > 0u) {
            if (fric == STICK) {
                s0[I_VU] = ax_vx;
            }
            if (CONTACT == 2u && rigid_contact()) {
                s0[I_R] = 0.0;
                s0[I_RV] = 0.0;
                cmp[I_R] = 0.0;
                cmp[I_RV] = 0.0;
            }
        }
    }
    segment(h);
    if (skipped && started()) {
        skipped_samples(ta, select(t_piece, ta + h, at_event), va, s0[I_RV]);
    }
    if (!at_event) {
        reach_piece_end();
        if (pc_mark || pc_end) {
            rare = R_COMPLETE;
        } else {
            ready = true;
        }
        return;
    }
    tau += h;
    pass_grid_before(tau);
    pc_n = 1u;
    pc_qs = false;
    loc = false;
    loc_final = false;
    events_here += 1u;
    if (events_here > 1000u) {
        halt(S_NONFINITE);
        return;
    }
    if (CONTACT == 2u && lbi == 0u && !rigid_contact()) {
        rare = R_TOUCHDOWN;
        return;
    }
    transition(lbi);
    need_eval = true;
}

/// The rare phase of a lane: what `rare` asks for, then marks; ends ready or evaluating.
fn rare_phase() {
    need_eval = false;
    do_marks = false;
    at_start = false;
    var td = rare == R_TOUCHDOWN;
    if (rare == R_DECIDE) {
        if (decide_rare()) {
            need_eval = true;
        } else if ((status & S_DONE) == 0u) {
            sync_flight();
            if ((flags & F_CYCLE_START) != 0u) {
                flags &= ~F_CYCLE_START;
                do_marks = true;
                at_start = true;
            }
        }
    } else if (rare == R_COMPLETE || rare == R_ZERO) {
        if (rare == R_ZERO) {
            reach_piece_end();
        }
        do_marks = pc_mark || pc_end;
        at_start = pc_end;
        if (pc_end) {
            end_cycle();
        }
    } else if (rare == R_MARK_NOW) {
        do_marks = true;
    } else if (rare == R_START) {
        do_marks = true;
        at_start = true;
    }
    rare = R_NONE;
    if (do_marks && (status & S_DONE) == 0u) {
        marks(at_start);
        td = td || imp_td;
        imp_td = false;
    }
    if (td && (status & S_DONE) == 0u) {
        touchdown();
        need_eval = true;
    }
    if ((status & S_DONE) != 0u) {
        return;
    }
    if (!need_eval) {
        ready = true;
    }
}

var<private> stop: bool;
var<private> stop_at: u32;

@compute @workgroup_size(WG_SIZE)
fn integrate(@builtin(global_invocation_id) gid: vec3<u32>) {
    idx = gid.x;
    if (idx >= disp.n) {
        return;
    }
    P = params[idx];
    load();
    if ((status & S_DONE) != 0u) {
        return;
    }
    pend = PD_NONE;
    if ((flags & F_NEED_SETTLE) != 0u) {
        flags &= ~F_NEED_SETTLE;
        pend = PD_INIT;
    }
    // A run starts with an evaluation at s0; a lane that stopped ready to plan resumes with the
    // k1 and g0 it kept (below), so a run resumes bit for bit where a submission stopped.
    need_eval = true;
    settle_next = false;
    cf_patch = false;
    trial_pl = false;
    trial_req = -1.0;
    loc = false;
    loc_final = false;
    imp_td = false;
    rare = R_NONE;
    ready = false;
    if ((flags & F_K1_VALID) != 0u) {
        // Stopped where it was ready to plan: k1 and g0 are those it had (an evaluation at s0
        // would not repeat them bit for bit: after a compensated step s0 is not where they
        // were taken, and after a cycle end neither is the time).
        flags &= ~F_K1_VALID;
        load_k1();
        load_g0();
        need_eval = false;
        ready = true;
    }
    steps = 0u;
    work = 0u;
    stop = false;
    // llvmpipe ends an invocation's loops after 65,535 iterations in all; the host sets a
    // limit below that on software adapters (0 = none). A lane stops only where it is ready
    // to plan a piece, which is never more than STRETCH iterations away.
    let limit = select(disp.work_limit, 0xffffffffu, disp.work_limit == 0u);
    stop_at = select(0u, limit - STRETCH * WORK_ITER, limit > STRETCH * WORK_ITER);
    // Tests stand in for that limiter where the driver has none (cut_after, 0 = never).
    let cut_at = select(0xffffffffu, disp.cut_after, disp.cut_after != 0u);
    loop {
        if ((status & S_DONE) != 0u || stop || work >= cut_at) {
            break;
        }
        // The hot loop: integration only. A lane that needs rare work leaves it and waits;
        // the loop ends when every lane waits or after hot_iters iterations.
        var it = 0u;
        loop {
            if (rare != R_NONE || stop || (status & S_DONE) != 0u || it >= disp.hot_iters
                || work >= cut_at) {
                break;
            }
            it += 1u;
            work += WORK_ITER;
            hot();
        }
        work += WORK_ITER;
        if (rare != R_NONE && (status & S_DONE) == 0u) {
            rare_phase();
        }
    }
    if (!stop && (status & S_DONE) == 0u) {
        // The loop ended neither at a stop nor at the end: the adapter's loop limiter cut it.
        status |= S_CUT;
        atomicMax(&progress[3], idx + 1u);
    }
    store();
    if ((status & S_DONE) == 0u) {
        atomicAdd(&progress[0], 1u);
    }
    let lo = atomicAdd(&progress[1], steps);
    if (lo + steps < lo) {
        atomicAdd(&progress[2], 1u);
    }
}
