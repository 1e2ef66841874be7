//! One filter cycle (predict + update) on the paper's 5-DOF ROV: the plant x = [eta; nu]
//! (10 states) discretised by RK4 at 10 Hz (one sub-step; the EKF's transition Jacobian is
//! the exact RK4 derivative through the plant's analytic Jacobian), a 6-component reading
//! (a DVL's body velocity u, v, w and a position fix x, y, z); and the filter of issue
//! #25's target (at most 3 us): the same ROV with a 3-component earth-fixed current in the
//! state (`rov_model::DisturbedVehicle`, 13 states), and the offset-free loop's default
//! (a horizontal current and a body force: 17 states, the whole state read, at the loop's
//! 0.5 s with 2 sub-steps; `bench_offset_free_filter`), and the BlueROV2 Heavy's (6 DOF,
//! 20 states; `bench_offset_free_filter_6dof`). Allocations: 0 after construction
//! (`crates/estimation/tests/alloc_count.rs`, `crates/rov-paper/tests/alloc_free_step.rs`).
//!
//! Run: `cargo bench --bench estimation`

use control_core::{Error, MeasurementModel, Rk4};
use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::{SMatrix, SVector, Vector5};
use rov_model::{OceanCurrent, Rov5Dof, VehiclePlant};
use state_estimation::{Ekf, FilterSettings, Prior, Ukf};
use std::hint::black_box;

/// DVL velocity (u, v, w: 1 cm/s) and position (x, y, z: 0.5 m), stacked.
struct DvlAndFix;
impl MeasurementModel<10, 6> for DvlAndFix {
    fn measure(&self, x: &SVector<f64, 10>) -> Result<SVector<f64, 6>, Error> {
        Ok(SVector::<f64, 6>::from([
            x[5], x[6], x[7], x[0], x[1], x[2],
        ]))
    }
    fn noise(&self) -> SMatrix<f64, 6, 6> {
        SMatrix::from_diagonal(&SVector::<f64, 6>::from([
            1e-4, 1e-4, 1e-4, 0.25, 0.25, 0.25,
        ]))
    }
    fn jacobian(
        &self,
        x: &SVector<f64, 10>,
    ) -> Result<(SVector<f64, 6>, SMatrix<f64, 6, 10>), Error> {
        let mut h = SMatrix::<f64, 6, 10>::zeros();
        for (row, col) in [(0, 5), (1, 6), (2, 7), (3, 0), (4, 1), (5, 2)] {
            h[(row, col)] = 1.0;
        }
        Ok((self.measure(x)?, h))
    }
}

fn bench_filters(c: &mut Criterion) {
    let plant = VehiclePlant::<_, 5, 10>::new(Rov5Dof::paper(), OceanCurrent::None).unwrap();
    let model = Rk4::new(plant, 0.1, 1).unwrap();
    let x0 = SVector::<f64, 10>::from([-1.0, 7.0, 0.0, 0.0, 0.1, 0.3, 0.05, 0.02, 0.0, 0.01]);
    let p0 = SMatrix::<f64, 10, 10>::identity() * 0.01;
    let q = SMatrix::<f64, 10, 10>::identity() * 1e-6;
    let tau = Vector5::new(200.0, 50.0, -30.0, 0.0, 10.0);
    let reading = SVector::<f64, 6>::from([0.3, 0.05, 0.02, -1.0, 7.0, 0.0]);
    let settings = FilterSettings {
        gate_probability: None,
    };
    // The share of the model: one RK4 step of the plant with its exact Jacobian.
    {
        use control_core::Linearize;
        c.bench_function(
            "the EKF's model alone: plant RK4 (0.1 s, 1 sub-step) + exact Jacobian",
            |b| b.iter(|| model.linearize(black_box(&x0), black_box(&tau), 0).unwrap()),
        );
    }
    let mut ekf = Ekf::from_prior(model.clone(), Prior::new(x0, p0), q, settings).unwrap();
    c.bench_function(
        "EKF predict + update, 5-DOF ROV (10 states), 6-component reading",
        |b| {
            b.iter(|| {
                // Reset so that every iteration starts from the same estimate.
                ekf.reset(x0, p0).unwrap();
                ekf.predict(black_box(&tau)).unwrap();
                ekf.update(&DvlAndFix, black_box(&reading)).unwrap()
            })
        },
    );
    let mut ukf = Ukf::from_prior(model, Prior::new(x0, p0), q, settings).unwrap();
    c.bench_function(
        "UKF predict + update, 5-DOF ROV (10 states), 6-component reading",
        |b| {
            b.iter(|| {
                ukf.reset(x0, p0).unwrap();
                ukf.predict(black_box(&tau)).unwrap();
                ukf.update(&DvlAndFix, black_box(&reading)).unwrap()
            })
        },
    );
}

/// The 13-state filter's reading: DVL and position fix on the first 10 components.
struct DvlAndFix13;
impl MeasurementModel<13, 6> for DvlAndFix13 {
    fn measure(&self, z: &SVector<f64, 13>) -> Result<SVector<f64, 6>, Error> {
        Ok(SVector::<f64, 6>::from([
            z[5], z[6], z[7], z[0], z[1], z[2],
        ]))
    }
    fn noise(&self) -> SMatrix<f64, 6, 6> {
        DvlAndFix.noise()
    }
    fn jacobian(
        &self,
        z: &SVector<f64, 13>,
    ) -> Result<(SVector<f64, 6>, SMatrix<f64, 6, 13>), Error> {
        let mut h = SMatrix::<f64, 6, 13>::zeros();
        for (row, col) in [(0, 5), (1, 6), (2, 7), (3, 0), (4, 1), (5, 2)] {
            h[(row, col)] = 1.0;
        }
        Ok((self.measure(z)?, h))
    }
}

fn bench_disturbed(c: &mut Criterion) {
    use rov_model::{CurrentStates, DisturbanceStates, DisturbedVehicle};
    let states = DisturbanceStates {
        current: CurrentStates::Full,
        force: false,
    };
    let model = Rk4::new(
        DisturbedVehicle::<_, 5, 10, 13>::new(Rov5Dof::paper(), states).unwrap(),
        0.1,
        1,
    )
    .unwrap();
    let z0 = SVector::<f64, 13>::from([
        -1.0, 7.0, 0.0, 0.0, 0.1, 0.3, 0.05, 0.02, 0.0, 0.01, 0.1, -0.05, 0.0,
    ]);
    let p0 = SMatrix::<f64, 13, 13>::identity() * 0.01;
    let q = SMatrix::<f64, 13, 13>::identity() * 1e-6;
    let tau = Vector5::new(200.0, 50.0, -30.0, 0.0, 10.0);
    let reading = SVector::<f64, 6>::from([0.3, 0.05, 0.02, -1.0, 7.0, 0.0]);
    let settings = FilterSettings {
        gate_probability: None,
    };
    let step = rov_model::DisturbedVehicleStep::new(model.model().clone(), 0.1, 1).unwrap();
    // The continuous model alone, for its stages' costs below.
    let continuous = model.model().clone();
    let mut ekf_blocks = Ekf::from_prior(step, Prior::new(z0, p0), q, settings).unwrap();
    c.bench_function(
        "EKF predict + update, 13 states, block linearisation (DisturbedVehicleStep)",
        |b| {
            b.iter(|| {
                ekf_blocks.reset(z0, p0).unwrap();
                ekf_blocks.predict(black_box(&tau)).unwrap();
                ekf_blocks
                    .update(&DvlAndFix13, black_box(&reading))
                    .unwrap()
            })
        },
    );
    let mut ekf = Ekf::from_prior(model, Prior::new(z0, p0), q, settings).unwrap();
    c.bench_function(
        "EKF predict + update, 5-DOF ROV + 3-component current (13 states), 6-component reading",
        |b| {
            b.iter(|| {
                ekf.reset(z0, p0).unwrap();
                ekf.predict(black_box(&tau)).unwrap();
                ekf.update(&DvlAndFix13, black_box(&reading)).unwrap()
            })
        },
    );
    // The cycle alone (issue #25's 3 us): the reset above checks P0 (a 13 x 13 Cholesky)
    // on every iteration, a cost a running filter does not pay. Here the filter runs on
    // for 50 samples between resets (one reset's cost spread over 50 cycles, about 2 % of
    // one): the same input and reading every sample (ungated), which over many more
    // samples would turn the unobserved pitch to its singularity.
    ekf.reset(z0, p0).unwrap();
    bench_running_cycle(
        c,
        "EKF cycle of a running filter (reset every 50), 13 states, 6-component reading",
        &mut ekf.clone(),
        (z0, p0),
        &tau,
        &DvlAndFix13,
        &reading,
    );
    // The same filter on first-order transitions (`Rk4FirstOrder`: I + h A from one
    // Jacobian per sample, the state still by RK4), where the exact RK4 sensitivities
    // (four stage Jacobians and three 13 x 13 x 13 products) cost too much.
    let mut first = Ekf::from_prior(
        control_core::Rk4FirstOrder::new(Rk4::new(continuous.clone(), 0.1, 1).unwrap()),
        Prior::new(z0, p0),
        q,
        settings,
    )
    .unwrap();
    bench_running_cycle(
        c,
        "EKF cycle of a running filter (reset every 50), 13 states, 6-component reading, first-order transition",
        &mut first,
        (z0, p0),
        &tau,
        &DvlAndFix13,
        &reading,
    );
    c.bench_function("EKF reset alone (checks P0), 13 states", |b| {
        b.iter(|| ekf.reset(black_box(z0), black_box(p0)).unwrap())
    });
    // The model's share of the cycle: one stage of the RK4 (the continuous model's
    // derivative and its Jacobian, four of each per cycle), in the AVX2 build the RK4's
    // sensitivity loop inlines them into.
    {
        use control_core::{ContinuousDynamics, ContinuousJacobian, with_avx2_fma};
        c.bench_function("13-state model: one stage's derivative (AVX2 build)", |b| {
            b.iter(|| {
                with_avx2_fma(
                    #[inline(always)]
                    || continuous.derivative(black_box(&z0), black_box(&tau), 0.0),
                )
                .unwrap()
            })
        });
        c.bench_function("13-state model: one stage's Jacobian (AVX2 build)", |b| {
            b.iter(|| {
                with_avx2_fma(
                    #[inline(always)]
                    || continuous.jacobian(black_box(&z0), black_box(&tau), 0.0),
                )
                .unwrap()
            })
        });
    }
}

/// The offset-free loop's reading: the whole vehicle state x = [eta; nu] (the first NY of
/// the NZ filter states), with the noise its filter assumes (2 cm, 0.005 rad, 5 mm/s,
/// 2 mrad/s per component; `variances` in that order).
struct WholeVehicleState<const NY: usize> {
    variances: SVector<f64, NY>,
}

impl<const NY: usize> WholeVehicleState<NY> {
    /// For a vehicle of `translations` translations and NY / 2 - `translations` rotations.
    fn new(translations: usize) -> Self {
        let n = NY / 2;
        let (p, a, v, w) = (
            0.02f64.powi(2),
            0.005f64.powi(2),
            0.005f64.powi(2),
            0.002f64.powi(2),
        );
        Self {
            variances: SVector::from_fn(|i, _| match (i < n, i % n < translations) {
                (true, true) => p,
                (true, false) => a,
                (false, true) => v,
                (false, false) => w,
            }),
        }
    }
}

impl<const NZ: usize, const NY: usize> MeasurementModel<NZ, NY> for WholeVehicleState<NY> {
    fn measure(&self, z: &SVector<f64, NZ>) -> Result<SVector<f64, NY>, Error> {
        Ok(z.fixed_rows::<NY>(0).into_owned())
    }
    fn noise(&self) -> SMatrix<f64, NY, NY> {
        SMatrix::from_diagonal(&self.variances)
    }
    fn jacobian(
        &self,
        z: &SVector<f64, NZ>,
    ) -> Result<(SVector<f64, NY>, SMatrix<f64, NY, NZ>), Error> {
        Ok((self.measure(z)?, SMatrix::identity()))
    }
}

/// The filter of the offset-free loop's default (`DisturbanceStates::current_and_force`:
/// a horizontal earth-fixed current and a body force, 17 states) at the loop's 0.5 s with
/// 2 sub-steps, reading the whole vehicle state: what the loop pays per sample.
fn bench_offset_free_filter(c: &mut Criterion) {
    use rov_model::{DisturbanceStates, DisturbedVehicle, DisturbedVehicleStep};
    let model = DisturbedVehicle::<_, 5, 10, 17>::new(
        Rov5Dof::paper(),
        DisturbanceStates::current_and_force(),
    )
    .unwrap();
    let step = DisturbedVehicleStep::new(model, 0.5, 2).unwrap();
    let mut z0 = SVector::<f64, 17>::zeros();
    z0.fixed_rows_mut::<10>(0)
        .copy_from(&SVector::<f64, 10>::from([
            -1.0, 7.0, 0.0, 0.0, 0.1, 0.3, 0.05, 0.02, 0.0, 0.01,
        ]));
    z0[10] = 0.1;
    z0[11] = -0.05;
    let p0 = SMatrix::<f64, 17, 17>::identity() * 0.01;
    let q = SMatrix::<f64, 17, 17>::identity() * 1e-6;
    let tau = Vector5::new(200.0, 50.0, -30.0, 0.0, 10.0);
    let reading = z0.fixed_rows::<10>(0).into_owned();
    let settings = FilterSettings {
        gate_probability: None,
    };
    let mut ekf = Ekf::from_prior(step, Prior::new(z0, p0), q, settings).unwrap();
    bench_running_cycle(
        c,
        "EKF cycle of a running filter (reset every 50), the offset-free loop's 17 states (0.5 s, 2 sub-steps), whole state read",
        &mut ekf,
        (z0, p0),
        &tau,
        &WholeVehicleState::<10>::new(3),
        &reading,
    );
}

/// The second vehicle's filter (the BlueROV2 Heavy, 6 DOF: 12 + 2 + 6 = 20 states, the
/// offset-free loop's default disturbances, 0.5 s with 2 sub-steps) and one stage of its
/// model: where a vehicle's closed-form pose derivatives (`FossenModel::pose_terms`)
/// replace the central differences of the trait's defaults.
fn bench_offset_free_filter_6dof(c: &mut Criterion) {
    use control_core::{ContinuousJacobian, with_avx2_fma};
    use rov_model::{DisturbanceStates, DisturbedVehicle, DisturbedVehicleStep, Rov6Dof};
    let model = DisturbedVehicle::<_, 6, 12, 20>::new(
        Rov6Dof::bluerov2_heavy(),
        DisturbanceStates::current_and_force(),
    )
    .unwrap();
    let mut z0 = SVector::<f64, 20>::zeros();
    z0.fixed_rows_mut::<12>(0)
        .copy_from(&SVector::<f64, 12>::from([
            -1.0, 7.0, 2.0, 0.05, 0.1, 0.3, 0.3, 0.05, 0.02, 0.01, 0.0, 0.01,
        ]));
    z0[12] = 0.1;
    z0[13] = -0.05;
    let tau = nalgebra::Vector6::new(20.0, 5.0, -3.0, 0.0, 1.0, 0.5);
    c.bench_function(
        "20-state model (BlueROV2 Heavy): one stage's Jacobian (AVX2 build)",
        |b| {
            b.iter(|| {
                with_avx2_fma(
                    #[inline(always)]
                    || model.jacobian(black_box(&z0), black_box(&tau), 0.0),
                )
                .unwrap()
            })
        },
    );
    let step = DisturbedVehicleStep::new(model, 0.5, 2).unwrap();
    let p0 = SMatrix::<f64, 20, 20>::identity() * 0.01;
    let q = SMatrix::<f64, 20, 20>::identity() * 1e-6;
    let reading = z0.fixed_rows::<12>(0).into_owned();
    let settings = FilterSettings {
        gate_probability: None,
    };
    let mut ekf = Ekf::from_prior(step, Prior::new(z0, p0), q, settings).unwrap();
    bench_running_cycle(
        c,
        "EKF cycle of a running filter (reset every 50), BlueROV2 Heavy offset-free (20 states, 0.5 s, 2 sub-steps), whole state read",
        &mut ekf,
        (z0, p0),
        &tau,
        &WholeVehicleState::<12>::new(3),
        &reading,
    );
}

/// One predict + update of a filter that runs on, reset to `start` every 50 cycles (one
/// reset's P0 check spread over 50 cycles, about 2 % of one): the same input and reading
/// every sample (ungated).
#[allow(clippy::too_many_arguments)]
fn bench_running_cycle<M, H, const NX: usize, const NU: usize, const NY: usize>(
    c: &mut Criterion,
    name: &str,
    ekf: &mut Ekf<M, NX, NU>,
    start: (SVector<f64, NX>, SMatrix<f64, NX, NX>),
    tau: &SVector<f64, NU>,
    sensor: &H,
    reading: &SVector<f64, NY>,
) where
    M: control_core::Linearize<NX, NU>,
    H: MeasurementModel<NX, NY>,
{
    let mut cycles = 0usize;
    c.bench_function(name, |b| {
        b.iter(|| {
            cycles += 1;
            if cycles.is_multiple_of(50) {
                ekf.reset(start.0, start.1).unwrap();
            }
            ekf.predict(black_box(tau)).unwrap();
            ekf.update(sensor, black_box(reading)).unwrap()
        })
    });
}

// Statistics only (criterion's HTML plots need a system font; see benches/nn.rs).
criterion_group! {
    name = benches;
    config = Criterion::default().without_plots();
    targets = bench_filters, bench_disturbed, bench_offset_free_filter, bench_offset_free_filter_6dof
}
criterion_main!(benches);
