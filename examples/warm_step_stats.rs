//! Per-step statistics of the warm controller step along the closed loops of Section VI (the
//! three initial states, 60 steps each, repeated 5 times): median, p90, p99 and max step time,
//! SQP iterations per step, Clarabel iterations per QP, and how often the certified fallback was
//! applied. The criterion bench `warm_step_paper_loops` reports the mean over the same loops;
//! this example gives the distribution.
//!
//! `cargo run --release --example warm_step_stats -- 1 5` (horizons; default 1 and 5).
//! `--no-prediction` starts every warm SQP from the plain shifted candidate instead.
//! `--real-time` runs the certified real-time mode (one QP per warm step).
//! `--noise SIGMA` adds seeded Gaussian noise of standard deviation SIGMA (m and rad) to the
//! state after every step (`x_{k+1} = f(x_k, u_k) + w_k`), as a real robot's measurements are;
//! a state pushed outside C is put back onto C (the estimator's job), so every step is warm.

use std::f64::consts::{FRAC_PI_2, PI};
use tmpc::{Controller, ControllerSettings, OcpSpec, State, StepPath};

fn percentile(sorted: &[f64], p: f64) -> f64 {
    let i = ((sorted.len() - 1) as f64 * p).round() as usize;
    sorted[i]
}

fn main() -> Result<(), tmpc::Error> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let prediction = !args.iter().any(|a| a == "--no-prediction");
    let real_time = args.iter().any(|a| a == "--real-time");
    let noise: f64 = args
        .iter()
        .position(|a| a == "--noise")
        .and_then(|i| args.get(i + 1))
        .and_then(|v| v.parse().ok())
        .unwrap_or(0.0);
    let mut horizons: Vec<usize> = args
        .iter()
        .enumerate()
        .filter(|(i, _)| *i == 0 || args[i - 1] != "--noise")
        .filter_map(|(_, a)| a.parse().ok())
        .collect();
    if horizons.is_empty() {
        horizons = vec![1, 5];
    }
    let starts = [
        State::new(-1.5, 1.5, FRAC_PI_2),
        State::new(-1.5, -1.5, PI),
        State::new(1.5, -1.5, 0.0),
    ];
    println!(
        "warm_start_prediction = {prediction}, real_time = {real_time}, noise sigma = {noise:e}"
    );
    // a seeded standard normal (SplitMix64 and Box-Muller)
    let mut seed: u64 = 0x5eed;
    let mut normal = move || {
        let mut next = || {
            seed = seed.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = seed;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            (((z ^ (z >> 31)) >> 11) as f64 + 0.5) / (1u64 << 53) as f64
        };
        let (a, b) = (next(), next());
        (-2.0 * a.ln()).sqrt() * (2.0 * PI * b).cos()
    };
    println!(
        "   N  steps  median µs   p90 µs   p99 µs   max µs  SQP it/step  IPM it/QP  fallbacks  closed-loop cost  (25) fails"
    );
    for n in horizons {
        let settings = ControllerSettings {
            warm_start_prediction: prediction,
            real_time,
            ..ControllerSettings::default()
        };
        let mut ctrl = Controller::new(OcpSpec::paper(n), settings)?;
        let mut times = Vec::new();
        let (mut sqp_its, mut qp_its, mut fallbacks) = (0usize, 0usize, 0usize);
        // sum of l(x_k, u_k) over the loops (one repetition), and steps where (25) fails
        let (mut loop_cost, mut decrease_fails) = (0.0_f64, 0usize);
        for rep in 0..5 {
            for x0 in starts {
                ctrl.reset();
                let mut x = x0;
                let mut prev: Option<(f64, f64)> = None;
                for k in 0..60 {
                    let r = ctrl.step_report(&x)?;
                    if let Some((v, l)) = prev {
                        if r.value > v - l + 1e-9 * v.max(1.0) && noise == 0.0 {
                            decrease_fails += 1;
                        }
                    }
                    let l = ctrl.ocp().cost().l(&x, &r.input);
                    prev = Some((r.value, l));
                    if rep == 0 {
                        loop_cost += l;
                    }
                    if k > 0 {
                        times.push(r.solve_time.as_secs_f64() * 1e6);
                        sqp_its += r.sqp.iterations;
                        qp_its += r.sqp.qp_iterations;
                        fallbacks += usize::from(r.path == StepPath::Fallback);
                    }
                    x = ctrl.ocp().model().f(&x, &r.input);
                    if noise > 0.0 {
                        x += State::new(noise * normal(), noise * normal(), noise * normal());
                        let ws = ctrl.ocp().workspace();
                        let p = ws.nearest_point(&x.xy());
                        x[0] = p[0];
                        x[1] = p[1];
                    }
                }
            }
        }
        times.sort_by(f64::total_cmp);
        let steps = times.len();
        println!(
            "{n:>4} {steps:>6} {:>10.0} {:>8.0} {:>8.0} {:>8.0} {:>12.2} {:>10.1} {:>10} {:>17.6} {:>12}",
            percentile(&times, 0.5),
            percentile(&times, 0.9),
            percentile(&times, 0.99),
            times[steps - 1],
            sqp_its as f64 / steps as f64,
            qp_its as f64 / sqp_its.max(1) as f64,
            fallbacks,
            loop_cost,
            decrease_fails
        );
    }
    Ok(())
}
