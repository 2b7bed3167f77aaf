use tmpc::*;
fn main() {
    for n in [1usize, 5] {
        let mut c = Controller::new(OcpSpec::paper(n), ControllerSettings::default()).unwrap();
        for x0 in [
            State::new(-1.5, 1.5, std::f64::consts::FRAC_PI_2),
            State::new(-1.5, -1.5, std::f64::consts::PI),
            State::new(1.5, -1.5, 0.0),
        ] {
            let t = std::time::Instant::now();
            let sol = c.solve(&x0).unwrap();
            let tc = t.elapsed();
            let cl = simulate(&mut c, &x0, 60).unwrap();
            let err = (cl.states.last().unwrap() - c.ocp().target()).norm();
            let minm = cl
                .decrease_margins
                .iter()
                .cloned()
                .fold(f64::INFINITY, f64::min);
            let mut ts: Vec<_> = cl.solve_times[1..].to_vec();
            ts.sort();
            let fb = cl.fallbacks();
            let its: Vec<usize> = Vec::new();
            let _ = its;
            println!("N={n} V0={:.10} starts={} conv={} cold={:?} err={:.2e} min_margin={:.3e} fallbacks={} med={:?} max={:?} viol={:.1e}", sol.cost, sol.starts, sol.converged_starts, tc, err, minm, fb, ts[ts.len()/2], ts.last().unwrap(), cl.max_violation);
        }
    }
}
