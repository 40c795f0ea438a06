//! Every target of the bench as one table ([`TARGETS`]): where it is judged, the backend, what
//! is measured, at which N, the bound and its text. [`judge`] makes a [`Target`] row of a
//! measured value; the bench's sections measure, the table decides.

use mpcrl_solvers::BackendKind;

use super::markdown::fmt_t;
use crate::actor::Controller;
use crate::results::bench::{Bound, Target, Unit};

/// Where a target is judged (and written).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Section {
    /// The kernels and the warm steps over the replayed states (bench.json's `targets`).
    Latency,
    /// The long horizon, N = 12, against IPOPT's cold solves and PANOC (bench.md).
    LongHorizon,
    /// The fine-step closed loops' growth and tails (bench.md).
    Fine,
    /// The backends against the best verified peer (bench.json's `fine.peers.targets`).
    Peers,
}

/// What a target measures.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Metric {
    /// The cost and gradient of one controller's actor problem [s].
    CostGradient(Controller),
    /// The exact Hessian of the MPC actor problem [s].
    Hessian,
    /// One SQP iteration [s].
    SqpIteration,
    /// One TD critic update [s].
    CriticUpdate,
    /// The median warm-started step over the replayed states [s].
    WarmStep,
    /// IPOPT's cold solve ÷ the backend's (median of per-case ratios).
    ColdVsIpopt,
    /// IPOPT's median cold solve ÷ the backend's warm step.
    WarmVsIpopt,
    /// The backend's warm step ÷ its own cold solve.
    WarmVsOwnCold,
    /// The backend's closed-loop cost ÷ sqp's.
    ClosedLoopCostVsSqp,
    /// The peer's time ÷ the backend's (cold or warm, the peer at its defaults or matched
    /// tolerance).
    VsPeer,
    /// The peer's time ÷ the backend's, both at their matched tolerances.
    MatchedVsPeer,
    /// The growth exponent of the closed loops' warm p50 from N = 12 to 120.
    WarmGrowth,
    /// The closed loop's p99 ÷ p50 step (MPC, the fine-step closed loop).
    ClosedLoopTail,
    /// The best verified peer's cold solve ÷ the backend's (median of per-case ratios).
    ColdVsBestPeer,
    /// The best verified peer's warm step ÷ the backend's (median of per-loop ratios).
    WarmVsBestPeer,
    /// One warm `sqpmethod` + HPIPM iteration ÷ the backend's warm step.
    WarmVsRtiPeer,
    /// The exponent p of the backend's warm step ∝ N^p over every N of the peers' loops.
    WarmGrowthExponent,
}

/// One target: where it is judged, the backend (None: every backend the section measures),
/// what is measured, at which N (None: no horizon, or every N measured), the bound (None:
/// reported for comparison), what the value is and the target's text. The text's `{k}` is the
/// backend, `{n}` the N; other `{name}`s are filled by the section that measures it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TargetSpec {
    /// Where it is judged.
    pub section: Section,
    /// The backend measured.
    pub backend: Option<BackendKind>,
    /// What is measured.
    pub metric: Metric,
    /// The one N it is judged at (None: no horizon, or every N measured).
    pub n: Option<usize>,
    /// The bound.
    pub bound: Option<Bound>,
    /// What the value is.
    pub unit: Unit,
    /// Its text.
    pub what: &'static str,
}

/// The largest p99 / p50 of sqp's fine-step closed loop (also the bound of a slow step).
pub const MAX_TAIL: f64 = 4.0;

const fn spec(
    section: Section,
    backend: Option<BackendKind>,
    metric: Metric,
    n: Option<usize>,
    bound: Option<Bound>,
    unit: Unit,
    what: &'static str,
) -> TargetSpec {
    TargetSpec {
        section,
        backend,
        metric,
        n,
        bound,
        unit,
        what,
    }
}

use Bound::{AtLeast, AtMost};
use Section::{Fine, LongHorizon, Peers};
use Unit::{Factor, Number, Seconds};

/// Every target of the bench, by section; the long-horizon, fine and peers sections write their
/// rows in this order, the latency section in its order of measurement (kernels, the backends in
/// registry order, the critic).
#[rustfmt::skip]
pub const TARGETS: [TargetSpec; 27] = [
    spec(Section::Latency, None, Metric::CostGradient(Controller::Mpc), Some(12), Some(AtMost(1e-6)), Seconds, "cost+gradient, mpc, N = 12"),
    spec(Section::Latency, None, Metric::CostGradient(Controller::Rql), Some(12), Some(AtMost(1e-6)), Seconds, "cost+gradient, rql, N = 12"),
    spec(Section::Latency, None, Metric::CostGradient(Controller::Sql), Some(12), Some(AtMost(1e-6)), Seconds, "cost+gradient, sql, N = 12"),
    spec(Section::Latency, None, Metric::Hessian, Some(12), None, Seconds, "exact Hessian (dual numbers over the adjoint), MPC, N = 12"),
    spec(Section::Latency, None, Metric::SqpIteration, Some(12), None, Seconds, "one SQP iteration (Hessian, regularisation, Clarabel QP, line search), N = 12"),
    spec(Section::Latency, Some(BackendKind::SQP), Metric::WarmStep, Some(12), Some(AtMost(500e-6)), Seconds, "{k} per step, MPC N = 12, warm-started, {states} replayed states"),
    spec(Section::Latency, Some(BackendKind::LBFGS), Metric::WarmStep, Some(12), Some(AtMost(150e-6)), Seconds, "{k} per step, MPC N = 12, warm-started, {states} replayed states"),
    spec(Section::Latency, None, Metric::WarmStep, Some(12), None, Seconds, "{k} per step, MPC N = 12, warm-started, {states} replayed states"),
    spec(Section::Latency, None, Metric::CriticUpdate, None, Some(AtMost(20e-6)), Seconds, "critic update, M = 10, 15 features"),
    spec(LongHorizon, Some(BackendKind::SQP), Metric::ColdVsIpopt, Some(12), Some(AtLeast(8.0)), Number, "{k} cold vs IPOPT cold (median of per-case ratios)"),
    spec(LongHorizon, Some(BackendKind::LBFGS), Metric::ColdVsIpopt, Some(12), Some(AtLeast(5.0)), Number, "{k} cold vs IPOPT cold (median of per-case ratios)"),
    spec(LongHorizon, Some(BackendKind::SQP), Metric::WarmVsIpopt, Some(12), Some(AtLeast(20.0)), Number, "{k} warm step vs IPOPT cold"),
    spec(LongHorizon, Some(BackendKind::SQP_RTI), Metric::WarmVsIpopt, Some(12), Some(AtLeast(60.0)), Number, "{k} warm step vs IPOPT cold"),
    spec(LongHorizon, Some(BackendKind::LBFGS), Metric::WarmVsIpopt, Some(12), Some(AtLeast(10.0)), Number, "{k} warm step vs IPOPT cold"),
    spec(LongHorizon, Some(BackendKind::LBFGS), Metric::WarmVsOwnCold, Some(12), Some(AtMost(1.0)), Number, "{k} warm step / its own cold solve"),
    spec(LongHorizon, Some(BackendKind::SQP_RTI), Metric::ClosedLoopCostVsSqp, Some(12), Some(AtMost(1.02)), Number, "{k} closed-loop cost / sqp's ({episodes} MPC episodes of 20 s)"),
    spec(LongHorizon, None, Metric::VsPeer, Some(12), Some(AtLeast(1.0)), Number, "{k} {how} vs {peer} {how}, {at}"),
    spec(LongHorizon, None, Metric::MatchedVsPeer, Some(12), Some(AtLeast(1.0)), Number, "{k} {how} at its matched tolerance {tol} vs {peer} {how} at its matched tolerance {peer_tol}"),
    spec(Fine, None, Metric::WarmGrowth, None, Some(AtMost(1.2)), Number, "{k}: growth of the warm p50 from N = 12 to N = 120 (exponent)"),
    spec(Fine, Some(BackendKind::SQP), Metric::ClosedLoopTail, Some(12), Some(AtMost(MAX_TAIL)), Number, "{k} closed-loop tail p99 / p50, N = {n}"),
    spec(Fine, Some(BackendKind::SQP), Metric::ClosedLoopTail, Some(120), Some(AtMost(MAX_TAIL)), Number, "{k} closed-loop tail p99 / p50, N = {n}"),
    spec(Peers, Some(BackendKind::SQP), Metric::ColdVsBestPeer, None, Some(AtLeast(3.0)), Factor, "{k} cold / best verified peer's cold (median of per-case ratios)"),
    spec(Peers, Some(BackendKind::SQP), Metric::WarmVsBestPeer, None, Some(AtLeast(10.0)), Factor, "{k} warm step / best verified peer's warm step (median of per-loop ratios)"),
    spec(Peers, Some(BackendKind::SQP_RTI), Metric::WarmVsRtiPeer, None, Some(AtLeast(10.0)), Factor, "{k} step / one warm sqpmethod + HPIPM iteration (median of per-loop ratios)"),
    spec(Peers, Some(BackendKind::LBFGS), Metric::WarmVsBestPeer, Some(120), Some(AtLeast(1.0)), Factor, "{k} warm step / best verified peer's warm step, N = {n}"),
    spec(Peers, Some(BackendKind::LBFGS), Metric::WarmGrowthExponent, None, Some(AtMost(1.2)), Number, "{k} warm step growth exponent over N = {ns}"),
    spec(Peers, Some(BackendKind::SQP), Metric::ClosedLoopTail, Some(120), Some(AtMost(MAX_TAIL)), Number, "{k} closed-loop p99 / p50 (MPC, 20 s episodes, the fine-step closed loop)"),
];

/// The targets of `section`, in the table's order.
pub fn of(section: Section) -> impl Iterator<Item = &'static TargetSpec> {
    TARGETS.iter().filter(move |t| t.section == section)
}

/// The target of `section` and `metric` for backend `k`: the one naming `k`, else the one
/// naming no backend (None when neither is in the table: that backend has no such target).
pub fn find(
    section: Section,
    metric: Metric,
    k: Option<BackendKind>,
) -> Option<&'static TargetSpec> {
    let named = of(section).find(|t| t.metric == metric && t.backend.is_some() && t.backend == k);
    named.or_else(|| of(section).find(|t| t.metric == metric && t.backend.is_none()))
}

/// The bound in words: a time by [`fmt_t`], a speed-up with ×, "at every N" when the target
/// is judged at every N of a sweep.
pub fn required(t: &TargetSpec) -> String {
    match (t.bound, t.unit) {
        (None, _) => "–".into(),
        (Some(AtMost(x)), Seconds) => format!("≤ {}", fmt_t(x)),
        (Some(AtLeast(x)), Seconds) => format!("≥ {}", fmt_t(x)),
        (Some(AtLeast(x)), Factor) if t.n.is_none() => format!("≥ {x}× at every N"),
        (Some(AtLeast(x)), Factor) => format!("≥ {x}×"),
        (Some(AtMost(x)), Factor) => format!("≤ {x}×"),
        (Some(AtLeast(x)), Number) => format!("≥ {x}"),
        (Some(AtMost(x)), Number) => format!("≤ {x}"),
    }
}

/// The target's text with `{k}` the backend, `{n}` the N and each `(name, value)` of `vars`
/// filled in.
fn text(t: &TargetSpec, k: Option<BackendKind>, n: Option<usize>, vars: &[(&str, &str)]) -> String {
    let mut s = t.what.to_string();
    if let Some(k) = k.or(t.backend) {
        s = s.replace("{k}", k.name());
    }
    if let Some(n) = n {
        s = s.replace("{n}", &n.to_string());
    }
    for (name, value) in vars {
        s = s.replace(&format!("{{{name}}}"), value);
    }
    s
}

/// The row of target `t` for backend `k` (None: the table's) at horizon `n` (None: the
/// table's), its text filled with `vars`, judged on `value` (None or not finite: not
/// measurable, not judged).
pub fn judge(
    t: &TargetSpec,
    k: Option<BackendKind>,
    n: Option<usize>,
    value: Option<f64>,
    vars: &[(&str, &str)],
) -> Target {
    let backend = k.or(t.backend);
    let n = n.or(t.n);
    let mut row = Target {
        what: text(t, backend, n, vars),
        backend,
        n,
        unit: t.unit,
        bound: t.bound,
        required: required(t),
        value: None,
        met: None,
        within_1e6: None,
        solves: None,
    };
    row.set_value(value);
    row
}

/// Rows of one target judged at several N, taken together (consecutive rows of one text): the
/// text, the rows, and whether every N meets it (None: no row was judged; a row not measurable
/// beside judged ones fails it).
pub fn grouped(rows: &[Target]) -> Vec<(&str, Vec<&Target>, Option<bool>)> {
    let mut out: Vec<(&str, Vec<&Target>, Option<bool>)> = Vec::new();
    for r in rows {
        match out.last_mut() {
            Some((w, g, _)) if *w == r.what => g.push(r),
            _ => out.push((&r.what, vec![r], None)),
        }
    }
    for (_, g, met) in &mut out {
        *met = g
            .iter()
            .any(|r| r.met.is_some())
            .then(|| g.iter().all(|r| r.met == Some(true)));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// No two rows of the table share section, metric, backend and N; a lookup finds the row
    /// naming the backend before the one naming none; the rules read as the bench writes them.
    #[test]
    fn the_table_is_whole() {
        for (i, a) in TARGETS.iter().enumerate() {
            for b in &TARGETS[i + 1..] {
                assert!(
                    (a.section, a.metric, a.backend, a.n) != (b.section, b.metric, b.backend, b.n),
                    "{} twice",
                    a.what
                );
            }
        }
        assert_eq!(
            find(Section::Latency, Metric::WarmStep, Some(BackendKind::SQP)).and_then(|t| t.bound),
            Some(AtMost(500e-6))
        );
        assert_eq!(
            find(
                Section::Latency,
                Metric::WarmStep,
                Some(BackendKind::NELDER_MEAD)
            )
            .map(|t| t.bound),
            Some(None)
        );
        assert!(find(LongHorizon, Metric::ColdVsIpopt, Some(BackendKind::SQP_RTI)).is_none());
        // every latency row the bench measures has its row of the table
        let kernels = Controller::ALL.map(Metric::CostGradient);
        for m in kernels
            .iter()
            .chain(&[Metric::Hessian, Metric::SqpIteration])
        {
            assert!(find(Section::Latency, *m, None).is_some(), "{m:?}");
        }
        assert!(find(Section::Latency, Metric::CriticUpdate, None).is_some());
        for k in BackendKind::all() {
            assert!(
                find(Section::Latency, Metric::WarmStep, Some(k)).is_some(),
                "{k}"
            );
        }
        let t = find(Peers, Metric::ColdVsBestPeer, Some(BackendKind::SQP)).unwrap();
        assert_eq!(required(t), "≥ 3× at every N");
        let row = judge(t, None, Some(12), Some(2.9), &[]);
        assert_eq!(
            (row.met, row.what.starts_with("sqp cold")),
            (Some(false), true)
        );
        assert_eq!(judge(t, None, Some(12), Some(f64::NAN), &[]).met, None);
    }

    /// A target judged at several N fails when one N fails or is not measurable beside judged
    /// ones, and is not judged when no N is.
    #[test]
    fn a_target_over_every_n_needs_every_n() {
        let t = find(Peers, Metric::WarmVsBestPeer, Some(BackendKind::SQP)).unwrap();
        let rows = |v: &[Option<f64>]| -> Vec<Target> {
            v.iter()
                .enumerate()
                .map(|(i, x)| judge(t, None, Some(12 * (i + 1)), *x, &[]))
                .collect()
        };
        assert_eq!(grouped(&rows(&[Some(11.0), Some(12.0)]))[0].2, Some(true));
        assert_eq!(grouped(&rows(&[Some(11.0), Some(9.0)]))[0].2, Some(false));
        assert_eq!(grouped(&rows(&[Some(11.0), None]))[0].2, Some(false));
        assert_eq!(grouped(&rows(&[None, None]))[0].2, None);
    }
}
