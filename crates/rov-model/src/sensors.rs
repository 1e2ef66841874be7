//! The sensors of an ROV as measurement models (`control_core::MeasurementModel`) over any
//! state that starts with x = [eta; nu]: a filter's state with disturbance states appended
//! ([`crate::DisturbedVehicle`]) reads the same way.
//!
//! Noise levels: the defaults of each sensor's `NOISE` constant, with the data sheet they
//! come from (docs/own-vehicle.md, "Sensors", lists them and how to choose your own).

use control_core::{DofSet, Error, MeasurementModel};
use nalgebra::{SMatrix, SVector};

/// The state's first 2N components must exist.
fn check_state<const NS: usize>(n: usize) -> Result<(), Error> {
    if NS < 2 * n {
        return Err(Error::DimensionMismatch {
            what: "sensor's state (must start with [eta; nu])",
            expected: 2 * n,
            got: NS,
        });
    }
    Ok(())
}

/// A selection reading y_i = z[index_i] with diagonal noise: its exact Jacobian.
fn selection<const NS: usize, const NY: usize>(
    z: &SVector<f64, NS>,
    index: &[usize; NY],
) -> (SVector<f64, NY>, SMatrix<f64, NY, NS>) {
    let y = SVector::from_fn(|i, _| z[index[i]]);
    let mut h = SMatrix::zeros();
    for (row, &col) in index.iter().enumerate() {
        h[(row, col)] = 1.0;
    }
    (y, h)
}

fn check_std(what: &'static str, std: f64) -> Result<(), Error> {
    if std.is_finite() && std > 0.0 {
        Ok(())
    } else {
        Err(Error::InvalidParameter {
            what,
            value: std,
            reason: "a sensor's standard deviation must be positive and finite",
        })
    }
}

/// A Doppler velocity log: the body velocity over the ground on the vehicle's
/// translations (u, v, w; NY of them), each with standard deviation `std`, at `period`
/// seconds. Over the bottom-lock range only: the simulator's dropouts model lost lock.
///
/// The default noise is the Water Linked DVL A50's (docs.waterlinked.com, DVL A50: "long
/// term accuracy +-0.1 cm/s", 4-26 Hz ping rate by altitude) taken as a per-reading
/// standard deviation of 1 cm/s ([`Dvl::NOISE`]): the long-term figure is an average over
/// many pings, a single ping scatters more.
///
/// ```
/// use rov_model::{Dvl, FossenModel, Rov5Dof};
/// // Body velocity over the ground on the three translations: 1 cm/s at 5 Hz.
/// let dvl = Dvl::<5, 3>::new(&Rov5Dof::paper().dofs(), Dvl::<5, 3>::NOISE, Dvl::<5, 3>::PERIOD)?;
/// # let _ = dvl;
/// assert!(Dvl::<5, 2>::new(&Rov5Dof::paper().dofs(), 0.01, 0.2).is_err()); // three, not two
/// # Ok::<(), rov_model::Error>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct Dvl<const N: usize, const NY: usize> {
    index: [usize; NY],
    std: f64,
    period: f64,
}

impl<const N: usize, const NY: usize> Dvl<N, NY> {
    /// 1 cm/s per reading (see the type's docs).
    pub const NOISE: f64 = 0.01;
    /// 0.2 s (5 Hz, the A50's rate at 1.5-14 m altitude).
    pub const PERIOD: f64 = 0.2;

    /// The DVL of a vehicle with `dofs`.
    ///
    /// # Errors
    /// [`Error::DimensionMismatch`] unless NY is the vehicle's number of translations;
    /// [`Error::InvalidParameter`] for a standard deviation or period that is not
    /// positive and finite.
    pub fn new(dofs: &DofSet<N>, std: f64, period: f64) -> Result<Self, Error> {
        let linear: Vec<usize> = dofs.linear().collect();
        if linear.len() != NY {
            return Err(Error::DimensionMismatch {
                what: "DVL reading (one per translation of the vehicle)",
                expected: linear.len(),
                got: NY,
            });
        }
        check_std("DVL standard deviation", std)?;
        check_std("DVL period", period)?;
        Ok(Self {
            index: core::array::from_fn(|i| N + linear[i]),
            std,
            period,
        })
    }
}

impl<const N: usize, const NY: usize, const NS: usize> MeasurementModel<NS, NY> for Dvl<N, NY> {
    fn measure(&self, z: &SVector<f64, NS>) -> Result<SVector<f64, NY>, Error> {
        check_state::<NS>(N)?;
        Ok(selection(z, &self.index).0)
    }
    fn noise(&self) -> SMatrix<f64, NY, NY> {
        SMatrix::identity() * (self.std * self.std)
    }
    fn jacobian(
        &self,
        z: &SVector<f64, NS>,
    ) -> Result<(SVector<f64, NY>, SMatrix<f64, NY, NS>), Error> {
        check_state::<NS>(N)?;
        Ok(selection(z, &self.index))
    }
    fn period(&self) -> Option<f64> {
        Some(self.period)
    }
}

/// An attitude and heading reference system: the vehicle's Euler angles and angular rates
/// (NY = 2 x its rotations: [angles; rates]), angle residuals wrapped to (-pi, pi].
///
/// Default noise ([`Ahrs::ANGLE_NOISE`], [`Ahrs::RATE_NOISE`]): VectorNav VN-100 data
/// sheet figures, 0.5 deg for pitch and roll and 2 deg for the magnetic heading (the
/// larger one is used for every angle), and a gyro noise density of 0.0035 deg/s/sqrt(Hz)
/// over a 100 Hz bandwidth (0.035 deg/s). Recalled from the manufacturer's data sheet, not
/// retrieved for this crate: check your unit's sheet.
#[derive(Debug, Clone, PartialEq)]
pub struct Ahrs<const N: usize, const NY: usize> {
    index: [usize; NY],
    angles: usize,
    angle_std: f64,
    rate_std: f64,
    period: f64,
}

impl<const N: usize, const NY: usize> Ahrs<N, NY> {
    /// 2 deg (the magnetic heading's; pitch and roll are better).
    pub const ANGLE_NOISE: f64 = 2.0 * core::f64::consts::PI / 180.0;
    /// 0.035 deg/s.
    pub const RATE_NOISE: f64 = 0.035 * core::f64::consts::PI / 180.0;
    /// 0.05 s (20 Hz).
    pub const PERIOD: f64 = 0.05;

    /// The AHRS of a vehicle with `dofs`.
    ///
    /// # Errors
    /// [`Error::DimensionMismatch`] unless NY is twice the vehicle's rotations;
    /// [`Error::InvalidParameter`] for a non-positive standard deviation or period.
    ///
    /// ```
    /// use control_core::DofSet;
    /// use rov_model::FossenModel;
    /// let dofs = rov_model::Rov5Dof::paper().dofs();   // surge, sway, heave, pitch, yaw
    /// use rov_model::Ahrs;
    /// // Two rotations (pitch, yaw): 2 angles + 2 rates = 4 readings.
    /// let ahrs = Ahrs::<5, 4>::new(&dofs, Ahrs::<5, 4>::ANGLE_NOISE, Ahrs::<5, 4>::RATE_NOISE, Ahrs::<5, 4>::PERIOD)?;
    /// # let _ = ahrs;
    /// assert!(Ahrs::<5, 6>::new(&dofs, 0.03, 0.001, 0.05).is_err()); // sized for three rotations
    /// assert!(Ahrs::<5, 4>::new(&dofs, -1.0, 0.001, 0.05).is_err());
    /// # let _: Option<DofSet<5>> = None;
    /// # Ok::<(), rov_model::Error>(())
    /// ```
    pub fn new(
        dofs: &DofSet<N>,
        angle_std: f64,
        rate_std: f64,
        period: f64,
    ) -> Result<Self, Error> {
        let angular: Vec<usize> = dofs.angular().collect();
        if 2 * angular.len() != NY {
            return Err(Error::DimensionMismatch {
                what: "AHRS reading (an angle and a rate per rotation of the vehicle)",
                expected: 2 * angular.len(),
                got: NY,
            });
        }
        check_std("AHRS angle standard deviation", angle_std)?;
        check_std("AHRS rate standard deviation", rate_std)?;
        check_std("AHRS period", period)?;
        let a = angular.len();
        Ok(Self {
            index: core::array::from_fn(|i| {
                if i < a {
                    angular[i]
                } else {
                    N + angular[i - a]
                }
            }),
            angles: a,
            angle_std,
            rate_std,
            period,
        })
    }
}

impl<const N: usize, const NY: usize, const NS: usize> MeasurementModel<NS, NY> for Ahrs<N, NY> {
    fn measure(&self, z: &SVector<f64, NS>) -> Result<SVector<f64, NY>, Error> {
        check_state::<NS>(N)?;
        Ok(selection(z, &self.index).0)
    }
    fn noise(&self) -> SMatrix<f64, NY, NY> {
        SMatrix::from_fn(|i, j| match (i == j, i < self.angles) {
            (true, true) => self.angle_std * self.angle_std,
            (true, false) => self.rate_std * self.rate_std,
            _ => 0.0,
        })
    }
    fn jacobian(
        &self,
        z: &SVector<f64, NS>,
    ) -> Result<(SVector<f64, NY>, SMatrix<f64, NY, NS>), Error> {
        check_state::<NS>(N)?;
        Ok(selection(z, &self.index))
    }
    fn residual(&self, y: &SVector<f64, NY>, predicted: &SVector<f64, NY>) -> SVector<f64, NY> {
        SVector::from_fn(|i, _| {
            let r = y[i] - predicted[i];
            if i < self.angles {
                control_core::wrap_angle(r)
            } else {
                r
            }
        })
    }
    fn period(&self) -> Option<f64> {
        Some(self.period)
    }
}

/// Depth from pressure: the heave component of eta (m, positive down).
///
/// Default noise ([`DepthSensor::NOISE`]): 2 mm, the resolution of the MS5837-30BA (the
/// Blue Robotics Bar30's cell: "a resolution equivalent to 0.2 cm of water"), doubled for
/// the water's density and the surface's waves not being known exactly.
///
/// ```
/// use rov_model::{DepthSensor, FossenModel, Rov5Dof};
/// let depth = DepthSensor::<5>::new(&Rov5Dof::paper().dofs(), DepthSensor::<5>::NOISE, DepthSensor::<5>::PERIOD)?;
/// # let _ = depth;
/// assert!(DepthSensor::<5>::new(&Rov5Dof::paper().dofs(), 0.0, 0.1).is_err()); // no noise is not a sensor
/// # Ok::<(), rov_model::Error>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct DepthSensor<const N: usize> {
    index: [usize; 1],
    std: f64,
    period: f64,
}

impl<const N: usize> DepthSensor<N> {
    /// 4 mm.
    pub const NOISE: f64 = 0.004;
    /// 0.1 s (10 Hz).
    pub const PERIOD: f64 = 0.1;

    /// The depth sensor of a vehicle with `dofs`.
    ///
    /// # Errors
    /// [`Error::DimensionMismatch`] for a vehicle without heave;
    /// [`Error::InvalidParameter`] for a non-positive standard deviation or period.
    pub fn new(dofs: &DofSet<N>, std: f64, period: f64) -> Result<Self, Error> {
        let Some(i) = dofs.depth() else {
            return Err(Error::DimensionMismatch {
                what: "depth sensor (needs a heave DOF)",
                expected: 1,
                got: 0,
            });
        };
        check_std("depth standard deviation", std)?;
        check_std("depth period", period)?;
        Ok(Self {
            index: [i],
            std,
            period,
        })
    }
}

impl<const N: usize, const NS: usize> MeasurementModel<NS, 1> for DepthSensor<N> {
    fn measure(&self, z: &SVector<f64, NS>) -> Result<SVector<f64, 1>, Error> {
        check_state::<NS>(N)?;
        Ok(selection(z, &self.index).0)
    }
    fn noise(&self) -> SMatrix<f64, 1, 1> {
        SMatrix::identity() * (self.std * self.std)
    }
    fn jacobian(
        &self,
        z: &SVector<f64, NS>,
    ) -> Result<(SVector<f64, 1>, SMatrix<f64, 1, NS>), Error> {
        check_state::<NS>(N)?;
        Ok(selection(z, &self.index))
    }
    fn period(&self) -> Option<f64> {
        Some(self.period)
    }
}

/// An acoustic position fix (USBL or LBL): the horizontal position (north, east: the
/// vehicle's surge and sway positions, NY of them), slow, late and with outliers. The
/// latency and outliers are the simulator's and the filter's business (a delayed fix is
/// fused at the time it was taken; an outlier is gated).
///
/// Default noise ([`AcousticFix::NOISE`]): 0.3 m, about 1 % of a 30 m slant range, the
/// accuracy class of a small USBL (Water Linked Underwater GPS G2: 1 % of range, recalled
/// from the data sheet, not retrieved for this crate); period 1 s, latency 1 s.
#[derive(Debug, Clone, PartialEq)]
pub struct AcousticFix<const N: usize, const NY: usize> {
    index: [usize; NY],
    std: f64,
    period: f64,
    latency: f64,
}

impl<const N: usize, const NY: usize> AcousticFix<N, NY> {
    /// 0.3 m.
    pub const NOISE: f64 = 0.3;
    /// 1 s.
    pub const PERIOD: f64 = 1.0;
    /// 1 s.
    pub const LATENCY: f64 = 1.0;

    /// The fix of a vehicle with `dofs`.
    ///
    /// # Errors
    /// [`Error::DimensionMismatch`] unless NY is the vehicle's number of horizontal
    /// translations (surge, sway); [`Error::InvalidParameter`] for a non-positive
    /// standard deviation or period or a negative latency.
    ///
    /// ```
    /// use control_core::DofSet;
    /// use rov_model::FossenModel;
    /// let dofs = rov_model::Rov5Dof::paper().dofs();   // surge, sway, heave, pitch, yaw
    /// use rov_model::AcousticFix;
    /// // A USBL fix of north and east: 0.3 m, every 1 s, arriving 1 s late.
    /// let fix = AcousticFix::<5, 2>::new(&dofs, 0.3, 1.0, 1.0)?;
    /// # let _ = fix;
    /// assert!(AcousticFix::<5, 2>::new(&dofs, 0.3, 1.0, -0.5).is_err()); // negative latency
    /// # let _: Option<DofSet<5>> = None;
    /// # Ok::<(), rov_model::Error>(())
    /// ```
    pub fn new(dofs: &DofSet<N>, std: f64, period: f64, latency: f64) -> Result<Self, Error> {
        use control_core::Dof;
        let horizontal: Vec<usize> = (0..N)
            .filter(|&i| matches!(dofs.get(i), Dof::Surge | Dof::Sway))
            .collect();
        if horizontal.len() != NY {
            return Err(Error::DimensionMismatch {
                what: "acoustic fix (one per horizontal translation: north, east)",
                expected: horizontal.len(),
                got: NY,
            });
        }
        check_std("acoustic fix standard deviation", std)?;
        check_std("acoustic fix period", period)?;
        if !(latency.is_finite() && latency >= 0.0) {
            return Err(Error::InvalidParameter {
                what: "acoustic fix latency",
                value: latency,
                reason: "must be finite and >= 0",
            });
        }
        Ok(Self {
            index: core::array::from_fn(|i| horizontal[i]),
            std,
            period,
            latency,
        })
    }

    /// Seconds between fixes.
    pub fn period(&self) -> f64 {
        self.period
    }

    /// Seconds from a fix's instant to its delivery.
    pub fn latency(&self) -> f64 {
        self.latency
    }
}

impl<const N: usize, const NY: usize, const NS: usize> MeasurementModel<NS, NY>
    for AcousticFix<N, NY>
{
    fn measure(&self, z: &SVector<f64, NS>) -> Result<SVector<f64, NY>, Error> {
        check_state::<NS>(N)?;
        Ok(selection(z, &self.index).0)
    }
    fn noise(&self) -> SMatrix<f64, NY, NY> {
        SMatrix::identity() * (self.std * self.std)
    }
    fn jacobian(
        &self,
        z: &SVector<f64, NS>,
    ) -> Result<(SVector<f64, NY>, SMatrix<f64, NY, NS>), Error> {
        check_state::<NS>(N)?;
        Ok(selection(z, &self.index))
    }
    fn period(&self) -> Option<f64> {
        Some(self.period)
    }
    fn latency(&self) -> f64 {
        self.latency
    }
}
