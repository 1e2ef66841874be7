//! Forward pass of the paper's outer-loop network shape, 20 -> 30 x 4 (ReLU) -> 5, f64,
//! with input and output normalisation. Target: <= 1 us per call, 0 allocations (the
//! allocation count is proven by `crates/nn-infer/tests/alloc_count.rs`).
//!
//! Run: `cargo bench --bench nn`

use criterion::{Criterion, criterion_group, criterion_main};
use nn_infer::{Activation, Affine, Mlp};
use std::hint::black_box;

fn bench_nn(c: &mut Criterion) {
    let mut net = Mlp::random(
        &[20, 30, 30, 30, 30, 5],
        Activation::Relu,
        Activation::Identity,
        42,
    )
    .unwrap()
    .with_input_normalization(Affine {
        offset: vec![0.01; 20],
        scale: vec![0.5; 20],
    })
    .unwrap()
    .with_output_normalization(Affine {
        offset: vec![0.0; 5],
        scale: vec![0.1; 5],
    })
    .unwrap();
    let x: Vec<f64> = (0..20).map(|i| ((i as f64) * 0.7).sin()).collect();
    let mut y = [0.0; 5];
    c.bench_function("MLP forward 20-30x4-5 (f64, ReLU, normalised)", |b| {
        b.iter(|| net.forward(black_box(&x), black_box(&mut y)).unwrap())
    });
}

// Criterion's HTML plots need a system font, which the build avoids (rov-paper's plotters
// uses a shipped font): statistics only.
criterion_group! {
    name = benches;
    config = Criterion::default().without_plots();
    targets = bench_nn
}
criterion_main!(benches);
