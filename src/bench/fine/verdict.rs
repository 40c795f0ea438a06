//! The targets judged from a sweep: the closed loops' growth from N = 12 to 120 and sqp's tails.

use mpcrl_solvers::BackendKind;

use super::super::markdown::fmt_t;
use super::measure::fit_exponent;
use super::{FINE_LOOP_BACKENDS, MAX_TAIL, MAX_WARM_EXPONENT};
use crate::results::bench::{FineLoop, FineSweep};

/// One target judged from the sweep: what, what was measured, the value, the requirement, met.
pub(super) struct Verdict {
    /// What is judged.
    pub(super) what: String,
    /// The measurements behind the value.
    pub(super) measured: String,
    /// The value judged.
    pub(super) value: f64,
    /// The requirement on the value.
    pub(super) required: String,
    /// Whether the value meets the requirement.
    pub(super) met: bool,
}

/// The closed loops' growth from N = 12 to 120 per backend, then sqp's tails at N = 12 and 120
/// (each when its loops were run).
pub(super) fn verdicts(f: &FineSweep) -> Vec<Verdict> {
    let lp = |k: BackendKind, n: usize| -> Option<&FineLoop> {
        f.closed_loop
            .iter()
            .find(|l| l.backend == k && l.horizon_steps == n)
    };
    let mut out = Vec::new();
    for k in FINE_LOOP_BACKENDS {
        if let (Some(a), Some(b)) = (lp(k, 12), lp(k, 120)) {
            let p = fit_exponent(&[(12, a.latency.p50), (120, b.latency.p50)]);
            out.push(Verdict {
                what: format!("{k}: growth of the warm p50 from N = 12 to N = 120 (exponent)"),
                measured: format!("{} → {}", fmt_t(a.latency.p50), fmt_t(b.latency.p50)),
                value: p,
                required: format!("≤ {MAX_WARM_EXPONENT}"),
                met: p <= MAX_WARM_EXPONENT,
            });
        }
    }
    for n in [12, 120] {
        if let Some(l) = lp(BackendKind::SQP, n) {
            let t = l.latency.p99 / l.latency.p50;
            out.push(Verdict {
                what: format!("sqp closed-loop tail p99 / p50, N = {n}"),
                measured: format!("{} / {}", fmt_t(l.latency.p99), fmt_t(l.latency.p50)),
                value: t,
                required: format!("≤ {MAX_TAIL}"),
                met: t <= MAX_TAIL,
            });
        }
    }
    out
}
