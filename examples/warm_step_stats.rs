//! Per-step statistics of the warm controller step along the closed loops of Section VI (the
//! three initial states, 60 steps each, repeated 5 times): median, p90, p99 and max step time,
//! SQP iterations per step, Clarabel iterations per QP, the share of QPs solved by the
//! active-set QP, how often the certified fallback was applied, the closed-loop cost and the
//! steps where (25) fails. The criterion bench `warm_step_paper_loops` reports the mean over the
//! same loops; this example gives the distribution (`cargo bench --bench warm_step_distribution`
//! prints it for every configuration).
//!
//! `cargo run --release --example warm_step_stats -- 1 5` (horizons; default 1 and 5).
//! `--no-prediction` starts every warm SQP from the plain shifted candidate instead.
//! `--no-near-target` starts the steps near x* from the re-anchored shift (not nominal) or the
//! predicted shift (nominal) too (`ControllerSettings::near_target_start = false`).
//! `--line-search` backtracks in the warm SQP as the cold solves do
//! (`ControllerSettings::warm_full_steps = false`).
//! `--real-time` runs the certified real-time mode (one QP per warm step).
//! `--noise SIGMA` adds seeded Gaussian noise of standard deviation SIGMA (m and rad) to the
//! state after every step (`x_{k+1} = f(x_k, u_k) + w_k`), as a real robot's measurements are;
//! a state pushed outside C is put back onto C (the estimator's job), so every step is warm.
//! `--far D` also prints the statistics of the steps at least D (max-norm) from x* only.
//! `--budget US` sets `SqpSettings::time_budget` to US microseconds and prints how far the
//! slowest step overran it, beside the time of one QP: the median of 50 single SQP iterations
//! (evaluation and interior-point QP) from guess (24) at the first start.

use std::f64::consts::{FRAC_PI_2, PI};
use tmpc::{Controller, ControllerSettings, OcpSpec, State, StepPath};

/// One configuration of the loops.
#[derive(Debug, Clone, Copy)]
pub struct Config {
    pub horizon: usize,
    pub noise: f64,
    pub real_time: bool,
    pub prediction: bool,
    /// `ControllerSettings::warm_full_steps`.
    pub full_steps: bool,
    /// `SqpSettings::time_budget` in microseconds.
    pub budget: Option<f64>,
    /// `ControllerSettings::near_target_start`.
    pub near_target: bool,
}

/// The statistics of the warm steps of one configuration.
#[derive(Debug, Clone)]
pub struct Stats {
    /// Step times in microseconds (wall clock), sorted.
    pub times: Vec<f64>,
    /// The same steps' CPU time of the calling thread in microseconds, sorted: without the time
    /// the thread was descheduled, which dominates the wall-clock tail on a loaded machine.
    pub cpu_times: Vec<f64>,
    pub sqp_iterations: usize,
    pub qp_iterations: usize,
    pub qps: usize,
    pub active_set_qps: usize,
    pub fallbacks: usize,
    pub loop_cost: f64,
    pub decrease_fails: usize,
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    let i = ((sorted.len() - 1) as f64 * p).round() as usize;
    sorted[i]
}

/// CPU time of the calling thread in seconds (`CLOCK_THREAD_CPUTIME_ID`).
fn thread_cpu_time() -> f64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid timespec to write into; the clock id is a constant of libc
    unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9
}

/// A seeded standard normal (SplitMix64 and Box-Muller).
fn normal_source(mut seed: u64) -> impl FnMut() -> f64 {
    move || {
        let mut next = || {
            seed = seed.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = seed;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            (((z ^ (z >> 31)) >> 11) as f64 + 0.5) / (1u64 << 53) as f64
        };
        let (a, b) = (next(), next());
        (-2.0 * a.ln()).sqrt() * (2.0 * PI * b).cos()
    }
}

/// Run the three Section VI loops 5 times; the statistics of every warm step, and of the warm
/// steps at least `far` from x* (max-norm).
pub fn run(cfg: Config, far: f64) -> Result<(Stats, Stats), tmpc::Error> {
    let starts = [
        State::new(-1.5, 1.5, FRAC_PI_2),
        State::new(-1.5, -1.5, PI),
        State::new(1.5, -1.5, 0.0),
    ];
    let mut settings = ControllerSettings {
        warm_start_prediction: cfg.prediction,
        warm_full_steps: cfg.full_steps,
        real_time: cfg.real_time,
        near_target_start: cfg.near_target,
        ..ControllerSettings::default()
    };
    settings.sqp.time_budget = cfg
        .budget
        .map(|us| std::time::Duration::from_secs_f64(us * 1e-6));
    let mut normal = normal_source(0x5eed);
    let mut ctrl = Controller::new(OcpSpec::paper(cfg.horizon), settings)?;
    let target = *ctrl.ocp().target();
    let empty = || Stats {
        times: Vec::new(),
        cpu_times: Vec::new(),
        sqp_iterations: 0,
        qp_iterations: 0,
        qps: 0,
        active_set_qps: 0,
        fallbacks: 0,
        loop_cost: 0.0,
        decrease_fails: 0,
    };
    let (mut all, mut distant) = (empty(), empty());
    for rep in 0..5 {
        for x0 in starts {
            ctrl.reset();
            let mut x = x0;
            let mut prev: Option<(f64, f64)> = None;
            for k in 0..60 {
                let cpu = thread_cpu_time();
                let r = ctrl.step_report(&x)?;
                let cpu = thread_cpu_time() - cpu;
                let l = ctrl.ocp().cost().l(&x, &r.input);
                // (25) along noise-free loops: V(x_{k+1}) <= V(x_k) - l(x_k, u_k)
                let fails = cfg.noise == 0.0
                    && prev.is_some_and(|(v, l)| r.value > v - l + 1e-9 * v.max(1.0));
                prev = Some((r.value, l));
                if k > 0 {
                    let is_far = (x - target).amax() >= far;
                    let sinks = if is_far {
                        [Some(&mut all), Some(&mut distant)]
                    } else {
                        [Some(&mut all), None]
                    };
                    for s in sinks.into_iter().flatten() {
                        s.times.push(r.solve_time.as_secs_f64() * 1e6);
                        s.cpu_times.push(cpu * 1e6);
                        s.sqp_iterations += r.sqp.iterations;
                        s.qp_iterations += r.sqp.qp_iterations;
                        s.qps += r.sqp.iterations + r.sqp.elastic_qps;
                        s.active_set_qps += r.sqp.active_set_qps;
                        s.fallbacks += usize::from(r.path == StepPath::Fallback);
                        s.decrease_fails += usize::from(fails);
                    }
                }
                if rep == 0 {
                    all.loop_cost += l;
                }
                x = ctrl.ocp().model().f(&x, &r.input);
                if cfg.noise > 0.0 {
                    x += State::new(
                        cfg.noise * normal(),
                        cfg.noise * normal(),
                        cfg.noise * normal(),
                    );
                    let p = ctrl.ocp().workspace().nearest_point(&x.xy());
                    x[0] = p[0];
                    x[1] = p[1];
                }
            }
        }
    }
    for s in [&mut all, &mut distant] {
        s.times.sort_by(f64::total_cmp);
        s.cpu_times.sort_by(f64::total_cmp);
    }
    Ok((all, distant))
}

/// The median time in µs of one SQP iteration (evaluation and the interior-point QP, zero
/// multipliers) from guess (24) at the first Section VI start, over 50 repetitions.
pub fn one_qp_time(n: usize) -> Result<f64, tmpc::Error> {
    let ocp = tmpc::Ocp::new(OcpSpec::paper(n))?;
    let settings = tmpc::SqpSettings {
        max_iterations: 1,
        ..Default::default()
    };
    let mut s = tmpc::SqpSolver::new(&ocp, settings)?;
    let x0 = State::new(-1.5, 1.5, FRAC_PI_2);
    let m = &tmpc::maneuvers(&x0, ocp.target(), 0.5, ocp.turn_rate_set(), ocp.workspace())?[0];
    let guess = tmpc::guess_24(&x0, n, m)?;
    let mut times: Vec<f64> = (0..50)
        .map(|_| {
            s.solve(&x0, &guess, None)
                .map(|r| r.solve_time.as_secs_f64() * 1e6)
        })
        .collect::<Result<_, _>>()?;
    times.sort_by(f64::total_cmp);
    Ok(times[times.len() / 2])
}

/// The table header of [`row`].
pub const HEADER: &str = "   N  steps  median µs   p90 µs   p99 µs   max µs   CPU median/p99/max µs  SQP it/step  IPM it/QP  active-set QPs  fallbacks  closed-loop cost  (25) fails";

/// One table row.
pub fn row(n: usize, s: &Stats) -> String {
    let steps = s.times.len().max(1);
    let q = |p| {
        if s.times.is_empty() {
            f64::NAN
        } else {
            percentile(&s.times, p)
        }
    };
    let c = |p| {
        if s.cpu_times.is_empty() {
            f64::NAN
        } else {
            percentile(&s.cpu_times, p)
        }
    };
    let cpu = format!("{:.0}/{:.0}/{:.0}", c(0.5), c(0.99), c(1.0));
    format!(
        "{n:>4} {:>6} {:>10.0} {:>8.0} {:>8.0} {:>8.0} {cpu:>23} {:>12.2} {:>10.1} {:>14.0}% {:>10} {:>17.6} {:>11}",
        s.times.len(),
        q(0.5),
        q(0.9),
        q(0.99),
        q(1.0),
        s.sqp_iterations as f64 / steps as f64,
        s.qp_iterations as f64 / s.qps.max(1) as f64,
        100.0 * s.active_set_qps as f64 / s.qps.max(1) as f64,
        s.fallbacks,
        s.loop_cost,
        s.decrease_fails
    )
}

#[allow(dead_code)] // the bench includes this file as a module and has its own main
fn main() -> Result<(), tmpc::Error> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let prediction = !args.iter().any(|a| a == "--no-prediction");
    let real_time = args.iter().any(|a| a == "--real-time");
    let full_steps = !args.iter().any(|a| a == "--line-search");
    let near_target = !args.iter().any(|a| a == "--no-near-target");
    let value = |flag: &str| {
        args.iter()
            .position(|a| a == flag)
            .and_then(|i| args.get(i + 1))
            .and_then(|v| v.parse::<f64>().ok())
    };
    let noise = value("--noise").unwrap_or(0.0);
    let far = value("--far");
    let budget = value("--budget");
    let mut horizons: Vec<usize> = args
        .iter()
        .enumerate()
        .filter(|(i, _)| {
            *i == 0 || !["--noise", "--far", "--budget"].contains(&args[i - 1].as_str())
        })
        .filter_map(|(_, a)| a.parse().ok())
        .collect();
    if horizons.is_empty() {
        horizons = vec![1, 5];
    }
    println!(
        "warm_start_prediction = {prediction}, near_target_start = {near_target}, \
         warm_full_steps = {full_steps}, real_time = {real_time}, noise sigma = {noise:e}, time \
         budget = {}",
        budget.map_or("none".to_string(), |b| format!("{b} µs"))
    );
    println!("{HEADER}");
    for n in horizons {
        let cfg = Config {
            horizon: n,
            noise,
            real_time,
            prediction,
            full_steps,
            budget,
            near_target,
        };
        let (all, distant) = run(cfg, far.unwrap_or(f64::INFINITY))?;
        println!("{}", row(n, &all));
        if let Some(b) = budget {
            let max = all.times.last().copied().unwrap_or(0.0);
            println!(
                "     slowest step {max:.0} µs = budget {b:.0} µs {:+.0} µs; one QP (SQP iteration from guess (24)) {:.0} µs",
                max - b,
                one_qp_time(n)?
            );
        }
        if let Some(d) = far {
            println!("{}   (steps at least {d} from x*)", row(n, &distant));
        }
    }
    Ok(())
}
