//! The default QP solver of the MPC types: the Riccati interior point where the structure
//! allows it, clarabel otherwise or when the Riccati method falls short.

use super::clarabel::{ClarabelOcpSolver, ClarabelSettings};
use super::data::{OcpQp, OcpQpSolver, OcpSolution, QpInfo, QpStatus};
use crate::Error;
use nalgebra::SVector;

/// Which QP backend an MPC uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum QpBackend {
    /// The Riccati interior point where the structure allows it (everything but rate
    /// limits), clarabel otherwise; a Riccati solve that does not reach its tolerance (or
    /// reports infeasibility) is repeated by clarabel, whose status is then final.
    #[default]
    Auto,
    /// Always the Riccati interior point ([`crate::riccati::RiccatiOcpSolver`]).
    Riccati,
    /// Always clarabel ([`ClarabelOcpSolver`]).
    Clarabel,
}

/// QP settings of [`crate::Nmpc`] and [`crate::Lmpc`]: the backend and both solvers'
/// settings.
///
/// ```
/// use mpc_core::{QpBackend, QpSettings};
/// // Always Clarabel (no Riccati first), with a tighter tolerance.
/// let mut settings = QpSettings { backend: QpBackend::Clarabel, ..Default::default() };
/// settings.clarabel.tolerance = 1e-10;
/// assert!(settings.validate().is_ok());
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct QpSettings {
    /// Which backend. Default [`QpBackend::Auto`].
    pub backend: QpBackend,
    /// Settings of the Riccati interior point. Default [`crate::riccati::RiccatiSettings::default`].
    pub riccati: crate::riccati::RiccatiSettings,
    /// Settings of clarabel. Default [`ClarabelSettings::default`].
    pub clarabel: ClarabelSettings,
}

impl QpSettings {
    /// Checks both solvers' settings.
    ///
    /// # Errors
    /// [`Error::InvalidSetting`].
    ///
    /// ```
    /// use mpc_core::QpSettings;
    /// let mut s = QpSettings::default();
    /// assert!(s.validate().is_ok());
    /// s.clarabel.tolerance = 0.0;                    // a tolerance outside (0, 1)
    /// assert!(s.validate().is_err());
    /// ```
    pub fn validate(&self) -> Result<(), Error> {
        self.riccati.validate()?;
        self.clarabel.validate()
    }
}

/// How many solves each backend of an [`OcpSolver`] answered.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct BackendStats {
    /// Solves finished by the Riccati interior point.
    pub riccati: u64,
    /// Solves finished by clarabel (structure not supported, backend forced, or fallback).
    pub clarabel: u64,
    /// Of those, solves that clarabel repeated after the Riccati method fell short.
    pub fallbacks: u64,
}

/// The default [`OcpQpSolver`] of the MPC types: dispatches on [`QpSettings::backend`].
///
/// ```
/// use mpc_core::{OcpSolver, QpSettings};
/// // The default backend: Riccati where the structure allows, Clarabel otherwise.
/// let solver = OcpSolver::<4, 2>::new(QpSettings::default())?;
/// assert_eq!(solver.stats().riccati + solver.stats().clarabel, 0); // nothing solved yet
/// # Ok::<(), mpc_core::Error>(())
/// ```
#[derive(Debug)]
pub struct OcpSolver<const NX: usize, const NU: usize> {
    backend: QpBackend,
    riccati: crate::riccati::RiccatiOcpSolver<NX, NU>,
    clarabel: ClarabelOcpSolver<NX, NU>,
    stats: BackendStats,
    /// Whether the last solve's answer came from the Riccati backend (whose gains
    /// [`OcpQpSolver::stage_feedback`] then returns).
    riccati_answered: bool,
}

impl<const NX: usize, const NU: usize> OcpSolver<NX, NU> {
    /// A dispatcher with the given settings (no workspace is built before the first solve).
    ///
    /// # Errors
    /// Invalid settings.
    pub fn new(settings: QpSettings) -> Result<Self, Error> {
        Ok(Self {
            backend: settings.backend,
            riccati: crate::riccati::RiccatiOcpSolver::new(settings.riccati)?,
            clarabel: ClarabelOcpSolver::new(settings.clarabel)?,
            stats: BackendStats::default(),
            riccati_answered: false,
        })
    }

    /// Which backend answered how many solves.
    pub fn stats(&self) -> &BackendStats {
        &self.stats
    }
}

impl<const NX: usize, const NU: usize> OcpQpSolver<NX, NU> for OcpSolver<NX, NU> {
    fn solve(
        &mut self,
        qp: &OcpQp<NX, NU>,
        sol: &mut OcpSolution<NX, NU>,
    ) -> Result<QpInfo, Error> {
        self.dispatch(qp, sol)
    }

    /// The Riccati backend's gains when its answer was the last one; clarabel keeps none.
    fn stage_feedback(&self, k: usize, dx: &SVector<f64, NX>) -> Option<SVector<f64, NU>> {
        if self.riccati_answered {
            self.riccati.stage_feedback(k, dx)
        } else {
            None
        }
    }
}

impl<const NX: usize, const NU: usize> OcpSolver<NX, NU> {
    /// One solve by the configured backend (the fallback of `Auto` included), recording
    /// which backend answered.
    fn dispatch(
        &mut self,
        qp: &OcpQp<NX, NU>,
        sol: &mut OcpSolution<NX, NU>,
    ) -> Result<QpInfo, Error> {
        self.riccati_answered = false;
        let supported = crate::riccati::riccati_supports(qp.structure());
        let backend = match self.backend {
            QpBackend::Auto if !supported => QpBackend::Clarabel,
            b => b,
        };
        match backend {
            QpBackend::Clarabel => {
                self.stats.clarabel += 1;
                self.clarabel.solve(qp, sol)
            }
            QpBackend::Riccati => {
                self.stats.riccati += 1;
                let result = self.riccati.solve(qp, sol);
                self.riccati_answered = result.is_ok();
                result
            }
            QpBackend::Auto => match self.riccati.solve(qp, sol) {
                Ok(info) if info.status == QpStatus::Solved => {
                    self.stats.riccati += 1;
                    self.riccati_answered = true;
                    Ok(info)
                }
                Ok(_) | Err(Error::Infeasible { .. }) | Err(Error::QpFailed { .. }) => {
                    self.stats.clarabel += 1;
                    self.stats.fallbacks += 1;
                    self.clarabel.solve(qp, sol)
                }
                Err(e) => Err(e),
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::qp::OcpStructure;
    use nalgebra::{Matrix1, Vector1};

    /// x+ = x + u over three stages from x0 = 1, cost x^2 + u^2 per stage, no faces: the
    /// optimal policy's gains are those of the scalar Riccati recursion.
    fn scalar_qp() -> OcpQp<1, 1> {
        let mut qp = OcpQp::<1, 1>::new(OcpStructure {
            horizon: 3,
            input_faces: 0,
            state_box: [false],
            rate_limits: false,
            terminal_ellipsoid: false,
            soft_state_box: false,
        });
        qp.x0 = Vector1::new(1.0);
        for k in 0..3 {
            qp.a[k] = Matrix1::new(1.0);
            qp.b[k] = Matrix1::new(1.0);
            qp.r[k] = Matrix1::new(2.0);
        }
        for k in 0..=3 {
            qp.q[k] = Matrix1::new(2.0);
        }
        qp
    }

    /// The dispatcher hands out the Riccati backend's gains only when that backend gave
    /// the answer: clarabel keeps none. The gains are the scalar recursion's: with
    /// p_3 = 1, k_k = -p_{k+1} / (1 + p_{k+1}) and p_k = 1 + p_{k+1} / (1 + p_{k+1}).
    #[test]
    fn the_gains_come_from_the_backend_that_answered() {
        let qp = scalar_qp();
        let mut sol = OcpSolution::new(3);
        let dx = Vector1::new(1.0);
        let settings = |backend| QpSettings {
            backend,
            ..Default::default()
        };
        let mut clarabel = OcpSolver::<1, 1>::new(settings(QpBackend::Clarabel)).unwrap();
        clarabel.solve(&qp, &mut sol).unwrap();
        assert!(clarabel.stage_feedback(1, &dx).is_none());
        for backend in [QpBackend::Auto, QpBackend::Riccati] {
            let mut solver = OcpSolver::<1, 1>::new(settings(backend)).unwrap();
            assert!(solver.stage_feedback(1, &dx).is_none(), "no solve yet");
            solver.solve(&qp, &mut sol).unwrap();
            let p3 = 1.0;
            let p2: f64 = 1.0 + p3 / (1.0 + p3);
            let (k1, k2) = (-p2 / (1.0 + p2), -p3 / (1.0 + p3));
            approx::assert_relative_eq!(
                solver.stage_feedback(1, &dx).unwrap()[0],
                k1,
                epsilon = 1e-12
            );
            approx::assert_relative_eq!(
                solver.stage_feedback(2, &dx).unwrap()[0],
                k2,
                epsilon = 1e-12
            );
        }
    }
}
