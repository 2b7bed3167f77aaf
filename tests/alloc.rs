//! A warm, nominal `Controller::step` performs no heap allocation after the first steps: not in
//! tmpc, not in Clarabel (whose solve timers allocated once per QP solve before the patch in
//! `vendor/clarabel/TMPC-PATCH.md`).

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};
use tmpc::{Controller, ControllerSettings, OcpSpec, SqpStatus, State, StepPath, StepReport};

mod common;

struct Counting;
static ALLOCS: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::SeqCst);
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        unsafe { System.dealloc(p, l) }
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, n: usize) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::SeqCst);
        unsafe { System.realloc(p, l, n) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// One test (the counter is global: tests running in parallel threads would count each other).
#[test]
fn warm_steps_do_not_allocate() {
    warm_nominal_step_does_not_allocate();
    warm_noisy_step_does_not_allocate();
    warm_corrected_step_does_not_allocate();
    warm_step_along_a_wall_does_not_allocate();
    warm_parked_step_at_a_corner_does_not_allocate();
    warm_inertia_corrected_steps_do_not_allocate();
    warm_capped_steps_do_not_allocate();
}

fn warm_nominal_step_does_not_allocate() {
    for (n, real_time) in [(1usize, false), (5, false), (1, true), (5, true)] {
        let settings = ControllerSettings {
            real_time,
            ..ControllerSettings::default()
        };
        let mut c = Controller::new(OcpSpec::paper(n), settings).unwrap();
        let mut x = State::new(-1.5, 1.5, std::f64::consts::FRAC_PI_2);
        // cold step, then two warm steps (the second QP solver may be built lazily)
        for _ in 0..3 {
            let u = c.step(&x).unwrap();
            x = c.ocp().model().f(&x, &u);
        }
        let mut counted = Vec::new();
        for _ in 0..10 {
            let before = ALLOCS.load(Ordering::SeqCst);
            let u = c.step(&x).unwrap();
            let allocs = ALLOCS.load(Ordering::SeqCst) - before;
            let rep = c.last_step().unwrap();
            assert!(rep.nominal);
            let qp_solves = rep.sqp.iterations + rep.sqp.elastic_qps;
            counted.push((allocs, qp_solves));
            x = c.ocp().model().f(&x, &u);
        }
        assert!(
            counted.iter().all(|&(a, _)| a == 0),
            "N={n} real_time={real_time}: (allocations, QP solves) per warm step {counted:?}"
        );
        // the steps did solve QPs (the count is not vacuous)
        assert!(counted.iter().map(|&(_, q)| q).sum::<usize>() >= 5);
    }
}

/// The same for warm steps from disturbed states (every step non-nominal: the candidate is the
/// cheaper of the re-anchored shift and the guesses (24), built in reused buffers).
fn warm_noisy_step_does_not_allocate() {
    for n in [1usize, 5] {
        let mut c = Controller::new(OcpSpec::paper(n), ControllerSettings::default()).unwrap();
        let mut x = State::new(-1.5, 1.5, std::f64::consts::FRAC_PI_2);
        let mut sign = 1.0;
        let step = |c: &mut Controller, x: &mut State, sign: &mut f64| {
            let u = c.step(x).unwrap();
            *x = c.ocp().model().f(x, &u);
            // a disturbance of 1e-4 m, alternating in sign, never outside C here
            *x += State::new(1e-4 * *sign, -1e-4 * *sign, 1e-4);
            *sign = -*sign;
        };
        for _ in 0..3 {
            step(&mut c, &mut x, &mut sign);
        }
        let mut counted = Vec::new();
        for _ in 0..10 {
            let before = ALLOCS.load(Ordering::SeqCst);
            step(&mut c, &mut x, &mut sign);
            counted.push(ALLOCS.load(Ordering::SeqCst) - before);
            assert!(!c.last_step().unwrap().nominal);
        }
        assert!(
            counted.iter().all(|&a| a == 0),
            "N={n}: allocations per noisy warm step {counted:?}"
        );
    }
}

/// The same for warm steps under state noise of 1e-2 (`common::normal_source`), where some SQP
/// runs end with the feasibility correction instead of one more QP
/// (`SqpReport::feasibility_corrected`).
fn warm_corrected_step_does_not_allocate() {
    for n in [1usize, 5] {
        let mut c = Controller::new(OcpSpec::paper(n), ControllerSettings::default()).unwrap();
        let mut normal = common::normal_source(0x5eed);
        let mut step = |c: &mut Controller, x: &mut State| {
            let u = c.step(x).unwrap();
            *x = c.ocp().model().f(x, &u);
            *x += State::new(normal(), normal(), normal()) * 1e-2;
            let p = c.ocp().workspace().nearest_point(&x.xy());
            x[0] = p[0];
            x[1] = p[1];
        };
        let (mut counted, mut corrected) = (Vec::new(), 0);
        for x0 in common::paper_starts() {
            c.reset();
            let mut x = x0;
            for _ in 0..3 {
                step(&mut c, &mut x);
            }
            for _ in 0..57 {
                let before = ALLOCS.load(Ordering::SeqCst);
                step(&mut c, &mut x);
                counted.push(ALLOCS.load(Ordering::SeqCst) - before);
                corrected += usize::from(c.last_step().unwrap().sqp.feasibility_corrected);
            }
        }
        assert!(
            counted.iter().all(|&a| a == 0),
            "N={n}: allocations per noisy warm step {counted:?}"
        );
        // the corrections ran in counted steps (the test is not vacuous; measured 10 / 3 of 171
        // at N = 1 / 5)
        assert!(
            corrected >= 2,
            "N={n}: {corrected} steps ended with the correction"
        );
    }
}

/// Warm steps of a plan along a wall under measured offsets of 1e-7 (`tests/disturbed_edges.rs`,
/// `a_robot_driving_along_a_wall_under_offsets_arrives`): their full QPs often end
/// `AlmostSolved` and are solved again accurately, with the settings changed in place (Clarabel
/// patch 5), the first solution kept in buffers of the build.
fn warm_step_along_a_wall_does_not_allocate() {
    use std::f64::consts::PI;
    let spec = OcpSpec {
        target: State::new(-2.0, 2.0, PI),
        ..OcpSpec::paper(3)
    };
    let settings = ControllerSettings {
        state_tolerance: 1e-6,
        ..ControllerSettings::default()
    };
    let mut c = Controller::new(spec, settings).unwrap();
    let mut x = State::new(-2.0, -2.0, 5.893_647_018_379_915);
    let mut counted = Vec::new();
    for k in 0..25 {
        // offsets of 1e-7 in a direction that turns with k (out of the wall and back, and in
        // heading), never further than 1e-6 outside C
        let a = 2.399_963 * k as f64;
        let m = x + State::new(-a.cos().abs(), a.sin(), (1.7 * a).cos()) * 1e-7;
        let before = ALLOCS.load(Ordering::SeqCst);
        let u = c.step(&m).unwrap();
        if k >= 3 {
            counted.push(ALLOCS.load(Ordering::SeqCst) - before);
        }
        x = c.ocp().model().f(&x, &u);
    }
    assert!(
        counted.iter().all(|&a| a == 0),
        "allocations per warm step along the wall {counted:?}"
    );
}

/// Warm steps of a robot parked at a corner target and measured off it by 1.5e-7 in heading
/// (above `accept_tolerance`) and 3e-8 sideways (`tests/disturbed_edges.rs`,
/// `a_robot_parked_on_a_vertex_under_heading_offsets_stays_parked`): the shift misses x*, the
/// full-rank terminal correction leaves C, the truncated one is run (at 12 of these steps, counted
/// by a temporary print when this test was written) and the turn on the spot is tried, all in
/// reused buffers.
fn warm_parked_step_at_a_corner_does_not_allocate() {
    let target = State::new(2.0, 2.0, 0.0);
    let spec = OcpSpec {
        target,
        ..OcpSpec::paper(3)
    };
    let mut c = Controller::new(spec, ControllerSettings::default()).unwrap();
    let mut x = target;
    let mut counted = Vec::new();
    let mut small = 0;
    for k in 0..25 {
        let sign = if k % 2 == 0 { 1.0 } else { -1.0 };
        // 3e-8 beside x* into C (below accept_tolerance, out of reach of the four terminal
        // steps at rest: the full-rank correction leaves C, the truncated one is taken)
        let m = x + State::new(0.0, -3e-8, sign * 1.5e-7);
        let before = ALLOCS.load(Ordering::SeqCst);
        let rep = c.step_report(&m).unwrap();
        if k >= 3 {
            counted.push(ALLOCS.load(Ordering::SeqCst) - before);
            small += usize::from(!rep.nominal && rep.candidate_cost < 1e-10);
        }
        x = c.ocp().model().f(&x, &rep.input);
    }
    assert!(
        counted.iter().all(|&a| a == 0),
        "allocations per parked warm step {counted:?}"
    );
    // the steps were not nominal (the candidate search ran) and kept a small candidate (not a
    // Lemma 2 re-parking)
    assert!(small >= 20, "{small} of 22 steps with a small candidate");
}

/// The robot that a short cold plan leaves at rest 2.9e-8 beside a target 1e-5 inside a corner
/// (`tests/controller.rs::a_robot_parked_beside_the_target_by_a_short_cold_plan_gets_onto_it`):
/// its warm SQPs at rest correct the Hessian's inertia (`tmpc::INERTIA_CORRECTION_AFTER`), and
/// their steps take the merit line search.
fn warm_inertia_corrected_steps_do_not_allocate() {
    let spec = OcpSpec {
        target: State::new(1.99999, 1.99999, 0.25 * std::f64::consts::PI),
        ..OcpSpec::paper(1)
    };
    let settings = ControllerSettings {
        state_tolerance: 1e-6,
        ..ControllerSettings::default()
    };
    let mut c = Controller::new(spec, settings).unwrap();
    let mut x = State::new(2.0, 2.0, -0.8343883936407139);
    let mut counted = Vec::new();
    let mut converged = 0;
    for k in 0..30 {
        let before = ALLOCS.load(Ordering::SeqCst);
        let rep = c.step_report(&x).unwrap();
        if k >= 3 {
            counted.push(ALLOCS.load(Ordering::SeqCst) - before);
            converged += usize::from(rep.sqp.status == tmpc::SqpStatus::Converged);
        }
        x = c.ocp().model().f(&x, &rep.input);
    }
    assert!(
        counted.iter().all(|&a| a == 0),
        "allocations per warm step {counted:?}"
    );
    assert!(converged >= 20, "{converged} of 27 warm SQPs converged");
}

/// Warm steps cut off by a small warm cap: the repaired iterate applied (Section VI loop, cap 2)
/// and, on a hexagon wall under seeded offsets of 1e-5 with a cap of 3, the steps whose SQP
/// resumes the iterate of a step that waited.
fn warm_capped_steps_do_not_allocate() {
    let capped = |cap| ControllerSettings {
        state_tolerance: 1e-6,
        warm_max_iterations: cap,
        ..ControllerSettings::default()
    };
    let mut c = Controller::new(OcpSpec::paper(1), capped(2)).unwrap();
    let mut x = State::new(-1.5, 1.5, 0.5 * std::f64::consts::PI);
    let (mut counted, mut repaired) = (Vec::new(), 0);
    for k in 0..40 {
        let before = ALLOCS.load(Ordering::SeqCst);
        let rep = c.step_report(&x).unwrap();
        if k >= 3 {
            counted.push(ALLOCS.load(Ordering::SeqCst) - before);
            repaired += usize::from(
                rep.path == StepPath::Sqp && rep.sqp.status == SqpStatus::IterationLimit,
            );
        }
        x = c.ocp().model().f(&x, &rep.input);
    }
    assert!(
        counted.iter().all(|&a| a == 0),
        "allocations per capped warm step {counted:?}"
    );
    assert!(repaired >= 10, "{repaired} repaired iterates applied");

    let (spec, start) = common::hexagon_wall();
    let mut c = Controller::new(spec, capped(3)).unwrap();
    let mut seed = 0x5eed_u64;
    let mut offset = || {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 2e-5
    };
    let (mut resumed, mut waited) = (0, false);
    let counted = wall_loop_allocations(&mut c, start, &mut offset, |k, rep| {
        if k >= 3 {
            resumed += usize::from(waited);
        }
        // this step's iterate is resumed by the next one
        waited = rep.path == StepPath::Fallback
            && rep.input.amax() == 0.0
            && rep.sqp.status == SqpStatus::IterationLimit;
    });
    assert!(
        counted.iter().all(|&a| a == 0),
        "allocations per warm step on the wall {counted:?}"
    );
    assert!(resumed >= 3, "{resumed} resumed warm steps");

    // a budget that leaves no QP step: the prompt guesses of a fallback that would wait (a
    // fallback whose value is below its candidate's cost)
    let (spec, start) = common::hexagon_wall();
    let mut settings = capped(10);
    settings.sqp.time_budget = Some(std::time::Duration::from_nanos(1));
    let mut c = Controller::new(spec, settings).unwrap();
    let mut prompt = 0;
    let counted = wall_loop_allocations(&mut c, start, &mut offset, |k, rep| {
        if k >= 3 {
            prompt += usize::from(rep.path == StepPath::Fallback && rep.value < rep.candidate_cost);
        }
    });
    assert!(
        counted.iter().all(|&a| a == 0),
        "allocations per warm step without a QP step {counted:?}"
    );
    assert!(prompt >= 5, "{prompt} prompt guesses applied");
}

/// 60 steps of a loop from `start` whose measurements are offset by `offset()` in every
/// component and moved onto C (`common::onto_workspace`, as an estimator would): the heap
/// allocations of every step from the fourth on; `each(k, report)` sees every step's report.
fn wall_loop_allocations(
    c: &mut Controller,
    start: State,
    offset: &mut impl FnMut() -> f64,
    mut each: impl FnMut(usize, &StepReport),
) -> Vec<usize> {
    let ws = c.ocp().workspace().clone();
    let mut x = start;
    let mut counted = Vec::new();
    for k in 0..60 {
        let m = common::onto_workspace(&ws, x + State::new(offset(), offset(), offset()));
        let before = ALLOCS.load(Ordering::SeqCst);
        let rep = c.step_report(&m).unwrap();
        if k >= 3 {
            counted.push(ALLOCS.load(Ordering::SeqCst) - before);
        }
        each(k, &rep);
        x = c.ocp().model().f(&x, &rep.input);
    }
    counted
}
