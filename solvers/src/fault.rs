//! A fault-injecting wrapper around any backend, for testing what runs on top of backends.

use std::time::Duration;

use serde::{Deserialize, Serialize};

use crate::backend::{Backend, FailReason, SolveStats, SolveStatus, SolverError};
use crate::nlp::Nlp;

/// Faults to inject, each on every k-th solve (k ≥ 1; 0 disables it). Solves are counted from 1.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Faults {
    /// Report a failure (status `failed`) on every k-th solve.
    pub fail_every: u64,
    /// Return NaN actions and objective on every k-th solve.
    pub nan_every: u64,
    /// Return an action beyond the upper bound on every k-th solve.
    pub out_of_bounds_every: u64,
    /// Sleep `slow_s` seconds after every k-th solve (exceeding a deadline).
    pub slow_every: u64,
    /// The extra time of a slow solve [s].
    pub slow_s: f64,
    /// Claim convergence on every k-th solve while returning the centre of the box, with its
    /// true objective (a false claim wherever the centre is not stationary).
    pub false_converged_every: u64,
}

impl Faults {
    /// Whether any fault is enabled.
    pub fn any(&self) -> bool {
        [
            self.fail_every,
            self.nan_every,
            self.out_of_bounds_every,
            self.slow_every,
            self.false_converged_every,
        ]
        .iter()
        .any(|&k| k > 0)
    }
}

/// Wraps a backend and corrupts some of its results as `faults` says.
pub struct FaultInjector {
    inner: Box<dyn Backend + Send>,
    faults: Faults,
    calls: u64,
}

impl FaultInjector {
    /// Wraps `inner`.
    pub fn new(inner: Box<dyn Backend + Send>, faults: Faults) -> Self {
        FaultInjector {
            inner,
            faults,
            calls: 0,
        }
    }
}

fn hits(every: u64, call: u64) -> bool {
    every > 0 && call.is_multiple_of(every)
}

impl Backend for FaultInjector {
    fn set_time_limit(&mut self, limit: Option<Duration>) {
        self.inner.set_time_limit(limit);
    }

    fn set_initial(&mut self, initial: bool) {
        self.inner.set_initial(initial);
    }

    fn prepare(&mut self, nlp: &dyn Nlp, x0: &[f64], x: &mut [f64]) -> Result<(), SolverError> {
        // not a solve of the schedule: faults count the timed solves only
        self.inner.prepare(nlp, x0, x)
    }

    fn solve(
        &mut self,
        nlp: &dyn Nlp,
        x0: &[f64],
        x: &mut [f64],
    ) -> Result<SolveStats, SolverError> {
        self.calls += 1;
        let k = self.calls;
        let mut st = self.inner.solve(nlp, x0, x)?;
        let f = &self.faults;
        if hits(f.false_converged_every, k) {
            for ((xi, lo), hi) in x.iter_mut().zip(nlp.lower()).zip(nlp.upper()) {
                *xi = if lo.is_finite() && hi.is_finite() {
                    0.5 * (lo + hi)
                } else {
                    0.0
                };
            }
            st.status = SolveStatus::Converged;
            st.objective = nlp.cost(x);
        }
        if hits(f.fail_every, k) {
            st.status = SolveStatus::Failed(FailReason::Library("injected failure".into()));
        }
        if hits(f.nan_every, k) {
            x.iter_mut().for_each(|v| *v = f64::NAN);
            st.objective = f64::NAN;
        }
        if hits(f.out_of_bounds_every, k) && !x.is_empty() {
            x[0] = nlp.upper()[0].abs() * 10.0 + 1.0;
        }
        if hits(f.slow_every, k) && f.slow_s > 0.0 {
            std::thread::sleep(Duration::from_secs_f64(f.slow_s));
        }
        Ok(st)
    }
}
