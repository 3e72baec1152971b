//! A simulated tick allocates nothing: counted with a global allocator.
#![allow(unsafe_code)] // a counting global allocator needs `unsafe impl GlobalAlloc`

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use nashtrack_core::games::ScenarioKind;
use nashtrack_core::Settings;
use nashtrack_sim::Simulation;

struct Counting;

thread_local! {
    // Per thread: the simulation's thread is the one measured (the test
    // harness's own threads allocated 4 times once, in a loaded suite).
    static ALLOCATIONS: Cell<u64> = const { Cell::new(0) };
}

fn allocations() -> u64 {
    ALLOCATIONS.with(Cell::get)
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let _ = ALLOCATIONS.try_with(|n| n.set(n.get() + 1));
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
        let before = allocations();
        for _ in 0..400 {
            assert!(sim.step().unwrap().is_some());
        }
        let after = allocations();
        assert_eq!(
            after - before,
            0,
            "{scenario:?}: {} allocations in 400 ticks",
            after - before
        );
    }
}
