// The f32 integrator of MODEL.md: one invocation integrates one instance of a sweep.
// shaders/main.wgsl: the control: the hot loop (`hot`, `end_of_trial`), the rare phase
// (`rare_phase`, `decide_rare`) and the entry point `integrate`.
//
// Written from MODEL.md (sections 1-5), independently of the f64 reference in src/cpu.
// The host (src/gpu/shaders.rs, `Variant::source`) joins a generated header (`Variant::header`:
// the option set MACHINE, DRIVE, CONTACT, KMAX, DRAG, IMPULSE, BILINEAR, EM, CF, the packed
// offsets of the private state I_*, Q_*, NS and the index tables of src/gpu/layout.rs A_*,
// F_*, S_*) and the files of shaders/ into one module (order: `SHADERS`): layout.wgsl,
// numerics.wgsl, machine.wgsl, contact.wgsl, flight.wgsl, events.wgsl, metrics.wgsl, main.wgsl.
// WGSL declarations may come in any order, so each file uses the others' freely.
//
// Control: each iteration of the hot loop integrates one trial in straight-line code (see
// `hot`); rare work (marks, cycle ends, rigid impacts) runs in a phase of its own (`rare_phase`).
// Over a kinematic tray a lump's piece may span several grid points where nothing can happen:
// in closed-form flight before it can land (`flight_skip`), and pressed on the tray on the
// periodic response of its contact (`pressed_skip`); the steps still count.
//
// f32 hazards handled here:
// - time is never accumulated: the clock is (cycle index, time into the cycle); grid points
//   are (offset + i) dt from the cycle start, the offset advanced per cycle in two floats;
// - phases are reduced to [-1/2, 1/2] cycle before sin/cos;
// - u is kept relative to the cycle start and the cycles are summed in two floats;
// - layer positions and velocities are integrated relative to the tray (w_j - y, w_j' - y');
// - a lump without drag flies in closed form from its lift-off state;
// - every event (touchdown, lift-off, clamp/open, stick/slip, gap, diode, bilinear kink) is
//   located inside the step, so no step integrates across a kink.

// The integrator is a small program run by a loop: each iteration of its hot loop integrates
// one trial (a piece of the grid, a fraction of one while an event is located, or length 0 to
// evaluate s0 after a change of mode); rare work waits for a phase of its own. On a SIMD
// adapter that runs both sides of every branch (llvmpipe) the loop body then holds one copy of
// the stages, and every lane advances at its own pace.
// What an evaluation at s0 has to decide once it has the forces of the tentative mode.
const PD_NONE: u32 = 0u;
/// Friction tentatively STICK: kept if the needed friction is within f_k N.
const PD_STICK: u32 = 1u;
/// Rigid contact just made: the Painleve and N < 0 checks.
const PD_SETTLE: u32 = 2u;
/// Rigid impact: would the chatter run out within the threshold (persistent contact tried)?
const PD_CHATTER: u32 = 3u;
/// The first evaluation of a run: settle the material placed on the tray.
const PD_INIT: u32 = 4u;

/// Advance from (tau, s0) over h into s1; returns true on a Painleve case.

fn halt(bits: u32) {
    status |= bits | S_DONE;
}

/// The rare part of deciding an evaluation at s0 (k1, g0 and the aux are those of s0 in the
/// current mode): the first settle, the rigid checks. Returns true when the mode changed and
/// s0 must be evaluated again.
fn decide_rare() -> bool {
    if (pend == PD_INIT) {
        pend = PD_NONE;
        if (KMAX > 0u) {
            // Material placed on the tray moves with it (v_r = 0) unless given a velocity.
            settle_contact((flags & F_INIT_STUCK) != 0u);
        }
        return true;
    }
    var again = false;
    if (CONTACT == 2u) {
        if (pend == PD_SETTLE) {
            pend = PD_NONE;
            if (ax_pl) {
                halt(S_PAINLEVE);
            } else if (ax_n[0] < 0.0) {
                flags &= ~F_RIGID_CONTACT;
                fric = FREE;
                again = true;
            }
        }
        if (pend == PD_CHATTER) {
            pend = PD_NONE;
            let a_n = ax_n[0] / P.m_t;
            flags &= ~F_RIGID_CONTACT;
            fric = FREE;
            if (a_n > 0.0 && 2.0 * P.e * abs(td_vn) / ((1.0 - P.e) * a_n) < P.chatter_t) {
                // The chatter would run out: a plastic impact instead (counted at the touchdown),
                // and the rebounds it cuts off.
                count_chatter_tail(td_vn);
                copy_saved_s0();
                acc[A_IMP_FRIC] = saved_imp.x;
                acc[A_IMP_CONT] = saved_imp.y;
                acc[A_IMP_DRIVE] = saved_imp.z;
                if (!impact(0.0)) {
                    halt(S_PAINLEVE);
                } else {
                    plastic();
                }
            }
            // Otherwise a rebound: a new flight from here (sync_flight records it).
            again = true;
        }
    }
    return again;
}

// Rare work a lane waits for (`rare`): done in the rare phase of the main loop, which runs once
// per HOT_ITERS integration iterations for all lanes of a SIMD group.
const R_NONE: u32 = 0u;
/// An evaluation to decide: the first settle, the rigid Painleve/N < 0 and chatter checks.
const R_DECIDE: u32 = 1u;
/// A rigid touchdown (impact law).
const R_TOUCHDOWN: u32 = 2u;
/// A piece ended at a mark or at the cycle end (tau, grid already advanced).
const R_COMPLETE: u32 = 3u;
/// A piece of zero length: complete it.
const R_ZERO: u32 = 4u;
/// A mark is due right now.
const R_MARK_NOW: u32 = 5u;
/// The marks of the run's first instant.
const R_START: u32 = 6u;

var<private> rare: u32;
var<private> ready: bool;
var<private> trial_fly: bool;
/// The trial is a skipping piece of a pressed lump (its end from `pressed_patch_s1`).
var<private> trial_qs: bool;
/// The contact force at the first grid point of that piece (to first order from its start;
/// after a rigid landing no sample is taken before: the piece begins at the landing).
var<private> qs_n_first: f32;
/// Its transient is negligible (TR_EPS): the span samples r and N.
var<private> qs_quiet: bool;

/// s0 moves to the end of the trial: RK4's increment added with compensation, the coordinates
/// of a closed-form flight taken as they are (their compensation void).
fn accept_step() {
    let closed = trial_fly || trial_qs;
    if (MACHINE == 0u && closed) {
        // Only the lump moved (the stages were not used): s1 is s0 with its closed-form state.
        copy_s1_s0();
    } else {
        accept_comp();
    }
    if (trial_fly) {
        s0[I_U] = s1[I_U];
        s0[I_VU] = s1[I_VU];
        s0[I_R] = s1[I_R];
        s0[I_RV] = s1[I_RV];
    }
    if (KMAX > 0u && (closed || fric == STICK)) {
        cmp[I_U] = select(cmp[I_U], 0.0, closed);
        cmp[I_VU] = 0.0;
        cmp[I_R] = select(cmp[I_R], 0.0, closed);
        cmp[I_RV] = select(cmp[I_RV], 0.0, closed);
    }
}

/// One integration iteration: plan a piece if ready, then one whole trial in straight-line
/// code (RK4 stages, the end evaluation, what it means). An evaluation at s0 after a change of
/// mode is a trial of length 0. Straight-line stages keep their values out of loop-carried
/// variables (every store to one costs a masked read-modify-write on llvmpipe), and stages at
/// equal times share their sin/cos.
fn hot() {
    if (ready) {
        ready = false;
        let pause = disp.pause_cycle != 0u && cyc >= disp.pause_cycle;
        if (steps >= disp.budget || work >= stop_at || pause) {
            stop = true;
            paused = pause;
            flags |= F_K1_VALID;
            return;
        }
        plan();
    }
    if (rare != R_NONE) {
        return;
    }
    if (trial_req >= 0.0) {
        h_trial = trial_req;
        t_end = select(tau + trial_req, t_piece, !loc);
        trial_req = -1.0;
    }
    let ev = need_eval;
    let h = select(h_trial, 0.0, ev);
    let te = select(t_end, tau, ev);
    // A lump in closed-form flight needs no stages for itself: its end comes from the
    // lift-off state (over a kinematic tray rhs patches st).
    let fly = CF && (flags & F_FLIGHT) != 0u && !ev;
    trial_fly = fly;
    let qs = CF && MACHINE == 0u && pc_qs && !ev;
    trial_qs = qs;
    cf_patch = false;
    // Trials that would discard their RK4 stages do not run them: an evaluation at s0 (it
    // uses the end evaluation only), and over a kinematic tray a closed-form trial, whose
    // lump's end state comes from its closed form and whose quadratures come from it too
    // (pressed) or stay as they are (in flight their rates are exactly zero: RK4 added zeros).
    // Where the driver skips a branch that no lane takes (llvmpipe of Mesa 25; 22.3 runs every
    // branch masked), a SIMD group of such lanes skips three evaluations. Rows are
    // bit-identical to running them (SKIP_STAGES off).
    let lean_ok = (disp.skip & SKIP_STAGES) != 0u;
    let closed = CF && MACHINE == 0u && (fly || qs) && lean_ok;
    var pl = false;
    if (!(closed || (ev && lean_ok))) {
        rk_stage1(h);
        rhs(tau + 0.5 * h);
        pl = ax_pl;
        rk_stage2(h);
        rhs(tau + 0.5 * h);
        pl = pl || ax_pl;
        rk_stage3(h);
        rhs(te);
        pl = pl || ax_pl;
        rk_final(h);
    }
    if (CF && MACHINE != 0u && fly) {
        flight_fix_s1();
    }
    if (qs) {
        pressed_patch_s1(te);
    }
    if (ev || (closed && fly)) {
        copy_s0_st();
    } else {
        copy_s1_st();
    }
    cf_patch = MACHINE == 0u && fly;
    rhs(te);
    if (cf_patch) {
        copy_st_s1();
        cf_patch = false;
    }
    trial_pl = (pl && !fly) || ax_pl;
    events();
    need_eval = false;
    if (!ev) {
        end_of_trial();
    } else {
        // k1, g0 and the aux are now those of s0 in the current mode.
        copy_dv_k1();
        copy_gev_g0();
        var again = false;
        if (KMAX > 0u && pend == PD_STICK) {
            pend = select(PD_NONE, PD_SETTLE, settle_next);
            settle_next = false;
            // N_1 = max(0, ...) (MODEL.md 3): a contact closing at N_1 = 0 rounds either way.
            if (abs(ax_star) <= P.f_k * max(ax_n[0], 0.0)) {
                s0[I_VU] = ax_vx;
                cmp[I_VU] = 0.0;
            } else {
                fric = SLIDE;
                sigma = select(1.0, -1.0, ax_star > 0.0);
                again = true;
            }
        }
        if (again) {
            need_eval = true;
        } else if (pend != PD_NONE) {
            rare = R_DECIDE;
        } else {
            sync_flight();
            if ((flags & F_CYCLE_START) != 0u) {
                flags &= ~F_CYCLE_START;
                rare = R_START;
            } else {
                ready = true;
            }
        }
    }
}

/// The trial reached its end s1 (events there in gev).
fn end_of_trial() {
    if (!loc) {
        if (trial_pl) {
            halt(S_PAINLEVE);
            return;
        }
        if (nonfinite(sum_s1())) {
            halt(S_NONFINITE);
            return;
        }
        // The first event of the trial, by the linear estimate of its crossing.
        var best = 2.0;
        var bi = NEV;
        var now = false;
        var ga = 0.0;
        var gb = 0.0;
        for (var i = 0u; i < NEV; i++) {
            // Armed: clearly positive at the start (beyond the rounding noise of the end).
            var armed = g0[i] > gno[i];
            if (CONTACT == 2u && i == 0u && !rigid_contact()) {
                // Right after a rebound the gap is 0 and opening.
                armed = g0[0] > 0.0 || (g0[0] == 0.0 && k1[I_R] > 0.0);
            }
            var est = 2.0;
            var due_now = false;
            if (armed && gev[i] <= 0.0) {
                est = g0[i] / (g0[i] - gev[i]);
            } else if (CONTACT == 1u && i <= EV_FR && !armed && gev[i] < -gno[i]
                && gev[i] < g0[i] && events_here < 4u) {
                // A contact or friction function that starts on or past its boundary and
                // ends clearly past it: due now (e.g. another event of the same step was
                // located first; without this a layer can fall through the one below). Not
                // after several events at one point: a stick/slip pair on its boundary would
                // fire each other without end (the reference's repeat guard).
                est = 0.0;
                due_now = true;
            }
            if (est < best) {
                best = est;
                now = due_now;
                bi = i;
                ga = g0[i];
                gb = gev[i];
            }
        }
        if (bi != NEV) {
            // Locate the root of event bi (Illinois), re-integrating from s0.
            loc = true;
            loc_final = false;
            lbi = bi;
            if (now) {
                // Due now: the final trial is of length 0.
                loc_final = true;
                lb = 0.0;
                trial_req = 0.0;
                return;
            }
            la = 0.0;
            lga = ga;
            lb = 1.0;
            lgb = gb;
            lside = 0;
            lit = 0u;
            trial_req = loc_next();
            return;
        }
    } else if (!loc_final) {
        var gc = 0.0;
        for (var i = 0u; i < NEV; i++) {
            if (i == lbi) {
                gc = gev[i];
            }
        }
        if (gc > 0.0) {
            la = lc;
            lga = gc;
            if (lside == -1) {
                lgb *= 0.5;
            }
            lside = -1;
        } else {
            lb = lc;
            lgb = gc;
            if (lside == 1) {
                lga *= 0.5;
            }
            lside = 1;
        }
        lit += 1u;
        trial_req = loc_next();
        // A final trial to lb right after this one ended there would repeat it bit for bit:
        // this trial's end is the event point.
        if (!(loc_final && gc <= 0.0)) {
            return;
        }
        trial_req = -1.0;
    }
    // s0 moves to the trial's end: the piece's end (no event), or the located event's time
    // (aux at the new s0, mode before the event). One place for both: on llvmpipe every
    // statement costs every iteration, whatever the branch.
    let at_event = loc;
    let skipped = CF && MACHINE == 0u && (trial_fly || trial_qs) && pc_n > 1u;
    let ta = tau;
    let va = s0[I_RV];
    accept_step();
    let h = select(h_trial, lb * h_piece, at_event);
    if (!at_event) {
        copy_dv_k1();
        copy_gev_g0();
        // Constrained coordinates stay on their constraint.
        if (KMAX > 0u) {
            if (fric == STICK) {
                s0[I_VU] = ax_vx;
            }
            if (CONTACT == 2u && rigid_contact()) {
                s0[I_R] = 0.0;
                s0[I_RV] = 0.0;
                cmp[I_R] = 0.0;
                cmp[I_RV] = 0.0;
            }
        }
    }
    segment(h);
    if (skipped && started()) {
        skipped_samples(ta, select(t_piece, ta + h, at_event), va, s0[I_RV]);
    }
    if (!at_event) {
        reach_piece_end();
        if (pc_mark || pc_end) {
            rare = R_COMPLETE;
        } else {
            ready = true;
        }
        return;
    }
    tau += h;
    pass_grid_before(tau);
    pc_n = 1u;
    pc_qs = false;
    loc = false;
    loc_final = false;
    events_here += 1u;
    if (events_here > 1000u) {
        halt(S_NONFINITE);
        return;
    }
    if (CONTACT == 2u && lbi == 0u && !rigid_contact()) {
        rare = R_TOUCHDOWN;
        return;
    }
    transition(lbi);
    need_eval = true;
}

/// The rare phase of a lane: what `rare` asks for, then marks; ends ready or evaluating.
fn rare_phase() {
    need_eval = false;
    do_marks = false;
    at_start = false;
    var td = rare == R_TOUCHDOWN;
    if (rare == R_DECIDE) {
        if (decide_rare()) {
            need_eval = true;
        } else if ((status & S_DONE) == 0u) {
            sync_flight();
            if ((flags & F_CYCLE_START) != 0u) {
                flags &= ~F_CYCLE_START;
                do_marks = true;
                at_start = true;
            }
        }
    } else if (rare == R_COMPLETE || rare == R_ZERO) {
        if (rare == R_ZERO) {
            reach_piece_end();
        }
        do_marks = pc_mark || pc_end;
        at_start = pc_end;
        if (pc_end) {
            end_cycle();
        }
    } else if (rare == R_MARK_NOW) {
        do_marks = true;
    } else if (rare == R_START) {
        do_marks = true;
        at_start = true;
    }
    rare = R_NONE;
    if (do_marks && (status & S_DONE) == 0u) {
        marks(at_start);
        td = td || imp_td;
        imp_td = false;
    }
    if (td && (status & S_DONE) == 0u) {
        touchdown();
        need_eval = true;
    }
    if ((status & S_DONE) != 0u) {
        return;
    }
    if (!need_eval) {
        ready = true;
    }
}

var<private> stop: bool;
var<private> stop_at: u32;
/// Stopped at the start of the pause cycle (`Dispatch::pause_cycle`): not counted as left.
var<private> paused: bool;

@compute @workgroup_size(WG_SIZE)
fn integrate(@builtin(global_invocation_id) gid: vec3<u32>) {
    idx = gid.x;
    if (idx >= disp.n) {
        return;
    }
    P = params[idx];
    load();
    if ((status & S_DONE) != 0u) {
        return;
    }
    pend = PD_NONE;
    if ((flags & F_NEED_SETTLE) != 0u) {
        flags &= ~F_NEED_SETTLE;
        pend = PD_INIT;
    }
    // A run starts with an evaluation at s0; a lane that stopped ready to plan resumes with the
    // k1 and g0 it kept (below), so a run resumes bit for bit where a submission stopped.
    need_eval = true;
    settle_next = false;
    cf_patch = false;
    trial_pl = false;
    trial_req = -1.0;
    loc = false;
    loc_final = false;
    imp_td = false;
    rare = R_NONE;
    ready = false;
    if ((flags & F_K1_VALID) != 0u) {
        // Stopped where it was ready to plan: k1 and g0 are those it had (an evaluation at s0
        // would not repeat them bit for bit: after a compensated step s0 is not where they
        // were taken, and after a cycle end neither is the time).
        flags &= ~F_K1_VALID;
        load_k1();
        load_g0();
        need_eval = false;
        ready = true;
    }
    steps = 0u;
    work = 0u;
    stop = false;
    paused = false;
    // llvmpipe ends an invocation's loops after 65,535 iterations in all; the host sets a
    // limit below that on software adapters (0 = none). A lane stops only where it is ready
    // to plan a piece, which is never more than STRETCH iterations away.
    let limit = select(disp.work_limit, 0xffffffffu, disp.work_limit == 0u);
    stop_at = select(0u, limit - STRETCH * WORK_ITER, limit > STRETCH * WORK_ITER);
    // Tests stand in for that limiter where the driver has none: `cut_start`, `cut_reached`
    // (shaders/cut_hook.wgsl, joined only into a variant with `cut_hook`; in any other the
    // generated header's stubs, which never cut).
    cut_start();
    loop {
        if ((status & S_DONE) != 0u || stop || cut_reached()) {
            break;
        }
        // The hot loop: integration only. A lane that needs rare work leaves it and waits;
        // the loop ends when every lane waits or after hot_iters iterations.
        var it = 0u;
        loop {
            if (rare != R_NONE || stop || (status & S_DONE) != 0u || it >= disp.hot_iters
                || cut_reached()) {
                break;
            }
            it += 1u;
            work += WORK_ITER;
            hot();
        }
        work += WORK_ITER;
        if (rare != R_NONE && (status & S_DONE) == 0u) {
            rare_phase();
        }
    }
    if (!stop && (status & S_DONE) == 0u) {
        // The loop ended neither at a stop nor at the end: the adapter's loop limiter cut it.
        status |= S_CUT;
        atomicMax(&progress[3], idx + 1u);
    }
    store();
    if ((status & S_DONE) == 0u && !paused) {
        atomicAdd(&progress[0], 1u);
    }
    let lo = atomicAdd(&progress[1], steps);
    if (lo + steps < lo) {
        atomicAdd(&progress[2], 1u);
    }
}
