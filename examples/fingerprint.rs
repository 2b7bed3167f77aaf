//! A bit-for-bit fingerprint of the controller's behaviour, for comparing two builds (a
//! restructure must leave it unchanged): the six closed loops of Section VI (N = 1 and 5, 60
//! steps) and 20 seeded closed loops of the second, pentagon setup (N = 3, 40 steps). Every step
//! prints its applied input and value as IEEE bit patterns, the path, and the SQP and Clarabel
//! iteration counts; the last line is a hash of all of it.
//!
//! `cargo run --release --example fingerprint > before.txt`, change the code, run it again and
//! `diff` the two files.

use std::collections::hash_map::DefaultHasher;
use std::f64::consts::{FRAC_PI_2, PI};
use std::hash::{Hash, Hasher};
use tmpc::{Controller, ControllerSettings, OcpSpec, State};

fn run(name: &str, spec: OcpSpec, starts: &[State], steps: usize, h: &mut DefaultHasher) {
    let mut c = Controller::new(spec, ControllerSettings::default()).expect("valid setup");
    for (i, x0) in starts.iter().enumerate() {
        c.reset();
        let mut x = *x0;
        for k in 0..steps {
            let r = c.step_report(&x).expect("a step of the closed loop");
            let line = format!(
                "{name} start {i} k {k}: u {:016x} {:016x} V {:016x} {} sqp {} qp {} {}",
                r.input[0].to_bits(),
                r.input[1].to_bits(),
                r.value.to_bits(),
                r.path.as_str(),
                r.sqp.iterations,
                r.sqp.qp_iterations,
                r.sqp.status.as_str()
            );
            line.hash(h);
            println!("{line}");
            x = c.ocp().model().f(&x, &r.input);
        }
    }
}

fn main() {
    let mut h = DefaultHasher::new();
    let paper = [
        State::new(-1.5, 1.5, FRAC_PI_2),
        State::new(-1.5, -1.5, PI),
        State::new(1.5, -1.5, 0.0),
    ];
    for n in [1, 5] {
        run(
            &format!("paper N={n}"),
            OcpSpec::paper(n),
            &paper,
            60,
            &mut h,
        );
    }
    // seeded starts in the pentagon's X∩E (a fixed linear congruential sequence)
    let spec = OcpSpec::pentagon(3);
    let mut seed: u64 = 20240611;
    let mut uniform = || {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (seed >> 11) as f64 / (1u64 << 53) as f64
    };
    let mut starts = Vec::new();
    while starts.len() < 20 {
        let p = nalgebra::Vector2::new(-3.0 + 4.5 * uniform(), -1.0 + 3.0 * uniform());
        let th = spec.target[2] - PI + 2.0 * PI * uniform();
        if spec.workspace.contains(&p, 0.0) {
            starts.push(State::new(p[0], p[1], th));
        }
    }
    run("pentagon N=3", spec, &starts, 40, &mut h);
    println!("fingerprint {:016x}", h.finish());
}
