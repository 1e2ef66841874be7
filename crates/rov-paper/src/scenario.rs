//! The paper's reference trajectories and scenarios (Sec. 4, eq. 39-42).

use crate::PaperError;
use dual_loop::{Heading, Helix, HelixMission, Mission};
use nalgebra::Vector5;
use rov_model::{OceanCurrent, Rov5Dof};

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
    /// Eq. 41's noise redrawn at every 0.05 s plant sub-step instead of every 0.5 s sample
    /// (a sensitivity row: the paper does not say how often it draws).
    GaussianNoisePerSubstep {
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
    reference: HelixMission<Rov5Dof, 5>,
}

impl Scenario {
    /// A scenario; `extra` samples of reference are prepared beyond the run for horizons.
    ///
    /// # Errors
    /// [`PaperError::Dual`] when the reference mission cannot be built (no samples, a
    /// start that is not finite).
    pub fn new(
        name: &str,
        helix: Helix,
        start: Vector5<f64>,
        disturbance: DisturbanceKind,
        com_shift: bool,
        samples: usize,
    ) -> Result<Self, PaperError> {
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
            reference: HelixMission::builder(name, Rov5Dof::paper(), helix)
                .start(start)
                .sample_time(ts)
                .samples(samples)
                .build()?,
        };
        s.reference.vehicle = s.vehicle();
        Ok(s)
    }

    /// Sec. 4.2 (eq. 40 from [-1, 7, 0, 0, 0], 400 s) with the given disturbance.
    pub fn sec42(disturbance: DisturbanceKind) -> Self {
        let name = match disturbance {
            DisturbanceKind::None => "no_disturbance",
            DisturbanceKind::GaussianNoise { .. } => "gaussian_noise",
            DisturbanceKind::GaussianNoisePerSubstep { .. } => "gaussian_noise_substep",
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
        .expect("the paper's scenario: 800 samples of 0.5 s from a finite start")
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
        Some(
            Self::new(
                &format!("x{}", start + 1),
                Helix::eq39(),
                Vector5::new(p[0], p[1], p[2], 0.0, 0.0),
                DisturbanceKind::None,
                false,
                800,
            )
            .expect("the paper's scenario: 800 samples of 0.5 s from a finite start"),
        )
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
        .expect("the paper's scenario: 800 samples of 0.5 s from a finite start")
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
            "gaussian_noise_substep" => {
                Self::sec42(DisturbanceKind::GaussianNoisePerSubstep { seed: 41 })
            }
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
        self.reference = self.reference.with_heading(heading);
        self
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
        self.reference.desired_pose(k)
    }

    /// Desired pose rate at sample k.
    pub fn pose_rate(&self, k: usize) -> Vector5<f64> {
        self.reference.pose_rate(k)
    }

    /// Desired body velocity nu_ref = J(eta_d)^-1 eta_dot_d at sample k.
    pub fn body_velocity(&self, k: usize) -> Vector5<f64> {
        self.reference.desired_body_velocity(k)
    }

    /// Desired position at sample k.
    pub fn position(&self, k: usize) -> [f64; 3] {
        self.reference.position(k)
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
    fn reference_at(&self, k: usize) -> Result<(Vector5<f64>, Vector5<f64>), String> {
        self.reference.reference_at(k)
    }
    fn disturbance_per_substep(&self) -> bool {
        matches!(
            self.disturbance,
            DisturbanceKind::GaussianNoisePerSubstep { .. }
        )
    }
}
