//! A forward pass performs zero heap allocations (counting global allocator).
//!
//! Only allocations made by the measuring thread are counted: the test harness's own thread
//! allocates (bookkeeping, output capture) concurrently with the test, and counting those made
//! the test flaky on a loaded machine.
#![allow(unsafe_code)] // a global allocator must implement an unsafe trait

use nn_infer::{Activation, Affine, Bounds, Mlp};
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

struct Counting;

thread_local! {
    // `const` thread-locals need no lazy initialisation, so touching them inside the
    // allocator cannot recurse into it.
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

fn count() {
    // `try_with`: the slot is gone while the thread is being torn down.
    let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
}

fn allocations() -> usize {
    ALLOCATIONS.with(Cell::get)
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        // SAFETY: forwarding the caller's layout to the system allocator.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: ptr was allocated by System with this layout.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count();
        // SAFETY: as above.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn forward_does_not_allocate() {
    let mut net = Mlp::random(
        &[20, 30, 30, 30, 30, 5],
        Activation::Relu,
        Activation::Identity,
        5,
    )
    .unwrap()
    .with_input_normalization(Affine {
        offset: vec![0.0; 20],
        scale: vec![2.0; 20],
    })
    .unwrap()
    .with_output_normalization(Affine {
        offset: vec![1.0; 5],
        scale: vec![0.5; 5],
    })
    .unwrap()
    .with_output_clip(Bounds {
        lower: vec![-1.0; 5],
        upper: vec![1.0; 5],
    })
    .unwrap();
    let x = [0.3; 20];
    let mut y = [0.0; 5];
    net.forward(&x, &mut y).unwrap(); // warm-up
    let before = allocations();
    for _ in 0..1000 {
        net.forward(std::hint::black_box(&x), &mut y).unwrap();
    }
    let after = allocations();
    assert_eq!(
        after - before,
        0,
        "{} allocations in 1000 forward calls",
        after - before
    );
}

#[test]
fn the_counter_sees_allocations_on_this_thread() {
    // Guards the guard: if counting silently broke, the test above would pass vacuously.
    let before = allocations();
    let v: Vec<u64> = std::hint::black_box(vec![7; 64]);
    assert_eq!(v.len(), 64);
    assert!(allocations() > before);
}
