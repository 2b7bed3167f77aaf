//! The cold multistart's search: the swap polish, the duplicate stop of the perturbations' runs
//! and their settings.

use tmpc::{Controller, ControllerSettings, Error, OcpSpec, SqpSettings, SqpSolver, State};

/// A state of the multistart check (`python -m tmpc_studies bench multistart`, paper setup,
/// N = 5, case 186) whose global minimum (IPOPT from 35 starts: 195.81778) makes the saturated
/// turn one step earlier than the minimum the structured and random starts reach (195.83829).
const SWAP_CASE: [f64; 3] = [
    -1.2975649448687538,
    -1.7161987570223696,
    -2.6738814097632155,
];

/// The step of the largest `|u2|` among the first `n` inputs.
fn turn_step(inputs: &[tmpc::Input], n: usize) -> usize {
    (0..n)
        .max_by(|&a, &b| inputs[a][1].abs().total_cmp(&inputs[b][1].abs()))
        .unwrap()
}

#[test]
fn swap_polish_finds_the_minimum_with_the_turn_one_step_earlier() {
    let x0 = State::new(SWAP_CASE[0], SWAP_CASE[1], SWAP_CASE[2]);
    let solve = |swaps: bool| {
        let settings = ControllerSettings {
            multistart_swaps: swaps,
            ..ControllerSettings::default()
        };
        let mut c = Controller::new(OcpSpec::paper(5), settings).unwrap();
        let sol = c.solve(&x0).unwrap();
        (c, sol)
    };
    let (c, without) = solve(false);
    let (_, with) = solve(true);
    // IPOPT's values (multistart check): 195.817784 from a random start; 195.838292 otherwise
    assert!(without.cost > 195.8382, "without swaps: {}", without.cost);
    assert!(with.cost < 195.8178, "with swaps: {}", with.cost);
    // the same maneuver with the saturated turn (4.712 rad/s at the limit of D) one step earlier
    let max_turn = c.ocp().turn_rate_set().max_turn_rate();
    let (a, b) = (turn_step(&without.inputs, 5), turn_step(&with.inputs, 5));
    assert_eq!((a, b), (4, 3));
    assert!((with.inputs[b][1].abs() - max_turn).abs() <= 1e-6 * max_turn);
    // admissible (rollout of the exact model) and a local minimum: the SQP from it stays there
    let (e, _) = c.ocp().evaluate(&x0, &with.inputs).unwrap();
    assert!(e.max_violation <= 1e-7 && e.inequality_violation <= tmpc::SET_TOL);
    assert!((e.cost - with.cost).abs() <= 1e-12 * with.cost);
    let mut sqp = SqpSolver::new(c.ocp(), SqpSettings::default()).unwrap();
    let rep = sqp.solve(&x0, &with.inputs, None).unwrap();
    assert_eq!(rep.status, tmpc::SqpStatus::Converged);
    assert!((rep.cost - with.cost).abs() <= 1e-8 * with.cost);
}

/// The duplicate stop saves iterations and finds the same values: seeded random states, N = 1
/// and 5, against the multistart without the test.
#[test]
fn duplicate_stop_keeps_the_values_and_saves_iterations() {
    let mut seed = 0x2545_f491_4f6c_dd1d_u64;
    let mut next = move || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        (seed >> 11) as f64 / (1u64 << 53) as f64
    };
    for n in [1usize, 5] {
        let off = ControllerSettings {
            multistart_duplicate_radius: 0.0,
            ..ControllerSettings::default()
        };
        let mut a = Controller::new(OcpSpec::paper(n), ControllerSettings::default()).unwrap();
        let mut b = Controller::new(OcpSpec::paper(n), off).unwrap();
        let (mut its_a, mut its_b) = (0, 0);
        for _ in 0..8 {
            let x = State::new(
                -1.9 + 3.8 * next(),
                -1.9 + 3.8 * next(),
                -3.1 + 6.2 * next(),
            );
            let sa = a.solve(&x).unwrap();
            let sb = b.solve(&x).unwrap();
            assert!(
                (sa.cost - sb.cost).abs() <= 1e-8 * sb.cost.max(1.0),
                "N={n} x={x:?}: {} with the duplicate stop, {} without",
                sa.cost,
                sb.cost
            );
            its_a += sa.total_iterations;
            its_b += sb.total_iterations;
        }
        assert!(
            (its_a as f64) < 0.95 * its_b as f64,
            "N={n}: {its_a} SQP iterations with the duplicate stop, {its_b} without"
        );
    }
}

/// An unfinished best run is replaced by its converged continuation when the run's cost lies
/// below it by no more than its violation can buy (the multipliers times the violation), not
/// only by the SQP's value accuracy (1e-8 relative): at this state (N = 1, the duplicate
/// stop off) a perturbation's run stops at its cap of 10 iterations with its rollout 1.2e-8
/// off the terminal equality (within `accept_tolerance`) and its cost 2.6e-7 (1.1e-8 relative)
/// below the minimum's 24.2090869199; its continuation converges onto the minimum in 2
/// iterations. A relative slack alone kept the unfinished iterate as the plan.
#[test]
fn an_unfinished_best_run_gives_way_to_its_converged_continuation() {
    let x = State::new(-0.008572472519420726, 1.490932906006952, -1.814202905737628);
    let mut costs = Vec::new();
    for radius in [
        0.0,
        ControllerSettings::default().multistart_duplicate_radius,
    ] {
        let settings = ControllerSettings {
            multistart_duplicate_radius: radius,
            ..ControllerSettings::default()
        };
        let mut c = Controller::new(OcpSpec::paper(1), settings).unwrap();
        let sol = c.solve(&x).unwrap();
        assert_eq!(
            sol.sqp.status,
            tmpc::SqpStatus::Converged,
            "radius {radius}: the plan is an unfinished run (cost {}, violation {:e})",
            sol.cost,
            sol.max_violation
        );
        costs.push(sol.cost);
    }
    assert!(
        (costs[0] - costs[1]).abs() <= 1e-10 * costs[1],
        "the same minimum with and without the duplicate stop: {costs:?}"
    );
}

#[test]
fn multistart_settings_out_of_range_are_named() {
    let bad = [
        (
            ControllerSettings {
                multistart_perturbation_iterations: 0,
                ..ControllerSettings::default()
            },
            "multistart_perturbation_iterations",
        ),
        (
            ControllerSettings {
                multistart_perturbation_iterations: tmpc::MAX_ITERATIONS + 1,
                ..ControllerSettings::default()
            },
            "multistart_perturbation_iterations",
        ),
        (
            ControllerSettings {
                multistart_duplicate_radius: f64::NAN,
                ..ControllerSettings::default()
            },
            "multistart_duplicate_radius",
        ),
        (
            ControllerSettings {
                multistart_duplicate_radius: -0.1,
                ..ControllerSettings::default()
            },
            "multistart_duplicate_radius",
        ),
        (
            ControllerSettings {
                multistart_duplicate_radius: 1.5,
                ..ControllerSettings::default()
            },
            "multistart_duplicate_radius",
        ),
    ];
    for (s, name) in bad {
        match Controller::new(OcpSpec::paper(1), s) {
            Err(Error::InvalidArgument { name: got, reason }) => {
                assert_eq!(got, name, "{reason}");
                assert!(!reason.is_empty());
            }
            Err(e) => panic!("{name}: wrong error {e}"),
            Ok(_) => panic!("{name}: accepted"),
        }
    }
}

/// Near x* (values far below 1) the cold solve is no worse than the best converged run from any
/// of its own initial guesses, to 1e-8 relative: the tie rule of the search is relative (an
/// absolute 1e-8 kept minima up to 1.5e-7 relative above a cheaper one there).
#[test]
fn near_the_target_the_cold_solve_keeps_the_cheapest_minimum() {
    let mut seed = 0x9e37_79b9_u64;
    let mut next = move || {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    };
    for n in [1usize, 5] {
        let mut c = Controller::new(OcpSpec::paper(n), ControllerSettings::default()).unwrap();
        let ocp = c.ocp().clone();
        let mut sqp = SqpSolver::new(&ocp, SqpSettings::default()).unwrap();
        let target = *ocp.target();
        for _ in 0..12 {
            let x = target + State::new(0.02 * next(), 0.02 * next(), 0.1 * next());
            let sol = c.solve(&x).unwrap();
            let mut best = f64::INFINITY;
            for g in c.initial_guesses(&x).unwrap() {
                let rep = sqp.solve(&x, &g, None).unwrap();
                if rep.status != tmpc::SqpStatus::Converged {
                    continue;
                }
                let (e, _) = ocp.evaluate(&x, sqp.inputs()).unwrap();
                if e.max_violation <= 1e-7 && e.inequality_violation <= tmpc::SET_TOL {
                    best = best.min(e.cost);
                }
            }
            assert!(best.is_finite());
            assert!(
                sol.cost <= best * (1.0 + 1e-8),
                "N={n} x={x:?}: cold solve {} above the best run {best} by {:.2e} relative",
                sol.cost,
                (sol.cost - best) / best
            );
        }
    }
}
