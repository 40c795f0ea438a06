//! The one runner: a [`Stepper`] owns a backend, the actor problem, the warm-start shift and a
//! workspace prepared before any timing starts. Episodes, replays, probes, `bench` and `solve`
//! all solve through it, and after every solve the harness judges the result itself
//! ([`mpcrl_solvers::verify`], one tolerance for every backend).

use std::time::{Duration, Instant};

use mpcrl_solvers::{
    make_backend, verify, Backend, BackendKind, BackendSettings, FaultInjector, Faults, Nlp,
    SolveStats, SolverError, Traced,
};

use crate::actor::{shift_warm_start, ActorProblem, ActorSpec, Controller};
use crate::cost::{Critic, Features, CHI};
use crate::error::HarnessError;
use crate::model::{Pose, Profile};

mod outcome;

pub use mpcrl_solvers::relative_gap as gap;
pub use mpcrl_solvers::DEFAULT_STATIONARITY_TOL;
pub use outcome::{Judged, Outcome, SolveCounts, SolveRecord, Status};

/// The one constructor of an actor specification from the settings. RQL and SQL without a
/// critic get Q̂ = ρ written in quadratic features; MPC never carries one.
pub fn actor_spec(
    controller: Controller,
    horizon_steps: usize,
    pred_step: f64,
    weights: [f64; CHI],
    gamma: f64,
    profile: Profile,
    critic: Option<Critic>,
) -> ActorSpec {
    let critic = controller.uses_critic().then(|| {
        critic.unwrap_or_else(|| Critic {
            features: Features::Quadratic,
            theta: Features::Quadratic.weights_of_running_cost(&weights),
        })
    });
    ActorSpec {
        controller,
        horizon_steps,
        pred_step,
        weights,
        gamma,
        limits: profile.limits(),
        critic,
    }
}

/// How a stepper is built.
#[derive(Clone, Debug, PartialEq)]
pub struct StepperOptions {
    /// Backend settings.
    pub settings: BackendSettings,
    /// Faults injected into the backend's results (testing the harness).
    pub faults: Option<Faults>,
    /// Wall-time limit of each solve.
    pub deadline: Option<Duration>,
    /// The harness's relative stationarity tolerance.
    pub tol: f64,
    /// A solve stopped by the deadline sends the fallback (the shifted previous plan's next
    /// action) instead of its best iterate: a live robot's choice (`mpcrl drive`).
    pub deadline_fallback: bool,
}

impl StepperOptions {
    /// Default settings of `kind`, no faults, no deadline, the default tolerance.
    pub fn defaults(kind: BackendKind) -> Self {
        StepperOptions {
            settings: BackendSettings::default_for(kind),
            faults: None,
            deadline: None,
            tol: DEFAULT_STATIONARITY_TOL,
            deadline_fallback: false,
        }
    }
}

/// One solved control step: the judged solve and the action to apply.
#[derive(Clone, Debug, PartialEq)]
pub struct Step {
    /// The judged solve.
    pub judged: Judged,
    /// The first action to apply: the solver's when usable, otherwise the fallback.
    pub action: [f64; 2],
    /// Whether the fallback (the shifted previous first action, saturated) was used.
    pub fallback: bool,
}

/// A backend, an actor problem and the buffers of the warm-start shift, verification and
/// tracing, all allocated at construction.
pub struct Stepper {
    backend: Box<dyn Backend + Send>,
    kind: BackendKind,
    /// How the backend honours the bounds, written from its settings by the registry.
    bounds: String,
    problem: ActorProblem,
    tol: f64,
    deadline_fallback: bool,
    prepared: bool,
    /// Whether `prev` holds a previous step's solution (false until the first step and after a
    /// reset: that step starts the sequence, `Backend::set_initial`).
    has_prev: bool,
    prev: Vec<f64>,
    warm: Vec<f64>,
    sol: Vec<f64>,
    grad: Vec<f64>,
    /// Scratch of the verification (its reference points).
    point: Vec<f64>,
    zero: Vec<f64>,
}

impl Stepper {
    /// Builds a stepper for `spec`.
    pub fn new(spec: ActorSpec, opts: &StepperOptions) -> Result<Self, HarnessError> {
        Self::with_problem(ActorProblem::new(spec, [0.0; 3]), opts)
    }

    /// Builds a stepper around an existing problem. The backend's workspace (QP solver, L-BFGS
    /// memory, caches) is prepared by one untimed solve of the first problem the stepper is
    /// given, from the same start, before that problem's timed solve: the workspace is built
    /// from the same data as it would be inside a first solve, so results do not change.
    pub fn with_problem(
        problem: ActorProblem,
        opts: &StepperOptions,
    ) -> Result<Self, HarnessError> {
        let kind = opts.settings.kind();
        let mut backend = make_backend(&opts.settings).map_err(|source| HarnessError::Solver {
            backend: kind,
            cause: source,
        })?;
        let m = problem.dim();
        if let Some(f) = opts.faults.clone().filter(Faults::any) {
            backend = Box::new(FaultInjector::new(backend, f));
        }
        backend.set_time_limit(opts.deadline);
        Ok(Stepper {
            backend,
            kind,
            bounds: opts.settings.bounds_handling(),
            problem,
            tol: opts.tol,
            deadline_fallback: opts.deadline_fallback,
            prepared: false,
            has_prev: false,
            prev: vec![0.0; m],
            warm: vec![0.0; m],
            sol: vec![0.0; m],
            grad: vec![0.0; m],
            point: vec![0.0; m],
            zero: vec![0.0; m],
        })
    }

    /// The backend.
    pub fn kind(&self) -> BackendKind {
        self.kind
    }

    /// How the backend honours the bounds, from its settings (the registry's one text).
    pub fn bounds_handling(&self) -> &str {
        &self.bounds
    }

    /// The actor problem (to move it to a state or give it new critic weights).
    pub fn problem_mut(&mut self) -> &mut ActorProblem {
        &mut self.problem
    }

    /// The actor problem.
    pub fn problem(&self) -> &ActorProblem {
        &self.problem
    }

    /// The full action sequence of the last solve.
    pub fn solution(&self) -> &[f64] {
        &self.sol
    }

    /// Forgets the previous solution: the next step starts from zero actions.
    pub fn reset_warm_start(&mut self) {
        self.prev.iter_mut().for_each(|v| *v = 0.0);
        self.has_prev = false;
    }

    fn judged(&mut self, out: Result<SolveStats, SolverError>, time_s: f64) -> Judged {
        let (outcome, check) = match out {
            Ok(st) => {
                let c = verify(
                    &self.problem,
                    &self.sol,
                    st.objective,
                    self.tol,
                    &mut self.grad,
                    &mut self.point,
                );
                (Outcome::Solved(st), Some(c))
            }
            Err(e) => (Outcome::NotRun(e), None),
        };
        Judged {
            backend: self.kind,
            outcome,
            check,
            time_s,
        }
    }

    /// One control step at `state` (goal frame): warm-started from the previous solution shifted
    /// one stage, timed, judged (the first step after construction or a reset is marked as the
    /// start of a sequence for the backend: sqp-rti's initialisation). When the result is not usable, the fallback is the shifted
    /// previous first action, saturated, and the shifted sequence becomes the previous solution.
    pub fn step(&mut self, state: Pose) -> Step {
        self.problem.set_state(state);
        shift_warm_start(&self.prev, &mut self.warm);
        prepare_once(
            &mut self.prepared,
            &mut *self.backend,
            &self.problem,
            &self.warm,
            &mut self.sol,
        );
        self.backend.set_initial(!self.has_prev);
        let t0 = Instant::now();
        let out = self.backend.solve(&self.problem, &self.warm, &mut self.sol);
        let time_s = t0.elapsed().as_secs_f64();
        self.backend.set_initial(false);
        self.has_prev = true;
        let judged = self.judged(out, time_s);
        let limits = self.problem.spec().limits;
        let proposed = [self.sol[0], self.sol[1]];
        let in_time = !(self.deadline_fallback && judged.status() == Status::Deadline);
        if judged.usable() && in_time && limits.admits(proposed) {
            self.prev.copy_from_slice(&self.sol);
            Step {
                judged,
                action: proposed,
                fallback: false,
            }
        } else {
            self.prev.copy_from_slice(&self.warm);
            Step {
                judged,
                action: limits.saturate([self.warm[0], self.warm[1]]),
                fallback: true,
            }
        }
    }

    /// A solve at `state` from `x0` (a cold start when zero), timed and judged; the warm start
    /// is left alone.
    pub fn solve_from(&mut self, state: Pose, x0: &[f64]) -> Judged {
        self.problem.set_state(state);
        prepare_once(
            &mut self.prepared,
            &mut *self.backend,
            &self.problem,
            x0,
            &mut self.sol,
        );
        let t0 = Instant::now();
        let out = self.backend.solve(&self.problem, x0, &mut self.sol);
        let time_s = t0.elapsed().as_secs_f64();
        self.judged(out, time_s)
    }

    /// A cold solve at `state` from zero actions with the objective traced at every evaluation:
    /// returns the judged solve and the trace of (seconds, best feasible objective so far).
    /// The trace costs a clock read per evaluation; use [`Stepper::solve_from`] for latency.
    pub fn traced_cold(&mut self, state: Pose) -> (Judged, Vec<(f64, f64)>) {
        self.problem.set_state(state);
        prepare_once(
            &mut self.prepared,
            &mut *self.backend,
            &self.problem,
            &self.zero,
            &mut self.sol,
        );
        let mut traced = Traced::new(&self.problem, 4096);
        traced.start();
        let t0 = Instant::now();
        let out = self.backend.solve(&traced, &self.zero, &mut self.sol);
        let time_s = t0.elapsed().as_secs_f64();
        let trace = traced.into_points();
        (self.judged(out, time_s), trace)
    }
}

/// The untimed first solve that builds the backend's workspace (see [`Stepper::with_problem`]).
fn prepare_once(
    prepared: &mut bool,
    backend: &mut (dyn Backend + Send),
    problem: &ActorProblem,
    x0: &[f64],
    sol: &mut [f64],
) {
    if !*prepared {
        *prepared = true;
        let _ = backend.prepare(problem, x0, sol);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(horizon_steps: usize) -> ActorSpec {
        ActorSpec {
            controller: Controller::Mpc,
            horizon_steps,
            pred_step: 0.1,
            weights: [1.0, 10.0, 1.0, 0.0, 0.0],
            gamma: 1.0,
            limits: Profile::Paper.limits(),
            critic: None,
        }
    }

    /// The stepper reports the registry's description of its backend's bounds, one per backend
    /// (the projecting, penalising and native backends say different things).
    #[test]
    fn bounds_handling_is_the_registrys() {
        let mut seen = std::collections::BTreeSet::new();
        for kind in BackendKind::all() {
            let opts = StepperOptions::defaults(kind);
            let st = Stepper::new(spec(4), &opts).unwrap();
            assert_eq!(
                st.bounds_handling(),
                opts.settings.bounds_handling(),
                "{kind}"
            );
            assert!(!st.bounds_handling().is_empty(), "{kind}");
            seen.insert(st.bounds_handling().to_string());
        }
        assert!(seen.len() >= 3, "{seen:?}");
    }

    /// A failed solve falls back to the saturated first action of the warm start: the previous
    /// solution shifted one stage (its second action), or zero after a reset.
    #[test]
    fn a_reset_warm_start_falls_back_to_zero() {
        let faults = Faults {
            fail_every: 2,
            ..Faults::default()
        };
        let opts = StepperOptions {
            faults: Some(faults),
            ..StepperOptions::defaults(BackendKind::SQP)
        };
        let state = [-2.0, -2.0, 0.3];
        for reset in [false, true] {
            let mut st = Stepper::new(spec(4), &opts).unwrap();
            let first = st.step(state);
            assert!(!first.fallback && first.judged.usable(), "{first:?}");
            let second_action = [st.solution()[2], st.solution()[3]];
            assert!(
                second_action.iter().any(|v| v.abs() > 1e-3),
                "{second_action:?}"
            );
            if reset {
                st.reset_warm_start();
            }
            let failed = st.step(state);
            assert!(failed.fallback, "{failed:?}");
            let want = if reset {
                [0.0, 0.0]
            } else {
                spec(4).limits.saturate(second_action)
            };
            assert_eq!(failed.action, want, "reset {reset}");
        }
    }
}
