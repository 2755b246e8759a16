// shaders/contact.wgsl: contact and friction (MODEL.md sections 3, 4): the contact states,
// the compliant contact's laws, rigid impacts (impact law, touchdown, chatter, plastic), the
// impact count, stick/slip, and pressed pieces (a lump pressed on the kinematic tray skips grid
// points on the periodic response of its contact, `pressed_skip`, `pressed_patch_s1`).

/// Friction states.
const FREE: u32 = 0u;
const STICK: u32 = 1u;
const SLIDE: u32 = 2u;
/// Compliant contact phases.
const OPEN: u32 = 0u;
const PRESSING: u32 = 1u;
const CLAMPED: u32 = 2u;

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
