//! The vessel: a 1:70 model of an offshore supply vessel (CyberShip II, Skjetne, Smogeli
//! and Fossen 2004: 1.255 m, 23.8 kg) in surge, sway and yaw, eta = [x, y, psi], with its
//! added mass, linear and quadratic damping, two aft propellers and a bow tunnel thruster.

use dual_loop::{Dof, DofSet, FossenModel, Thruster, ThrusterLayout};
use nalgebra::{Matrix3, Vector3};

#[derive(Debug, Clone)]
pub struct SupplyVessel {
    m_rb: Matrix3<f64>,
    m: Matrix3<f64>,
    m_inv: Matrix3<f64>,
}

const MASS: f64 = 23.8; // kg
const XG: f64 = 0.046; // m, centre of gravity ahead of the origin
const IZ: f64 = 1.76; // kg m^2
const ADDED: [f64; 3] = [2.0, 10.0, 1.0]; // -X_udot, -Y_vdot, -N_rdot

impl SupplyVessel {
    pub fn new() -> Self {
        let m_rb = Matrix3::new(MASS, 0.0, 0.0, 0.0, MASS, MASS * XG, 0.0, MASS * XG, IZ);
        let m = m_rb + Matrix3::from_diagonal(&Vector3::from(ADDED));
        Self { m_rb, m, m_inv: m.try_inverse().expect("M is positive definite") }
    }

    /// Two aft propellers (2 N each, 0.1 m either side) and a bow tunnel thruster (1 N).
    pub fn thrusters() -> Result<ThrusterLayout<3, 3>, dual_loop::Error> {
        let t = |x: f64, y: f64, d: Vector3<f64>, f: f64| Thruster::symmetric(Vector3::new(x, y, 0.0), d, f);
        let thrusters = [t(-0.5, 0.1, Vector3::x(), 2.0), t(-0.5, -0.1, Vector3::x(), 2.0), t(0.5, 0.0, Vector3::y(), 1.0)];
        Ok(ThrusterLayout::from_geometry(&thrusters, [Dof::Surge, Dof::Sway, Dof::Yaw])?)
    }
}

impl FossenModel<3> for SupplyVessel {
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
        let a = self.m_rb[(1, 1)] * nu[1] + self.m_rb[(1, 2)] * nu[2];
        Matrix3::new(0.0, 0.0, -a, 0.0, 0.0, MASS * nu[0], a, -MASS * nu[0], 0.0)
    }
    fn coriolis_added(&self, nu_r: &Vector3<f64>) -> Matrix3<f64> {
        let (xu, yv) = (-ADDED[0] * nu_r[0], -ADDED[1] * nu_r[1]);
        Matrix3::new(0.0, 0.0, yv, 0.0, 0.0, -xu, -yv, xu, 0.0)
    }
    fn damping(&self, nu_r: &Vector3<f64>) -> Matrix3<f64> {
        let (u, v, r) = (nu_r[0].abs(), nu_r[1].abs(), nu_r[2].abs());
        Matrix3::new(0.72 + 1.33 * u, 0.0, 0.0, 0.0, 0.89 + 36.5 * v, 7.25, 0.0, -0.03, 1.9 + 0.75 * r)
    }
    fn restoring(&self, _eta: &Vector3<f64>) -> Vector3<f64> {
        Vector3::zeros() // no restoring in the horizontal plane
    }
    fn kinematics(&self, eta: &Vector3<f64>) -> Result<Matrix3<f64>, dual_loop::CoreError> {
        let (s, c) = eta[2].sin_cos();
        Ok(Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0))
    }
}
