//! A counting global allocator: it forwards to the system allocator and counts the
//! allocations of a thread while that thread has counting on. Each test crate that
//! proves a path allocation free declares it as its own global allocator (that must
//! be done per crate):
//!
//! ```ignore
//! #[global_allocator]
//! static GLOBAL: common::alloc::Counting = common::alloc::Counting;
//! ```

// A counting `GlobalAlloc` cannot be written without `unsafe`.
#![allow(unsafe_code)]

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use forcegate::config::GatewayConfig;
use forcegate::sim::environment::EnvironmentParams;
use forcegate::sim::mock_krc::MockKrc;
use forcegate::sim::world::World;

/// The allocator: the system's, counting.
pub struct Counting;

thread_local! {
    static COUNTING: Cell<bool> = const { Cell::new(false) };
    static ALLOCATIONS: Cell<u64> = const { Cell::new(0) };
}

fn note() {
    // `try_with`: the allocator may run while thread-locals are torn down.
    let _ = COUNTING.try_with(|c| {
        if c.get() {
            let _ = ALLOCATIONS.try_with(|a| a.set(a.get() + 1));
        }
    });
}

// SAFETY: forwards to the system allocator unchanged; only counts.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        note();
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        note();
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        note();
        // SAFETY: same contract as the caller's.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: same contract as the caller's.
        unsafe { System.dealloc(ptr, layout) }
    }
}

/// Turns counting on or off for this thread.
pub fn set_counting(on: bool) {
    COUNTING.with(|c| c.set(on));
}

/// Allocations counted on this thread so far.
pub fn allocations() -> u64 {
    ALLOCATIONS.with(Cell::get)
}

/// Allocations counted on this thread so far; the count starts again from zero.
pub fn take_allocations() -> u64 {
    ALLOCATIONS.with(|a| a.replace(0))
}

/// `f()`, its allocations on this thread counted if `on` (added to the count).
pub fn counted<T>(on: bool, f: impl FnOnce() -> T) -> T {
    if on {
        set_counting(true);
    }
    let out = f();
    if on {
        set_counting(false);
    }
    out
}

/// Allocations this thread made while running `f` (the count starts from zero).
pub fn during(f: impl FnOnce()) -> u64 {
    ALLOCATIONS.with(|a| a.set(0));
    set_counting(true);
    f();
    set_counting(false);
    allocations()
}

/// The world the allocation proofs run the endpoint in: `env` ahead of `mock`'s start
/// pose along the law's contact direction, the default sensor model with the config's
/// processing (mounting, tool load, orientation source).
pub fn world(env: EnvironmentParams, cfg: &GatewayConfig, mock: &MockKrc) -> World {
    // The sensor model processed as the config processes it (a config that
    // follows RIst's orientation reads the tool frame's wrench).
    let sensor = forcegate::sim::world::SensorModelParams {
        processing: cfg.sensor.processing.clone(),
        ..Default::default()
    };
    World::new(
        env,
        sensor,
        cfg.control.contact_direction,
        mock.start_pose(),
    )
    .unwrap()
}
