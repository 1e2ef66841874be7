//! The paper's 5-DOF ROV (Sec. 2, Table 1) and its centre-of-mass-shift variant (Sec. 4.2.4).

use crate::{Error, FossenModel, PoseTerms};
use control_core::Error as CoreError;
use core::f64::consts::FRAC_PI_2;
use nalgebra::{Matrix5, SMatrix, Vector5};

/// Physical parameters of a 5-DOF ROV (surge, sway, heave, pitch, yaw; roll dropped).
///
/// Added-mass derivatives keep Table 1's sign (negative numbers, M_A = -diag(...); note
/// that [`crate::Rov6DofParams`] takes them as **positive** added inertia); damping
/// coefficients are stored positive (Table 1 prints them negative, as hydrodynamic
/// derivatives; eq. 8-10 need positive damping for a dissipative D).
///
/// ```
/// use rov_model::{Rov5Dof, Rov5DofParams};
/// // The paper's vehicle 20 % heavier (mass and weight), the rest as in Table 1.
/// let p = Rov5DofParams::paper();
/// let heavier = Rov5DofParams { mass: p.mass * 1.2, weight: p.weight * 1.2, ..p.clone() };
/// let rov = Rov5Dof::new(heavier)?;
/// assert!((rov.params().mass - 1.2 * p.mass).abs() < 1e-9);
/// assert!(Rov5Dof::new(Rov5DofParams { mass: -1.0, ..p }).is_err());
/// # Ok::<(), rov_model::Error>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields))]
pub struct Rov5DofParams {
    /// Mass m, kg.
    pub mass: f64,
    /// Weight W, N (Table 1 prints "kg"; it is m g with g = 9.81).
    pub weight: f64,
    /// Buoyancy B, N.
    pub buoyancy: f64,
    /// Pitch moment of inertia I_y, kg m^2.
    pub iy: f64,
    /// Yaw moment of inertia I_z, kg m^2.
    pub iz: f64,
    /// Added mass X_u_dot, kg (negative).
    pub xu_dot: f64,
    /// Added mass Y_v_dot, kg (negative).
    pub yv_dot: f64,
    /// Added mass Z_w_dot, kg (negative).
    pub zw_dot: f64,
    /// Added inertia M_q_dot, kg m^2 (negative).
    pub mq_dot: f64,
    /// Added inertia N_r_dot, kg m^2 (negative; Table 1's first "N_r" row).
    pub nr_dot: f64,
    /// Linear damping D_L = diag(X_u, Y_v, Z_w, M_q, N_r), positive (eq. 9 without K_p).
    #[cfg_attr(feature = "serde", serde(with = "control_core::serde_exact"))]
    pub linear_damping: [f64; 5],
    /// Quadratic damping coefficients of D_N = diag(X_|u|u |u|, ...), positive (eq. 10).
    #[cfg_attr(feature = "serde", serde(with = "control_core::serde_exact"))]
    pub quadratic_damping: [f64; 5],
    /// Whether D_N is included (default true: eq. 8 and Table 1 include it, the text's
    /// "nonlinear damping is neglected" notwithstanding).
    pub nonlinear_damping: bool,
    /// Metacentric height GM_L in m (eq. 11); not given by the paper, default 0.
    pub gm_l: f64,
    /// Longitudinal centre-of-mass offset x_g, m (Sec. 4.2.4; default 0).
    pub x_g: f64,
    /// Vertical centre-of-mass offset z_g, m (Sec. 4.2.4; default 0).
    pub z_g: f64,
}

impl Rov5DofParams {
    /// Table 1 of the paper, resolved as in docs/reproduction.md.
    pub fn paper() -> Self {
        Self {
            mass: 4187.5,
            weight: 41_079.38,
            buoyancy: 41_079.38,
            iy: 3587.0,
            iz: 3587.0,
            xu_dot: -3261.0,
            yv_dot: -4664.0,
            zw_dot: -7472.0,
            mq_dot: -4118.0,
            nr_dot: -3708.0,
            linear_damping: [3610.0, 2463.0, 4567.0, 5221.0, 5842.0],
            quadratic_damping: [952.0, 2443.0, 530.0, 1876.0, 2086.0],
            nonlinear_damping: true,
            gm_l: 0.0,
            x_g: 0.0,
            z_g: 0.0,
        }
    }

    /// Sec. 4.2.4: the paper's ROV with its centre of mass at (x_g, 0, z_g) = (0.05, 0, 0.1) m.
    pub fn paper_com_shift() -> Self {
        Self {
            x_g: 0.05,
            z_g: 0.1,
            ..Self::paper()
        }
    }

    /// Checks every parameter.
    ///
    /// # Errors
    /// [`Error::Core`] for a non-finite value, [`Error::InvalidParameter`] for a
    /// non-positive mass, inertia, weight or buoyancy, a weight or buoyancy implausible
    /// for the mass ([`PLAUSIBLE_GRAVITY`]) or a negative damping coefficient,
    /// and the mass-matrix errors of [`Rov5DofParams::mass_matrix_checked`].
    pub fn validate(&self) -> Result<(), Error> {
        let scalars = [
            ("mass m", self.mass),
            ("weight W", self.weight),
            ("buoyancy B", self.buoyancy),
            ("inertia I_y", self.iy),
            ("inertia I_z", self.iz),
            ("added mass X_u_dot", self.xu_dot),
            ("added mass Y_v_dot", self.yv_dot),
            ("added mass Z_w_dot", self.zw_dot),
            ("added inertia M_q_dot", self.mq_dot),
            ("added inertia N_r_dot", self.nr_dot),
            ("GM_L", self.gm_l),
            ("x_g", self.x_g),
            ("z_g", self.z_g),
        ];
        for (name, v) in scalars {
            if !v.is_finite() {
                return Err(Error::InvalidParameter {
                    name,
                    value: v,
                    reason: "must be finite",
                });
            }
        }
        for (name, v) in scalars.iter().take(5) {
            if *v <= 0.0 {
                return Err(Error::InvalidParameter {
                    name,
                    value: *v,
                    reason: "must be strictly positive",
                });
            }
        }
        if !(PLAUSIBLE_MASS.0..=PLAUSIBLE_MASS.1).contains(&self.mass) {
            return Err(Error::InvalidParameter {
                name: "mass m",
                value: self.mass,
                reason: "outside the plausible range PLAUSIBLE_MASS = [1e-3, 1e8] kg",
            });
        }
        let forces = [("weight W", self.weight), ("buoyancy B", self.buoyancy)];
        let offsets = [("GM_L", self.gm_l), ("x_g", self.x_g), ("z_g", self.z_g)];
        let problems = forces
            .iter()
            .map(|&(name, v)| (name, v, force_problem(self.mass, v)))
            .chain(
                offsets
                    .iter()
                    .map(|&(name, v)| (name, v, length_problem(v))),
            );
        for (name, value, problem) in problems {
            if let Some(reason) = problem {
                return Err(Error::InvalidParameter {
                    name,
                    value,
                    reason,
                });
            }
        }
        const DAMPING: [&str; 5] = ["X_u", "Y_v", "Z_w", "M_q", "N_r"];
        const QUAD: [&str; 5] = ["X_|u|u", "Y_|v|v", "Z_|w|w", "M_|q|q", "N_|r|r"];
        for i in 0..5 {
            for (name, v) in [
                (DAMPING[i], self.linear_damping[i]),
                (QUAD[i], self.quadratic_damping[i]),
            ] {
                if !v.is_finite() || v < 0.0 {
                    return Err(Error::InvalidParameter {
                        name,
                        value: v,
                        reason: "damping must be finite and >= 0 (stored positive, Table 1 prints it negative)",
                    });
                }
            }
        }
        self.mass_matrix_checked().map(|_| ())
    }

    /// The inertia matrix M of Sec. 4.2.4 (diagonal when x_g = z_g = 0):
    ///
    /// ```text
    /// [ m - Xu_dot   0            0            m z_g        0          ]
    /// [ 0            m - Yv_dot   0            0            m x_g      ]
    /// [ 0            0            m - Zw_dot  -m x_g        0          ]
    /// [ m z_g        0           -m x_g        Iy - Mq_dot  0          ]
    /// [ 0            m x_g        0            0            Iz - Nr_dot]
    /// ```
    pub fn mass_matrix(&self) -> Matrix5<f64> {
        let m = self.mass;
        let mut mm = Matrix5::from_diagonal(&Vector5::new(
            m - self.xu_dot,
            m - self.yv_dot,
            m - self.zw_dot,
            self.iy - self.mq_dot,
            self.iz - self.nr_dot,
        ));
        mm[(0, 3)] = m * self.z_g;
        mm[(3, 0)] = m * self.z_g;
        mm[(1, 4)] = m * self.x_g;
        mm[(4, 1)] = m * self.x_g;
        mm[(2, 3)] = -m * self.x_g;
        mm[(3, 2)] = -m * self.x_g;
        mm
    }

    /// [`Rov5DofParams::mass_matrix`] with its inverse, after checking that M is symmetric
    /// positive definite.
    ///
    /// # Errors
    /// The errors of [`check_spd`].
    pub fn mass_matrix_checked(&self) -> Result<(Matrix5<f64>, Matrix5<f64>), Error> {
        let mm = self.mass_matrix();
        check_spd(&mm).map(|inv| (mm, inv))
    }
}

/// Checks symmetry and positive definiteness of an inertia matrix; returns its inverse.
///
/// # Errors
/// [`Error::Core`] for non-finite entries, [`Error::MassNotSymmetric`],
/// [`Error::MassNotPositiveDefinite`], [`Error::MassIllConditioned`] when the condition
/// number exceeds [`MAX_MASS_CONDITION`].
pub fn check_spd<const N: usize>(m: &SMatrix<f64, N, N>) -> Result<SMatrix<f64, N, N>, Error> {
    control_core::check_finite("inertia matrix M", m.as_slice())?;
    let asymmetry = (m - m.transpose()).amax();
    if asymmetry > 1e-9 * m.amax().max(1.0) {
        return Err(Error::MassNotSymmetric { asymmetry });
    }
    // The eigen-solver needs a dynamic size when N is generic. Entries beyond 1e150 would
    // overflow inside it (and are no vehicle: see PLAUSIBLE_MASS).
    if m.amax() > 1e150 {
        return Err(Error::MassIllConditioned {
            condition: f64::INFINITY,
            max: MAX_MASS_CONDITION,
        });
    }
    let eig = nalgebra::DMatrix::from_column_slice(N, N, m.as_slice()).symmetric_eigenvalues();
    let (lo, hi) = (eig.min(), eig.amax());
    match m.cholesky() {
        Some(ch) if lo > 0.0 => {
            let condition = hi / lo;
            if condition > MAX_MASS_CONDITION {
                return Err(Error::MassIllConditioned {
                    condition,
                    max: MAX_MASS_CONDITION,
                });
            }
            Ok(ch.inverse())
        }
        _ => Err(Error::MassNotPositiveDefinite { min_eigenvalue: lo }),
    }
}

/// Largest condition number accepted for an inertia matrix M (ratio of its largest to its
/// smallest eigenvalue). The paper's ROV has 3.6, the BlueROV2 Heavy 49; a ratio beyond 1e8
/// means a DOF with (almost) no inertia next to one with a great deal, whose accelerations
/// M^-1 tau lose all their digits (a mass of 1e308 kg next to an inertia of 4 kg m^2 ran and
/// failed late, "acceleration NaN").
pub const MAX_MASS_CONDITION: f64 = 1e8;

/// Plausible range of a vehicle's mass, kg (from a hand-held 10 g micro-ROV to a 100,000 t
/// submarine). Masses outside it are unit errors and give late, unnamed failures (a mass
/// of 5e-324 kg made the accelerations NaN).
pub const PLAUSIBLE_MASS: (f64, f64) = (1e-3, 1e8);

/// Largest plausible length of a vehicle's offsets (centres of gravity and buoyancy, the
/// metacentric height), m: a 1 km offset is a unit error (a GM_L of 1e300 m was accepted
/// and made the first acceleration NaN).
pub const PLAUSIBLE_LENGTH: f64 = 1e3;

/// Plausible range of weight / mass and of buoyancy / mass, m/s^2: half to twice standard
/// gravity. Weight is m g; buoyancy rho g V is within a few per cent of it for an ROV (the
/// paper's is neutral, the BlueROV2 Heavy 0.7 % light). Outside this band the numbers are
/// unit errors (a weight in N where kN was meant, a buoyancy of 1e7 N on a 13.5 kg
/// vehicle) that otherwise surface late as a thrust the thrusters cannot give or a NaN.
pub const PLAUSIBLE_GRAVITY: (f64, f64) = (4.903325, 19.6133);

/// Why a weight or buoyancy is implausible for the mass ([`PLAUSIBLE_GRAVITY`]), if it is.
pub(crate) fn force_problem(mass: f64, force: f64) -> Option<&'static str> {
    (!(PLAUSIBLE_GRAVITY.0..=PLAUSIBLE_GRAVITY.1).contains(&(force / mass))).then_some(
        "implausible for the mass: it must lie between m g/2 and 2 m g \
         (PLAUSIBLE_GRAVITY = [4.9, 19.6] m/s^2 per kg of mass)",
    )
}

/// Why an offset is implausible ([`PLAUSIBLE_LENGTH`]), if it is.
pub(crate) fn length_problem(length: f64) -> Option<&'static str> {
    (length.abs() > PLAUSIBLE_LENGTH)
        .then_some("longer than PLAUSIBLE_LENGTH = 1000 m (a unit error)")
}

impl Default for Rov5DofParams {
    fn default() -> Self {
        Self::paper()
    }
}

/// The paper's 5-DOF ROV: state eta = [xi, eta, zeta, theta, psi], nu = [u, v, w, q, r],
/// tau = [X, Y, Z, M, N] (Sec. 2).
///
/// Units and frames: xi, eta, zeta in m in the earth-fixed NED frame (north, east, down),
/// pitch theta and yaw psi in rad (zyx Euler angles, roll fixed at 0); u, v, w in m/s and
/// q, r in rad/s in the body frame (x forward, y starboard, z down); X, Y, Z in N and M, N
/// in N m about the body axes.
///
/// - J(eta): eq. 2-4 (roll = 0); defined for |theta| < pi/2.
/// - M: Table 1 (diagonal) or Sec. 4.2.4 (centre-of-mass shift).
/// - C_RB and C_A: eq. 6 and 7 exactly (no centre-of-mass terms in C, as printed).
/// - D = D_L + D_N: eq. 8-10 with Table 1's coefficients made positive; D_N switchable.
/// - g(eta) = [(W - B) sin theta, 0, -(W - B) cos theta, W (GM_L + z_g) sin theta + W x_g cos theta, 0]:
///   eq. 11 when x_g = z_g = 0, Sec. 4.2.4's g_4 when GM_L = 0, and Fossen's heave/surge
///   terms for a vehicle that is not neutrally buoyant (zero for the paper's W = B).
///
/// ```
/// use rov_model::{FossenModel, Rov5Dof};
/// use nalgebra::Vector5;
/// let rov = Rov5Dof::paper();
/// assert_eq!(rov.mass()[(0, 0)], 7448.5);
/// let nu = Vector5::new(0.5, 0.1, 0.0, 0.0, 0.05);
/// // Coriolis forces do no work: nu^T C(nu) nu = 0.
/// assert!((nu.transpose() * rov.coriolis(&nu) * nu)[0].abs() < 1e-9);
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct Rov5Dof {
    params: Rov5DofParams,
    mass: Matrix5<f64>,
    mass_inv: Matrix5<f64>,
}

impl Rov5Dof {
    /// h(nu, nu_c) = C_RB(nu) nu + C_A(nu_r) nu_r + D(nu_r) nu_r (eq. 6-10 multiplied out)
    /// and, when `with_jacobian`, dh/dnu (zeros otherwise): the closed forms behind
    /// [`FossenModel::velocity_forces`] and its Jacobian, sharing their set-up.
    // Always inlined: its two results (30 numbers) were otherwise returned through memory
    // with a `memcpy`, a tenth of an NMPC stage linearisation.
    #[inline(always)]
    fn velocity_forces_closed_form(
        &self,
        nu: &Vector5<f64>,
        nu_c: &Vector5<f64>,
        with_jacobian: bool,
    ) -> (Vector5<f64>, Matrix5<f64>) {
        let p = &self.params;
        let m = p.mass;
        let (u, v, w, q, r) = (nu[0], nu[1], nu[2], nu[3], nu[4]);
        let nr = nu - nu_c;
        let (ur, vr, wr, qr, rr) = (nr[0], nr[1], nr[2], nr[3], nr[4]);
        let (xu, yv, zw) = (p.xu_dot, p.yv_dot, p.zw_dot);
        let (dl, dn) = self.damping_coefficients();
        let dn_abs = dn.component_mul(&nr.abs());
        let rigid = Vector5::new(m * (w * q - v * r), m * u * r, -m * u * q, 0.0, 0.0);
        let added = Vector5::new(
            -zw * wr * qr + yv * vr * rr,
            -xu * ur * rr,
            xu * ur * qr,
            (zw - xu) * ur * wr,
            (xu - yv) * ur * vr,
        );
        let damping = (dl + dn_abs).component_mul(&nr);
        let h = rigid + added + damping;
        if !with_jacobian {
            return (h, Matrix5::zeros());
        }
        #[rustfmt::skip]
        let mut jac = Matrix5::new(
            0.0,                    -m * r + yv * rr,  m * q - zw * qr,      m * w - zw * wr, -m * v + yv * vr,
            m * r - xu * rr,        0.0,               0.0,                  0.0,             m * u - xu * ur,
            -m * q + xu * qr,       0.0,               0.0,                  -m * u + xu * ur, 0.0,
            (zw - xu) * wr,         0.0,               (zw - xu) * ur,       0.0,             0.0,
            (xu - yv) * vr,         (xu - yv) * ur,    0.0,                  0.0,             0.0,
        );
        let d = dl + dn_abs * 2.0;
        for i in 0..5 {
            jac[(i, i)] += d[i];
        }
        (h, jac)
    }

    /// Builds the model after [`Rov5DofParams::validate`].
    ///
    /// # Errors
    /// Whatever validation reports.
    pub fn new(params: Rov5DofParams) -> Result<Self, Error> {
        params.validate()?;
        let (mass, mass_inv) = params.mass_matrix_checked()?;
        Ok(Self {
            params,
            mass,
            mass_inv,
        })
    }

    /// The paper's ROV (Table 1, D_N on, GM_L = 0, no centre-of-mass shift).
    pub fn paper() -> Self {
        Self::new(Rov5DofParams::paper()).expect("the paper preset is valid")
    }

    /// The paper's ROV with the Sec. 4.2.4 centre-of-mass shift (x_g = 0.05 m, z_g = 0.1 m).
    pub fn paper_com_shift() -> Self {
        Self::new(Rov5DofParams::paper_com_shift()).expect("the paper preset is valid")
    }

    /// The parameters.
    pub fn params(&self) -> &Rov5DofParams {
        &self.params
    }

    /// The damping coefficients actually in use: (linear, quadratic), the latter zero when
    /// D_N is switched off.
    #[inline]
    fn damping_coefficients(&self) -> (Vector5<f64>, Vector5<f64>) {
        let dl = Vector5::from(self.params.linear_damping);
        let dn = if self.params.nonlinear_damping {
            Vector5::from(self.params.quadratic_damping)
        } else {
            Vector5::zeros()
        };
        (dl, dn)
    }

    /// g(eta) of eq. 11 from sin and cos of the pitch.
    #[inline(always)]
    fn restoring_at(&self, s: f64, c: f64) -> Vector5<f64> {
        let p = &self.params;
        let wb = p.weight - p.buoyancy;
        Vector5::new(
            wb * s,
            0.0,
            -wb * c,
            p.weight * (p.gm_l + p.z_g) * s + p.weight * p.x_g * c,
            0.0,
        )
    }

    /// J(eta) of eq. 2-4 from sin and cos of pitch (st, ct) and yaw (sp, cp).
    #[inline(always)]
    fn kinematics_at(st: f64, ct: f64, sp: f64, cp: f64) -> Matrix5<f64> {
        #[rustfmt::skip]
        let j = Matrix5::new(
            ct * cp, -sp, st * cp, 0.0, 0.0,
            ct * sp, cp,  st * sp, 0.0, 0.0,
            -st,     0.0, ct,      0.0, 0.0,
            0.0,     0.0, 0.0,     1.0, 0.0,
            0.0,     0.0, 0.0,     0.0, 1.0 / ct,
        );
        j
    }

    /// dg/d eta of eq. 11 from sin and cos of the pitch.
    #[inline(always)]
    fn restoring_jacobian_at(&self, s: f64, c: f64) -> Matrix5<f64> {
        let p = &self.params;
        let wb = p.weight - p.buoyancy;
        let mut jac = Matrix5::zeros();
        jac[(0, 3)] = wb * c;
        jac[(2, 3)] = wb * s;
        jac[(3, 3)] = p.weight * (p.gm_l + p.z_g) * c - p.weight * p.x_g * s;
        jac
    }

    /// d(J(eta) nu)/d eta from sin and cos of pitch and yaw.
    #[inline(always)]
    fn kinematics_jacobian_at(
        st: f64,
        ct: f64,
        sp: f64,
        cp: f64,
        nu: &Vector5<f64>,
    ) -> Matrix5<f64> {
        let (u, v, w, r) = (nu[0], nu[1], nu[2], nu[4]);
        let mut jac = Matrix5::zeros();
        // d/dtheta
        jac[(0, 3)] = -st * cp * u + ct * cp * w;
        jac[(1, 3)] = -st * sp * u + ct * sp * w;
        jac[(2, 3)] = -ct * u - st * w;
        jac[(4, 3)] = r * st / (ct * ct);
        // d/dpsi
        jac[(0, 4)] = -ct * sp * u - cp * v - st * sp * w;
        jac[(1, 4)] = ct * cp * u - sp * v + st * cp * w;
        jac
    }

    /// d(J(eta)^T v)/d eta from sin and cos of pitch and yaw.
    #[inline(always)]
    fn kinematics_transpose_jacobian_at(
        st: f64,
        ct: f64,
        sp: f64,
        cp: f64,
        v: &Vector5<f64>,
    ) -> Matrix5<f64> {
        let (a, b, c, r) = (v[0], v[1], v[2], v[4]);
        let mut d = Matrix5::zeros();
        // R^T v = [cp ct a + sp ct b - st c, -sp a + cp b, cp st a + sp st b + ct c].
        d[(0, 3)] = -cp * st * a - sp * st * b - ct * c;
        d[(2, 3)] = cp * ct * a + sp * ct * b - st * c;
        d[(0, 4)] = -sp * ct * a + cp * ct * b;
        d[(1, 4)] = -cp * a - sp * b;
        d[(2, 4)] = -sp * st * a + cp * st * b;
        // The rate block [[1, 0], [0, 1 / cos(theta)]] transposed: psi_dot's row feels
        // r / cos(theta), whose pitch derivative is r sin(theta) / cos^2(theta).
        d[(4, 3)] = r * st / (ct * ct);
        d
    }

    #[inline(always)]
    fn check_pitch(theta: f64) -> Result<(), CoreError> {
        if !theta.is_finite() {
            return Err(CoreError::NonFinite {
                what: "pitch theta",
                index: 3,
                value: theta,
            });
        }
        if theta.abs() >= FRAC_PI_2 - 1e-9 {
            return Err(CoreError::OutOfDomain {
                what: "pitch theta",
                value: theta,
                reason: "|theta| must stay below pi/2 (Euler-angle singularity of J(eta), eq. 4)",
            });
        }
        Ok(())
    }
}

impl FossenModel<5> for Rov5Dof {
    /// Surge, sway, heave, pitch, yaw (roll dropped, the paper's Sec. 2).
    fn dofs(&self) -> control_core::DofSet<5> {
        control_core::DofSet::NO_ROLL
    }
    fn mass(&self) -> &Matrix5<f64> {
        &self.mass
    }

    #[inline]
    fn mass_inverse(&self) -> &Matrix5<f64> {
        &self.mass_inv
    }

    /// Eq. 6.
    fn coriolis_rigid(&self, nu: &Vector5<f64>) -> Matrix5<f64> {
        let m = self.params.mass;
        let (u, v, w) = (nu[0], nu[1], nu[2]);
        #[rustfmt::skip]
        let c = Matrix5::new(
            0.0,    0.0,    0.0,    m * w,  -m * v,
            0.0,    0.0,    0.0,    0.0,    m * u,
            0.0,    0.0,    0.0,    -m * u, 0.0,
            -m * w, 0.0,    m * u,  0.0,    0.0,
            m * v,  -m * u, 0.0,    0.0,    0.0,
        );
        c
    }

    /// Eq. 7 (with Table 1's negative added-mass derivatives).
    fn coriolis_added(&self, nu_r: &Vector5<f64>) -> Matrix5<f64> {
        let p = &self.params;
        let (u, v, w) = (nu_r[0], nu_r[1], nu_r[2]);
        let (xu, yv, zw) = (p.xu_dot, p.yv_dot, p.zw_dot);
        #[rustfmt::skip]
        let c = Matrix5::new(
            0.0,     0.0,     0.0,     -zw * w, yv * v,
            0.0,     0.0,     0.0,     0.0,     -xu * u,
            0.0,     0.0,     0.0,     xu * u,  0.0,
            zw * w,  0.0,     -xu * u, 0.0,     0.0,
            -yv * v, xu * u,  0.0,     0.0,     0.0,
        );
        c
    }

    /// Eq. 8-10: D_L + D_N(|nu_r|).
    fn damping(&self, nu_r: &Vector5<f64>) -> Matrix5<f64> {
        let (dl, dn) = self.damping_coefficients();
        Matrix5::from_diagonal(&(dl + dn.component_mul(&nu_r.abs())))
    }

    #[inline(always)]
    fn restoring(&self, eta: &Vector5<f64>) -> Vector5<f64> {
        let (s, c) = eta[3].sin_cos();
        self.restoring_at(s, c)
    }

    /// Eq. 2-4.
    #[inline(always)]
    fn kinematics(&self, eta: &Vector5<f64>) -> Result<Matrix5<f64>, CoreError> {
        Self::check_pitch(eta[3])?;
        control_core::check_finite("yaw psi", &[eta[4]])?;
        let (st, ct) = eta[3].sin_cos();
        let (sp, cp) = eta[4].sin_cos();
        Ok(Self::kinematics_at(st, ct, sp, cp))
    }

    /// The generic pair with the pitch's sine and cosine taken once (g(eta) and J(eta)
    /// both need them): the same values and errors, in the same order.
    #[inline(always)]
    fn state_rates(
        &self,
        eta: &Vector5<f64>,
        nu: &Vector5<f64>,
        nu_c: &Vector5<f64>,
        tau: &Vector5<f64>,
    ) -> Result<(Vector5<f64>, Vector5<f64>), CoreError> {
        control_core::check_finite("pose eta", eta.as_slice())?;
        control_core::check_finite("velocity nu", nu.as_slice())?;
        control_core::check_finite("current nu_c", nu_c.as_slice())?;
        control_core::check_finite("force tau", tau.as_slice())?;
        let (st, ct) = eta[3].sin_cos();
        let rhs = tau - self.velocity_forces(nu, nu_c) - self.restoring_at(st, ct);
        let nu_dot = self.mass_inverse() * rhs;
        control_core::check_finite("acceleration nu_dot", nu_dot.as_slice())?;
        Self::check_pitch(eta[3])?;
        let (sp, cp) = eta[4].sin_cos();
        Ok((Self::kinematics_at(st, ct, sp, cp) * nu, nu_dot))
    }

    /// Closed form: J = diag(R(theta, psi), 1, 1/cos(theta)) with R a rotation, so
    /// nu = (R^T p_dot, theta_dot, cos(theta) psi_dot).
    fn body_velocity(
        &self,
        eta: &Vector5<f64>,
        eta_dot: &Vector5<f64>,
    ) -> Result<Vector5<f64>, CoreError> {
        control_core::check_finite("pose rate eta_dot", eta_dot.as_slice())?;
        Self::check_pitch(eta[3])?;
        control_core::check_finite("yaw psi", &[eta[4]])?;
        let (st, ct) = eta[3].sin_cos();
        let (sp, cp) = eta[4].sin_cos();
        let (x, y, z) = (eta_dot[0], eta_dot[1], eta_dot[2]);
        Ok(Vector5::new(
            ct * cp * x + ct * sp * y - st * z,
            -sp * x + cp * y,
            st * cp * x + st * sp * y + ct * z,
            eta_dot[3],
            ct * eta_dot[4],
        ))
    }

    /// Closed form of C_RB(nu) nu + C_A(nu_r) nu_r + D(nu_r) nu_r (eq. 6-10 multiplied
    /// out; the generic method builds three 5x5 matrices and multiplies): the same values,
    /// a fraction of the work, on the hot path of every derivative.
    #[inline(always)]
    fn velocity_forces(&self, nu: &Vector5<f64>, nu_c: &Vector5<f64>) -> Vector5<f64> {
        self.velocity_forces_closed_form(nu, nu_c, false).0
    }

    /// Closed form of d(C_RB(nu) nu + C_A(nu_r) nu_r + D(nu_r) nu_r)/dnu (the generic
    /// method evaluates C at N + 1 points); checked against finite differences and against
    /// the generic form in the tests.
    #[inline(always)]
    fn velocity_forces_jacobian(&self, nu: &Vector5<f64>, nu_c: &Vector5<f64>) -> Matrix5<f64> {
        self.velocity_forces_closed_form(nu, nu_c, true).1
    }

    /// Both closed forms from one set-up.
    #[inline(always)]
    fn velocity_forces_with_jacobian(
        &self,
        nu: &Vector5<f64>,
        nu_c: &Vector5<f64>,
    ) -> (Vector5<f64>, Matrix5<f64>) {
        self.velocity_forces_closed_form(nu, nu_c, true)
    }

    /// Closed form of d(C_A(nu_r) nu_r)/dnu_r (eq. 7 multiplied out). The generic method
    /// builds C_A at N + 1 points and multiplies; this is the same matrix entry for entry
    /// (each entry's products and sums in the generic order, so bit for bit: the tests
    /// compare it with the trait's default), taken at every RK4 stage of an estimator with
    /// an earth-fixed current.
    #[inline(always)]
    fn coriolis_added_jacobian(&self, nu_r: &Vector5<f64>) -> Matrix5<f64> {
        let p = &self.params;
        let (u, v, w, q, r) = (nu_r[0], nu_r[1], nu_r[2], nu_r[3], nu_r[4]);
        let (xu, yv, zw) = (p.xu_dot, p.yv_dot, p.zw_dot);
        // Column j is C_A(nu_r) e_j + C_A(e_j) nu_r; C_A depends on u, v, w only.
        #[rustfmt::skip]
        let jac = Matrix5::new(
            0.0,                yv * r,            -zw * q,            -zw * w, yv * v,
            -xu * r,            0.0,               0.0,                0.0,     -xu * u,
            xu * q,             0.0,               0.0,                xu * u,  0.0,
            zw * w + -xu * w,   0.0,               -xu * u + zw * u,   0.0,     0.0,
            -yv * v + xu * v,   xu * u + -yv * u,  0.0,                0.0,     0.0,
        );
        jac
    }

    /// d(D(nu) nu)/dnu = diag(d_L + 2 d_N |nu|) (the derivative of nu |nu| is 2 |nu|).
    #[inline(always)]
    fn damping_jacobian(&self, nu_r: &Vector5<f64>) -> Matrix5<f64> {
        let (dl, dn) = self.damping_coefficients();
        Matrix5::from_diagonal(&(dl + dn.component_mul(&nu_r.abs()) * 2.0))
    }

    #[inline(always)]
    fn restoring_jacobian(&self, eta: &Vector5<f64>) -> Matrix5<f64> {
        let (s, c) = eta[3].sin_cos();
        self.restoring_jacobian_at(s, c)
    }

    #[inline(always)]
    fn kinematics_jacobian(
        &self,
        eta: &Vector5<f64>,
        nu: &Vector5<f64>,
    ) -> Result<Matrix5<f64>, CoreError> {
        Self::check_pitch(eta[3])?;
        let (st, ct) = eta[3].sin_cos();
        let (sp, cp) = eta[4].sin_cos();
        Ok(Self::kinematics_jacobian_at(st, ct, sp, cp, nu))
    }

    /// The five pose terms from one sine and cosine of pitch and of yaw (each method alone
    /// takes its own): the same values and errors as the methods, in their order.
    #[inline(always)]
    fn pose_terms(
        &self,
        eta: &Vector5<f64>,
        nu: &Vector5<f64>,
        v: Option<&Vector5<f64>>,
    ) -> Result<PoseTerms<5>, CoreError> {
        Self::check_pitch(eta[3])?;
        control_core::check_finite("yaw psi", &[eta[4]])?;
        let (st, ct) = eta[3].sin_cos();
        let (sp, cp) = eta[4].sin_cos();
        Ok(PoseTerms {
            kinematics: Self::kinematics_at(st, ct, sp, cp),
            kinematics_jacobian: Self::kinematics_jacobian_at(st, ct, sp, cp, nu),
            restoring: self.restoring_at(st, ct),
            restoring_jacobian: self.restoring_jacobian_at(st, ct),
            kinematics_transpose_jacobian: match v {
                Some(v) => Self::kinematics_transpose_jacobian_at(st, ct, sp, cp, v),
                None => Matrix5::zeros(),
            },
        })
    }

    /// Closed form: J^T v on the translations is R(theta, psi)^T v (roll 0); its pitch
    /// and yaw derivatives from one pair of sines and cosines each. The rotations' rows
    /// (pitch and yaw rates from the angular part of v through the rate block of J) are
    /// those of the default.
    #[inline(always)]
    fn kinematics_transpose_jacobian(
        &self,
        eta: &Vector5<f64>,
        v: &Vector5<f64>,
    ) -> Result<Matrix5<f64>, CoreError> {
        Self::check_pitch(eta[3])?;
        let (st, ct) = eta[3].sin_cos();
        let (sp, cp) = eta[4].sin_cos();
        Ok(Self::kinematics_transpose_jacobian_at(st, ct, sp, cp, v))
    }
}
