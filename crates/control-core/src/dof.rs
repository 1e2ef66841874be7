//! What each degree of freedom of a vehicle is: [`Dof`] and the ordered set [`DofSet`].
//!
//! A vehicle with N degrees of freedom stores its pose eta and body velocity nu as
//! N-vectors. Which component is a position and which an angle, where depth is, which
//! component is the heading: code that needs any of these asks the vehicle's [`DofSet`]
//! instead of assuming an ordering. A 3-DOF surface vessel is (surge, sway, yaw): eta =
//! [x, y, psi]; the paper's ROV is (surge, sway, heave, pitch, yaw); a 6-DOF ROV has all.

use crate::Error;

/// A rigid-body degree of freedom, in Fossen's order [X, Y, Z, K, M, N].
///
/// As a pose component it is x, y, z (m, earth-fixed NED) or the Euler angle phi, theta,
/// psi (rad); as a velocity component u, v, w (m/s, body) or the rate p, q, r (rad/s,
/// body); as a force component X, Y, Z (N) or the moment K, M, N (N m).
///
/// ```
/// use control_core::{Dof, DofSet};
/// assert!(Dof::Yaw.is_angular() && Dof::Surge.is_linear());
/// // A surface vessel's degrees of freedom, in the order of its state and forces.
/// let vessel = DofSet::new([Dof::Surge, Dof::Sway, Dof::Yaw])?;
/// assert_eq!(vessel.get(2), Dof::Yaw);
/// assert!(DofSet::new([Dof::Surge, Dof::Surge]).is_err());      // each DOF once
/// # Ok::<(), control_core::Error>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum Dof {
    /// Surge: x, u, X.
    Surge,
    /// Sway: y, v, Y.
    Sway,
    /// Heave: z (depth, positive down), w, Z.
    Heave,
    /// Roll: phi, p, K.
    Roll,
    /// Pitch: theta, q, M.
    Pitch,
    /// Yaw (heading): psi, r, N.
    Yaw,
}

impl Dof {
    /// All six, in Fossen's order.
    pub const ALL: [Dof; 6] = [
        Dof::Surge,
        Dof::Sway,
        Dof::Heave,
        Dof::Roll,
        Dof::Pitch,
        Dof::Yaw,
    ];
    /// The 5-DOF ordering of the paper's ROV (roll dropped): [X, Y, Z, M, N].
    pub const FIVE_DOF: [Dof; 5] = [Dof::Surge, Dof::Sway, Dof::Heave, Dof::Pitch, Dof::Yaw];
    /// All six DOFs (the same as [`Dof::ALL`]).
    pub const SIX_DOF: [Dof; 6] = Dof::ALL;

    /// Index of this DOF in a 6-vector [X, Y, Z, K, M, N].
    pub fn index(self) -> usize {
        self as usize
    }

    /// Whether this is a translation (surge, sway, heave): its pose component is a
    /// position in m, its velocity a linear velocity in m/s.
    pub fn is_linear(self) -> bool {
        matches!(self, Dof::Surge | Dof::Sway | Dof::Heave)
    }

    /// Whether this is a rotation (roll, pitch, yaw): its pose component is an Euler
    /// angle (wrapped when compared), its velocity a rate in rad/s.
    pub fn is_angular(self) -> bool {
        !self.is_linear()
    }

    /// The DOF's name, `"surge"` ... `"yaw"`.
    pub fn name(self) -> &'static str {
        ["surge", "sway", "heave", "roll", "pitch", "yaw"][self.index()]
    }

    /// Its pose component, e.g. `"x"`, `"depth z"`, `"yaw psi"`.
    pub fn pose_name(self) -> &'static str {
        ["x", "y", "depth z", "roll phi", "pitch theta", "yaw psi"][self.index()]
    }

    /// Its body-velocity component, e.g. `"surge u"`, `"yaw rate r"`.
    pub fn velocity_name(self) -> &'static str {
        [
            "surge u",
            "sway v",
            "heave w",
            "roll rate p",
            "pitch rate q",
            "yaw rate r",
        ][self.index()]
    }

    /// Its force component, e.g. `"surge force X"`, `"yaw moment N"`.
    pub fn force_name(self) -> &'static str {
        [
            "surge force X",
            "sway force Y",
            "heave force Z",
            "roll moment K",
            "pitch moment M",
            "yaw moment N",
        ][self.index()]
    }
}

/// The degrees of freedom a vehicle model has, one per component of its pose and velocity,
/// in Fossen's order (translations first, then rotations; no DOF twice).
///
/// Everything that needs to know what a component means asks the set: which components
/// are positions ([`DofSet::linear`]) and which angles ([`DofSet::is_angle`], wrapped when
/// compared), where depth is ([`DofSet::depth`]), where the heading is
/// ([`DofSet::heading`]), and how a point in space maps onto the pose
/// ([`DofSet::position`], [`DofSet::set_position`]).
///
/// ```
/// use control_core::{Dof, DofSet};
/// let ship = DofSet::new([Dof::Surge, Dof::Sway, Dof::Yaw])?;
/// assert_eq!(ship, DofSet::SURFACE);
/// assert_eq!(ship.heading(), Some(2));
/// assert_eq!(ship.depth(), None);                 // a surface vessel has no heave
/// assert!(ship.is_angle(2) && !ship.is_angle(1));
/// // [x, y, psi] as a point in space: the missing depth is 0.
/// assert_eq!(ship.position(&[3.0, 4.0, 0.5]), [3.0, 4.0, 0.0]);
/// // Out of order or repeated DOFs are refused.
/// assert!(DofSet::new([Dof::Yaw, Dof::Surge]).is_err());
/// # Ok::<(), control_core::Error>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct DofSet<const N: usize> {
    dofs: [Dof; N],
}

impl DofSet<3> {
    /// A surface vessel (surge, sway, yaw): eta = [x, y, psi].
    pub const SURFACE: Self = Self {
        dofs: [Dof::Surge, Dof::Sway, Dof::Yaw],
    };
}

impl DofSet<4> {
    /// A 4-DOF underwater vehicle (surge, sway, heave, yaw): eta = [x, y, z, psi], roll
    /// and pitch passively stable.
    pub const XYZ_YAW: Self = Self {
        dofs: [Dof::Surge, Dof::Sway, Dof::Heave, Dof::Yaw],
    };
}

impl DofSet<5> {
    /// The paper's 5-DOF ROV (roll dropped): eta = [x, y, z, theta, psi].
    pub const NO_ROLL: Self = Self {
        dofs: Dof::FIVE_DOF,
    };
}

impl DofSet<6> {
    /// All six DOFs: eta = [x, y, z, phi, theta, psi].
    pub const ALL: Self = Self { dofs: Dof::ALL };
}

impl<const N: usize> DofSet<N> {
    /// The set of `dofs`.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] when N = 0, or when the DOFs are not in Fossen's order
    /// or one appears twice (the value is the index of the first offending entry).
    pub fn new(dofs: [Dof; N]) -> Result<Self, Error> {
        if N == 0 {
            return Err(Error::InvalidParameter {
                what: "DOF set",
                value: 0.0,
                reason: "a vehicle has at least one degree of freedom",
            });
        }
        if let Some(i) = (1..N).find(|&i| dofs[i] <= dofs[i - 1]) {
            return Err(Error::InvalidParameter {
                what: "DOF set",
                value: i as f64,
                reason: "DOFs must be in Fossen's order (surge, sway, heave, roll, pitch, yaw), each once",
            });
        }
        Ok(Self { dofs })
    }

    /// The DOFs, one per component.
    pub fn dofs(&self) -> &[Dof; N] {
        &self.dofs
    }

    /// The DOF of component `i` (panics for i >= N, like indexing).
    pub fn get(&self, i: usize) -> Dof {
        self.dofs[i]
    }

    /// The component index of `dof`, if the vehicle has it.
    pub fn index_of(&self, dof: Dof) -> Option<usize> {
        self.dofs.iter().position(|d| *d == dof)
    }

    /// Whether the vehicle has `dof`.
    pub fn contains(&self, dof: Dof) -> bool {
        self.index_of(dof).is_some()
    }

    /// Indices of the translations (position / linear-velocity components), in order.
    pub fn linear(&self) -> impl Iterator<Item = usize> + '_ {
        (0..N).filter(|&i| self.dofs[i].is_linear())
    }

    /// Indices of the rotations (Euler-angle / rate components), in order.
    pub fn angular(&self) -> impl Iterator<Item = usize> + '_ {
        (0..N).filter(|&i| self.dofs[i].is_angular())
    }

    /// Number of translations.
    pub fn linear_count(&self) -> usize {
        self.linear().count()
    }

    /// Whether pose component `i` is an angle (rad, wrapped when compared).
    pub fn is_angle(&self, i: usize) -> bool {
        self.dofs.get(i).is_some_and(|d| d.is_angular())
    }

    /// The yaw (heading) component, if the vehicle has one.
    pub fn heading(&self) -> Option<usize> {
        self.index_of(Dof::Yaw)
    }

    /// The heave (depth) component, if the vehicle has one.
    pub fn depth(&self) -> Option<usize> {
        self.index_of(Dof::Heave)
    }

    /// The NED position [x, y, z] of pose `eta` (N entries; a translation the vehicle does
    /// not have is 0: a surface vessel sits at depth 0).
    pub fn position(&self, eta: &[f64]) -> [f64; 3] {
        let mut p = [0.0; 3];
        for (i, d) in self.dofs.iter().enumerate() {
            if d.is_linear() {
                p[d.index()] = eta[i];
            }
        }
        p
    }

    /// Writes the NED position `p` into the translations of `eta` (N entries); the
    /// components of `p` the vehicle has no DOF for are not represented.
    pub fn set_position(&self, eta: &mut [f64], p: [f64; 3]) {
        for (i, d) in self.dofs.iter().enumerate() {
            if d.is_linear() {
                eta[i] = p[d.index()];
            }
        }
    }

    /// The velocity components of the translations as a 3-vector in the axes x, y, z
    /// (the same mapping as [`DofSet::position`], for body velocities or forces).
    pub fn linear_part(&self, v: &[f64]) -> [f64; 3] {
        self.position(v)
    }
}
