//! Metric names, units and CSV columns (MODEL.md section 4): the one definition both backends
//! fill and every sink writes.

/// Operating regime of the material's bottom layer over the window.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Regime {
    /// Flight and slide fractions <= 1e-3.
    Stick,
    /// Flight fraction <= 1e-3.
    Slide,
    /// Periodic hopping (period > 0).
    Hop,
    /// Neither periodic nor in contact, with settled statistics: quasi-periodic or chaotic.
    Aperiodic,
    /// Neither periodic nor in contact, and the window's two halves differ (MODEL.md section
    /// 8, "Settled"): a transient that has not died; lengthen the settling.
    Unsettled,
    /// The instance stopped early (gap_closed, nonfinite, painleve): see `stop_time`.
    Stopped,
}

/// Sense of transport.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Direction {
    /// transport_speed / (A_ref omega) > 1e-3.
    Forward,
    /// transport_speed / (A_ref omega) < -1e-3.
    Reverse,
    /// Otherwise.
    InPlace,
}

impl Regime {
    /// Every regime.
    pub const ALL: [Regime; 6] = [
        Regime::Stick,
        Regime::Slide,
        Regime::Hop,
        Regime::Aperiodic,
        Regime::Unsettled,
        Regime::Stopped,
    ];
    /// CSV spelling.
    pub fn as_str(&self) -> &'static str {
        match self {
            Regime::Stick => "stick",
            Regime::Slide => "slide",
            Regime::Hop => "hop",
            Regime::Aperiodic => "aperiodic",
            Regime::Unsettled => "unsettled",
            Regime::Stopped => "stopped",
        }
    }
}

impl Direction {
    /// Every direction.
    pub const ALL: [Direction; 3] = [Direction::Forward, Direction::Reverse, Direction::InPlace];
    /// CSV spelling.
    pub fn as_str(&self) -> &'static str {
        match self {
            Direction::Forward => "forward",
            Direction::Reverse => "reverse",
            Direction::InPlace => "in_place",
        }
    }
}

/// A Poincare point at a cycle boundary t = n/f (MODEL.md section 8, "Poincare samples"): a
/// row of the side table `<csv>.poincare.csv`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PoincarePoint {
    /// The boundary's cycle index n.
    pub cycle: u64,
    /// w_1 - y, m (NaN without material).
    pub gap: f64,
    /// u' - x', m/s (NaN without material).
    pub slip: f64,
    /// The machine's coordinate: y (kinematic, one_mass) or s1 (two_mass), m.
    pub machine: f64,
    /// Its velocity, m/s.
    pub machine_velocity: f64,
}

/// Columns of `<csv>.poincare.csv` after `instance`, with their units.
pub const POINCARE_COLUMNS: &[(&str, &str)] = &[
    ("cycle", "-"),
    ("w1_minus_y", "m"),
    ("vu_minus_vx", "m/s"),
    ("machine", "m"),
    ("machine_velocity", "m/s"),
];

/// One attractor of a point (MODEL.md section 8, "Basins"): the members of `[basins]` that
/// reached it, grouped by [`crate::analysis::basins::group`]; a row of `<csv>.attractors.csv`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Attractor {
    /// Mean transport speed of its members, m/s (NaN for the members that stopped).
    pub transport_speed: f64,
    /// Its period, cycles (0: none found).
    pub period: u32,
    /// Its regime (`stopped` or `unsettled` for the members that reached no attractor).
    pub regime: Option<Regime>,
    /// Mean amp_x_cycle and amp_y_cycle of its members, m.
    pub amp_x_cycle: f64,
    /// See `amp_x_cycle`.
    pub amp_y_cycle: f64,
    /// Members (random initial states) that reached it.
    pub states: u32,
    /// states / N: the share of the point's random initial states in its basin.
    pub share: f64,
}

/// Columns of `<csv>.attractors.csv` after `instance`, with their units.
pub const ATTRACTOR_COLUMNS: &[(&str, &str)] = &[
    ("attractor", "-"),
    ("states", "-"),
    ("share", "1"),
    ("transport_speed", "m/s"),
    ("period", "cycles"),
    ("regime", "-"),
    ("amp_x_cycle", "m"),
    ("amp_y_cycle", "m"),
];

/// One CSV cell of a metric.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Cell {
    /// A real number (NaN where it does not apply).
    Real(f64),
    /// A count or integer code.
    Int(u32),
    /// A flag (0/1).
    Flag(bool),
    /// A category (None writes NaN).
    Text(Option<&'static str>),
}

macro_rules! metrics {
    ($( $name:ident : $ty:ty, $unit:literal, $doc:literal; )*) => {
        /// Every metric of one instance, in CSV column order.
        #[derive(Clone, Debug, PartialEq)]
        pub struct Metrics {
            $( #[doc = $doc] pub $name: $ty, )*
            /// `run.poincare = K`: the last K Poincare points of the run (not a column: the
            /// side table `<csv>.poincare.csv`), oldest first.
            pub poincare: Vec<PoincarePoint>,
            /// `[basins] states = N`: every attractor the N random initial states reached
            /// (not a column: the side table `<csv>.attractors.csv`), largest basin first.
            pub attractor_list: Vec<Attractor>,
        }

        /// Name, unit and meaning of every metric column, in order.
        pub const METRIC_COLUMNS: &[(&str, &str, &str)] = &[ $( (stringify!($name), $unit, $doc), )* ];

        impl Metrics {
            /// The cells in [`METRIC_COLUMNS`] order.
            pub fn cells(&self) -> Vec<Cell> {
                vec![ $( ToCell::cell(&self.$name), )* ]
            }

            /// Each cell in [`METRIC_COLUMNS`] order to `f` (a sink's row: no allocation).
            pub fn each_cell(&self, mut f: impl FnMut(Cell)) {
                $( f(ToCell::cell(&self.$name)); )*
            }

            /// Set column `k` (in [`METRIC_COLUMNS`] order) from a cell of its own kind (a
            /// category by its CSV spelling); false when the kind or the spelling does not fit.
            pub fn set_cell(&mut self, k: usize, c: Cell) -> bool {
                let mut i = 0;
                $(
                    if i == k {
                        return ToCell::set(&mut self.$name, c);
                    }
                    i += 1;
                )*
                let _ = i;
                false
            }
        }
    };
}

trait ToCell: Sized {
    fn cell(&self) -> Cell;
    fn set(&mut self, c: Cell) -> bool;
}
impl ToCell for f64 {
    fn cell(&self) -> Cell {
        Cell::Real(*self)
    }
    fn set(&mut self, c: Cell) -> bool {
        matches!(c, Cell::Real(v) if { *self = v; true })
    }
}
impl ToCell for u32 {
    fn cell(&self) -> Cell {
        Cell::Int(*self)
    }
    fn set(&mut self, c: Cell) -> bool {
        matches!(c, Cell::Int(v) if { *self = v; true })
    }
}
impl ToCell for bool {
    fn cell(&self) -> Cell {
        Cell::Flag(*self)
    }
    fn set(&mut self, c: Cell) -> bool {
        matches!(c, Cell::Flag(v) if { *self = v; true })
    }
}
impl ToCell for Option<Regime> {
    fn cell(&self) -> Cell {
        Cell::Text(self.map(|r| r.as_str()))
    }
    fn set(&mut self, c: Cell) -> bool {
        match c {
            Cell::Text(None) => *self = None,
            Cell::Text(Some(t)) => match Regime::ALL.iter().find(|r| r.as_str() == t) {
                Some(r) => *self = Some(*r),
                None => return false,
            },
            _ => return false,
        }
        true
    }
}
impl ToCell for Option<Direction> {
    fn cell(&self) -> Cell {
        Cell::Text(self.map(|r| r.as_str()))
    }
    fn set(&mut self, c: Cell) -> bool {
        match c {
            Cell::Text(None) => *self = None,
            Cell::Text(Some(t)) => match Direction::ALL.iter().find(|d| d.as_str() == t) {
                Some(d) => *self = Some(*d),
                None => return false,
            },
            _ => return false,
        }
        true
    }
}

/// The column `run --refine` appends after the metrics: name, unit, meaning. Absent from an
/// unrefined run's file, whose columns stay as they are.
pub const LEVEL_COLUMN: (&str, &str, &str) = (
    "level",
    "1",
    "run --refine: 0 for the base grid's rows, k for a point of the grid 2^k times finer",
);

metrics! {
    transport_speed: f64, "m/s", "mean along-tray speed of the material over the window, (u_end - u_start)/T; negative = reverse";
    speed_ratio: f64, "1", "transport_speed / (amp_x omega); NaN when amp_x < 1e-9 A_ref";
    amp_x: f64, "m", "half of max - min of the tray's along-tray displacement x over the window";
    amp_y: f64, "m", "half of max - min of the tray's normal displacement y over the window";
    amp_s: f64, "m", "two_mass: half of max - min of the relative stroke s1 - s2 (NaN otherwise)";
    amp_x_cycle: f64, "m", "mean over whole cycles of the per-cycle half peak-to-peak of x";
    amp_y_cycle: f64, "m", "mean over whole cycles of the per-cycle half peak-to-peak of y";
    amp_spread: f64, "1", "(max - min)/mean of the per-cycle half peak-to-peak along the vibration direction; 0 for a period-1 state";
    throw_number: f64, "1", "amp_y omega^2 / (g cos theta)";
    accel_number: f64, "1", "max(-y'') / (g cos theta) over the window";
    flight: f64, "1", "time fraction with the bottom layer out of contact (N_1 = 0)";
    slide: f64, "1", "time fraction sliding on the tray";
    stick: f64, "1", "time fraction sticking to the tray";
    impacts_per_cycle: f64, "1/cycle", "touchdowns of the bottom layer per cycle";
    max_flight_height: f64, "m", "max(w_1 - y): highest lift of the bottom layer above the tray (negative = always compressed)";
    peak_load_ratio: f64, "1", "peak normal force on the tray / (m_t g cos theta), rigid impulses excluded";
    period: u32, "cycles", "smallest p in 1..period_max with the Poincare point repeating after p cycles; 0 = none found";
    regime: Option<Regime>, "-", "stick | slide | hop | aperiodic (settled, no period: chaotic or quasi-periodic) | unsettled (no period and the window's halves differ: lengthen settling) | stopped (the instance stopped early: see the flags); NaN without material";
    direction: Option<Direction>, "-", "forward | reverse | in_place; NaN without material or when stopped";
    drive_power: f64, "W", "mechanical input: <F s'> (one_mass, two_mass: F (s1'-s2')), or <F_t x' + N_1 y'> + impact work (kinematic), + impulse work";
    damping_loss: f64, "W", "machine damping: <n_x x'^2 + n_y y'^2> or <n (s1'-s2')^2 + n1 s1'^2 + n2 s2'^2>";
    friction_loss: f64, "W", "<f_s N_1 |v_r|> plus slip in impacts";
    contact_loss: f64, "W", "compliant: <sum (N_j - c p_j) p_j'>; rigid: kinetic energy lost in impacts (normal part)";
    drag_loss: f64, "W", "<kappa |v|^3> summed over layers";
    lift_power: f64, "W", "m_t g sin(theta) transport_speed";
    energy_residual: f64, "1", "relative mismatch of drive_power = losses + lift_power + dE/T (and of the electrical balance): a self-check";
    electrical_power: f64, "W", "electromagnet: <U i>";
    copper_loss: f64, "W", "electromagnet: <R i^2>";
    gap_closed: bool, "0/1", "armature strike: the air gap closed; the instance stopped";
    nonfinite: bool, "0/1", "the state became infinite or NaN; the instance stopped";
    unresolved_contact: bool, "0/1", "the step was coarser than the contact stiffness needs (run.step_check = flag)";
    painleve: bool, "0/1", "a sliding impact or contact had no consistent solution (Painleve paradox); the instance stopped";
    stop_time: f64, "s", "time at which a stopped instance stopped (gap_closed, nonfinite, painleve); NaN otherwise";
    transport_speed_min: f64, "m/s", "run.ensemble = k: least transport_speed over the instance and its k perturbed members; NaN without an ensemble";
    transport_speed_max: f64, "m/s", "run.ensemble = k: greatest transport_speed over the instance and its k members; NaN without an ensemble";
    sensitive: f64, "0/1", "run.ensemble = k: 1 when max - min exceeds max(2 % of |mean|, 0.5 mm/s) or a member stopped; NaN without an ensemble";
    attractors: f64, "1", "[basins] states = N: attractors the N random initial states reach (members that stopped or were unsettled excluded); NaN without basins";
    basin_speed: f64, "m/s", "[basins]: transport_speed of the attractor with the largest basin; NaN without basins";
    basin_share: f64, "1", "[basins]: share of the N random initial states in the largest basin; NaN without basins";
    lyapunov: f64, "1/s", "run.lyapunov: largest Lyapunov exponent, two-trajectory estimate on the Poincare point over the window's whole cycles (< 0: attracting, > 0: chaotic); NaN when off";
}

impl Metrics {
    /// All-NaN metrics with no flag set.
    pub fn nan() -> Metrics {
        Metrics {
            transport_speed: f64::NAN,
            speed_ratio: f64::NAN,
            amp_x: f64::NAN,
            amp_y: f64::NAN,
            amp_s: f64::NAN,
            amp_x_cycle: f64::NAN,
            amp_y_cycle: f64::NAN,
            amp_spread: f64::NAN,
            throw_number: f64::NAN,
            accel_number: f64::NAN,
            flight: f64::NAN,
            slide: f64::NAN,
            stick: f64::NAN,
            impacts_per_cycle: f64::NAN,
            max_flight_height: f64::NAN,
            peak_load_ratio: f64::NAN,
            period: 0,
            regime: None,
            direction: None,
            drive_power: f64::NAN,
            damping_loss: f64::NAN,
            friction_loss: f64::NAN,
            contact_loss: f64::NAN,
            drag_loss: f64::NAN,
            lift_power: f64::NAN,
            energy_residual: f64::NAN,
            electrical_power: f64::NAN,
            copper_loss: f64::NAN,
            gap_closed: false,
            nonfinite: false,
            unresolved_contact: false,
            painleve: false,
            stop_time: f64::NAN,
            transport_speed_min: f64::NAN,
            transport_speed_max: f64::NAN,
            sensitive: f64::NAN,
            attractors: f64::NAN,
            basin_speed: f64::NAN,
            basin_share: f64::NAN,
            lyapunov: f64::NAN,
            poincare: Vec::new(),
            attractor_list: Vec::new(),
        }
    }

    /// The row of an instance that stopped at time `t`: NaN metrics, regime `stopped`, the
    /// flag that `set` raises (the step check's flag is the caller's).
    pub fn stopped_at(t: f64, set: impl FnOnce(&mut Metrics)) -> Metrics {
        let mut m = Metrics::nan();
        set(&mut m);
        m.regime = Some(Regime::Stopped);
        m.stop_time = t;
        m
    }

    /// True when the instance stopped early (its metrics are NaN).
    pub fn stopped(&self) -> bool {
        self.gap_closed || self.nonfinite || self.painleve
    }
}

/// A touchdown counts as an impact when its incoming normal relative speed is at least this
/// fraction of A_ref omega (MODEL.md section 4): smaller ones are rounding, or the tail of a
/// chatter that the model takes as plastic. Both backends take it from here.
pub const IMPACT_SPEED: f64 = 1e-3;

/// Rebounds of speed e^k |v_n| >= `v_min` (k >= 1) that a chatter starting at speed v_n
/// would have: floor(ln(|v_n| / v_min) / ln(1/e)), 0 without restitution (e <= 0) or where
/// the chatter never runs out (e >= 1). The shader counts them by the same formula.
pub fn chatter_rebounds(v_n: f64, e: f64, v_min: f64) -> u64 {
    let v = v_n.abs();
    if !(e > 0.0 && e < 1.0 && v_min > 0.0 && v >= v_min) {
        return 0;
    }
    ((v / v_min).ln() / (1.0 / e).ln()).floor() as u64
}

/// Threshold for regime and direction (MODEL.md section 4).
pub const REGIME_EPS: f64 = 1e-3;

/// Classify the regime from the phase fractions and the period.
pub fn classify_regime(flight: f64, slide: f64, period: u32) -> Option<Regime> {
    if !(flight.is_finite() && slide.is_finite()) {
        return None;
    }
    Some(if flight <= REGIME_EPS && slide <= REGIME_EPS {
        Regime::Stick
    } else if flight <= REGIME_EPS {
        Regime::Slide
    } else if period > 0 {
        Regime::Hop
    } else {
        Regime::Aperiodic
    })
}

/// How far two transport speeds around `mean` may differ and still be one speed: max(2 % of
/// |mean|, 0.5 mm/s) (MODEL.md section 8: settled halves, ensemble spread, basins).
pub fn speed_tolerance(mean: f64) -> f64 {
    (0.02 * mean.abs()).max(0.5e-3)
}

/// The boundary (cycle index n, at t = n/f) that splits the window [t_settle, t_end] into the
/// two halves of the "Settled" test (MODEL.md section 8): the middle one of the window's cycle
/// boundaries, None when the window holds fewer than two whole cycles. Both backends take their
/// half-window snapshot at it.
pub fn mid_boundary(t_settle: f64, t_end: f64, frequency: f64) -> Option<u64> {
    // Boundaries within rounding of a window end belong to the window (as the marks do).
    let first = (t_settle * frequency - 1e-6).ceil().max(1.0);
    let last = (t_end * frequency + 1e-6).floor();
    if !(last - first >= 2.0) {
        return None;
    }
    Some((first + ((last - first) / 2.0).floor()) as u64)
}

/// What a backend measured over the window's first half, up to its [`mid_boundary`].
#[derive(Clone, Debug, Default, PartialEq)]
pub struct FirstHalf {
    /// Length of the first half, s (mid boundary time - t_settle).
    pub t: f64,
    /// u at the mid boundary - u_start.
    pub du: f64,
    /// Whole cycles in the first half.
    pub n_cycles: u64,
    /// Sums over those cycles of the per-cycle half peak-to-peak of x and y.
    pub sum_x: f64,
    /// See `sum_x`.
    pub sum_y: f64,
}

/// Whether the window's halves differ (MODEL.md section 8, "Settled"): in mean transport
/// speed by more than [`speed_tolerance`] of their mean, or in amp_x_cycle or amp_y_cycle by
/// more than 1 %. False when a half holds no whole cycle (nothing to compare).
pub fn halves_differ(s: &WindowSums) -> bool {
    let Some(h) = &s.first_half else {
        return false;
    };
    let (t2, c2) = (s.t_w - h.t, s.n_cycles.saturating_sub(h.n_cycles));
    if !(h.t > 0.0 && t2 > 0.0 && h.n_cycles > 0 && c2 > 0) {
        return false;
    }
    let (v1, v2) = (h.du / h.t, (s.du - h.du) / t2);
    if (v1 - v2).abs() > speed_tolerance(0.5 * (v1 + v2)) {
        return true;
    }
    let (c1, c2) = (h.n_cycles as f64, c2 as f64);
    [(h.sum_x, s.sum_x), (h.sum_y, s.sum_y)]
        .iter()
        .any(|&(first, all)| {
            let (a1, a2) = (first / c1, (all - first) / c2);
            (a1 - a2).abs() > 0.01 * 0.5 * (a1 + a2).abs()
        })
}

/// Classify the direction from the transport speed and the tray's velocity scale A_ref omega.
pub fn classify_direction(transport_speed: f64, velocity_scale: f64) -> Option<Direction> {
    if !transport_speed.is_finite() {
        return None;
    }
    let r = if velocity_scale > 0.0 {
        transport_speed / velocity_scale
    } else {
        0.0
    };
    Some(if r > REGIME_EPS {
        Direction::Forward
    } else if r < -REGIME_EPS {
        Direction::Reverse
    } else {
        Direction::InPlace
    })
}

/// Half of max - min of a running range; NaN when nothing was sampled.
fn half_range(lo: f64, hi: f64) -> f64 {
    if hi >= lo {
        0.5 * (hi - lo)
    } else {
        f64::NAN
    }
}

/// What a backend measured over the measurement window, in f64: the one input from which
/// [`finish`] derives every metric, so that both backends define them identically.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct WindowSums {
    /// Length of the window, s.
    pub t_w: f64,
    /// Range (lo, hi) of the tray's x, y and (two_mass) s1 - s2 over the window.
    pub x: (f64, f64),
    /// See `x`.
    pub y: (f64, f64),
    /// See `x`.
    pub stroke: (f64, f64),
    /// Whole cycles in the window.
    pub n_cycles: u64,
    /// Sums over whole cycles of the per-cycle half peak-to-peak of x, y, and along the drive.
    pub sum_x: f64,
    /// See `sum_x`.
    pub sum_y: f64,
    /// See `sum_x`.
    pub sum_dir: f64,
    /// Range (lo, hi) of the per-cycle half peak-to-peak along the drive.
    pub dir_amp: (f64, f64),
    /// max(-y'') over the window.
    pub max_neg_ay: f64,
    /// max(w_1 - y) over the window.
    pub max_lift: f64,
    /// Peak normal force on the tray (impulses excluded).
    pub peak_n: f64,
    /// max |Phi| over the window.
    pub phi_max: f64,
    /// Time of the bottom layer in flight, sliding, sticking.
    pub t_flight: f64,
    /// See `t_flight`.
    pub t_slide: f64,
    /// See `t_flight`.
    pub t_stick: f64,
    /// Impacts of the bottom layer (touchdowns counted by the rule of MODEL.md section 4).
    pub impacts: u64,
    /// Impacts counted up to each of the window's first cycle boundaries (up to
    /// period_max + 1 of them; index k = the k-th boundary, from 0).
    pub impact_marks: Vec<u64>,
    /// Impacts counted up to the window's last cycle boundary.
    pub impacts_last: u64,
    /// u_end - u_start.
    pub du: f64,
    /// Window integrals of the power terms: drive, damping, friction, contact, drag,
    /// electrical, copper, and the gross |drive| (NaN where a backend does not keep it).
    pub q_drive: f64,
    /// See `q_drive`.
    pub q_damping: f64,
    /// See `q_drive`.
    pub q_friction: f64,
    /// See `q_drive`.
    pub q_contact: f64,
    /// See `q_drive`.
    pub q_drag: f64,
    /// See `q_drive`.
    pub q_electrical: f64,
    /// See `q_drive`.
    pub q_copper: f64,
    /// See `q_drive`.
    pub q_drive_abs: f64,
    /// Energy booked at rigid impacts: slip, normal, the kinematic tray's work, impulse work.
    pub impact_friction: f64,
    /// See `impact_friction`.
    pub impact_contact: f64,
    /// See `impact_friction`.
    pub impact_drive: f64,
    /// See `impact_friction`.
    pub impulse_work: f64,
    /// Relative rounding of the energies below (f64 reference 1e-9; f32 shader 1e-4): the
    /// residual's floor for a window with no power flow.
    pub energy_rounding: f64,
    /// Mechanical energy at the window's start and end.
    pub e_start: f64,
    /// See `e_start`.
    pub e_end: f64,
    /// Magnetic energy at the window's start and end.
    pub wm_start: f64,
    /// See `wm_start`.
    pub wm_end: f64,
    /// Poincare points taken in the window.
    pub n_points: u64,
    /// Per lag p (index p - 1) the largest difference of the Poincare points p cycles apart,
    /// per class: positions, velocities, flux.
    pub max_diff: Vec<[f64; 3]>,
    /// The first half of the window (None when it was not split, see [`mid_boundary`]).
    pub first_half: Option<FirstHalf>,
}

/// The smallest period p in 1..=max_diff.len() whose lag-p differences are all within 1e-4 of
/// their scales (A_ref, A_ref omega, max |Phi|); a period p needs 2p + 1 whole cycles.
fn period_of(s: &WindowSums, scale: [f64; 3]) -> u32 {
    let cycles = s.n_points.saturating_sub(1);
    for (i, d) in s.max_diff.iter().enumerate() {
        let p = i as u64 + 1;
        if cycles < 2 * p + 1 {
            break;
        }
        if (0..3).all(|k| d[k] <= 1e-4 * scale[k]) {
            return p as u32;
        }
    }
    0
}

/// Impacts per cycle over whole cycles (MODEL.md section 4): for a period-p orbit over the
/// largest whole number of periods that ends at the window's last cycle boundary, so that
/// p times it is the whole number of landings per period; else over every whole cycle. A
/// window shorter than a cycle: every impact over its length in cycles.
fn impacts_per_cycle(s: &WindowSums, period: u32, window_cycles: f64) -> f64 {
    let whole = s.n_points.saturating_sub(1);
    if whole == 0 || s.impact_marks.is_empty() {
        return s.impacts as f64 / window_cycles;
    }
    let skip = if period > 0 { whole % period as u64 } else { 0 };
    match s.impact_marks.get(skip as usize) {
        Some(&first) => (s.impacts_last - first) as f64 / (whole - skip) as f64,
        None => (s.impacts_last - s.impact_marks[0]) as f64 / whole as f64,
    }
}

/// Every metric of MODEL.md section 4 from the window's sums (NaN where it does not apply).
pub fn finish(inst: &crate::model::Instance, s: &WindowSums) -> Metrics {
    use crate::model::{Drive, Machine};
    let mut m = Metrics::nan();
    let tw = s.t_w;
    let omega = inst.omega;
    let g_n = -inst.g_w; // g cos theta
    m.amp_x = half_range(s.x.0, s.x.1);
    m.amp_y = half_range(s.y.0, s.y.1);
    if let Machine::TwoMass { .. } = inst.machine {
        m.amp_s = half_range(s.stroke.0, s.stroke.1);
    }
    let a_ref = m.amp_x.max(m.amp_y);
    if s.n_cycles > 0 {
        let n = s.n_cycles as f64;
        m.amp_x_cycle = s.sum_x / n;
        m.amp_y_cycle = s.sum_y / n;
        let mean = s.sum_dir / n;
        m.amp_spread = if mean > 0.0 {
            (s.dir_amp.1 - s.dir_amp.0) / mean
        } else {
            0.0
        };
    }
    m.throw_number = m.amp_y * omega * omega / g_n;
    m.accel_number = s.max_neg_ay / g_n;
    m.period = period_of(s, [a_ref, a_ref * omega, s.phi_max]);

    let drive = (s.q_drive + s.impact_drive + s.impulse_work) / tw;
    m.drive_power = drive;
    let damping = if matches!(inst.machine, Machine::Kinematic { .. }) {
        f64::NAN
    } else {
        s.q_damping / tw
    };
    m.damping_loss = damping;
    let d_e = (s.e_end - s.e_start) / tw;
    let mut losses = if damping.is_nan() { 0.0 } else { damping };
    let mut abs_terms = losses.abs() + d_e.abs();
    if let Some(mat) = inst.material {
        m.transport_speed = s.du / tw;
        m.speed_ratio = if m.amp_x > 0.0 && m.amp_x >= 1e-9 * a_ref {
            m.transport_speed / (m.amp_x * omega)
        } else {
            f64::NAN
        };
        m.flight = s.t_flight / tw;
        m.slide = s.t_slide / tw;
        m.stick = s.t_stick / tw;
        m.impacts_per_cycle = impacts_per_cycle(s, m.period, tw * inst.frequency);
        m.max_flight_height = s.max_lift;
        m.peak_load_ratio = s.peak_n / (mat.m_t * g_n);
        m.friction_loss = (s.q_friction + s.impact_friction) / tw;
        m.contact_loss = (s.q_contact + s.impact_contact) / tw;
        m.drag_loss = s.q_drag / tw;
        m.lift_power = -mat.m_t * inst.g_u * m.transport_speed;
        for v in [m.friction_loss, m.contact_loss, m.drag_loss, m.lift_power] {
            losses += v;
            abs_terms += v.abs();
        }
        m.regime = classify_regime(m.flight, m.slide, m.period);
        if m.regime == Some(Regime::Aperiodic) && halves_differ(s) {
            m.regime = Some(Regime::Unsettled);
        }
        m.direction = classify_direction(m.transport_speed, a_ref * omega);
    }
    // Scale: the larger of the net and the gross power flow, so that a state that only
    // exchanges energy with the tray (stick, no loss) is judged against what flows; floor: the
    // rounding of the energy itself, for a window with no power flow at all (a long flight).
    let gross = if s.q_drive_abs.is_finite() {
        s.q_drive_abs / tw
    } else {
        0.0
    };
    let floor = s.energy_rounding * (s.e_start.abs() + s.e_end.abs()) / tw;
    let scale = drive.abs().max(abs_terms).max(gross).max(floor);
    let mut residual = if scale > 0.0 {
        (drive - losses - d_e) / scale
    } else {
        0.0
    };
    if let Drive::Electromagnetic { .. } = inst.drive {
        // <U i> = <R i^2> + <F s'> + dW_m / T.
        m.electrical_power = s.q_electrical / tw;
        m.copper_loss = s.q_copper / tw;
        let d_wm = (s.wm_end - s.wm_start) / tw;
        let fs = s.q_drive / tw;
        let scale_el = m
            .electrical_power
            .abs()
            .max(m.copper_loss.abs() + fs.abs() + d_wm.abs());
        let r_el = if scale_el > 0.0 {
            (m.electrical_power - m.copper_loss - fs - d_wm) / scale_el
        } else {
            0.0
        };
        if r_el.abs() > residual.abs() {
            residual = r_el;
        }
    }
    m.energy_residual = residual;
    m
}
