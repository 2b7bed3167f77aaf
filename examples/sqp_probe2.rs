use tmpc::*;
fn main() {
    let n = 5;
    let ocp = Ocp::new(OcpSpec::paper(n)).unwrap();
    let mut s = SqpSolver::new(&ocp, SqpSettings::default()).unwrap();
    let x0 = State::new(-1.5, 1.5, std::f64::consts::FRAC_PI_2);
    let ms = maneuvers(
        &x0,
        ocp.target(),
        ocp.model().dt(),
        ocp.turn_rate_set(),
        ocp.workspace(),
    )
    .unwrap();
    let g = guess_24(&x0, n, &ms[0]);
    let t = std::time::Instant::now();
    let mut tot = 0;
    for _ in 0..200 {
        let r = s.solve(&x0, &g, None);
        tot += r.iterations;
    }
    println!("{:?} per SQP iteration", t.elapsed() / tot as u32);
}
