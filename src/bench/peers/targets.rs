//! The targets of the comparison against the peers: each row of the bench's table of
//! [`Section::Peers`] measured on a comparison, per N.

use std::collections::BTreeMap;

use mpcrl_solvers::BackendKind;

use crate::bench::targets::{self, judge, Metric, Section, TargetSpec};
use crate::results::bench::Target;
use crate::results::peers::{per_n, PeerComparison, PeerLoop, RTI_PEER};

/// The targets of [`Section::Peers`] judged on the comparison, a row per N measured (a target
/// nothing measured: one row without a value, not judged); `tail_n120` is sqp's closed-loop p99 /
/// p50 at N = 120 (None without the closed loops).
pub(super) fn targets(c: &PeerComparison, tail_n120: Option<f64>) -> Vec<Target> {
    let ns = c.ns();
    let list = format!("{ns:?}");
    let mut out = Vec::new();
    for t in targets::of(Section::Peers) {
        let Some(k) = t.backend else { continue };
        let values = measure(c, t, k, tail_n120);
        if values.is_empty() {
            out.push(judge(t, None, None, None, &[("ns", &list)]));
        }
        for (n, v) in values {
            out.push(judge(t, None, n, Some(v), &[("ns", &list)]));
        }
    }
    out
}

/// The values of a target's metric for backend `k`: per N, or one over every N (the growth
/// exponent, None as its N).
fn measure(
    c: &PeerComparison,
    t: &TargetSpec,
    k: BackendKind,
    tail_n120: Option<f64>,
) -> Vec<(Option<usize>, f64)> {
    let per_n = match t.metric {
        Metric::ColdVsBestPeer => ratio_cold(c, k),
        Metric::WarmVsBestPeer => ratio_warm(c, k, &|r| r.best_peer_s),
        Metric::WarmVsRtiPeer => ratio_warm(c, k, &|r| r.peer_s.get(RTI_PEER).copied()),
        Metric::WarmGrowthExponent => {
            let p = c.warm_exponents.get(k.name()).copied();
            return vec![(None, p.unwrap_or(f64::NAN))];
        }
        Metric::ClosedLoopTail => tail_n120.map(|v| (120, v)).into_iter().collect(),
        _ => BTreeMap::new(),
    };
    per_n
        .into_iter()
        .filter(|(n, _)| t.n.is_none_or(|m| m == *n))
        .map(|(n, v)| (Some(n), v))
        .collect()
}

/// Per N: the median over the cases of the best verified peer's cold solve ÷ backend `k`'s.
fn ratio_cold(c: &PeerComparison, k: BackendKind) -> BTreeMap<usize, f64> {
    per_n(
        &c.cold,
        |r| r.horizon_steps,
        |r| {
            let t = *r.backend_s.get(&k)?;
            Some(r.best_peer_s? / t)
        },
    )
    .into_iter()
    .collect()
}

/// Per N: the median over the loops of the `reference` warm step ÷ backend `k`'s.
fn ratio_warm(
    c: &PeerComparison,
    k: BackendKind,
    reference: &dyn Fn(&PeerLoop) -> Option<f64>,
) -> BTreeMap<usize, f64> {
    per_n(
        &c.warm,
        |r| r.horizon_steps,
        |r| {
            let t = *r.backend_s.get(&k)?;
            Some(reference(r)? / t)
        },
    )
    .into_iter()
    .collect()
}

#[cfg(test)]
mod tests {
    use std::path::Path;

    use super::*;

    /// The table's targets judged on the reference bench's stored comparison are the targets it
    /// stored (texts, bounds, values and verdicts), and a value moved past a bound flips it.
    #[test]
    fn the_target_table_reproduces_the_reference_bench() {
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/reports/reference/bench/bench.json"
        );
        let b: crate::results::bench::Bench = crate::input::read_json(Path::new(path)).unwrap();
        let stored = b
            .fine
            .and_then(|f| f.peers)
            .expect("the reference bench has peers");
        let tail_row = |r: &[Target]| {
            r.iter()
                .position(|t| t.what.starts_with("sqp closed-loop p99"))
                .unwrap()
        };
        let tail = stored.targets[tail_row(&stored.targets)].value;
        let mut c = stored.clone();
        c.targets.clear();
        let again = targets(&c, tail);
        assert_eq!(again, stored.targets);
        let tail_bound = targets::find(
            Section::Peers,
            Metric::ClosedLoopTail,
            Some(BackendKind::SQP),
        )
        .and_then(|t| t.bound)
        .unwrap();
        let far = targets(&c, tail.map(|v| v * 1e3));
        assert_eq!(
            far[tail_row(&far)].met,
            Some(tail_bound.meets(tail.unwrap() * 1e3))
        );
        assert_eq!(far[tail_row(&far)].met, Some(false));
        let none = targets(&c, None);
        let row = &none[tail_row(&none)];
        assert_eq!((row.n, row.value, row.met), (Some(120), None, None));
    }
}
