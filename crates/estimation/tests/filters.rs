//! The filters against independent truth: the linear Kalman filter's closed forms (the
//! EKF and the UKF are exact on linear models), the Riccati recursion's fixed point,
//! consistency (NEES inside its chi-square band over Monte Carlo runs) on a nonlinear
//! model, and every bad input a typed error or a gated, counted reading.

use approx::assert_relative_eq;
use control_core::rng::SplitMix64;
use control_core::{ContinuousDynamics, ContinuousJacobian, DiscreteDynamics, Error as CoreError};
use control_core::{Linearize, MeasurementModel, Rk4, Rk4FirstOrder, wrap_angle};
use nalgebra::{Matrix1, Matrix2, Matrix2x1, SMatrix, Vector1, Vector2};
use proptest::prelude::*;
use state_estimation::{
    Ekf, Error, FilterSettings, Prior, Ukf, UnscentedSettings, UpdateOutcome, chi2_quantile,
};

/// x(k+1) = A x(k) + B u(k): a damped oscillator sampled at 0.1 s (exact matrices).
#[derive(Clone)]
struct Linear {
    a: Matrix2<f64>,
    b: Matrix2x1<f64>,
}
impl DiscreteDynamics<2, 1> for Linear {
    fn sample_time(&self) -> f64 {
        0.1
    }
    fn step(
        &self,
        x: &Vector2<f64>,
        u: &Vector1<f64>,
        _k: usize,
    ) -> Result<Vector2<f64>, CoreError> {
        Ok(self.a * x + self.b * u)
    }
}
impl Linearize<2, 1> for Linear {
    fn linearize(
        &self,
        x: &Vector2<f64>,
        u: &Vector1<f64>,
        k: usize,
    ) -> Result<control_core::Linearization<2, 1>, CoreError> {
        Ok(control_core::Linearization {
            value: self.step(x, u, k)?,
            a: self.a,
            b: self.b,
        })
    }
}

fn linear() -> Linear {
    Linear {
        a: Matrix2::new(1.0, 0.1, -0.05, 0.97),
        b: Matrix2x1::new(0.005, 0.1),
    }
}

/// y = x[0] (+ noise of variance r).
struct FirstState(f64);
impl MeasurementModel<2, 1> for FirstState {
    fn measure(&self, x: &Vector2<f64>) -> Result<Vector1<f64>, CoreError> {
        Ok(Vector1::new(x[0]))
    }
    fn noise(&self) -> Matrix1<f64> {
        Matrix1::new(self.0)
    }
    // Analytic (the default is finite differences; both are exact here).
    fn jacobian(&self, x: &Vector2<f64>) -> Result<(Vector1<f64>, SMatrix<f64, 1, 2>), CoreError> {
        Ok((self.measure(x)?, SMatrix::<f64, 1, 2>::new(1.0, 0.0)))
    }
}

/// The textbook Kalman filter, written independently (short-form covariance update).
fn kalman_step(
    x: &mut Vector2<f64>,
    p: &mut Matrix2<f64>,
    m: &Linear,
    q: &Matrix2<f64>,
    u: f64,
    y: f64,
    r: f64,
) {
    *x = m.a * *x + m.b * u;
    *p = m.a * *p * m.a.transpose() + q;
    let h = SMatrix::<f64, 1, 2>::new(1.0, 0.0);
    let s = (h * *p * h.transpose())[(0, 0)] + r;
    let k = *p * h.transpose() / s;
    *x += k * (y - x[0]);
    *p = (Matrix2::identity() - k * h) * *p;
}

#[test]
fn ekf_and_ukf_are_the_kalman_filter_on_a_linear_model() {
    let m = linear();
    let q = Matrix2::new(1e-4, 0.0, 0.0, 4e-4);
    let r = 0.04;
    let x0 = Vector2::new(1.0, -0.5);
    let p0 = Matrix2::new(0.5, 0.1, 0.1, 0.3);
    let mut ekf = Ekf::from_prior(
        m.clone(),
        Prior::new(x0, p0),
        q,
        FilterSettings {
            gate_probability: None,
        },
    )
    .unwrap();
    let mut ukf = Ukf::from_prior(
        m.clone(),
        Prior::new(x0, p0),
        q,
        FilterSettings {
            gate_probability: None,
        },
    )
    .unwrap();
    let (mut x, mut p) = (x0, p0);
    let mut rng = SplitMix64::new(3);
    for k in 0..300 {
        let u = (0.05 * k as f64).sin();
        let y = 0.3 * rng.normal();
        kalman_step(&mut x, &mut p, &m, &q, u, y, r);
        for f in [0, 1] {
            let (xs, ps) = if f == 0 {
                ekf.predict(&Vector1::new(u)).unwrap();
                ekf.update(&FirstState(r), &Vector1::new(y)).unwrap();
                (*ekf.state(), *ekf.covariance())
            } else {
                ukf.predict(&Vector1::new(u)).unwrap();
                ukf.update(&FirstState(r), &Vector1::new(y)).unwrap();
                (*ukf.state(), *ukf.covariance())
            };
            assert_relative_eq!(xs, x, epsilon = 1e-9, max_relative = 1e-9);
            assert_relative_eq!(ps, p, epsilon = 1e-11, max_relative = 1e-8);
        }
    }
    // After 300 samples the covariance is the Riccati recursion's fixed point: one more
    // prediction and update give it back (the residual of the DARE in filter form).
    let pp = m.a * p * m.a.transpose() + q;
    let h = SMatrix::<f64, 1, 2>::new(1.0, 0.0);
    let s = (h * pp * h.transpose())[(0, 0)] + r;
    let fixed = pp - pp * h.transpose() * h * pp / s;
    assert_relative_eq!(
        fixed,
        *ekf.covariance(),
        epsilon = 1e-12,
        max_relative = 1e-9
    );
    assert_eq!(ekf.stats().accepted, 300);
    assert_eq!(ekf.stats().predictions, 300);
}

/// theta_ddot = -sin(theta) - 0.1 theta_dot + u: a pendulum.
struct Pendulum;
impl ContinuousDynamics<2, 1> for Pendulum {
    fn derivative(
        &self,
        x: &Vector2<f64>,
        u: &Vector1<f64>,
        _t: f64,
    ) -> Result<Vector2<f64>, CoreError> {
        Ok(Vector2::new(x[1], -x[0].sin() - 0.1 * x[1] + u[0]))
    }
}
impl ContinuousJacobian<2, 1> for Pendulum {
    fn jacobian(
        &self,
        x: &Vector2<f64>,
        u: &Vector1<f64>,
        t: f64,
    ) -> Result<control_core::Linearization<2, 1>, CoreError> {
        Ok(control_core::Linearization {
            value: self.derivative(x, u, t)?,
            a: Matrix2::new(0.0, 1.0, -x[0].cos(), -0.1),
            b: Matrix2x1::new(0.0, 1.0),
        })
    }
}

/// The bob's horizontal position sin(theta): a nonlinear reading, 5 cm.
struct BobX;
impl MeasurementModel<2, 1> for BobX {
    fn measure(&self, x: &Vector2<f64>) -> Result<Vector1<f64>, CoreError> {
        Ok(Vector1::new(x[0].sin()))
    }
    fn noise(&self) -> Matrix1<f64> {
        Matrix1::new(0.05 * 0.05)
    }
}

/// The angle itself, wrapped: a heading-like reading.
struct Angle;
impl MeasurementModel<2, 1> for Angle {
    fn measure(&self, x: &Vector2<f64>) -> Result<Vector1<f64>, CoreError> {
        Ok(Vector1::new(wrap_angle(x[0])))
    }
    fn noise(&self) -> Matrix1<f64> {
        Matrix1::new(0.02 * 0.02)
    }
    fn residual(&self, y: &Vector1<f64>, p: &Vector1<f64>) -> Vector1<f64> {
        Vector1::new(wrap_angle(y[0] - p[0]))
    }
}

/// Monte Carlo NEES: `runs` runs of `steps` samples from x0 ~ N(x_hat0, P0), process noise
/// N(0, Q), the bob's position every sample; returns the share of samples whose average
/// NEES over the runs lies in its 95 % band, and the grand mean NEES.
/// The filters compared: the EKF on the exact RK4 sensitivities, the EKF on first-order
/// transitions (`Rk4FirstOrder`), the UKF.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Filter {
    Ekf,
    EkfFirstOrder,
    Ukf,
}

fn nees(filter: Filter, runs: usize, steps: usize) -> (f64, f64) {
    let dt = 0.05;
    let q = Matrix2::new(1e-6, 0.0, 0.0, 1e-4);
    let p0 = Matrix2::new(0.01, 0.0, 0.0, 0.01);
    let xhat0 = Vector2::new(0.8, 0.0);
    let plant = Rk4::new(Pendulum, dt, 4).unwrap();
    let mut sums = vec![0.0; steps];
    let mut rng = SplitMix64::new(2026);
    let lq = q.cholesky().unwrap().l();
    let lp = p0.cholesky().unwrap().l();
    for _ in 0..runs {
        let mut x = xhat0 + lp * Vector2::new(rng.normal(), rng.normal());
        let model = Rk4::new(Pendulum, dt, 4).unwrap();
        let settings = FilterSettings::default();
        let mut ekf = Ekf::from_prior(model, Prior::new(xhat0, p0), q, settings).unwrap();
        let mut first = Ekf::from_prior(
            Rk4FirstOrder::new(Rk4::new(Pendulum, dt, 4).unwrap()),
            Prior::new(xhat0, p0),
            q,
            settings,
        )
        .unwrap();
        let mut ukff = Ukf::from_prior(
            Rk4::new(Pendulum, dt, 4).unwrap(),
            Prior::new(xhat0, p0),
            q,
            settings,
        )
        .unwrap();
        for s in sums.iter_mut() {
            let u = Vector1::zeros();
            x = plant.step(&x, &u, 0).unwrap() + lq * Vector2::new(rng.normal(), rng.normal());
            let y = Vector1::new(x[0].sin() + 0.05 * rng.normal());
            let (xh, p) = match filter {
                Filter::Ukf => {
                    ukff.predict(&u).unwrap();
                    ukff.update(&BobX, &y).unwrap();
                    (*ukff.state(), *ukff.covariance())
                }
                Filter::Ekf => {
                    ekf.predict(&u).unwrap();
                    ekf.update(&BobX, &y).unwrap();
                    (*ekf.state(), *ekf.covariance())
                }
                Filter::EkfFirstOrder => {
                    first.predict(&u).unwrap();
                    first.update(&BobX, &y).unwrap();
                    (*first.state(), *first.covariance())
                }
            };
            let e = x - xh;
            *s += e.dot(&(p.try_inverse().unwrap() * e));
        }
    }
    let n = runs as f64;
    let lo = chi2_quantile(2 * runs, 0.025) / n;
    let hi = chi2_quantile(2 * runs, 0.975) / n;
    let inside = sums
        .iter()
        .filter(|s| (lo..=hi).contains(&(*s / n)))
        .count();
    let mean = sums.iter().sum::<f64>() / (n * steps as f64);
    (inside as f64 / steps as f64, mean)
}

#[test]
fn both_filters_are_consistent_on_a_nonlinear_pendulum() {
    // The first-order EKF too: its transitions are off by (h A)^2 / 2 per 12.5 ms
    // sub-step, about 1e-3 of the pendulum's (|A| about 10 / s).
    for filter in [Filter::Ekf, Filter::EkfFirstOrder, Filter::Ukf] {
        let (inside, mean) = nees(filter, 60, 200);
        // 95 % of consistent samples fall in the band; a few points of nonlinearity bias.
        assert!(
            inside >= 0.85,
            "{filter:?}: {:.1} % of samples in the band",
            100.0 * inside
        );
        assert!(
            (mean - 2.0).abs() < 0.3,
            "{filter:?}: mean NEES {mean} (2 expected)"
        );
    }
}

#[test]
fn angle_residuals_wrap_across_pi() {
    // The estimate sits just below pi, the reading just above -pi: a 0.02 rad innovation,
    // not 2 pi - 0.02.
    let m = linear();
    for f in [0, 1] {
        let x0 = Vector2::new(3.13, 0.0);
        let p0 = Matrix2::identity() * 0.01;
        let y = Vector1::new(-3.13);
        let (out, x) = if f == 0 {
            let mut e = Ekf::from_prior(
                m.clone(),
                Prior::new(x0, p0),
                Matrix2::zeros(),
                FilterSettings::default(),
            )
            .unwrap();
            (e.update(&Angle, &y).unwrap(), *e.state())
        } else {
            let mut e = Ukf::from_prior(
                m.clone(),
                Prior::new(x0, p0),
                Matrix2::zeros(),
                FilterSettings::default(),
            )
            .unwrap();
            (e.update(&Angle, &y).unwrap(), *e.state())
        };
        assert!(out.accepted(), "filter {f}: {out:?}");
        // Moved up towards pi (and beyond), not down by 2 pi.
        assert!(x[0] > 3.13 && x[0] < 3.16, "filter {f}: {}", x[0]);
    }
}

#[test]
fn bad_inputs_are_typed_errors_or_gated_readings() {
    let m = linear();
    let q = Matrix2::identity() * 1e-4;
    let p0 = Matrix2::identity();
    let mut ekf = Ekf::from_prior(
        m.clone(),
        Prior::new(Vector2::zeros(), p0),
        q,
        FilterSettings::default(),
    )
    .unwrap();
    let mut ukf = Ukf::from_prior(
        m.clone(),
        Prior::new(Vector2::zeros(), p0),
        q,
        FilterSettings::default(),
    )
    .unwrap();
    // A 100 m outlier: gated, counted, the estimate unchanged.
    let (xe, pe) = (*ekf.state(), *ekf.covariance());
    let out = ekf.update(&FirstState(0.01), &Vector1::new(100.0)).unwrap();
    assert!(matches!(out, UpdateOutcome::Rejected { nis, threshold } if nis > threshold));
    assert_eq!(
        (*ekf.state(), *ekf.covariance(), ekf.stats().rejected),
        (xe, pe, 1)
    );
    assert!(
        !ukf.update(&FirstState(0.01), &Vector1::new(100.0))
            .unwrap()
            .accepted()
    );
    assert_eq!(ukf.stats().rejected, 1);
    // NaN and infinite readings: errors, the estimate unchanged.
    for bad in [f64::NAN, f64::INFINITY] {
        assert!(matches!(
            ekf.update(&FirstState(0.01), &Vector1::new(bad)),
            Err(Error::NonFiniteMeasurement { index: 0, .. })
        ));
        assert!(matches!(
            ukf.update(&FirstState(0.01), &Vector1::new(bad)),
            Err(Error::NonFiniteMeasurement { .. })
        ));
    }
    assert_eq!(*ekf.state(), xe);
    // Zero and negative noise levels.
    for r in [0.0, -0.01, f64::NAN] {
        assert!(matches!(
            ekf.update(&FirstState(r), &Vector1::new(0.0)),
            Err(Error::NotPositiveDefinite {
                what: "measurement noise R",
                ..
            })
        ));
        assert!(matches!(
            ukf.update(&FirstState(r), &Vector1::new(0.0)),
            Err(Error::NotPositiveDefinite { .. })
        ));
    }
    // Hostile construction: an indefinite or asymmetric P0, a negative Q, a NaN state,
    // gate and unscented settings out of range.
    let s = FilterSettings::default();
    let indefinite = Matrix2::new(1.0, 2.0, 2.0, 1.0);
    assert!(matches!(
        Ekf::from_prior(m.clone(), Prior::new(Vector2::zeros(), indefinite), q, s),
        Err(Error::NotPositiveDefinite {
            what: "initial covariance P0",
            ..
        })
    ));
    assert!(matches!(
        Ekf::from_prior(
            m.clone(),
            Prior::new(Vector2::zeros(), Matrix2::new(1.0, 0.5, 0.0, 1.0)),
            q,
            s
        ),
        Err(Error::NotPositiveDefinite { .. })
    ));
    assert!(matches!(
        Ekf::from_prior(
            m.clone(),
            Prior::new(Vector2::zeros(), p0),
            Matrix2::new(1e-4, 0.0, 0.0, -1e-4),
            s
        ),
        Err(Error::NotPositiveDefinite {
            what: "process noise Q",
            ..
        })
    ));
    assert!(matches!(
        Ekf::from_prior(
            m.clone(),
            Prior::new(Vector2::zeros(), p0),
            indefinite * 1e-3,
            s
        ),
        Err(Error::NotPositiveDefinite {
            what: "process noise Q",
            ..
        })
    ));
    assert!(matches!(
        Ekf::from_prior(m.clone(), Prior::new(Vector2::new(f64::NAN, 0.0), p0), q, s),
        Err(Error::Model(_))
    ));
    for p in [0.0, 1.0, -0.5, f64::NAN] {
        assert!(matches!(
            Ekf::from_prior(
                m.clone(),
                Prior::new(Vector2::zeros(), p0),
                q,
                FilterSettings {
                    gate_probability: Some(p)
                }
            ),
            Err(Error::InvalidSetting {
                field: "gate_probability",
                ..
            })
        ));
    }
    for (alpha, beta, kappa, field) in [
        (0.0, 2.0, 0.0, "alpha"),
        (1.5, 2.0, 0.0, "alpha"),
        (0.5, f64::NAN, 0.0, "beta"),
        (0.5, 2.0, -1.0, "kappa"),
    ] {
        let r = Ukf::from_prior(m.clone(), Prior::new(Vector2::zeros(), p0), q, s)
            .and_then(|f| f.with_unscented(UnscentedSettings { alpha, beta, kappa }));
        assert!(matches!(r, Err(Error::InvalidSetting { field: f, .. }) if f == field));
    }
    // A non-finite input is refused before the model runs.
    assert!(ekf.predict(&Vector1::new(f64::NAN)).is_err());
    assert_eq!(ekf.stats().predictions, 0);
    // A reset to an indefinite covariance is refused.
    assert!(ekf.reset(Vector2::zeros(), indefinite).is_err());
}

/// A model that leaves its domain beyond |x| = 10: a prediction there is an error and
/// the estimate is kept.
struct Bounded;
impl DiscreteDynamics<1, 1> for Bounded {
    fn sample_time(&self) -> f64 {
        1.0
    }
    fn step(
        &self,
        x: &Vector1<f64>,
        u: &Vector1<f64>,
        _k: usize,
    ) -> Result<Vector1<f64>, CoreError> {
        if x[0].abs() > 10.0 {
            return Err(CoreError::OutOfDomain {
                what: "x",
                value: x[0],
                reason: "|x| <= 10",
            });
        }
        Ok(x + u)
    }
}
impl Linearize<1, 1> for Bounded {}

#[test]
fn a_model_error_leaves_the_estimate() {
    let mut ekf = Ekf::from_prior(
        Bounded,
        Prior::new(Vector1::new(11.0), Matrix1::new(1.0)),
        Matrix1::new(0.0),
        FilterSettings::default(),
    )
    .unwrap();
    assert!(matches!(
        ekf.predict(&Vector1::zeros()),
        Err(Error::Model(_))
    ));
    assert_eq!(
        (ekf.state()[0], ekf.covariance()[(0, 0)], ekf.sample()),
        (11.0, 1.0, 0)
    );
    let mut ukf = Ukf::from_prior(
        Bounded,
        Prior::new(Vector1::new(9.8), Matrix1::new(1.0)),
        Matrix1::new(0.0),
        FilterSettings::default(),
    )
    .unwrap();
    // The centre is inside, a sigma point (9.8 + 0.5) outside: refused as a whole.
    assert!(matches!(
        ukf.predict(&Vector1::zeros()),
        Err(Error::Model(_))
    ));
    assert_eq!(
        (ukf.state()[0], ukf.covariance()[(0, 0)], ukf.sample()),
        (9.8, 1.0, 0)
    );
}

proptest! {
    /// One update of a random SPD prior with a random linear reading: the Joseph form is
    /// the short form's covariance, symmetric and positive definite, and the UKF agrees.
    #[test]
    fn one_update_matches_the_closed_form(
        a in 0.1f64..4.0, b in 0.1f64..4.0, c in -0.9f64..0.9,
        h0 in -2.0f64..2.0, h1 in -2.0f64..2.0, r in 1e-3f64..10.0, y in -5.0f64..5.0,
    ) {
        let p = Matrix2::new(a, c * (a * b).sqrt(), c * (a * b).sqrt(), b);
        struct Lin(SMatrix<f64, 1, 2>, f64);
        impl MeasurementModel<2, 1> for Lin {
            fn measure(&self, x: &Vector2<f64>) -> Result<Vector1<f64>, CoreError> { Ok(self.0 * x) }
            fn noise(&self) -> Matrix1<f64> { Matrix1::new(self.1) }
        }
        let h = SMatrix::<f64, 1, 2>::new(h0, h1);
        prop_assume!(h.norm() > 0.05);
        let sensor = Lin(h, r);
        let s = (h * p * h.transpose())[(0, 0)] + r;
        let k = p * h.transpose() / s;
        let p_short = (Matrix2::identity() - k * h) * p;
        let x_exact = k * y;
        let mut ekf = Ekf::from_prior(linear(), Prior::new(Vector2::zeros(), p), Matrix2::zeros(), FilterSettings { gate_probability: None }).unwrap();
        ekf.update(&sensor, &Vector1::new(y)).unwrap();
        let mut ukf = Ukf::from_prior(linear(), Prior::new(Vector2::zeros(), p), Matrix2::zeros(), FilterSettings { gate_probability: None }).unwrap();
        ukf.update(&sensor, &Vector1::new(y)).unwrap();
        for (x, pp) in [(*ekf.state(), *ekf.covariance()), (*ukf.state(), *ukf.covariance())] {
            prop_assert!((x - x_exact).norm() <= 1e-6 * (1.0 + x_exact.norm()));
            prop_assert!((pp - p_short).norm() <= 1e-6 * p.norm());
            prop_assert_eq!(pp[(0, 1)], pp[(1, 0)]);
            prop_assert!(pp.cholesky().is_some());
        }
    }
}

/// y = x[1] (+ noise of variance r).
struct SecondState(f64);
impl MeasurementModel<2, 1> for SecondState {
    fn measure(&self, x: &Vector2<f64>) -> Result<Vector1<f64>, CoreError> {
        Ok(Vector1::new(x[1]))
    }
    fn noise(&self) -> Matrix1<f64> {
        Matrix1::new(self.0)
    }
}

/// Two delayed position fixes (describing samples 5 and 7, arriving at 9 and 8: out of
/// order and overlapping) fused through snapshots give, on a linear model, exactly the
/// estimate of a filter that had them at their own time.
#[test]
fn delayed_fixes_are_fused_at_their_own_time() {
    let m = linear();
    let q = Matrix2::new(1e-4, 0.0, 0.0, 4e-4);
    let (x0, p0) = (Vector2::new(0.5, 0.0), Matrix2::identity() * 0.5);
    let s = FilterSettings {
        gate_probability: None,
    };
    let mut in_order = Ekf::from_prior(m.clone(), Prior::new(x0, p0), q, s).unwrap();
    let mut delayed = Ekf::from_prior(m.clone(), Prior::new(x0, p0), q, s)
        .unwrap()
        .with_delayed_slots(2);
    let mut rng = SplitMix64::new(9);
    let fix = |k: usize| Vector1::new(0.1 * k as f64);
    let (mut snap5, mut snap7) = (None, None);
    for k in 1..=14 {
        let u = Vector1::new((0.3 * k as f64).cos());
        let v = Vector1::new(0.2 + 0.05 * rng.normal());
        for f in [&mut in_order, &mut delayed] {
            f.predict(&u).unwrap();
            f.update(&SecondState(0.01), &v).unwrap();
        }
        if k == 5 || k == 7 {
            in_order.update(&FirstState(0.04), &fix(k)).unwrap();
            let snap = delayed.snapshot().unwrap();
            assert_eq!(snap.sample(), k);
            if k == 5 {
                snap5 = Some(snap)
            } else {
                snap7 = Some(snap)
            }
        }
        if k == 8 {
            assert!(
                delayed
                    .update_delayed(snap7.unwrap(), &FirstState(0.04), &fix(7))
                    .unwrap()
                    .accepted()
            );
        }
        if k == 9 {
            assert!(
                delayed
                    .update_delayed(snap5.unwrap(), &FirstState(0.04), &fix(5))
                    .unwrap()
                    .accepted()
            );
        }
        if k >= 9 {
            assert_relative_eq!(
                *delayed.state(),
                *in_order.state(),
                epsilon = 1e-12,
                max_relative = 1e-10
            );
            assert_relative_eq!(
                *delayed.covariance(),
                *in_order.covariance(),
                epsilon = 1e-12,
                max_relative = 1e-10
            );
        }
    }
    // The same fix fused as if current (the mistake it replaces) gives another estimate.
    let mut naive = Ekf::from_prior(m.clone(), Prior::new(x0, p0), q, s).unwrap();
    let mut rng = SplitMix64::new(9);
    for k in 1..=9 {
        let u = Vector1::new((0.3 * k as f64).cos());
        naive.predict(&u).unwrap();
        naive
            .update(&SecondState(0.01), &Vector1::new(0.2 + 0.05 * rng.normal()))
            .unwrap();
        if k == 8 || k == 9 {
            naive
                .update(&FirstState(0.04), &fix(if k == 8 { 7 } else { 5 }))
                .unwrap();
        }
    }
    let mut again = Ekf::from_prior(m.clone(), Prior::new(x0, p0), q, s).unwrap();
    let mut rng = SplitMix64::new(9);
    for k in 1..=9 {
        let u = Vector1::new((0.3 * k as f64).cos());
        again.predict(&u).unwrap();
        again
            .update(&SecondState(0.01), &Vector1::new(0.2 + 0.05 * rng.normal()))
            .unwrap();
        if k == 5 || k == 7 {
            again.update(&FirstState(0.04), &fix(k)).unwrap();
        }
    }
    assert!((naive.state() - again.state()).norm() > 1e-3);
    // Slots: all taken is an error; a used or dropped snapshot is unknown.
    let mut f = Ekf::from_prior(m, Prior::new(x0, p0), q, s)
        .unwrap()
        .with_delayed_slots(1);
    let a = f.snapshot().unwrap();
    assert!(matches!(f.snapshot(), Err(Error::NoFreeSlot { slots: 1 })));
    f.drop_snapshot(a).unwrap();
    assert!(matches!(
        f.drop_snapshot(a),
        Err(Error::UnknownSnapshot { .. })
    ));
    assert!(matches!(
        f.update_delayed(a, &FirstState(0.04), &fix(0)),
        Err(Error::UnknownSnapshot { .. })
    ));
    let b = f.snapshot().unwrap();
    f.predict(&Vector1::zeros()).unwrap();
    // A 100 m delayed outlier is gated and counted; the slot is freed.
    let gated = Ekf::from_prior(linear(), Prior::new(x0, p0), q, FilterSettings::default())
        .unwrap()
        .with_delayed_slots(1);
    let mut gated = gated;
    let g = gated.snapshot().unwrap();
    assert!(
        !gated
            .update_delayed(g, &FirstState(0.04), &Vector1::new(100.0))
            .unwrap()
            .accepted()
    );
    assert_eq!(gated.stats().rejected, 1);
    assert!(gated.snapshot().is_ok());
    assert!(
        f.update_delayed(b, &FirstState(0.04), &fix(0))
            .unwrap()
            .accepted()
    );
}

/// The paper's ROV plant with a body-force bias in the state (10 + 5 = 15 states): the
/// augmented Jacobians equal central differences of the augmented step, and a filter over
/// it finds a constant force the model does not have from pose and velocity readings.
#[test]
fn an_input_disturbance_is_estimated_on_the_rov() {
    use nalgebra::{SVector, Vector5};
    use rov_model::{OceanCurrent, Rov5Dof, VehiclePlant};
    use state_estimation::InputDisturbance;
    let plant = || {
        Rk4::new(
            VehiclePlant::<_, 5, 10>::new(Rov5Dof::paper(), OceanCurrent::None).unwrap(),
            0.25,
            2,
        )
        .unwrap()
    };
    type Aug = InputDisturbance<Rk4<VehiclePlant<Rov5Dof, 5, 10>>, 10, 5, 15>;
    assert!(matches!(
        InputDisturbance::<_, 10, 5, 14>::new(plant()),
        Err(Error::InvalidSetting { .. })
    ));
    let model = Aug::new(plant()).unwrap();
    let z = Aug::join(
        &SVector::<f64, 10>::from([1.0, 2.0, 3.0, 0.05, 0.4, 0.5, 0.1, -0.05, 0.02, 0.03]),
        &Vector5::new(80.0, -40.0, 20.0, 5.0, -10.0),
    );
    let u = Vector5::new(300.0, 100.0, -50.0, 10.0, 20.0);
    let lin = model.linearize(&z, &u, 0).unwrap();
    let fd = control_core::finite_difference_discrete(&model, &z, &u, 0).unwrap();
    assert_relative_eq!(lin.value, fd.value, max_relative = 1e-14);
    assert_relative_eq!(lin.a, fd.a, epsilon = 1e-6, max_relative = 1e-5);
    assert_relative_eq!(lin.b, fd.b, epsilon = 1e-9, max_relative = 1e-5);

    /// Pose and velocity, all 10 (an idealised navigation suite: 5 cm, 0.5 deg, 1 cm/s).
    struct Full;
    impl MeasurementModel<15, 10> for Full {
        fn measure(&self, z: &SVector<f64, 15>) -> Result<SVector<f64, 10>, CoreError> {
            Ok(SVector::from_fn(|i, _| z[i]))
        }
        fn noise(&self) -> SMatrix<f64, 10, 10> {
            let a = (0.5f64).to_radians().powi(2);
            SMatrix::from_diagonal(&SVector::<f64, 10>::from([
                0.0025, 0.0025, 0.0025, a, a, 1e-4, 1e-4, 1e-4, 1e-4, 1e-4,
            ]))
        }
    }
    let truth = plant();
    let bias = Vector5::new(120.0, -60.0, 40.0, 0.0, 15.0);
    let q = Aug::process_noise(
        &(SMatrix::<f64, 10, 10>::identity() * 1e-8),
        &(SMatrix::<f64, 5, 5>::identity() * 0.04),
    );
    let p0 = Aug::process_noise(
        &(SMatrix::<f64, 10, 10>::identity() * 1e-2),
        &(SMatrix::<f64, 5, 5>::identity() * 1e4),
    );
    let mut ekf = Ekf::from_prior(
        model,
        Prior::new(SVector::zeros(), p0),
        q,
        FilterSettings::default(),
    )
    .unwrap();
    let mut x = SVector::<f64, 10>::zeros();
    let mut rng = SplitMix64::new(5);
    let sd = Full.noise().map_diagonal(f64::sqrt);
    let u = Vector5::new(200.0, 0.0, 0.0, 0.0, 0.0);
    for _ in 0..400 {
        x = truth.step(&x, &(u + bias), 0).unwrap();
        ekf.predict(&u).unwrap();
        let y = x + SVector::<f64, 10>::from_fn(|i, _| sd[i] * rng.normal());
        ekf.update(&Full, &y).unwrap();
    }
    let (_, d) = Aug::split(ekf.state());
    // Every component within 3 of the filter's own standard deviations, which are a few
    // newtons (100 s of readings; the bias may drift by 0.2 N per sample).
    for i in 0..5 {
        let sd = ekf.covariance()[(10 + i, 10 + i)].sqrt();
        assert!(sd < 3.0, "bias {i}: sd {sd} N");
        assert!(
            (d[i] - bias[i]).abs() < 3.0 * sd,
            "bias {i}: {} vs {} (sd {sd})",
            d[i],
            bias[i]
        );
    }
    assert_eq!(ekf.stats().rejected, 0);
}

/// The 13-state filter of issue #25's speed target (the paper's ROV with a 3-component
/// earth-fixed current, RK4 at 10 Hz) on exact RK4 sensitivities and on first-order
/// transitions (`Rk4FirstOrder`), over the same Monte Carlo runs of a truth with the
/// filters' own process and reading noise: both consistent (the runs' average NEES inside
/// its 95 % band at most samples, the grand mean near 13), and the two estimates a
/// fraction of a standard deviation apart.
#[test]
fn exact_and_first_order_transitions_are_consistent_on_the_rov() {
    use control_core::{DiscreteDynamics, Rk4FirstOrder};
    use nalgebra::{SVector, Vector5};
    use rov_model::{CurrentStates, DisturbanceStates, DisturbedVehicle, Rov5Dof};
    type Model = DisturbedVehicle<Rov5Dof, 5, 10, 13>;
    let states = DisturbanceStates {
        current: CurrentStates::Full,
        force: false,
    };
    let continuous = || Model::new(Rov5Dof::paper(), states).unwrap();
    let truth = Rk4::new(continuous(), 0.1, 1).unwrap();
    /// Pose and velocity over the ground (5 cm, 1 deg, 1 cm/s, 0.5 deg/s).
    struct PoseAndVelocity;
    impl MeasurementModel<13, 10> for PoseAndVelocity {
        fn measure(&self, z: &SVector<f64, 13>) -> Result<SVector<f64, 10>, CoreError> {
            Ok(SVector::from_fn(|i, _| z[i]))
        }
        fn noise(&self) -> SMatrix<f64, 10, 10> {
            let (p, a, v, w) = (
                0.05f64.powi(2),
                1f64.to_radians().powi(2),
                1e-4,
                0.5f64.to_radians().powi(2),
            );
            SMatrix::from_diagonal(&SVector::<f64, 10>::from([p, p, p, a, a, v, v, v, w, w]))
        }
    }
    let mut q_diag = SVector::<f64, 13>::zeros();
    for i in 0..5 {
        q_diag[i] = 1e-6; // pose, per sample
        q_diag[5 + i] = 1e-5; // velocity
    }
    for i in 10..13 {
        q_diag[i] = 1e-6; // the current's random walk (1 mm/s per sample)
    }
    let q = SMatrix::<f64, 13, 13>::from_diagonal(&q_diag);
    let lq = SMatrix::<f64, 13, 13>::from_diagonal(&q_diag.map(f64::sqrt));
    let p0_diag = SVector::<f64, 13>::from([
        0.01, 0.01, 0.01, 1e-4, 1e-4, 1e-4, 1e-4, 1e-4, 1e-4, 1e-4, 0.01, 0.01, 0.0025,
    ]);
    let p0 = SMatrix::<f64, 13, 13>::from_diagonal(&p0_diag);
    let lp = SMatrix::<f64, 13, 13>::from_diagonal(&p0_diag.map(f64::sqrt));
    let lr = PoseAndVelocity.noise().map(f64::sqrt);
    let zhat0 = SVector::<f64, 13>::from([
        0.0, 0.0, 5.0, 0.0, 0.3, 0.2, 0.0, 0.0, 0.0, 0.0, 0.15, -0.1, 0.0,
    ]);
    let tau = Vector5::new(300.0, 100.0, -50.0, 10.0, 20.0);
    let (runs, steps) = (30, 150);
    let mut rng = SplitMix64::new(2026);
    let (mut exact_sums, mut first_sums) = (vec![0.0; steps], vec![0.0; steps]);
    let mut gap = 0.0f64; // the largest estimate difference, in standard deviations
    let normal13 = |rng: &mut SplitMix64| SVector::<f64, 13>::from_fn(|_, _| rng.normal());
    for _ in 0..runs {
        let mut z = zhat0 + lp * normal13(&mut rng);
        let settings = FilterSettings::default();
        let prior = Prior::new(zhat0, p0);
        let mut exact =
            Ekf::from_prior(Rk4::new(continuous(), 0.1, 1).unwrap(), prior, q, settings).unwrap();
        let mut first = Ekf::from_prior(
            Rk4FirstOrder::new(Rk4::new(continuous(), 0.1, 1).unwrap()),
            prior,
            q,
            settings,
        )
        .unwrap();
        for (e_sum, f_sum) in exact_sums.iter_mut().zip(first_sums.iter_mut()) {
            z = truth.step(&z, &tau, 0).unwrap() + lq * normal13(&mut rng);
            let y = PoseAndVelocity.measure(&z).unwrap()
                + lr * SVector::<f64, 10>::from_fn(|_, _| rng.normal());
            for (f, sum) in [
                (&mut exact as &mut dyn FilterStep, e_sum),
                (&mut first, f_sum),
            ] {
                f.cycle(&tau, &y);
                let e = z - f.state();
                *sum += e.dot(&(f.covariance().try_inverse().unwrap() * e));
            }
            let d = exact.state() - first.state();
            for i in 0..13 {
                gap = gap.max(d[i].abs() / exact.covariance()[(i, i)].sqrt());
            }
        }
    }
    /// One predict + update of either filter (their model types differ).
    trait FilterStep {
        fn cycle(&mut self, tau: &Vector5<f64>, y: &SVector<f64, 10>);
        fn state(&self) -> SVector<f64, 13>;
        fn covariance(&self) -> SMatrix<f64, 13, 13>;
    }
    impl<M: Linearize<13, 5>> FilterStep for Ekf<M, 13, 5> {
        fn cycle(&mut self, tau: &Vector5<f64>, y: &SVector<f64, 10>) {
            self.predict(tau).unwrap();
            self.update(&PoseAndVelocity, y).unwrap();
        }
        fn state(&self) -> SVector<f64, 13> {
            *Ekf::state(self)
        }
        fn covariance(&self) -> SMatrix<f64, 13, 13> {
            *Ekf::covariance(self)
        }
    }
    let n = runs as f64;
    let (lo, hi) = (
        chi2_quantile(13 * runs, 0.025) / n,
        chi2_quantile(13 * runs, 0.975) / n,
    );
    for (name, sums) in [("exact", &exact_sums), ("first order", &first_sums)] {
        let inside = sums
            .iter()
            .filter(|s| (lo..=hi).contains(&(*s / n)))
            .count();
        let mean = sums.iter().sum::<f64>() / (n * steps as f64);
        eprintln!("{name}: {inside} of {steps} samples in the band, mean NEES {mean:.2}");
        assert!(
            inside as f64 >= 0.85 * steps as f64,
            "{name}: {inside} of {steps} in the band"
        );
        assert!(
            (mean - 13.0).abs() < 1.0,
            "{name}: mean NEES {mean} (13 expected)"
        );
    }
    eprintln!("largest difference of the estimates: {gap:.3} standard deviations");
    // Measured 0.20: the first-order transition's error (about (h A)^2 / 2) shows in the
    // estimates at a fifth of a standard deviation at most, over every state and sample.
    assert!(
        gap < 0.3,
        "the estimates differ by {gap} standard deviations"
    );
}
