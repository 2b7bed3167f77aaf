//! The SQP solver: known solutions, and first-order optimality of its results checked
//! independently (finite differences of the single-shooting problem and least-squares
//! multipliers of the active constraints).

use nalgebra::{DMatrix, DVector};
use std::f64::consts::{FRAC_PI_2, PI};
use tmpc::{
    aux_point, guess_24, maneuvers, Input, Ocp, OcpSpec, SqpSettings, SqpSolver, SqpStatus, State,
};

fn starts() -> [State; 3] {
    [
        State::new(-1.5, 1.5, FRAC_PI_2),
        State::new(-1.5, -1.5, PI),
        State::new(1.5, -1.5, 0.0),
    ]
}

fn to_inputs(v: &[f64]) -> Vec<Input> {
    v.chunks(2).map(|c| Input::new(c[0], c[1])).collect()
}

/// Inequality constraint values (<= 0 feasible) and the terminal equality, from public pieces.
fn constraints(ocp: &Ocp, x0: &State, v: &[f64]) -> (Vec<f64>, [f64; 3]) {
    let inputs = to_inputs(v);
    let xs = ocp.model().rollout(x0, &inputs);
    let dt = ocp.model().dt();
    let ws = ocp.workspace();
    let dmax = ocp.turn_rate_set().max_turn_rate();
    let (lim, b) = (ocp.input_set().limit(), ocp.input_set().track_width());
    let c3 = ocp.target()[2];
    let mut h = Vec::new();
    for (k, u) in inputs.iter().enumerate() {
        h.push(u[1] - dmax);
        h.push(-u[1] - dmax);
        if k < ocp.horizon() {
            for (s1, s2) in [(1.0, 1.0), (1.0, -1.0), (-1.0, 1.0), (-1.0, -1.0)] {
                h.push(2.0 * s1 * u[0] + b * s2 * u[1] - lim);
            }
        }
        let g = aux_point(dt, &xs[k], u).unwrap();
        for (a, o) in ws.normals().iter().zip(ws.offsets()) {
            h.push(a.dot(&g) - o);
        }
        if k >= 1 {
            for (a, o) in ws.normals().iter().zip(ws.offsets()) {
                h.push(a.dot(&xs[k].xy()) - o);
            }
            h.push(xs[k][2] - c3 - PI);
            h.push(c3 - xs[k][2] - PI);
        }
    }
    let e = xs.last().unwrap() - ocp.target();
    (h, [e[0], e[1], e[2]])
}

/// Largest scaled stationarity residual and most negative inequality multiplier.
fn kkt_check(ocp: &Ocp, x0: &State, inputs: &[Input]) -> (f64, f64) {
    let v: Vec<f64> = inputs.iter().flat_map(|u| [u[0], u[1]]).collect();
    let n = v.len();
    let cost = |v: &[f64]| ocp.evaluate(x0, &to_inputs(v)).unwrap().0.cost;
    let h = 1e-6;
    let (h0, _) = constraints(ocp, x0, &v);
    let active: Vec<usize> = (0..h0.len()).filter(|&i| h0[i] > -1e-7).collect();
    let mut grad = DVector::zeros(n);
    let mut jac = DMatrix::zeros(3 + active.len(), n);
    for j in 0..n {
        let mut vp = v.clone();
        let mut vm = v.clone();
        vp[j] += h;
        vm[j] -= h;
        grad[j] = (cost(&vp) - cost(&vm)) / (2.0 * h);
        let (hp, ep) = constraints(ocp, x0, &vp);
        let (hm, em) = constraints(ocp, x0, &vm);
        for r in 0..3 {
            jac[(r, j)] = (ep[r] - em[r]) / (2.0 * h);
        }
        for (r, &i) in active.iter().enumerate() {
            jac[(3 + r, j)] = (hp[i] - hm[i]) / (2.0 * h);
        }
    }
    // min || grad + jac^T lambda || with lambda_ineq >= 0: least squares, dropping the most
    // negative inequality multiplier until none is negative (duplicate active rows, e.g. g and
    // X of a pure rotation, make the plain least-squares multipliers non-unique)
    let scale = grad.amax().max(1.0);
    let mut keep: Vec<usize> = (0..3 + active.len()).collect();
    loop {
        let sub = DMatrix::from_fn(keep.len(), n, |r, c| jac[(keep[r], c)]);
        let jt = sub.transpose();
        let lambda = jt.clone().svd(true, true).solve(&(-&grad), 1e-10).unwrap();
        let res = &grad + &jt * &lambda;
        let (worst, val) = (0..keep.len())
            .filter(|&r| keep[r] >= 3)
            .map(|r| (r, lambda[r]))
            .fold((usize::MAX, 0.0_f64), |a, b| if b.1 < a.1 { b } else { a });
        if val >= -1e-6 * scale || worst == usize::MAX {
            return (res.amax() / scale, val / scale);
        }
        keep.remove(worst);
    }
}

#[test]
fn start_at_target_gives_zero_solution() {
    let ocp = Ocp::new(OcpSpec::paper(2)).unwrap();
    let mut s = SqpSolver::new(&ocp, SqpSettings::default()).unwrap();
    let x0 = *ocp.target();
    let r = s
        .solve(&x0, &vec![Input::zeros(); ocp.steps()], None)
        .unwrap();
    assert_eq!(r.status, SqpStatus::Converged);
    assert!(r.cost == 0.0 && r.iterations <= 1, "{r:?}");
    // from a perturbed guess the linearization at rest is degenerate (the unicycle is not
    // linearly controllable there), but the iterates still decrease the cost towards zero
    let guess = vec![Input::new(0.01, -0.02); ocp.steps()];
    let (e0, _) = ocp.evaluate(&x0, &guess).unwrap();
    let r = s.solve(&x0, &guess, None).unwrap();
    assert!(r.cost < 1e-6 * e0.cost && r.max_violation < 1e-8, "{r:?}");
}

#[test]
fn section_vi_solutions_satisfy_kkt_independently() {
    for n in [1usize, 5] {
        let ocp = Ocp::new(OcpSpec::paper(n)).unwrap();
        let mut s = SqpSolver::new(&ocp, SqpSettings::default()).unwrap();
        for x0 in starts() {
            let ms = maneuvers(
                &x0,
                ocp.target(),
                ocp.model().dt(),
                ocp.turn_rate_set(),
                ocp.workspace(),
            )
            .unwrap();
            let mut solved = 0;
            for m in &ms {
                let r = s.solve(&x0, &guess_24(&x0, n, m).unwrap(), None).unwrap();
                if r.status != SqpStatus::Converged {
                    continue;
                }
                solved += 1;
                let st = SqpSettings::default();
                assert!(
                    r.kkt_residual <= st.kkt_tolerance
                        && r.max_violation <= st.feasibility_tolerance
                );
                let (e, _) = ocp.evaluate(&x0, s.inputs()).unwrap();
                let accept = tmpc::ControllerSettings::default().accept_tolerance;
                assert!(
                    e.max_violation <= accept,
                    "rollout violation {}",
                    e.max_violation
                );
                assert!((e.cost - r.cost).abs() <= 1e-9 * r.cost);
                let (stat, min_mult) = kkt_check(&ocp, &x0, s.inputs());
                assert!(stat <= 1e-5, "N={n} x0={x0:?}: stationarity {stat}");
                assert!(
                    min_mult >= -1e-5,
                    "N={n} x0={x0:?}: negative multiplier {min_mult}"
                );
            }
            assert!(solved >= 1, "N={n} x0={x0:?}: no start converged");
        }
    }
}

#[test]
fn infeasible_linearization_uses_the_elastic_qp() {
    // all-zero inputs: the linearized dynamics can only move along the initial heading, so the
    // first QP is inconsistent with the terminal equality
    let ocp = Ocp::new(OcpSpec::paper(1)).unwrap();
    let mut s = SqpSolver::new(&ocp, SqpSettings::default()).unwrap();
    let x0 = State::new(-1.0, 0.0, FRAC_PI_2);
    let r = s
        .solve(&x0, &vec![Input::zeros(); ocp.steps()], None)
        .unwrap();
    assert!(r.elastic_qps >= 1, "{r:?}");
    // Clarabel's certificate is never used as a step: the result is either converged and
    // feasible or reported as not converged
    if r.status == SqpStatus::Converged {
        let (e, _) = ocp.evaluate(&x0, s.inputs()).unwrap();
        assert!(e.max_violation <= 1e-9);
    }
}

#[test]
fn settings_are_validated() {
    let ocp = Ocp::new(OcpSpec::paper(1)).unwrap();
    for bad in [
        SqpSettings {
            max_iterations: 0,
            ..Default::default()
        },
        SqpSettings {
            kkt_tolerance: 0.0,
            ..Default::default()
        },
        SqpSettings {
            feasibility_tolerance: f64::NAN,
            ..Default::default()
        },
        SqpSettings {
            armijo: 0.7,
            ..Default::default()
        },
        SqpSettings {
            time_budget: Some(std::time::Duration::ZERO),
            ..Default::default()
        },
    ] {
        assert!(SqpSolver::new(&ocp, bad).is_err());
    }
}

/// The screened QP (without the g, X and E rows, accepted only if they hold with a margin) gives
/// the same converged SQP solutions as the full QP, from every Lemma 2 guess of the Section VI
/// starts and from states near the walls (where the omitted rows matter).
#[test]
fn screened_qps_give_the_full_qps_solutions() {
    let full = SqpSettings {
        screen_qp: false,
        ..SqpSettings::default()
    };
    let mut compared = 0;
    for (spec, extra) in [
        (OcpSpec::paper(1), State::new(1.99, 0.5, 1.5)),
        (OcpSpec::paper(5), State::new(-1.995, -1.99, -2.0)),
        (OcpSpec::pentagon(3), State::new(-2.9, 1.4, 0.3)),
    ] {
        let ocp = Ocp::new(spec).unwrap();
        let n = ocp.horizon();
        let mut a = SqpSolver::new(&ocp, SqpSettings::default()).unwrap();
        let mut b = SqpSolver::new(&ocp, full).unwrap();
        let mut xs = starts().to_vec();
        xs.push(extra);
        for x0 in xs {
            if !ocp.workspace().contains(&x0.xy(), 0.0) {
                continue;
            }
            let ms = maneuvers(
                &x0,
                ocp.target(),
                ocp.model().dt(),
                ocp.turn_rate_set(),
                ocp.workspace(),
            )
            .unwrap();
            for m in &ms {
                let g = guess_24(&x0, n, m).unwrap();
                let ra = a.solve(&x0, &g, None).unwrap();
                let rb = b.solve(&x0, &g, None).unwrap();
                if ra.status != SqpStatus::Converged || rb.status != SqpStatus::Converged {
                    continue;
                }
                let (ea, _) = ocp.evaluate(&x0, a.inputs()).unwrap();
                let (eb, _) = ocp.evaluate(&x0, b.inputs()).unwrap();
                assert!(
                    (ea.cost - eb.cost).abs() <= 1e-8 * eb.cost.max(1.0),
                    "{x0:?}: screened {} full {}",
                    ea.cost,
                    eb.cost
                );
                compared += 1;
            }
        }
    }
    assert!(compared >= 20, "only {compared} converged pairs");
}
