use tmpc::*;
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let n: usize = args[1].parse().unwrap();
    let case: usize = args[2].parse().unwrap();
    let var: usize = args[3].parse().unwrap();
    let ocp = Ocp::new(OcpSpec::paper(n)).unwrap();
    let mut s = SqpSolver::new(&ocp, SqpSettings::default()).unwrap();
    let x0 = [
        State::new(-1.5, 1.5, std::f64::consts::FRAC_PI_2),
        State::new(-1.5, -1.5, std::f64::consts::PI),
        State::new(1.5, -1.5, 0.0),
    ][case];
    let ms = maneuvers(
        &x0,
        ocp.target(),
        ocp.model().dt(),
        ocp.turn_rate_set(),
        ocp.workspace(),
    )
    .unwrap();
    let g = guess_24(&x0, n, &ms[var]);
    let r = s.solve(&x0, &g, None);
    println!("{r:?}");
}
