//! A forward pass performs zero heap allocations (counting global allocator).
#![allow(unsafe_code)] // a global allocator must implement an unsafe trait

use nn_infer::{Activation, Affine, Bounds, Mlp};
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

struct Counting;
static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::SeqCst);
        // SAFETY: forwarding the caller's layout to the system allocator.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: ptr was allocated by System with this layout.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::SeqCst);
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
    let before = ALLOCATIONS.load(Ordering::SeqCst);
    for _ in 0..1000 {
        net.forward(std::hint::black_box(&x), &mut y).unwrap();
    }
    let after = ALLOCATIONS.load(Ordering::SeqCst);
    assert_eq!(
        after - before,
        0,
        "{} allocations in 1000 forward calls",
        after - before
    );
}
