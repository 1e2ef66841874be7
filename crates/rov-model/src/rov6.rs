//! A 6-DOF vehicle in Fossen's form (roll included) and the BlueROV2 Heavy preset.

use crate::FossenModel;
use control_core::Error as CoreError;
use nalgebra::{Matrix3, SMatrix, SVector, Vector3};

/// 6x6 matrices and 6-vectors.
type M6 = SMatrix<f64, 6, 6>;
type V6 = SVector<f64, 6>;

/// Parameters of a 6-DOF vehicle with diagonal added mass and damping (SI units: kg,
/// kg m^2, m, N; body frame x forward, y starboard, z down). Added mass and damping are
/// **positive** numbers (the added inertia and the damping coefficients), unlike
/// [`crate::Rov5DofParams`], which keeps the paper's Table 1 sign (negative derivatives).
///
/// ```
/// use rov_model::{Rov6Dof, Rov6DofParams};
/// let p = Rov6DofParams::bluerov2_heavy();
/// // The same frame with 2 kg of payload.
/// let loaded = Rov6Dof::new(Rov6DofParams { mass: p.mass + 2.0, weight: p.weight + 2.0 * 9.81, ..p.clone() })?;
/// assert!(loaded.params().mass > p.mass);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields))]
pub struct Rov6DofParams {
    /// Mass m, kg.
    pub mass: f64,
    /// Moments of inertia about the centre of gravity [I_x, I_y, I_z], kg m^2.
    #[cfg_attr(feature = "serde", serde(with = "control_core::serde_exact"))]
    pub inertia: [f64; 3],
    /// Centre of gravity in the body frame r_g, m.
    #[cfg_attr(feature = "serde", serde(with = "control_core::serde_exact"))]
    pub center_of_gravity: [f64; 3],
    /// Centre of buoyancy in the body frame r_b, m.
    #[cfg_attr(feature = "serde", serde(with = "control_core::serde_exact"))]
    pub center_of_buoyancy: [f64; 3],
    /// Weight W = m g, N.
    pub weight: f64,
    /// Buoyancy B = rho g V, N.
    pub buoyancy: f64,
    /// Added mass [X_udot, Y_vdot, Z_wdot, K_pdot, M_qdot, N_rdot] as positive numbers (kg,
    /// kg m^2).
    #[cfg_attr(feature = "serde", serde(with = "control_core::serde_exact"))]
    pub added_mass: [f64; 6],
    /// Linear damping [X_u, Y_v, Z_w, K_p, M_q, N_r] as positive numbers.
    #[cfg_attr(feature = "serde", serde(with = "control_core::serde_exact"))]
    pub linear_damping: [f64; 6],
    /// Quadratic damping [X_u|u|, ..., N_r|r|] as positive numbers.
    #[cfg_attr(feature = "serde", serde(with = "control_core::serde_exact"))]
    pub quadratic_damping: [f64; 6],
}

impl Rov6DofParams {
    /// The BlueROV2 Heavy (8 thrusters), as tabulated in von Benzon, Sørensen, Uth,
    /// Jouffroy, Liniger, Pedersen, "An Open-Source Benchmark Simulator: Control of a
    /// BlueROV2 Underwater Robot", J. Mar. Sci. Eng. 10(12):1898, 2022 (Table 1), who take
    /// the hydrodynamic coefficients from C.-J. Wu, "6-DoF Modelling and Control of a
    /// Remotely Operated Vehicle", MSc thesis, Flinders University, 2018:
    ///
    /// - m = 13.5 kg; displaced volume 0.0134 m^3; W = m g and B = rho g V with
    ///   g = 9.82 m/s^2 and rho = 1000 kg/m^3 (fresh water, the benchmark's values):
    ///   W = 132.57 N, B = 131.59 N (slightly heavy);
    /// - I = (0.26, 0.23, 0.37) kg m^2; r_g = 0; r_b = (0, 0, -0.01) m (buoyancy 1 cm above
    ///   the centre of gravity: restoring in roll and pitch);
    /// - added mass (6.36, 7.12, 18.68 kg, 0.189, 0.135, 0.222 kg m^2);
    /// - linear damping (13.7, 0, 33.0, 0, 0.8, 0), quadratic damping
    ///   (141.0, 217.0, 190.0, 1.19, 0.47, 1.5).
    pub fn bluerov2_heavy() -> Self {
        let g = 9.82;
        let rho = 1000.0;
        let mass = 13.5;
        Self {
            mass,
            inertia: [0.26, 0.23, 0.37],
            center_of_gravity: [0.0, 0.0, 0.0],
            center_of_buoyancy: [0.0, 0.0, -0.01],
            weight: mass * g,
            buoyancy: rho * g * 0.0134,
            added_mass: [6.36, 7.12, 18.68, 0.189, 0.135, 0.222],
            linear_damping: [13.7, 0.0, 33.0, 0.0, 0.8, 0.0],
            quadratic_damping: [141.0, 217.0, 190.0, 1.19, 0.47, 1.5],
        }
    }

    /// Checks the parameters.
    ///
    /// # Errors
    /// [`CoreError::InvalidParameter`] naming the field: a non-finite value, a
    /// non-positive mass, inertia, weight or buoyancy, a weight or buoyancy implausible for
    /// the mass ([`crate::PLAUSIBLE_GRAVITY`]), or a negative added-mass or damping
    /// coefficient.
    pub fn validate(&self) -> Result<(), CoreError> {
        let positive = |name: &'static str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(CoreError::InvalidParameter {
                    what: name,
                    value: v,
                    reason: "must be finite and > 0",
                })
            }
        };
        let non_negative = |name: &'static str, v: f64| {
            if v.is_finite() && v >= 0.0 {
                Ok(())
            } else {
                Err(CoreError::InvalidParameter {
                    what: name,
                    value: v,
                    reason: "must be finite and >= 0",
                })
            }
        };
        let finite = |name: &'static str, v: f64| {
            if v.is_finite() {
                Ok(())
            } else {
                Err(CoreError::InvalidParameter {
                    what: name,
                    value: v,
                    reason: "must be finite",
                })
            }
        };
        positive("mass", self.mass)?;
        if !(crate::PLAUSIBLE_MASS.0..=crate::PLAUSIBLE_MASS.1).contains(&self.mass) {
            return Err(CoreError::InvalidParameter {
                what: "mass",
                value: self.mass,
                reason: "outside the plausible range PLAUSIBLE_MASS = [1e-3, 1e8] kg",
            });
        }
        positive("weight", self.weight)?;
        positive("buoyancy", self.buoyancy)?;
        for (name, v) in [("weight", self.weight), ("buoyancy", self.buoyancy)] {
            if let Some(reason) = crate::rov5::force_problem(self.mass, v) {
                return Err(CoreError::InvalidParameter {
                    what: name,
                    value: v,
                    reason,
                });
            }
        }
        for v in self.inertia {
            positive("inertia", v)?;
        }
        for (name, centre) in [
            ("center_of_gravity", self.center_of_gravity),
            ("center_of_buoyancy", self.center_of_buoyancy),
        ] {
            for v in centre {
                finite(name, v)?;
                if let Some(reason) = crate::rov5::length_problem(v) {
                    return Err(CoreError::InvalidParameter {
                        what: name,
                        value: v,
                        reason,
                    });
                }
            }
        }
        for v in self.added_mass {
            non_negative("added_mass", v)?;
        }
        for v in self.linear_damping {
            non_negative("linear_damping", v)?;
        }
        for v in self.quadratic_damping {
            non_negative("quadratic_damping", v)?;
        }
        Ok(())
    }
}

/// Skew-symmetric cross-product matrix S(a) b = a x b.
fn skew(a: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -a[2], a[1], a[2], 0.0, -a[0], -a[1], a[0], 0.0)
}

/// Fossen's skew-symmetric Coriolis matrix of a symmetric 6x6 inertia M at velocity v
/// (Theorem 3.2): C(v) = [[0, -S(M11 v1 + M12 v2)], [-S(M11 v1 + M12 v2), -S(M21 v1 + M22 v2)]].
fn coriolis_of(m: &M6, v: &V6) -> M6 {
    let v1 = Vector3::new(v[0], v[1], v[2]);
    let v2 = Vector3::new(v[3], v[4], v[5]);
    let m11 = m.fixed_view::<3, 3>(0, 0);
    let m12 = m.fixed_view::<3, 3>(0, 3);
    let m21 = m.fixed_view::<3, 3>(3, 0);
    let m22 = m.fixed_view::<3, 3>(3, 3);
    let a = skew(&(m11 * v1 + m12 * v2));
    let b = skew(&(m21 * v1 + m22 * v2));
    let mut c = M6::zeros();
    c.fixed_view_mut::<3, 3>(0, 3).copy_from(&(-a));
    c.fixed_view_mut::<3, 3>(3, 0).copy_from(&(-a));
    c.fixed_view_mut::<3, 3>(3, 3).copy_from(&(-b));
    c
}

/// A 6-DOF vehicle in Fossen's form (roll included).
///
/// Model (Fossen 2011, Ch. 3, 6, 7): nu = [u, v, w, p, q, r], eta = [x, y, z, phi, theta, psi]
/// (NED, zyx Euler angles),
///
/// - M_RB about the body origin with the centre of gravity at r_g (eq. 3.44), added mass
///   M_A = diag(X_udot, ..., N_rdot) (positive numbers: the added inertia);
/// - C_RB(nu) in the velocity-independent-of-lever-arm form of eq. 3.60 generalised to
///   r_g != 0 (the skew form built from M_RB, Fossen's Theorem 3.2), C_A(nu_r) from M_A
///   the same way: C(nu) = [[0, -S(M11 v1 + M12 v2)], [-S(M11 v1 + M12 v2), -S(M21 v1 + M22 v2)]];
/// - D(nu_r) = D_L + diag(D_NL |nu_r|);
/// - g(eta) with weight W at r_g and buoyancy B at r_b (eq. 4.6), W != B allowed;
/// - J(eta) = blkdiag(R_zyx(phi, theta, psi), T(phi, theta)) (eq. 2.40), singular at
///   theta = +-90 deg.
///
/// Units and frames: positions in m in the earth-fixed NED frame, Euler angles in rad
/// (zyx); body velocities in m/s and rad/s (x forward, y starboard, z down); forces in N and
/// moments in N m about the body axes.
///
/// ```
/// use control_core::{DiscreteDynamics, Rk4};
/// use rov_model::{FossenModel, OceanCurrent, Rov6Dof, VehiclePlant};
/// use nalgebra::{SVector, Vector6};
/// let rov = Rov6Dof::bluerov2_heavy();
/// // Rigid-body and added-mass Coriolis forces do no work.
/// let nu = Vector6::new(0.3, -0.1, 0.05, 0.1, -0.05, 0.2);
/// assert!((nu.transpose() * rov.coriolis(&nu) * nu)[0].abs() < 1e-9);
/// // Slightly heavy (W > B): at rest it sinks, z grows (NED: down is positive).
/// let plant = Rk4::new(VehiclePlant::<_, 6, 12>::new(rov, OceanCurrent::None)?, 0.5, 10)?;
/// let x = plant.step(&SVector::<f64, 12>::zeros(), &Vector6::zeros(), 0)?;
/// assert!(x[2] > 0.0);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct Rov6Dof {
    params: Rov6DofParams,
    m_rb: M6,
    m_a: M6,
    m: M6,
    m_inv: M6,
    d_l: M6,
}

impl Rov6Dof {
    /// Builds the model.
    ///
    /// # Errors
    /// Invalid parameters ([`Rov6DofParams::validate`]); a mass matrix that is not
    /// positive definite or whose condition number exceeds [`crate::MAX_MASS_CONDITION`].
    pub fn new(params: Rov6DofParams) -> Result<Self, CoreError> {
        params.validate()?;
        let rg = Vector3::from(params.center_of_gravity);
        let i_g = Matrix3::from_diagonal(&Vector3::from(params.inertia));
        let s = skew(&rg);
        let mass = params.mass;
        // Eq. 3.44: M_RB = [[m I, -m S(r_g)], [m S(r_g), I_g - m S(r_g)^2]].
        let mut m_rb = M6::zeros();
        m_rb.fixed_view_mut::<3, 3>(0, 0)
            .copy_from(&(Matrix3::identity() * mass));
        m_rb.fixed_view_mut::<3, 3>(0, 3).copy_from(&(-s * mass));
        m_rb.fixed_view_mut::<3, 3>(3, 0).copy_from(&(s * mass));
        m_rb.fixed_view_mut::<3, 3>(3, 3)
            .copy_from(&(i_g - s * s * mass));
        let m_a = M6::from_diagonal(&V6::from(params.added_mass));
        let m = m_rb + m_a;
        // check_spd's errors in the 6-DOF model's error type: what is wrong and the number
        // that shows it (no placeholder values).
        let m_inv = crate::check_spd(&m).map_err(|e| {
            let (value, reason) = match e {
                crate::Error::Core(c) => return c,
                crate::Error::MassIllConditioned { condition, .. } => (
                    condition,
                    "condition number beyond MAX_MASS_CONDITION = 1e8 (a unit error in the \
                     masses or inertias?)",
                ),
                crate::Error::MassNotPositiveDefinite { min_eigenvalue } => (
                    min_eigenvalue,
                    "must be positive definite (smallest eigenvalue shown)",
                ),
                crate::Error::MassNotSymmetric { asymmetry } => {
                    (asymmetry, "must be symmetric (largest asymmetry shown)")
                }
                // check_spd reports nothing else; keep its message's value if it ever does.
                crate::Error::InvalidParameter { value, reason, .. } => (value, reason),
                crate::Error::StateDimension { nx, .. } => (nx as f64, "state dimension"),
                crate::Error::AugmentedDimension { nz, .. } => (nz as f64, "state dimension"),
            };
            CoreError::InvalidParameter {
                what: "mass matrix M = M_RB + M_A",
                value,
                reason,
            }
        })?;
        let d_l = M6::from_diagonal(&V6::from(params.linear_damping));
        Ok(Self {
            params,
            m_rb,
            m_a,
            m,
            m_inv,
            d_l,
        })
    }

    /// The BlueROV2 Heavy ([`Rov6DofParams::bluerov2_heavy`]).
    pub fn bluerov2_heavy() -> Self {
        Self::new(Rov6DofParams::bluerov2_heavy()).expect("the preset's parameters are valid")
    }

    /// The parameters.
    pub fn params(&self) -> &Rov6DofParams {
        &self.params
    }

    /// M_RB.
    pub fn rigid_body_mass(&self) -> &M6 {
        &self.m_rb
    }

    /// M_A.
    pub fn added_mass(&self) -> &M6 {
        &self.m_a
    }
}

/// The sines and cosines of roll, pitch and yaw, taken once per pose.
#[derive(Clone, Copy)]
struct Attitude {
    sphi: f64,
    cphi: f64,
    sth: f64,
    cth: f64,
    spsi: f64,
    cpsi: f64,
}

impl Attitude {
    /// The sines and cosines of eta's Euler angles, after the kinematics' pitch check.
    #[inline(always)]
    fn of(eta: &V6) -> Result<Self, CoreError> {
        let (sphi, cphi) = eta[3].sin_cos();
        let (sth, cth) = eta[4].sin_cos();
        let (spsi, cpsi) = eta[5].sin_cos();
        Rov6Dof::check_pitch(eta[4])?;
        Ok(Self {
            sphi,
            cphi,
            sth,
            cth,
            spsi,
            cpsi,
        })
    }

    /// J(eta) at this attitude.
    #[inline(always)]
    fn kinematics(&self) -> M6 {
        let a = self;
        Rov6Dof::kinematics_at(a.sphi, a.cphi, a.sth, a.cth, a.spsi, a.cpsi)
    }
}

impl Rov6Dof {
    /// g(eta) (eq. 4.6) from sin and cos of roll and pitch.
    #[inline(always)]
    fn restoring_at(&self, sphi: f64, cphi: f64, sth: f64, cth: f64) -> V6 {
        let p = &self.params;
        let (w, b) = (p.weight, p.buoyancy);
        let (xg, yg, zg) = (
            p.center_of_gravity[0],
            p.center_of_gravity[1],
            p.center_of_gravity[2],
        );
        let (xb, yb, zb) = (
            p.center_of_buoyancy[0],
            p.center_of_buoyancy[1],
            p.center_of_buoyancy[2],
        );
        // Eq. 4.6.
        V6::new(
            (w - b) * sth,
            -(w - b) * cth * sphi,
            -(w - b) * cth * cphi,
            -(yg * w - yb * b) * cth * cphi + (zg * w - zb * b) * cth * sphi,
            (zg * w - zb * b) * sth + (xg * w - xb * b) * cth * cphi,
            -(xg * w - xb * b) * cth * sphi - (yg * w - yb * b) * sth,
        )
    }

    /// J(eta) from sin and cos of roll, pitch and yaw.
    #[inline(always)]
    fn kinematics_at(sphi: f64, cphi: f64, sth: f64, cth: f64, spsi: f64, cpsi: f64) -> M6 {
        let r = Self::rotation_at(sphi, cphi, sth, cth, spsi, cpsi);
        let tth = sth / cth;
        let t = Matrix3::new(
            1.0,
            sphi * tth,
            cphi * tth,
            0.0,
            cphi,
            -sphi,
            0.0,
            sphi / cth,
            cphi / cth,
        );
        let mut j = M6::zeros();
        j.fixed_view_mut::<3, 3>(0, 0).copy_from(&r);
        j.fixed_view_mut::<3, 3>(3, 3).copy_from(&t);
        j
    }

    /// The body-to-NED rotation R (J's translation block) from sin and cos of roll, pitch
    /// and yaw.
    #[inline(always)]
    fn rotation_at(sphi: f64, cphi: f64, sth: f64, cth: f64, spsi: f64, cpsi: f64) -> Matrix3<f64> {
        Matrix3::new(
            cpsi * cth,
            -spsi * cphi + cpsi * sth * sphi,
            spsi * sphi + cpsi * cphi * sth,
            spsi * cth,
            cpsi * cphi + sphi * sth * spsi,
            -cpsi * sphi + sth * spsi * cphi,
            -sth,
            cth * sphi,
            cth * cphi,
        )
    }
    /// dg/d eta (eq. 4.6 differentiated; g depends on roll and pitch only) from sin and
    /// cos of roll and pitch.
    #[inline(always)]
    fn restoring_jacobian_at(&self, sphi: f64, cphi: f64, sth: f64, cth: f64) -> M6 {
        let p = &self.params;
        let (w, b) = (p.weight, p.buoyancy);
        let wb = w - b;
        let (cg, cb) = (&p.center_of_gravity, &p.center_of_buoyancy);
        let (x, y, z) = (
            cg[0] * w - cb[0] * b,
            cg[1] * w - cb[1] * b,
            cg[2] * w - cb[2] * b,
        );
        let mut jac = M6::zeros();
        // d/d phi
        jac[(1, 3)] = -wb * cth * cphi;
        jac[(2, 3)] = wb * cth * sphi;
        jac[(3, 3)] = y * cth * sphi + z * cth * cphi;
        jac[(4, 3)] = -x * cth * sphi;
        jac[(5, 3)] = -x * cth * cphi;
        // d/d theta
        jac[(0, 4)] = wb * cth;
        jac[(1, 4)] = wb * sth * sphi;
        jac[(2, 4)] = wb * sth * cphi;
        jac[(3, 4)] = y * sth * cphi - z * sth * sphi;
        jac[(4, 4)] = z * cth - x * sth * cphi;
        jac[(5, 4)] = x * sth * sphi - y * cth;
        jac
    }

    /// dR/d phi, dR/d theta, dR/d psi of the body-to-NED rotation ([`Self::rotation_at`]).
    #[inline(always)]
    fn rotation_derivatives_at(
        sphi: f64,
        cphi: f64,
        sth: f64,
        cth: f64,
        spsi: f64,
        cpsi: f64,
    ) -> [Matrix3<f64>; 3] {
        #[rustfmt::skip]
        let d_phi = Matrix3::new(
            0.0, spsi * sphi + cpsi * sth * cphi,  spsi * cphi - cpsi * sphi * sth,
            0.0, -cpsi * sphi + cphi * sth * spsi, -cpsi * cphi - sth * spsi * sphi,
            0.0, cth * cphi,                       -cth * sphi,
        );
        #[rustfmt::skip]
        let d_theta = Matrix3::new(
            -cpsi * sth, cpsi * cth * sphi, cpsi * cphi * cth,
            -spsi * sth, sphi * cth * spsi, cth * spsi * cphi,
            -cth,        -sth * sphi,       -sth * cphi,
        );
        #[rustfmt::skip]
        let d_psi = Matrix3::new(
            -spsi * cth, -cpsi * cphi - spsi * sth * sphi, cpsi * sphi - spsi * cphi * sth,
            cpsi * cth,  -spsi * cphi + sphi * sth * cpsi, spsi * sphi + sth * cpsi * cphi,
            0.0,         0.0,                              0.0,
        );
        [d_phi, d_theta, d_psi]
    }

    /// dT/d phi and dT/d theta of the Euler-rate block T of J (it does not depend on yaw).
    #[inline(always)]
    fn rate_derivatives_at(sphi: f64, cphi: f64, sth: f64, cth: f64) -> [Matrix3<f64>; 2] {
        let tth = sth / cth;
        let c2 = cth * cth;
        #[rustfmt::skip]
        let d_phi = Matrix3::new(
            0.0, cphi * tth,  -sphi * tth,
            0.0, -sphi,       -cphi,
            0.0, cphi / cth,  -sphi / cth,
        );
        #[rustfmt::skip]
        let d_theta = Matrix3::new(
            0.0, sphi / c2,       cphi / c2,
            0.0, 0.0,             0.0,
            0.0, sphi * sth / c2, cphi * sth / c2,
        );
        [d_phi, d_theta]
    }

    /// d(J(eta) nu)/d eta (columns roll, pitch, yaw; J does not depend on the position)
    /// when `transposed` is false, d(J(eta)^T nu)/d eta when it is true.
    #[inline(always)]
    fn kinematics_derivative_at(a: &Attitude, nu: &V6, transposed: bool) -> M6 {
        let Attitude {
            sphi,
            cphi,
            sth,
            cth,
            spsi,
            cpsi,
        } = *a;
        let dr = Self::rotation_derivatives_at(sphi, cphi, sth, cth, spsi, cpsi);
        let dt = Self::rate_derivatives_at(sphi, cphi, sth, cth);
        let (lin, ang) = (nu.fixed_rows::<3>(0), nu.fixed_rows::<3>(3));
        let mut jac = M6::zeros();
        for (k, d) in dr.iter().enumerate() {
            let col = if transposed { d.tr_mul(&lin) } else { d * lin };
            jac.fixed_view_mut::<3, 1>(0, 3 + k).copy_from(&col);
        }
        for (k, d) in dt.iter().enumerate() {
            let col = if transposed { d.tr_mul(&ang) } else { d * ang };
            jac.fixed_view_mut::<3, 1>(3, 3 + k).copy_from(&col);
        }
        jac
    }

    /// Pitch inside (-pi/2, pi/2).
    fn check_pitch(theta: f64) -> Result<(), CoreError> {
        // As the 5-DOF model: pitch must stay inside (-pi/2, pi/2), the domain of the zyx
        // Euler angles; a run that reaches +-90 deg is stopped, not carried through it.
        if !theta.is_finite() {
            return Err(CoreError::NonFinite {
                what: "pitch theta",
                index: 4,
                value: theta,
            });
        }
        if theta.abs() >= core::f64::consts::FRAC_PI_2 - 1e-9 {
            return Err(CoreError::OutOfDomain {
                what: "pitch theta",
                value: theta,
                reason: "|theta| must stay below pi/2 (Euler-angle singularity of J(eta))",
            });
        }
        Ok(())
    }
}

impl FossenModel<6> for Rov6Dof {
    /// All six DOFs.
    fn dofs(&self) -> control_core::DofSet<6> {
        control_core::DofSet::ALL
    }
    fn mass(&self) -> &M6 {
        &self.m
    }

    fn mass_inverse(&self) -> &M6 {
        &self.m_inv
    }

    fn coriolis_rigid(&self, nu: &V6) -> M6 {
        coriolis_of(&self.m_rb, nu)
    }

    fn coriolis_added(&self, nu_r: &V6) -> M6 {
        coriolis_of(&self.m_a, nu_r)
    }

    fn damping(&self, nu_r: &V6) -> M6 {
        let q = &self.params.quadratic_damping;
        self.d_l + M6::from_diagonal(&V6::from_fn(|i, _| q[i] * nu_r[i].abs()))
    }

    fn damping_jacobian(&self, nu_r: &V6) -> M6 {
        // d(d_L v + d_N v |v|)/dv = d_L + 2 d_N |v| (diagonal).
        let q = &self.params.quadratic_damping;
        self.d_l + M6::from_diagonal(&V6::from_fn(|i, _| 2.0 * q[i] * nu_r[i].abs()))
    }

    #[inline(always)]
    fn restoring(&self, eta: &V6) -> V6 {
        let (sphi, cphi) = eta[3].sin_cos();
        let (sth, cth) = eta[4].sin_cos();
        self.restoring_at(sphi, cphi, sth, cth)
    }

    #[inline(always)]
    fn kinematics(&self, eta: &V6) -> Result<M6, CoreError> {
        Ok(Attitude::of(eta)?.kinematics())
    }

    /// Closed form (eq. 4.6 differentiated), exact where the default's central differences
    /// carried a truncation error.
    #[inline(always)]
    fn restoring_jacobian(&self, eta: &V6) -> M6 {
        let (sphi, cphi) = eta[3].sin_cos();
        let (sth, cth) = eta[4].sin_cos();
        self.restoring_jacobian_at(sphi, cphi, sth, cth)
    }

    /// Closed form: the rotation's and the Euler-rate block's derivatives in roll, pitch
    /// and yaw applied to nu (the default took central differences of J(eta) nu).
    #[inline(always)]
    fn kinematics_jacobian(&self, eta: &V6, nu: &V6) -> Result<M6, CoreError> {
        Ok(Self::kinematics_derivative_at(
            &Attitude::of(eta)?,
            nu,
            false,
        ))
    }

    /// Closed form: the transposed derivatives applied to v (the default evaluated the
    /// kinematics' Jacobian, by central differences, once per component).
    #[inline(always)]
    fn kinematics_transpose_jacobian(&self, eta: &V6, v: &V6) -> Result<M6, CoreError> {
        Ok(Self::kinematics_derivative_at(&Attitude::of(eta)?, v, true))
    }

    /// The five pose terms from one sine and cosine of each Euler angle: the same values
    /// and errors as the methods.
    #[inline(always)]
    fn pose_terms(
        &self,
        eta: &V6,
        nu: &V6,
        v: Option<&V6>,
    ) -> Result<crate::PoseTerms<6>, CoreError> {
        let a = Attitude::of(eta)?;
        let Attitude {
            sphi,
            cphi,
            sth,
            cth,
            ..
        } = a;
        Ok(crate::PoseTerms {
            kinematics: a.kinematics(),
            kinematics_jacobian: Self::kinematics_derivative_at(&a, nu, false),
            restoring: self.restoring_at(sphi, cphi, sth, cth),
            restoring_jacobian: self.restoring_jacobian_at(sphi, cphi, sth, cth),
            kinematics_transpose_jacobian: match v {
                Some(v) => Self::kinematics_derivative_at(&a, v, true),
                None => M6::zeros(),
            },
        })
    }

    /// The generic pair with roll's and pitch's sines and cosines taken once (g(eta) and
    /// J(eta) both need them): the same values and errors, in the same order.
    #[inline(always)]
    fn state_rates(&self, eta: &V6, nu: &V6, nu_c: &V6, tau: &V6) -> Result<(V6, V6), CoreError> {
        control_core::check_finite("pose eta", eta.as_slice())?;
        control_core::check_finite("velocity nu", nu.as_slice())?;
        control_core::check_finite("current nu_c", nu_c.as_slice())?;
        control_core::check_finite("force tau", tau.as_slice())?;
        let (sphi, cphi) = eta[3].sin_cos();
        let (sth, cth) = eta[4].sin_cos();
        let rhs = tau - self.velocity_forces(nu, nu_c) - self.restoring_at(sphi, cphi, sth, cth);
        let nu_dot = self.mass_inverse() * rhs;
        control_core::check_finite("acceleration nu_dot", nu_dot.as_slice())?;
        Self::check_pitch(eta[4])?;
        let (spsi, cpsi) = eta[5].sin_cos();
        Ok((
            Self::kinematics_at(sphi, cphi, sth, cth, spsi, cpsi) * nu,
            nu_dot,
        ))
    }

    /// Closed form: J = diag(R, T) with R a rotation (inverse R^T) and
    /// T^-1 = [1 0 -s(theta); 0 c(phi) c(theta)s(phi); 0 -s(phi) c(theta)c(phi)]
    /// (Fossen 2011, eq. 2.29).
    fn body_velocity(&self, eta: &V6, eta_dot: &V6) -> Result<V6, CoreError> {
        control_core::check_finite("pose rate eta_dot", eta_dot.as_slice())?;
        control_core::check_finite("pose eta", eta.as_slice())?;
        Self::check_pitch(eta[4])?;
        let (sphi, cphi) = eta[3].sin_cos();
        let (sth, cth) = eta[4].sin_cos();
        let (spsi, cpsi) = eta[5].sin_cos();
        let r = Self::rotation_at(sphi, cphi, sth, cth, spsi, cpsi);
        let v = r.transpose() * eta_dot.fixed_rows::<3>(0);
        let (dphi, dth, dpsi) = (eta_dot[3], eta_dot[4], eta_dot[5]);
        Ok(V6::new(
            v[0],
            v[1],
            v[2],
            dphi - sth * dpsi,
            cphi * dth + cth * sphi * dpsi,
            -sphi * dth + cth * cphi * dpsi,
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    fn sample_nu(k: usize) -> V6 {
        V6::from_fn(|i, _| ((i + 1) as f64 * 0.37 + k as f64 * 1.3).sin() * 0.8)
    }

    #[test]
    fn coriolis_matrices_are_skew_symmetric_and_do_no_work() {
        let rov = Rov6Dof::new(Rov6DofParams {
            center_of_gravity: [0.01, -0.02, 0.03],
            ..Rov6DofParams::bluerov2_heavy()
        })
        .unwrap();
        for k in 0..10 {
            let nu = sample_nu(k);
            for c in [rov.coriolis_rigid(&nu), rov.coriolis_added(&nu)] {
                assert_relative_eq!(c + c.transpose(), M6::zeros(), epsilon = 1e-12);
                assert_relative_eq!(nu.dot(&(c * nu)), 0.0, epsilon = 1e-12);
            }
        }
    }

    #[test]
    fn damping_dissipates_and_its_jacobian_matches_finite_differences() {
        let rov = Rov6Dof::bluerov2_heavy();
        for k in 0..10 {
            let nu = sample_nu(k);
            assert!(nu.dot(&(rov.damping(&nu) * nu)) > 0.0);
            let h = 1e-6;
            let analytic = rov.damping_jacobian(&nu);
            for j in 0..6 {
                let mut e = V6::zeros();
                e[j] = h;
                let fd = (rov.damping(&(nu + e)) * (nu + e) - rov.damping(&(nu - e)) * (nu - e))
                    / (2.0 * h);
                for i in 0..6 {
                    assert_relative_eq!(analytic[(i, j)], fd[i], epsilon = 1e-6);
                }
            }
        }
    }

    #[test]
    fn mass_matrix_is_symmetric_positive_definite() {
        let rov = Rov6Dof::new(Rov6DofParams {
            center_of_gravity: [0.02, 0.01, 0.05],
            ..Rov6DofParams::bluerov2_heavy()
        })
        .unwrap();
        let m = rov.mass();
        assert_relative_eq!(*m, m.transpose(), epsilon = 1e-14);
        assert!(m.symmetric_eigenvalues().iter().all(|l| *l > 0.0));
        assert_relative_eq!(m * rov.mass_inverse(), M6::identity(), epsilon = 1e-12);
    }

    #[test]
    fn restoring_forces_match_the_closed_forms() {
        let rov = Rov6Dof::bluerov2_heavy();
        let p = rov.params().clone();
        // Upright: only the net weight acts, downwards (NED z down: +Z).
        let g0 = rov.restoring(&V6::zeros());
        assert_relative_eq!(g0[2], -(p.weight - p.buoyancy), epsilon = 1e-12);
        assert_relative_eq!(g0[3], 0.0, epsilon = 1e-12);
        // Rolled by phi: eq. 4.6 gives K = (z_g W - z_b B) cos(theta) sin(phi) with z_g = 0.
        let phi = 0.3;
        let g = rov.restoring(&V6::new(0.0, 0.0, 0.0, phi, 0.0, 0.0));
        let zb = p.center_of_buoyancy[2];
        assert_relative_eq!(g[3], -zb * p.buoyancy * phi.sin(), epsilon = 1e-12);
        // The moment opposes the roll (restoring): g enters M nu_dot + ... + g = tau.
        assert!(g[3] > 0.0);
    }

    #[test]
    fn kinematics_is_a_rotation_and_is_singular_at_ninety_degrees_pitch() {
        let rov = Rov6Dof::bluerov2_heavy();
        let eta = V6::new(1.0, 2.0, 3.0, 0.2, -0.3, 1.1);
        let j = rov.kinematics(&eta).unwrap();
        let r = j.fixed_view::<3, 3>(0, 0).into_owned();
        assert_relative_eq!(r * r.transpose(), Matrix3::identity(), epsilon = 1e-12);
        assert_relative_eq!(r.determinant(), 1.0, epsilon = 1e-12);
        assert_relative_eq!(rov.kinematics(&V6::zeros()).unwrap(), M6::identity());
        let singular = V6::new(0.0, 0.0, 0.0, 0.0, std::f64::consts::FRAC_PI_2, 0.0);
        assert!(matches!(
            rov.kinematics(&singular),
            Err(CoreError::OutOfDomain { .. })
        ));
        // Beyond the singularity is outside the domain too (as for the 5-DOF model), not a
        // silently flipped attitude.
        for theta in [1.8, -2.0, 3.0] {
            let beyond = V6::new(0.0, 0.0, 0.0, 0.0, theta, 0.0);
            assert!(matches!(
                rov.kinematics(&beyond),
                Err(CoreError::OutOfDomain {
                    what: "pitch theta",
                    ..
                })
            ));
        }
        let nan = V6::new(0.0, 0.0, 0.0, 0.0, f64::NAN, 0.0);
        assert!(matches!(
            rov.kinematics(&nan),
            Err(CoreError::NonFinite { .. })
        ));
    }

    #[test]
    fn invalid_parameters_name_the_field() {
        let bad = Rov6DofParams {
            quadratic_damping: [1.0, -2.0, 0.0, 0.0, 0.0, 0.0],
            ..Rov6DofParams::bluerov2_heavy()
        };
        match Rov6Dof::new(bad) {
            Err(CoreError::InvalidParameter { what, .. }) => assert_eq!(what, "quadratic_damping"),
            other => panic!("{other:?}"),
        }
        let nan = Rov6DofParams {
            mass: f64::NAN,
            ..Rov6DofParams::bluerov2_heavy()
        };
        assert!(Rov6Dof::new(nan).is_err());
    }

    #[test]
    fn the_generic_plant_reaches_the_closed_form_surge_speed() {
        use crate::{OceanCurrent, VehiclePlant};
        use control_core::{DiscreteDynamics, Rk4};
        let rov = Rov6Dof::bluerov2_heavy();
        let p = rov.params().clone();
        let plant = VehiclePlant::<_, 6, 12>::new(rov, OceanCurrent::None).unwrap();
        let sim = Rk4::new(plant, 0.1, 4).unwrap();
        // 40 N of surge, net weight cancelled in heave: pure surge, no coupling.
        let tau = V6::new(40.0, 0.0, -(p.weight - p.buoyancy), 0.0, 0.0, 0.0);
        let mut x = SVector::<f64, 12>::zeros();
        for k in 0..600 {
            x = sim.step(&x, &tau, k).unwrap();
        }
        // 13.7 u + 141 u^2 = 40.
        let u_inf = (-13.7 + (13.7f64.powi(2) + 4.0 * 141.0 * 40.0).sqrt()) / (2.0 * 141.0);
        assert_relative_eq!(x[6], u_inf, epsilon = 1e-9);
        for i in [1, 2, 3, 4, 5, 7, 8, 9, 10, 11] {
            assert!(x[i].abs() < 1e-9, "state {i} = {}", x[i]);
        }
    }
}
