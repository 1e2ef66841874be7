//! Allocation costs on the paper's six-thruster layout: pseudo-inverse (clip and
//! direction-preserving), and the clarabel QP allocator on a saturating request.
//!
//! Run: `cargo bench --bench alloc`

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::Vector5;
use rov_alloc::{
    PseudoInverse, QpAllocator, QpAllocatorSettings, Saturation, ThrustAllocator, ThrusterLayout,
};
use std::hint::black_box;

fn bench_alloc(c: &mut Criterion) {
    let layout = ThrusterLayout::paper();
    let inside = Vector5::new(2000.0, -500.0, 300.0, 100.0, 400.0);
    let outside = Vector5::new(14_000.0, 2000.0, 0.0, 500.0, 6000.0);
    let mut clip = PseudoInverse::new(layout.clone(), Saturation::Clip);
    c.bench_function("pseudo-inverse allocation (clip)", |b| {
        b.iter(|| clip.allocate(black_box(&inside)).unwrap())
    });
    let mut scale = PseudoInverse::new(layout.clone(), Saturation::ScaleDirection);
    c.bench_function("pseudo-inverse allocation (scale, saturating)", |b| {
        b.iter(|| scale.allocate(black_box(&outside)).unwrap())
    });
    let mut qp = QpAllocator::new(layout.clone(), QpAllocatorSettings::default()).unwrap();
    c.bench_function("QP allocation (clarabel, saturating)", |b| {
        b.iter(|| qp.allocate(black_box(&outside)).unwrap())
    });
    let polytope = layout.feasible_tau_polytope().unwrap();
    c.bench_function("feasible-wrench polytope membership (12 faces)", |b| {
        b.iter(|| polytope.contains(black_box(&inside), 0.0))
    });
}

// Criterion's HTML plots need a system font, which the build avoids (rov-paper's plotters
// uses a shipped font): statistics only.
criterion_group! {
    name = benches;
    config = Criterion::default().without_plots();
    targets = bench_alloc
}
criterion_main!(benches);
