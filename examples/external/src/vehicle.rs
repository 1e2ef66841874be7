//! The user's vehicle: a 4-DOF inspection ROV (surge, sway, heave, yaw), about 120 kg,
//! neutrally buoyant, in Fossen's form. This is the part a user writes from their
//! vehicle's data sheet; it is not glue.

use dual_loop::{CoreError as Error, DofSet, FossenModel, Thruster};
use nalgebra::{Matrix4, Vector3, Vector4};

/// eta = [x, y, z (m, NED), psi (rad)], nu = [u, v, w (m/s), r (rad/s)].
#[derive(Debug, Clone)]
pub struct InspectionRov {
    m: f64,
    added: Vector4<f64>,
    linear: Vector4<f64>,
    quadratic: Vector4<f64>,
    mass: Matrix4<f64>,
    mass_inv: Matrix4<f64>,
}

impl InspectionRov {
    pub fn new() -> Self {
        let m = 120.0;
        let iz = 15.0;
        let added = Vector4::new(40.0, 80.0, 90.0, 8.0);
        let mass = Matrix4::from_diagonal(&(Vector4::new(m, m, m, iz) + added));
        Self {
            m,
            added,
            linear: Vector4::new(60.0, 90.0, 120.0, 25.0),
            quadratic: Vector4::new(120.0, 200.0, 250.0, 40.0),
            mass_inv: mass.try_inverse().expect("diagonal and positive"),
            mass,
        }
    }

    /// Four vectored horizontal thrusters (45 deg) and two vertical ones.
    pub fn thrusters() -> [Thruster; 6] {
        let h = |x: f64, y: f64, dx: f64, dy: f64| Thruster::symmetric(Vector3::new(x, y, 0.0), Vector3::new(dx, dy, 0.0), 120.0);
        let v = |y: f64| Thruster::symmetric(Vector3::new(0.0, y, 0.0), Vector3::z(), 100.0);
        [h(0.35, 0.25, 1.0, -1.0), h(0.35, -0.25, 1.0, 1.0), h(-0.35, 0.25, 1.0, 1.0), h(-0.35, -0.25, 1.0, -1.0), v(0.2), v(-0.2)]
    }
}

/// Coriolis of a body with masses (mu, mv) in surge and sway turning at r.
fn planar_coriolis(mu: f64, mv: f64, nu: &Vector4<f64>) -> Matrix4<f64> {
    let (u, v) = (nu[0], nu[1]);
    let mut c = Matrix4::zeros();
    c[(0, 3)] = -mv * v;
    c[(1, 3)] = mu * u;
    c[(3, 0)] = mv * v;
    c[(3, 1)] = -mu * u;
    c
}

impl FossenModel<4> for InspectionRov {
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
        planar_coriolis(self.m, self.m, nu)
    }
    fn coriolis_added(&self, nu_r: &Vector4<f64>) -> Matrix4<f64> {
        planar_coriolis(self.added[0], self.added[1], nu_r)
    }
    fn damping(&self, nu_r: &Vector4<f64>) -> Matrix4<f64> {
        Matrix4::from_diagonal(&(self.linear + self.quadratic.component_mul(&nu_r.abs())))
    }
    fn restoring(&self, _eta: &Vector4<f64>) -> Vector4<f64> {
        Vector4::zeros() // neutrally buoyant, no roll or pitch DOF
    }
    fn kinematics(&self, eta: &Vector4<f64>) -> Result<Matrix4<f64>, Error> {
        let (s, c) = eta[3].sin_cos();
        Ok(Matrix4::new(c, -s, 0.0, 0.0, s, c, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0))
    }
}
