//! The reference's trace: integrate one instance and hand every kept step and event to a
//! [`TraceSink`] as a backend-neutral [`TracePoint`].

use super::dynamics::{vw, w, Body, Ctx, Friction, Mode, Phase, MACH, PHI, U, VU};
use super::integrator::{Integrator, Observer, Sample};
use crate::metrics::Metrics;
use crate::model::{Drive, Instance};
use crate::sweep::Timing;
use crate::trace::{ContactState, LayerPoint, TraceEvents, TracePoint, TraceShape, TraceSink};

/// The columns an instance's trace has.
pub fn shape(inst: &Instance) -> TraceShape {
    TraceShape {
        two_mass: matches!(Ctx::new(inst).body, Body::TwoMass),
        magnet: matches!(inst.drive, Drive::Electromagnetic { .. }),
        layers: inst.material.map(|m| m.layers).unwrap_or(0),
    }
}

/// Integrate one instance with the f64 reference, handing `sink` every `every`-th step and
/// every sample where the contact mode changed or an event happened; returns its metrics.
pub fn trace<S: TraceSink>(inst: &Instance, timing: &Timing, every: u64, sink: &mut S) -> Metrics {
    let shape = shape(inst);
    sink.start(&shape);
    let mut obs = Sampler {
        sink,
        shape,
        every: every.max(1),
        seen: 0,
        last_mode: None,
        last_contact: ContactState::Flight,
        t_settle: timing.t_settle,
        point: TracePoint {
            t: 0.0,
            x: 0.0,
            y: 0.0,
            vx: 0.0,
            vy: 0.0,
            ax: 0.0,
            ay: 0.0,
            force: 0.0,
            masses: [0.0; 4],
            phi: 0.0,
            gap: 0.0,
            u: 0.0,
            vu: 0.0,
            v_r: 0.0,
            f_t: 0.0,
            layers: Vec::with_capacity(shape.layers),
            contact: ContactState::Flight,
            events: TraceEvents::NONE,
            window: false,
        },
    };
    Integrator::new(inst, timing, &mut obs).run()
}

/// The observer that turns the integrator's samples into trace points.
struct Sampler<'a, S: TraceSink> {
    sink: &'a mut S,
    shape: TraceShape,
    every: u64,
    seen: u64,
    last_mode: Option<Mode>,
    last_contact: ContactState,
    t_settle: f64,
    point: TracePoint,
}

/// The bottom layer's contact state in a mode.
fn contact_state(ctx: &Ctx, mode: &Mode) -> ContactState {
    let loaded = if ctx.rigid {
        mode.rigid_contact
    } else {
        mode.phase[0] == Phase::Pressing
    };
    match (loaded, mode.friction) {
        (false, _) | (true, Friction::Free) => ContactState::Flight,
        (true, Friction::Stick) => ContactState::Stick,
        (true, Friction::Slide(_)) => ContactState::Slide,
    }
}

impl<S: TraceSink> Observer for Sampler<'_, S> {
    fn sample(&mut self, p: &Sample<'_>) {
        let mut events = p.events;
        let contact = if self.shape.layers > 0 {
            contact_state(p.ctx, p.mode)
        } else {
            ContactState::Flight
        };
        if self.seen > 0 {
            match (self.last_contact, contact) {
                (ContactState::Stick | ContactState::Slide, ContactState::Flight) => {
                    events.insert(TraceEvents::LIFT_OFF)
                }
                (ContactState::Flight | ContactState::Slide, ContactState::Stick) => {
                    events.insert(TraceEvents::STICK)
                }
                (ContactState::Stick, ContactState::Slide) => events.insert(TraceEvents::SLIP),
                _ => {}
            }
        }
        self.last_contact = contact;
        // Keep every `every`-th step, and every sample where the contact mode changed or
        // something happened.
        let changed = self.last_mode != Some(*p.mode) || !events.is_empty();
        self.last_mode = Some(*p.mode);
        self.seen += 1;
        if !changed && self.every > 1 && !(self.seen - 1).is_multiple_of(self.every) {
            return;
        }
        let (a, s, q) = (p.aux, p.s, &mut self.point);
        q.t = p.t;
        (q.x, q.y, q.vx, q.vy, q.ax, q.ay, q.force) = (a.x, a.y, a.vx, a.vy, a.ax, a.ay, a.force);
        if self.shape.two_mass {
            q.masses.copy_from_slice(&s[MACH..MACH + 4]);
        }
        if self.shape.magnet {
            (q.phi, q.gap) = (s[PHI], a.gap);
        }
        q.layers.clear();
        if self.shape.layers > 0 {
            (q.u, q.vu, q.v_r, q.f_t) = (s[U], s[VU], s[VU] - a.vx, a.f_t);
            q.layers.extend((0..self.shape.layers).map(|j| LayerPoint {
                w: s[w(j)],
                vw: s[vw(j)],
                n: a.n[j],
            }));
        }
        q.contact = contact;
        q.events = events;
        q.window = p.t >= self.t_settle;
        self.sink.point(q);
    }
}
