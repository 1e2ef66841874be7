//! The measurement-model boundary: what a sensor reports about a state, y = h(x) + v with
//! v ~ N(0, R), when it reports it, and how late. Vehicle crates implement it for their
//! sensors; estimators consume it. Neither names the other.

use crate::Error;
use nalgebra::{SMatrix, SVector};

/// A sensor's measurement model y = h(x) + v, v ~ N(0, R), over a state of size NX with
/// NY measured components.
///
/// Only [`MeasurementModel::measure`] and [`MeasurementModel::noise`] are required. The
/// Jacobian defaults to central finite differences; [`MeasurementModel::residual`] to
/// y - h(x) (override it for angles, so that 359 deg against 1 deg is a 2 deg innovation);
/// the schedule ([`MeasurementModel::period`], [`MeasurementModel::latency`]) to a
/// reading on every sample without delay.
///
/// # Example
/// A depth sensor on a state (x, y, z, u, v, w): y = z, 2 cm standard deviation, 10 Hz.
/// ```
/// use control_core::{Error, MeasurementModel};
/// use nalgebra::{SMatrix, SVector, Vector1};
/// struct Depth;
/// impl MeasurementModel<6, 1> for Depth {
///     fn measure(&self, x: &SVector<f64, 6>) -> Result<Vector1<f64>, Error> {
///         Ok(Vector1::new(x[2]))
///     }
///     fn noise(&self) -> SMatrix<f64, 1, 1> {
///         SMatrix::<f64, 1, 1>::new(0.02 * 0.02)
///     }
///     fn period(&self) -> Option<f64> {
///         Some(0.1)
///     }
/// }
/// let x = SVector::<f64, 6>::from([1.0, 2.0, 30.0, 0.5, 0.0, 0.0]);
/// let (y, h) = Depth.jacobian(&x).unwrap();
/// assert_eq!(y[0], 30.0);
/// assert!((h[(0, 2)] - 1.0).abs() < 1e-9 && h[(0, 0)].abs() < 1e-12);
/// ```
pub trait MeasurementModel<const NX: usize, const NY: usize> {
    /// The predicted measurement h(x).
    ///
    /// # Errors
    /// When x lies outside the model's domain or the result is not finite.
    fn measure(&self, x: &SVector<f64, NX>) -> Result<SVector<f64, NY>, Error>;

    /// The measurement noise covariance R (symmetric positive definite).
    fn noise(&self) -> SMatrix<f64, NY, NY>;

    /// h(x) and its Jacobian dh/dx. The provided method uses central finite differences.
    ///
    /// # Errors
    /// Whatever [`MeasurementModel::measure`] reports at x or its perturbations.
    fn jacobian(
        &self,
        x: &SVector<f64, NX>,
    ) -> Result<(SVector<f64, NY>, SMatrix<f64, NY, NX>), Error> {
        let (value, h, _) = crate::finite_difference::<NX, 0, NY, _>(
            |x, _| self.measure(x),
            x,
            &SVector::<f64, 0>::zeros(),
        )?;
        Ok((value, h))
    }

    /// The innovation of a reading `y` against a prediction `predicted`: y - h(x) by
    /// default. Models of angles wrap it to (-pi, pi].
    fn residual(&self, y: &SVector<f64, NY>, predicted: &SVector<f64, NY>) -> SVector<f64, NY> {
        y - predicted
    }

    /// Time between readings in seconds, or `None` for a reading on every filter sample.
    fn period(&self) -> Option<f64> {
        None
    }

    /// How long after the instant it describes a reading arrives, in seconds (an acoustic
    /// fix: the travel time of the ping and the processing). 0 by default.
    fn latency(&self) -> f64 {
        0.0
    }
}

/// Wraps an angle to (-pi, pi]: the residual of a heading or attitude measurement.
pub fn wrap_angle(a: f64) -> f64 {
    let two_pi = 2.0 * core::f64::consts::PI;
    let r = a - two_pi * libm_floor((a + core::f64::consts::PI) / two_pi);
    if r <= -core::f64::consts::PI {
        r + two_pi
    } else {
        r
    }
}

/// `floor` without std (nalgebra's `ComplexField` brings libm where std is absent).
fn libm_floor(v: f64) -> f64 {
    use nalgebra::ComplexField;
    ComplexField::floor(v)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn angles_wrap_into_the_half_open_interval() {
        let pi = core::f64::consts::PI;
        for (a, w) in [
            (0.0, 0.0),
            (pi, pi),
            (-pi, pi),
            (3.0 * pi, pi),
            (2.0 * pi - 0.1, -0.1),
            (-2.0 * pi + 0.1, 0.1),
            (7.5, 7.5 - 2.0 * pi),
        ] {
            assert!(
                (wrap_angle(a) - w).abs() < 1e-12,
                "{a} -> {}",
                wrap_angle(a)
            );
        }
    }
}
