//! Solver timings (criterion): one model + Jacobian evaluation, one SQP iteration (one QP
//! subproblem with its evaluation), one cold multistart solve, and one warm closed-loop step
//! along the closed loops of Section VI (noise-free, under state noise of standard deviation
//! 1e-3, and in the certified real-time mode), for N in {1, 5, 10, 20}; the cold solve also with
//! the multistart on two threads (N = 1, 5). Criterion reports means; the distributions
//! (median, p90, p99, max) come from `cargo bench --bench warm_step_distribution`. Inputs are fixed (seeded). Each cold-solve iteration
//! solves the three Section VI starts, so one solve takes a third of the reported time.
//!
//! Run with `cargo bench`; the README lists the figures measured on the project machine.

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use std::f64::consts::{FRAC_PI_2, PI};
use std::hint::black_box;
use std::time::{Duration, Instant};
use tmpc::{
    guess_24, maneuvers, Controller, ControllerSettings, Discretization, Input, Ocp, OcpSpec,
    SqpSettings, SqpSolver, StageCost, StageKind, State,
};

const HORIZONS: [usize; 4] = [1, 5, 10, 20];

fn starts() -> [State; 3] {
    [
        State::new(-1.5, 1.5, FRAC_PI_2),
        State::new(-1.5, -1.5, PI),
        State::new(1.5, -1.5, 0.0),
    ]
}

fn model(c: &mut Criterion) {
    let f = Discretization::new(0.5).unwrap();
    let spec = OcpSpec::paper(1);
    let cost = StageCost::new(spec.q, spec.r, spec.dt, spec.beta, spec.target).unwrap();
    let x = State::new(0.3, -0.7, 1.1);
    let u = Input::new(0.12, 0.9);
    c.bench_function("model/f_and_jacobians", |b| {
        b.iter(|| f.f_jacobians(black_box(&x), black_box(&u)))
    });
    c.bench_function("model/stage_cost_with_exact_hessian", |b| {
        b.iter(|| cost.eval(black_box(&x), black_box(&u), StageKind::Regular, true))
    });
}

fn sqp_iteration(c: &mut Criterion) {
    let mut g = c.benchmark_group("sqp_one_iteration");
    for n in HORIZONS {
        let ocp = Ocp::new(OcpSpec::paper(n)).unwrap();
        let settings = SqpSettings {
            max_iterations: 1,
            ..Default::default()
        };
        let mut s = SqpSolver::new(&ocp, settings).unwrap();
        let x0 = starts()[0];
        let m =
            &maneuvers(&x0, ocp.target(), 0.5, ocp.turn_rate_set(), ocp.workspace()).unwrap()[0];
        let guess = guess_24(&x0, n, m).unwrap();
        g.bench_with_input(BenchmarkId::from_parameter(n), &n, |b, _| {
            b.iter(|| s.solve(black_box(&x0), black_box(&guess), None).unwrap())
        });
    }
    g.finish();
}

fn cold_solve(c: &mut Criterion) {
    let mut g = c.benchmark_group("cold_multistart_solve");
    g.sample_size(10);
    for n in HORIZONS {
        let mut ctrl = Controller::new(OcpSpec::paper(n), ControllerSettings::default()).unwrap();
        g.bench_with_input(BenchmarkId::from_parameter(n), &n, |b, _| {
            b.iter(|| {
                for x0 in starts() {
                    black_box(ctrl.solve(&x0).unwrap());
                }
            })
        });
    }
    g.finish();
}

/// The same cold solves with the first multistart phase on two threads (same solutions).
fn cold_solve_two_threads(c: &mut Criterion) {
    let mut g = c.benchmark_group("cold_multistart_solve_2_threads");
    g.sample_size(10);
    for n in [1, 5] {
        let settings = ControllerSettings {
            multistart_threads: 2,
            ..ControllerSettings::default()
        };
        let mut ctrl = Controller::new(OcpSpec::paper(n), settings).unwrap();
        g.bench_with_input(BenchmarkId::from_parameter(n), &n, |b, _| {
            b.iter(|| {
                for x0 in starts() {
                    black_box(ctrl.solve(&x0).unwrap());
                }
            })
        });
    }
    g.finish();
}

/// One warm closed-loop step along the three Section VI loops (60 steps each, repeated), with
/// `settings` and seeded state noise of size `sigma` after every step (projected back onto C).
fn warm_loops(c: &mut Criterion, group: &str, settings: ControllerSettings, sigma: f64) {
    let mut g = c.benchmark_group(group);
    g.sample_size(20);
    for n in HORIZONS {
        let mut ctrl = Controller::new(OcpSpec::paper(n), settings).unwrap();
        let mut seed = 0x5eed_u64;
        let mut noise = move || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 2.0 * sigma
        };
        g.bench_with_input(BenchmarkId::from_parameter(n), &n, |b, _| {
            // time only warm steps: run the three closed loops (60 steps each) repeatedly,
            // excluding each loop's first (cold) step
            b.iter_custom(|iters| {
                let mut total = Duration::ZERO;
                let mut done = 0u64;
                'outer: loop {
                    for x0 in starts() {
                        ctrl.reset();
                        let mut x = x0;
                        let u = ctrl.step(&x).unwrap();
                        x = ctrl.ocp().model().f(&x, &u);
                        for _ in 1..60 {
                            let t = Instant::now();
                            let u = ctrl.step(black_box(&x)).unwrap();
                            total += t.elapsed();
                            x = ctrl.ocp().model().f(&x, &u);
                            if sigma > 0.0 {
                                x += State::new(noise(), noise(), noise());
                                let p = ctrl.ocp().workspace().nearest_point(&x.xy());
                                x[0] = p[0];
                                x[1] = p[1];
                            }
                            done += 1;
                            if done == iters {
                                break 'outer;
                            }
                        }
                    }
                }
                total
            })
        });
    }
    g.finish();
}

fn warm_step(c: &mut Criterion) {
    warm_loops(
        c,
        "warm_step_paper_loops",
        ControllerSettings::default(),
        0.0,
    );
}

fn warm_step_noisy(c: &mut Criterion) {
    // uniform noise of half-width 1.7e-3 (standard deviation 1e-3)
    let sigma = 1e-3 * 3f64.sqrt();
    warm_loops(
        c,
        "warm_step_noisy_paper_loops",
        ControllerSettings::default(),
        sigma,
    );
}

fn warm_step_real_time(c: &mut Criterion) {
    let settings = ControllerSettings {
        real_time: true,
        ..ControllerSettings::default()
    };
    warm_loops(c, "warm_step_real_time_paper_loops", settings, 0.0);
}

criterion_group!(
    benches,
    model,
    sqp_iteration,
    cold_solve,
    cold_solve_two_threads,
    warm_step,
    warm_step_noisy,
    warm_step_real_time
);
criterion_main!(benches);
