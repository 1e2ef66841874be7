//! Convex polytopes in half-space form { z : H z <= h }.

use crate::Error;
use alloc::vec::Vec;
use nalgebra::{ComplexField, SVector};

/// A convex polytope { z in R^N : a_i^T z <= h_i, i = 1..m } in half-space form.
///
/// MPC layers use it for input constraints (for the paper's ROV: the wrenches the thrusters
/// can realise, built by `rov-alloc`) and terminal-set synthesis reads its faces.
///
/// Construction checks shapes, finiteness and the emptiness that can be seen face by face
/// (a zero row with a negative bound, or two opposite parallel faces that exclude each
/// other, as in a box with lower > upper). A full emptiness test needs a linear program;
/// the MPC layer's solver reports such a set as infeasible.
///
/// ```
/// use control_core::Polytope;
/// use nalgebra::Vector2;
/// let bx = Polytope::from_box(&Vector2::new(-1.0, -2.0), &Vector2::new(1.0, 2.0)).unwrap();
/// assert!(bx.contains(&Vector2::new(0.5, -1.5), 0.0));
/// assert!(!bx.contains(&Vector2::new(1.5, 0.0), 0.0));
/// // How far along a direction the set reaches from the origin:
/// assert!((bx.scaling(&Vector2::new(2.0, 0.0)).unwrap() - 0.5).abs() < 1e-15);
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct Polytope<const N: usize> {
    normals: Vec<SVector<f64, N>>,
    bounds: Vec<f64>,
}

impl<const N: usize> Polytope<N> {
    /// Builds { z : normals_i^T z <= bounds_i }.
    ///
    /// # Errors
    /// [`Error::DimensionMismatch`] when the two lists differ in length or are empty,
    /// [`Error::NonFinite`] for NaN/infinite entries, [`Error::EmptyPolytope`] when a face
    /// test shows the set is empty.
    pub fn new(normals: Vec<SVector<f64, N>>, bounds: Vec<f64>) -> Result<Self, Error> {
        if normals.len() != bounds.len() {
            return Err(Error::DimensionMismatch {
                what: "polytope bounds (one per face)",
                expected: normals.len(),
                got: bounds.len(),
            });
        }
        if normals.is_empty() {
            return Err(Error::DimensionMismatch {
                what: "polytope faces",
                expected: 1,
                got: 0,
            });
        }
        for n in &normals {
            crate::check_finite("polytope face normal", n.as_slice())?;
        }
        crate::check_finite("polytope face bound", &bounds)?;
        let p = Self { normals, bounds };
        p.check_face_emptiness()?;
        Ok(p)
    }

    /// The box { lower <= z <= upper } as 2N faces (upper faces first).
    ///
    /// # Errors
    /// Non-finite bounds, or [`Error::EmptyPolytope`] when some `lower_i > upper_i`.
    pub fn from_box(lower: &SVector<f64, N>, upper: &SVector<f64, N>) -> Result<Self, Error> {
        let mut normals = Vec::with_capacity(2 * N);
        let mut bounds = Vec::with_capacity(2 * N);
        for i in 0..N {
            let mut e = SVector::<f64, N>::zeros();
            e[i] = 1.0;
            normals.push(e);
            bounds.push(upper[i]);
        }
        for i in 0..N {
            let mut e = SVector::<f64, N>::zeros();
            e[i] = -1.0;
            normals.push(e);
            bounds.push(-lower[i]);
        }
        Self::new(normals, bounds)
    }

    /// The symmetric box { |z_i| <= limit_i }.
    ///
    /// # Errors
    /// Non-finite or negative limits.
    pub fn symmetric_box(limit: &SVector<f64, N>) -> Result<Self, Error> {
        Self::from_box(&(-limit), limit)
    }

    fn check_face_emptiness(&self) -> Result<(), Error> {
        let scale = |n: &SVector<f64, N>| n.amax();
        for (i, (ni, hi)) in self.normals.iter().zip(&self.bounds).enumerate() {
            let si = scale(ni);
            if si == 0.0 {
                if *hi < 0.0 {
                    return Err(Error::EmptyPolytope {
                        reason: "a face with a zero normal has a negative bound (0 <= h < 0)",
                    });
                }
                continue;
            }
            for (nj, hj) in self.normals.iter().zip(&self.bounds).skip(i + 1) {
                let sj = scale(nj);
                if sj == 0.0 {
                    continue;
                }
                // Opposite parallel faces: n_j = -c n_i with c > 0 means
                // n_i z <= h_i and n_i z >= -h_j / c; empty when -h_j / c > h_i.
                let ui = ni / si;
                let uj = nj / sj;
                if (ui + uj).amax() <= 1e-12 {
                    let c = sj / si;
                    let tol = 1e-12 * (1.0 + ComplexField::abs(*hi) + ComplexField::abs(*hj / c));
                    if -hj / c > hi + tol {
                        return Err(Error::EmptyPolytope {
                            reason: "two opposite parallel faces exclude each other (e.g. a box with lower > upper)",
                        });
                    }
                }
            }
        }
        Ok(())
    }

    /// Number of faces m.
    pub fn num_faces(&self) -> usize {
        self.normals.len()
    }

    /// The face normals a_i (rows of H).
    pub fn normals(&self) -> &[SVector<f64, N>] {
        &self.normals
    }

    /// The face bounds h_i.
    pub fn bounds(&self) -> &[f64] {
        &self.bounds
    }

    /// Iterates over (a_i, h_i).
    #[inline]
    pub fn faces(&self) -> impl Iterator<Item = (&SVector<f64, N>, f64)> + '_ {
        self.normals.iter().zip(self.bounds.iter().copied())
    }

    /// min_i (h_i - a_i^T z): positive strictly inside, zero on the boundary, negative outside
    /// (then its magnitude is the worst violation).
    #[inline]
    pub fn margin(&self, z: &SVector<f64, N>) -> f64 {
        self.faces()
            .map(|(a, h)| h - a.dot(z))
            .fold(f64::INFINITY, f64::min)
    }

    /// Whether every face holds within `tol` (a_i^T z <= h_i + tol). A NaN point is never inside.
    pub fn contains(&self, z: &SVector<f64, N>, tol: f64) -> bool {
        let m = self.margin(z);
        m.is_finite() && m >= -tol
    }

    /// Whether the origin is inside (h_i >= 0 for all faces).
    pub fn contains_origin(&self) -> bool {
        self.bounds.iter().all(|h| *h >= 0.0)
    }

    /// The largest s >= 0 with s z inside the polytope (infinity if the ray never leaves it).
    ///
    /// s < 1 means z itself is outside and s z is its radial projection onto the boundary;
    /// this is how a command is scaled back into the feasible set without turning it.
    ///
    /// # Errors
    /// [`Error::OutOfDomain`] when the origin is not inside the polytope (the ray is then
    /// not well defined), [`Error::NonFinite`] for a NaN direction.
    pub fn scaling(&self, z: &SVector<f64, N>) -> Result<f64, Error> {
        crate::check_finite("polytope scaling direction", z.as_slice())?;
        if let Some(i) = self.bounds.iter().position(|h| *h < 0.0) {
            return Err(Error::OutOfDomain {
                what: "polytope face bound",
                value: self.bounds[i],
                reason: "radial scaling needs the origin inside (every h_i >= 0)",
            });
        }
        Ok(self
            .faces()
            .filter_map(|(a, h)| {
                let az = a.dot(z);
                (az > 0.0).then(|| h / az)
            })
            .fold(f64::INFINITY, f64::min))
    }

    /// The polytope scaled about the origin by `factor` > 0: { factor z : z in P }.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] for a non-positive or non-finite factor.
    pub fn scaled(&self, factor: f64) -> Result<Self, Error> {
        crate::check_positive("polytope scale factor", factor)?;
        Ok(Self {
            normals: self.normals.clone(),
            bounds: self.bounds.iter().map(|h| h * factor).collect(),
        })
    }

    /// The intersection with another polytope (faces concatenated).
    ///
    /// # Errors
    /// [`Error::EmptyPolytope`] when the face test shows the intersection is empty.
    pub fn intersect(&self, other: &Self) -> Result<Self, Error> {
        let mut normals = self.normals.clone();
        normals.extend_from_slice(&other.normals);
        let mut bounds = self.bounds.clone();
        bounds.extend_from_slice(&other.bounds);
        Self::new(normals, bounds)
    }
}
