//! The unscented Kalman filter.

use crate::common::{Estimate, check_reading, check_spd, check_spd_verdict, symmetrize};
use crate::{Error, FilterSettings, FilterStats, Prior, UpdateOutcome};
use control_core::{DiscreteDynamics, MeasurementModel};
use nalgebra::{SMatrix, SVector};

/// The unscented transform's spread (Wan and van der Merwe's scaled sigma points):
/// $`\lambda = \alpha^2 (n + \kappa) - n`$, points $`x \pm \sqrt{n + \lambda}\, L_i`$ with
/// $`L L^\top = P`$. `Default`: alpha 0.5, beta 2 (Gaussian prior), kappa 0.
///
/// ```
/// use state_estimation::UnscentedSettings;
/// // Wider sigma points than the default (alpha 1 instead of 1e-3): for a strongly nonlinear model.
/// let wide = UnscentedSettings { alpha: 1.0, beta: 2.0, kappa: 0.0 };
/// assert!(wide.validate().is_ok());
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UnscentedSettings {
    /// Spread of the points around the mean, in (0, 1]. Default 0.5 (our choice: 1e-3, the
    /// often-quoted value, gives a 13-state model a centre weight of about -1e6 against
    /// +4e4 for the other points, and a covariance that loses its definiteness to
    /// rounding).
    pub alpha: f64,
    /// Prior knowledge of the distribution; 2 is optimal for a Gaussian. Default 2.
    pub beta: f64,
    /// Secondary scaling, >= 0 here (a negative kappa can make the covariance
    /// indefinite). Default 0.
    pub kappa: f64,
}

impl Default for UnscentedSettings {
    fn default() -> Self {
        Self {
            alpha: 0.5,
            beta: 2.0,
            kappa: 0.0,
        }
    }
}

impl UnscentedSettings {
    /// Checks the settings.
    ///
    /// # Errors
    /// [`Error::InvalidSetting`] for alpha outside (0, 1], a non-finite beta, or a kappa
    /// below zero.
    ///
    /// ```
    /// use state_estimation::UnscentedSettings;
    /// assert!(UnscentedSettings::default().validate().is_ok());
    /// assert!(UnscentedSettings { alpha: 0.0, ..Default::default() }.validate().is_err());
    /// ```
    pub fn validate(&self) -> Result<(), Error> {
        if !(self.alpha > 0.0 && self.alpha <= 1.0) {
            return Err(Error::InvalidSetting {
                field: "alpha",
                value: self.alpha,
                reason: "must be in (0, 1]",
            });
        }
        if !self.beta.is_finite() {
            return Err(Error::InvalidSetting {
                field: "beta",
                value: self.beta,
                reason: "must be finite",
            });
        }
        if !(self.kappa >= 0.0 && self.kappa.is_finite()) {
            return Err(Error::InvalidSetting {
                field: "kappa",
                value: self.kappa,
                reason: "must be finite and >= 0",
            });
        }
        Ok(())
    }
}

/// An unscented Kalman filter over a discrete model x(k+1) = F(x(k), u(k), k) + w: no
/// Jacobians, the model evaluated at 2n + 1 sigma points per prediction, the measurement
/// model at the same number per update (twice: once for the mean, once for the
/// covariances, so that nothing of the reading's size is stored). The sigma points are
/// stored in a buffer sized at construction: nothing is allocated afterwards. Gating,
/// statistics and errors as [`crate::Ekf`].
///
/// # Example
/// Range to a beacon at the origin, a nonlinear reading, on a cart moving along x:
/// ```
/// use control_core::{ContinuousDynamics, Error, MeasurementModel, Rk4};
/// use nalgebra::{Matrix1, Matrix4, Vector1, Vector2, Vector4};
/// use state_estimation::{FilterSettings, Prior, Ukf};
/// struct Cart;
/// impl ContinuousDynamics<4, 2> for Cart {
///     fn derivative(&self, x: &Vector4<f64>, u: &Vector2<f64>, _t: f64) -> Result<Vector4<f64>, Error> {
///         Ok(Vector4::new(x[2], x[3], u[0], u[1]))
///     }
/// }
/// struct Range;
/// impl MeasurementModel<4, 1> for Range {
///     fn measure(&self, x: &Vector4<f64>) -> Result<Vector1<f64>, Error> {
///         Ok(Vector1::new((x[0] * x[0] + x[1] * x[1]).sqrt()))
///     }
///     fn noise(&self) -> Matrix1<f64> { Matrix1::new(0.05 * 0.05) }
/// }
/// struct Y;
/// impl MeasurementModel<4, 1> for Y {
///     fn measure(&self, x: &Vector4<f64>) -> Result<Vector1<f64>, Error> { Ok(Vector1::new(x[1])) }
///     fn noise(&self) -> Matrix1<f64> { Matrix1::new(0.05 * 0.05) }
/// }
/// let model = Rk4::new(Cart, 0.5, 1).unwrap();
/// let mut ukf = Ukf::from_prior(model, Prior::new(Vector4::new(10.0, 5.0, 0.0, 0.0), Matrix4::identity()),
///     Matrix4::identity() * 1e-5, FilterSettings::default()).unwrap();
/// for k in 1..=60 {
///     ukf.predict(&Vector2::zeros()).unwrap();
///     let (x, y): (f64, f64) = (10.0 + 0.5 * 0.5 * k as f64, 5.0);
///     ukf.update(&Range, &Vector1::new((x * x + y * y).sqrt())).unwrap();
///     ukf.update(&Y, &Vector1::new(y)).unwrap();
/// }
/// assert!((ukf.state()[2] - 0.5).abs() < 0.05, "{}", ukf.state());
/// ```
#[derive(Debug, Clone)]
#[doc(alias = "Kalman")]
#[doc(alias = "unscented Kalman filter")]
pub struct Ukf<M, const NX: usize, const NU: usize> {
    model: M,
    e: Estimate<NX>,
    /// sqrt(n + lambda).
    spread: f64,
    /// Mean weights: the centre's, then every other point's.
    wm: (f64, f64),
    /// Covariance weights: the centre's, then every other point's.
    wc: (f64, f64),
    /// The 2n + 1 sigma points (after a prediction: propagated).
    points: Vec<SVector<f64, NX>>,
}

impl<M: DiscreteDynamics<NX, NU>, const NX: usize, const NU: usize> Ukf<M, NX, NU> {
    /// A filter starting from `prior` (x0 and its covariance P0), with process noise `q`
    /// (per sample), `settings` and the default sigma-point spread
    /// ([`UnscentedSettings::default`]; [`Ukf::with_unscented`] sets another).
    ///
    /// # Errors
    /// As [`crate::Ekf::from_prior`].
    ///
    /// ```
    /// # use control_core::{ContinuousDynamics, Error, MeasurementModel, Rk4};
    /// # use nalgebra::{Matrix1, Matrix2, Vector1, Vector2};
    /// # use state_estimation::{FilterSettings, Prior, Ukf, UnscentedSettings};
    /// # struct Cart; // x = [position, velocity], u = acceleration
    /// # impl ContinuousDynamics<2, 1> for Cart {
    /// #     fn derivative(&self, x: &Vector2<f64>, u: &Vector1<f64>, _t: f64) -> Result<Vector2<f64>, Error> {
    /// #         Ok(Vector2::new(x[1], u[0]))
    /// #     }
    /// # }
    /// # struct Range; // distance to a beacon 10 m above the track, 0.1 m standard deviation
    /// # impl MeasurementModel<2, 1> for Range {
    /// #     fn measure(&self, x: &Vector2<f64>) -> Result<Vector1<f64>, Error> {
    /// #         Ok(Vector1::new((x[0] * x[0] + 100.0).sqrt()))
    /// #     }
    /// #     fn noise(&self) -> Matrix1<f64> { Matrix1::new(0.01) }
    /// # }
    /// // Position 5 m +- 1 m, at rest +- 1 m/s; process noise 1e-4 per sample.
    /// let prior = Prior::new(Vector2::new(5.0, 0.0), Matrix2::identity());
    /// let ukf = Ukf::from_prior(Rk4::new(Cart, 0.1, 1)?, prior, Matrix2::identity() * 1e-4, FilterSettings::default())?;
    /// assert_eq!(ukf.state()[0], 5.0);
    /// let bad = Prior::new(Vector2::zeros(), Matrix2::new(1.0, 2.0, 2.0, 1.0)); // indefinite P0
    /// assert!(Ukf::from_prior(Rk4::new(Cart, 0.1, 1)?, bad, Matrix2::zeros(), FilterSettings::default()).is_err());
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn from_prior(
        model: M,
        prior: Prior<NX>,
        q: SMatrix<f64, NX, NX>,
        settings: FilterSettings,
    ) -> Result<Self, Error> {
        let e = Estimate::new(prior.state, prior.covariance, q, &settings)?;
        let mut ukf = Self {
            model,
            e,
            spread: 0.0,
            wm: (0.0, 0.0),
            wc: (0.0, 0.0),
            points: vec![SVector::zeros(); 2 * NX + 1],
        };
        ukf.set_unscented(&UnscentedSettings::default())?;
        Ok(ukf)
    }

    /// The same filter with the sigma points spread by `unscented` (alpha, beta, kappa).
    ///
    /// # Errors
    /// Invalid unscented settings.
    ///
    /// ```
    /// # use control_core::{ContinuousDynamics, Error, MeasurementModel, Rk4};
    /// # use nalgebra::{Matrix1, Matrix2, Vector1, Vector2};
    /// # use state_estimation::{FilterSettings, Prior, Ukf, UnscentedSettings};
    /// # struct Cart; // x = [position, velocity], u = acceleration
    /// # impl ContinuousDynamics<2, 1> for Cart {
    /// #     fn derivative(&self, x: &Vector2<f64>, u: &Vector1<f64>, _t: f64) -> Result<Vector2<f64>, Error> {
    /// #         Ok(Vector2::new(x[1], u[0]))
    /// #     }
    /// # }
    /// # struct Range; // distance to a beacon 10 m above the track, 0.1 m standard deviation
    /// # impl MeasurementModel<2, 1> for Range {
    /// #     fn measure(&self, x: &Vector2<f64>) -> Result<Vector1<f64>, Error> {
    /// #         Ok(Vector1::new((x[0] * x[0] + 100.0).sqrt()))
    /// #     }
    /// #     fn noise(&self) -> Matrix1<f64> { Matrix1::new(0.01) }
    /// # }
    /// # let prior = Prior::new(Vector2::new(5.0, 0.0), Matrix2::identity());
    /// # let mut ukf = Ukf::from_prior(Rk4::new(Cart, 0.1, 1)?, prior, Matrix2::identity() * 1e-4, FilterSettings::default())?;
    /// let mut wide = ukf.with_unscented(UnscentedSettings { alpha: 1.0, kappa: 1.0, ..Default::default() })?;
    /// wide.predict(&Vector1::zeros())?;
    /// assert!((wide.state()[0] - 5.0).abs() < 1e-12); // a linear step: the spread does not matter
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn with_unscented(mut self, unscented: UnscentedSettings) -> Result<Self, Error> {
        self.set_unscented(&unscented)?;
        Ok(self)
    }

    fn set_unscented(&mut self, unscented: &UnscentedSettings) -> Result<(), Error> {
        unscented.validate()?;
        let n = NX as f64;
        let lambda = unscented.alpha * unscented.alpha * (n + unscented.kappa) - n;
        let wi = 0.5 / (n + lambda);
        let wm0 = lambda / (n + lambda);
        let wc0 = wm0 + (1.0 - unscented.alpha * unscented.alpha + unscented.beta);
        self.spread = (n + lambda).sqrt();
        self.wm = (wm0, wi);
        self.wc = (wc0, wi);
        Ok(())
    }

    /// A filter at `x0` with covariance `p0` and process noise `q` (six positional
    /// arguments; [`Ukf::from_prior`] and [`Ukf::with_unscented`] name them).
    ///
    /// # Errors
    /// As [`crate::Ekf::from_prior`]; invalid unscented settings.
    #[deprecated(
        since = "0.1.0",
        note = "use `Ukf::from_prior(model, Prior::new(x0, p0), q, settings)?.with_unscented(unscented)`"
    )]
    pub fn new(
        model: M,
        x0: SVector<f64, NX>,
        p0: SMatrix<f64, NX, NX>,
        q: SMatrix<f64, NX, NX>,
        settings: FilterSettings,
        unscented: UnscentedSettings,
    ) -> Result<Self, Error> {
        Self::from_prior(model, Prior::new(x0, p0), q, settings)?.with_unscented(unscented)
    }

    fn weight(w: (f64, f64), i: usize) -> f64 {
        if i == 0 { w.0 } else { w.1 }
    }

    /// Fills `points` with the sigma points of (x, P).
    fn draw(&mut self, what: &'static str) -> Result<(), Error> {
        let l = check_spd(what, &self.e.p)?.l();
        self.points[0] = self.e.x;
        for j in 0..NX {
            let d = l.column(j) * self.spread;
            self.points[1 + j] = self.e.x + d;
            self.points[1 + NX + j] = self.e.x - d;
        }
        Ok(())
    }

    /// The time update over one sample with input `u`.
    ///
    /// # Errors
    /// The model's at any sigma point; a non-finite input; a covariance that is not
    /// positive definite.
    ///
    /// ```
    /// # use control_core::{ContinuousDynamics, Error, MeasurementModel, Rk4};
    /// # use nalgebra::{Matrix1, Matrix2, Vector1, Vector2};
    /// # use state_estimation::{FilterSettings, Prior, Ukf, UnscentedSettings};
    /// # struct Cart; // x = [position, velocity], u = acceleration
    /// # impl ContinuousDynamics<2, 1> for Cart {
    /// #     fn derivative(&self, x: &Vector2<f64>, u: &Vector1<f64>, _t: f64) -> Result<Vector2<f64>, Error> {
    /// #         Ok(Vector2::new(x[1], u[0]))
    /// #     }
    /// # }
    /// # struct Range; // distance to a beacon 10 m above the track, 0.1 m standard deviation
    /// # impl MeasurementModel<2, 1> for Range {
    /// #     fn measure(&self, x: &Vector2<f64>) -> Result<Vector1<f64>, Error> {
    /// #         Ok(Vector1::new((x[0] * x[0] + 100.0).sqrt()))
    /// #     }
    /// #     fn noise(&self) -> Matrix1<f64> { Matrix1::new(0.01) }
    /// # }
    /// # let prior = Prior::new(Vector2::new(5.0, 0.0), Matrix2::identity());
    /// # let mut ukf = Ukf::from_prior(Rk4::new(Cart, 0.1, 1)?, prior, Matrix2::identity() * 1e-4, FilterSettings::default())?;
    /// ukf.predict(&Vector1::new(2.0))?;              // 2 m/s^2 for 0.1 s
    /// assert!((ukf.state() - Vector2::new(5.01, 0.2)).amax() < 1e-12);
    /// assert_eq!(ukf.sample(), 1);
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn predict(&mut self, u: &SVector<f64, NU>) -> Result<(), Error> {
        control_core::check_finite("filter input", u.as_slice())?;
        // x and P change only at the end: a failure leaves them as they were.
        self.draw("covariance before prediction")?;
        let mut mean = SVector::<f64, NX>::zeros();
        for i in 0..self.points.len() {
            let next = self.model.step(&self.points[i], u, self.e.k)?;
            self.points[i] = next;
            mean += next * Self::weight(self.wm, i);
        }
        let mut p = self.e.q;
        for (i, pt) in self.points.iter().enumerate() {
            let d = pt - mean;
            p += d * d.transpose() * Self::weight(self.wc, i);
        }
        symmetrize(&mut p);
        check_spd("predicted covariance", &p)?;
        control_core::check_finite("predicted state", mean.as_slice())?;
        self.e.advance(mean, p);
        Ok(())
    }

    /// The measurement update with reading `y` of `sensor`.
    ///
    /// # Errors
    /// As [`crate::Ekf::update`].
    ///
    /// ```
    /// # use control_core::{ContinuousDynamics, Error, MeasurementModel, Rk4};
    /// # use nalgebra::{Matrix1, Matrix2, Vector1, Vector2};
    /// # use state_estimation::{FilterSettings, Prior, Ukf, UnscentedSettings};
    /// # struct Cart; // x = [position, velocity], u = acceleration
    /// # impl ContinuousDynamics<2, 1> for Cart {
    /// #     fn derivative(&self, x: &Vector2<f64>, u: &Vector1<f64>, _t: f64) -> Result<Vector2<f64>, Error> {
    /// #         Ok(Vector2::new(x[1], u[0]))
    /// #     }
    /// # }
    /// # struct Range; // distance to a beacon 10 m above the track, 0.1 m standard deviation
    /// # impl MeasurementModel<2, 1> for Range {
    /// #     fn measure(&self, x: &Vector2<f64>) -> Result<Vector1<f64>, Error> {
    /// #         Ok(Vector1::new((x[0] * x[0] + 100.0).sqrt()))
    /// #     }
    /// #     fn noise(&self) -> Matrix1<f64> { Matrix1::new(0.01) }
    /// # }
    /// # let prior = Prior::new(Vector2::new(5.0, 0.0), Matrix2::identity());
    /// # let mut ukf = Ukf::from_prior(Rk4::new(Cart, 0.1, 1)?, prior, Matrix2::identity() * 1e-4, FilterSettings::default())?;
    /// // The true position is 6 m: the range to the beacon is sqrt(136).
    /// for _ in 0..20 {
    ///     ukf.update(&Range, &Vector1::new(136f64.sqrt()))?;
    /// }
    /// assert!((ukf.state()[0] - 6.0).abs() < 0.05);
    /// assert_eq!(ukf.stats().accepted, 20);
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn update<H, const NY: usize>(
        &mut self,
        sensor: &H,
        y: &SVector<f64, NY>,
    ) -> Result<UpdateOutcome, Error>
    where
        H: MeasurementModel<NX, NY> + ?Sized,
    {
        check_reading(y)?;
        let r_noise = sensor.noise();
        check_spd_verdict("measurement noise R", &r_noise)?;
        self.draw("covariance before update")?;
        // The predicted reading's mean, through residuals against the centre's reading (an
        // angle's mean is not the mean of its wrapped values).
        let y0 = sensor.measure(&self.points[0])?;
        let mut offset = SVector::<f64, NY>::zeros();
        for i in 1..self.points.len() {
            let yi = sensor.measure(&self.points[i])?;
            offset += sensor.residual(&yi, &y0) * Self::weight(self.wm, i);
        }
        let y_mean = y0 + offset;
        let mut s = r_noise;
        let mut c = SMatrix::<f64, NX, NY>::zeros();
        for i in 0..self.points.len() {
            let yi = sensor.measure(&self.points[i])?;
            let dy = sensor.residual(&yi, &y_mean);
            let dx = self.points[i] - self.e.x;
            let w = Self::weight(self.wc, i);
            s += dy * dy.transpose() * w;
            c += dx * dy.transpose() * w;
        }
        symmetrize(&mut s);
        let chol = check_spd("innovation covariance S", &s)?;
        let r = sensor.residual(y, &y_mean);
        let nis = r.dot(&chol.solve(&r));
        if let Some(rejected) = self.e.gate(nis, NY) {
            return Ok(rejected);
        }
        let k = chol.solve(&c.transpose()).transpose();
        self.e
            .accept(self.e.x + k * r, self.e.p - k * s * k.transpose(), nis)
    }

    /// The state estimate.
    ///
    /// ```
    /// # use control_core::{ContinuousDynamics, Error, MeasurementModel, Rk4};
    /// # use nalgebra::{Matrix1, Matrix2, Vector1, Vector2};
    /// # use state_estimation::{FilterSettings, Prior, Ukf, UnscentedSettings};
    /// # struct Cart; // x = [position, velocity], u = acceleration
    /// # impl ContinuousDynamics<2, 1> for Cart {
    /// #     fn derivative(&self, x: &Vector2<f64>, u: &Vector1<f64>, _t: f64) -> Result<Vector2<f64>, Error> {
    /// #         Ok(Vector2::new(x[1], u[0]))
    /// #     }
    /// # }
    /// # struct Range; // distance to a beacon 10 m above the track, 0.1 m standard deviation
    /// # impl MeasurementModel<2, 1> for Range {
    /// #     fn measure(&self, x: &Vector2<f64>) -> Result<Vector1<f64>, Error> {
    /// #         Ok(Vector1::new((x[0] * x[0] + 100.0).sqrt()))
    /// #     }
    /// #     fn noise(&self) -> Matrix1<f64> { Matrix1::new(0.01) }
    /// # }
    /// # let prior = Prior::new(Vector2::new(5.0, 0.0), Matrix2::identity());
    /// # let mut ukf = Ukf::from_prior(Rk4::new(Cart, 0.1, 1)?, prior, Matrix2::identity() * 1e-4, FilterSettings::default())?;
    /// assert_eq!(ukf.state(), &Vector2::new(5.0, 0.0)); // the prior's mean
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn state(&self) -> &SVector<f64, NX> {
        &self.e.x
    }

    /// Its covariance.
    ///
    /// ```
    /// # use control_core::{ContinuousDynamics, Error, MeasurementModel, Rk4};
    /// # use nalgebra::{Matrix1, Matrix2, Vector1, Vector2};
    /// # use state_estimation::{FilterSettings, Prior, Ukf, UnscentedSettings};
    /// # struct Cart; // x = [position, velocity], u = acceleration
    /// # impl ContinuousDynamics<2, 1> for Cart {
    /// #     fn derivative(&self, x: &Vector2<f64>, u: &Vector1<f64>, _t: f64) -> Result<Vector2<f64>, Error> {
    /// #         Ok(Vector2::new(x[1], u[0]))
    /// #     }
    /// # }
    /// # struct Range; // distance to a beacon 10 m above the track, 0.1 m standard deviation
    /// # impl MeasurementModel<2, 1> for Range {
    /// #     fn measure(&self, x: &Vector2<f64>) -> Result<Vector1<f64>, Error> {
    /// #         Ok(Vector1::new((x[0] * x[0] + 100.0).sqrt()))
    /// #     }
    /// #     fn noise(&self) -> Matrix1<f64> { Matrix1::new(0.01) }
    /// # }
    /// # let prior = Prior::new(Vector2::new(5.0, 0.0), Matrix2::identity());
    /// # let mut ukf = Ukf::from_prior(Rk4::new(Cart, 0.1, 1)?, prior, Matrix2::identity() * 1e-4, FilterSettings::default())?;
    /// ukf.update(&Range, &Vector1::new(125f64.sqrt()))?;
    /// assert!(ukf.covariance()[(0, 0)] < 1.0);           // the range informs the position
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn covariance(&self) -> &SMatrix<f64, NX, NX> {
        &self.e.p
    }

    /// Predictions, fused and rejected readings, the last NIS.
    ///
    /// ```
    /// # use control_core::{ContinuousDynamics, Error, MeasurementModel, Rk4};
    /// # use nalgebra::{Matrix1, Matrix2, Vector1, Vector2};
    /// # use state_estimation::{FilterSettings, Prior, Ukf, UnscentedSettings};
    /// # struct Cart; // x = [position, velocity], u = acceleration
    /// # impl ContinuousDynamics<2, 1> for Cart {
    /// #     fn derivative(&self, x: &Vector2<f64>, u: &Vector1<f64>, _t: f64) -> Result<Vector2<f64>, Error> {
    /// #         Ok(Vector2::new(x[1], u[0]))
    /// #     }
    /// # }
    /// # struct Range; // distance to a beacon 10 m above the track, 0.1 m standard deviation
    /// # impl MeasurementModel<2, 1> for Range {
    /// #     fn measure(&self, x: &Vector2<f64>) -> Result<Vector1<f64>, Error> {
    /// #         Ok(Vector1::new((x[0] * x[0] + 100.0).sqrt()))
    /// #     }
    /// #     fn noise(&self) -> Matrix1<f64> { Matrix1::new(0.01) }
    /// # }
    /// # let prior = Prior::new(Vector2::new(5.0, 0.0), Matrix2::identity());
    /// # let mut ukf = Ukf::from_prior(Rk4::new(Cart, 0.1, 1)?, prior, Matrix2::identity() * 1e-4, FilterSettings::default())?;
    /// ukf.predict(&Vector1::zeros())?;
    /// assert!(!ukf.update(&Range, &Vector1::new(1000.0))?.accepted()); // gated
    /// assert_eq!((ukf.stats().predictions, ukf.stats().rejected), (1, 1));
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn stats(&self) -> &FilterStats {
        &self.e.stats
    }

    /// Samples predicted so far.
    ///
    /// ```
    /// # use control_core::{ContinuousDynamics, Error, MeasurementModel, Rk4};
    /// # use nalgebra::{Matrix1, Matrix2, Vector1, Vector2};
    /// # use state_estimation::{FilterSettings, Prior, Ukf, UnscentedSettings};
    /// # struct Cart; // x = [position, velocity], u = acceleration
    /// # impl ContinuousDynamics<2, 1> for Cart {
    /// #     fn derivative(&self, x: &Vector2<f64>, u: &Vector1<f64>, _t: f64) -> Result<Vector2<f64>, Error> {
    /// #         Ok(Vector2::new(x[1], u[0]))
    /// #     }
    /// # }
    /// # struct Range; // distance to a beacon 10 m above the track, 0.1 m standard deviation
    /// # impl MeasurementModel<2, 1> for Range {
    /// #     fn measure(&self, x: &Vector2<f64>) -> Result<Vector1<f64>, Error> {
    /// #         Ok(Vector1::new((x[0] * x[0] + 100.0).sqrt()))
    /// #     }
    /// #     fn noise(&self) -> Matrix1<f64> { Matrix1::new(0.01) }
    /// # }
    /// # let prior = Prior::new(Vector2::new(5.0, 0.0), Matrix2::identity());
    /// # let mut ukf = Ukf::from_prior(Rk4::new(Cart, 0.1, 1)?, prior, Matrix2::identity() * 1e-4, FilterSettings::default())?;
    /// ukf.predict(&Vector1::zeros())?;
    /// ukf.predict(&Vector1::zeros())?;
    /// assert_eq!(ukf.sample(), 2);
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn sample(&self) -> usize {
        self.e.k
    }

    /// The model.
    pub fn model(&self) -> &M {
        &self.model
    }

    /// Replaces the estimate (a reset from an external fix).
    ///
    /// # Errors
    /// A non-finite state; a covariance that is not symmetric positive definite.
    ///
    /// ```
    /// # use control_core::{ContinuousDynamics, Error, MeasurementModel, Rk4};
    /// # use nalgebra::{Matrix1, Matrix2, Vector1, Vector2};
    /// # use state_estimation::{FilterSettings, Prior, Ukf, UnscentedSettings};
    /// # struct Cart; // x = [position, velocity], u = acceleration
    /// # impl ContinuousDynamics<2, 1> for Cart {
    /// #     fn derivative(&self, x: &Vector2<f64>, u: &Vector1<f64>, _t: f64) -> Result<Vector2<f64>, Error> {
    /// #         Ok(Vector2::new(x[1], u[0]))
    /// #     }
    /// # }
    /// # struct Range; // distance to a beacon 10 m above the track, 0.1 m standard deviation
    /// # impl MeasurementModel<2, 1> for Range {
    /// #     fn measure(&self, x: &Vector2<f64>) -> Result<Vector1<f64>, Error> {
    /// #         Ok(Vector1::new((x[0] * x[0] + 100.0).sqrt()))
    /// #     }
    /// #     fn noise(&self) -> Matrix1<f64> { Matrix1::new(0.01) }
    /// # }
    /// # let prior = Prior::new(Vector2::new(5.0, 0.0), Matrix2::identity());
    /// # let mut ukf = Ukf::from_prior(Rk4::new(Cart, 0.1, 1)?, prior, Matrix2::identity() * 1e-4, FilterSettings::default())?;
    /// ukf.reset(Vector2::new(-3.0, 0.5), Matrix2::identity() * 0.01)?;
    /// assert_eq!(*ukf.state(), Vector2::new(-3.0, 0.5));
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn reset(&mut self, x: SVector<f64, NX>, p: SMatrix<f64, NX, NX>) -> Result<(), Error> {
        self.e.reset(x, p)
    }
}
