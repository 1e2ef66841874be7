//! Missions: what a tracking run needs to know about its task, and reference paths.

use control_core::DofSet;
use nalgebra::SVector;
use rov_model::{FossenModel, OceanCurrent};

/// What a tracking run needs to know about its task: the plant's vehicle and current, the
/// start, the sample grid and the desired pose and body velocity per sample.
///
/// [`PathMission`] implements it for any [`Path`]; implement it directly for a reference
/// that is not a path in space (a station-keeping schedule, a recorded survey).
pub trait Mission<const N: usize> {
    /// The plant's vehicle type.
    type Vehicle: FossenModel<N> + Clone;
    /// Short name (file names, reports).
    fn name(&self) -> &str;
    /// The vehicle simulated as the plant (it may differ from the controllers' model).
    fn plant_vehicle(&self) -> Self::Vehicle;
    /// The plant's ocean current.
    fn plant_current(&self) -> OceanCurrent<N>;
    /// Initial pose eta_0 (earth frame; the vehicle starts at rest).
    fn start_pose(&self) -> SVector<f64, N>;
    /// Sample time, s.
    fn sample_time(&self) -> f64;
    /// Samples of the run.
    fn sample_count(&self) -> usize;
    /// Desired pose at sample k (earth frame, yaw unwrapped). Called beyond
    /// `sample_count` for the controllers' preview.
    fn desired_pose(&self, k: usize) -> SVector<f64, N>;
    /// Desired body velocity at sample k, J(eta_d)^-1 eta_d_dot. Where it does not exist
    /// (J(eta_d) fails or is singular) the provided missions return NaN here and say why
    /// in [`Mission::reference_at`].
    fn desired_body_velocity(&self, k: usize) -> SVector<f64, N>;
    /// The desired pose and body velocity at sample k, or why they cannot be formed
    /// ([`crate::DualLoopDesign::check_mission`] asks this of every sample a run and its
    /// previews use, so a run never starts on a reference that does not exist). Provided:
    /// the two methods above, refused when either is not finite; override it to give the
    /// cause.
    ///
    /// # Errors
    /// A message saying why (the caller adds the mission and the sample).
    fn reference_at(&self, k: usize) -> Result<(SVector<f64, N>, SVector<f64, N>), String> {
        let (eta, nu) = (self.desired_pose(k), self.desired_body_velocity(k));
        finite_reference(eta, nu)
    }
    /// Whether the input disturbance is redrawn at every plant sub-step rather than once
    /// per sample ([`crate::ClosedLoop::with_disturbance_per_substep`]). Default: per sample.
    fn disturbance_per_substep(&self) -> bool {
        false
    }
}

/// A reference path in earth-fixed coordinates (NED, m), parametrised by time (s).
///
/// Implement it for your own path; [`Helix`] and [`Waypoints`] are provided.
pub trait Path {
    /// Position at t, m.
    fn position(&self, t: f64) -> [f64; 3];
    /// Velocity at t, m/s.
    fn velocity(&self, t: f64) -> [f64; 3];
    /// Acceleration at t, m/s^2 (for the heading rate). Default: a central difference of
    /// the velocity over 1 ms.
    fn acceleration(&self, t: f64) -> [f64; 3] {
        let h = 1e-3;
        let (a, b) = (self.velocity(t + h), self.velocity(t - h));
        [
            (a[0] - b[0]) / (2.0 * h),
            (a[1] - b[1]) / (2.0 * h),
            (a[2] - b[2]) / (2.0 * h),
        ]
    }
}

/// A helix xi = ax sin(wx t), eta = ay cos(wy t), zeta = -vz t (the paper's eq. 39, 40).
///
/// ```
/// use dual_loop::{Helix, Path};
/// // A wide, slow helix climbing 2 cm/s; and the paper's eq. 40.
/// let wide = Helix { ax: 10.0, wx: 0.01, ay: 10.0, wy: 0.01, vz: 0.02 };
/// assert_eq!(wide.position(0.0), [0.0, 10.0, 0.0]);
/// assert!(wide.position(100.0)[2] < 0.0);            // NED z is down: climbing is negative
/// assert_eq!(Helix::eq40().position(0.0)[1], Helix::eq40().ay); // eta = ay cos(0)
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Helix {
    /// Amplitude of xi, m.
    pub ax: f64,
    /// Frequency of xi, rad/s.
    pub wx: f64,
    /// Amplitude of eta, m.
    pub ay: f64,
    /// Frequency of eta, rad/s.
    pub wy: f64,
    /// Rise rate, m/s (zeta = -vz t: positive vz climbs in NED's down-positive z).
    pub vz: f64,
}

impl Helix {
    /// Eq. 39 (Sec. 4.1): (5 sin 0.021t, 5 cos 0.006t, -0.04t).
    pub fn eq39() -> Self {
        Self {
            ax: 5.0,
            wx: 0.021,
            ay: 5.0,
            wy: 0.006,
            vz: 0.04,
        }
    }

    /// Eq. 40 (Sec. 4.2): (6 sin 0.02t, 6 cos 0.02t, -0.04t).
    pub fn eq40() -> Self {
        Self {
            ax: 6.0,
            wx: 0.02,
            ay: 6.0,
            wy: 0.02,
            vz: 0.04,
        }
    }

    /// Position at t.
    pub fn position(&self, t: f64) -> [f64; 3] {
        [
            self.ax * (self.wx * t).sin(),
            self.ay * (self.wy * t).cos(),
            -self.vz * t,
        ]
    }

    /// Velocity at t (earth frame).
    pub fn velocity(&self, t: f64) -> [f64; 3] {
        [
            self.ax * self.wx * (self.wx * t).cos(),
            -self.ay * self.wy * (self.wy * t).sin(),
            -self.vz,
        ]
    }

    /// Acceleration at t (earth frame).
    pub fn acceleration(&self, t: f64) -> [f64; 3] {
        [
            -self.ax * self.wx * self.wx * (self.wx * t).sin(),
            -self.ay * self.wy * self.wy * (self.wy * t).cos(),
            0.0,
        ]
    }

    /// Heading of the horizontal path tangent, atan2(eta_dot, xi_dot), in (-pi, pi].
    pub fn tangent(&self, t: f64) -> f64 {
        tangent(self.velocity(t))
    }

    /// Its rate (xi_dot eta_ddot - eta_dot xi_ddot) / (xi_dot^2 + eta_dot^2).
    pub fn tangent_rate(&self, t: f64) -> f64 {
        tangent_rate(self.velocity(t), self.acceleration(t))
    }
}

impl Path for Helix {
    fn position(&self, t: f64) -> [f64; 3] {
        Helix::position(self, t)
    }
    fn velocity(&self, t: f64) -> [f64; 3] {
        Helix::velocity(self, t)
    }
    fn acceleration(&self, t: f64) -> [f64; 3] {
        Helix::acceleration(self, t)
    }
}

fn tangent(v: [f64; 3]) -> f64 {
    v[1].atan2(v[0])
}

fn tangent_rate(v: [f64; 3], a: [f64; 3]) -> f64 {
    let d = v[0] * v[0] + v[1] * v[1];
    if d < 1e-12 {
        0.0
    } else {
        (v[0] * a[1] - v[1] * a[0]) / d
    }
}

/// Straight legs between waypoints at a constant speed, with the corners rounded by a
/// smooth speed-keeping blend of `blend` seconds (so that the reference velocity, and the
/// feed-forward force the inner loop derives from it, has no jumps). After the last
/// waypoint the path holds it.
///
/// ```
/// use dual_loop::{Path, Waypoints};
/// // A 10 m square at 2 m depth, 0.2 m/s, corners blended over 5 s.
/// let square = Waypoints::new(
///     vec![[0.0, 0.0, 2.0], [10.0, 0.0, 2.0], [10.0, 10.0, 2.0], [0.0, 10.0, 2.0], [0.0, 0.0, 2.0]],
///     0.2,
///     5.0,
/// )?;
/// let end = square.position(square.duration() + 10.0);  // after the last leg: held there
/// assert!(end.iter().zip([0.0, 0.0, 2.0]).all(|(a, b)| (a - b).abs() < 1e-9));
/// let v = square.velocity(30.0);                         // mid first leg: 0.2 m/s north
/// assert!((v[0] - 0.2).abs() < 1e-9 && v[1].abs() < 1e-9);
/// # Ok::<(), dual_loop::Error>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct Waypoints {
    points: Vec<[f64; 3]>,
    /// Time at which each leg starts (one more entry: the arrival at the last point).
    times: Vec<f64>,
    speed: f64,
    blend: f64,
}

impl Waypoints {
    /// A path through `points` (NED, m) at `speed` m/s, corners blended over `blend` s.
    ///
    /// # Errors
    /// [`crate::Error::Size`] for fewer than two points; [`crate::Error::InvalidSetting`]
    /// for a non-finite point, a speed that is not finite and > 0, a negative or non-finite
    /// blend, or two consecutive equal points.
    pub fn new(points: Vec<[f64; 3]>, speed: f64, blend: f64) -> Result<Self, crate::Error> {
        let bad = |field, value, reason| crate::Error::InvalidSetting {
            field,
            value,
            reason,
        };
        if points.len() < 2 {
            return Err(crate::Error::Size {
                what: "waypoints",
                expected: 2,
                got: points.len(),
            });
        }
        if let Some(v) = points.iter().flatten().find(|v| !v.is_finite()) {
            return Err(bad("waypoints", *v, "must be finite"));
        }
        if !(speed.is_finite() && speed > 0.0) {
            return Err(bad("speed", speed, "must be finite and > 0"));
        }
        if !(blend.is_finite() && blend >= 0.0) {
            return Err(bad("blend", blend, "must be finite and >= 0"));
        }
        let mut times = vec![0.0];
        for w in points.windows(2) {
            let d = dist(w[0], w[1]);
            if d < 1e-9 {
                return Err(bad("waypoints", d, "consecutive waypoints must differ"));
            }
            times.push(times.last().copied().unwrap_or(0.0) + d / speed);
        }
        Ok(Self {
            points,
            times,
            speed,
            blend,
        })
    }

    /// The time at which the last waypoint is reached, s.
    pub fn duration(&self) -> f64 {
        self.times.last().copied().unwrap_or(0.0)
    }

    /// Position on the un-blended polyline at t.
    fn polyline(&self, t: f64) -> [f64; 3] {
        let t = t.clamp(0.0, self.duration());
        let i = self
            .times
            .partition_point(|s| *s <= t)
            .clamp(1, self.points.len() - 1)
            - 1;
        let (a, b) = (self.points[i], self.points[i + 1]);
        let f = ((t - self.times[i]) / (self.times[i + 1] - self.times[i])).clamp(0.0, 1.0);
        [
            a[0] + f * (b[0] - a[0]),
            a[1] + f * (b[1] - a[1]),
            a[2] + f * (b[2] - a[2]),
        ]
    }
}

fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

impl Path for Waypoints {
    fn position(&self, t: f64) -> [f64; 3] {
        if self.blend == 0.0 {
            return self.polyline(t);
        }
        // The polyline's mean over [t - b/2, t + b/2] (a moving average of a piecewise-
        // linear curve is C1 with velocity (p(t + b/2) - p(t - b/2)) / b), integrated
        // exactly: trapezoids between the window's ends and the legs' start times in it.
        let (t0, t1) = (t - 0.5 * self.blend, t + 0.5 * self.blend);
        let mut acc = [0.0; 3];
        let mut a = t0;
        let mut pa = self.polyline(a);
        let inner = self.times.iter().copied().filter(|s| *s > t0 && *s < t1);
        for b in inner.chain(core::iter::once(t1)) {
            let pb = self.polyline(b);
            for c in 0..3 {
                acc[c] += 0.5 * (pa[c] + pb[c]) * (b - a);
            }
            (a, pa) = (b, pb);
        }
        acc.map(|v| v / self.blend)
    }
    fn velocity(&self, t: f64) -> [f64; 3] {
        // Exact for the moving average: (p(t + b/2) - p(t - b/2)) / b.
        if self.blend == 0.0 {
            let i = self
                .times
                .partition_point(|s| *s <= t)
                .clamp(1, self.points.len() - 1)
                - 1;
            if t >= self.duration() {
                return [0.0; 3];
            }
            let (a, b) = (self.points[i], self.points[i + 1]);
            let d = dist(a, b);
            return [0, 1, 2].map(|c| self.speed * (b[c] - a[c]) / d);
        }
        let (a, b) = (
            self.polyline(t + 0.5 * self.blend),
            self.polyline(t - 0.5 * self.blend),
        );
        [0, 1, 2].map(|c| (a[c] - b[c]) / self.blend)
    }
}

/// How the desired yaw is chosen.
///
/// ```
/// use dual_loop::{Heading, Helix, PathMission};
/// use rov_model::Rov5Dof;
/// // Face north whatever the path does (the default follows the path's tangent).
/// let mission = PathMission::builder("eq40", Rov5Dof::paper(), Helix::eq40())
///     .heading(Heading::Constant(0.0))
///     .sample_time(0.5)
///     .samples(10)
///     .build()?;
/// # let _ = mission;
/// # Ok::<(), dual_loop::Error>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum Heading {
    /// psi_d = the horizontal path tangent, unwrapped (the paper's reading, the default).
    #[default]
    Tangent,
    /// psi_d constant, rad.
    Constant(f64),
}

/// The desired yaw over samples 0..n: the path tangent unwrapped (or the constant heading).
/// Where the path stops moving horizontally the last tangent is kept.
fn heading_table<P: Path>(path: &P, heading: Heading, ts: f64, n: usize) -> Vec<f64> {
    let mut table: Vec<f64> = Vec::with_capacity(n);
    for k in 0..n {
        let t = k as f64 * ts;
        let psi = match heading {
            Heading::Constant(p) => p,
            Heading::Tangent => {
                let v = path.velocity(t);
                match table.last().copied() {
                    Some(p) if v[0].hypot(v[1]) < 1e-9 => p,
                    None => tangent(v),
                    Some(p) => {
                        let raw = tangent(v);
                        raw + rov_model::yaw_shift(p, raw)
                    }
                }
            }
        };
        table.push(psi);
    }
    table
}

/// A heading schedule's psi and rate at t (linear between points, held outside them).
fn schedule_at(points: &[(f64, f64)], t: f64) -> (f64, f64) {
    let i = points.partition_point(|(ti, _)| *ti <= t);
    match (i.checked_sub(1).map(|j| points[j]), points.get(i)) {
        (Some((t0, p0)), Some(&(t1, p1))) => {
            let rate = (p1 - p0) / (t1 - t0);
            (p0 + rate * (t - t0), rate)
        }
        (Some((_, p)), None) | (None, Some(&(_, p))) => (p, 0.0),
        (None, None) => (0.0, 0.0),
    }
}

/// Extra samples of reference prepared beyond a mission for the controllers' preview.
pub const PREVIEW_SAMPLES: usize = 64;

/// A path-following task for any vehicle: the path's position on the vehicle's
/// translations (a surface vessel takes x and y and has no depth), the heading rule on its
/// yaw (if it has one), every other angle zero, body velocity J(eta_d)^-1 eta_d_dot from
/// the vehicle's kinematics. Which component is which comes from the vehicle's
/// [`control_core::DofSet`].
#[derive(Debug, Clone, PartialEq)]
pub struct PathMission<V, P, const N: usize> {
    /// Short name used in file names.
    pub name: String,
    /// The plant's vehicle (and the reference's kinematics).
    pub vehicle: V,
    /// The reference path.
    pub path: P,
    /// How psi_d is chosen.
    pub heading: Heading,
    /// Initial pose (the vehicle starts at rest).
    pub start: SVector<f64, N>,
    /// The plant's current.
    pub current: OceanCurrent<N>,
    /// Sample time, s.
    pub ts: f64,
    /// Number of samples.
    pub samples: usize,
    psi_table: Vec<f64>,
    /// (t, psi) points of a heading schedule (empty: the heading rule).
    schedule: Vec<(f64, f64)>,
}

/// A helix-tracking mission.
pub type HelixMission<V, const N: usize> = PathMission<V, Helix, N>;

/// The settings of a [`PathMission`] by name ([`PathMission::builder`]).
#[derive(Debug, Clone, PartialEq)]
#[must_use = "a builder does nothing until `build`"]
pub struct PathMissionBuilder<V, P, const N: usize> {
    name: String,
    vehicle: V,
    path: P,
    start: Option<SVector<f64, N>>,
    current: OceanCurrent<N>,
    ts: Option<f64>,
    samples: Option<usize>,
    heading: Heading,
}

impl<V: FossenModel<N> + Clone, P: Path, const N: usize> PathMissionBuilder<V, P, N> {
    /// The initial pose eta_0 (the vehicle starts at rest there). Default: the path's
    /// pose at t = 0.
    pub fn start(mut self, eta0: SVector<f64, N>) -> Self {
        self.start = Some(eta0);
        self
    }

    /// The current the plant feels. Default [`OceanCurrent::None`].
    pub fn current(mut self, current: OceanCurrent<N>) -> Self {
        self.current = current;
        self
    }

    /// The sample time in s (required; it must be the design's to run the mission).
    pub fn sample_time(mut self, ts: f64) -> Self {
        self.ts = Some(ts);
        self
    }

    /// The number of samples (required, at least 1).
    pub fn samples(mut self, samples: usize) -> Self {
        self.samples = Some(samples);
        self
    }

    /// How psi_d is chosen. Default [`Heading::Tangent`].
    pub fn heading(mut self, heading: Heading) -> Self {
        self.heading = heading;
        self
    }

    /// The mission.
    ///
    /// # Errors
    /// [`crate::Error::InvalidSetting`] naming `sample_time` (missing, not finite or not
    /// positive), `samples` (missing or 0, or beyond [`crate::MAX_SAMPLES`]) or
    /// `start` (not finite).
    pub fn build(self) -> Result<PathMission<V, P, N>, crate::Error> {
        let invalid = |field, value, reason| crate::Error::InvalidSetting {
            field,
            value,
            reason,
        };
        let ts = self
            .ts
            .ok_or(invalid("sample_time", f64::NAN, "is required"))?;
        if !(ts.is_finite() && ts > 0.0) {
            return Err(invalid("sample_time", ts, "must be finite and positive"));
        }
        let samples = self
            .samples
            .ok_or(invalid("samples", f64::NAN, "is required"))?;
        if samples == 0 || samples > crate::MAX_SAMPLES {
            return Err(invalid(
                "samples",
                samples as f64,
                "must be at least 1 and at most the simulator's MAX_SAMPLES",
            ));
        }
        if let Some(eta0) = &self.start
            && let Some(v) = eta0.iter().find(|v| !v.is_finite())
        {
            return Err(invalid("start", *v, "every component must be finite"));
        }
        let mut m = PathMission::from_parts(
            &self.name,
            self.vehicle,
            self.path,
            self.start.unwrap_or_else(SVector::zeros),
            self.current,
            ts,
            samples,
        );
        if self.heading != Heading::Tangent {
            m = m.with_heading(self.heading);
        }
        if self.start.is_none() {
            m.start = m.desired_pose(0);
        }
        Ok(m)
    }
}

impl<V: FossenModel<N> + Clone, P: Path, const N: usize> PathMission<V, P, N> {
    /// A mission on `path` for `vehicle` (the plant's vehicle, whose kinematics also turn
    /// the path into body velocities), named `name` in results and files; the rest by name
    /// on the builder: [`PathMissionBuilder::sample_time`] and
    /// [`PathMissionBuilder::samples`] (required), [`PathMissionBuilder::start`] (default:
    /// at rest on the path's first pose), [`PathMissionBuilder::current`] (default none),
    /// [`PathMissionBuilder::heading`] (default the path tangent).
    ///
    /// ```
    /// use dual_loop::{Mission, PathMission, Waypoints};
    /// use rov_model::{EarthCurrent, OceanCurrent, Rov5Dof};
    /// use nalgebra::{Vector3, Vector5};
    /// let survey = Waypoints::new(vec![[0.0, 0.0, 2.0], [10.0, 0.0, 2.0], [10.0, 10.0, 2.0]], 0.2, 5.0)?;
    /// let current = OceanCurrent::EarthFixed(EarthCurrent::uniform(Vector3::new(0.05, 0.0, 0.0)));
    /// let m = PathMission::builder("survey", Rov5Dof::paper(), survey)
    ///     .start(Vector5::new(0.0, 0.0, 2.0, 0.0, 0.0))  // eta_0; the vehicle at rest
    ///     .current(current)                             // the plant's current
    ///     .sample_time(0.5)                             // s, the design's
    ///     .samples(200)                                 // 100 s
    ///     .build()?;
    /// // Along the first leg: heading north (psi = 0), pure surge at the path speed.
    /// assert_eq!(m.desired_pose(10)[4], 0.0);
    /// assert!((m.desired_body_velocity(10)[0] - 0.2).abs() < 1e-9);
    /// // Without a start: at rest on the path's first pose.
    /// let line = Waypoints::new(vec![[0.0, 0.0, 2.0], [10.0, 0.0, 2.0]], 0.2, 0.0)?;
    /// let m = PathMission::builder("line", Rov5Dof::paper(), line).sample_time(0.5).samples(50).build()?;
    /// assert_eq!(m.start_pose(), m.desired_pose(0));
    /// // A missing or invalid setting is an error naming it.
    /// let line = Waypoints::new(vec![[0.0, 0.0, 2.0], [10.0, 0.0, 2.0]], 0.2, 0.0)?;
    /// assert!(PathMission::builder("line", Rov5Dof::paper(), line).samples(50).build().is_err());
    /// # Ok::<(), dual_loop::Error>(())
    /// ```
    pub fn builder(name: &str, vehicle: V, path: P) -> PathMissionBuilder<V, P, N> {
        PathMissionBuilder {
            name: name.to_string(),
            vehicle,
            path,
            start: None,
            current: OceanCurrent::None,
            ts: None,
            samples: None,
            heading: Heading::Tangent,
        }
    }

    /// A mission with the path-tangent heading from seven positional arguments.
    #[deprecated(
        since = "0.1.0",
        note = "name the settings: PathMission::builder(name, vehicle, path).start(eta0)\
                .current(current).sample_time(ts).samples(n).build()"
    )]
    pub fn new(
        name: &str,
        vehicle: V,
        path: P,
        start: SVector<f64, N>,
        current: OceanCurrent<N>,
        ts: f64,
        samples: usize,
    ) -> Self {
        Self::from_parts(name, vehicle, path, start, current, ts, samples)
    }

    /// The mission with the path-tangent heading; the reference is prepared for `samples`
    /// plus [`PREVIEW_SAMPLES`] samples of preview.
    fn from_parts(
        name: &str,
        vehicle: V,
        path: P,
        start: SVector<f64, N>,
        current: OceanCurrent<N>,
        ts: f64,
        samples: usize,
    ) -> Self {
        let heading = Heading::Tangent;
        let psi_table = heading_table(&path, heading, ts, samples + PREVIEW_SAMPLES);
        Self {
            name: name.to_string(),
            vehicle,
            path,
            heading,
            start,
            current,
            ts,
            samples,
            psi_table,
            schedule: Vec::new(),
        }
    }

    /// Uses another heading rule (and drops a heading schedule).
    pub fn with_heading(mut self, heading: Heading) -> Self {
        self.heading = heading;
        self.schedule.clear();
        self.psi_table = heading_table(&self.path, heading, self.ts, self.psi_table.len());
        self
    }

    /// Follows a heading schedule instead of the heading rule: psi_d(t) interpolated
    /// linearly between the `(t, psi)` points (s, rad, unwrapped as given), held before
    /// the first and after the last. E.g. a survey line flown crabbing at a fixed angle,
    /// then a turn on the spot: `[(0.0, 0.0), (100.0, 0.0), (130.0, FRAC_PI_2)]`.
    ///
    /// ```
    /// use dual_loop::{Mission, PathMission, Waypoints};
    /// use rov_model::{OceanCurrent, Rov5Dof};
    /// use nalgebra::Vector5;
    /// let line = Waypoints::new(vec![[0.0, 0.0, 2.0], [10.0, 0.0, 2.0]], 0.1, 0.0)?;
    /// let m = PathMission::builder("line", Rov5Dof::paper(), line)
    ///     .start(Vector5::new(0.0, 0.0, 2.0, 0.0, 0.0))
    ///     .sample_time(0.5)
    ///     .samples(200)
    ///     .build()?
    ///     .with_heading_schedule(vec![(0.0, 0.0), (20.0, 0.0), (40.0, 1.0)])?;
    /// assert_eq!(m.desired_pose(60)[4], 0.5);   // t = 30 s: half-way through the turn
    /// assert!((m.desired_body_velocity(60)[4] - 0.05).abs() < 1e-12); // 1 rad over 20 s
    /// # Ok::<(), dual_loop::Error>(())
    /// ```
    ///
    /// # Errors
    /// [`crate::Error::Size`] for no point; [`crate::Error::InvalidSetting`] for a
    /// non-finite point or times that do not increase.
    pub fn with_heading_schedule(mut self, points: Vec<(f64, f64)>) -> Result<Self, crate::Error> {
        if points.is_empty() {
            return Err(crate::Error::Size {
                what: "heading schedule points",
                expected: 1,
                got: 0,
            });
        }
        if let Some(&(t, psi)) = points
            .iter()
            .find(|(t, p)| !(t.is_finite() && p.is_finite()))
        {
            return Err(crate::Error::InvalidSetting {
                field: "heading schedule",
                value: if t.is_finite() { psi } else { t },
                reason: "every (t, psi) must be finite",
            });
        }
        if let Some(w) = points.windows(2).find(|w| w[1].0 <= w[0].0) {
            return Err(crate::Error::InvalidSetting {
                field: "heading schedule",
                value: w[1].0,
                reason: "the times must increase strictly",
            });
        }
        self.schedule = points;
        let n = self.psi_table.len();
        self.psi_table = (0..n)
            .map(|k| schedule_at(&self.schedule, k as f64 * self.ts).0)
            .collect();
        Ok(self)
    }

    /// Desired yaw at sample k from the table, continued beyond it by the local rate.
    fn psi_at(&self, k: usize) -> f64 {
        match self.psi_table.get(k) {
            Some(p) => *p,
            None => {
                let last = self.psi_table.len() - 1;
                let t_last = last as f64 * self.ts;
                self.psi_table[last] + (k - last) as f64 * self.ts * self.heading_rate(t_last)
            }
        }
    }

    fn heading_rate(&self, t: f64) -> f64 {
        if !self.schedule.is_empty() {
            return schedule_at(&self.schedule, t).1;
        }
        match self.heading {
            Heading::Tangent => tangent_rate(self.path.velocity(t), self.path.acceleration(t)),
            Heading::Constant(_) => 0.0,
        }
    }

    /// Desired position at sample k.
    pub fn position(&self, k: usize) -> [f64; 3] {
        self.path.position(k as f64 * self.ts)
    }

    /// Desired pose rate at sample k (earth frame).
    pub fn pose_rate(&self, k: usize) -> SVector<f64, N> {
        let t = k as f64 * self.ts;
        pose_of(
            &self.vehicle.dofs(),
            self.path.velocity(t),
            self.heading_rate(t),
        )
    }
}

impl<V: FossenModel<N> + Clone, P: Path, const N: usize> Mission<N> for PathMission<V, P, N> {
    type Vehicle = V;
    fn name(&self) -> &str {
        &self.name
    }
    fn plant_vehicle(&self) -> V {
        self.vehicle.clone()
    }
    fn plant_current(&self) -> OceanCurrent<N> {
        self.current.clone()
    }
    fn start_pose(&self) -> SVector<f64, N> {
        self.start
    }
    fn sample_time(&self) -> f64 {
        self.ts
    }
    fn sample_count(&self) -> usize {
        self.samples
    }
    fn desired_pose(&self, k: usize) -> SVector<f64, N> {
        pose_of(&self.vehicle.dofs(), self.position(k), self.psi_at(k))
    }
    fn desired_body_velocity(&self, k: usize) -> SVector<f64, N> {
        body_velocity(&self.vehicle, &self.desired_pose(k), &self.pose_rate(k))
    }
    fn reference_at(&self, k: usize) -> Result<(SVector<f64, N>, SVector<f64, N>), String> {
        let (eta, rate) = (self.desired_pose(k), self.pose_rate(k));
        finite_reference(eta, rate).map_err(|e| format!("{e} (from the path)"))?;
        let nu = try_body_velocity(&self.vehicle, &eta, &rate)?;
        finite_reference(eta, nu)
    }
}

/// The pose (or pose rate) of a vehicle with `dofs` at NED position `p` and heading `psi`
/// (or their rates): `p` on the translations, `psi` on the yaw, every other angle 0.
fn pose_of<const N: usize>(dofs: &DofSet<N>, p: [f64; 3], psi: f64) -> SVector<f64, N> {
    let mut eta = SVector::<f64, N>::zeros();
    dofs.set_position(eta.as_mut_slice(), p);
    if let Some(h) = dofs.heading() {
        eta[h] = psi;
    }
    eta
}

/// A reference pose and body velocity, refused when either is not finite.
fn finite_reference<const N: usize>(
    eta: SVector<f64, N>,
    nu: SVector<f64, N>,
) -> Result<(SVector<f64, N>, SVector<f64, N>), String> {
    if let Some(i) = eta.iter().position(|v| !v.is_finite()) {
        return Err(format!("desired pose component {i} is {}", eta[i]));
    }
    if let Some(i) = nu.iter().position(|v| !v.is_finite()) {
        return Err(format!("desired body velocity component {i} is {}", nu[i]));
    }
    Ok((eta, nu))
}

/// The body velocity J(eta)^-1 eta_dot of a reference pose and its rate, or why it does
/// not exist.
fn try_body_velocity<V: FossenModel<N>, const N: usize>(
    vehicle: &V,
    eta: &SVector<f64, N>,
    eta_dot: &SVector<f64, N>,
) -> Result<SVector<f64, N>, String> {
    // The vehicle's own inverse (a closed form for the shipped ROVs, an LU inverse by
    // default): this runs for every previewed sample of every control step.
    vehicle.body_velocity(eta, eta_dot).map_err(|e| match e {
        control_core::Error::Singular { .. } => {
            "J(eta_d) is singular: no body velocity gives eta_d_dot".to_string()
        }
        e => format!("the kinematics J(eta_d) failed: {e}"),
    })
}

/// [`try_body_velocity`], NaN where it does not exist (never a stand-in such as the
/// identity: [`Mission::reference_at`] gives the cause, and a NaN reaches no controller
/// unnoticed).
fn body_velocity<V: FossenModel<N>, const N: usize>(
    vehicle: &V,
    eta: &SVector<f64, N>,
    eta_dot: &SVector<f64, N>,
) -> SVector<f64, N> {
    try_body_velocity(vehicle, eta, eta_dot).unwrap_or_else(|_| SVector::repeat(f64::NAN))
}

/// Random helix missions for the DNN's training data ("random and typical trajectories",
/// Sec. 3.1.1 of the paper): helix amplitudes, frequencies and climb rates drawn uniformly
/// from the ranges, the start offset from the path's start in position and angles (on the
/// vehicle's own DOFs: a surface vessel gets no depth offset and no climb), and an
/// earth-fixed uniform current of random direction. Seeded: the same seed gives the same
/// missions. `Default` suits a vehicle of a few metres' scale at about 0.1 m/s.
///
/// ```
/// use dual_loop::HelixSampler;
/// use rov_model::Rov5Dof;
/// // Ten training missions of 200 samples in still water, seeded.
/// let sampler = HelixSampler { samples: 200, current_speed: 0.0, ..Default::default() };
/// let missions = sampler.missions(&Rov5Dof::paper(), 10, 42);
/// assert_eq!(missions.len(), 10);
/// assert_eq!(missions, sampler.missions(&Rov5Dof::paper(), 10, 42)); // the same seed, the same missions
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct HelixSampler {
    /// Range of the amplitudes ax, ay, m. Default (1.5, 4.0).
    pub amplitude: (f64, f64),
    /// Range of the frequencies wx, wy, rad/s. Default (0.02, 0.06).
    pub frequency: (f64, f64),
    /// Range of the climb rate vz, m/s. Default (-0.03, 0.03).
    pub climb_rate: (f64, f64),
    /// Largest horizontal start offset per axis, m. Default 1.
    pub position_offset: f64,
    /// Largest vertical start offset, m. Default 0.5.
    pub depth_offset: f64,
    /// Largest start offset of every angle (yaw, and roll/pitch on vehicles that have
    /// them, at a third of it), rad. Default 0.8.
    pub angle_offset: f64,
    /// Largest horizontal current speed per axis, m/s (0: still water). Default 0.08.
    pub current_speed: f64,
    /// Samples per mission. Default 300.
    pub samples: usize,
    /// Sample time, s. Default 0.5.
    pub sample_time: f64,
}

impl Default for HelixSampler {
    fn default() -> Self {
        Self {
            amplitude: (1.5, 4.0),
            frequency: (0.02, 0.06),
            climb_rate: (-0.03, 0.03),
            position_offset: 1.0,
            depth_offset: 0.5,
            angle_offset: 0.8,
            current_speed: 0.08,
            samples: 300,
            sample_time: 0.5,
        }
    }
}

impl HelixSampler {
    /// `count` missions for `vehicle` from `seed`, named `random0`, `random1`, ...
    ///
    /// ```
    /// use dual_loop::{HelixSampler, Mission};
    /// use rov_model::Rov5Dof;
    /// let sampler = HelixSampler { samples: 100, ..Default::default() };
    /// let a = sampler.missions(&Rov5Dof::paper(), 3, 42);
    /// assert_eq!(a.len(), 3);
    /// assert_eq!(a[2].name(), "random2");
    /// // The same seed gives the same missions; another seed, others.
    /// assert_eq!(a, sampler.missions(&Rov5Dof::paper(), 3, 42));
    /// assert_ne!(a, sampler.missions(&Rov5Dof::paper(), 3, 43));
    /// // Each starts off its path and is sampled as asked.
    /// assert_eq!(a[0].sample_count(), 100);
    /// assert!((a[0].start_pose() - a[0].desired_pose(0)).norm() > 0.0);
    /// ```
    pub fn missions<V: FossenModel<N> + Clone, const N: usize>(
        &self,
        vehicle: &V,
        count: usize,
        seed: u64,
    ) -> Vec<HelixMission<V, N>> {
        let mut rng = control_core::rng::SplitMix64::new(seed);
        let mut draw = |(a, b): (f64, f64)| rng.uniform_in(a, b);
        (0..count)
            .map(|i| {
                let helix = Helix {
                    ax: draw(self.amplitude),
                    wx: draw(self.frequency),
                    ay: draw(self.amplitude),
                    wy: draw(self.frequency),
                    vz: draw(self.climb_rate),
                };
                let p = helix.position(0.0);
                let (dp, dz, da) = (self.position_offset, self.depth_offset, self.angle_offset);
                // The three position offsets are drawn whatever the vehicle (a surface
                // vessel's depth offset is dropped), then one per angle in the vehicle's
                // order: the same sequence as before DOFs were declared, for 4-6 DOFs.
                let offset = [draw((-dp, dp)), draw((-dp, dp)), draw((-dz, dz))];
                let dofs = vehicle.dofs();
                let mut start = SVector::<f64, N>::zeros();
                dofs.set_position(start.as_mut_slice(), [0, 1, 2].map(|c| p[c] + offset[c]));
                for a in dofs.angular() {
                    let lim = if dofs.get(a) == control_core::Dof::Yaw {
                        da
                    } else {
                        da / 3.0
                    };
                    start[a] = draw((-lim, lim));
                }
                let c = self.current_speed;
                let current = if c > 0.0 {
                    OceanCurrent::EarthFixed(rov_model::EarthCurrent::uniform(
                        nalgebra::Vector3::new(draw((-c, c)), draw((-c, c)), 0.0),
                    ))
                } else {
                    OceanCurrent::None
                };
                PathMission::from_parts(
                    &format!("random{i}"),
                    vehicle.clone(),
                    helix,
                    start,
                    current,
                    self.sample_time,
                    self.samples,
                )
            })
            .collect()
    }
}

/// One set point of a [`StationKeeping`] mission: where to go, which way to face, how
/// long the move takes and how long to hold there.
///
/// ```
/// use dual_loop::Setpoint;
/// // 5 m north and 2 m down, facing east, reached in 40 s, held for 60 s.
/// let p = Setpoint { position: [5.0, 0.0, 2.0], heading: std::f64::consts::FRAC_PI_2, move_time: 40.0, hold_time: 60.0 };
/// assert_eq!(p.move_time + p.hold_time, 100.0);
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Setpoint {
    /// NED position, m (a translation the vehicle does not have is ignored: a surface
    /// vessel holds x and y).
    pub position: [f64; 3],
    /// Heading psi, rad (for a vehicle with yaw). The move turns the shorter way.
    pub heading: f64,
    /// Duration of the move from the previous set point (or the start), s (> 0).
    pub move_time: f64,
    /// Dwell at the set point after arriving, s (>= 0).
    pub hold_time: f64,
}

/// A station-keeping (dynamic-positioning) task: a sequence of set points, each reached by
/// a smooth move (position and heading along a C1 smoothstep 3 s^2 - 2 s^3, at rest at both
/// ends) and then held for its dwell time; the classic DP "box" is four set points at the
/// corners of a square with a heading turn at each. After the last hold the last set point
/// is held. Implements [`Mission`] for any vehicle: positions land on the vehicle's
/// translations and the heading on its yaw, every other angle is zero.
///
/// ```
/// use dual_loop::{Mission, Setpoint, StationKeeping};
/// use rov_model::{OceanCurrent, Rov5Dof};
/// use nalgebra::Vector5;
/// use std::f64::consts::FRAC_PI_2;
/// let corner = |x: f64, y: f64, psi: f64| Setpoint { position: [x, y, 2.0], heading: psi, move_time: 20.0, hold_time: 30.0 };
/// let dp = StationKeeping::builder("box", Rov5Dof::paper(), vec![corner(4.0, 0.0, 0.0), corner(4.0, 4.0, FRAC_PI_2)])
///     .start(Vector5::new(0.0, 0.0, 2.0, 0.0, 0.0))
///     .sample_time(0.5)
///     .build()?;
/// assert_eq!(dp.sample_count(), 200);                 // 2 x (20 + 30) s at 0.5 s
/// assert_eq!(dp.desired_pose(60)[0], 4.0);            // t = 30 s: holding the first corner
/// assert_eq!(dp.hold_windows()[1], (70.0, 100.0));    // the second hold, s
/// # Ok::<(), dual_loop::Error>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct StationKeeping<V, const N: usize> {
    /// Short name used in file names.
    pub name: String,
    /// The plant's vehicle (and the reference's kinematics).
    pub vehicle: V,
    /// Initial pose (the vehicle starts at rest; the first move starts here).
    pub start: SVector<f64, N>,
    /// The plant's current.
    pub current: OceanCurrent<N>,
    /// Sample time, s.
    pub ts: f64,
    /// Number of samples (the moves and holds, rounded up to whole samples).
    pub samples: usize,
    legs: Vec<Leg>,
}

/// A move from `from` to `to` over [t0, t0 + move_time], then a hold until `t_end`.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Leg {
    from: ([f64; 3], f64),
    to: ([f64; 3], f64),
    t0: f64,
    move_time: f64,
    t_end: f64,
}

/// The settings of a [`StationKeeping`] mission by name ([`StationKeeping::builder`]).
#[derive(Debug, Clone, PartialEq)]
#[must_use = "a builder does nothing until `build`"]
pub struct StationKeepingBuilder<V, const N: usize> {
    name: String,
    vehicle: V,
    setpoints: Vec<Setpoint>,
    start: Option<SVector<f64, N>>,
    current: OceanCurrent<N>,
    ts: Option<f64>,
}

impl<V: FossenModel<N> + Clone, const N: usize> StationKeepingBuilder<V, N> {
    /// The initial pose eta_0 (the vehicle at rest there). Default: the first set point's
    /// position and heading.
    pub fn start(mut self, eta0: SVector<f64, N>) -> Self {
        self.start = Some(eta0);
        self
    }

    /// The current the plant feels. Default [`OceanCurrent::None`].
    pub fn current(mut self, current: OceanCurrent<N>) -> Self {
        self.current = current;
        self
    }

    /// The sample time in s (required; it must be the design's to run the mission).
    pub fn sample_time(mut self, ts: f64) -> Self {
        self.ts = Some(ts);
        self
    }

    /// The mission.
    ///
    /// # Errors
    /// [`crate::Error::Size`] for no set points; [`crate::Error::InvalidSetting`] for a
    /// missing sample time, a non-finite position, heading or start, a move time that is
    /// not finite and > 0, a negative or non-finite hold time, or a sample time that is not
    /// finite and > 0 (each naming its field).
    pub fn build(self) -> Result<StationKeeping<V, N>, crate::Error> {
        let ts = self.ts.ok_or(crate::Error::InvalidSetting {
            field: "sample_time",
            value: f64::NAN,
            reason: "is required",
        })?;
        let start = match (self.start, self.setpoints.first()) {
            (Some(eta0), _) => eta0,
            (None, Some(sp)) => pose_of(&self.vehicle.dofs(), sp.position, sp.heading),
            (None, None) => SVector::zeros(), // refused below: no set point
        };
        StationKeeping::from_parts(
            &self.name,
            self.vehicle,
            start,
            self.setpoints,
            self.current,
            ts,
        )
    }
}

impl<V: FossenModel<N> + Clone, const N: usize> StationKeeping<V, N> {
    /// A station-keeping mission through `setpoints` for `vehicle` (the plant's), named
    /// `name`; the rest by name on the builder: [`StationKeepingBuilder::sample_time`]
    /// (required), [`StationKeepingBuilder::start`] (default: at rest on the first set
    /// point), [`StationKeepingBuilder::current`] (default none).
    ///
    /// ```
    /// use dual_loop::{Mission, Setpoint, StationKeeping};
    /// use rov_model::{EarthCurrent, OceanCurrent, Rov5Dof};
    /// use nalgebra::{Vector3, Vector5};
    /// let hold = |x: f64| Setpoint { position: [x, 0.0, 2.0], heading: 0.0, move_time: 20.0, hold_time: 30.0 };
    /// let dp = StationKeeping::builder("hold", Rov5Dof::paper(), vec![hold(0.0), hold(3.0)])
    ///     .current(OceanCurrent::EarthFixed(EarthCurrent::uniform(Vector3::new(0.05, 0.0, 0.0))))
    ///     .sample_time(0.5)
    ///     .build()?;
    /// // Starting at rest on the first set point (the default start).
    /// assert_eq!(dp.start_pose(), Vector5::new(0.0, 0.0, 2.0, 0.0, 0.0));
    /// assert_eq!(dp.sample_count(), 200);
    /// # Ok::<(), dual_loop::Error>(())
    /// ```
    pub fn builder(
        name: &str,
        vehicle: V,
        setpoints: Vec<Setpoint>,
    ) -> StationKeepingBuilder<V, N> {
        StationKeepingBuilder {
            name: name.to_string(),
            vehicle,
            setpoints,
            start: None,
            current: OceanCurrent::None,
            ts: None,
        }
    }

    /// The mission through `setpoints` from `start`, sampled every `ts` seconds.
    ///
    /// # Errors
    /// As [`StationKeepingBuilder::build`].
    #[deprecated(
        since = "0.1.0",
        note = "name the settings: StationKeeping::builder(name, vehicle, setpoints)\
                .start(eta0).current(current).sample_time(ts).build()"
    )]
    pub fn new(
        name: &str,
        vehicle: V,
        start: SVector<f64, N>,
        setpoints: Vec<Setpoint>,
        current: OceanCurrent<N>,
        ts: f64,
    ) -> Result<Self, crate::Error> {
        Self::from_parts(name, vehicle, start, setpoints, current, ts)
    }

    /// The mission, checked (see [`StationKeepingBuilder::build`]).
    fn from_parts(
        name: &str,
        vehicle: V,
        start: SVector<f64, N>,
        setpoints: Vec<Setpoint>,
        current: OceanCurrent<N>,
        ts: f64,
    ) -> Result<Self, crate::Error> {
        let bad = |field, value, reason| crate::Error::InvalidSetting {
            field,
            value,
            reason,
        };
        if setpoints.is_empty() {
            return Err(crate::Error::Size {
                what: "station-keeping set points",
                expected: 1,
                got: 0,
            });
        }
        if !(ts.is_finite() && ts > 0.0) {
            return Err(bad("sample_time", ts, "must be finite and > 0"));
        }
        if let Some(v) = start.iter().find(|v| !v.is_finite()) {
            return Err(bad("start", *v, "must be finite"));
        }
        let dofs = vehicle.dofs();
        let mut from = (
            dofs.position(start.as_slice()),
            dofs.heading().map_or(0.0, |h| start[h]),
        );
        let mut t0 = 0.0;
        let mut legs = Vec::with_capacity(setpoints.len());
        for sp in &setpoints {
            if let Some(v) = sp.position.iter().find(|v| !v.is_finite()) {
                return Err(bad("setpoint.position", *v, "must be finite"));
            }
            if !sp.heading.is_finite() {
                return Err(bad("setpoint.heading", sp.heading, "must be finite"));
            }
            if !(sp.move_time.is_finite() && sp.move_time > 0.0) {
                return Err(bad(
                    "setpoint.move_time",
                    sp.move_time,
                    "must be finite and > 0",
                ));
            }
            if !(sp.hold_time.is_finite() && sp.hold_time >= 0.0) {
                return Err(bad(
                    "setpoint.hold_time",
                    sp.hold_time,
                    "must be finite and >= 0",
                ));
            }
            // The heading turns the shorter way; the reference stays unwrapped.
            let psi = from.1 + rov_model::wrap_angle(sp.heading - from.1);
            // A translation the vehicle lacks is not represented (0 for a vessel's z).
            let to = dofs.position(pose_of(&dofs, sp.position, psi).as_slice());
            let t_end = t0 + sp.move_time + sp.hold_time;
            legs.push(Leg {
                from,
                to: (to, psi),
                t0,
                move_time: sp.move_time,
                t_end,
            });
            from = (to, psi);
            t0 = t_end;
        }
        let samples = (t0 / ts - 1e-9).ceil().max(1.0) as usize;
        Ok(Self {
            name: name.to_string(),
            vehicle,
            start,
            current,
            ts,
            samples,
            legs,
        })
    }

    /// The holds as time windows [arrival, departure), s: the steady windows for the
    /// metrics ([`crate::MissionResult::stats`]).
    pub fn hold_windows(&self) -> Vec<(f64, f64)> {
        self.legs
            .iter()
            .map(|l| (l.t0 + l.move_time, l.t_end))
            .collect()
    }

    /// Desired position, heading, and their rates at time t.
    fn at(&self, t: f64) -> ([f64; 3], f64, [f64; 3], f64) {
        let i = self.legs.partition_point(|l| l.t_end <= t);
        let Some(leg) = self.legs.get(i) else {
            let last = self.legs[self.legs.len() - 1];
            return (last.to.0, last.to.1, [0.0; 3], 0.0);
        };
        let tau = ((t - leg.t0) / leg.move_time).clamp(0.0, 1.0);
        let s = tau * tau * (3.0 - 2.0 * tau);
        let ds = 6.0 * tau * (1.0 - tau) / leg.move_time;
        let (p0, psi0) = leg.from;
        let (p1, psi1) = leg.to;
        let p = [0, 1, 2].map(|c| p0[c] + s * (p1[c] - p0[c]));
        let v = [0, 1, 2].map(|c| ds * (p1[c] - p0[c]));
        (p, psi0 + s * (psi1 - psi0), v, ds * (psi1 - psi0))
    }
}

impl<V: FossenModel<N> + Clone, const N: usize> Mission<N> for StationKeeping<V, N> {
    type Vehicle = V;
    fn name(&self) -> &str {
        &self.name
    }
    fn plant_vehicle(&self) -> V {
        self.vehicle.clone()
    }
    fn plant_current(&self) -> OceanCurrent<N> {
        self.current.clone()
    }
    fn start_pose(&self) -> SVector<f64, N> {
        self.start
    }
    fn sample_time(&self) -> f64 {
        self.ts
    }
    fn sample_count(&self) -> usize {
        self.samples
    }
    fn desired_pose(&self, k: usize) -> SVector<f64, N> {
        let (p, psi, _, _) = self.at(k as f64 * self.ts);
        pose_of(&self.vehicle.dofs(), p, psi)
    }
    fn desired_body_velocity(&self, k: usize) -> SVector<f64, N> {
        let dofs = self.vehicle.dofs();
        let (p, psi, v, r) = self.at(k as f64 * self.ts);
        body_velocity(
            &self.vehicle,
            &pose_of(&dofs, p, psi),
            &pose_of(&dofs, v, r),
        )
    }
    fn reference_at(&self, k: usize) -> Result<(SVector<f64, N>, SVector<f64, N>), String> {
        let dofs = self.vehicle.dofs();
        let (p, psi, v, r) = self.at(k as f64 * self.ts);
        let (eta, rate) = (pose_of(&dofs, p, psi), pose_of(&dofs, v, r));
        finite_reference(eta, rate).map_err(|e| format!("{e} (from the set points)"))?;
        let nu = try_body_velocity(&self.vehicle, &eta, &rate)?;
        finite_reference(eta, nu)
    }
}
