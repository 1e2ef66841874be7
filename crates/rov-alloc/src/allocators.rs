//! Allocators: tau -> thruster forces within limits, with a saturation report.

use crate::{Error, ThrusterLayout};
use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus};
use nalgebra::SVector;

/// Which thrusters could not deliver what the unconstrained allocation asked of them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SaturationReport<const M: usize> {
    /// The unconstrained pseudo-inverse request B+ tau.
    pub requested: SVector<f64, M>,
    /// Per thruster, how far the request exceeds its limit (0 when within), N.
    pub excess: SVector<f64, M>,
    /// Per thruster, whether the request exceeds its limit.
    pub saturated: [bool; M],
}

impl<const M: usize> SaturationReport<M> {
    /// Whether any thruster saturates.
    ///
    /// ```
    /// use rov_alloc::{PseudoInverse, Saturation, ThrustAllocator, ThrusterLayout};
    /// use nalgebra::Vector5;
    /// let mut alloc = PseudoInverse::new(ThrusterLayout::paper(), Saturation::Clip);
    /// assert!(!alloc.allocate(&Vector5::new(1000.0, 0.0, 0.0, 0.0, 0.0))?.saturation.any());
    /// assert!(alloc.allocate(&Vector5::new(20_000.0, 0.0, 0.0, 0.0, 0.0))?.saturation.any());
    /// # Ok::<(), rov_alloc::Error>(())
    /// ```
    pub fn any(&self) -> bool {
        self.saturated.iter().any(|s| *s)
    }

    /// Number of saturated thrusters.
    ///
    /// ```
    /// use rov_alloc::{PseudoInverse, Saturation, ThrustAllocator, ThrusterLayout};
    /// use nalgebra::Vector5;
    /// let mut alloc = PseudoInverse::new(ThrusterLayout::paper(), Saturation::Clip);
    /// // 20 kN of surge is beyond the four horizontal thrusters (3.6 kN each): all four clip,
    /// // the two vertical ones are idle.
    /// let a = alloc.allocate(&Vector5::new(20_000.0, 0.0, 0.0, 0.0, 0.0))?;
    /// assert_eq!(a.saturation.count(), 4);
    /// # Ok::<(), rov_alloc::Error>(())
    /// ```
    pub fn count(&self) -> usize {
        self.saturated.iter().filter(|s| **s).count()
    }

    fn of<const N: usize>(layout: &ThrusterLayout<N, M>, requested: SVector<f64, M>) -> Self {
        let mut excess = SVector::<f64, M>::zeros();
        let mut saturated = [false; M];
        for i in 0..M {
            let over = (requested[i] - layout.upper()[i]).max(layout.lower()[i] - requested[i]);
            if over > 0.0 {
                excess[i] = over;
                saturated[i] = true;
            }
        }
        Self {
            requested,
            excess,
            saturated,
        }
    }
}

/// The result of one allocation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Allocation<const N: usize, const M: usize> {
    /// Thruster forces, within limits, N.
    pub forces: SVector<f64, M>,
    /// The wrench they produce, B f.
    pub realised: SVector<f64, N>,
    /// The part of the requested wrench that could not be produced: tau - B f.
    pub unrealised: SVector<f64, N>,
    /// What the unconstrained pseudo-inverse asked for and which thrusters saturated.
    pub saturation: SaturationReport<M>,
    /// For direction-preserving scaling: the factor applied to tau (1 when nothing saturates).
    pub scale: f64,
    /// Solver iterations (0 for closed-form allocators).
    pub iterations: u32,
}

/// Maps a desired wrench tau to thruster forces that respect the limits.
///
/// # Example
/// The paper's six thrusters asked for more surge force than they have: clipping each
/// thruster turns the wrench, scaling keeps its direction, and the report says which
/// thrusters saturated and what was not realised.
/// ```
/// use rov_alloc::{PseudoInverse, Saturation, ThrustAllocator, ThrusterLayout};
/// use nalgebra::Vector5;
/// let tau = Vector5::new(20_000.0, 0.0, 0.0, 0.0, 500.0); // N, N m
/// let mut scaled = PseudoInverse::new(ThrusterLayout::paper(), Saturation::ScaleDirection);
/// let a = scaled.allocate(&tau)?;
/// assert!(a.scale < 1.0 && a.saturation.saturated.iter().any(|s| *s));
/// assert!((a.realised - tau * a.scale).norm() < 1e-6 * tau.norm()); // same direction
/// let (lo, hi) = (scaled.layout().lower(), scaled.layout().upper());
/// assert!((0..6).all(|i| lo[i] - 1e-9 <= a.forces[i] && a.forces[i] <= hi[i] + 1e-9));
/// assert!((a.realised + a.unrealised - tau).norm() < 1e-9 * tau.norm());
/// // Within the limits nothing changes: realised = requested.
/// let small = Vector5::new(500.0, 0.0, 0.0, 0.0, 0.0);
/// let b = scaled.allocate(&small)?;
/// assert!(b.scale == 1.0 && (b.realised - small).norm() < 1e-9);
/// # Ok::<(), rov_alloc::Error>(())
/// ```
pub trait ThrustAllocator<const N: usize, const M: usize> {
    /// The layout being allocated on.
    fn layout(&self) -> &ThrusterLayout<N, M>;

    /// Allocates `tau`.
    ///
    /// # Errors
    /// Non-finite tau; solver failures for optimisation-based allocators.
    fn allocate(&mut self, tau: &SVector<f64, N>) -> Result<Allocation<N, M>, Error>;
}

/// What the pseudo-inverse allocator does with a request that saturates.
///
/// ```
/// use rov_alloc::{PseudoInverse, Saturation, ThrustAllocator, ThrusterLayout};
/// use nalgebra::Vector5;
/// let tau = Vector5::new(20_000.0, 5_000.0, 0.0, 0.0, 0.0);   // beyond the thrusters
/// let clip = PseudoInverse::new(ThrusterLayout::paper(), Saturation::Clip).allocate(&tau)?;
/// let scale = PseudoInverse::new(ThrusterLayout::paper(), Saturation::ScaleDirection).allocate(&tau)?;
/// // Scaling keeps the wrench's direction; clipping turns it.
/// assert!((scale.realised[1] / scale.realised[0] - 0.25).abs() < 1e-9);
/// assert!((clip.realised[1] / clip.realised[0] - 0.25).abs() > 1e-3);
/// # Ok::<(), rov_alloc::Error>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Saturation {
    /// Clip each thruster to its own limit (the direction of tau may turn).
    #[default]
    Clip,
    /// Scale the whole tau by the largest factor s <= 1 that keeps every thruster within
    /// its limit, so that the realised wrench keeps tau's direction.
    ScaleDirection,
}

/// Eq. 37 with the Moore-Penrose pseudo-inverse (rendered with KaTeX on docs.rs):
/// ```math
/// f = B^{+} \tau, \qquad B^{+} = B^\top (B B^\top)^{-1}
/// ```
/// that is, f = B+ tau, then clipping or
/// direction-preserving scaling. Closed form, no allocation.
///
/// ```
/// use rov_alloc::{PseudoInverse, Saturation, ThrustAllocator, ThrusterLayout};
/// use nalgebra::Vector5;
/// let mut alloc = PseudoInverse::new(ThrusterLayout::paper(), Saturation::ScaleDirection);
/// let a = alloc.allocate(&Vector5::new(20_000.0, 0.0, 0.0, 0.0, 0.0)).unwrap();
/// assert!(a.saturation.any() && a.scale < 1.0);
/// assert!(a.realised[1].abs() < 1e-9); // no sway appears: direction kept
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct PseudoInverse<const N: usize, const M: usize> {
    layout: ThrusterLayout<N, M>,
    mode: Saturation,
}

impl<const N: usize, const M: usize> PseudoInverse<N, M> {
    /// An allocator on `layout` with the given saturation handling.
    ///
    /// ```
    /// use rov_alloc::{PseudoInverse, Saturation, ThrustAllocator, ThrusterLayout};
    /// use nalgebra::Vector5;
    /// let mut alloc = PseudoInverse::new(ThrusterLayout::paper(), Saturation::ScaleDirection);
    /// let tau = Vector5::new(20_000.0, 5_000.0, 0.0, 0.0, 0.0);
    /// let a = alloc.allocate(&tau)?;
    /// assert!(a.scale < 1.0);                         // scaled down as a whole ...
    /// assert!((a.realised - tau * a.scale).amax() < 1e-6); // ... so the direction is kept
    /// assert!(alloc.layout().within_limits(&a.forces, 1e-9));
    /// # Ok::<(), rov_alloc::Error>(())
    /// ```
    pub fn new(layout: ThrusterLayout<N, M>, mode: Saturation) -> Self {
        Self { layout, mode }
    }

    /// The saturation handling.
    ///
    /// ```
    /// use rov_alloc::{PseudoInverse, Saturation, ThrusterLayout};
    /// let alloc = PseudoInverse::new(ThrusterLayout::paper(), Saturation::default());
    /// assert_eq!(alloc.mode(), Saturation::Clip);     // the default
    /// ```
    pub fn mode(&self) -> Saturation {
        self.mode
    }
}

impl<const N: usize, const M: usize> ThrustAllocator<N, M> for PseudoInverse<N, M> {
    fn layout(&self) -> &ThrusterLayout<N, M> {
        &self.layout
    }

    fn allocate(&mut self, tau: &SVector<f64, N>) -> Result<Allocation<N, M>, Error> {
        control_core::check_finite("requested wrench tau", tau.as_slice())?;
        let requested = self.layout.pseudo_inverse() * tau;
        let saturation = SaturationReport::of(&self.layout, requested);
        let (lo, up) = (self.layout.lower(), self.layout.upper());
        let (forces, scale) = match self.mode {
            Saturation::Clip => (
                SVector::from_fn(|i, _| requested[i].clamp(lo[i], up[i])),
                1.0,
            ),
            Saturation::ScaleDirection => {
                let mut s: f64 = 1.0;
                for i in 0..M {
                    if requested[i] > up[i] {
                        s = s.min(up[i] / requested[i]);
                    } else if requested[i] < lo[i] {
                        s = s.min(lo[i] / requested[i]);
                    }
                }
                // Round-off can leave s * f_i a hair outside: clamp what remains.
                (
                    SVector::from_fn(|i, _| (requested[i] * s).clamp(lo[i], up[i])),
                    s,
                )
            }
        };
        let realised = self.layout.wrench(&forces);
        Ok(Allocation {
            forces,
            realised,
            unrealised: tau - realised,
            saturation,
            scale,
            iterations: 0,
        })
    }
}

/// Settings of [`QpAllocator`].
///
/// ```
/// use rov_alloc::{QpAllocator, QpAllocatorSettings, ThrusterLayout};
/// use nalgebra::Vector5;
/// // Keep heave and pitch first when the thrusters saturate: weight them 10x.
/// let settings = QpAllocatorSettings { wrench_weights: Vector5::new(1.0, 1.0, 10.0, 10.0, 1.0), ..Default::default() };
/// let alloc = QpAllocator::new(ThrusterLayout::paper(), settings)?;
/// # let _ = alloc;
/// # Ok::<(), rov_alloc::Error>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct QpAllocatorSettings<const N: usize> {
    /// Per-DOF weights W of the wrench error ||B f - tau||^2_W (all > 0). Default 1 on every
    /// DOF.
    pub wrench_weights: SVector<f64, N>,
    /// Force regularisation lambda >= 0 (in units where forces are scaled by the largest
    /// limit): picks the least-force solution when the wrench error has several minimisers.
    /// Default 1e-4.
    pub regularization: f64,
    /// Interior-point tolerance (duality gap, absolute and relative, and feasibility) in
    /// the scaled units. Tight by default: the force regularisation is weak, and a loose
    /// gap leaves the null-space part of f (which does not change the wrench) unconverged.
    /// Default 1e-10.
    pub tolerance: f64,
    /// Interior-point iteration limit. Default 100.
    pub max_iter: u32,
    /// Return the pseudo-inverse allocation without solving when it saturates no thruster.
    /// It is then the exact optimum of the unregularised problem (least-norm among the
    /// forces that realise tau), and costs a matrix-vector product instead of a solve.
    /// Default true.
    pub unsaturated_fast_path: bool,
}

impl<const N: usize> Default for QpAllocatorSettings<N> {
    fn default() -> Self {
        Self {
            wrench_weights: SVector::repeat(1.0),
            regularization: 1e-4,
            tolerance: 1e-10,
            max_iter: 100,
            unsaturated_fast_path: true,
        }
    }
}

impl<const N: usize> QpAllocatorSettings<N> {
    /// Checks the settings.
    ///
    /// # Errors
    /// [`Error::InvalidSetting`] for non-positive weights, a negative regularisation, or a
    /// zero iteration limit.
    ///
    /// ```
    /// use rov_alloc::QpAllocatorSettings;
    /// use nalgebra::Vector5;
    /// assert!(QpAllocatorSettings::<5>::default().validate().is_ok());
    /// let bad = QpAllocatorSettings { wrench_weights: Vector5::new(1.0, 1.0, 0.0, 1.0, 1.0), ..Default::default() };
    /// assert!(bad.validate().is_err());              // a zero weight would drop heave
    /// ```
    pub fn validate(&self) -> Result<(), Error> {
        for w in self.wrench_weights.iter() {
            if !w.is_finite() || *w <= 0.0 {
                return Err(Error::InvalidSetting {
                    name: "wrench_weights",
                    value: *w,
                    reason: "every weight must be finite and > 0",
                });
            }
        }
        if !self.regularization.is_finite() || self.regularization < 0.0 {
            return Err(Error::InvalidSetting {
                name: "regularization",
                value: self.regularization,
                reason: "must be finite and >= 0",
            });
        }
        if !self.tolerance.is_finite() || self.tolerance <= 0.0 || self.tolerance >= 1.0 {
            return Err(Error::InvalidSetting {
                name: "tolerance",
                value: self.tolerance,
                reason: "must lie in (0, 1)",
            });
        }
        if self.max_iter == 0 {
            return Err(Error::InvalidSetting {
                name: "max_iter",
                value: 0.0,
                reason: "must be at least 1",
            });
        }
        Ok(())
    }
}

/// Constrained least-squares allocation:
/// minimise ||B f - tau||^2_W + lambda ||f||^2 subject to lower <= f <= upper,
/// solved by clarabel. When no thruster saturates it reproduces the pseudo-inverse
/// allocation (up to the O(lambda) regularisation); when some do, it finds the forces that
/// come closest to tau in the W-norm instead of clipping blindly, and reports the rest.
///
/// By default a request that saturates nothing skips the solver and returns the
/// pseudo-inverse forces ([`QpAllocatorSettings::unsaturated_fast_path`]).
///
/// Forces are scaled by the largest limit inside the QP so that its tolerances are
/// relative. The solver is built once (its sparsity pattern fixed, presolve and
/// zero-dropping off); each call only updates the linear term q.
///
/// ```
/// use rov_alloc::{QpAllocator, ThrustAllocator, ThrusterLayout};
/// use nalgebra::Vector5;
/// let mut qp = QpAllocator::new(ThrusterLayout::paper(), Default::default())?;
/// let a = qp.allocate(&Vector5::new(20_000.0, 5_000.0, 0.0, 0.0, 0.0))?;
/// assert!(qp.layout().within_limits(&a.forces, 1e-6));       // always within the limits
/// # Ok::<(), rov_alloc::Error>(())
/// ```
pub struct QpAllocator<const N: usize, const M: usize> {
    layout: ThrusterLayout<N, M>,
    settings: QpAllocatorSettings<N>,
    solver: DefaultSolver<f64>,
    scale: f64,
    q: Vec<f64>,
}

impl<const N: usize, const M: usize> core::fmt::Debug for QpAllocator<N, M> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("QpAllocator")
            .field("layout", &self.layout)
            .field("settings", &self.settings)
            .field("scale", &self.scale)
            .finish_non_exhaustive()
    }
}

impl<const N: usize, const M: usize> QpAllocator<N, M> {
    /// Builds the allocator and its solver.
    ///
    /// # Errors
    /// Invalid settings, or [`Error::QpSetup`] if clarabel rejects the problem data.
    ///
    /// # Example
    /// A wrench beyond the thrusters: the QP realises the nearest one in the weighted
    /// sense, every thruster within its limit.
    /// ```
    /// use rov_alloc::{PseudoInverse, QpAllocator, QpAllocatorSettings, Saturation, ThrustAllocator, ThrusterLayout};
    /// use nalgebra::Vector5;
    /// let w = Vector5::new(1.0, 1.0, 1.0, 10.0, 10.0); // moments matter more
    /// let settings = QpAllocatorSettings { wrench_weights: w, ..Default::default() };
    /// let mut alloc = QpAllocator::new(ThrusterLayout::paper(), settings)?;
    /// let tau = Vector5::new(20_000.0, 0.0, 0.0, 0.0, 1_000.0);
    /// let a = alloc.allocate(&tau)?;
    /// assert!(a.saturation.any());
    /// assert!(a.forces.iter().take(4).all(|f| f.abs() <= 3600.0 + 1e-6));
    /// assert!((ThrusterLayout::paper().wrench(&a.forces) - a.realised).amax() < 1e-6);
    /// // No worse than clipping the pseudo-inverse, in the weighted wrench error it minimises.
    /// let clip = PseudoInverse::new(ThrusterLayout::paper(), Saturation::Clip).allocate(&tau)?;
    /// let err = |r: &Vector5<f64>| (r - tau).component_mul(&(r - tau)).dot(&w);
    /// assert!(err(&a.realised) <= err(&clip.realised) + 1e-6);
    /// # Ok::<(), rov_alloc::Error>(())
    /// ```
    pub fn new(
        layout: ThrusterLayout<N, M>,
        settings: QpAllocatorSettings<N>,
    ) -> Result<Self, Error> {
        settings.validate()?;
        let scale = layout
            .upper()
            .iter()
            .chain(layout.lower().iter())
            .fold(0.0f64, |a, v| a.max(v.abs()));
        // Hessian of 1/2 x^T P x: P = 2 (B^T W B + lambda I), upper triangle, dense pattern.
        let b = layout.matrix();
        let w = nalgebra::SMatrix::<f64, N, N>::from_diagonal(&settings.wrench_weights);
        let h = (b.transpose() * w * b
            + nalgebra::SMatrix::<f64, M, M>::identity() * settings.regularization)
            * 2.0;
        let mut colptr = Vec::with_capacity(M + 1);
        let mut rowval = Vec::new();
        let mut nzval = Vec::new();
        colptr.push(0);
        for j in 0..M {
            for i in 0..=j {
                rowval.push(i);
                nzval.push(h[(i, j)]); // explicit zeros kept: the pattern is structural
            }
            colptr.push(rowval.len());
        }
        let p = CscMatrix::new(M, M, colptr, rowval, nzval);
        // Constraints [I; -I] x + s = [upper; -lower] / scale, s >= 0.
        let mut colptr = Vec::with_capacity(M + 1);
        let mut rowval = Vec::with_capacity(2 * M);
        let mut nzval = Vec::with_capacity(2 * M);
        colptr.push(0);
        for j in 0..M {
            rowval.push(j);
            nzval.push(1.0);
            rowval.push(M + j);
            nzval.push(-1.0);
            colptr.push(rowval.len());
        }
        let a = CscMatrix::new(2 * M, M, colptr, rowval, nzval);
        let mut rhs = vec![0.0; 2 * M];
        for i in 0..M {
            rhs[i] = layout.upper()[i] / scale;
            rhs[M + i] = -layout.lower()[i] / scale;
        }
        let q = vec![0.0; M];
        // Presolve and zero-dropping off: either would forbid the in-place q updates.
        let s = DefaultSettings::<f64> {
            verbose: false,
            presolve_enable: false,
            input_sparse_dropzeros: false,
            max_iter: settings.max_iter,
            tol_gap_abs: settings.tolerance,
            tol_gap_rel: settings.tolerance,
            tol_feas: settings.tolerance,
            ..Default::default()
        };
        let cones = [NonnegativeConeT(2 * M)];
        let solver = DefaultSolver::new(&p, &q, &a, &rhs, &cones, s)
            .map_err(|e| Error::QpSetup(e.to_string()))?;
        Ok(Self {
            layout,
            settings,
            solver,
            scale,
            q,
        })
    }

    /// The settings.
    ///
    /// ```
    /// use rov_alloc::{QpAllocator, ThrusterLayout};
    /// let alloc = QpAllocator::new(ThrusterLayout::paper(), Default::default())?;
    /// assert!(alloc.settings().regularization >= 0.0);
    /// # Ok::<(), rov_alloc::Error>(())
    /// ```
    pub fn settings(&self) -> &QpAllocatorSettings<N> {
        &self.settings
    }
}

impl<const N: usize, const M: usize> ThrustAllocator<N, M> for QpAllocator<N, M> {
    fn layout(&self) -> &ThrusterLayout<N, M> {
        &self.layout
    }

    fn allocate(&mut self, tau: &SVector<f64, N>) -> Result<Allocation<N, M>, Error> {
        control_core::check_finite("requested wrench tau", tau.as_slice())?;
        let requested = self.layout.pseudo_inverse() * tau;
        let saturation = SaturationReport::of(&self.layout, requested);
        if self.settings.unsaturated_fast_path && !saturation.any() {
            let realised = self.layout.wrench(&requested);
            return Ok(Allocation {
                forces: requested,
                realised,
                unrealised: tau - realised,
                saturation,
                scale: 1.0,
                iterations: 0,
            });
        }
        // q = -2 B^T W tau / scale.
        let wt = tau.component_mul(&self.settings.wrench_weights) / self.scale;
        let q = self.layout.matrix().transpose() * wt * -2.0;
        self.q.copy_from_slice(q.as_slice());
        self.solver
            .update_q(&self.q)
            .map_err(|e| Error::QpSetup(e.to_string()))?;
        self.solver.solve();
        let sol = &self.solver.solution;
        match sol.status {
            SolverStatus::Solved | SolverStatus::AlmostSolved => {}
            status => {
                return Err(Error::QpFailed {
                    status: format!("{status:?}"),
                    iterations: sol.iterations,
                });
            }
        }
        let (lo, up) = (self.layout.lower(), self.layout.upper());
        // The interior point stays strictly inside up to its tolerance: clamp the residue.
        let forces = SVector::<f64, M>::from_fn(|i, _| (sol.x[i] * self.scale).clamp(lo[i], up[i]));
        let realised = self.layout.wrench(&forces);
        Ok(Allocation {
            forces,
            realised,
            unrealised: tau - realised,
            saturation,
            scale: 1.0,
            iterations: sol.iterations,
        })
    }
}
