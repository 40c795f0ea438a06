//! The SQP's workspace, sized for one dimension and reused across solves, and the parts of an
//! iteration that work on it: the exact model, the QP step (active-set updates or Clarabel),
//! the Armijo backtracking.

use clarabel::solver::{DefaultSolver, IPSolver, SolverStatus, SupportedConeT};

use super::hessian::{regularise, Regularisation};
use super::qp::{box_rows, clarabel_settings, dense_upper_csc, pack_upper};
use super::reduced::{active_set_qp, ReducedWorkspace, Side};
use super::riccati::{active_set_riccati, RiccatiWorkspace};
use super::solve::{active_set_from_duals, armijo_accepts, read_active_set};
use crate::backend::{FailReason, SolveStats, SolveStatus};
use crate::nlp::Nlp;

/// Memory sized for one dimension and reused across solves.
pub(super) struct Workspace {
    pub(super) n: usize,
    pub(super) qp: Option<DefaultSolver<f64>>,
    pub(super) hess: Vec<f64>,
    pub(super) model: Vec<f64>,
    pub(super) p_upper: Vec<f64>,
    pub(super) b: Vec<f64>,
    pub(super) g: Vec<f64>,
    pub(super) g_new: Vec<f64>,
    pub(super) trial: Vec<f64>,
    pub(super) d: Vec<f64>,
    pub(super) s: Vec<f64>,
    pub(super) y: Vec<f64>,
    pub(super) bs: Vec<f64>,
    pub(super) free: Vec<usize>,
    pub(super) reg: Regularisation,
    pub(super) reduced: ReducedWorkspace,
    /// The QP's step bounds `lower − x`, `upper − x`.
    pub(super) dl: Vec<f64>,
    pub(super) du: Vec<f64>,
    /// The active-set guess for the next QP: the last QP's set.
    pub(super) guess: Vec<Side>,
    /// The variables the gradient holds at a bound at the iterate (Free: not held), pinned
    /// there in the stage-wise QP as the dense model puts them on a diagonal row of their own.
    pinned: Vec<Side>,
    /// Settings last given to the QP solver: (refinement, time limit set).
    pub(super) applied: (bool, Option<()>),
    /// The model's diagonal (the scale of the projected-gradient fallback step).
    pub(super) diag: Vec<f64>,
    /// The Riccati recursion's buffers, for a stage-wise problem.
    pub(super) stage: Option<RiccatiWorkspace>,
}

impl Workspace {
    pub(super) fn new(n: usize) -> Self {
        Workspace {
            n,
            qp: None,
            hess: vec![0.0; n * n],
            model: vec![0.0; n * n],
            p_upper: vec![0.0; n * (n + 1) / 2],
            b: vec![0.0; 2 * n],
            g: vec![0.0; n],
            g_new: vec![0.0; n],
            trial: vec![0.0; n],
            d: vec![0.0; n],
            s: vec![0.0; n],
            y: vec![0.0; n],
            bs: vec![0.0; n],
            free: Vec::with_capacity(n),
            reg: Regularisation::new(n),
            reduced: ReducedWorkspace::new(n),
            dl: vec![0.0; n],
            du: vec![0.0; n],
            guess: vec![Side::Free; n],
            pinned: vec![Side::Free; n],
            applied: (false, None),
            diag: vec![0.0; n],
            stage: None,
        }
    }
}

impl Workspace {
    /// The start of the BFGS model: the identity scaled by the largest gradient entry (at
    /// least 1).
    pub(super) fn scaled_identity(&mut self) {
        let n = self.n;
        let scale = self.g.iter().fold(1.0_f64, |a, v| a.max(v.abs()));
        self.model.iter_mut().for_each(|v| *v = 0.0);
        for i in 0..n {
            self.model[i * n + i] = scale;
        }
    }

    /// Whether the QPs go to the Riccati recursion: the problem is stage-wise with at least
    /// `min_stages` stages (0: never) and a shape matching its dimension. Sizes the recursion's
    /// buffers once per shape.
    pub(super) fn prepare_stagewise(&mut self, nlp: &dyn Nlp, min_stages: usize) -> bool {
        let Some(sw) = nlp.stagewise() else {
            return false;
        };
        let shape = sw.shape();
        let (stages, nx, nu) = shape;
        if min_stages == 0 || stages < min_stages || nx == 0 || nu == 0 || stages * nu != self.n {
            return false;
        }
        if self.stage.as_ref().map(|r| r.shape()) != Some(shape) {
            self.stage = Some(RiccatiWorkspace::new(shape));
        }
        true
    }

    /// The QP step of a stage-wise problem into `d`: the stage model at `x`, then the active-set
    /// Riccati recursion from the last QP's set (read off the iterate at the `first`
    /// iteration). Ok(true): solved (counted in `qp_stagewise`); Ok(false): no guess passed,
    /// the caller takes the dense path; Err: the status to stop with.
    pub(super) fn stagewise_step(
        &mut self,
        nlp: &dyn Nlp,
        x: &[f64],
        (lo, hi): (&[f64], &[f64]),
        set: &super::SqpSettings,
        first: bool,
        stats: &mut SolveStats,
    ) -> Result<bool, SolveStatus> {
        let (Some(sw), Some(rws)) = (nlp.stagewise(), self.stage.as_mut()) else {
            return Ok(false);
        };
        if !sw.stage_model(x, &mut rws.model) {
            return Err(SolveStatus::Failed(FailReason::NonFinite));
        }
        stats.hessian_evals += 1;
        for i in 0..self.n {
            self.du[i] = hi[i] - x[i];
            self.dl[i] = lo[i] - x[i];
        }
        if first {
            read_active_set(x, &self.g, lo, hi, &mut self.guess);
        }
        read_active_set(x, &self.g, lo, hi, &mut self.pinned);
        let tries = set.active_set_tries.max(1);
        if !active_set_riccati(
            rws,
            &self.g,
            (&self.dl, &self.du),
            (&mut self.guess, &self.pinned),
            tries,
            set.min_curvature,
            &mut self.d,
        ) {
            return Ok(false);
        }
        stats.extra.add_at(super::counter::QP_SOLVES, 1);
        stats.extra.add_at(super::counter::QP_STAGEWISE, 1);
        let nu = rws.model.nu;
        for i in 0..self.n {
            let (k, c) = (i / nu, i % nu);
            self.diag[i] = rws.model.huu[k * nu * nu + c * nu + c] + rws.shift;
        }
        Ok(true)
    }

    /// The QP step of a stage-wise problem whose recursion found no active set while its guesses
    /// were still progressing past `active_set_tries` (the set far from the first guess, where
    /// the dense active-set step would need as many guesses, each an O(N³) factorisation):
    /// Clarabel on the sparse form of the stage model `stagewise_step` left (with its step
    /// bounds), into `d`, `guess` and `diag`. `false` when the set was near (the dense
    /// active-set step from the guess is cheaper: measured at N = 120, 3.9 ms a fallback against
    /// the interior-point method's 6.4 ms) or Clarabel did not solve it (the caller takes the
    /// dense path).
    pub(super) fn sparse_step(
        &mut self,
        set: &super::SqpSettings,
        refine: bool,
        left: Option<f64>,
        stats: &mut SolveStats,
    ) -> bool {
        let Some(rws) = self.stage.as_ref().filter(|r| r.far) else {
            return false;
        };
        let solved = super::sparse::sparse_step(
            &rws.model,
            (&self.dl, &self.du),
            clarabel_settings(set, refine, left),
            (&mut self.d, &mut self.guess, &mut self.diag),
        )
        .is_ok();
        if solved {
            stats.extra.add_at(super::counter::QP_SOLVES, 1);
            stats.extra.add_at(super::counter::QP_SPARSE, 1);
        }
        solved
    }

    /// The dense model's diagonal into `diag`.
    pub(super) fn diagonal_of_model(&mut self) {
        let n = self.n;
        for i in 0..n {
            self.diag[i] = self.model[i * n + i];
        }
    }

    /// The exact Hessian at `x`, regularised on the free variables into `model`; Err: the
    /// status to stop with.
    pub(super) fn exact_model(
        &mut self,
        nlp: &dyn Nlp,
        x: &[f64],
        min_curvature: f64,
        stats: &mut SolveStats,
    ) -> Result<(), SolveStatus> {
        if !nlp.hessian(x, &mut self.hess) {
            return Err(SolveStatus::Failed(FailReason::Library(
                "problem declared a Hessian but returned none".into(),
            )));
        }
        stats.hessian_evals += 1;
        let bounds = (nlp.lower(), nlp.upper());
        if !regularise(
            self.n,
            &self.hess,
            x,
            &self.g,
            bounds,
            min_curvature,
            &mut self.free,
            &mut self.reg,
            &mut self.model,
        ) {
            return Err(SolveStatus::Failed(FailReason::NonFinite));
        }
        Ok(())
    }

    /// The QP step into `d`: by active-set updates from the last QP's set (the set read off the
    /// iterate at the `first` iteration) when one passes the QP's optimality check, otherwise
    /// by Clarabel (with its refinement when `refine`, within `left` seconds). Returns the QP's
    /// status, or the SQP's status when the QP could not be used.
    pub(super) fn qp_step(
        &mut self,
        x: &[f64],
        (lo, hi): (&[f64], &[f64]),
        set: &super::SqpSettings,
        (first, refine): (bool, bool),
        left: Option<f64>,
        stats: &mut SolveStats,
    ) -> Result<SolverStatus, SolveStatus> {
        for i in 0..self.n {
            self.du[i] = hi[i] - x[i];
            self.dl[i] = lo[i] - x[i];
        }
        let mut reduced = false;
        if set.active_set_tries > 0 {
            if first {
                read_active_set(x, &self.g, lo, hi, &mut self.guess);
            }
            reduced = active_set_qp(
                &self.model,
                &self.g,
                (&self.dl, &self.du),
                &mut self.guess,
                set.active_set_tries,
                &mut self.reduced,
                &mut self.d,
            );
        }
        stats.extra.add_at(super::counter::QP_SOLVES, 1);
        if reduced {
            stats.extra.add_at(super::counter::QP_REDUCED, 1);
            return Ok(SolverStatus::Solved);
        }
        let (status, refined) = self.clarabel_step(set, refine, left)?;
        stats
            .extra
            .add_at(super::counter::QP_REFINED, u64::from(refined));
        Ok(status)
    }

    /// Armijo backtracking from `x` (objective `f`, directional derivative `slope`) along `d`,
    /// the trial points projected into the box and left in `trial`: whether one was accepted,
    /// and its step length.
    pub(super) fn backtrack(
        &mut self,
        nlp: &dyn Nlp,
        x: &[f64],
        f: f64,
        slope: f64,
        set: &super::SqpSettings,
        stats: &mut SolveStats,
    ) -> (bool, f64) {
        let (lo, hi) = (nlp.lower(), nlp.upper());
        let mut alpha = 1.0;
        for _ in 0..set.max_backtracks {
            for i in 0..self.n {
                self.trial[i] = (x[i] + alpha * self.d[i]).clamp(lo[i], hi[i]);
            }
            let ft = nlp.cost(&self.trial);
            stats.cost_evals += 1;
            if armijo_accepts(ft, f, set.armijo, alpha, slope) {
                return (true, alpha);
            }
            alpha *= 0.5;
        }
        (false, alpha)
    }

    /// Solves the QP at the current model, gradient and step bounds with Clarabel, writing its
    /// step into `d` and the active set it found into `guess`. Returns Clarabel's status and
    /// whether its iterative refinement was on, or the SQP's status when the QP could not be
    /// used.
    pub(super) fn clarabel_step(
        &mut self,
        set: &super::SqpSettings,
        refine: bool,
        left: Option<f64>,
    ) -> Result<(SolverStatus, bool), SolveStatus> {
        let n = self.n;
        pack_upper(n, &self.model, &mut self.p_upper);
        for i in 0..n {
            self.b[i] = self.du[i];
            self.b[n + i] = -self.dl[i];
        }
        // build once per dimension, then update in place
        let reused = match self.qp.as_mut() {
            Some(qp) => {
                qp.update_P(&self.p_upper).is_ok()
                    && qp.update_q(&self.g).is_ok()
                    && qp.update_b(&self.b).is_ok()
            }
            None => false,
        };
        if !reused {
            let p = dense_upper_csc(n, self.p_upper.clone());
            let cones = [SupportedConeT::NonnegativeConeT(2 * n)];
            match DefaultSolver::new(
                &p,
                &self.g,
                &box_rows(n),
                &self.b,
                &cones,
                clarabel_settings(set, refine, None),
            ) {
                Ok(qp) => {
                    self.qp = Some(qp);
                    self.applied = (refine, None);
                }
                Err(e) => {
                    return Err(SolveStatus::Failed(FailReason::QpSolver(e.to_string())));
                }
            }
        }
        let qp = self.qp.as_mut().expect("QP solver just built");
        if left.is_some() || self.applied != (refine, None) {
            if qp
                .update_settings(clarabel_settings(set, refine, left))
                .is_err()
            {
                return Err(SolveStatus::Failed(FailReason::QpSolver(
                    "settings not accepted".into(),
                )));
            }
            self.applied = (refine, left.map(|_| ()));
        }
        qp.solve();
        let qs = qp.solution.status;
        if qs == SolverStatus::MaxTime {
            return Err(SolveStatus::Deadline);
        }
        if !matches!(
            qs,
            SolverStatus::Solved | SolverStatus::AlmostSolved | SolverStatus::InsufficientProgress
        ) {
            return Err(SolveStatus::Failed(FailReason::QpSolver(format!("{qs:?}"))));
        }
        let sol = &qp.solution;
        self.d.copy_from_slice(&sol.x[..n]);
        active_set_from_duals(&sol.z, &sol.s, &mut self.guess);
        Ok((qs, qp.settings().iterative_refinement_enable))
    }
}
