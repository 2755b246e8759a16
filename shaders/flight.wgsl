// shaders/flight.wgsl: a lump's closed-form flight (a lump without drag is ballistic between
// contacts): lift-off state, the gap and state in flight, and the grid points a flight over
// the kinematic tray may skip (`flight_skip`).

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
