use tmpc::*;
fn main() {
    for n in [1usize, 5] {
        let ocp = Ocp::new(OcpSpec::paper(n)).unwrap();
        for mode in [HessianMode::GaussNewton, HessianMode::ExactProjected] {
            let mut s = SqpSolver::new(
                &ocp,
                SqpSettings {
                    hessian: mode,
                    ..Default::default()
                },
            )
            .unwrap();
            for x0 in [
                State::new(-1.5, 1.5, std::f64::consts::FRAC_PI_2),
                State::new(-1.5, -1.5, std::f64::consts::PI),
                State::new(1.5, -1.5, 0.0),
            ] {
                let ms = maneuvers(
                    &x0,
                    ocp.target(),
                    ocp.model().dt(),
                    ocp.turn_rate_set(),
                    ocp.workspace(),
                )
                .unwrap();
                let mut best = f64::INFINITY;
                for m in &ms {
                    let g = guess_24(&x0, n, m);
                    let r = s.solve(&x0, &g, None);
                    let (ev, _) = ocp.evaluate(&x0, s.inputs()).unwrap();
                    println!("N={n} {mode:?} x0={:?} {:?}/{:?} -> {:?} it={} qpit={} el={} kkt={:.1e} viol={:.1e} cost={:.10} roll_viol={:.1e} t={:?}", x0.as_slice(), m.direction, m.split, r.status, r.iterations, r.qp_iterations, r.elastic_qps, r.kkt_residual, r.max_violation, r.cost, ev.max_violation, r.solve_time);
                    if r.status == SqpStatus::Converged {
                        best = best.min(r.cost);
                    }
                }
                println!("  best {best:.10}");
            }
        }
    }
}
