// shaders/events.wgsl: events and the plan of pieces: event functions and what follows when
// one fires (`events`, `transition`), event location (`loc_next`), marks (window start,
// cycle boundary, impulse, end) and the cycle end, grid points, and `plan` with its caps on
// the grid points a piece may skip.

/// Grid points, marks and cycle ends closer than this (in steps) are one point.
const MERGE: f32 = 1e-4;
/// Rounding noise of an event function, in f32 ulps of the values it is computed from.
const EV_ULPS: f32 = 4.8e-7;

/// Event slots after the per-layer ones.
const EV_FR: u32 = 2u * KARR;
const EV_GAP: u32 = EV_FR + 1u;
const EV_FLUX: u32 = EV_FR + 2u;
const EV_KX: u32 = EV_FR + 3u;
const EV_KY: u32 = EV_FR + 4u;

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
