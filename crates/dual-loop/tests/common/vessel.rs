//! A 3-DOF dynamically positioned surface vessel for the tests (surge, sway, yaw; eta =
//! [x, y, psi]): the 1:70 supply-vessel model CyberShip II (Skjetne, Smogeli and Fossen,
//! 2004: m = 23.8 kg, Iz = 1.76 kg m^2, x_g = 0.046 m), its linear and diagonal quadratic
//! damping, two aft propellers of 2 N and a bow tunnel thruster of 1 N.

use control_core::{DofSet, Error};
use nalgebra::{Matrix3, Vector3};
use rov_alloc::{Dof, Thruster, ThrusterLayout};
use rov_model::FossenModel;

#[derive(Debug, Clone)]
pub struct Vessel {
    m_rb: Matrix3<f64>,
    m: Matrix3<f64>,
    m_inv: Matrix3<f64>,
}

const MASS: f64 = 23.8;
const XG: f64 = 0.046;
const IZ: f64 = 1.76;
// Added mass (X_udot, Y_vdot, N_rdot), linear and quadratic damping.
const XUD: f64 = -2.0;
const YVD: f64 = -10.0;
const NRD: f64 = -1.0;

impl Vessel {
    pub fn cybership2() -> Self {
        let m_rb = Matrix3::new(MASS, 0.0, 0.0, 0.0, MASS, MASS * XG, 0.0, MASS * XG, IZ);
        let m = m_rb + Matrix3::from_diagonal(&Vector3::new(-XUD, -YVD, -NRD));
        Self {
            m_rb,
            m,
            m_inv: m.try_inverse().unwrap(),
        }
    }

    /// Two aft propellers (x = -0.5 m, y = +-0.1 m, 2 N) and a bow tunnel thruster (x = 0.5
    /// m, 1 N).
    pub fn layout() -> ThrusterLayout<3, 3> {
        let t = |x: f64, y: f64, d: Vector3<f64>, f: f64| {
            Thruster::symmetric(Vector3::new(x, y, 0.0), d, f)
        };
        ThrusterLayout::from_geometry(
            &[
                t(-0.5, 0.1, Vector3::x(), 2.0),
                t(-0.5, -0.1, Vector3::x(), 2.0),
                t(0.5, 0.0, Vector3::y(), 1.0),
            ],
            [Dof::Surge, Dof::Sway, Dof::Yaw],
        )
        .unwrap()
    }
}

impl FossenModel<3> for Vessel {
    fn dofs(&self) -> DofSet<3> {
        DofSet::SURFACE
    }
    fn mass(&self) -> &Matrix3<f64> {
        &self.m
    }
    fn mass_inverse(&self) -> &Matrix3<f64> {
        &self.m_inv
    }
    fn coriolis_rigid(&self, nu: &Vector3<f64>) -> Matrix3<f64> {
        let (u, v, r) = (nu[0], nu[1], nu[2]);
        let a = self.m_rb[(1, 1)] * v + self.m_rb[(1, 2)] * r;
        Matrix3::new(0.0, 0.0, -a, 0.0, 0.0, MASS * u, a, -MASS * u, 0.0)
    }
    fn coriolis_added(&self, nu: &Vector3<f64>) -> Matrix3<f64> {
        let (u, v) = (nu[0], nu[1]);
        Matrix3::new(
            0.0,
            0.0,
            YVD * v,
            0.0,
            0.0,
            -XUD * u,
            -YVD * v,
            XUD * u,
            0.0,
        )
    }
    fn damping(&self, nu: &Vector3<f64>) -> Matrix3<f64> {
        let (u, v, r) = (nu[0].abs(), nu[1].abs(), nu[2].abs());
        Matrix3::new(
            0.72 + 1.33 * u,
            0.0,
            0.0,
            0.0,
            0.89 + 36.5 * v,
            7.25,
            0.0,
            -0.03,
            1.9 + 0.75 * r,
        )
    }
    fn restoring(&self, _eta: &Vector3<f64>) -> Vector3<f64> {
        Vector3::zeros()
    }
    fn kinematics(&self, eta: &Vector3<f64>) -> Result<Matrix3<f64>, Error> {
        control_core::check_finite("vessel pose", eta.as_slice())?;
        let (s, c) = eta[2].sin_cos();
        Ok(Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0))
    }
}
