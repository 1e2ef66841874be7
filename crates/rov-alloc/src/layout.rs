//! Thruster layouts: the configuration matrix B (tau = B f), limits and the pseudo-inverse.

use crate::Error;
use control_core::Polytope;
use nalgebra::{DMatrix, SMatrix, SVector, Vector3};

pub use control_core::Dof;

/// One thruster: where it sits, where it pushes and how hard it can push.
///
/// ```
/// use rov_alloc::{Dof, Thruster, ThrusterLayout};
/// use nalgebra::Vector3;
/// // A surface vessel: two stern thrusters 0.5 m either side and a bow tunnel thruster.
/// let thrusters = [
///     Thruster::symmetric(Vector3::new(-1.0, -0.5, 0.0), Vector3::x(), 50.0),
///     Thruster::symmetric(Vector3::new(-1.0, 0.5, 0.0), Vector3::x(), 50.0),
///     Thruster { position: Vector3::new(1.0, 0.0, 0.0), direction: Vector3::y(), min_thrust: -20.0, max_thrust: 20.0 },
/// ];
/// let layout = ThrusterLayout::from_geometry(&thrusters, [Dof::Surge, Dof::Sway, Dof::Yaw])?;
/// assert_eq!(layout.matrix().ncols(), 3);
/// # Ok::<(), rov_alloc::Error>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields))]
pub struct Thruster {
    /// Position in the body frame relative to the origin of the model, m.
    pub position: Vector3<f64>,
    /// Direction of positive thrust in the body frame (normalised on construction).
    pub direction: Vector3<f64>,
    /// Largest reverse thrust, N (<= 0).
    pub min_thrust: f64,
    /// Largest forward thrust, N (>= 0).
    pub max_thrust: f64,
}

impl Thruster {
    /// A thruster with symmetric limits |f| <= `max_thrust`.
    ///
    /// ```
    /// use rov_alloc::Thruster;
    /// use nalgebra::Vector3;
    /// // 40 N either way, 0.2 m aft and 0.1 m to starboard, pushing forwards.
    /// let t = Thruster::symmetric(Vector3::new(-0.2, 0.1, 0.0), Vector3::x(), 40.0);
    /// assert_eq!((t.min_thrust, t.max_thrust), (-40.0, 40.0));
    /// ```
    pub fn symmetric(position: Vector3<f64>, direction: Vector3<f64>, max_thrust: f64) -> Self {
        Self {
            position,
            direction,
            min_thrust: -max_thrust,
            max_thrust,
        }
    }

    /// The 6-DOF wrench of unit thrust: [d; r x d].
    ///
    /// # Errors
    /// [`Error::ZeroDirection`] (with `index`) for a zero or non-finite direction.
    ///
    /// ```
    /// use rov_alloc::Thruster;
    /// use nalgebra::Vector3;
    /// // Forward thrust 0.1 m to starboard of the centre also yaws the vehicle to port.
    /// let t = Thruster::symmetric(Vector3::new(0.0, 0.1, 0.0), Vector3::x(), 40.0);
    /// let w = t.unit_wrench(0)?;
    /// assert_eq!(w[0], 1.0);                          // surge
    /// assert!((w[5] + 0.1).abs() < 1e-12);             // yaw moment r x d = -0.1
    /// assert!(Thruster::symmetric(Vector3::zeros(), Vector3::zeros(), 40.0).unit_wrench(3).is_err());
    /// # Ok::<(), rov_alloc::Error>(())
    /// ```
    pub fn unit_wrench(&self, index: usize) -> Result<[f64; 6], Error> {
        control_core::check_finite("thruster position", self.position.as_slice())?;
        control_core::check_finite("thruster direction", self.direction.as_slice())?;
        let n = self.direction.norm();
        if n < 1e-12 {
            return Err(Error::ZeroDirection { thruster: index });
        }
        let d = self.direction / n;
        let m = self.position.cross(&d);
        Ok([d.x, d.y, d.z, m.x, m.y, m.z])
    }
}

/// A thruster configuration for N controlled DOFs and M thrusters: tau = B f, with box
/// limits on f and the Moore-Penrose pseudo-inverse B+ = B^T (B B^T)^-1 precomputed.
///
/// ```
/// use rov_alloc::ThrusterLayout;
/// let layout = ThrusterLayout::paper();
/// // B B+ = I: the pseudo-inverse allocation reproduces any wrench when unsaturated.
/// let bbp = layout.matrix() * layout.pseudo_inverse();
/// assert!((bbp - nalgebra::Matrix5::identity()).amax() < 1e-12);
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct ThrusterLayout<const N: usize, const M: usize> {
    matrix: SMatrix<f64, N, M>,
    pinv: SMatrix<f64, M, N>,
    lower: SVector<f64, M>,
    upper: SVector<f64, M>,
    dofs: [Dof; N],
}

impl<const N: usize, const M: usize> ThrusterLayout<N, M> {
    /// A layout from its configuration matrix and per-thruster limits `lower <= f <= upper`.
    ///
    /// ```
    /// use rov_alloc::{Dof, PseudoInverse, Saturation, ThrustAllocator, ThrusterLayout};
    /// use nalgebra::{SMatrix, Vector3, Vector4};
    /// // A surface vessel (surge, sway, yaw) with four thrusters: two aft (surge, yawing
    /// // by +-0.5 m lever), a bow and a stern tunnel thruster (sway at +-2 m).
    /// let b = SMatrix::<f64, 3, 4>::new(
    ///     1.0, 1.0, 0.0, 0.0,
    ///     0.0, 0.0, 1.0, 1.0,
    ///     -0.5, 0.5, 2.0, -2.0,
    /// );
    /// let limits = Vector4::repeat(100.0);
    /// let layout = ThrusterLayout::from_matrix(b, -limits, limits, [Dof::Surge, Dof::Sway, Dof::Yaw])?;
    /// let mut alloc = PseudoInverse::new(layout, Saturation::Clip);
    /// let tau = Vector3::new(50.0, 10.0, 5.0);
    /// let a = alloc.allocate(&tau)?;
    /// assert!((b * a.forces - tau).amax() < 1e-12); // within limits: exactly tau
    /// # Ok::<(), rov_alloc::Error>(())
    /// ```
    ///
    /// # Errors
    /// Non-finite entries, [`Error::InvalidLimit`] unless `lower_i <= 0 <= upper_i` and
    /// `lower_i < upper_i` with both within +-[`crate::MAX_THRUST`] and a range of at
    /// least [`crate::MIN_THRUST_RANGE`], [`Error::RankDeficient`] unless B has full row rank N,
    /// [`Error::IllConditioned`] when its condition number exceeds [`crate::MAX_CONDITION`].
    pub fn from_matrix(
        matrix: SMatrix<f64, N, M>,
        lower: SVector<f64, M>,
        upper: SVector<f64, M>,
        dofs: [Dof; N],
    ) -> Result<Self, Error> {
        control_core::check_finite("configuration matrix B", matrix.as_slice())?;
        if matrix.amax() > 1e100 {
            return Err(Error::InvalidSetting {
                name: "configuration matrix B entry",
                value: matrix.amax(),
                reason: "entries beyond 1e100 overflow the rank check",
            });
        }
        for i in 0..M {
            let (lo, up) = (lower[i], upper[i]);
            let reason = if !lo.is_finite() || !up.is_finite() {
                Some("limits must be finite")
            } else if lo > 0.0 || up < 0.0 {
                Some("zero thrust must be allowed (lower <= 0 <= upper)")
            } else if lo >= up {
                Some("the range must be non-empty (lower < upper)")
            } else if lo < -crate::MAX_THRUST || up > crate::MAX_THRUST {
                Some("beyond MAX_THRUST = 1e7 N: no thruster delivers this (a unit error?)")
            } else if up - lo < crate::MIN_THRUST_RANGE {
                Some("range below MIN_THRUST_RANGE = 1e-6 N: the thruster can do nothing")
            } else {
                None
            };
            if let Some(reason) = reason {
                return Err(Error::InvalidLimit {
                    thruster: i,
                    lower: lo,
                    upper: up,
                    reason,
                });
            }
        }
        Self::assemble(matrix, lower, upper, dofs)
    }

    /// Rank check and pseudo-inverse of an already validated matrix and limits.
    fn assemble(
        matrix: SMatrix<f64, N, M>,
        lower: SVector<f64, M>,
        upper: SVector<f64, M>,
        dofs: [Dof; N],
    ) -> Result<Self, Error> {
        // Rank by SVD (nalgebra's SVD needs a dynamic size when N and M are generic).
        let dm = DMatrix::from_column_slice(N, M, matrix.as_slice());
        let sv = dm.singular_values();
        let smax = sv.max();
        let smin = if N > M { 0.0 } else { sv.min() };
        let rank = sv.iter().filter(|s| **s > 1e-10 * smax.max(1e-300)).count();
        if N > M || rank < N {
            return Err(Error::RankDeficient {
                rank,
                dofs: N,
                smallest_singular_value: smin,
            });
        }
        if smax / smin > crate::MAX_CONDITION {
            return Err(Error::IllConditioned {
                condition: smax / smin,
                max: crate::MAX_CONDITION,
                smallest_singular_value: smin,
            });
        }
        let bbt = matrix * matrix.transpose();
        let inv = bbt
            .cholesky()
            .ok_or(Error::RankDeficient {
                rank,
                dofs: N,
                smallest_singular_value: smin,
            })?
            .inverse();
        let pinv = matrix.transpose() * inv;
        Ok(Self {
            matrix,
            pinv,
            lower,
            upper,
            dofs,
        })
    }

    /// A layout from thruster geometry: column i of B is thruster i's unit wrench
    /// [d_i; r_i x d_i] restricted to the controlled `dofs` (in that order).
    ///
    /// # Errors
    /// As [`ThrusterLayout::from_matrix`], plus [`Error::ZeroDirection`].
    pub fn from_geometry(thrusters: &[Thruster; M], dofs: [Dof; N]) -> Result<Self, Error> {
        let mut b = SMatrix::<f64, N, M>::zeros();
        for (j, t) in thrusters.iter().enumerate() {
            let w = t.unit_wrench(j)?;
            for (r, dof) in dofs.iter().enumerate() {
                b[(r, j)] = w[dof.index()];
            }
        }
        let lower = SVector::from_fn(|i, _| thrusters[i].min_thrust);
        let upper = SVector::from_fn(|i, _| thrusters[i].max_thrust);
        Self::from_matrix(b, lower, upper, dofs)
    }

    /// The same layout with thruster `index` out of service: its column of B is zeroed and
    /// its limits set to [0, 0], so the pseudo-inverse re-allocates the wrench over the
    /// others (row `index` of B+ becomes zero) and the feasible polytope shrinks to what the
    /// remaining thrusters can do.
    ///
    /// # Errors
    /// [`Error::InvalidSetting`] for an index out of range, [`Error::RankDeficient`] when
    /// the remaining thrusters cannot actuate every controlled DOF.
    pub fn with_disabled(&self, index: usize) -> Result<Self, Error> {
        if index >= M {
            return Err(Error::InvalidSetting {
                name: "disabled thruster index",
                value: index as f64,
                reason: "no thruster with this index",
            });
        }
        let mut matrix = self.matrix;
        matrix.column_mut(index).fill(0.0);
        let (mut lower, mut upper) = (self.lower, self.upper);
        lower[index] = 0.0;
        upper[index] = 0.0;
        Self::assemble(matrix, lower, upper, self.dofs)
    }

    /// The configuration matrix B (tau = B f).
    ///
    /// ```
    /// use rov_alloc::ThrusterLayout;
    /// let b = ThrusterLayout::paper().matrix().clone();
    /// assert_eq!((b.nrows(), b.ncols()), (5, 6));      // 5 controlled DOFs, 6 thrusters
    /// ```
    pub fn matrix(&self) -> &SMatrix<f64, N, M> {
        &self.matrix
    }

    /// The pseudo-inverse B+ (f = B+ tau is the least-norm force vector realising tau).
    ///
    /// ```
    /// use rov_alloc::ThrusterLayout;
    /// use nalgebra::Matrix5;
    /// let layout = ThrusterLayout::paper();
    /// // B B+ = I: every wrench is realisable (the layout is fully actuated).
    /// assert!((layout.matrix() * layout.pseudo_inverse() - Matrix5::identity()).amax() < 1e-12);
    /// ```
    pub fn pseudo_inverse(&self) -> &SMatrix<f64, M, N> {
        &self.pinv
    }

    /// Lower (reverse) thrust limits, N.
    ///
    /// ```
    /// use rov_alloc::ThrusterLayout;
    /// let layout = ThrusterLayout::paper();
    /// assert_eq!(layout.lower()[0], -3600.0);          // horizontal thrusters
    /// assert_eq!(layout.lower()[5], -2600.0);          // vertical thrusters
    /// ```
    pub fn lower(&self) -> &SVector<f64, M> {
        &self.lower
    }

    /// Upper (forward) thrust limits, N.
    ///
    /// ```
    /// use rov_alloc::ThrusterLayout;
    /// assert_eq!(ThrusterLayout::paper().upper()[4], 2600.0);
    /// ```
    pub fn upper(&self) -> &SVector<f64, M> {
        &self.upper
    }

    /// The controlled DOFs, in the order of tau.
    ///
    /// ```
    /// use rov_alloc::{Dof, ThrusterLayout};
    /// assert_eq!(ThrusterLayout::paper().dofs(), &[Dof::Surge, Dof::Sway, Dof::Heave, Dof::Pitch, Dof::Yaw]);
    /// ```
    pub fn dofs(&self) -> &[Dof; N] {
        &self.dofs
    }

    /// The wrench B f produced by thruster forces f.
    ///
    /// ```
    /// use rov_alloc::ThrusterLayout;
    /// use nalgebra::{Vector5, Vector6};
    /// let layout = ThrusterLayout::paper();
    /// let tau = Vector5::new(500.0, -200.0, 100.0, 0.0, 50.0);
    /// let f = layout.pseudo_inverse() * tau;
    /// assert!((layout.wrench(&f) - tau).amax() < 1e-9); // B B+ tau = tau
    /// assert_eq!(layout.wrench(&Vector6::zeros()), Vector5::zeros());
    /// ```
    pub fn wrench(&self, f: &SVector<f64, M>) -> SVector<f64, N> {
        self.matrix * f
    }

    /// Whether every force lies within its limits (with tolerance `tol`, N).
    ///
    /// ```
    /// use rov_alloc::ThrusterLayout;
    /// use nalgebra::Vector6;
    /// let layout = ThrusterLayout::paper();
    /// assert!(layout.within_limits(&Vector6::repeat(2600.0), 0.0));
    /// assert!(!layout.within_limits(&Vector6::repeat(2600.5), 0.1)); // the verticals' 2600 N
    /// ```
    pub fn within_limits(&self, f: &SVector<f64, M>, tol: f64) -> bool {
        (0..M).all(|i| f[i] >= self.lower[i] - tol && f[i] <= self.upper[i] + tol)
    }

    /// { tau : lower <= B+ tau <= upper }: the wrenches the pseudo-inverse allocation
    /// realises without saturating any thruster. MPC layers use it as their input
    /// constraint (docs/reproduction.md: the paper's printed u_max is dimensionally meaningless).
    /// Faces: rows of B+ (upper limits) then rows of -B+ (lower limits).
    ///
    /// # Errors
    /// Only if the polytope cannot be formed (not for a validated layout).
    pub fn feasible_tau_polytope(&self) -> Result<Polytope<N>, Error> {
        let mut normals = Vec::with_capacity(2 * M);
        let mut bounds = Vec::with_capacity(2 * M);
        for i in 0..M {
            normals.push(self.pinv.row(i).transpose());
            bounds.push(self.upper[i]);
        }
        for i in 0..M {
            normals.push(-self.pinv.row(i).transpose());
            bounds.push(-self.lower[i]);
        }
        Ok(Polytope::new(normals, bounds)?)
    }
}

impl ThrusterLayout<5, 6> {
    /// The paper's six-thruster layout (eq. 38) in tau's order [X, Y, Z, M, N].
    ///
    /// Eq. 38 prints the yaw row (horizontal thrusters, arm 1.79 m at 75.14 deg) fourth and
    /// the pitch row (vertical thrusters at +-3.1/2 m) fifth; in the paper's own tau order
    /// [X, Y, Z, M, N] these two rows are swapped (docs/reproduction.md), so this preset puts
    /// pitch fourth and yaw fifth. The heave row's 1/2 entries are kept as printed.
    /// Limits: |f_1..4| <= 3600 N (horizontal), |f_5,6| <= 2600 N (vertical).
    ///
    /// ```
    /// use rov_alloc::ThrusterLayout;
    /// let layout = ThrusterLayout::paper();
    /// assert_eq!(layout.upper().as_slice(), &[3600.0, 3600.0, 3600.0, 3600.0, 2600.0, 2600.0]);
    /// ```
    pub fn paper() -> Self {
        let s45 = core::f64::consts::FRAC_1_SQRT_2;
        let arm = 1.79 * 75.14f64.to_radians().sin();
        #[rustfmt::skip]
        let b = SMatrix::<f64, 5, 6>::from_row_slice(&[
            s45,  s45,  -s45, -s45, 0.0,        0.0,
            s45,  -s45, s45,  -s45, 0.0,        0.0,
            0.0,  0.0,  0.0,  0.0,  0.5,        0.5,
            0.0,  0.0,  0.0,  0.0,  -3.1 / 2.0, 3.1 / 2.0,
            arm,  arm,  arm,  arm,  0.0,        0.0,
        ]);
        let upper =
            SVector::<f64, 6>::from_row_slice(&[3600.0, 3600.0, 3600.0, 3600.0, 2600.0, 2600.0]);
        Self::from_matrix(b, -upper, upper, Dof::FIVE_DOF).expect("the paper's layout is valid")
    }
}

impl ThrusterLayout<6, 8> {
    /// The eight thrusters of the BlueROV2 Heavy in tau's order [X, Y, Z, K, M, N], from
    /// geometry (body frame: x forward, y starboard, z down; origin at the centre of
    /// gravity).
    ///
    /// Positions and angles as tabulated by von Benzon et al., "An Open-Source Benchmark
    /// Simulator: Control of a BlueROV2 Underwater Robot", J. Mar. Sci. Eng. 10(12):1898,
    /// 2022: four horizontal thrusters at (+-0.156, +-0.111, 0.085) m, turned 45 deg from
    /// the surge axis (front pair pointing forward-inward at -45 / +45 deg, rear pair at
    /// +135 / -135 deg), four vertical thrusters at (+-0.12, +-0.218, 0) m along +z. The
    /// sign of each thruster's "positive" direction is this preset's convention (a flipped
    /// sign only negates a column and swaps that thruster's limits).
    ///
    /// Limits: Blue Robotics T200 at 16 V, 5.25 kgf forward and 4.1 kgf reverse
    /// (Blue Robotics T200 technical details): f in [-40.2, 51.5] N.
    ///
    /// ```
    /// use rov_alloc::ThrusterLayout;
    /// let heavy = ThrusterLayout::bluerov2_heavy();
    /// assert_eq!(heavy.matrix().ncols(), 8);           // eight T200s
    /// // 5.25 kgf forward, 4.1 kgf reverse on every thruster (g = 9.80665 m/s^2).
    /// for i in 0..8 {
    ///     assert!((heavy.upper()[i] - 51.5).abs() < 0.05 && (heavy.lower()[i] + 40.2).abs() < 0.05);
    /// }
    /// ```
    pub fn bluerov2_heavy() -> Self {
        let (fmin, fmax) = (-4.1 * 9.80665, 5.25 * 9.80665);
        let horizontal = |x: f64, y: f64, angle_deg: f64| {
            let a = angle_deg.to_radians();
            Thruster {
                position: Vector3::new(x, y, 0.085),
                direction: Vector3::new(a.cos(), a.sin(), 0.0),
                min_thrust: fmin,
                max_thrust: fmax,
            }
        };
        let vertical = |x: f64, y: f64| Thruster {
            position: Vector3::new(x, y, 0.0),
            direction: Vector3::new(0.0, 0.0, 1.0),
            min_thrust: fmin,
            max_thrust: fmax,
        };
        let thrusters = [
            horizontal(0.156, 0.111, -45.0),
            horizontal(0.156, -0.111, 45.0),
            horizontal(-0.156, 0.111, 135.0),
            horizontal(-0.156, -0.111, -135.0),
            vertical(0.12, 0.218),
            vertical(0.12, -0.218),
            vertical(-0.12, 0.218),
            vertical(-0.12, -0.218),
        ];
        Self::from_geometry(&thrusters, Dof::SIX_DOF).expect("the BlueROV2 Heavy layout is valid")
    }
}

#[cfg(test)]
mod bluerov2_tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn the_heavy_layout_actuates_all_six_dofs_and_its_columns_are_unit_wrenches() {
        let l = ThrusterLayout::bluerov2_heavy();
        let b = l.matrix();
        // Full row rank: the pseudo-inverse is a right inverse.
        assert_relative_eq!(
            b * l.pseudo_inverse(),
            SMatrix::<f64, 6, 6>::identity(),
            epsilon = 1e-12
        );
        // Thruster 1 (front starboard, -45 deg): force (c, -c, 0), moment r x d.
        let c = core::f64::consts::FRAC_1_SQRT_2;
        let r = Vector3::new(0.156, 0.111, 0.085);
        let d = Vector3::new(c, -c, 0.0);
        let m = r.cross(&d);
        let col = b.column(0);
        for (i, v) in [d[0], d[1], d[2], m[0], m[1], m[2]].iter().enumerate() {
            assert_relative_eq!(col[i], *v, epsilon = 1e-12);
        }
        // Vertical thrusters: pure heave, roll and pitch.
        for j in 4..8 {
            assert_relative_eq!(b[(0, j)], 0.0);
            assert_relative_eq!(b[(5, j)], 0.0, epsilon = 1e-15);
            assert_relative_eq!(b[(2, j)], 1.0);
        }
        // Four vertical thrusters at full forward thrust lift 4 x 51.5 N.
        let f = SVector::<f64, 8>::from_row_slice(&[0.0, 0.0, 0.0, 0.0, 51.5, 51.5, 51.5, 51.5]);
        assert_relative_eq!(l.wrench(&f)[2], 206.0, epsilon = 1e-9);
        assert!(l.feasible_tau_polytope().is_ok());
    }
}
