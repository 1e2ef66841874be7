//! Vehicle-model costs: one plant derivative, one RK4 sample (10 sub-steps), its exact
//! Jacobian (the linearisation an NMPC needs per stage), and the inner error dynamics.
//!
//! Run: `cargo bench --bench model`

use control_core::{ContinuousDynamics, ContinuousJacobian, DiscreteDynamics, Linearize, Rk4};
use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::{SVector, Vector5};
use rov_model::{OceanCurrent, Rov5Dof, VehiclePlant, VelocityErrorDynamics};
use std::hint::black_box;

fn bench_model(c: &mut Criterion) {
    let plant =
        VehiclePlant::<_, 5, 10>::new(Rov5Dof::paper(), OceanCurrent::paper_eq42()).unwrap();
    let x = VehiclePlant::<Rov5Dof, 5, 10>::join(
        &Vector5::new(1.0, 6.0, -0.5, 0.02, -0.3),
        &Vector5::new(0.12, 0.01, -0.04, 0.001, -0.02),
    );
    let tau = Vector5::new(500.0, 30.0, -200.0, 10.0, -100.0);
    c.bench_function("plant derivative (5-DOF, current)", |b| {
        b.iter(|| {
            plant
                .derivative(black_box(&x), black_box(&tau), black_box(12.0))
                .unwrap()
        })
    });
    let sim = Rk4::new(plant, 0.5, 10).unwrap();
    c.bench_function("plant RK4 sample (0.5 s, 10 sub-steps)", |b| {
        b.iter(|| {
            sim.step(black_box(&x), black_box(&tau), black_box(24))
                .unwrap()
        })
    });
    c.bench_function("plant RK4 sample + exact Jacobian", |b| {
        b.iter(|| {
            sim.linearize(black_box(&x), black_box(&tau), black_box(24))
                .unwrap()
        })
    });
    let rov = Rov5Dof::paper();
    let err = VelocityErrorDynamics::new(
        &rov,
        Vector5::new(0.12, 0.0, -0.04, 0.0, -0.02),
        SVector::zeros(),
    )
    .unwrap();
    let inner = Rk4::new(err, 0.5, 1).unwrap();
    let e = Vector5::new(0.01, -0.005, 0.002, 0.0, 0.001);
    let dtau = Vector5::new(50.0, 0.0, -20.0, 0.0, 5.0);
    c.bench_function(
        "error dynamics RK4 step + Jacobian (inner NMPC stage)",
        |b| b.iter(|| inner.linearize(black_box(&e), black_box(&dtau), 0).unwrap()),
    );
    c.bench_function("error dynamics RK4 step (no derivatives)", |b| {
        b.iter(|| inner.step(black_box(&e), black_box(&dtau), 0).unwrap())
    });
    let lambda = Vector5::new(1.0, -2.0, 0.5, 0.1, 3.0);
    c.bench_function(
        "error dynamics RK4 step + adjoint (VJP, reverse sweep)",
        |b| {
            b.iter(|| {
                inner
                    .step_adjoint(black_box(&e), black_box(&dtau), 0, black_box(&lambda))
                    .unwrap()
            })
        },
    );
    c.bench_function(
        "error dynamics continuous Jacobian (one stage point)",
        |b| {
            b.iter(|| {
                inner
                    .model()
                    .jacobian(black_box(&e), black_box(&dtau), 0.0)
                    .unwrap()
            })
        },
    );
    // The dense-arithmetic rate this code reaches: the flop floor of docs/performance.md is
    // stated against it (a 5x5 product is 125 multiplications and 100 additions).
    let ma = nalgebra::Matrix5::<f64>::from_fn(|i, j| 1.0 + (i * 5 + j) as f64 * 0.01);
    let mb = nalgebra::Matrix5::<f64>::from_fn(|i, j| 0.5 - (i + 2 * j) as f64 * 0.01);
    c.bench_function("5x5 matrix product (225 flops, nalgebra)", |b| {
        b.iter(|| black_box(&ma) * black_box(&mb))
    });
    // The rate the AVX2 builds reach on this kind of code (the flop floor of
    // docs/performance.md is stated against it): eight independent 5x5 products with the
    // project's small-product kernel, compiled for AVX2 + FMA (run only where the CPU has
    // them) and for the baseline target.
    let eight: [nalgebra::Matrix5<f64>; 8] = core::array::from_fn(|k| {
        nalgebra::Matrix5::from_fn(|i, j| 0.1 + (i * 5 + j + k) as f64 * 0.01)
    });
    let mut out = [nalgebra::Matrix5::<f64>::zeros(); 8];
    #[cfg(target_arch = "x86_64")]
    if control_core::avx2_fma() {
        c.bench_function("8 independent 5x5 products (kernel, AVX2 build)", |b| {
            b.iter(|| {
                #[allow(unsafe_code)]
                // SAFETY: `avx2_fma` reported AVX2 and FMA.
                unsafe {
                    eight_products_avx2(black_box(&eight), &mut out)
                }
            })
        });
    }
    c.bench_function("8 independent 5x5 products (kernel, baseline build)", |b| {
        b.iter(|| eight_products(black_box(&eight), &mut out))
    });
    // The latency of a chain (each product needs the previous one), as in a Riccati
    // stage: c <- m_i c for seven matrices.
    #[cfg(target_arch = "x86_64")]
    if control_core::avx2_fma() {
        c.bench_function("7 dependent 5x5 products (kernel, AVX2 build)", |b| {
            b.iter(|| {
                #[allow(unsafe_code)]
                // SAFETY: `avx2_fma` reported AVX2 and FMA.
                unsafe {
                    chained_products_avx2(black_box(&eight))
                }
            })
        });
    }
    c.bench_function("error dynamics derivative (one stage point)", |b| {
        b.iter(|| {
            inner
                .model()
                .derivative(black_box(&e), black_box(&dtau), 0.0)
                .unwrap()
        })
    });
}

/// out_i = m_i m_{i+1}: independent products (throughput, not latency).
#[inline(always)]
fn eight_products(m: &[nalgebra::Matrix5<f64>; 8], out: &mut [nalgebra::Matrix5<f64>; 8]) {
    for i in 0..8 {
        out[i] = control_core::kernels::mul(&m[i], &m[(i + 1) % 8]);
    }
}

/// m_7 (... (m_1 m_0)): each product waits for the previous one.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn chained_products_avx2(m: &[nalgebra::Matrix5<f64>; 8]) -> nalgebra::Matrix5<f64> {
    let mut c = m[0];
    for mi in &m[1..] {
        c = control_core::kernels::mul(mi, &c);
    }
    c
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn eight_products_avx2(m: &[nalgebra::Matrix5<f64>; 8], out: &mut [nalgebra::Matrix5<f64>; 8]) {
    eight_products(m, out)
}

// Criterion's HTML plots need a system font, which the build avoids (rov-paper's plotters
// uses a shipped font): statistics only.
criterion_group! {
    name = benches;
    config = Criterion::default().without_plots();
    targets = bench_model
}
criterion_main!(benches);
