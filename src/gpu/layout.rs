//! Host-shared structs, laid out exactly as `shaders/layout.wgsl` reads them (checked against
//! naga's `Layouter` in tests/gpu.rs): `#[repr(C)]`, `Pod`, 32-bit scalars and vec4 only,
//! explicit padding. Index tables for the arrays inside them are emitted into the shader header
//! from here (see [`crate::gpu::shaders::Variant::header`]), so the two sides never drift.

use bytemuck::{Pod, Zeroable};

/// The most layers (mirror of [`crate::model::MAX_LAYERS`]).
pub const MAX_LAYERS: usize = crate::model::MAX_LAYERS;
/// Slots of the fixed state vector [`GpuState::y`].
pub const STATE_SLOTS: usize = 48;
/// Slots of [`GpuState::acc`].
pub const ACC_SLOTS: usize = 60;
/// Slots of [`GpuState::g0`] (event functions: two per layer and five more).
pub const EV_SLOTS: usize = 40;
/// The value that stands for an empty range's `lo` (and minus it for `hi`) in f32.
pub const EMPTY: f32 = 3.4e38;

/// Fixed slots of [`GpuState::y`] (the shader maps its packed state onto these).
pub mod slot {
    /// Machine coordinates (one_mass x, x', y, y'; two_mass s1, s1', s2, s2').
    pub const M: usize = 0;
    /// Magnetic flux.
    pub const PHI: usize = 4;
    /// Along-tray position of the material relative to the current cycle's start.
    pub const U: usize = 5;
    /// Along-tray velocity (absolute).
    pub const VU: usize = 6;
    /// Layer j position relative to the tray, w_j - y.
    pub const R: usize = 7;
    /// Layer j velocity relative to the tray, w_j' - y'.
    pub const RV: usize = R + super::MAX_LAYERS;
    /// Quadratures of the current cycle (see [`quad`]).
    pub const Q: usize = RV + super::MAX_LAYERS;
}

/// Quadratures (running integrals) in the order of their slots.
pub mod quad {
    /// Mechanical drive input.
    pub const DRIVE: usize = 0;
    /// Machine damping.
    pub const DAMPING: usize = 1;
    /// Sliding friction.
    pub const FRICTION: usize = 2;
    /// Compliant contact.
    pub const CONTACT: usize = 3;
    /// Air drag.
    pub const DRAG: usize = 4;
    /// Electrical input U i.
    pub const ELECTRICAL: usize = 5;
    /// Copper loss.
    pub const COPPER: usize = 6;
    /// The gross drive power |P_in|: the scale of the energy residual.
    pub const DRIVE_ABS: usize = 7;
    /// Number of quadratures.
    pub const N: usize = 8;
}

/// Names and indices of the accumulators in [`GpuState::acc`] (emitted as `A_<NAME>` into
/// the shader header).
pub const ACC: &[(&str, usize)] = &[
    ("X_LO", 0),
    ("X_HI", 1),
    ("Y_LO", 2),
    ("Y_HI", 3),
    ("S_LO", 4),
    ("S_HI", 5),
    ("CX_LO", 6),
    ("CX_HI", 7),
    ("CY_LO", 8),
    ("CY_HI", 9),
    ("CD_LO", 10),
    ("CD_HI", 11),
    ("SUM_X", 12),
    ("SUM_Y", 13),
    ("SUM_DIR", 14),
    ("DA_LO", 15),
    ("DA_HI", 16),
    ("MAX_NEG_AY", 17),
    ("MAX_LIFT", 18),
    ("PEAK_N", 19),
    ("PHI_MAX", 20),
    ("FL_C", 21),
    ("SL_C", 22),
    ("ST_C", 23),
    ("FL_W", 24),
    ("SL_W", 25),
    ("ST_W", 26),
    ("IMP_FRIC", 27),
    ("IMP_CONT", 28),
    ("IMP_DRIVE", 29),
    ("IMPULSE_WORK", 30),
    ("U0_HI", 31),
    ("U0_LO", 32),
    ("E_START", 33),
    ("WM_START", 34),
    ("E_END", 35),
    ("WM_END", 36),
    ("UE_HI", 37),
    ("UE_LO", 38),
    ("QW", 39), // 8 slots: window totals of the quadratures, in `quad` order
    // The scale of the impact rule on a machine with dynamics: the tray's range over the
    // running cycle and the amplitude of the last whole one (-1: none yet), over the whole run.
    ("TD_X_LO", 47),
    ("TD_X_HI", 48),
    ("TD_Y_LO", 49),
    ("TD_Y_HI", 50),
    ("TD_AMP", 51),
    // Impacts counted at the window's last cycle boundary.
    ("IMP_LAST", 52),
    // The window's first half, taken at the mid boundary (MODEL.md section 8, "Settled"): u
    // there (two floats), the per-cycle amplitude sums and the whole cycles so far (0: not
    // taken).
    ("UM_HI", 53),
    ("UM_LO", 54),
    ("SX_MID", 55),
    ("SY_MID", 56),
    ("NC_MID", 57),
];

/// Index of accumulator `name` in [`GpuState::acc`].
pub const fn acc(name: &str) -> usize {
    let mut i = 0;
    while i < ACC.len() {
        if const_eq(ACC[i].0, name) {
            return ACC[i].1;
        }
        i += 1;
    }
    panic!("unknown accumulator")
}

const fn const_eq(a: &str, b: &str) -> bool {
    let (a, b) = (a.as_bytes(), b.as_bytes());
    if a.len() != b.len() {
        return false;
    }
    let mut i = 0;
    while i < a.len() {
        if a[i] != b[i] {
            return false;
        }
        i += 1;
    }
    true
}

const _: () = assert!(acc("QW") + quad::N <= ACC_SLOTS);
const _: () = assert!(slot::Q + quad::N <= STATE_SLOTS);

/// Bits of [`GpuState::flags`] (emitted as `F_<NAME>`).
pub const FLAGS: &[(&str, u32)] = &[
    ("STARTED", 1 << 0),
    ("SETTLE_DONE", 1 << 1),
    ("IMPULSE_DONE", 1 << 2),
    ("IN_CYCLE", 1 << 3),
    ("RIGID_CONTACT", 1 << 4),
    ("FLUX_BLOCKED", 1 << 5),
    ("FLIGHT", 1 << 6),
    ("NEED_SETTLE", 1 << 7),
    ("CYCLE_START", 1 << 8),
    ("INIT_STUCK", 1 << 9),
    // Stopped ready to plan: k1 and g0 are kept in the state, not evaluated again.
    ("K1_VALID", 1 << 10),
];

/// Bits of [`GpuState::status`] (emitted as `S_<NAME>`).
pub const STATUS: &[(&str, u32)] = &[
    ("DONE", 1 << 0),
    ("GAP_CLOSED", 1 << 1),
    ("NONFINITE", 1 << 2),
    ("PAINLEVE", 1 << 3),
    // The adapter's loop limiter ended a submission early (a bug in the work estimate).
    ("CUT", 1 << 4),
];

/// Value of a named bit in one of the tables above.
pub const fn bit(table: &[(&str, u32)], name: &str) -> u32 {
    let mut i = 0;
    while i < table.len() {
        if const_eq(table[i].0, name) {
            return table[i].1;
        }
        i += 1;
    }
    panic!("unknown bit")
}

/// Per-instance constants: WGSL `Params` in shaders/layout.wgsl (storage, read-only).
///
/// Machine block `mach0`/`mach1` by kind: kinematic `(ax, ay, sin psi, cos psi)`; one_mass
/// `(m, c_x_pos, c_x_neg, n_x)`, `(c_y_pos, c_y_neg, n_y, 0)`; two_mass `(m1, m2, c, n)`,
/// `(c1, n1, c2, n2)`. Drive `drv`: force `(F0, 0, 0, 0)`; electromagnetic `(b, c0, k, delta)`.
/// Times of marks are given as (cycle index, seconds after that cycle's start).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, Pod, Zeroable)]
pub struct GpuParams {
    /// Nominal step, s.
    pub dt: f32,
    /// Excitation frequency, Hz.
    pub freq: f32,
    /// One cycle 1/f, s.
    pub period: f32,
    /// Whole steps in a cycle, floor(1/(f dt)).
    pub cyc_int: u32,
    /// Fraction of a step by which a cycle exceeds `cyc_int` steps (high part).
    pub cyc_frac_hi: f32,
    /// Low part of the same (two-float).
    pub cyc_frac_lo: f32,
    /// Layers K (0 = no material).
    pub layers: u32,
    /// Largest period searched.
    pub period_max: u32,
    /// Window start: cycle.
    pub settle_k: u32,
    /// Window start: time into that cycle, s.
    pub settle_tau: f32,
    /// End of the run: cycle.
    pub end_k: u32,
    /// End of the run: time into that cycle, s.
    pub end_tau: f32,
    /// Impulse: cycle.
    pub imp_k: u32,
    /// Impulse: time into that cycle, s.
    pub imp_tau: f32,
    /// Impulse J, N s.
    pub imp_j: f32,
    /// 1 when there is an impulse.
    pub has_imp: u32,
    /// sin beta.
    pub sb: f32,
    /// cos beta.
    pub cb: f32,
    /// Gravity along the tray.
    pub g_u: f32,
    /// Gravity normal to the tray.
    pub g_w: f32,
    /// Machine constants (see the struct doc).
    pub mach0: [f32; 4],
    /// Machine constants (see the struct doc).
    pub mach1: [f32; 4],
    /// Drive constants (see the struct doc).
    pub drv: [f32; 4],
    /// Material mass m_t.
    pub m_t: f32,
    /// Layer mass m_t / K.
    pub m_l: f32,
    /// Contact stiffness at the tray.
    pub c_tray: f32,
    /// Contact damping at the tray.
    pub d_tray: f32,
    /// Stiffness between layers.
    pub c_layer: f32,
    /// Damping between layers.
    pub d_layer: f32,
    /// Restitution (rigid).
    pub e: f32,
    /// Static friction f_k.
    pub f_k: f32,
    /// Sliding friction f_s.
    pub f_s: f32,
    /// Drag per layer kappa / K.
    pub kappa_l: f32,
    /// Inverse effective mass at the bottom contact, (t, t).
    pub w00: f32,
    /// Inverse effective mass at the bottom contact, (t, n) = (n, t).
    pub w01: f32,
    /// Inverse effective mass at the bottom contact, (n, n).
    pub w11: f32,
    /// Chatter-to-plastic threshold on the remaining chatter time, s.
    pub chatter_t: f32,
    /// The cycle boundary that splits the window into halves (0: none), see
    /// [`crate::metrics::mid_boundary`].
    pub mid_k: u32,
    /// Poincare points kept for the side table (`run.poincare`; 0: none), in the lane's ring
    /// after its impact marks.
    pub poincare_k: u32,
    /// A kinematic tray under a flying lump (cycle fractions of the drive phase): y's maximum,
    /// the maximum of the along-tray displacement, that displacement's amplitude (m), and the
    /// half-width around y's maximum of the arc where the gap's curvature z'' = g_w - y'' is
    /// positive (< 0: none, throw number <= 1).
    pub fly: [f32; 4],
    /// A lump pressed on a kinematic tray, the periodic response of a compliant contact:
    /// the gap r = w - y = R0 + RS sin(2 pi f t) + RC cos(2 pi f t), as (R0, RS, RC,
    /// sqrt(RS^2 + RC^2)) (m); all 0 for a rigid contact.
    pub qs: [f32; 4],
    /// Its contact force N = -m_t g_w + NS sin + NC cos (N = -c r - d r', or m_t (y'' - g_w)
    /// for a rigid contact), as (NS, NC) (N), and the cycle fractions of the maxima of r and N.
    pub qs_n: [f32; 4],
    /// Its transient h = r - r_p (h'' + 2 sigma h' + kappa h = 0) as RK4 steps of dt carry it:
    /// (ln rho / dt, theta / dt, sigma, omega_d) with rho e^(i theta) = R(mu dt), R RK4's
    /// polynomial and mu = -sigma + i omega_d; all 0 unless underdamped and RK4-stable.
    pub tr: [f32; 4],
}

/// Everything an instance carries between submissions, and its accumulators: WGSL `State`
/// in shaders/layout.wgsl (storage, read-write).
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct GpuState {
    /// Integrated state in the fixed slots of [`slot`].
    pub y: [f32; STATE_SLOTS],
    /// Compliant contact phase per layer: 0 open, 1 pressing, 2 clamped.
    pub phase: [u32; MAX_LAYERS],
    /// Window accumulators, see [`ACC`].
    pub acc: [f32; ACC_SLOTS],
    /// Current cycle index.
    pub cyc: u32,
    /// Index of the next grid point in this cycle.
    pub i_next: u32,
    /// Time into the current cycle, s.
    pub tau: f32,
    /// Offset of this cycle's first grid point, in steps (high part).
    pub a_hi: f32,
    /// Low part of the same.
    pub a_lo: f32,
    /// Mode and progress bits, see [`FLAGS`].
    pub flags: u32,
    /// Stop and completion bits, see [`STATUS`].
    pub status: u32,
    /// Friction: 0 free, 1 stick, 2 slide.
    pub fric: u32,
    /// Sliding direction sign(v_r), +-1.
    pub sigma: f32,
    /// Side of the bilinear x kink, +-1.
    pub kink_x: f32,
    /// Side of the bilinear y kink, +-1.
    pub kink_y: f32,
    /// Sum of u over completed cycles (high part).
    pub u_hi: f32,
    /// Low part of the same.
    pub u_lo: f32,
    /// Ballistic flight: cycle of lift-off.
    pub fl_k: u32,
    /// Ballistic flight: time into that cycle.
    pub fl_tau: f32,
    /// Ballistic flight: absolute w at lift-off.
    pub fl_w0: f32,
    /// Ballistic flight: absolute w' at lift-off.
    pub fl_vw0: f32,
    /// Ballistic flight: u at lift-off relative to the current cycle start.
    pub fl_u0: f32,
    /// Ballistic flight: u' at lift-off.
    pub fl_vu0: f32,
    /// Touchdowns of the bottom layer in the window.
    pub impacts: u32,
    /// Whole cycles in the window.
    pub n_cycles: u32,
    /// Poincare points taken.
    pub n_points: u32,
    /// Compensation of the integrated state (in the shader's packed order): the low-order
    /// part each step's f32 update lost (Kahan), carried so the rounding does not accumulate.
    pub comp: [f32; STATE_SLOTS],
    /// Events located since the last completed piece (a submission may end between two).
    pub events_here: u32,
    /// Pieces (grid steps, or flights over several) completed since the start.
    pub pieces: u32,
    /// The rhs at s0 of a lane that stopped ready to plan (in the shader's packed order), see
    /// `K1_VALID`.
    pub k1: [f32; STATE_SLOTS],
    /// Its event functions at s0, see `K1_VALID`.
    pub g0: [f32; EV_SLOTS],
}

/// `GpuDispatch::skip`: flights over a kinematic tray skip grid points where the gap cannot close.
pub const SKIP_FLIGHT: u32 = 1;
/// `GpuDispatch::skip`: a lump pressed on a kinematic tray skips grid points (a compliant one
/// with its contact's transient in closed form, or, overdamped, once that has died out).
pub const SKIP_PRESSED: u32 = 2;
/// `GpuDispatch::skip`: a trial that would discard its RK4 stages does not run them: an
/// evaluation at s0, and a closed-form trial over a kinematic tray (flight or pressed). Rows
/// are bit-identical either way.
pub const SKIP_STAGES: u32 = 4;

/// One submission: WGSL `Dispatch` in shaders/layout.wgsl (uniform).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, Pod, Zeroable)]
pub struct GpuDispatch {
    /// Instances in this chunk (the shader returns for index >= n).
    pub n: u32,
    /// Grid steps each instance may take in this submission.
    pub budget: u32,
    /// f32 words per instance in the Poincare buffer.
    pub ring_stride: u32,
    /// Largest period searched over the chunk (lags kept).
    pub ring_lags: u32,
    /// Loop-iteration budget of one invocation (llvmpipe's limit; 0 = none).
    pub work_limit: u32,
    /// Integration iterations between two rare phases (marks, cycle ends, rigid impacts).
    pub hot_iters: u32,
    /// Always 0, but unknown to the shader compiler: it keeps compensated sums (Kahan, two-sum)
    /// from being simplified away by the algebraic optimisations of fast-math compilers.
    pub opaque_zero: u32,
    /// Which work may be skipped (tests compare with doing it): bit 0 grid points of a lump
    /// in closed-form flight over a kinematic tray, bit 1 those of a lump pressed on one, bit 2
    /// RK4 stages that a trial would discard; see [`SKIP_FLIGHT`], [`SKIP_PRESSED`]
    /// and [`SKIP_STAGES`].
    pub skip: u32,
    /// Work (as `work_limit` counts it) after which an invocation abandons its loops where it
    /// is, as the loop limiter of Mesa 22.3's llvmpipe does (0: never). Tests use it to cut
    /// submissions on drivers without such a limiter: the chunk must be rerun, rows unchanged.
    pub cut_after: u32,
    /// Cycle at whose start every lane stops, ready to plan (0: none): the pauses of
    /// `run.lyapunov`, where the host pulls each twin back (src/gpu/lyapunov.rs).
    pub pause_cycle: u32,
    /// Padding.
    pub _pad1: u32,
    /// Padding.
    pub _pad2: u32,
}

const _: () = {
    use std::mem::{offset_of, size_of};
    assert!(size_of::<GpuParams>() == 256);
    assert!(offset_of!(GpuParams, mach0) == 80);
    assert!(offset_of!(GpuParams, drv) == 112);
    assert!(offset_of!(GpuParams, m_t) == 128);
    assert!(offset_of!(GpuParams, chatter_t) == 180);
    assert!(
        size_of::<GpuState>() == 4 * (3 * STATE_SLOTS + MAX_LAYERS + ACC_SLOTS + 24 + EV_SLOTS)
    );
    assert!(offset_of!(GpuState, phase) == 4 * STATE_SLOTS);
    assert!(offset_of!(GpuState, acc) == 4 * (STATE_SLOTS + MAX_LAYERS));
    assert!(offset_of!(GpuState, cyc) == 4 * (STATE_SLOTS + MAX_LAYERS + ACC_SLOTS));
    assert!(size_of::<GpuDispatch>() == 48);
};

/// One host-shared struct: its WGSL name, its size, and (member, offset) pairs, in bytes.
pub type StructOffsets = (&'static str, usize, Vec<(&'static str, usize)>);

/// Field offsets (bytes) of the host-shared structs, by WGSL struct and member name, for the
/// naga layout test.
pub fn field_offsets() -> Vec<StructOffsets> {
    use std::mem::{offset_of, size_of};
    macro_rules! fields {
        ($t:ty; $($f:ident),*) => { vec![$((stringify!($f), offset_of!($t, $f))),*] };
    }
    vec![
        (
            "Params",
            size_of::<GpuParams>(),
            fields!(GpuParams; dt, freq, period, cyc_int, cyc_frac_hi, cyc_frac_lo, layers,
                period_max, settle_k, settle_tau, end_k, end_tau, imp_k, imp_tau, imp_j, has_imp,
                sb, cb, g_u, g_w, mach0, mach1, drv, m_t, m_l, c_tray, d_tray, c_layer, d_layer,
                e, f_k, f_s, kappa_l, w00, w01, w11, chatter_t, mid_k, poincare_k, fly, qs, qs_n, tr),
        ),
        (
            "State",
            size_of::<GpuState>(),
            fields!(GpuState; y, phase, acc, cyc, i_next, tau, a_hi, a_lo, flags, status, fric,
                sigma, kink_x, kink_y, u_hi, u_lo, fl_k, fl_tau, fl_w0, fl_vw0, fl_u0, fl_vu0,
                impacts, n_cycles, n_points, comp, events_here, pieces, k1, g0),
        ),
        (
            "Dispatch",
            size_of::<GpuDispatch>(),
            fields!(GpuDispatch; n, budget, ring_stride, ring_lags, work_limit, hot_iters, opaque_zero, skip,
                cut_after, pause_cycle, _pad1, _pad2),
        ),
    ]
}
