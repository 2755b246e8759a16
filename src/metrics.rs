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
    /// Neither periodic nor in contact: quasi-periodic or chaotic.
    Aperiodic,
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
    /// CSV spelling.
    pub fn as_str(&self) -> &'static str {
        match self {
            Regime::Stick => "stick",
            Regime::Slide => "slide",
            Regime::Hop => "hop",
            Regime::Aperiodic => "aperiodic",
        }
    }
}

impl Direction {
    /// CSV spelling.
    pub fn as_str(&self) -> &'static str {
        match self {
            Direction::Forward => "forward",
            Direction::Reverse => "reverse",
            Direction::InPlace => "in_place",
        }
    }
}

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
        }

        /// Name, unit and meaning of every metric column, in order.
        pub const METRIC_COLUMNS: &[(&str, &str, &str)] = &[ $( (stringify!($name), $unit, $doc), )* ];

        impl Metrics {
            /// The cells in [`METRIC_COLUMNS`] order.
            pub fn cells(&self) -> Vec<Cell> {
                vec![ $( ToCell::cell(&self.$name), )* ]
            }
        }
    };
}

trait ToCell {
    fn cell(&self) -> Cell;
}
impl ToCell for f64 {
    fn cell(&self) -> Cell {
        Cell::Real(*self)
    }
}
impl ToCell for u32 {
    fn cell(&self) -> Cell {
        Cell::Int(*self)
    }
}
impl ToCell for bool {
    fn cell(&self) -> Cell {
        Cell::Flag(*self)
    }
}
impl ToCell for Option<Regime> {
    fn cell(&self) -> Cell {
        Cell::Text(self.map(|r| r.as_str()))
    }
}
impl ToCell for Option<Direction> {
    fn cell(&self) -> Cell {
        Cell::Text(self.map(|r| r.as_str()))
    }
}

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
    regime: Option<Regime>, "-", "stick | slide | hop | aperiodic";
    direction: Option<Direction>, "-", "forward | reverse | in_place";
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
        }
    }

    /// True when the instance stopped early (its metrics are NaN).
    pub fn stopped(&self) -> bool {
        self.gap_closed || self.nonfinite || self.painleve
    }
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
