//! Angle wrapping and pose errors.

use control_core::DofSet;
use core::f64::consts::PI;
use nalgebra::SVector;

/// Wraps an angle to (-pi, pi].
///
/// ```
/// use rov_model::wrap_angle;
/// use std::f64::consts::PI;
/// assert!((wrap_angle(3.0 * PI / 2.0) + PI / 2.0).abs() < 1e-12);
/// assert_eq!(wrap_angle(-PI), PI);
/// assert_eq!(wrap_angle(PI), PI);
/// ```
pub fn wrap_angle(a: f64) -> f64 {
    if !a.is_finite() {
        return f64::NAN;
    }
    // Angles already in range are returned bit-for-bit (no round-off from a modulo).
    if a > -PI && a <= PI {
        return a;
    }
    let tau = 2.0 * PI;
    let mut w = a - tau * (a / tau).round(); // now in [-pi, pi] up to round-off
    if w <= -PI {
        w += tau;
    } else if w > PI {
        w -= tau;
    }
    w
}

/// Pose error e = eta - eta_d with every Euler-angle component (the rotations of `dofs`)
/// wrapped to (-pi, pi].
///
/// The paper's outer loop feeds this error to its DNN (Sec. 3.1.1); yaw is unwrapped in the
/// state, so a plain difference would jump by 2 pi.
///
/// ```
/// use control_core::DofSet;
/// use rov_model::pose_error;
/// use nalgebra::Vector3;
/// use std::f64::consts::PI;
/// // A surface vessel [x, y, psi]: the heading is the third component and is wrapped.
/// let e = pose_error(&DofSet::SURFACE, &Vector3::new(1.0, 0.0, 2.0 * PI + 0.1), &Vector3::new(0.0, 0.0, 0.0));
/// assert!((e[0] - 1.0).abs() < 1e-12 && (e[2] - 0.1).abs() < 1e-12);
/// ```
pub fn pose_error<const N: usize>(
    dofs: &DofSet<N>,
    eta: &SVector<f64, N>,
    eta_d: &SVector<f64, N>,
) -> SVector<f64, N> {
    let mut e = eta - eta_d;
    for i in dofs.angular() {
        e[i] = wrap_angle(e[i]);
    }
    e
}

/// The multiple of 2 pi that brings an unwrapped reference angle `psi_ref` next to the
/// vehicle's unwrapped angle `psi`: `psi_ref + yaw_shift(psi, psi_ref)` is within pi of
/// `psi`. Controllers that compare poses by plain differences (an LMPC's quadratic cost)
/// shift their reference by it, so a vehicle that has turned a full circle more or less
/// than the reference is not driven back around.
///
/// ```
/// use rov_model::yaw_shift;
/// use std::f64::consts::PI;
/// assert_eq!(yaw_shift(0.1, 0.0), 0.0);
/// assert!((yaw_shift(2.0 * PI + 0.1, 0.0) - 2.0 * PI).abs() < 1e-12);
/// assert!((yaw_shift(-4.0 * PI, 0.2) + 4.0 * PI).abs() < 1e-12);
/// ```
pub fn yaw_shift(psi: f64, psi_ref: f64) -> f64 {
    2.0 * PI * ((psi - psi_ref) / (2.0 * PI)).round()
}
