//! Ocean currents as body-frame velocities (the paper's eq. 42).

use nalgebra::SVector;

/// A body-frame current velocity nu_c(t) acting through the relative velocity
/// nu_r = nu - nu_c (see [`crate::FossenModel`]).
#[derive(Debug, Clone, PartialEq, Default)]
pub enum OceanCurrent<const N: usize> {
    /// Still water.
    #[default]
    None,
    /// A constant body-frame current.
    Constant(SVector<f64, N>),
    /// nu_c,i(t) = amplitude_i sin(omega_i t + phase_i) per degree of freedom.
    Sinusoidal {
        /// Amplitudes, m/s (rad/s for angular components).
        amplitude: SVector<f64, N>,
        /// Angular frequencies, rad/s.
        omega: SVector<f64, N>,
        /// Phases, rad.
        phase: SVector<f64, N>,
    },
}

impl<const N: usize> OceanCurrent<N> {
    /// The current's body-frame velocity at time t.
    pub fn velocity(&self, t: f64) -> SVector<f64, N> {
        match self {
            Self::None => SVector::zeros(),
            Self::Constant(v) => *v,
            Self::Sinusoidal {
                amplitude,
                omega,
                phase,
            } => SVector::from_fn(|i, _| amplitude[i] * (omega[i] * t + phase[i]).sin()),
        }
    }

    /// Checks that every number is finite.
    ///
    /// # Errors
    /// [`control_core::Error::NonFinite`] naming the offending field.
    pub fn validate(&self) -> Result<(), control_core::Error> {
        match self {
            Self::None => Ok(()),
            Self::Constant(v) => control_core::check_finite("constant current", v.as_slice()),
            Self::Sinusoidal {
                amplitude,
                omega,
                phase,
            } => {
                control_core::check_finite("current amplitude", amplitude.as_slice())?;
                control_core::check_finite("current omega", omega.as_slice())?;
                control_core::check_finite("current phase", phase.as_slice())
            }
        }
    }
}

impl OceanCurrent<5> {
    /// Eq. 42: nu_c = [0.1 sin 0.03t, 0.1 sin 0.04t, 0.05 sin 0.02t, 0, 0].
    pub fn paper_eq42() -> Self {
        Self::Sinusoidal {
            amplitude: SVector::<f64, 5>::new(0.1, 0.1, 0.05, 0.0, 0.0),
            omega: SVector::<f64, 5>::new(0.03, 0.04, 0.02, 0.0, 0.0),
            phase: SVector::zeros(),
        }
    }
}
