// shaders/layout.wgsl: the layout of the integrator's data and its parameters: the
// host-shared structs, the bindings, the private state of an invocation, and `load`/`store`
// between the storage state and the private one.
//
// Host-shared structs (layout checked by tests/gpu.rs against src/gpu/layout.rs):
//   `Params`   <-> `GpuParams`,   `State` <-> `GpuState`,   `Dispatch` <-> `GpuDispatch`.
// The private state is packed per variant: the generated header (src/gpu/shaders.rs,
// `Variant::header`) gives the offsets I_*, Q_*, NS and the storage slots SL_*.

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
    mid_k: u32,
    poincare_k: u32,
    fly: vec4<f32>,
    qs: vec4<f32>,
    qs_n: vec4<f32>,
    tr: vec4<f32>,
}

/// Mirror of src/gpu/layout.rs `GpuState`.
struct State {
    y: array<f32, 48>,
    phase: array<u32, 16>,
    acc: array<f32, 60>,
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
    // Read only by the test-only shaders/cut_hook.wgsl.
    cut_after: u32,
    // Cycle at whose start every lane stops, ready (0: none): run.lyapunov's pauses.
    pause_cycle: u32,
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
