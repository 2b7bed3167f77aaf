//! The active-set QP against the full QP solved by Clarabel's interior-point method, at the
//! same SQP iterates (independent solves of the same QP).

use super::*;
use crate::controller::{Controller, ControllerSettings};
use crate::ocp::OcpSpec;
use std::f64::consts::{FRAC_PI_2, PI};
use std::time::{Duration, Instant};

/// Iterates along the Section VI closed loops (the plans of a converged controller), disturbed
/// by seeded noise of size `sigma` so that the QP step is not zero.
fn loop_plans(n: usize, sigma: f64) -> Vec<(State, Vec<Input>, Vec<State>)> {
    let mut ctrl = Controller::new(OcpSpec::paper(n), ControllerSettings::default()).unwrap();
    let mut out = Vec::new();
    let mut seed = 0x51u64;
    let mut noise = move || {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 2.0 * sigma
    };
    for x0 in [
        State::new(-1.5, 1.5, FRAC_PI_2),
        State::new(-1.5, -1.5, PI),
        State::new(1.5, -1.5, 0.0),
    ] {
        ctrl.reset();
        let mut x = x0;
        for _ in 0..40 {
            let u = ctrl.step(&x).unwrap();
            let (pu, px) = ctrl.plan().unwrap();
            let mut pu = pu.to_vec();
            for v in pu.iter_mut() {
                *v += Input::new(noise(), noise());
            }
            out.push((px[0], pu, px.to_vec()));
            x = ctrl.ocp().model().f(&x, &u);
        }
    }
    out
}

#[test]
fn active_set_qp_step_is_the_interior_point_step_of_the_full_qp() {
    for n in [1, 5] {
        let ocp = Ocp::new(OcpSpec::paper(n)).unwrap();
        let mut solver = SqpSolver::new(&ocp, SqpSettings::default()).unwrap();
        let (mut taken, mut compared) = (0, 0);
        let (mut worst_d, mut worst_stationarity) = (0.0_f64, 0.0_f64);
        for (x0, inputs, states) in loop_plans(n, 1e-3) {
            // one SQP iteration from the plan gives the multipliers that predict the active set
            solver.run(&x0, &inputs, Some(&states), 1, WarmMultipliers::Zero);
            let exact = solver.settings.hessian != HessianMode::GaussNewton;
            solver.evaluate(true, exact);
            solver.fill_qp(exact);
            let mut report = SqpReport::not_run(0.0, 0.0);
            let shortcut = solver.solve_active_set(&mut report, Instant::now());
            compared += 1;
            if shortcut != Shortcut::Taken {
                continue;
            }
            taken += 1;
            let d_active: Vec<f64> =
                solver.active_qp.qp.solver.as_ref().unwrap().solution.x[..solver.lay.n].to_vec();
            // the multipliers of the active-set QP, as rows of the full QP (zero elsewhere)
            let z_active = solver
                .active_qp
                .qp
                .solver
                .as_ref()
                .unwrap()
                .solution
                .z
                .clone();
            let mut z = vec![0.0; solver.lay.rows()];
            for (i, &r) in solver.screened.rows.iter().enumerate() {
                z[r] = z_active[i];
            }
            let (outcome, _) = solve_qp(&mut solver.qp);
            assert_eq!(outcome, QpOutcome::Solved);
            let d_full = solver.qp.solver.as_ref().unwrap().solution.x[..solver.lay.n].to_vec();
            let qp = &solver.qp;
            let (n_eq, rows) = (solver.lay.n_eq, solver.lay.rows());
            let objective = |d: &[f64]| {
                let mut o: f64 = qp.q.iter().zip(d).map(|(a, b)| a * b).sum();
                for (s, &v) in qp.p_slots.iter().enumerate() {
                    let (r, c) = (qp.p_pat.rows[s], qp.p_pat.cols[s]);
                    o += if r == c {
                        0.5 * v * d[r] * d[r]
                    } else {
                        v * d[r] * d[c]
                    };
                }
                o
            };
            let residual = |d: &[f64]| {
                let mut h = solver.cons.clone();
                for (s, &v) in qp.a_slots.iter().enumerate() {
                    h[qp.a_pat.rows[s]] += v * d[qp.a_pat.cols[s]];
                }
                h
            };
            // KKT conditions of the full QP at the active-set solution, computed here
            let h = residual(&d_active);
            let primal = h[..n_eq]
                .iter()
                .fold(0.0_f64, |m, v| m.max(v.abs()))
                .max(h[n_eq..].iter().fold(0.0_f64, |m, v| m.max(*v)));
            assert!(primal <= 1e-12, "N={n}: primal residual {primal:e}");
            for r in n_eq..rows {
                assert!(z[r] >= 0.0, "N={n}: row {r} multiplier {}", z[r]);
                assert!(
                    (z[r] * h[r]).abs() <= 1e-14 * (1.0 + z[r].abs()),
                    "N={n}: row {r} complementarity {:e}",
                    z[r] * h[r]
                );
            }
            // stationarity P d + q + A' z = 0 (P stored as its upper triangle), relative to the
            // size of its terms
            let mut g = qp.q.clone();
            let mut size: Vec<f64> = qp.q.iter().map(|v| v.abs()).collect();
            let mut add = |i: usize, v: f64, g: &mut Vec<f64>| {
                g[i] += v;
                size[i] += v.abs();
            };
            for (s, &v) in qp.p_slots.iter().enumerate() {
                let (r, c) = (qp.p_pat.rows[s], qp.p_pat.cols[s]);
                add(r, v * d_active[c], &mut g);
                if r != c {
                    add(c, v * d_active[r], &mut g);
                }
            }
            for (s, &v) in qp.a_slots.iter().enumerate() {
                add(qp.a_pat.cols[s], v * z[qp.a_pat.rows[s]], &mut g);
            }
            let scale = size.iter().fold(1e-12_f64, |m, v| m.max(*v));
            let stationarity = g.iter().fold(0.0_f64, |m, v| m.max(v.abs())) / scale;
            worst_stationarity = worst_stationarity.max(stationarity);
            assert!(
                stationarity <= 1e-8,
                "N={n}: relative stationarity {stationarity:e}"
            );
            // no worse than the interior-point solution, up to what its own violation buys:
            // at the optimum, obj* >= obj(d) - sum |z*| viol(d) for any d
            let h_full = residual(&d_full);
            let viol_full = h_full[..n_eq]
                .iter()
                .map(|v| v.abs())
                .chain(h_full[n_eq..].iter().map(|v| v.max(0.0)))
                .fold(0.0_f64, f64::max);
            let z_l1: f64 = z.iter().map(|v| v.abs()).sum();
            let (o_active, o_full) = (objective(&d_active), objective(&d_full));
            let slack = z_l1 * viol_full + 1e-14 * (1.0 + o_full.abs());
            worst_d = worst_d.max(o_active - o_full);
            assert!(
                o_active <= o_full + slack,
                "N={n}: active-set objective {o_active:e} above the interior point's {o_full:e}"
            );
        }
        // the prediction from one iteration's multipliers holds at most iterates
        assert!(
            taken * 10 >= compared * 7,
            "N={n}: active-set QP taken at {taken} of {compared} iterates"
        );
        eprintln!(
            "N={n}: taken {taken}/{compared}, largest objective excess over the interior point \
             {worst_d:e}, largest relative stationarity {worst_stationarity:e}"
        );
    }
}

#[test]
fn active_set_qp_rejects_a_wrong_active_set() {
    // predicting every U and D row active (nonsense along the loops) must not be taken: the
    // multipliers of the rows that are not active come out negative, or their rows are violated
    let n = 5;
    let ocp = Ocp::new(OcpSpec::paper(n)).unwrap();
    let mut solver = SqpSolver::new(&ocp, SqpSettings::default()).unwrap();
    let mut rejected = 0;
    let plans = loop_plans(n, 1e-3);
    for (x0, inputs, states) in &plans {
        solver.run(x0, inputs, Some(states), 1, WarmMultipliers::Zero);
        solver.evaluate(true, true);
        solver.fill_qp(true);
        for (i, &r) in solver.screened.rows.iter().enumerate() {
            solver.active_qp.active[i] = r >= solver.lay.n_eq;
        }
        let mut report = SqpReport::not_run(0.0, 0.0);
        let outcome = solver.solve_active_set_qp(&mut report);
        if outcome != QpOutcome::Solved || solver.check_active_set(true) != ActiveSetCheck::Kkt {
            rejected += 1;
        }
    }
    assert_eq!(rejected, plans.len());
}

/// A start of Section VI's setup (N = 5) with several local minima, its OCP, a solver and the
/// multistart's initial guesses from it.
fn multistart_start() -> (Ocp, SqpSolver, State, Vec<Vec<Input>>) {
    let ocp = Ocp::new(OcpSpec::paper(5)).unwrap();
    let ctrl = Controller::new(OcpSpec::paper(5), ControllerSettings::default()).unwrap();
    let solver = SqpSolver::new(&ocp, SqpSettings::default()).unwrap();
    let x0 = State::new(1.7945977885489754, -0.7526741919580582, -0.4817541292647971);
    let guesses = ctrl.initial_guesses(&x0).unwrap();
    (ocp, solver, x0, guesses)
}

/// The multistart's duplicate test: a solve that would converge to a known minimum stops as
/// soon as every input is within the radius of it (checked against the definition), earlier
/// than without the test; a solve that converges elsewhere is not touched (same iterates).
#[test]
fn duplicate_stop_ends_runs_that_reach_a_known_minimum_only() {
    let (ocp, mut solver, x0, guesses) = multistart_start();
    // every guess solved to convergence without the test; the first minimum becomes known
    let cap = solver.settings.max_iterations;
    let mut runs = Vec::new();
    for g in &guesses {
        let rep = solver.run(&x0, g, None, cap, WarmMultipliers::Zero);
        assert!(!solver.stopped_as_duplicate());
        runs.push((rep, solver.inputs().to_vec()));
    }
    let (first, rest) = runs.split_first().unwrap();
    assert_eq!(first.0.status, SqpStatus::Converged);
    let known = &first.1;
    let radius = [0.1 * 0.5 * ocp.input_set().limit(), 0.1 * 4.712];
    let within = |u: &[Input]| {
        u.iter()
            .zip(known)
            .all(|(a, b)| (a[0] - b[0]).abs() <= radius[0] && (a[1] - b[1]).abs() <= radius[1])
    };
    solver.set_known_minima(known, radius);
    let (mut stopped, mut untouched) = (0, 0);
    for (g, (rep, inputs)) in guesses[1..].iter().zip(rest) {
        let same_minimum = rep.status == SqpStatus::Converged
            && (rep.cost - first.0.cost).abs() <= 1e-9 * first.0.cost
            && within(inputs);
        let with = solver.run(&x0, g, None, cap, WarmMultipliers::Zero);
        if solver.stopped_as_duplicate() {
            stopped += 1;
            assert!(within(solver.inputs()), "stopped outside the radius");
            assert_eq!(with.status, SqpStatus::IterationLimit);
            assert!(with.iterations <= rep.iterations);
        } else {
            // never near the known minimum: exactly the run without the test
            assert!(
                !same_minimum,
                "a run converging to the known minimum was not stopped"
            );
            assert_eq!(with.iterations, rep.iterations);
            assert_eq!(with.cost.to_bits(), rep.cost.to_bits());
            assert_eq!(solver.inputs(), &inputs[..]);
            untouched += 1;
        }
    }
    assert!(
        stopped >= 3 && untouched >= 3,
        "stopped {stopped}, untouched {untouched}"
    );
    // no minima: the test is off
    solver.set_known_minima(&[], radius);
    solver.run(&x0, &guesses[1], None, cap, WarmMultipliers::Zero);
    assert!(!solver.stopped_as_duplicate());
}

/// The QP deadline (Clarabel's termination callback): a QP solved after it has passed stops at
/// its first interior-point check, as a failure; without a deadline the same QP solves. The
/// deadline of a run is the end of its time budget.
#[test]
fn qp_deadline_stops_the_interior_point_iterations() {
    let ocp = Ocp::new(OcpSpec::paper(5)).unwrap();
    let mut solver = SqpSolver::new(&ocp, SqpSettings::default()).unwrap();
    let (x0, inputs, states) = loop_plans(5, 1e-3).swap_remove(3);
    solver.run(&x0, &inputs, Some(&states), 1, WarmMultipliers::Zero);
    solver.evaluate(true, true);
    solver.fill_qp(true);
    let (free, free_its) = solve_qp(&mut solver.qp);
    assert_eq!(free, QpOutcome::Solved);
    assert!(free_its >= 3, "{free_its} interior-point iterations");
    solver.qp_deadline.set(Some(Instant::now()));
    let (cut, cut_its) = solve_qp(&mut solver.qp);
    assert_eq!(cut, QpOutcome::Failed);
    assert_eq!(cut_its, 0);
    let status = solver.qp.solver.as_ref().unwrap().solution.status;
    assert_eq!(status, SolverStatus::CallbackTerminated);
    // the elastic and the screened QP share it
    copy_into_elastic(&solver.qp, &mut solver.eqp);
    assert_eq!(solve_qp(&mut solver.eqp), (QpOutcome::Failed, 0));
    solver.screened.fill_from(&solver.qp);
    assert_eq!(solve_qp(&mut solver.screened.qp), (QpOutcome::Failed, 0));
    solver.qp_deadline.set(None);
    assert_eq!(solve_qp(&mut solver.qp), (free, free_its));
    // a run sets it from its budget: a budget of a second leaves this QP alone
    solver.settings.time_budget = Some(Duration::from_secs(1));
    let rep = solver.run(&x0, &inputs, Some(&states), 1, WarmMultipliers::Zero);
    assert!(rep.qp_iterations > 0 || rep.active_set_qps > 0);
    let left = solver.qp_deadline.nanos_left();
    assert!(left > 0.5e9 && left <= 1e9, "{left} ns left");
}

/// `set_settings` keeps the screened QP's own iteration cap (it used to reset it to the full
/// QP's), and a new QP cap reaches every QP but the active-set one.
#[test]
fn set_settings_keeps_the_screened_cap() {
    let ocp = Ocp::new(OcpSpec::paper(1)).unwrap();
    let mut solver = SqpSolver::new(&ocp, SqpSettings::default()).unwrap();
    let fresh = solver.screened.qp.settings.max_iter;
    assert_eq!(fresh, SCREENED_MAX_ITERATIONS);
    solver.set_settings(SqpSettings::default()).unwrap();
    assert_eq!(solver.screened.qp.settings.max_iter, fresh);
    let low = SqpSettings {
        qp_max_iterations: 30,
        ..SqpSettings::default()
    };
    solver.set_settings(low).unwrap();
    assert_eq!(solver.screened.qp.settings.max_iter, 30);
    assert_eq!(solver.qp.settings.max_iter, 30);
    assert_eq!(solver.eqp.settings.max_iter, 30);
}

/// A start of an SQP run: `x0`, the inputs and the states.
type Start = (State, Vec<Input>, Vec<State>);

/// The warm starts of a robot driving from an edge of a triangle to a target on a vertex and
/// parking there, measured `level` off the true state (random directions, seeded): for each
/// step, the state the controller planned from and the previous plan shifted by one step (as
/// a warm start: inputs with a zero appended, states ending at x*).
fn vertex_warm_starts(n: usize, level: f64, seeds: u64) -> (Ocp, Vec<Start>) {
    let v = [
        (-0.080_266_750_975_287_18, 1.699_950_423_689_285_3),
        (-1.453_528_319_801_834_5, -1.181_662_202_030_954_5),
        (0.883_310_391_011_246_5, -1.304_086_755_461_621_3),
    ]
    .map(|(x, y)| nalgebra::Vector2::new(x, y));
    let spec = OcpSpec {
        workspace: crate::sets::Workspace::polygon(&v).unwrap(),
        target: State::new(v[0][0], v[0][1], 2.696_872_194_562_42),
        ..OcpSpec::paper(n)
    };
    let mut ctrl = Controller::new(spec.clone(), ControllerSettings::default()).unwrap();
    let target = spec.target;
    let mut out = Vec::new();
    for seed in 0..seeds {
        let mut state = 0x9e37_79b9_u64 ^ seed << 16;
        let mut uniform = move || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        ctrl.reset();
        let mut x = State::new(
            0.214_150_636_283_806,
            0.782_078_113_340_160_4,
            -0.168_805_492_8,
        );
        let mut prev: Option<(Vec<Input>, Vec<State>)> = None;
        for _ in 0..60 {
            let d = State::new(uniform(), uniform(), uniform());
            let m = x + d * (level / d.norm());
            let u = ctrl.step(&m).unwrap();
            let (pu, px) = ctrl.plan().unwrap();
            if let Some((iu, ix)) = prev.take() {
                let mut su = iu[1..].to_vec();
                su.push(Input::zeros());
                let mut sx = ix[1..].to_vec();
                sx.push(target);
                out.push((px[0], su, sx));
            }
            prev = Some((pu.to_vec(), px.to_vec()));
            x = ctrl.ocp().model().f(&x, &u);
        }
    }
    (Ocp::new(spec).unwrap(), out)
}

/// A full-step run whose QP step is at the rounding level of the iterate stops
/// ([`STALLED_STEP`]) instead of taking zero steps to the iteration cap. The starts are those
/// of a robot driving to a target on a vertex of C and parking there, moved `0.9 SET_TOL` out
/// of C (as the controller's warm SQP started from such states before it started from their
/// projection): the QP's accuracy floor then leaves the fixed start rows violated just above
/// the feasibility tolerance, or the KKT residual above its tolerance, with steps of 1e-16.
#[test]
fn a_stalled_full_step_run_stops_before_the_cap() {
    let (ocp, starts) = vertex_warm_starts(3, 1e-9, 4);
    let mut solver = SqpSolver::new(&ocp, SqpSettings::default()).unwrap();
    solver.set_full_warm_steps(true);
    let centre = ocp
        .workspace()
        .vertices()
        .iter()
        .sum::<nalgebra::Vector2<f64>>()
        / 3.0;
    let (x0, u, s) = &starts[0];
    solver.run(x0, u, Some(s), 100, WarmMultipliers::Zero);
    let mut stalled = 0;
    for (x0, u, s) in &starts {
        let out = (x0.xy() - centre).normalize() * (0.9 * crate::sets::SET_TOL);
        let x0 = State::new(x0[0] + out[0], x0[1] + out[1], x0[2]);
        let rep = solver.run(&x0, u, Some(s), 10, WarmMultipliers::Predicted);
        if rep.status == SqpStatus::NumericalFailure && solver.step_stalled() {
            stalled += 1;
        }
    }
    // 122 of 236 (without the stop 183 runs end at the cap of 10 instead of 54)
    assert!(stalled >= 60, "{stalled} stalled runs stopped");
}

/// The full QP of a warm run is capped at [`WARM_QP_MAX_ITERATIONS`] interior-point
/// iterations (a QP not converged by then fails, and the elastic QP is solved), that of a cold
/// run is not; a QP converged within the cap is untouched.
#[test]
fn the_warm_full_qp_is_capped_and_the_cold_one_is_not() {
    let ocp = Ocp::new(OcpSpec::paper(5)).unwrap();
    let mut solver = SqpSolver::new(&ocp, SqpSettings::default()).unwrap();
    let (x0, inputs, states) = loop_plans(5, 1e-3).swap_remove(3);
    let cap = |s: &SqpSolver| {
        s.qp.iteration_cap
            .as_ref()
            .map(|c| c.load(std::sync::atomic::Ordering::Relaxed))
    };
    solver.run(&x0, &inputs, Some(&states), 1, WarmMultipliers::Zero);
    solver.run(&x0, &inputs, Some(&states), 1, WarmMultipliers::Shifted);
    assert_eq!(cap(&solver), Some(WARM_QP_MAX_ITERATIONS));
    // a cold run after a warm one lifts the cap
    solver.run(&x0, &inputs, Some(&states), 1, WarmMultipliers::Zero);
    assert_eq!(cap(&solver), Some(u32::MAX));
    // the other QPs carry no cap of their own
    assert!(solver.eqp.iteration_cap.is_none() && solver.screened.qp.iteration_cap.is_none());
    solver.evaluate(true, true);
    solver.fill_qp(true);
    solver.qp.set_iteration_cap(u32::MAX);
    let (free, its) = solve_qp(&mut solver.qp);
    assert_eq!(free, QpOutcome::Solved);
    assert!(its >= 3, "{its} interior-point iterations");
    solver.qp.set_iteration_cap(its as u32);
    assert_eq!(solve_qp(&mut solver.qp), (free, its));
    solver.qp.set_iteration_cap(2);
    assert_eq!(solve_qp(&mut solver.qp), (QpOutcome::Failed, 3));
    let status = solver.qp.solver.as_ref().unwrap().solution.status;
    assert_eq!(status, SolverStatus::CallbackTerminated);
}

/// A warm run cut off by its cap and resumed from its iterate with [`WarmMultipliers::Kept`]
/// goes on where it stopped: from the guesses of a cold solve, each run warm with the same
/// (shifted) multipliers of one previous solve, as the controller's, the two parts together
/// take about the iterations of one uncut run (at most one more) and reach its solution
/// (resumed with the multipliers shifted by a stage, as the next sampling time's warm start
/// shifts them, the first of these runs took 3 + 6 iterations against 7).
#[test]
fn a_run_resumed_with_its_multipliers_goes_on_where_it_stopped() {
    let (_, mut solver, x0, guesses) = multistart_start();
    let cap = solver.settings.max_iterations;
    // the multipliers every run below starts from (shifted): those of a converged solve
    let prior = solver.run(&x0, &guesses[0], None, cap, WarmMultipliers::Zero);
    assert_eq!(prior.status, SqpStatus::Converged);
    let z0 = solver.z.clone();
    let mut checked = 0;
    for g in &guesses {
        solver.z.copy_from_slice(&z0);
        let whole = solver.run(&x0, g, None, cap, WarmMultipliers::Shifted);
        if whole.status != SqpStatus::Converged || whole.iterations < 4 {
            continue;
        }
        let solution = solver.inputs().to_vec();
        let cut = whole.iterations / 2;
        solver.z.copy_from_slice(&z0);
        let first = solver.run(&x0, g, None, cut, WarmMultipliers::Shifted);
        assert_eq!(first.status, SqpStatus::IterationLimit);
        let (u, s) = (solver.inputs().to_vec(), solver.states().to_vec());
        let rest = solver.run(&x0, &u, Some(&s), cap, WarmMultipliers::Kept);
        assert_eq!(rest.status, SqpStatus::Converged);
        assert!(
            first.iterations + rest.iterations <= whole.iterations + 1,
            "{} + {} iterations against {}",
            first.iterations,
            rest.iterations,
            whole.iterations
        );
        let diff = solver
            .inputs()
            .iter()
            .zip(&solution)
            .fold(0.0_f64, |m, (a, b)| m.max((a - b).amax()));
        assert!(diff <= 1e-6, "resumed solution {diff:e} from the uncut one");
        checked += 1;
    }
    assert!(checked >= 3, "{checked} runs long enough to cut");
}

/// The full step's test on the evaluation with derivatives (`full_step_evaluated`, which the
/// next iteration then uses) decides as the merit at the trial point (`merit_at_trial`) does:
/// at small steps from the iterates of the noisy Section VI loops, at steps that take one input
/// out of the domain of g of (12) (`|dt u2 / 2| >= pi/2`, where only the evaluation without
/// derivatives looks) and at steps with a NaN. A kept evaluation is, bit for bit, a fresh one
/// at the new iterate (cost, gradient, constraint values, Jacobians, Hessians).
#[test]
fn a_full_step_is_tested_on_the_evaluation_the_next_iteration_uses() {
    let n = 3;
    let ocp = Ocp::new(OcpSpec::paper(n)).unwrap();
    let mut solver = SqpSolver::new(&ocp, SqpSettings::default()).unwrap();
    let dt = ocp.model().dt();
    let vars = solver.lay.n;
    let mut uniform = crate::test_support::uniform_source(0x5eedu64);
    let (mut kept, mut rejected) = (0, [0usize; 3]);
    for (i, (x0, u, s)) in loop_plans(n, 1e-2).iter().enumerate() {
        solver.start_iterate(x0, u, Some(s), WarmMultipliers::Zero);
        solver.rho = 10.0;
        let kind = i % 3;
        for j in 0..vars {
            solver.w_trial[j] = solver.w[j] + 1e-3 * (uniform() - 0.5);
        }
        let k = (uniform() * solver.lay.m as f64) as usize;
        match kind {
            // a turn rate beyond the domain of g (only the evaluation of values checks it)
            1 => solver.w_trial[solver.lay.u(k) + 1] = 1.01 * PI / dt,
            2 => solver.w_trial[solver.lay.x(k + 1)] = f64::NAN,
            _ => {}
        }
        let trial = solver.w_trial.clone();
        let merit_finite = solver.merit_at_trial().is_finite();
        solver.evaluated = None;
        let finite = solver.full_step_evaluated();
        assert_eq!(
            finite, merit_finite,
            "plan {i}, kind {kind}: the two tests of the full step disagree"
        );
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(
            bits(&solver.w_trial),
            bits(&trial),
            "the trial point is left as it was"
        );
        if !finite {
            assert!(solver.evaluated.is_none());
            rejected[kind] += 1;
            continue;
        }
        kept += 1;
        let cost = solver.evaluated.take().expect("a kept evaluation");
        let (grad, cons, stages) = (
            solver.grad.clone(),
            solver.cons.clone(),
            solver.stages.clone(),
        );
        let w = std::mem::replace(&mut solver.w, trial);
        let fresh = solver.evaluate(true, true);
        assert_eq!(cost.to_bits(), fresh.to_bits(), "plan {i}: cost");
        assert_eq!(grad, solver.grad, "plan {i}: gradient");
        assert_eq!(cons, solver.cons, "plan {i}: constraint values");
        for (a, b) in stages.iter().zip(&solver.stages) {
            assert_eq!(a.f_jac, b.f_jac);
            assert_eq!(a.f_hess, b.f_hess);
            assert_eq!(a.g_jac, b.g_jac);
            assert_eq!(a.g_hess, b.g_hess);
            assert_eq!(a.cost.grad, b.cost.grad);
            assert_eq!(a.cost.hessian, b.cost.hessian);
        }
        solver.w = w;
    }
    // all 40 small steps are kept; every step out of the domain of g or with a NaN is not
    assert!(kept >= 30, "{kept} full steps kept");
    assert_eq!(
        rejected[1], 40,
        "steps out of the domain of g rejected: {rejected:?}"
    );
    assert_eq!(rejected[2], 40, "steps with a NaN rejected: {rejected:?}");
}

/// A NaN constraint value, gradient entry or multiplier never counts as satisfied: the
/// violation, the l1 infeasibility and the KKT residual are infinite (`f64::max` alone drops a
/// NaN, and a NaN row of an inequality read as `max(NaN, 0) = 0`).
#[test]
fn a_nan_in_the_evaluation_is_never_satisfied() {
    let ocp = Ocp::new(OcpSpec::paper(1)).unwrap();
    let mut solver = SqpSolver::new(&ocp, SqpSettings::default()).unwrap();
    let (x0, u, s) = &loop_plans(1, 0.0)[3];
    solver.start_iterate(x0, u, Some(s), WarmMultipliers::Zero);
    solver.evaluate(true, true);
    let rows = solver.lay.rows();
    assert!(solver.violation().is_finite() && solver.kkt_residual().is_finite());
    for r in [0, solver.lay.n_eq, rows - 1] {
        let c = solver.cons[r];
        solver.cons[r] = f64::NAN;
        assert_eq!(solver.violation(), f64::INFINITY, "row {r}");
        assert_eq!(
            solver.l1_infeasibility(&solver.cons),
            f64::INFINITY,
            "row {r}"
        );
        assert_eq!(solver.kkt_residual(), f64::INFINITY, "row {r}");
        solver.cons[r] = c;
    }
    solver.z[rows - 1] = f64::NAN;
    assert_eq!(solver.kkt_residual(), f64::INFINITY, "a NaN multiplier");
    solver.z[rows - 1] = 0.0;
    solver.grad[0] = f64::NAN;
    assert_eq!(solver.kkt_residual(), f64::INFINITY, "a NaN gradient entry");
}

/// [`WarmMultipliers::Estimated`] against the multipliers of converged solves (the QPs'
/// interior-point solutions): at the plans of the Section VI loops and at cold optima near x*,
/// wherever the inequality multipliers are all zero (no wheel-speed row binds), the
/// least-squares estimate at the converged iterate is the solution's multipliers (plans at
/// rest, whose fit is singular, give none).
#[test]
fn estimated_multipliers_are_those_of_a_converged_solve_without_active_rows() {
    for n in [1, 5] {
        let ocp = Ocp::new(OcpSpec::paper(n)).unwrap();
        let mut solver = SqpSolver::new(&ocp, SqpSettings::default()).unwrap();
        let n_eq = solver.lay.n_eq;
        let (mut checked, mut large, mut singular) = (0, 0, 0);
        // converged plans of the loops and cold optima at offsets a robot hovers at under noise
        let mut ctrl = Controller::new(OcpSpec::paper(n), ControllerSettings::default()).unwrap();
        let target = *ocp.target();
        let mut plans = loop_plans(n, 0.0);
        for i in 0..8 {
            let s = 0.01 + 0.005 * i as f64;
            let t = i as f64;
            let x0 = target + State::new(s * t.cos(), 0.3 * s * s * (2.0 * t).sin(), s * t.sin());
            let sol = ctrl.solve(&x0).unwrap();
            plans.push((x0, sol.inputs, sol.states));
        }
        for (x0, u, x) in plans {
            // a cold run from the optimum, then on from its iterate with its multipliers: its
            // KKT test passes with the multipliers of a QP at the solution
            solver.run(&x0, &u, Some(&x), 20, WarmMultipliers::Zero);
            let (u, x) = (solver.inputs().to_vec(), solver.states().to_vec());
            let r = solver.run(&x0, &u, Some(&x), 20, WarmMultipliers::Kept);
            let zin = solver.z[n_eq..].iter().fold(0.0_f64, |m, z| m.max(z.abs()));
            if r.status != SqpStatus::Converged || zin > 1e-12 {
                continue;
            }
            let z = solver.z.clone();
            let scale = z.iter().fold(1e-300_f64, |m, v| m.max(v.abs()));
            let estimated = solver.estimate_multipliers();
            assert!(solver.z[n_eq..].iter().all(|z| *z == 0.0));
            if !estimated {
                // a plan at rest: the fit is singular and the estimate zero
                assert!(solver.z.iter().all(|z| *z == 0.0));
                singular += 1;
                continue;
            }
            let diff = z
                .iter()
                .zip(&solver.z)
                .fold(0.0_f64, |m, (a, b)| m.max((a - b).abs()));
            // the estimate meets the KKT conditions at the solution as well as the solve's own
            // multipliers (which differ from it along the fit's ill-conditioned lateral
            // direction, within the solve's tolerance): it minimizes the inputs' stationarity
            // residual in the 2-norm, and the KKT residual is a max-norm, so up to the norms'
            // equivalence factor sqrt(2 (N + 4)) (measured up to 1.95 along the loops of this build)
            let k_est = solver.kkt_residual();
            solver.z.copy_from_slice(&z);
            let k_ref = solver.kkt_residual();
            let equivalence = ((2 * solver.lay.m) as f64).sqrt();
            assert!(
                k_est <= equivalence * k_ref + 1e-12 && diff <= 1e-2 * scale,
                "N={n}: KKT residual {k_est:e} with the estimate, {k_ref:e} with the solve's \
                 multipliers ({diff:e} apart, of size {scale:e})"
            );
            checked += 1;
            large += usize::from(scale >= 1e-2);
        }
        eprintln!("N={n}: {checked} estimates checked ({large} above 1e-2), {singular} singular");
        assert!(
            checked >= 10 && large >= 3,
            "N={n}: {checked} plans without active rows, {large} of multipliers above 1e-2"
        );
    }
}

/// A feasibility correction that fails its test (here at iterates one QP step from disturbed
/// plans, whose KKT residual is far above the tolerance) leaves the iterate and everything its
/// evaluation wrote as they were, bit for bit, so the run goes on as without the attempt.
#[test]
fn a_rejected_feasibility_correction_restores_the_iterate_bit_for_bit() {
    for n in [1, 5] {
        let ocp = Ocp::new(OcpSpec::paper(n)).unwrap();
        let mut solver = SqpSolver::new(&ocp, SqpSettings::default()).unwrap();
        let mut written = 0;
        for (x0, inputs, states) in loop_plans(n, 1e-3) {
            // one iteration: the returned iterate is evaluated, with the QP's multipliers
            let rep = solver.run(&x0, &inputs, Some(&states), 1, WarmMultipliers::Zero);
            if rep.iterations == 0 {
                continue;
            }
            let snapshot = |s: &SqpSolver| {
                (
                    s.w.clone(),
                    s.cons.clone(),
                    s.grad.clone(),
                    s.w_trial.clone(),
                    s.qp.a_slots.clone(),
                    s.z.clone(),
                    format!("{:?}", s.stages),
                )
            };
            let before = snapshot(&solver);
            assert!(solver.correct_feasibility().is_none());
            assert!(snapshot(&solver) == before, "N = {n} from {x0:?}");
            // whether the attempt got as far as writing the corrected iterate (its terminal
            // correction reached x*)
            let mut ys = vec![State::zeros(); ocp.steps() + 1];
            let e = ocp.rollout_eval(&solver.x0, &solver.corr_inputs, &mut ys);
            written += usize::from(
                (ys[ocp.steps()] - *ocp.target()).amax() <= 1e-12 && e.cost.is_finite(),
            );
        }
        // measured: 116 / 110 of the 120 iterates at N = 1 / 5
        assert!(
            written >= 50,
            "N = {n}: only {written} corrections written and undone"
        );
    }
}
