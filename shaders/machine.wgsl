// shaders/machine.wgsl: the machine and its drive (MODEL.md sections 1, 2): the right-hand
// side `rhs` (machine, drive force or electromagnet, the material's contact forces and
// friction, drag), the half-wave diode's block, the tray velocity, and the impulse.

fn flux_blocked() -> bool {
    return (flags & F_FLUX_BLOCKED) != 0u;
}

/// Right-hand side at time `t` into the cycle for the state in st: writes dv and the aux.
fn rhs(t: f32) {
    ax_pl = false;
    let ph = P.freq * t;
    let ang = drive_angle(ph);
    let sn = sin(ang);
    let cs = cos(ang);
    let om = TWO_PI * P.freq;
    var force = 0.0;
    var uu = 0.0;
    var gap = 0.0;
    if (DRIVE == 1u) {
        force = P.drv.x * sn;
    }
    var x = 0.0;
    var vx = 0.0;
    var y = 0.0;
    var vy = 0.0;
    var a0x = 0.0;
    var a0y = 0.0;
    var a2 = 0.0;
    if (MACHINE == 0u) {
        let sy = sn * P.mach0.w + cs * P.mach0.z;
        let cy = cs * P.mach0.w - sn * P.mach0.z;
        x = P.mach0.x * sn;
        vx = P.mach0.x * om * cs;
        a0x = -P.mach0.x * om * om * sn;
        y = P.mach0.y * sy;
        vy = P.mach0.y * om * cy;
        a0y = -P.mach0.y * om * om * sy;
        if (CF && cf_patch) {
            // The end of a closed-form flight over the kinematic tray: the lump's state at t
            // from its lift-off state, relative to the tray computed just above.
            let f = flight_at(t);
            st[I_R] = f.x - y;
            st[I_RV] = f.y - vy;
            st[I_U] = f.z;
            st[I_VU] = f.w;
        }
    } else {
        let q0 = st[I_M];
        let q1 = st[I_M + 1u];
        let q2 = st[I_M + 2u];
        let q3 = st[I_M + 3u];
        if (EM) {
            let stroke = select(q0 * P.cb + q2 * P.sb, q0 - q2, MACHINE == 2u);
            gap = P.drv.w - stroke;
            let phi = st[I_PHI];
            if (DRIVE == 2u) {
                // ac: U0 cos(omega t / 2) = (-1)^k cos(pi * phase) in cycle k.
                let hc = cos(PI * ph);
                uu = select(hc, -hc, (cyc & 1u) == 1u);
            } else {
                uu = cs;
            }
            force = P.drv.z * phi * phi;
            if (flux_blocked()) {
                dv[I_PHI] = 0.0;
            } else {
                dv[I_PHI] = P.drv.x * uu - P.drv.y * gap * phi;
            }
        }
        if (MACHINE == 1u) {
            x = q0;
            vx = q1;
            y = q2;
            vy = q3;
            let kx = select(P.mach0.z, P.mach0.y, q0 >= 0.0) * q0;
            let ky = select(P.mach1.y, P.mach1.x, q2 >= 0.0) * q2;
            a0x = (force * P.cb - P.mach0.w * q1 - kx) / P.mach0.x;
            a0y = (force * P.sb - P.mach1.z * q3 - ky) / P.mach0.x;
        } else {
            let spring = P.mach0.w * (q1 - q3) + P.mach0.z * (q0 - q2);
            let p1 = force - spring - P.mach1.y * q1 - P.mach1.x * q0;
            a2 = (-force + spring - P.mach1.w * q3 - P.mach1.z * q2) / P.mach0.y;
            let a1 = p1 / P.mach0.x;
            x = q0 * P.cb;
            y = q0 * P.sb;
            vx = q1 * P.cb;
            vy = q1 * P.sb;
            a0x = a1 * P.cb;
            a0y = a1 * P.sb;
        }
    }

    var ft = 0.0;
    var n1 = 0.0;
    var wacc: array<f32, KARR>;
    if (KMAX > 0u) {
        let k = P.layers;
        // Constrained coordinates are taken from their constraint, so a snapped and an
        // unsnapped state give the same derivatives (and a resumed run the same steps).
        var vu = st[I_VU];
        if (fric == STICK) {
            vu = vx;
        }
        if (CONTACT == 2u && rigid_contact()) {
            st[I_R] = 0.0;
            st[I_RV] = 0.0;
        }
        dv[I_U] = vu;
        var du = 0.0;
        var dw: array<f32, KARR>;
        if (DRAG) {
            var pdrag = 0.0;
            for (var j = 0u; j < KMAX; j++) {
                if (j >= k) {
                    // continue, not break: a constant trip count lets the compiler unroll.
                    continue;
                }
                let vwj = st[I_RV + j] + vy;
                let sp = sqrt(vu * vu + vwj * vwj);
                du -= P.kappa_l * sp * vu;
                dw[j] = -P.kappa_l * sp * vwj;
                pdrag += P.kappa_l * sp * sp * sp;
            }
            dv[Q_DRAG] = pdrag;
        }
        let gut = P.m_t * P.g_u + du;
        let b0 = gut / P.m_t - a0x;
        if (CONTACT == 2u) {
            let gwt = P.m_t * P.g_w + dw[0];
            let b1 = gwt / P.m_t - a0y;
            ax_star = 0.0;
            if (rigid_contact()) {
                let det = P.w00 * P.w11 - P.w01 * P.w01;
                let fst = (-P.w11 * b0 + P.w01 * b1) / det;
                let nst = (P.w01 * b0 - P.w00 * b1) / det;
                ax_star = fst;
                if (fric == SLIDE) {
                    let den = P.w11 - P.f_s * sigma * P.w01;
                    if (den <= 0.0) {
                        ax_pl = true;
                    } else {
                        n1 = -b1 / den;
                        ft = -P.f_s * sigma * n1;
                    }
                } else {
                    ft = fst;
                    n1 = nst;
                }
            }
            ax_n[0] = n1;
            wacc[0] = (n1 + gwt) / P.m_t;
        } else {
            var pc = 0.0;
            for (var j = 0u; j < KMAX; j++) {
                if (j >= k) {
                    // continue, not break: a constant trip count lets the compiler unroll.
                    continue;
                }
                let c = contact_c(j);
                let d = contact_d(j);
                let p = pen(j);
                var nj = 0.0;
                if (phase[j] == PRESSING) {
                    nj = c * p.x + d * p.y;
                    pc += d * p.y * p.y;
                } else if (phase[j] == CLAMPED) {
                    pc -= c * p.x * p.y;
                }
                ax_n[j] = nj;
            }
            dv[Q_CONTACT] = pc;
            n1 = ax_n[0];
            ax_star = -(b0 + P.w01 * n1) / P.w00;
            if (fric == STICK) {
                ft = ax_star;
            } else if (fric == SLIDE) {
                ft = -P.f_s * sigma * n1;
            }
            for (var j = 0u; j < KMAX; j++) {
                if (j >= k) {
                    // continue, not break: a constant trip count lets the compiler unroll.
                    continue;
                }
                var above = 0.0;
                if (j + 1u < k) {
                    above = ax_n[j + 1u];
                }
                wacc[j] = (ax_n[j] - above + P.m_l * P.g_w + dw[j]) / P.m_l;
            }
        }
        dv[I_VU] = (ft + gut) / P.m_t;
        ax_vr = vu - vx;
        if (fric == SLIDE) {
            dv[Q_FRICTION] = -ft * ax_vr;
        } else {
            dv[Q_FRICTION] = 0.0;
        }
    }

    // The machine, loaded by minus the contact force.
    var ay = a0y;
    if (MACHINE == 0u) {
        dv[Q_DRIVE] = ft * vx + n1 * vy;
    } else if (MACHINE == 1u) {
        let m = P.mach0.x;
        let axx = a0x - ft / m;
        ay = a0y - n1 / m;
        dv[I_M] = vx;
        dv[I_M + 1u] = axx;
        dv[I_M + 2u] = vy;
        dv[I_M + 3u] = ay;
        dv[Q_DRIVE] = force * (vx * P.cb + vy * P.sb);
        dv[Q_DAMPING] = P.mach0.w * vx * vx + P.mach1.z * vy * vy;
    } else {
        let a1 = (a0x * P.cb + a0y * P.sb) - (ft * P.cb + n1 * P.sb) / P.mach0.x;
        ay = a1 * P.sb;
        let v1 = st[I_M + 1u];
        let v2 = st[I_M + 3u];
        dv[I_M] = v1;
        dv[I_M + 1u] = a1;
        dv[I_M + 2u] = v2;
        dv[I_M + 3u] = a2;
        dv[Q_DRIVE] = force * (v1 - v2);
        dv[Q_DAMPING] = P.mach0.w * (v1 - v2) * (v1 - v2) + P.mach1.y * v1 * v1 + P.mach1.w * v2 * v2;
    }
    dv[Q_DRIVE_ABS] = abs(dv[Q_DRIVE]);
    if (KMAX > 0u) {
        for (var j = 0u; j < KMAX; j++) {
            if (j >= P.layers) {
                // continue, not break: a constant trip count lets the compiler unroll.
                continue;
            }
            dv[I_R + j] = st[I_RV + j];
            dv[I_RV + j] = wacc[j] - ay;
        }
    }
    if (EM) {
        let phi = st[I_PHI];
        if (flux_blocked()) {
            dv[Q_ELECTRICAL] = 0.0;
        } else {
            dv[Q_ELECTRICAL] = P.drv.x * uu * 2.0 * P.drv.z * gap * phi;
        }
        dv[Q_COPPER] = 2.0 * P.drv.y * P.drv.z * gap * gap * phi * phi;
    }
    ax_x = x;
    ax_y = y;
    ax_vx = vx;
    ax_vy = vy;
    ax_ay = ay;
    ax_gap = gap;
    ax_u = uu;
}

/// Tray velocity (x', y') at s0. The kinematic tray's comes from the aux, which are at s0's
/// time wherever this is called (after an evaluation at s0 or at the end of the trial that
/// became s0); a machine's comes from its state, so it sees an impact's or impulse's jump.
fn tray_v() -> vec2<f32> {
    if (MACHINE == 1u) {
        return vec2<f32>(s0[I_M + 1u], s0[I_M + 3u]);
    }
    if (MACHINE == 2u) {
        return vec2<f32>(s0[I_M + 1u] * P.cb, s0[I_M + 1u] * P.sb);
    }
    return vec2<f32>(ax_vx, ax_vy);
}

fn apply_impulse() {
    flags |= F_IMPULSE_DONE;
    let j = P.imp_j;
    var vb = 0.0;
    var va = 0.0;
    var dvy = 0.0;
    if (MACHINE == 1u) {
        let m = P.mach0.x;
        vb = s0[I_M + 1u] * P.cb + s0[I_M + 3u] * P.sb;
        s0[I_M + 1u] += j / m * P.cb;
        s0[I_M + 3u] += j / m * P.sb;
        va = vb + j / m;
        dvy = j / m * P.sb;
    } else if (MACHINE == 2u) {
        vb = s0[I_M + 1u];
        s0[I_M + 1u] += j / P.mach0.x;
        va = s0[I_M + 1u];
        dvy = j / P.mach0.x * P.sb;
    }
    if (started()) {
        acc[A_IMPULSE_WORK] += j * 0.5 * (vb + va);
    }
    if (KMAX > 0u) {
        // Absolute layer velocities are unchanged: the relative ones jump.
        for (var l = 0u; l < KMAX; l++) {
            if (l < P.layers) {
                s0[I_RV + l] -= dvy;
            }
        }
        if (CONTACT == 2u && rigid_contact()) {
            let v_n = s0[I_RV];
            if (v_n < 0.0) {
                // Driven into the lump: a touchdown, run as this iteration's transition.
                flags &= ~F_RIGID_CONTACT;
                imp_td = true;
            } else if (v_n > 0.0) {
                flags &= ~F_RIGID_CONTACT;
                fric = FREE;
            } else {
                settle_contact(false);
            }
        }
    }
}
