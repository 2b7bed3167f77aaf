//! An embedder's view of tmpc: a crate of its own that depends on tmpc by path (nothing copied
//! from tmpc's manifest) and counts heap allocations with a global allocator. A warm, nominal
//! `Controller::step` must make none, at N = 1 and N = 5. Exits non-zero otherwise.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};
use tmpc::{Controller, ControllerSettings, OcpSpec, State};

struct Counting;
static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::SeqCst);
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        unsafe { System.dealloc(p, l) }
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, n: usize) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::SeqCst);
        unsafe { System.realloc(p, l, n) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut failed = false;
    for n in [1usize, 5] {
        let mut c = Controller::new(OcpSpec::paper(n), ControllerSettings::default())?;
        let mut x = State::new(-1.5, 1.5, std::f64::consts::FRAC_PI_2);
        for _ in 0..3 {
            let u = c.step(&x)?;
            x = c.ocp().model().f(&x, &u);
        }
        let (mut allocations, mut qps) = (0, 0);
        for _ in 0..10 {
            let before = ALLOCATIONS.load(Ordering::SeqCst);
            let u = c.step(&x)?;
            allocations += ALLOCATIONS.load(Ordering::SeqCst) - before;
            let rep = c.last_step().ok_or("no report")?;
            qps += rep.sqp.iterations;
            x = c.ocp().model().f(&x, &u);
        }
        println!("N = {n}: {allocations} heap allocations in 10 warm steps ({qps} QPs)");
        failed |= allocations != 0 || qps < 10;
    }
    if failed {
        return Err(
            "a warm step allocated (or solved no QP): the embedder does not get the \
                    patched Clarabel"
                .into(),
        );
    }
    Ok(())
}
