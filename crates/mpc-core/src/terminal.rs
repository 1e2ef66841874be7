//! Terminal ingredients of the quasi-infinite-horizon NMPC (Theorem 1 and 2 of the paper).

use crate::linalg::{LqrSolution, check_weight, cholesky_factor, dlqr, dlyap};
use crate::{Error, StateBox};
use control_core::rng::SplitMix64;
use control_core::{Linearize, Polytope};
use nalgebra::{SMatrix, SVector};

/// Settings of a terminal-set synthesis ([`TerminalSynthesis::settings`]).
///
/// ```
/// use mpc_core::TerminalSettings;
/// // A larger eq. 32 scaling and more sampled directions for the verification.
/// let settings = TerminalSettings { eps: 2.0, directions: 400, ..Default::default() };
/// assert!(settings.validate().is_ok());
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TerminalSettings {
    /// eps > 1 in A_K^T P A_K - P + eps Q* = 0 (eq. 32). Default 1.1 (the project's reading;
    /// the paper asks only for eps > 1).
    pub eps: f64,
    /// Directions sampled on the unit sphere for the nonlinear decrease check. Default 400
    /// (our choice; the dual loop's design uses 100, enough for three stable digits).
    pub directions: usize,
    /// Radii (fractions of the level set's boundary) checked along each direction. Default
    /// [1.0, 0.7, 0.4, 0.1].
    pub radii: [f64; 4],
    /// Bisection steps (on log alpha) when the polytope level fails the check. Default 40.
    pub bisection_steps: usize,
    /// Seed of the deterministic direction sampler. Default 0x5eed_2024.
    pub seed: u64,
}

impl Default for TerminalSettings {
    fn default() -> Self {
        Self {
            eps: 1.1,
            directions: 400,
            radii: [1.0, 0.7, 0.4, 0.1],
            bisection_steps: 40,
            seed: 0x5eed_2024,
        }
    }
}

impl TerminalSettings {
    /// Checks the settings.
    ///
    /// # Errors
    /// [`Error::InvalidSetting`] for eps <= 1 (eq. 32 requires eps > 1), no directions, or
    /// radii outside (0, 1].
    ///
    /// ```
    /// use mpc_core::TerminalSettings;
    /// assert!(TerminalSettings::default().validate().is_ok());
    /// // eq. 32's scaling must exceed 1: 1.0 is refused with the setting's name.
    /// let err = TerminalSettings { eps: 1.0, ..Default::default() }.validate().unwrap_err();
    /// assert!(err.to_string().contains("eps"));
    /// ```
    pub fn validate(&self) -> Result<(), Error> {
        if !self.eps.is_finite() || self.eps <= 1.0 {
            return Err(Error::InvalidSetting {
                name: "terminal eps",
                value: self.eps,
                reason: "eq. 32 needs a finite eps > 1",
            });
        }
        if self.directions == 0 {
            return Err(Error::InvalidSetting {
                name: "terminal directions",
                value: 0.0,
                reason: "at least one sampled direction is needed",
            });
        }
        if let Some(r) = self.radii.iter().find(|r| !(**r > 0.0 && **r <= 1.0)) {
            return Err(Error::InvalidSetting {
                name: "terminal radii",
                value: *r,
                reason: "each radius is a fraction in (0, 1]",
            });
        }
        Ok(())
    }
}

/// Which level of a [`TerminalSet`] a terminal constraint uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum TerminalLevel {
    /// `alpha_verified`: the decrease condition of Theorem 1 held on the nonlinear model at
    /// every sampled point (the safe choice, and the default).
    #[default]
    Verified,
    /// `alpha_polytope`: only K e inside the input polytope (the linear argument).
    Polytope,
}

/// Terminal penalty, gain and region for an NMPC about an equilibrium (x_eq, u_eq):
/// K from discrete LQR (u - u_eq = K (x - x_eq)), P from eq. 32 and the level alpha.
///
/// Theorem 1's conditions, as the fields hold them (e = x - x_eq, A and B the
/// linearisation, V(e) = e^T P e; rendered with KaTeX on docs.rs):
/// ```math
/// A_K = A + B K \ \text{Schur stable}, \qquad A_K^\top P A_K - P + \varepsilon Q^\star = 0, \qquad Q^\star = Q + K^\top R K, \quad \varepsilon > 1
/// ```
/// ```math
/// \alpha_{\mathrm{polytope}} = \min_i \frac{h_i^2}{g_i^\top P^{-1} g_i}, \qquad V(F(e, K e)) - V(e) \le -e^\top Q^\star e \quad \text{on } \lbrace e : e^\top P e \le \alpha_{\mathrm{verified}} \rbrace
/// ```
/// where each face $`g_i^\top e \le h_i`$ is an input face through K (or a state-box face)
/// at the equilibrium.
#[derive(Debug, Clone, PartialEq)]
#[doc(alias = "terminal constraint")]
#[doc(alias = "Lyapunov")]
#[doc(alias = "LQR")]
pub struct TerminalSet<const NX: usize, const NU: usize> {
    /// The state weight Q the ingredients were synthesised for (an NMPC that uses this P
    /// must use this Q: [`crate::NmpcSettings::with_terminal_set`] takes both from here).
    pub q: SMatrix<f64, NX, NX>,
    /// The input weight R the ingredients were synthesised for.
    pub r: SMatrix<f64, NU, NU>,
    /// A = dF/dx at the equilibrium.
    pub a: SMatrix<f64, NX, NX>,
    /// B = dF/du at the equilibrium.
    pub b: SMatrix<f64, NX, NU>,
    /// The LQR gain for u = K e (A_K = A + B K Schur stable).
    pub k: SMatrix<f64, NU, NX>,
    /// The LQR Riccati solution (for reference; not the terminal P).
    pub p_lqr: SMatrix<f64, NX, NX>,
    /// Terminal P solving A_K^T P A_K - P + eps Q* = 0, Q* = Q + K^T R K (eq. 32).
    pub p: SMatrix<f64, NX, NX>,
    /// Q* = Q + K^T R K.
    pub q_star: SMatrix<f64, NX, NX>,
    /// eps of eq. 32.
    pub eps: f64,
    /// Largest alpha with K e inside the input polytope (and e inside the state box) on
    /// { e^T P e <= alpha }: min over faces of h_i^2 / (g_i^T P^-1 g_i).
    pub alpha_polytope: f64,
    /// Index of the face that sets `alpha_polytope` (input faces first, then state-box faces).
    pub limiting_face: usize,
    /// Largest alpha <= alpha_polytope at which the nonlinear decrease condition
    /// V(F(e, K e)) - V(e) <= -e^T Q* e held at every sampled point.
    pub alpha_verified: f64,
    /// Spectral radius of A_K.
    pub closed_loop_radius: f64,
    /// Relative residual of eq. 32 for the returned P.
    pub lyapunov_residual: f64,
    /// Sampled points at which the decrease condition was evaluated (all bisection steps).
    pub points_checked: usize,
}

impl<const NX: usize, const NU: usize> TerminalSet<NX, NU> {
    /// Starts the synthesis of the terminal ingredients for `model` with the state and input
    /// weights `q`, `r` and the input polytope `input` (see [`TerminalSynthesis`]): about
    /// the origin (x_eq = 0, u_eq = 0), no state box and the default
    /// [`TerminalSettings`] unless named otherwise; [`TerminalSynthesis::synthesize`]
    /// builds them.
    ///
    /// `input` constrains the total input u_eq + K e; a state box
    /// ([`TerminalSynthesis::state_box`]) constrains the deviation e itself (the paper's
    /// undefined X).
    ///
    /// # Example
    /// A pendulum-like plant x_dot = [x2, sin(x1) - 0.1 x2 + u] about the upright
    /// equilibrium with |u| <= 3 and a state box |x2| <= 1:
    /// ```
    /// use control_core::{ContinuousDynamics, ContinuousJacobian, Error as CoreError, Polytope, Rk4};
    /// use mpc_core::{StateBox, TerminalSet, TerminalSettings};
    /// use nalgebra::{Matrix1, Matrix2, Vector1, Vector2};
    /// struct Upright;
    /// impl ContinuousDynamics<2, 1> for Upright {
    ///     fn derivative(&self, x: &Vector2<f64>, u: &Vector1<f64>, _t: f64) -> Result<Vector2<f64>, CoreError> {
    ///         Ok(Vector2::new(x[1], x[0].sin() - 0.1 * x[1] + u[0]))
    ///     }
    /// }
    /// impl ContinuousJacobian<2, 1> for Upright {}
    /// let model = Rk4::new(Upright, 0.1, 1)?;
    /// let input = Polytope::symmetric_box(&Vector1::new(3.0))?;
    /// let state_box = StateBox { lower: Vector2::new(-10.0, -1.0), upper: Vector2::new(10.0, 1.0) };
    /// // the model, the weights Q and R, the input polytope; then the named settings
    /// let ts = TerminalSet::builder(&model, &Matrix2::identity(), &Matrix1::new(0.1), &input)
    ///     .equilibrium(&Vector2::zeros(), &Vector1::zeros())  // upright, no input (the default)
    ///     .state_box(&state_box)                              // |x2| <= 1 on the deviation
    ///     .settings(&TerminalSettings::default())             // eps, sampling, bisection
    ///     .synthesize()?;
    /// assert!(ts.closed_loop_radius < 1.0);                 // unstable plant, stabilised by K
    /// assert!(ts.alpha_verified > 0.0);                     // nonlinear decrease verified
    /// // Every point of the verified set keeps K e inside |u| <= 3.
    /// let e = ts.extreme_point(&(ts.k.transpose() * Vector1::new(1.0)), ts.alpha_verified).unwrap();
    /// assert!((ts.k * e)[0].abs() <= 3.0 + 1e-9);
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn builder<'a, M: Linearize<NX, NU>>(
        model: &'a M,
        q: &'a SMatrix<f64, NX, NX>,
        r: &'a SMatrix<f64, NU, NU>,
        input: &'a Polytope<NU>,
    ) -> TerminalSynthesis<'a, M, NX, NU> {
        TerminalSynthesis {
            model,
            q,
            r,
            input,
            x_eq: SVector::zeros(),
            u_eq: SVector::zeros(),
            state_box: None,
            settings: TerminalSettings::default(),
        }
    }

    /// Builds the terminal ingredients about (x_eq, u_eq) (eight positional arguments;
    /// [`TerminalSet::builder`] names them).
    ///
    /// # Errors
    /// As [`TerminalSynthesis::synthesize`].
    #[deprecated(
        since = "0.1.0",
        note = "use `TerminalSet::builder(&model, &q, &r, &input)` with `.equilibrium`, `.state_box`, `.settings` and `.synthesize()`"
    )]
    #[allow(clippy::too_many_arguments)]
    pub fn synthesize<M: Linearize<NX, NU>>(
        model: &M,
        x_eq: &SVector<f64, NX>,
        u_eq: &SVector<f64, NU>,
        q: &SMatrix<f64, NX, NX>,
        r: &SMatrix<f64, NU, NU>,
        input: &Polytope<NU>,
        state_box: Option<&StateBox<NX>>,
        settings: &TerminalSettings,
    ) -> Result<Self, Error> {
        Self::synthesize_with(model, x_eq, u_eq, q, r, input, state_box, settings)
    }

    // The one implementation behind the builder and the deprecated positional forms.
    #[allow(clippy::too_many_arguments)]
    fn synthesize_with<M: Linearize<NX, NU>>(
        model: &M,
        x_eq: &SVector<f64, NX>,
        u_eq: &SVector<f64, NU>,
        q: &SMatrix<f64, NX, NX>,
        r: &SMatrix<f64, NU, NU>,
        input: &Polytope<NU>,
        state_box: Option<&StateBox<NX>>,
        settings: &TerminalSettings,
    ) -> Result<Self, Error> {
        settings.validate()?;
        check_weight("terminal state weight Q", q, false)?;
        check_weight("terminal input weight R", r, true)?;
        control_core::check_finite("equilibrium state", x_eq.as_slice())?;
        control_core::check_finite("equilibrium input", u_eq.as_slice())?;
        let lin = model.linearize(x_eq, u_eq, 0)?;
        let drift = (lin.value - x_eq).amax();
        if drift > 1e-8 * (1.0 + x_eq.amax()) {
            return Err(Error::InvalidSetting {
                name: "equilibrium drift |F(x_eq, u_eq) - x_eq|",
                value: drift,
                reason: "terminal ingredients need an equilibrium of the discrete model",
            });
        }
        let LqrSolution {
            p: p_lqr,
            k,
            closed_loop,
            closed_loop_radius,
            ..
        } = dlqr(&lin.a, &lin.b, q, r)?;
        let q_star = q + k.transpose() * r * k;
        let p = dlyap(&closed_loop, &(q_star * settings.eps))?;
        let lyapunov_residual = {
            let res = closed_loop.transpose() * p * closed_loop - p + q_star * settings.eps;
            res.norm() / (p.norm() + q_star.norm() * settings.eps)
        };
        let p_inv = cholesky_factor("terminal P", &p)?;
        let p_inv = {
            let l_inv = p_inv.try_inverse().ok_or(Error::NotPositiveDefinite {
                what: "terminal P",
                kind: "",
                min_eigenvalue: 0.0,
            })?;
            l_inv.transpose() * l_inv
        };
        // Faces g^T e <= h: input faces a_i^T (u_eq + K e) <= h_i -> (K^T a_i)^T e <= h_i - a_i^T u_eq.
        let mut alpha_polytope = f64::INFINITY;
        let mut limiting_face = 0;
        let mut face = 0;
        let mut consider = |g: SVector<f64, NX>, h: f64, idx: usize| -> Result<(), Error> {
            let gpg = (g.transpose() * p_inv * g)[0];
            if h <= 0.0 {
                return Err(Error::NoTerminalLevel {
                    reason: "the equilibrium lies on or outside a constraint face",
                });
            }
            if gpg > 0.0 {
                let a = h * h / gpg;
                if a < alpha_polytope {
                    alpha_polytope = a;
                    limiting_face = idx;
                }
            }
            Ok(())
        };
        for (a, h) in input.faces() {
            consider(k.transpose() * a, h - a.dot(u_eq), face)?;
            face += 1;
        }
        if let Some(b) = state_box {
            b.validate()?;
            for i in 0..NX {
                let mut g = SVector::<f64, NX>::zeros();
                g[i] = 1.0;
                consider(g, b.upper[i], face)?;
                face += 1;
                consider(-g, -b.lower[i], face)?;
                face += 1;
            }
        }
        if !alpha_polytope.is_finite() {
            return Err(Error::NoTerminalLevel {
                reason: "no constraint bounds the level set (K = 0 and no state box)",
            });
        }
        // Nonlinear decrease check on sampled points of { e^T P e <= alpha }.
        let l = cholesky_factor("terminal P", &p)?;
        let l_t_inv = l
            .transpose()
            .try_inverse()
            .ok_or(Error::NotPositiveDefinite {
                what: "terminal P",
                kind: "",
                min_eigenvalue: 0.0,
            })?;
        let mut rng = SplitMix64::new(settings.seed);
        let dirs: Vec<SVector<f64, NX>> = (0..settings.directions)
            .map(|_| {
                let s = SVector::<f64, NX>::from_fn(|_, _| rng.normal());
                let s = s / s.norm().max(f64::MIN_POSITIVE);
                // e = L^-T s has e^T P e = s^T s = 1.
                l_t_inv * s
            })
            .collect();
        let mut points_checked = 0;
        let mut holds = |alpha: f64| -> bool {
            let rho = alpha.sqrt();
            for d in &dirs {
                for frac in settings.radii {
                    points_checked += 1;
                    let e = d * (rho * frac);
                    let u = u_eq + k * e;
                    let ok = match model.step(&(x_eq + e), &u, 0) {
                        Ok(next) => {
                            let en = next - x_eq;
                            let dv = (en.transpose() * p * en)[0] - (e.transpose() * p * e)[0];
                            dv <= -(e.transpose() * q_star * e)[0]
                        }
                        Err(_) => false,
                    };
                    if !ok {
                        return false;
                    }
                }
            }
            true
        };
        let alpha_verified = if holds(alpha_polytope) {
            alpha_polytope
        } else {
            let mut lo = alpha_polytope * 1e-16;
            if !holds(lo) {
                0.0
            } else {
                let mut hi = alpha_polytope;
                for _ in 0..settings.bisection_steps {
                    let mid = (lo * hi).sqrt();
                    if holds(mid) {
                        lo = mid;
                    } else {
                        hi = mid;
                    }
                }
                lo
            }
        };
        Ok(Self {
            q: *q,
            r: *r,
            a: lin.a,
            b: lin.b,
            k,
            p_lqr,
            p,
            q_star,
            eps: settings.eps,
            alpha_polytope,
            limiting_face,
            alpha_verified,
            closed_loop_radius,
            lyapunov_residual,
            points_checked,
        })
    }

    /// The terminal ingredients about the origin (x_eq = 0, u_eq = 0) with the input
    /// polytope only (five positional arguments; `TerminalSet::builder(model, q, r,
    /// input).settings(settings).synthesize()` is the same).
    ///
    /// # Errors
    /// As [`TerminalSynthesis::synthesize`].
    #[deprecated(
        since = "0.1.0",
        note = "use `TerminalSet::builder(&model, &q, &r, &input).settings(&settings).synthesize()`"
    )]
    pub fn at_rest<M: Linearize<NX, NU>>(
        model: &M,
        q: &SMatrix<f64, NX, NX>,
        r: &SMatrix<f64, NU, NU>,
        input: &Polytope<NU>,
        settings: &TerminalSettings,
    ) -> Result<Self, Error> {
        Self::builder(model, q, r, input)
            .settings(settings)
            .synthesize()
    }

    /// The terminal constraint { e^T P e <= alpha } at the chosen level: the
    /// [`TerminalLevel::Verified`] one (sampled decrease of the Lyapunov function) or the
    /// larger [`TerminalLevel::Polytope`] one (the input constraints alone), for
    /// [`crate::NmpcConstraints::terminal`].
    ///
    /// ```
    /// # use control_core::{ContinuousDynamics, ContinuousJacobian, Error, Polytope, Rk4};
    /// # use mpc_core::{TerminalLevel, TerminalSet, TerminalSettings};
    /// # use nalgebra::{Matrix1, Matrix2, SVector, Vector1, Vector2};
    /// # struct DoubleIntegrator;
    /// # impl ContinuousDynamics<2, 1> for DoubleIntegrator {
    /// #     fn derivative(&self, x: &SVector<f64, 2>, u: &SVector<f64, 1>, _t: f64)
    /// #         -> Result<SVector<f64, 2>, Error> { Ok(Vector2::new(x[1], u[0])) }
    /// # }
    /// # impl ContinuousJacobian<2, 1> for DoubleIntegrator {}
    /// # let model = Rk4::new(DoubleIntegrator, 0.1, 1)?;
    /// # let input = Polytope::symmetric_box(&Vector1::new(1.0))?;
    /// let ts = TerminalSet::builder(&model, &Matrix2::identity(), &Matrix1::new(0.1), &input)
    ///     .settings(&TerminalSettings::default())
    ///     .synthesize()?;
    /// let verified = ts.constraint(TerminalLevel::Verified);
    /// let polytope = ts.constraint(TerminalLevel::Polytope);
    /// assert_eq!(verified.p, ts.p);
    /// assert!(verified.alpha <= polytope.alpha);
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn constraint(&self, level: TerminalLevel) -> crate::TerminalConstraint<NX> {
        crate::TerminalConstraint {
            p: self.p,
            alpha: match level {
                TerminalLevel::Verified => self.alpha_verified,
                TerminalLevel::Polytope => self.alpha_polytope,
            },
        }
    }

    /// The point of { e^T P e <= alpha } that goes furthest along the face normal g:
    /// e* = sqrt(alpha) P^-1 g / sqrt(g^T P^-1 g) (where g^T e reaches its maximum).
    ///
    /// ```
    /// use control_core::{ContinuousDynamics, ContinuousJacobian, Error, Polytope, Rk4};
    /// use mpc_core::{TerminalSet, TerminalSettings};
    /// use nalgebra::{Matrix2, SVector, Vector1, Vector2};
    /// struct DoubleIntegrator;
    /// impl ContinuousDynamics<2, 1> for DoubleIntegrator {
    ///     fn derivative(&self, x: &SVector<f64, 2>, u: &SVector<f64, 1>, _t: f64)
    ///         -> Result<SVector<f64, 2>, Error> {
    ///         Ok(Vector2::new(x[1], u[0]))
    ///     }
    /// }
    /// impl ContinuousJacobian<2, 1> for DoubleIntegrator {}
    /// let model = Rk4::new(DoubleIntegrator, 0.1, 1)?;
    /// let input = Polytope::symmetric_box(&Vector1::new(1.0))?;
    /// let ts = TerminalSet::builder(&model, &Matrix2::identity(), &nalgebra::Matrix1::new(0.1), &input)
    ///     .settings(&TerminalSettings::default())
    ///     .synthesize()?;
    /// let g = Vector2::new(1.0, 0.0);
    /// let e = ts.extreme_point(&g, ts.alpha_verified).unwrap();
    /// // On the ellipsoid's boundary, and no point of it goes further along g: the
    /// // maximum of g^T e over e^T P e <= alpha is sqrt(alpha g^T P^-1 g).
    /// assert!(((e.transpose() * ts.p * e)[0] - ts.alpha_verified).abs() < 1e-9 * ts.alpha_verified);
    /// let p_inv = ts.p.try_inverse().unwrap();
    /// let reach = (ts.alpha_verified * (g.transpose() * p_inv * g)[0]).sqrt();
    /// assert!((g.dot(&e) - reach).abs() < 1e-12 * reach);
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn extreme_point(&self, g: &SVector<f64, NX>, alpha: f64) -> Option<SVector<f64, NX>> {
        let p_inv = self.p.try_inverse()?;
        let pg = p_inv * g;
        let gpg = g.dot(&pg);
        (gpg > 0.0).then(|| pg * (alpha / gpg).sqrt())
    }
}

/// A terminal-set synthesis being described, from [`TerminalSet::builder`]: the model,
/// the weights and the input polytope given, the rest named with defaults.
///
/// # Example
/// A damped velocity error e_dot = -0.5 e + u sampled at 0.5 s, about the origin (the usual
/// case of an error model: the inner loop's velocity error e = nu - nu_d with input
/// dtau = tau - tau_ff is at rest there), |u| <= 2:
/// ```
/// use control_core::{ContinuousDynamics, ContinuousJacobian, Error, Polytope, Rk4};
/// use mpc_core::{TerminalSet, TerminalSettings};
/// use nalgebra::{Matrix1, Vector1};
/// struct Damped;
/// impl ContinuousDynamics<1, 1> for Damped {
///     fn derivative(&self, e: &Vector1<f64>, u: &Vector1<f64>, _t: f64) -> Result<Vector1<f64>, Error> {
///         Ok(Vector1::new(-0.5 * e[0] + u[0]))
///     }
/// }
/// impl ContinuousJacobian<1, 1> for Damped {} // finite differences (exact here: linear)
/// let model = Rk4::new(Damped, 0.5, 1)?;
/// let input = Polytope::symmetric_box(&Vector1::new(2.0))?;
/// let ts = TerminalSet::builder(&model, &Matrix1::new(10.0), &Matrix1::new(1.0), &input)
///     .settings(&TerminalSettings { eps: 1.5, ..Default::default() })
///     .synthesize()?;
/// assert!(ts.closed_loop_radius < 1.0);          // A + B K is Schur stable
/// assert!(ts.alpha_verified > 0.0 && ts.alpha_verified <= ts.alpha_polytope);
/// assert_eq!(ts.q, Matrix1::new(10.0));          // the weights travel with P
/// assert_eq!(ts.eps, 1.5);                       // the named setting was used
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug, Clone)]
#[must_use = "a synthesis does nothing until `.synthesize()`"]
pub struct TerminalSynthesis<'a, M, const NX: usize, const NU: usize> {
    model: &'a M,
    q: &'a SMatrix<f64, NX, NX>,
    r: &'a SMatrix<f64, NU, NU>,
    input: &'a Polytope<NU>,
    x_eq: SVector<f64, NX>,
    u_eq: SVector<f64, NU>,
    state_box: Option<&'a StateBox<NX>>,
    settings: TerminalSettings,
}

impl<'a, M: Linearize<NX, NU>, const NX: usize, const NU: usize> TerminalSynthesis<'a, M, NX, NU> {
    /// The equilibrium (x_eq, u_eq) of the discrete model to synthesise about (default:
    /// the origin, x_eq = 0, u_eq = 0). `input` constrains the total input u_eq + K e.
    pub fn equilibrium(mut self, x_eq: &SVector<f64, NX>, u_eq: &SVector<f64, NU>) -> Self {
        self.x_eq = *x_eq;
        self.u_eq = *u_eq;
        self
    }

    /// A box on the deviation e = x - x_eq (the paper's undefined X; default: none).
    pub fn state_box(mut self, state_box: &'a StateBox<NX>) -> Self {
        self.state_box = Some(state_box);
        self
    }

    /// The synthesis settings (default [`TerminalSettings::default`]).
    pub fn settings(mut self, settings: &TerminalSettings) -> Self {
        self.settings = *settings;
        self
    }

    /// Builds the terminal ingredients: linearise (the model's `linearize`: analytic where
    /// it provides it), LQR gain K, eq. 32's P, the polytope level alpha (closed form per
    /// face), and the level verified on the nonlinear model by sampling and bisection.
    ///
    /// # Errors
    /// Weight errors, eps <= 1, [`Error::Unstabilisable`], a non-finite equilibrium, an
    /// equilibrium that is not one (||F(x_eq, u_eq) - x_eq|| too large), a polytope that
    /// does not contain u_eq in its interior ([`Error::NoTerminalLevel`]).
    pub fn synthesize(self) -> Result<TerminalSet<NX, NU>, Error> {
        TerminalSet::synthesize_with(
            self.model,
            &self.x_eq,
            &self.u_eq,
            self.q,
            self.r,
            self.input,
            self.state_box,
            &self.settings,
        )
    }
}
