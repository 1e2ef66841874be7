//! The paper's reference trajectories and scenarios (Sec. 4, eq. 39-42).

use crate::vehicle::Mission;
use nalgebra::{Matrix5, SMatrix, SVector, Vector5};
use rov_model::{FossenModel, OceanCurrent, Rov5Dof};

/// A helix xi = ax sin(wx t), eta = ay cos(wy t), zeta = -vz t (eq. 39, 40).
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
    /// Descent rate, m/s (zeta = -vz t).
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
        let v = self.velocity(t);
        v[1].atan2(v[0])
    }

    /// Its rate (xi_dot eta_ddot - eta_dot xi_ddot) / (xi_dot^2 + eta_dot^2).
    pub fn tangent_rate(&self, t: f64) -> f64 {
        let v = self.velocity(t);
        let a = self.acceleration(t);
        let d = v[0] * v[0] + v[1] * v[1];
        if d < 1e-12 {
            0.0
        } else {
            (v[0] * a[1] - v[1] * a[0]) / d
        }
    }
}

/// How the desired yaw is chosen (interpretation.md).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum Heading {
    /// psi_d = path tangent, unwrapped (the default).
    #[default]
    Tangent,
    /// psi_d constant.
    Constant(f64),
}

/// Input disturbances of Sec. 4.2.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DisturbanceKind {
    /// Sec. 4.2.1.
    None,
    /// Eq. 41: 40 N * randn on the three force axes (body X, Y, Z), redrawn every sample.
    GaussianNoise {
        /// Seed of the noise sequence.
        seed: u64,
    },
    /// Eq. 42: the body-frame ocean current on the relative velocity.
    OceanCurrent,
}

/// A tracking scenario: reference, start, disturbance, vehicle and the sample grid.
#[derive(Debug, Clone, PartialEq)]
pub struct Scenario {
    /// Short name used in file names.
    pub name: String,
    /// The reference path.
    pub helix: Helix,
    /// How psi_d is chosen.
    pub heading: Heading,
    /// Initial pose (nu0 = 0).
    pub start: Vector5<f64>,
    /// Disturbance.
    pub disturbance: DisturbanceKind,
    /// Sec. 4.2.4's centre-of-mass shift (plant and controller models).
    pub com_shift: bool,
    /// Sample time, s.
    pub ts: f64,
    /// Number of samples.
    pub samples: usize,
    psi_table: Vec<f64>,
}

impl Scenario {
    /// A scenario; `extra` samples of reference are prepared beyond the run for horizons.
    pub fn new(
        name: &str,
        helix: Helix,
        start: Vector5<f64>,
        disturbance: DisturbanceKind,
        com_shift: bool,
        samples: usize,
    ) -> Self {
        let ts = 0.5;
        let mut s = Self {
            name: name.to_string(),
            helix,
            heading: Heading::Tangent,
            start,
            disturbance,
            com_shift,
            ts,
            samples,
            psi_table: Vec::new(),
        };
        s.build_table(samples + 64);
        s
    }

    /// Sec. 4.2 (eq. 40 from [-1, 7, 0, 0, 0], 400 s) with the given disturbance.
    pub fn sec42(disturbance: DisturbanceKind) -> Self {
        let name = match disturbance {
            DisturbanceKind::None => "no_disturbance",
            DisturbanceKind::GaussianNoise { .. } => "gaussian_noise",
            DisturbanceKind::OceanCurrent => "ocean_current",
        };
        Self::new(
            name,
            Helix::eq40(),
            Vector5::new(-1.0, 7.0, 0.0, 0.0, 0.0),
            disturbance,
            false,
            800,
        )
    }

    /// Sec. 4.1: eq. 39 from start x1..x4 (index 0..3).
    pub fn sec41(start: usize) -> Option<Self> {
        let starts = [
            [0.0, 4.0, 0.0],
            [1.0, 4.0, 0.0],
            [0.0, 4.0, -1.0],
            [0.0, 4.0, 2.0],
        ];
        let p = starts.get(start)?;
        Some(Self::new(
            &format!("x{}", start + 1),
            Helix::eq39(),
            Vector5::new(p[0], p[1], p[2], 0.0, 0.0),
            DisturbanceKind::None,
            false,
            800,
        ))
    }

    /// Sec. 4.2.4: eq. 40, no disturbance, with or without the centre-of-mass shift.
    pub fn sec424(shift: bool) -> Self {
        Self::new(
            if shift { "com_shift" } else { "no_com_shift" },
            Helix::eq40(),
            Vector5::new(-1.0, 7.0, 0.0, 0.0, 0.0),
            DisturbanceKind::None,
            shift,
            800,
        )
    }

    /// A scenario by name: `no_disturbance`, `gaussian_noise`, `ocean_current` (Sec. 4.2),
    /// `x1`..`x4` (Sec. 4.1), `no_com_shift`, `com_shift` (Sec. 4.2.4).
    ///
    /// # Errors
    /// [`crate::PaperError::UnknownScenario`] for any other name.
    pub fn by_name(name: &str) -> Result<Self, crate::PaperError> {
        Ok(match name {
            "no_disturbance" => Self::sec42(DisturbanceKind::None),
            "gaussian_noise" => Self::sec42(DisturbanceKind::GaussianNoise { seed: 41 }),
            "ocean_current" => Self::sec42(DisturbanceKind::OceanCurrent),
            "x1" | "x2" | "x3" | "x4" => {
                Self::sec41(name[1..].parse::<usize>().unwrap_or(1) - 1)
                    .ok_or_else(|| crate::PaperError::UnknownScenario(name.to_string()))?
            }
            "no_com_shift" => Self::sec424(false),
            "com_shift" => Self::sec424(true),
            _ => return Err(crate::PaperError::UnknownScenario(name.to_string())),
        })
    }

    /// Uses a constant heading instead of the tangent.
    pub fn with_heading(mut self, heading: Heading) -> Self {
        self.heading = heading;
        let n = self.psi_table.len();
        self.build_table(n);
        self
    }

    fn build_table(&mut self, n: usize) {
        self.psi_table = heading_table(&self.helix, self.heading, self.ts, n);
    }

    /// The vehicle (with or without the centre-of-mass shift).
    pub fn vehicle(&self) -> Rov5Dof {
        if self.com_shift {
            Rov5Dof::paper_com_shift()
        } else {
            Rov5Dof::paper()
        }
    }

    /// The plant's current.
    pub fn current(&self) -> OceanCurrent<5> {
        match self.disturbance {
            DisturbanceKind::OceanCurrent => OceanCurrent::paper_eq42(),
            _ => OceanCurrent::None,
        }
    }

    /// Desired pose at sample k: [xi_d, eta_d, zeta_d, theta_d = 0, psi_d] (psi_d unwrapped).
    pub fn pose(&self, k: usize) -> Vector5<f64> {
        let t = k as f64 * self.ts;
        let p = self.helix.position(t);
        let psi = self.psi_at(k);
        Vector5::new(p[0], p[1], p[2], 0.0, psi)
    }

    fn psi_at(&self, k: usize) -> f64 {
        heading_at(&self.psi_table, &self.helix, self.heading, self.ts, k)
    }

    fn rate(&self, t: f64) -> f64 {
        heading_rate(&self.helix, self.heading, t)
    }

    /// Desired pose rate at sample k.
    pub fn pose_rate(&self, k: usize) -> Vector5<f64> {
        let t = k as f64 * self.ts;
        let v = self.helix.velocity(t);
        Vector5::new(v[0], v[1], v[2], 0.0, self.rate(t))
    }

    /// Desired body velocity nu_ref = J(eta_d)^-1 eta_dot_d at sample k.
    pub fn body_velocity(&self, k: usize) -> Vector5<f64> {
        let eta = self.pose(k);
        let j = self
            .vehicle()
            .kinematics(&eta)
            .unwrap_or_else(|_| Matrix5::identity());
        j.try_inverse().unwrap_or_else(Matrix5::identity) * self.pose_rate(k)
    }

    /// Desired position at sample k.
    pub fn position(&self, k: usize) -> [f64; 3] {
        self.helix.position(k as f64 * self.ts)
    }
}

/// The desired yaw over n samples: the path tangent unwrapped (or the constant heading).
fn heading_table(helix: &Helix, heading: Heading, ts: f64, n: usize) -> Vec<f64> {
    let mut table = Vec::with_capacity(n);
    let mut prev: Option<f64> = None;
    for k in 0..n {
        let t = k as f64 * ts;
        let psi = match heading {
            Heading::Constant(p) => p,
            Heading::Tangent => {
                let raw = helix.tangent(t);
                match prev {
                    None => raw,
                    Some(p) => {
                        raw + 2.0
                            * core::f64::consts::PI
                            * ((p - raw) / (2.0 * core::f64::consts::PI)).round()
                    }
                }
            }
        };
        prev = Some(psi);
        table.push(psi);
    }
    table
}

/// The desired yaw rate at t.
fn heading_rate(helix: &Helix, heading: Heading, t: f64) -> f64 {
    match heading {
        Heading::Tangent => helix.tangent_rate(t),
        Heading::Constant(_) => 0.0,
    }
}

/// The desired yaw at sample k from the table, continued beyond it by the local rate.
fn heading_at(table: &[f64], helix: &Helix, heading: Heading, ts: f64, k: usize) -> f64 {
    match table.get(k) {
        Some(p) => *p,
        None => {
            let last = table.len() - 1;
            let t_last = last as f64 * ts;
            table[last] + (k - last) as f64 * ts * heading_rate(helix, heading, t_last)
        }
    }
}

impl Mission<5> for Scenario {
    type Vehicle = Rov5Dof;
    fn name(&self) -> &str {
        &self.name
    }
    fn plant_vehicle(&self) -> Rov5Dof {
        self.vehicle()
    }
    fn plant_current(&self) -> OceanCurrent<5> {
        self.current()
    }
    fn start_pose(&self) -> Vector5<f64> {
        self.start
    }
    fn sample_time(&self) -> f64 {
        self.ts
    }
    fn sample_count(&self) -> usize {
        self.samples
    }
    fn desired_pose(&self, k: usize) -> Vector5<f64> {
        self.pose(k)
    }
    fn desired_body_velocity(&self, k: usize) -> Vector5<f64> {
        self.body_velocity(k)
    }
}

/// A helix-tracking task for any vehicle with N >= 4 DOFs in Fossen's ordering: positions
/// from the helix, yaw from the heading rule (last component), every other angle zero.
#[derive(Debug, Clone, PartialEq)]
pub struct HelixMission<V, const N: usize> {
    /// Short name used in file names.
    pub name: String,
    /// The plant's vehicle (and the reference's kinematics).
    pub vehicle: V,
    /// The reference path.
    pub helix: Helix,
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
}

impl<V: FossenModel<N> + Clone, const N: usize> HelixMission<V, N> {
    /// A mission with the path-tangent heading; the reference is prepared for `samples`
    /// plus 64 samples of preview.
    pub fn new(
        name: &str,
        vehicle: V,
        helix: Helix,
        start: SVector<f64, N>,
        current: OceanCurrent<N>,
        ts: f64,
        samples: usize,
    ) -> Self {
        let heading = Heading::Tangent;
        Self {
            name: name.to_string(),
            vehicle,
            helix,
            heading,
            start,
            current,
            ts,
            samples,
            psi_table: heading_table(&helix, heading, ts, samples + 64),
        }
    }

    /// Uses another heading rule.
    pub fn with_heading(mut self, heading: Heading) -> Self {
        self.heading = heading;
        self.psi_table = heading_table(&self.helix, heading, self.ts, self.psi_table.len());
        self
    }

    /// Desired pose rate at sample k (earth frame).
    pub fn pose_rate(&self, k: usize) -> SVector<f64, N> {
        let t = k as f64 * self.ts;
        let v = self.helix.velocity(t);
        let mut r = SVector::zeros();
        r[0] = v[0];
        r[1] = v[1];
        r[2] = v[2];
        r[N - 1] = heading_rate(&self.helix, self.heading, t);
        r
    }
}

impl<V: FossenModel<N> + Clone, const N: usize> Mission<N> for HelixMission<V, N> {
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
        let p = self.helix.position(k as f64 * self.ts);
        let mut eta = SVector::zeros();
        eta[0] = p[0];
        eta[1] = p[1];
        eta[2] = p[2];
        eta[N - 1] = heading_at(&self.psi_table, &self.helix, self.heading, self.ts, k);
        eta
    }
    fn desired_body_velocity(&self, k: usize) -> SVector<f64, N> {
        let eta = self.desired_pose(k);
        let j = self
            .vehicle
            .kinematics(&eta)
            .unwrap_or_else(|_| SMatrix::identity());
        j.try_inverse().unwrap_or_else(SMatrix::identity) * self.pose_rate(k)
    }
}
