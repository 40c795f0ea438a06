//! The targets judged from a sweep: the closed loops' growth from N = 12 to 120 and sqp's tails.

use mpcrl_solvers::BackendKind;

use super::super::markdown::fmt_t;
use super::measure::fit_exponent;
use super::FINE_LOOP_BACKENDS;
use crate::bench::targets::{self, judge, Metric, Section};
use crate::results::bench::{FineLoop, FineSweep, Target};

/// The closed loops' growth from N = 12 to 120 per backend, then sqp's tails at N = 12 and 120
/// (each when its loops were run), each with the measurements behind its value.
pub(super) fn verdicts(f: &FineSweep) -> Vec<(Target, String)> {
    let lp = |k: BackendKind, n: usize| -> Option<&FineLoop> {
        f.closed_loop
            .iter()
            .find(|l| l.backend == k && l.horizon_steps == n)
    };
    let mut out = Vec::new();
    for k in FINE_LOOP_BACKENDS {
        let Some(t) = targets::find(Section::Fine, Metric::WarmGrowth, Some(k)) else {
            continue;
        };
        if let (Some(a), Some(b)) = (lp(k, 12), lp(k, 120)) {
            let p = fit_exponent(&[(12, a.latency.p50), (120, b.latency.p50)]);
            let measured = format!("{} → {}", fmt_t(a.latency.p50), fmt_t(b.latency.p50));
            out.push((judge(t, Some(k), None, Some(p), &[]), measured));
        }
    }
    for t in targets::of(Section::Fine).filter(|t| t.metric == Metric::ClosedLoopTail) {
        let (Some(k), Some(n)) = (t.backend, t.n) else {
            continue;
        };
        if let Some(l) = lp(k, n) {
            let measured = format!("{} / {}", fmt_t(l.latency.p99), fmt_t(l.latency.p50));
            let v = l.latency.p99 / l.latency.p50;
            out.push((judge(t, None, None, Some(v), &[]), measured));
        }
    }
    out
}
