// shaders/metrics.wgsl: what a run measures (MODEL.md section 5): time fractions and samples
// of a piece (`segment`, `take_sample`, `skipped_samples`), energy, the measuring window and
// its quadratures, the cycle boundary and the Poincare point.

fn started() -> bool {
    return (flags & F_STARTED) != 0u;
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
    if (P.poincare_k > 0u) {
        // The side table's sample (src/analysis/poincare.rs), after the impact marks.
        let at = ring0 + slots * PD + slots + (n_points % P.poincare_k) * 5u;
        ring[at] = f32(cyc);
        if (KMAX > 0u) {
            ring[at + 1u] = s0[I_R];
            ring[at + 2u] = s0[I_VU] - ax_vx;
        }
        if (MACHINE == 0u) {
            ring[at + 3u] = ax_y;
            ring[at + 4u] = ax_vy;
        } else if (MACHINE == 1u) {
            ring[at + 3u] = s0[I_M + 2u];
            ring[at + 4u] = s0[I_M + 3u];
        } else {
            ring[at + 3u] = s0[I_M];
            ring[at + 4u] = s0[I_M + 1u];
        }
    }
    n_points += 1u;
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
    if (KMAX > 0u && cyc == P.mid_k) {
        // The first half of the window ends here (src/metrics.rs, halves_differ).
        let um = df_add(u_hi, u_lo, s0[I_U]);
        acc[A_UM_HI] = um.x;
        acc[A_UM_LO] = um.y;
        acc[A_SX_MID] = acc[A_SUM_X];
        acc[A_SY_MID] = acc[A_SUM_Y];
        acc[A_NC_MID] = f32(n_cycles);
    }
    poincare();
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
