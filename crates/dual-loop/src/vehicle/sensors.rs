//! Sensors in the loop: the offset-free loop on a DVL, an AHRS, a depth cell and a late,
//! outlying acoustic fix instead of the measured state, and a seeded simulator of their
//! readings from the true state (the only place that touches it).

use super::{DisturbanceInput, OffsetFreeError, OffsetFreeLoop, SolvedLast, TrackingReference};
use crate::{Error, InnerOutcome};
use control_core::rng::SplitMix64;
use control_core::{MeasurementModel, Policy};
use nalgebra::{Const, SVector};
use rov_model::{AcousticFix, Ahrs, DepthSensor, Dvl, FossenModel, StateSize};

/// The sensors of a vehicle with N DOFs: a DVL on its NV translations, an AHRS on its
/// rotations (NA = 2 x rotations: angles, rates), a depth cell if it has heave, an
/// acoustic fix on its NP horizontal translations. The 5-DOF ROV: `SensorSuite<5, 3, 4,
/// 2>`; a 6-DOF one: `<6, 3, 6, 2>`; a surface vessel (x, y, psi): `<3, 2, 2, 2>` without
/// depth.
///
/// ```
/// use dual_loop::vehicle::SensorSuite;
/// use rov_model::{Rov5Dof, Rov6Dof};
/// // Sizes: DVL readings, AHRS readings (angles and rates), fix components.
/// let rov5 = SensorSuite::<5, 3, 4, 2>::defaults(&Rov5Dof::paper())?;
/// let rov6 = SensorSuite::<6, 3, 6, 2>::defaults(&Rov6Dof::bluerov2_heavy())?;
/// assert_eq!(rov5.fix_latency_samples(0.5), 2);             // 1 s late at Ts = 0.5 s
/// # let _ = rov6;
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug, Clone)]
pub struct SensorSuite<const N: usize, const NV: usize, const NA: usize, const NP: usize> {
    /// Body velocity over the ground.
    pub dvl: Dvl<N, NV>,
    /// Attitude and angular rates.
    pub ahrs: Ahrs<N, NA>,
    /// Depth from pressure (`None` for a vehicle without heave).
    pub depth: Option<DepthSensor<N>>,
    /// USBL / LBL position.
    pub fix: AcousticFix<N, NP>,
}

impl<const N: usize, const NV: usize, const NA: usize, const NP: usize> SensorSuite<N, NV, NA, NP> {
    /// Every sensor with its data-sheet default (see each type's docs): DVL 1 cm/s,
    /// AHRS 2 deg and 0.035 deg/s, depth 4 mm, fix 0.3 m every 1 s, 1 s late.
    ///
    /// # Errors
    /// Sizes that do not fit the vehicle's DOFs (names the sensor).
    pub fn defaults<V: FossenModel<N>>(vehicle: &V) -> Result<Self, Error> {
        let dofs = vehicle.dofs();
        Ok(Self {
            dvl: Dvl::new(&dofs, Dvl::<N, NV>::NOISE, Dvl::<N, NV>::PERIOD)?,
            ahrs: Ahrs::new(
                &dofs,
                Ahrs::<N, NA>::ANGLE_NOISE,
                Ahrs::<N, NA>::RATE_NOISE,
                Ahrs::<N, NA>::PERIOD,
            )?,
            depth: match dofs.depth() {
                Some(_) => Some(DepthSensor::new(
                    &dofs,
                    DepthSensor::<N>::NOISE,
                    DepthSensor::<N>::PERIOD,
                )?),
                None => None,
            },
            fix: AcousticFix::new(
                &dofs,
                AcousticFix::<N, NP>::NOISE,
                AcousticFix::<N, NP>::PERIOD,
                AcousticFix::<N, NP>::LATENCY,
            )?,
        })
    }

    /// The fix's latency in samples of `sample_time` (rounded up): what
    /// [`OffsetFreeLoop::with_sensors`] needs.
    pub fn fix_latency_samples(&self, sample_time: f64) -> usize {
        (self.fix.latency() / sample_time - 1e-9).ceil().max(0.0) as usize
    }
}

/// What arrived at one sample (`None`: nothing from that sensor).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensorReadings<const NV: usize, const NA: usize, const NP: usize> {
    /// The DVL's velocities.
    pub dvl: Option<SVector<f64, NV>>,
    /// The AHRS's angles and rates.
    pub ahrs: Option<SVector<f64, NA>>,
    /// Depth, m.
    pub depth: Option<f64>,
    /// A fix and its age in samples (taken that many samples ago).
    pub fix: Option<(SVector<f64, NP>, usize)>,
}

impl<const NV: usize, const NA: usize, const NP: usize> SensorReadings<NV, NA, NP> {
    /// Nothing arrived.
    pub fn none() -> Self {
        Self {
            dvl: None,
            ahrs: None,
            depth: None,
            fix: None,
        }
    }
}

/// How the simulated sensors misbehave.
///
/// ```
/// use dual_loop::vehicle::SensorFaults;
/// // No DVL bottom lock from 60 to 90 s, every sensor silent from 200 to 205 s, 10 % outliers.
/// let faults = SensorFaults {
///     fix_outlier_probability: 0.10,
///     dvl_dropouts: vec![(60.0, 90.0)],
///     silent: vec![(200.0, 205.0)],
///     ..Default::default()
/// };
/// assert_eq!(faults.fix_outlier_size, 10.0);
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct SensorFaults {
    /// Share of acoustic fixes that are outliers. Default 0.05.
    pub fix_outlier_probability: f64,
    /// An outlier's size, m (added in a random horizontal direction). Default 10.
    pub fix_outlier_size: f64,
    /// Time windows [start, end) s without DVL bottom lock (no DVL reading). Default none.
    pub dvl_dropouts: Vec<(f64, f64)>,
    /// Time windows [start, end) s without any reading at all. Default none.
    pub silent: Vec<(f64, f64)>,
}

impl Default for SensorFaults {
    fn default() -> Self {
        Self {
            fix_outlier_probability: 0.05,
            fix_outlier_size: 10.0,
            dvl_dropouts: Vec::new(),
            silent: Vec::new(),
        }
    }
}

/// Readings from the true state: each sensor's h(x) plus Gaussian noise of its own
/// standard deviation (its noise matrix, which is diagonal), every sample for the DVL,
/// AHRS and depth cell (their rates are above the controller's), a fix every period,
/// delivered its latency later, a share of them outliers; seeded.
#[derive(Debug, Clone)]
pub struct SensorSimulator<const N: usize, const NV: usize, const NA: usize, const NP: usize> {
    suite: SensorSuite<N, NV, NA, NP>,
    faults: SensorFaults,
    rng: SplitMix64,
    sample_time: f64,
    /// Fixes taken but not yet delivered: (delivery sample, taken sample, value).
    pending: Vec<(usize, usize, SVector<f64, NP>)>,
    outliers: usize,
}

fn noisy<const NS: usize, const NY: usize, H: MeasurementModel<NS, NY>>(
    h: &H,
    x: &SVector<f64, NS>,
    rng: &mut SplitMix64,
) -> Result<SVector<f64, NY>, Error> {
    let r = h.noise();
    let y = h.measure(x)?;
    Ok(SVector::from_fn(|i, _| {
        y[i] + r[(i, i)].sqrt() * rng.normal()
    }))
}

impl<const N: usize, const NV: usize, const NA: usize, const NP: usize>
    SensorSimulator<N, NV, NA, NP>
{
    /// Simulates `suite` at `sample_time` with `faults`, from `seed`.
    ///
    /// # Errors
    /// [`Error::InvalidSetting`] for an outlier probability outside [0, 1], a negative or
    /// non-finite outlier size, a non-positive sample time.
    ///
    /// ```
    /// use dual_loop::vehicle::{SensorFaults, SensorSimulator, SensorSuite};
    /// use rov_model::Rov5Dof;
    /// use nalgebra::SVector;
    /// let suite = SensorSuite::<5, 3, 4, 2>::defaults(&Rov5Dof::paper())?; // DVL, AHRS, depth, USBL
    /// let faults = SensorFaults { dvl_dropouts: vec![(10.0, 20.0)], ..Default::default() };
    /// let mut sensors = SensorSimulator::new(suite, faults, 0.5, 42)?;     // Ts = 0.5 s, seed 42
    /// let x = SVector::<f64, 10>::zeros();
    /// assert!(sensors.read(&x, 0)?.dvl.is_some());
    /// assert!(sensors.read(&x, 30)?.dvl.is_none());                           // t = 15 s: no bottom lock
    /// assert!(SensorSimulator::new(SensorSuite::<5, 3, 4, 2>::defaults(&Rov5Dof::paper())?, SensorFaults::default(), 0.0, 1).is_err());
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn new(
        suite: SensorSuite<N, NV, NA, NP>,
        faults: SensorFaults,
        sample_time: f64,
        seed: u64,
    ) -> Result<Self, Error> {
        let p = faults.fix_outlier_probability;
        if !(0.0..=1.0).contains(&p) {
            return Err(Error::InvalidSetting {
                field: "sensors.fix_outlier_probability",
                value: p,
                reason: "must be in [0, 1]",
            });
        }
        if !(faults.fix_outlier_size.is_finite() && faults.fix_outlier_size >= 0.0) {
            return Err(Error::InvalidSetting {
                field: "sensors.fix_outlier_size",
                value: faults.fix_outlier_size,
                reason: "must be finite and >= 0",
            });
        }
        if !(sample_time.is_finite() && sample_time > 0.0) {
            return Err(Error::InvalidSetting {
                field: "sample_time",
                value: sample_time,
                reason: "must be finite and > 0",
            });
        }
        let suite_fix_period = suite.fix.period();
        let suite_latency = suite.fix_latency_samples(sample_time);
        Ok(Self {
            suite,
            faults,
            rng: SplitMix64::new(seed),
            sample_time,
            // Fixes in flight at once: one per period over the latency, plus the one taken
            // now; reserved here, so `read` never drops a fix nor allocates.
            pending: Vec::with_capacity({
                let every = (suite_fix_period / sample_time).round().max(1.0) as usize;
                suite_latency / every + 2
            }),
            outliers: 0,
        })
    }

    /// The suite.
    pub fn suite(&self) -> &SensorSuite<N, NV, NA, NP> {
        &self.suite
    }

    /// Outliers delivered so far.
    pub fn outliers(&self) -> usize {
        self.outliers
    }

    /// The readings that arrive at sample k (time k Ts) from the true state `x`.
    ///
    /// # Errors
    /// A state of the wrong size for the sensors.
    pub fn read<const NX: usize>(
        &mut self,
        x: &SVector<f64, NX>,
        k: usize,
    ) -> Result<SensorReadings<NV, NA, NP>, Error> {
        let t = k as f64 * self.sample_time;
        let within = |w: &[(f64, f64)]| w.iter().any(|(a, b)| t >= *a && t < *b);
        let mut out = SensorReadings::none();
        let silent = within(&self.faults.silent);
        // Every draw is made whether or not the reading is delivered, so a dropout does
        // not shift the other sensors' noise.
        let ahrs = noisy(&self.suite.ahrs, x, &mut self.rng)?;
        let dvl = noisy(&self.suite.dvl, x, &mut self.rng)?;
        let depth = match &self.suite.depth {
            Some(d) => Some(noisy(d, x, &mut self.rng)?[0]),
            None => None,
        };
        if !silent {
            out.ahrs = Some(ahrs);
            if !within(&self.faults.dvl_dropouts) {
                out.dvl = Some(dvl);
            }
            out.depth = depth;
        }
        let fix_model = &self.suite.fix;
        let period = fix_model.period();
        let every = (period / self.sample_time).round().max(1.0) as usize;
        let latency = self.suite.fix_latency_samples(self.sample_time);
        if k.is_multiple_of(every) {
            let mut y = noisy(fix_model, x, &mut self.rng)?;
            let outlier = self.rng.uniform() < self.faults.fix_outlier_probability;
            let dir = self.rng.uniform_in(0.0, core::f64::consts::TAU);
            if outlier {
                self.outliers += 1;
                let (s, c) = dir.sin_cos();
                for (i, v) in y.iter_mut().enumerate() {
                    *v += self.faults.fix_outlier_size * if i == 0 { c } else { s };
                }
            }
            self.pending.push((k + latency, k, y));
        }
        if let Some(i) = self.pending.iter().position(|(due, _, _)| *due == k) {
            let (_, taken, y) = self.pending.swap_remove(i);
            if !silent {
                out.fix = Some((y, k - taken));
            }
        }
        self.pending.retain(|(due, _, _)| *due >= k);
        Ok(out)
    }
}

/// The offset-free loop fed by simulated sensors, as a policy on the true state for the
/// simulator: the true state goes to [`SensorSimulator::read`] only, the loop sees the
/// readings ([`OffsetFreeLoop::act_on_readings`]). `design.run(&mission, &mut sensed)`
/// then flies the loop on sensors.
///
/// ```
/// use dual_loop::vehicle::{EstimatorSettings, Sensed, SensorFaults, SensorSimulator, SensorSuite};
/// use dual_loop::{DualLoopDesign, DualLoopSettings, Helix, Outer, PathMission};
/// use rov_alloc::ThrusterLayout;
/// use rov_model::Rov5Dof;
/// let design = DualLoopDesign::new(Rov5Dof::paper(), ThrusterLayout::paper(), DualLoopSettings::paper())?;
/// let mission = PathMission::builder("eq40", Rov5Dof::paper(), Helix::eq40()).sample_time(0.5).samples(8).build()?;
/// let suite = SensorSuite::<5, 3, 4, 2>::defaults(design.vehicle())?;      // DVL, AHRS, depth, USBL
/// let latency = suite.fix_latency_samples(0.5);
/// let offset_free = design.offset_free::<_, 17>(design.enmpc_loop(Outer::Lmpc)?, &EstimatorSettings::default())?;
/// let sensors = SensorSimulator::new(suite, SensorFaults::default(), 0.5, 1)?;
/// // The loop flies on the sensors' readings; only the simulator sees the true state.
/// let mut on_sensors = Sensed::new(offset_free.with_sensors(latency), sensors);
/// let run = design.run(&mission, &mut on_sensors)?;
/// assert_eq!(run.samples(), 8);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub struct Sensed<
    L,
    V,
    const N: usize,
    const NX: usize,
    const NZ: usize,
    const NV: usize,
    const NA: usize,
    const NP: usize,
> {
    /// The loop.
    pub inner: OffsetFreeLoop<L, V, N, NX, NZ>,
    /// The sensors.
    pub sensors: SensorSimulator<N, NV, NA, NP>,
    k: usize,
}

impl<
    L,
    V,
    const N: usize,
    const NX: usize,
    const NZ: usize,
    const NV: usize,
    const NA: usize,
    const NP: usize,
> Sensed<L, V, N, NX, NZ, NV, NA, NP>
{
    /// `inner` on `sensors` (build `inner` with [`OffsetFreeLoop::with_sensors`] for the
    /// fix's latency).
    pub fn new(
        inner: OffsetFreeLoop<L, V, N, NX, NZ>,
        sensors: SensorSimulator<N, NV, NA, NP>,
    ) -> Self {
        Self {
            inner,
            sensors,
            k: 0,
        }
    }
}

/// Why a sensed sample failed: the sensors (a state they cannot read) or the loop.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SensedError<E> {
    /// The sensor simulator failed.
    #[error("sensors: {0}")]
    Sensors(Error),
    /// The loop failed.
    #[error("{0}")]
    Loop(OffsetFreeError<E>),
}

impl<
    L,
    V,
    const N: usize,
    const NX: usize,
    const NZ: usize,
    const NV: usize,
    const NA: usize,
    const NP: usize,
> Policy for Sensed<L, V, N, NX, NZ, NV, NA, NP>
where
    V: FossenModel<N>,
    L: Policy<Obs = SVector<f64, NX>, Ref = TrackingReference<N, NX>, Out = SVector<f64, N>>
        + DisturbanceInput<N>,
    Const<N>: StateSize<NX>,
{
    type Obs = SVector<f64, NX>;
    type Ref = TrackingReference<N, NX>;
    type Out = SVector<f64, N>;
    type Error = SensedError<L::Error>;

    fn act(
        &mut self,
        truth: &SVector<f64, NX>,
        reference: &TrackingReference<N, NX>,
    ) -> Result<SVector<f64, N>, Self::Error> {
        let readings = self
            .sensors
            .read(truth, self.k)
            .map_err(SensedError::Sensors)?;
        self.k += 1;
        // Disjoint fields: the loop borrows the simulator's suite, no copy per sample.
        self.inner
            .act_on_readings(&self.sensors.suite, &readings, reference)
            .map_err(SensedError::Loop)
    }

    fn reset(&mut self) {
        self.inner.reset();
        self.k = 0;
    }
}

impl<
    L: SolvedLast,
    V,
    const N: usize,
    const NX: usize,
    const NZ: usize,
    const NV: usize,
    const NA: usize,
    const NP: usize,
> SolvedLast for Sensed<L, V, N, NX, NZ, NV, NA, NP>
{
    fn solved_last(&self) -> bool {
        self.inner.solved_last()
    }
    fn inner_outcome(&self) -> Option<InnerOutcome> {
        self.inner.inner_outcome()
    }
}
