//! A simulated tick allocates nothing: counted with a global allocator.
#![allow(unsafe_code)] // a counting global allocator needs `unsafe impl GlobalAlloc`

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicU64, Ordering};

use nashtrack_core::games::ScenarioKind;
use nashtrack_core::Settings;
use nashtrack_sim::Simulation;

struct Counting;
static ALLOCATIONS: AtomicU64 = AtomicU64::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn ticks_do_not_allocate() {
    for (scenario, players, dim) in [
        (ScenarioKind::Robots, 5, 2),
        (ScenarioKind::Quadratic, 50, 2),
    ] {
        let mut s = Settings::paper();
        s.scenario = scenario;
        s.players = players;
        s.dim = dim;
        s.q = 5;
        s.tau = 2;
        s.ticks = 500;
        let spec = s.validate().unwrap();
        let mut sim = Simulation::new(&spec).unwrap();
        // Warm up past q so the predictor's full path runs.
        for _ in 0..20 {
            sim.step().unwrap();
        }
        let before = ALLOCATIONS.load(Ordering::Relaxed);
        for _ in 0..400 {
            assert!(sim.step().unwrap().is_some());
        }
        let after = ALLOCATIONS.load(Ordering::Relaxed);
        assert_eq!(
            after - before,
            0,
            "{scenario:?}: {} allocations in 400 ticks",
            after - before
        );
    }
}
