//! A 4-DOF vehicle for the tests (surge, sway, heave, yaw; eta = [x, y, z, psi]): about
//! 120 kg, neutrally buoyant, diagonal added mass, linear and quadratic damping, four
//! vectored horizontal thrusters and two vertical ones.

use control_core::{DofSet, Error};
use nalgebra::{Matrix4, Vector3, Vector4};
use rov_alloc::{Thruster, ThrusterLayout};
use rov_model::FossenModel;

#[derive(Debug, Clone)]
pub struct FourDof {
    rigid: Vector4<f64>,
    mass: Matrix4<f64>,
    mass_inv: Matrix4<f64>,
}

const LINEAR: [f64; 4] = [60.0, 90.0, 120.0, 25.0];
const QUADRATIC: [f64; 4] = [120.0, 200.0, 250.0, 40.0];

impl FourDof {
    pub fn new() -> Self {
        let rigid = Vector4::new(120.0, 120.0, 120.0, 15.0);
        let mass = Matrix4::from_diagonal(&(rigid + Vector4::new(40.0, 80.0, 90.0, 8.0)));
        Self {
            rigid,
            mass,
            mass_inv: mass.try_inverse().unwrap(),
        }
    }

    pub fn layout() -> ThrusterLayout<4, 6> {
        let h = |x: f64, y: f64, dx: f64, dy: f64| {
            Thruster::symmetric(Vector3::new(x, y, 0.0), Vector3::new(dx, dy, 0.0), 120.0)
        };
        let v = |y: f64| Thruster::symmetric(Vector3::new(0.0, y, 0.0), Vector3::z(), 100.0);
        let thrusters = [
            h(0.35, 0.25, 1.0, -1.0),
            h(0.35, -0.25, 1.0, 1.0),
            h(-0.35, 0.25, 1.0, 1.0),
            h(-0.35, -0.25, 1.0, -1.0),
            v(0.2),
            v(-0.2),
        ];
        ThrusterLayout::from_geometry(&thrusters, *DofSet::XYZ_YAW.dofs()).unwrap()
    }
}

/// The planar Coriolis matrix of masses (mu, mv) turning at r.
fn planar(mu: f64, mv: f64, nu: &Vector4<f64>) -> Matrix4<f64> {
    let mut c = Matrix4::zeros();
    (c[(0, 3)], c[(1, 3)], c[(3, 0)], c[(3, 1)]) =
        (-mv * nu[1], mu * nu[0], mv * nu[1], -mu * nu[0]);
    c
}

impl FossenModel<4> for FourDof {
    fn dofs(&self) -> DofSet<4> {
        DofSet::XYZ_YAW
    }
    fn mass(&self) -> &Matrix4<f64> {
        &self.mass
    }
    fn mass_inverse(&self) -> &Matrix4<f64> {
        &self.mass_inv
    }
    fn coriolis_rigid(&self, nu: &Vector4<f64>) -> Matrix4<f64> {
        planar(self.rigid[0], self.rigid[1], nu)
    }
    fn coriolis_added(&self, nu_r: &Vector4<f64>) -> Matrix4<f64> {
        let added = self.mass.diagonal() - self.rigid;
        planar(added[0], added[1], nu_r)
    }
    fn damping(&self, nu_r: &Vector4<f64>) -> Matrix4<f64> {
        Matrix4::from_fn(|i, j| {
            if i == j {
                LINEAR[i] + QUADRATIC[i] * nu_r[i].abs()
            } else {
                0.0
            }
        })
    }
    fn restoring(&self, _eta: &Vector4<f64>) -> Vector4<f64> {
        Vector4::zeros()
    }
    fn kinematics(&self, eta: &Vector4<f64>) -> Result<Matrix4<f64>, Error> {
        control_core::check_finite("pose", eta.as_slice())?;
        let (s, c) = eta[3].sin_cos();
        Ok(Matrix4::new(
            c, -s, 0.0, 0.0, s, c, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0,
        ))
    }
}
