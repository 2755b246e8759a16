//! A trace: the time series of one instance (the paper's oscillograms) as backend-neutral
//! samples. An integrator makes [`TracePoint`]s (today the f64 reference, `crate::cpu::trace`);
//! a [`TraceSink`] formats and writes them (`crate::output::trace`) without knowing which
//! integrator made them.

/// Which optional quantities a trace has (its columns).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TraceShape {
    /// A two_mass machine: the masses' displacements and velocities.
    pub two_mass: bool,
    /// An electromagnetic drive: flux and air gap.
    pub magnet: bool,
    /// Material layers (0: no material).
    pub layers: usize,
}

/// What happened at a sample, since the one before: a small set of marks.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct TraceEvents(u8);

impl TraceEvents {
    /// Nothing happened.
    pub const NONE: TraceEvents = TraceEvents(0);
    /// The bottom layer touched down (a rigid landing with w_1' < y', a compliant contact
    /// closing).
    pub const TOUCHDOWN: TraceEvents = TraceEvents(1);
    /// A touchdown that is an impact by MODEL.md section 4's rule (incoming normal speed at
    /// least 1e-3 A_ref omega), or a chatter taken as plastic whose rebounds count as impacts.
    pub const IMPACT: TraceEvents = TraceEvents(2);
    /// The bottom layer stopped carrying load (its contact state turned to flight).
    pub const LIFT_OFF: TraceEvents = TraceEvents(4);
    /// The bottom layer started sticking to the tray.
    pub const STICK: TraceEvents = TraceEvents(8);
    /// The bottom layer started sliding after sticking.
    pub const SLIP: TraceEvents = TraceEvents(16);
    /// The measurement window starts here.
    pub const WINDOW_START: TraceEvents = TraceEvents(32);
    /// The measurement window (and the run) ends here.
    pub const WINDOW_END: TraceEvents = TraceEvents(64);

    /// Every mark with its name in the `event` column, in the order they are joined.
    pub const NAMES: [(TraceEvents, &'static str); 7] = [
        (TraceEvents::TOUCHDOWN, "touchdown"),
        (TraceEvents::IMPACT, "impact"),
        (TraceEvents::LIFT_OFF, "lift_off"),
        (TraceEvents::STICK, "stick"),
        (TraceEvents::SLIP, "slip"),
        (TraceEvents::WINDOW_START, "window_start"),
        (TraceEvents::WINDOW_END, "window_end"),
    ];

    /// Add the marks of `other`.
    #[inline]
    pub fn insert(&mut self, other: TraceEvents) {
        self.0 |= other.0;
    }

    /// Whether every mark of `other` is set.
    pub fn contains(self, other: TraceEvents) -> bool {
        self.0 & other.0 == other.0
    }

    /// No mark set.
    pub fn is_empty(self) -> bool {
        self.0 == 0
    }

    /// The marks' names joined by `+` (e.g. `touchdown+impact`); empty when none.
    pub fn names(self) -> String {
        TraceEvents::NAMES
            .iter()
            .filter(|(e, _)| self.contains(*e))
            .map(|(_, n)| *n)
            .collect::<Vec<_>>()
            .join("+")
    }
}

/// The contact state of the bottom layer.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ContactState {
    /// Carrying no load (in the air, or a compliant contact at zero force).
    Flight,
    /// Loaded and sticking.
    Stick,
    /// Loaded and sliding.
    Slide,
}

impl ContactState {
    /// The name in the `contact` column.
    pub fn as_str(self) -> &'static str {
        match self {
            ContactState::Flight => "flight",
            ContactState::Stick => "stick",
            ContactState::Slide => "slide",
        }
    }
}

/// One material layer at a sample.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct LayerPoint {
    /// Normal position, m.
    pub w: f64,
    /// Normal velocity, m/s.
    pub vw: f64,
    /// Normal force under the layer, N.
    pub n: f64,
}

/// One sample of a trace: plain numbers and states (the quantities a [`TraceShape`] lacks are
/// zero and are not written).
#[derive(Clone, Debug, PartialEq)]
pub struct TracePoint {
    /// Time, s.
    pub t: f64,
    /// Tray displacement along and normal to the tray, m.
    pub x: f64,
    /// See `x`.
    pub y: f64,
    /// Tray velocity, m/s.
    pub vx: f64,
    /// See `vx`.
    pub vy: f64,
    /// Tray acceleration, m/s^2.
    pub ax: f64,
    /// See `ax`.
    pub ay: f64,
    /// Drive force along the vibration direction, N.
    pub force: f64,
    /// two_mass: active mass displacement and velocity, reactive mass displacement and velocity.
    pub masses: [f64; 4],
    /// Magnetic flux, Wb.
    pub phi: f64,
    /// Air gap, m.
    pub gap: f64,
    /// Material position and velocity along the tray.
    pub u: f64,
    /// See `u`.
    pub vu: f64,
    /// Slip velocity u' - x', m/s.
    pub v_r: f64,
    /// Tangential force of the tray on the material, N.
    pub f_t: f64,
    /// The layers, bottom first (as many as the shape has).
    pub layers: Vec<LayerPoint>,
    /// The bottom layer's contact state (Flight without material).
    pub contact: ContactState,
    /// What happened since the sample before.
    pub events: TraceEvents,
    /// In the measurement window (t >= the settling time).
    pub window: bool,
}

/// Receives a trace: its shape once, then every kept sample in time order.
pub trait TraceSink {
    /// Called once before the first sample.
    fn start(&mut self, shape: &TraceShape);
    /// Called for every kept sample.
    fn point(&mut self, p: &TracePoint);
}
