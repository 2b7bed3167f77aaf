//! The warm step's shortcuts and starts: the active-set QP leaves the closed loops' values as
//! the interior-point QPs give them; a QP whose equality rows are infeasible (the linearized
//! nonholonomic model at rest cannot reach x* exactly) skips the interior-point QPs; a
//! non-nominal step warm-started from the re-anchored plan needs no more SQP iterations away
//! from x* than a nominal one. Counts, not times.

mod common;

use common::paper_starts;
use tmpc::{Controller, ControllerSettings, OcpSpec, SqpSettings, State, StepReport};

/// The reports of `passes` passes of the three Section VI loops (60 steps each; step index,
/// measured state, report), with `noise` (one draw per state component) added to the state
/// after every step and the position projected back onto C; without noise the loops are left
/// as the model gives them.
fn loops_with(
    n: usize,
    settings: ControllerSettings,
    passes: usize,
    mut noise: Option<&mut dyn FnMut() -> f64>,
) -> Vec<(usize, State, StepReport)> {
    let mut ctrl = Controller::new(OcpSpec::paper(n), settings).unwrap();
    let mut out = Vec::new();
    for x0 in (0..passes).flat_map(|_| paper_starts()) {
        ctrl.reset();
        let mut x = x0;
        for k in 0..60 {
            let r = ctrl.step_report(&x).unwrap();
            out.push((k, x, r));
            x = ctrl.ocp().model().f(&x, &r.input);
            if let Some(noise) = noise.as_mut() {
                x += State::new(noise(), noise(), noise());
                let p = ctrl.ocp().workspace().nearest_point(&x.xy());
                x[0] = p[0];
                x[1] = p[1];
            }
        }
    }
    out
}

/// The warm-step reports of the three Section VI loops (60 steps), with seeded uniform state
/// noise of size `sigma` after every step (projected back onto C).
fn loops(n: usize, settings: ControllerSettings, sigma: f64) -> Vec<(State, StepReport)> {
    let mut seed = 0x1234_5678u64;
    let mut noise = move || {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 2.0 * sigma
    };
    let noise: Option<&mut dyn FnMut() -> f64> = if sigma > 0.0 { Some(&mut noise) } else { None };
    loops_with(n, settings, 1, noise)
        .into_iter()
        .filter(|(k, _, _)| *k > 0)
        .map(|(_, x, r)| (x, r))
        .collect()
}

/// All reports of the five passes of `examples/warm_step_stats.rs` (its seeded Gaussian state
/// noise of standard deviation `sigma`), cold steps included.
fn gaussian_loops(
    n: usize,
    settings: ControllerSettings,
    sigma: f64,
) -> Vec<(usize, State, StepReport)> {
    let mut normal = common::normal_source(0x5eed);
    let mut noise = move || sigma * normal();
    loops_with(n, settings, 5, Some(&mut noise))
}

fn with_sqp(sqp: SqpSettings) -> ControllerSettings {
    ControllerSettings {
        sqp,
        ..ControllerSettings::default()
    }
}

#[test]
fn active_set_qp_keeps_the_closed_loop_values() {
    for n in [1, 5, 10] {
        let on = loops(n, ControllerSettings::default(), 0.0);
        let off = loops(
            n,
            with_sqp(SqpSettings {
                active_set_qp: false,
                ..SqpSettings::default()
            }),
            0.0,
        );
        let (mut qps, mut shortcut) = (0, 0);
        for ((xa, a), (xb, b)) in on.iter().zip(&off) {
            // the same loops: values to the SQP's tolerances, in the units of V; near x* the
            // OCP is degenerate (flat), so the inputs, and the states after them, may differ by
            // 1e-4 while the values agree
            assert!((xa - xb).amax() <= 1e-3, "N={n}: states {xa} vs {xb}");
            assert!(
                (a.value - b.value).abs() <= 1e-8 * b.value.abs().max(1.0),
                "N={n}: value {} with the active-set QP, {} without",
                a.value,
                b.value
            );
            qps += a.sqp.iterations;
            shortcut += a.sqp.active_set_qps;
        }
        // most QPs of a warm step keep the active set of the previous one
        assert!(
            shortcut * 10 >= qps * 8,
            "N={n}: {shortcut} of {qps} QPs by the active-set QP"
        );
    }
}

#[test]
fn infeasible_linearization_at_rest_skips_the_interior_point_qps() {
    // real-time mode at N = 10 from the parallel-parking start: the robot ends 5e-8 from x*,
    // where the linearized equality rows are infeasible by about 1e-8; the interior-point
    // method needed its 200-iteration cap twice per step there (416 iterations) before the
    // elastic QP. Now the active-set QP proves the infeasibility: the converged controller goes
    // on with the elastic QP, the real-time one applies its certified candidate.
    use tmpc::SqpStatus;
    // with the near-target start the loop parks by another path, which does not pass through
    // that state: the case is run with it off, and with it on for the interior-point bound
    for (real_time, near) in [(true, false), (false, false), (true, true), (false, true)] {
        let settings = ControllerSettings {
            real_time,
            near_target_start: near,
            ..ControllerSettings::default()
        };
        let mut ctrl = Controller::new(OcpSpec::paper(10), settings).unwrap();
        let mut x = State::new(1.5, -1.5, 0.0);
        let (mut most, mut elastic, mut infeasible) = (0, 0, 0);
        for k in 0..60 {
            let r = ctrl.step_report(&x).unwrap();
            if k > 0 {
                most = most.max(r.sqp.qp_iterations);
                elastic += r.sqp.elastic_qps;
                infeasible += usize::from(r.sqp.status == SqpStatus::InfeasibleSubproblem);
            }
            x = ctrl.ocp().model().f(&x, &r.input);
        }
        if real_time && !near {
            assert!(
                infeasible > 0,
                "the case no longer reaches the infeasible linearization"
            );
            assert_eq!(elastic, 0, "real-time mode solved elastic QPs");
        }
        assert!(
            most <= 60,
            "real_time={real_time}, near={near}: a warm step took {most} interior-point iterations"
        );
    }
}

#[test]
fn reanchored_noisy_steps_need_no_more_iterations_than_nominal_ones_away_from_x_star() {
    let target = State::new(1.5, 1.5, 0.0);
    for n in [1, 5] {
        let mean_far = |reports: &[(State, StepReport)]| {
            let far: Vec<_> = reports
                .iter()
                .filter(|(x, _)| (x - target).amax() >= 0.2)
                .collect();
            far.iter().map(|(_, r)| r.sqp.iterations).sum::<usize>() as f64 / far.len() as f64
        };
        let nominal = mean_far(&loops(n, ControllerSettings::default(), 0.0));
        let noisy = mean_far(&loops(n, ControllerSettings::default(), 1e-3));
        assert!(
            noisy <= nominal + 0.25,
            "N={n}: {noisy:.2} SQP iterations per noisy step, {nominal:.2} per nominal one"
        );
    }
}

#[test]
fn nearly_consistent_linearization_is_not_declared_infeasible() {
    // real-time mode at N = 5 from 5e-8 beside x*: the linearized equality rows are
    // inconsistent by about 2e-10, below the SQP's feasibility tolerance (1e-9), and the
    // interior-point QPs solve them; the active-set QP's certificate bounds the residual by
    // less than that and must not end the step as infeasible (it did at 31 of 39 steps).
    // accept_tolerance 1e-8: with the default 1e-7 a robot 5e-8 beside x* is already within
    // the terminal tolerance, its cheapest admissible plan is the turn on the spot (here: rest),
    // and it never drives the small correction whose linearizations this test is about
    use tmpc::{SqpStatus, StepPath};
    let run = |active_set_qp: bool| {
        let settings = ControllerSettings {
            real_time: true,
            accept_tolerance: 1e-8,
            sqp: SqpSettings {
                active_set_qp,
                ..SqpSettings::default()
            },
            ..ControllerSettings::default()
        };
        let mut ctrl = Controller::new(OcpSpec::paper(5), settings).unwrap();
        let mut x = State::new(1.5, 1.5 + 5e-8, 0.0);
        let (mut infeasible, mut applied) = (0, 0);
        for k in 0..40 {
            let r = ctrl.step_report(&x).unwrap();
            if k > 0 {
                infeasible += usize::from(r.sqp.status == SqpStatus::InfeasibleSubproblem);
                applied += usize::from(r.path == StepPath::Sqp);
            }
            x = ctrl.ocp().model().f(&x, &r.input);
        }
        (infeasible, applied)
    };
    let (with, without) = (run(true), run(false));
    assert_eq!(
        with.0, without.0,
        "infeasible steps: {with:?} vs {without:?}"
    );
    assert!(
        with.1 + 3 >= without.1,
        "SQP results applied: {} with the active-set QP, {} without",
        with.1,
        without.1
    );
}

#[test]
fn a_slow_screened_qp_gives_way_to_the_full_qp() {
    // under Gaussian state noise of 1e-2 (the seeded source of examples/warm_step_stats.rs) a
    // screened QP (a shortcut) ran to Clarabel's cap of 200 iterations before the full QP was
    // solved (210 interior-point iterations in one warm step at N = 5); it is dropped after 50
    let most = gaussian_loops(5, ControllerSettings::default(), 1e-2)
        .iter()
        .filter(|(k, _, _)| *k > 0)
        .map(|(_, _, r)| r.sqp.qp_iterations)
        .max()
        .unwrap_or(0);
    assert!(
        most < 200,
        "a warm step took {most} interior-point iterations"
    );
}

/// Under state noise, the correction is added to a re-anchored warm start only while it is
/// smooth: near x*, where every step re-plans a small maneuver, it is as random as the noise.
/// The noisy loops then need fewer SQP iterations with the prediction than without it (with
/// the correction always added they needed more: 3.95 against 3.93 per step at N = 5), and
/// fewer steps run to the warm iteration cap.
#[test]
fn noisy_steps_add_the_correction_only_while_it_is_smooth() {
    for n in [1, 5] {
        let stats = |prediction: bool| {
            let settings = ControllerSettings {
                warm_start_prediction: prediction,
                ..ControllerSettings::default()
            };
            let reports = loops(n, settings, 1e-3);
            let its: usize = reports.iter().map(|(_, r)| r.sqp.iterations).sum();
            let capped = reports
                .iter()
                .filter(|(_, r)| r.sqp.status == tmpc::SqpStatus::IterationLimit)
                .count();
            (its as f64 / reports.len() as f64, capped)
        };
        let (with, capped_with) = stats(true);
        let (without, capped_without) = stats(false);
        assert!(
            with <= 0.97 * without,
            "N={n}: {with:.2} SQP iterations per noisy step with the prediction, {without:.2} without"
        );
        assert!(
            capped_with <= capped_without + 2,
            "N={n}: {capped_with} steps at the iteration cap with the prediction, {capped_without} without"
        );
    }
}

/// The converged warm step takes its SQP steps in full (`warm_full_steps`): near x*, under
/// state noise, the l1 merit rejected good Newton steps (a cost almost flat along the lateral
/// offset, the dynamics' curvature raising the infeasibility at second order) and the
/// backtracked steps crept to the warm iteration cap, where the step applies the certified
/// candidate or the unfinished iterate instead of the optimum. With full steps few noisy steps
/// end at the cap: 2 / 1 of 885 at N = 1 / 5, against 21 / 2 with the line search (25 / 9
/// before a capped iterate was repaired and applied, which gives the line search's later steps
/// better warm starts, so at N = 5 only the absolute bound discriminates), and the noise-free
/// closed loops keep their values. (Gaussian noise of sigma = 1e-3, the seeded
/// source of `examples/warm_step_stats.rs`, its five passes of the three loops.)
#[test]
fn full_warm_steps_keep_noisy_steps_off_the_iteration_cap() {
    // the steps near x* from the re-anchored shift, where the line search crept to the cap (the
    // near-target start, tested below, starts them elsewhere)
    let settings = |full: bool| ControllerSettings {
        warm_full_steps: full,
        near_target_start: false,
        ..ControllerSettings::default()
    };
    for n in [1, 5] {
        let capped = |full: bool| {
            let reports = gaussian_loops(n, settings(full), 1e-3);
            for (_, _, r) in &reports {
                // every step certified: the applied sequence is admissible
                assert!(
                    r.max_violation <= 1e-7,
                    "N={n}: applied violation {:.1e}",
                    r.max_violation
                );
            }
            reports
                .iter()
                .filter(|(k, _, r)| *k > 0 && r.sqp.status == tmpc::SqpStatus::IterationLimit)
                .count()
        };
        let (c_full, c_back) = (capped(true), capped(false));
        eprintln!("N={n}: capped {c_full} full, {c_back} backtracked");
        assert!(
            c_full <= 3 && c_full <= c_back && (n > 1 || (c_back >= 5 && 5 * c_full <= c_back)),
            "N={n}: {c_full} noisy steps at the iteration cap with full steps, {c_back} with the line search"
        );
        // noise-free: the same closed loops, values to 1e-9 max(V, 1) and states to
        // accept_tolerance (near x* the OCP is degenerate: two converged runs can stop at points
        // a few 1e-9 apart along its flat directions, with values 1e-13 apart)
        let (a, b) = (
            loops(n, settings(true), 0.0),
            loops(n, settings(false), 0.0),
        );
        for ((xa, ra), (xb, rb)) in a.iter().zip(&b) {
            assert!(
                (xa - xb).amax() <= 1e-7,
                "N={n}: closed loops differ: {xa:?} vs {xb:?}"
            );
            assert!(
                (ra.value - rb.value).abs() <= 1e-9 * ra.value.max(1.0),
                "N={n}: values {} vs {}",
                ra.value,
                rb.value
            );
        }
    }
}

/// Full steps are confined to the converged warm step: the cold multistart and the real-time
/// mode's one QP keep the line search, so switching `warm_full_steps` leaves them bit for bit.
#[test]
fn full_warm_steps_leave_the_cold_solve_and_the_real_time_mode_alone() {
    for n in [1, 5] {
        let settings = |full: bool, real_time: bool| ControllerSettings {
            warm_full_steps: full,
            real_time,
            ..ControllerSettings::default()
        };
        for x0 in paper_starts() {
            let mut on = Controller::new(OcpSpec::paper(n), settings(true, false)).unwrap();
            let mut off = Controller::new(OcpSpec::paper(n), settings(false, false)).unwrap();
            let (a, b) = (on.solve(&x0).unwrap(), off.solve(&x0).unwrap());
            assert_eq!(
                a.cost.to_bits(),
                b.cost.to_bits(),
                "N={n}: cold solves differ"
            );
            assert_eq!(a.total_iterations, b.total_iterations, "N={n}");
        }
        let (a, b) = (
            loops(n, settings(true, true), 1e-3),
            loops(n, settings(false, true), 1e-3),
        );
        for ((xa, ra), (xb, rb)) in a.iter().zip(&b) {
            assert_eq!(xa, xb, "N={n}: real-time loops differ");
            assert_eq!(ra.value.to_bits(), rb.value.to_bits(), "N={n}");
            assert_eq!(ra.sqp.iterations, rb.sqp.iterations, "N={n}");
        }
    }
}

/// The near-target start (`ControllerSettings::near_target_start`): under Gaussian state noise
/// of sigma = 1e-3 a parked robot hovers within about 0.06 of x*, where every measured state asks
/// for a new maneuver; started from the leading-order prediction (with estimated multipliers)
/// those steps need at most half the SQP iterations of the re-anchored shift, every step stays
/// certified, and at equal measured states the values are equal to the solves' tolerance (the
/// same local minima; the noisy loops part later, their sums of values agree to 1e-4). The
/// noise-free loops (nominal steps, which near x* start there too) keep their states to 1e-6
/// and values to 5e-8 relative (measured 8e-8 and 5e-10) in at least 10 % fewer SQP
/// iterations (227 against 287 at N = 1, 269 against 369 at N = 5).
#[test]
fn the_near_target_start_halves_the_noisy_iterations_near_x_star() {
    let settings = |near: bool| ControllerSettings {
        near_target_start: near,
        ..ControllerSettings::default()
    };
    for n in [1, 5] {
        let run = |near: bool| {
            let reports = gaussian_loops(n, settings(near), 1e-3);
            let target = *Controller::new(OcpSpec::paper(n), settings(near))
                .unwrap()
                .ocp()
                .target();
            let near_steps: Vec<_> = reports
                .iter()
                .filter(|(k, x, _)| *k > 0 && (x - target).amax() < 0.1)
                .collect();
            for (_, _, r) in &reports {
                assert!(
                    r.max_violation <= 1e-7,
                    "N={n}: applied violation {:e}",
                    r.max_violation
                );
            }
            let its = near_steps
                .iter()
                .map(|(_, _, r)| r.sqp.iterations)
                .sum::<usize>() as f64
                / near_steps.len() as f64;
            let cost: f64 = reports.iter().map(|(_, _, r)| r.value).sum();
            (near_steps.len(), its, cost, reports)
        };
        let ((k_on, on, c_on, r_on), (k_off, off, c_off, r_off)) = (run(true), run(false));
        // at the same measured state the same value (the same local minimum): two converged
        // solves agree to their KKT tolerance, absolute below V = 1 (values of 1e-2 near x*
        // differ by up to 1.4e-8 here); the loops part where such a difference changes a
        // later measured state by more than 1e-9
        let (mut same, mut worst, mut parted) = (0, 0.0_f64, 0);
        for ((_, xa, ra), (_, xb, rb)) in r_on.iter().zip(&r_off) {
            if (xa - xb).amax() > 1e-9 {
                parted += 1;
            } else {
                same += 1;
                worst = worst.max((ra.value - rb.value).abs() / ra.value.max(1.0));
            }
        }
        eprintln!("N={n}: {same} equal states (values {worst:.1e} apart), {parted} apart");
        assert!(
            same >= 300 && worst <= 5e-8,
            "N={n}: values {worst:e} apart at equal states"
        );
        assert!(
            k_on >= 200 && k_off >= 200,
            "N={n}: {k_on}, {k_off} steps near x*"
        );
        assert!(
            2.0 * on <= off,
            "N={n}: {on:.2} iterations near x* against {off:.2}"
        );
        assert!(
            (c_on - c_off).abs() <= 1e-4 * c_off,
            "N={n}: sums of values {c_on} and {c_off}"
        );
        // noise-free (nominal steps; near x* they start from the prediction too): the same
        // closed loops to the solves' tolerance, in fewer SQP iterations
        let (a, b) = (
            loops(n, settings(true), 0.0),
            loops(n, settings(false), 0.0),
        );
        let (mut dx, mut dv) = (0.0_f64, 0.0_f64);
        for ((xa, ra), (xb, rb)) in a.iter().zip(&b) {
            dx = dx.max((xa - xb).amax());
            dv = dv.max((ra.value - rb.value).abs() / ra.value.max(1.0));
        }
        let its =
            |r: &[(State, StepReport)]| r.iter().map(|(_, r)| r.sqp.iterations).sum::<usize>();
        let (its_on, its_off) = (its(&a), its(&b));
        eprintln!(
            "N={n} noise-free: states {dx:.1e} and values {dv:.1e} apart, {its_on} against \
             {its_off} SQP iterations"
        );
        assert!(
            dx <= 1e-6 && dv <= 5e-8,
            "N={n}: states {dx:e}, values {dv:e} apart"
        );
        assert!(
            (its_on as f64) <= 0.9 * its_off as f64,
            "N={n}: {its_on} SQP iterations against {its_off}"
        );
    }
}

/// The near-target start scales the free inputs that the leading order puts beyond the
/// wheel-speed limits onto the boundary of U and corrects the terminal inputs to end at x*
/// again. Under noise of sigma = 1e-2 at N = 1 a robot parked within about 0.15 of x* needs
/// maneuvers that saturate U; the unconstrained prediction failed the gate there, and those
/// steps started from the re-anchored shift of the previous, much smaller maneuver (first QP
/// step up to 0.7). Along the five noisy passes of `warm_step_stats` that was 2.72 SQP
/// iterations per warm step, at most 10, 27 steps with 6 or more; now 2.55, at most 7, 2 such
/// steps. Every applied plan is certified.
#[test]
fn the_near_target_start_keeps_saturating_maneuvers_off_the_iteration_tail() {
    let reports = gaussian_loops(1, ControllerSettings::default(), 1e-2);
    let warm: Vec<_> = reports.iter().filter(|(k, _, _)| *k > 0).collect();
    let worst = warm.iter().map(|(_, _, r)| r.sqp.iterations).max().unwrap();
    let slow = warm
        .iter()
        .filter(|(_, _, r)| r.sqp.iterations >= 6)
        .count();
    let mean =
        warm.iter().map(|(_, _, r)| r.sqp.iterations).sum::<usize>() as f64 / warm.len() as f64;
    eprintln!(
        "N=1, sigma=1e-2: {} warm steps, {mean:.2} iterations per step, max {worst}, {slow} with >= 6",
        warm.len()
    );
    for (_, _, r) in &warm {
        assert!(
            r.max_violation <= 1e-7,
            "applied violation {:e}",
            r.max_violation
        );
    }
    assert!(
        worst <= 8 && slow <= 4 && mean <= 2.6,
        "{mean:.2} iterations per step, max {worst}, {slow} steps with >= 6"
    );
}

#[test]
fn the_active_set_updates_follow_a_saturated_stretch_of_u() {
    // The active-set QP's updates, counted in Clarabel solves (one factorization each); the
    // bounds are the counts of the plain primal-dual update (every negative row leaves, every
    // violated row enters), so each part fails without its rule (measured with the wheel-speed
    // rows' penalty only where the Hessian needs it, tests below; with it always: 233 and
    // 1824).
    // (a) Where a QP step leaves U beyond a vertex (two of an input's four rows violated,
    // neither active), the plain update entered both rows, pinning the input to the vertex; at
    // N = 5 that was the wrong guess 9 of 13 times (the less violated row left again at the next
    // update). One face per input enters at a time: fewer solves along the N = 1 loops (one
    // free stage: there the other rule changes neither count), noise-free and under the
    // Gaussian noise of `warm_step_stats` (sigma = 1e-3, five passes).
    let count = |reps: &[(State, StepReport)]| -> (usize, usize) {
        let solves = reps.iter().map(|(_, r)| r.sqp.active_set_solves);
        (solves.clone().sum(), solves.max().unwrap_or(0))
    };
    let (solves, _) = count(&loops(1, ControllerSettings::default(), 0.0));
    assert!(
        solves < 232,
        "N=1: {solves} active-set solves (plain update: 232)"
    );
    let noisy: Vec<(State, StepReport)> = gaussian_loops(1, ControllerSettings::default(), 1e-3)
        .into_iter()
        .filter(|(k, _, _)| *k > 0)
        .map(|(_, x, r)| (x, r))
        .collect();
    let (solves, _) = count(&noisy);
    assert!(
        solves < 1815,
        "N=1, sigma = 1e-3: {solves} active-set solves (plain update: 1815)"
    );
    // (b) A row predicted active at the end of the horizon that should not be turns the
    // multipliers of its face negative along the saturated stretch before it; the plain update
    // dropped the whole stretch and took it back one stage per update (the slowest warm step of
    // the N = 5 loops: 11 solves). At the first update only the latest-stage negative row
    // leaves.
    let (_, most) = count(&loops(5, ControllerSettings::default(), 0.0));
    assert!(
        most <= 8,
        "N=5: a warm step took {most} active-set solves (plain update: 11)"
    );
}

#[test]
fn the_augmented_hessian_penalizes_predicted_active_wheel_speed_rows_only_where_needed() {
    // The exact-Hessian QP adds the penalty of the linearized dynamics rows, which vanishes on
    // the QP's feasible set; the penalty of an inequality row predicted active vanishes only
    // where the row stays active, so a row that leaves bends the step away from the Newton step.
    // The wheel-speed rows predicted active (the only rows active along the noise-free Section
    // VI loops) are penalized only at a weight where the banded Cholesky finds the Hessian not
    // positive definite without them: SQP iterations over the warm steps 258 / 284 at N = 5 /
    // 20, against 269 / 296 with every predicted-active row penalized always. (The rows of g,
    // X and E keep their penalty: without it a robot parked on a vertex target under offsets
    // turned away, tests/test_campaign.py; in this crate's tests the premises of
    // tests/controller.rs's corner target and of the multiplier-estimate test in
    // src/sqp/tests.rs fail then.)
    // An omitted row (g, X, E: not in the screened QP) violated at a solution of the active-set
    // QP that is not yet a KKT point of the screened rows does not end the updates (that
    // solution is the step of a wrong active set): at N = 20 21 interior-point iterations over
    // the warm steps, 34 when such a row sent the step to the interior-point screened QP.
    for (n, most_sqp, most_ipm) in [(5, 262, usize::MAX), (20, 290, 25)] {
        let reps = loops(n, ControllerSettings::default(), 0.0);
        let sqp: usize = reps.iter().map(|(_, r)| r.sqp.iterations).sum();
        let ipm: usize = reps.iter().map(|(_, r)| r.sqp.qp_iterations).sum();
        eprintln!("N={n}: {sqp} SQP iterations, {ipm} interior-point iterations");
        assert!(
            sqp <= most_sqp && ipm <= most_ipm,
            "N={n}: {sqp} SQP iterations (both penalties always: N = 5 269, N = 20 296), \
             {ipm} interior-point iterations (ending the updates at any violated omitted row: \
             N = 20 34)"
        );
    }
}
