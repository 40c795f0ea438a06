//! What the peers' comparison finds (in bench.json): each peer's tolerances, the cold cases and
//! warm loops timed against the backends, and the targets. [`crate::bench::peers`] judges them;
//! its Markdown and [`crate::figures`] read them.

use std::collections::BTreeMap;

use mpcrl_solvers::BackendKind;
use serde::{Deserialize, Serialize};

use crate::actor::Controller;
use crate::stats::median;

/// The peer that is one real-time iteration (`sqpmethod` + HPIPM, `max_iter = 1`): set against
/// sqp-rti, never a reference of the converged solves.
pub const RTI_PEER: &str = "sqp-hpipm-rti";

/// The harness's own peer, OpEn's PANOC, timed by the harness (cold at its defaults, as in the
/// fine-step table; warm in the same loops as the CasADi peers).
pub const OPEN_PANOC: &str = "panoc (OpEn)";

/// One peer: what it is, the tolerances tried and the one it is held at.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PeerSummary {
    /// Name (`ipopt-ss`, `fatrop`, …).
    pub name: String,
    /// The CasADi plugin (`ipopt`, `fatrop`, `sqpmethod`, `alpaqa`).
    pub solver: String,
    /// `single-shooting` or `multiple-shooting`.
    pub formulation: String,
    /// The QP solver of an SQP peer.
    pub qpsol: Option<String>,
    /// The solver's options as the script set them (without the tolerance).
    pub options: serde_json::Value,
    /// The option the tolerance grid sets.
    pub tolerance_option: Option<String>,
    /// Why the peer is missing (None: it ran).
    pub missing: Option<String>,
    /// Per tolerance tried: (tolerance, cold answers verified, cold answers).
    pub tried: Vec<(Option<f64>, usize, usize)>,
    /// The loosest tolerance whose cold answers all verify (None: none does, or the peer is
    /// one iteration).
    pub matched: Option<f64>,
    /// Whether [`PeerSummary::matched`] was found (the rows below are at it), else the rows are
    /// at the tightest tolerance tried and its unverified answers count as failures.
    pub all_verified: bool,
}

/// One fine-step case, cold from zero: every peer and backend.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PeerCase {
    /// Case index in the fine-step file.
    pub case: usize,
    /// Controller.
    pub controller: Controller,
    /// N.
    pub horizon_steps: usize,
    /// Median cold solve per peer at its matched tolerance [s] (None: missing).
    pub peer_s: BTreeMap<String, f64>,
    /// The harness's verdict per peer.
    pub peer_verified: BTreeMap<String, bool>,
    /// Relative gap of each peer's objective to the oracle's best.
    pub peer_gap: BTreeMap<String, f64>,
    /// Iterations each peer reported (−1: not reported).
    pub peer_iterations: BTreeMap<String, i64>,
    /// The fastest verified peer (None: no peer verified).
    pub best_peer: Option<String>,
    /// Its time [s].
    pub best_peer_s: Option<f64>,
    /// The backends' median cold solve [s] (from the fine-step sweep).
    pub backend_s: BTreeMap<BackendKind, f64>,
    /// The backends' verdicts.
    pub backend_verified: BTreeMap<BackendKind, bool>,
}

/// One closed loop (N steps of δ = h from a start), every peer and backend.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PeerLoop {
    /// Controller.
    pub controller: Controller,
    /// N.
    pub horizon_steps: usize,
    /// Start index (of the script's warm starts).
    pub start: usize,
    /// Median warm step per peer (the first, cold step left out) [s].
    pub peer_s: BTreeMap<String, f64>,
    /// Share of the peer's sampled steps the harness verified.
    pub peer_verified: BTreeMap<String, f64>,
    /// The fastest peer whose sampled steps all verified, but the real-time iteration.
    pub best_peer: Option<String>,
    /// Its median warm step [s].
    pub best_peer_s: Option<f64>,
    /// Median warm step per backend [s].
    pub backend_s: BTreeMap<BackendKind, f64>,
    /// Share of the backend's steps the harness verified.
    pub backend_verified: BTreeMap<BackendKind, f64>,
}

/// The peers against the backends, at matched accuracy.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PeerComparison {
    /// The script's `about`.
    pub about: String,
    /// The script's versions (CasADi, Python, platform).
    pub versions: BTreeMap<String, String>,
    /// The starts of the closed loops.
    pub warm_starts: Vec<[f64; 3]>,
    /// The peers.
    pub peers: Vec<PeerSummary>,
    /// Cold solves per fine-step case.
    pub cold: Vec<PeerCase>,
    /// Closed loops.
    pub warm: Vec<PeerLoop>,
    /// Fitted p of time ∝ N^p: cold (median over each N's cases) and warm (median over each
    /// N's loops), per peer and backend.
    pub cold_exponents: BTreeMap<String, f64>,
    /// See [`PeerComparison::cold_exponents`].
    pub warm_exponents: BTreeMap<String, f64>,
    /// The targets against the peers: a row per N measured (one row for a figure over every N,
    /// such as a growth exponent; a row without a value for a target nothing measured).
    pub targets: Vec<super::bench::Target>,
}

impl PeerComparison {
    /// The peers that did not run.
    pub fn missing(&self) -> Vec<(&str, &str)> {
        self.peers
            .iter()
            .filter_map(|p| p.missing.as_deref().map(|m| (p.name.as_str(), m)))
            .collect()
    }

    /// The horizons of the cases.
    pub fn ns(&self) -> Vec<usize> {
        let mut v: Vec<usize> = self.cold.iter().map(|c| c.horizon_steps).collect();
        v.extend(self.warm.iter().map(|l| l.horizon_steps));
        v.sort_unstable();
        v.dedup();
        v
    }
}

/// Medians per N of the named series, and their fitted exponents.
pub fn per_n<T>(
    rows: &[T],
    n_of: impl Fn(&T) -> usize,
    t_of: impl Fn(&T) -> Option<f64>,
) -> Vec<(usize, f64)> {
    let mut ns: Vec<usize> = rows.iter().map(&n_of).collect();
    ns.sort_unstable();
    ns.dedup();
    ns.into_iter()
        .map(|n| {
            let t: Vec<f64> = rows
                .iter()
                .filter(|r| n_of(r) == n)
                .filter_map(&t_of)
                .filter(|t| t.is_finite())
                .collect();
            (n, if t.is_empty() { f64::NAN } else { median(&t) })
        })
        .collect()
}

/// The names of every series: peers (by name) and backends.
pub fn series(c: &PeerComparison) -> Vec<String> {
    let mut v: Vec<String> = c
        .peers
        .iter()
        .filter(|p| p.missing.is_none())
        .map(|p| p.name.clone())
        .collect();
    v.push(OPEN_PANOC.into());
    v.extend(
        [BackendKind::SQP, BackendKind::SQP_RTI, BackendKind::LBFGS]
            .iter()
            .map(|k| k.name().to_string()),
    );
    v
}

/// The cold time of series `name` in a case (peers verified or not: the figure of time).
pub fn cold_time(c: &PeerCase, name: &str) -> Option<f64> {
    c.peer_s
        .get(name)
        .copied()
        .or_else(|| BackendKind::named(name).and_then(|k| c.backend_s.get(&k).copied()))
}

/// The warm time of series `name` in a loop.
pub fn warm_time(l: &PeerLoop, name: &str) -> Option<f64> {
    l.peer_s
        .get(name)
        .copied()
        .or_else(|| BackendKind::named(name).and_then(|k| l.backend_s.get(&k).copied()))
}
