//! The actor problem of all three controllers, written once.
//!
//! Decision variables are the N actions `u₀ … u_{N−1}` laid out stage-major
//! (`[v₀, ω₀, v₁, ω₁, …]`). The prediction starts at the current state in the goal frame,
//! `x̂₀`, and runs the Euler model `x̂ₖ₊₁ = x̂ₖ + h·f(x̂ₖ, uₖ)` on the unwrapped heading. Every
//! stage adds one quadratic form of χₖ = [x̂ₖ, uₖ]:
//!
//! | controller | stage k < N−1 | stage N−1 |
//! |---|---|---|
//! | MPC | γᵏ ρ(χₖ) | γᴺ⁻¹ ρ(χ_{N−1}) |
//! | RQL | γᵏ ρ(χₖ) | Q̂(χ_{N−1}) |
//! | SQL | Q̂(χₖ) | Q̂(χ_{N−1}) |
//!
//! [`Controller::stage_term`] is the only place the controllers differ. One forward rollout and
//! one reverse (adjoint) pass, generic over [`Real`], give the objective and its exact gradient;
//! run on dual numbers, the same pass gives exact Hessian columns (forward over reverse).

use std::cell::RefCell;
use std::fmt;
use std::str::FromStr;

use mpcrl_solvers::{Nlp, StageModel, Stagewise};
use serde::{Deserialize, Serialize};

use crate::cost::{Critic, CHI};
use crate::dual::{Dual, Real};
use crate::model::{Limits, Pose};

/// The three predictive controllers.
#[derive(
    Clone,
    Copy,
    Debug,
    PartialEq,
    Eq,
    Hash,
    PartialOrd,
    Ord,
    Serialize,
    Deserialize,
    clap::ValueEnum,
)]
#[serde(rename_all = "kebab-case")]
pub enum Controller {
    /// Model predictive control: discounted running costs over the horizon.
    Mpc,
    /// Rollout Q-learning: running costs, then the critic at the last stage.
    Rql,
    /// Stacked Q-learning: the critic at every stage.
    Sql,
}

impl Controller {
    /// Every controller.
    pub const ALL: [Controller; 3] = [Controller::Mpc, Controller::Rql, Controller::Sql];

    /// The name used on the command line and in files.
    pub fn name(self) -> &'static str {
        match self {
            Controller::Mpc => "mpc",
            Controller::Rql => "rql",
            Controller::Sql => "sql",
        }
    }

    /// Whether the controller uses a critic.
    pub fn uses_critic(self) -> bool {
        !matches!(self, Controller::Mpc)
    }

    /// The term stage `k` of an `n`-stage horizon adds.
    pub fn stage_term(self, k: usize, n: usize, gamma: f64) -> StageTerm {
        match self {
            Controller::Mpc => StageTerm::Running(gamma.powi(k as i32)),
            Controller::Rql if k + 1 < n => StageTerm::Running(gamma.powi(k as i32)),
            Controller::Rql | Controller::Sql => StageTerm::Critic,
        }
    }
}

impl fmt::Display for Controller {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Controller {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        Controller::ALL
            .into_iter()
            .find(|c| c.name() == s)
            .ok_or_else(|| format!("unknown controller `{s}` (expected one of: mpc, rql, sql)"))
    }
}

/// What one stage adds to the objective.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum StageTerm {
    /// The running cost ρ(χ) times the given discount factor.
    Running(f64),
    /// The critic Q̂(χ).
    Critic,
}

/// Everything that defines an actor problem except the current state.
#[derive(Clone, Debug, PartialEq)]
pub struct ActorSpec {
    /// Which controller's objective.
    pub controller: Controller,
    /// Number of actions N (≥ 1).
    pub horizon_steps: usize,
    /// Euler prediction step h [s].
    pub pred_step: f64,
    /// Diagonal R of the running cost over [x, y, θ, v, ω].
    pub weights: [f64; CHI],
    /// Discount factor γ per stage.
    pub gamma: f64,
    /// Action bounds.
    pub limits: Limits,
    /// Critic (RQL and SQL).
    pub critic: Option<Critic>,
}

struct Scratch {
    xs: Vec<[f64; 3]>,
    dual_u: Vec<Dual>,
    dual_xs: Vec<[Dual; 3]>,
    dual_g: Vec<Dual>,
}

/// The actor problem at one state, implementing [`Nlp`]. Build once, then move it from state to
/// state with [`ActorProblem::set_state`] and [`ActorProblem::set_critic`]: evaluation does not
/// allocate.
pub struct ActorProblem {
    spec: ActorSpec,
    state: Pose,
    terms: Vec<StageTerm>,
    critic_m: [[f64; CHI]; CHI],
    lower: Vec<f64>,
    upper: Vec<f64>,
    scratch: RefCell<Scratch>,
}

impl ActorProblem {
    /// Builds the problem at `state` (goal frame). `spec.horizon_steps` must be ≥ 1, and RQL/SQL
    /// need a critic; the caller validates the numbers (the problem-file module does).
    pub fn new(spec: ActorSpec, state: Pose) -> Self {
        let n = spec.horizon_steps.max(1);
        let terms = (0..n)
            .map(|k| spec.controller.stage_term(k, n, spec.gamma))
            .collect();
        let critic_m = spec
            .critic
            .as_ref()
            .map_or([[0.0; CHI]; CHI], |c| c.features.matrix(&c.theta));
        let lim = spec.limits;
        let lower = (0..n).flat_map(|_| [-lim.v_max, -lim.omega_max]).collect();
        let upper = (0..n).flat_map(|_| [lim.v_max, lim.omega_max]).collect();
        ActorProblem {
            spec,
            state,
            terms,
            critic_m,
            lower,
            upper,
            scratch: RefCell::new(Scratch {
                xs: vec![[0.0; 3]; n],
                dual_u: vec![Dual::default(); 2 * n],
                dual_xs: vec![[Dual::default(); 3]; n],
                dual_g: vec![Dual::default(); 2 * n],
            }),
        }
    }

    /// The specification.
    pub fn spec(&self) -> &ActorSpec {
        &self.spec
    }

    /// Number of actions N.
    pub fn horizon_steps(&self) -> usize {
        self.terms.len()
    }

    /// The current state (goal frame).
    pub fn state(&self) -> Pose {
        self.state
    }

    /// Moves the problem to a new current state (goal frame).
    pub fn set_state(&mut self, state: Pose) {
        self.state = state;
    }

    /// Replaces the critic weights (same feature map).
    pub fn set_critic_weights(&mut self, theta: &[f64]) {
        if let Some(c) = self.spec.critic.as_mut() {
            c.theta.copy_from_slice(theta);
            self.critic_m = c.features.matrix(&c.theta);
        }
    }

    /// The predicted states x̂₀ … x̂_{N−1} for the actions `u`.
    pub fn predict(&self, u: &[f64]) -> Vec<[f64; 3]> {
        let mut xs = vec![[0.0; 3]; self.terms.len()];
        rollout_adjoint(
            self,
            [self.state[0], self.state[1], self.state[2]],
            u,
            &mut xs,
            None,
            None,
        );
        xs
    }
}

/// The warm start of the next control step: `prev` shifted one stage (u₁ … u_{N−1}), its last
/// action repeated, written into `warm` (both of length 2N, N ≥ 1).
pub fn shift_warm_start(prev: &[f64], warm: &mut [f64]) {
    let m = prev.len();
    warm[..m - 2].copy_from_slice(&prev[2..]);
    warm[m - 2..].copy_from_slice(&prev[m - 2..]);
}

/// Value and gradient (with respect to χ) of one stage term.
#[inline(always)]
fn stage<T: Real>(
    term: StageTerm,
    w: &[f64; CHI],
    m: &[[f64; CHI]; CHI],
    chi: &[T; CHI],
    ds: &mut [T; CHI],
) -> T {
    let mut val = T::cst(0.0);
    match term {
        StageTerm::Running(disc) => {
            for i in 0..CHI {
                let wi = chi[i].scale(w[i] * disc);
                val += chi[i] * wi;
                ds[i] = wi.scale(2.0);
            }
        }
        StageTerm::Critic => {
            for i in 0..CHI {
                let mut mi = T::cst(0.0);
                for j in 0..CHI {
                    mi += chi[j].scale(m[i][j]);
                }
                val += chi[i] * mi;
                ds[i] = mi.scale(2.0);
            }
        }
    }
    val
}

/// The one rollout and the one adjoint pass. Returns the objective; writes the gradient into
/// `grad` when given. `xs` receives the predicted states x̂₀ … x̂_{N−1}.
/// What the adjoint pass hands to a visitor at stage k: k, χₖ, the stage term's gradient ∂ℓₖ/∂χ
/// and the adjoint λₖ₊₁ = ∂J/∂x̂ₖ₊₁.
type StageVisit<'a, T> = dyn FnMut(usize, &[T; CHI], &[T; CHI], [T; 3]) + 'a;

fn rollout_adjoint<T: Real>(
    p: &ActorProblem,
    x0: [T; 3],
    u: &[T],
    xs: &mut [[T; 3]],
    mut grad: Option<&mut [T]>,
    mut visit: Option<&mut StageVisit<'_, T>>,
) -> T {
    let n = p.terms.len();
    let h = p.spec.pred_step;
    let w = &p.spec.weights;
    let mut ds = [T::cst(0.0); CHI];
    let mut x = x0;
    let mut total = T::cst(0.0);
    for k in 0..n {
        xs[k] = x;
        let (v, om) = (u[2 * k], u[2 * k + 1]);
        let chi = [x[0], x[1], x[2], v, om];
        total += stage(p.terms[k], w, &p.critic_m, &chi, &mut ds);
        let (s, c) = x[2].sin_cos();
        x = [
            x[0] + (v * c).scale(h),
            x[1] + (v * s).scale(h),
            x[2] + om.scale(h),
        ];
    }
    if grad.is_some() || visit.is_some() {
        // λ = ∂J/∂x̂ₖ₊₁ (total derivative through later stages); x̂_N enters no term
        let mut lam = [T::cst(0.0); 3];
        for k in (0..n).rev() {
            let xk = xs[k];
            let (v, om) = (u[2 * k], u[2 * k + 1]);
            let chi = [xk[0], xk[1], xk[2], v, om];
            stage(p.terms[k], w, &p.critic_m, &chi, &mut ds);
            let (s, c) = xk[2].sin_cos();
            if let Some(g) = grad.as_deref_mut() {
                g[2 * k] = ds[3] + (c * lam[0] + s * lam[1]).scale(h);
                g[2 * k + 1] = ds[4] + lam[2].scale(h);
            }
            if let Some(f) = visit.as_deref_mut() {
                f(k, &chi, &ds, lam);
            }
            let lam_theta = ds[2] + lam[2] + (v * (c * lam[1] - s * lam[0])).scale(h);
            lam = [ds[0] + lam[0], ds[1] + lam[1], lam_theta];
        }
    }
    total
}

impl Nlp for ActorProblem {
    fn dim(&self) -> usize {
        2 * self.terms.len()
    }

    fn lower(&self) -> &[f64] {
        &self.lower
    }

    fn upper(&self) -> &[f64] {
        &self.upper
    }

    fn cost(&self, u: &[f64]) -> f64 {
        let mut s = self.scratch.borrow_mut();
        rollout_adjoint(self, self.state, u, &mut s.xs, None, None)
    }

    fn cost_gradient(&self, u: &[f64], grad: &mut [f64]) -> f64 {
        let mut s = self.scratch.borrow_mut();
        rollout_adjoint(self, self.state, u, &mut s.xs, Some(grad), None)
    }

    fn has_hessian(&self) -> bool {
        true
    }

    fn hessian(&self, u: &[f64], hess: &mut [f64]) -> bool {
        let dim = self.dim();
        let mut guard = self.scratch.borrow_mut();
        let s = &mut *guard;
        let x0 = self.state.map(Dual::cst);
        for (d, &v) in s.dual_u.iter_mut().zip(u) {
            *d = Dual::cst(v);
        }
        for j in 0..dim {
            s.dual_u[j].du = 1.0;
            rollout_adjoint(
                self,
                x0,
                &s.dual_u,
                &mut s.dual_xs,
                Some(&mut s.dual_g),
                None,
            );
            s.dual_u[j].du = 0.0;
            for i in 0..dim {
                hess[i * dim + j] = s.dual_g[i].du;
            }
        }
        // symmetrise against round-off
        for i in 0..dim {
            for j in 0..i {
                let a = 0.5 * (hess[i * dim + j] + hess[j * dim + i]);
                hess[i * dim + j] = a;
                hess[j * dim + i] = a;
            }
        }
        true
    }

    fn stagewise(&self) -> Option<&dyn Stagewise> {
        Some(self)
    }
}

impl Stagewise for ActorProblem {
    fn shape(&self) -> (usize, usize, usize) {
        (self.terms.len(), 3, 2)
    }

    /// The one rollout and the one adjoint pass, whose visitor writes each stage's blocks: the Euler step's Jacobians, the stage term's Hessian (2·disc·diag(R) or M + Mᵀ)
    /// and the dynamics' curvature weighted by the adjoint λₖ₊₁ (only θ and v enter it
    /// nonlinearly: ∂²/∂θ² = −h v (cos θ λ₀ + sin θ λ₁), ∂²/∂θ∂v = h (cos θ λ₁ − sin θ λ₀)).
    fn stage_model(&self, u: &[f64], m: &mut StageModel) -> bool {
        let h = self.spec.pred_step;
        let w = &self.spec.weights;
        let mut guard = self.scratch.borrow_mut();
        let mut visit = |k: usize, chi: &[f64; CHI], ds: &[f64; CHI], lam: [f64; 3]| {
            let (v, theta) = (chi[3], chi[2]);
            let mut hs = [[0.0; CHI]; CHI];
            match self.terms[k] {
                StageTerm::Running(disc) => {
                    for i in 0..CHI {
                        hs[i][i] = 2.0 * disc * w[i];
                    }
                }
                StageTerm::Critic => {
                    for i in 0..CHI {
                        for j in 0..CHI {
                            hs[i][j] = self.critic_m[i][j] + self.critic_m[j][i];
                        }
                    }
                }
            }
            let (s, c) = theta.sin_cos();
            hs[2][2] += -h * v * (c * lam[0] + s * lam[1]);
            let cross = h * (c * lam[1] - s * lam[0]);
            hs[2][3] += cross;
            hs[3][2] += cross;
            let a = &mut m.a[9 * k..][..9];
            a.copy_from_slice(&[1.0, 0.0, -h * v * s, 0.0, 1.0, h * v * c, 0.0, 0.0, 1.0]);
            m.b[6 * k..][..6].copy_from_slice(&[h * c, 0.0, h * s, 0.0, 0.0, h]);
            for i in 0..3 {
                for j in 0..3 {
                    m.hxx[9 * k + 3 * i + j] = hs[i][j];
                }
                for j in 0..2 {
                    m.hxu[6 * k + 2 * i + j] = hs[i][3 + j];
                }
                m.lx[3 * k + i] = ds[i];
            }
            for i in 0..2 {
                for j in 0..2 {
                    m.huu[4 * k + 2 * i + j] = hs[3 + i][3 + j];
                }
                m.lu[2 * k + i] = ds[3 + i];
            }
        };
        rollout_adjoint(self, self.state, u, &mut guard.xs, None, Some(&mut visit));
        m.a.iter()
            .chain(&m.b)
            .chain(&m.hxx)
            .chain(&m.hxu)
            .chain(&m.huu)
            .chain(&m.lx)
            .chain(&m.lu)
            .all(|v| v.is_finite())
    }
}

#[cfg(test)]
mod tests {
    use super::{shift_warm_start, ActorProblem, ActorSpec, Controller};
    use crate::cost::{Critic, Features};
    use crate::model::Profile;
    use mpcrl_solvers::Nlp;

    fn spec(controller: Controller, n: usize, critic: Option<Critic>) -> ActorSpec {
        ActorSpec {
            controller,
            horizon_steps: n,
            pred_step: 0.1,
            weights: [1.0, 10.0, 1.0, 0.0, 0.0],
            gamma: 1.0,
            limits: Profile::Paper.limits(),
            critic,
        }
    }

    #[test]
    fn names_are_the_command_line_names() {
        for (c, name) in [
            (Controller::Mpc, "mpc"),
            (Controller::Rql, "rql"),
            (Controller::Sql, "sql"),
        ] {
            assert_eq!(c.name(), name);
            assert_eq!(c.to_string(), name);
            assert_eq!(name.parse::<Controller>(), Ok(c));
        }
        assert!("MPC".parse::<Controller>().is_err());
    }

    /// x̂₀ is the state, x̂ₖ₊₁ = x̂ₖ + h·(v cos θ, v sin θ, ω), by hand for N = 3, h = 0.1.
    #[test]
    fn predict_is_the_euler_rollout_by_hand() {
        let p = ActorProblem::new(spec(Controller::Mpc, 3, None), [1.0, 2.0, 0.0]);
        assert_eq!(p.horizon_steps(), 3);
        assert_eq!(p.dim(), 6);
        let xs = p.predict(&[0.2, 0.0, 0.1, 1.0, 0.0, 0.0]);
        let want = [[1.0, 2.0, 0.0], [1.02, 2.0, 0.0], [1.03, 2.0, 0.1]];
        assert_eq!(xs.len(), 3);
        for (x, w) in xs.iter().zip(want) {
            for (a, b) in x.iter().zip(w) {
                assert!((a - b).abs() < 1e-15, "{xs:?}");
            }
        }
    }

    /// SQL with one stage is Q̂(χ₀) = Σ θᵢχᵢ² (rcognita's diagonal features): by hand before and
    /// after the weights are replaced.
    #[test]
    fn critic_weights_are_replaced() {
        let critic = Critic {
            features: Features::QuadNomix,
            theta: vec![1.0; 5],
        };
        let mut p = ActorProblem::new(spec(Controller::Sql, 1, Some(critic)), [1.0, 2.0, 0.5]);
        let u = [0.1, 0.2];
        // 1 + 4 + 0.25 + 0.01 + 0.04
        assert!((p.cost(&u) - 5.3).abs() < 1e-12, "{}", p.cost(&u));
        p.set_critic_weights(&[2.0, 0.0, 0.0, 0.0, 3.0]);
        // 2·1 + 3·0.04
        assert!((p.cost(&u) - 2.12).abs() < 1e-12, "{}", p.cost(&u));
    }

    #[test]
    fn warm_start_drops_the_first_action_and_repeats_the_last() {
        let prev = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0];
        let mut warm = [0.0; 6];
        shift_warm_start(&prev, &mut warm);
        assert_eq!(warm, [3.0, 4.0, 5.0, 6.0, 5.0, 6.0]);
        let mut one = [0.0; 2];
        shift_warm_start(&[7.0, 8.0], &mut one);
        assert_eq!(one, [7.0, 8.0]);
    }
}
