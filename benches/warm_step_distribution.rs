//! `cargo bench --bench warm_step_distribution`: the distribution of the warm step (median,
//! p90, p99, max) along the Section VI loops at N = 1, 5, 10, 20, noise-free, under state noise
//! sigma = 1e-4, 1e-3, 1e-2, and in the certified real-time mode: the table of
//! `examples/warm_step_stats.rs` (the same code) for every configuration. Criterion reports
//! means only; this bench reports the tails.

#[path = "../examples/warm_step_stats.rs"]
#[allow(dead_code)]
mod warm_step_stats;

use warm_step_stats::{row, run, Config, HEADER};

fn main() -> Result<(), tmpc::Error> {
    // `cargo bench` passes `--bench`; a name filter selects nothing here
    if std::env::args().skip(1).any(|a| !a.starts_with('-')) {
        return Ok(());
    }
    let modes: [(&str, f64, bool); 5] = [
        ("converged, noise-free", 0.0, false),
        ("state noise sigma = 1e-4", 1e-4, false),
        ("state noise sigma = 1e-3", 1e-3, false),
        ("state noise sigma = 1e-2", 1e-2, false),
        ("certified real-time mode, noise-free", 0.0, true),
    ];
    for (name, noise, real_time) in modes {
        println!("{name}\n{HEADER}");
        for n in [1, 5, 10, 20] {
            let cfg = Config {
                horizon: n,
                noise,
                real_time,
                prediction: true,
                full_steps: true,
                budget: None,
                near_target: true,
            };
            let (all, _) = run(cfg, f64::INFINITY)?;
            println!("{}", row(n, &all));
        }
    }
    Ok(())
}
