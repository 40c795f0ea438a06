//! `mpcrl bench`: the latency targets, measured in one run.
//!
//! - cost+gradient of the actor per controller at N = 12 (median of batches);
//! - per-step latency of every backend warm-started in closed loop: the states of the embedded
//!   dataset replayed (identical states for every backend), MPC at N = 12, with the share of
//!   steps whose objective is within 1e-6 relative of the best backend's;
//! - one TD critic update (M = 10, 15 features);
//! - cold solves from zero of the oracle cases (../shared/oracle/cases.json), per case and backend;
//! - growth with the horizon: N = 2 … 48, the replay's median latency and cost+gradient time,
//!   with the exponent of a least-squares fit latency ∝ N^p;
//! - the long horizon (N = 12): every backend naming a stopping tolerance at its defaults and at
//!   a tolerance matched to the harness's verification (the loosest of a grid at which every
//!   cold oracle solve is verified; the gap to the oracle there is a column), cold and warm, and
//!   closed-loop MPC episodes per SQP variant (sqp-rti's cost against sqp's).
//!
//! Rows are keyed by backend (and variant: defaults or matched tolerance); the backends are
//! those of [`BenchOptions`], by default every registered one. PANOC is the external peer
//! ([`PEER`]) the others are set against.

pub mod fine;
mod long_horizon;
mod markdown;
mod measure;
mod oracle;
pub mod peers;
mod run;

use std::collections::BTreeMap;
use std::path::Path;

use mpcrl_solvers::BackendKind;
use serde::{Deserialize, Serialize};

pub use markdown::markdown;
pub use measure::{filled_critic, spec, SLOW_STEP_S, TOLERANCES};
pub use run::{run, BenchOptions};

use crate::accuracy::EqualAccuracy;
use crate::actor::Controller;
use crate::environment::{Environment, Provenance};
use crate::input::InputError;
use crate::runner::SolveCounts;

/// A measured figure against its target.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Target {
    /// What.
    pub what: String,
    /// Target [s] (None: no target, reported for comparison).
    pub target_s: Option<f64>,
    /// Measured median [s].
    pub measured_s: f64,
    /// Whether the target is met.
    pub met: Option<bool>,
    /// Share of solves within 1e-6 relative of the best objective (solver rows).
    pub within_1e6: Option<f64>,
    /// The backend of a solver row.
    #[serde(default)]
    pub backend: Option<BackendKind>,
    /// Claimed statuses and the harness's verdicts over the solves of a solver row.
    #[serde(default)]
    pub solves: Option<SolveCounts>,
}

/// Cold solves of one oracle case.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CaseTiming {
    /// Case index in cases.json.
    pub case: usize,
    /// Controller.
    pub controller: Controller,
    /// N.
    pub horizon_steps: usize,
    /// IPOPT's wall median from cases.json (for orientation; the peer script measures it anew).
    pub ipopt_file_median_s: f64,
    /// Median cold solve time per backend [s].
    pub median_s: BTreeMap<BackendKind, f64>,
    /// Relative objective error to the oracle per backend.
    pub rel_error: BTreeMap<BackendKind, f64>,
    /// Whether the harness verified the backend's solve.
    pub verified: BTreeMap<BackendKind, bool>,
}

/// One horizon of the scaling sweep.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ScalingPoint {
    /// N.
    pub n: usize,
    /// cost+gradient median [s].
    pub cost_gradient_s: f64,
    /// Median warm-started per-step latency per backend [s].
    pub latency_s: BTreeMap<BackendKind, f64>,
}

/// The benchmark result.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Bench {
    /// Environment.
    pub environment: Environment,
    /// The inputs' digests: the embedded dataset replayed, the oracle file (`problems`).
    pub provenance: Provenance,
    /// The harness's relative stationarity tolerance.
    pub stationarity_tol: f64,
    /// The targets.
    pub targets: Vec<Target>,
    /// Cold solves of the oracle cases (empty without ../shared).
    pub cases: Vec<CaseTiming>,
    /// Claimed statuses and verdicts of the cold oracle solves per backend.
    pub case_solves: BTreeMap<BackendKind, SolveCounts>,
    /// Comparisons at equal accuracy: oracle cases per N (best known = the oracle's), replayed
    /// states at N = 12.
    pub accuracy: Vec<EqualAccuracy>,
    /// Scaling sweep.
    pub scaling: Vec<ScalingPoint>,
    /// Fitted exponent p of latency ∝ N^p per backend, and for cost+gradient.
    pub exponents: BTreeMap<String, f64>,
    /// The long horizon: PANOC at a matched tolerance, closed-loop costs.
    pub long_horizon: LongHorizon,
    /// The fine prediction steps (with `--fine`).
    #[serde(default)]
    pub fine: Option<fine::FineSweep>,
}

/// The long horizon, N = 12: every backend that names a stopping tolerance at the tolerance
/// matched to the harness's verification, and closed-loop episodes.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LongHorizon {
    /// The stopping tolerances tried, loosest first.
    pub tolerances: Vec<f64>,
    /// The variant "matched tolerance" of each backend whose registry entry names its stopping
    /// tolerance: rows keyed by backend.
    pub matched: BTreeMap<BackendKind, Matched>,
    /// Closed-loop MPC episodes (N = 12, δ = h = 0.1 s, 20 s, model plant) from the paper
    /// protocol's four starts, per backend.
    pub closed_loop: BTreeMap<BackendKind, ClosedLoop>,
}

/// One backend at its matched tolerance: the loosest of [`TOLERANCES`] at which the harness
/// verifies every cold N = 12 oracle solve, the largest gap to the oracle there as a column of
/// its own, and the cold and warm timings with their verdicts.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Matched {
    /// The matched tolerance (None when no tolerance of the grid passes).
    pub tolerance: Option<f64>,
    /// The largest relative gap `(J − J*)/max(1, |J*|)` to the oracle's optimum of the cold
    /// N = 12 solves at that tolerance (reported, not a rule).
    pub oracle_gap: Option<f64>,
    /// Median over the N = 12 oracle cases of the per-case median cold solve [s].
    pub cold_s: Option<f64>,
    /// The harness's verdict on those cold solves.
    pub cold_solves: Option<SolveCounts>,
    /// Median warm-started step over the replayed states, pooled over [`WARM_PASSES`]
    /// passes [s].
    pub warm_s: Option<f64>,
    /// The harness's verdict on those warm solves.
    pub warm_solves: Option<SolveCounts>,
}

/// Closed-loop episodes of one backend.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ClosedLoop {
    /// Accumulated cost per start.
    pub costs: Vec<f64>,
    /// Their sum.
    pub total_cost: f64,
    /// Median step latency over all episodes [s].
    pub latency_p50_s: f64,
    /// Claimed statuses and verdicts over all steps.
    pub solves: SolveCounts,
}

/// The starts of the closed-loop episodes (those of `experiments/paper.toml`).
pub const CLOSED_LOOP_STARTS: [[f64; 3]; 4] = [
    [-2.0, -2.0, 0.0],
    [2.0, -2.0, std::f64::consts::FRAC_PI_2],
    [-2.0, 2.0, -std::f64::consts::FRAC_PI_2],
    [2.0, 2.0, std::f64::consts::PI],
];

/// Passes over the replayed states behind each warm-step median (every backend at its defaults
/// and at its matched tolerance, but one slower than [`SLOW_STEP_S`] a step, timed in one pass): the configurations take turns pass by pass and the median is taken over the step times
/// of all passes, so that a burst of load on a shared machine lasting one backend's pass
/// (100–800 ms) cannot fall on one backend alone.
pub const WARM_PASSES: usize = 7;

/// Passes over the first 100 replayed states behind each point of the growth sweep (as
/// [`WARM_PASSES`]: the backends take turns, the median pools all passes).
pub const SCALING_PASSES: usize = 3;

/// The external peer the bench sets the other backends against.
pub const PEER: BackendKind = BackendKind::PANOC;

/// The oracle cases of the shared folder (`../shared/oracle/cases.json` beside the crate), when
/// present.
pub fn default_cases() -> Option<std::path::PathBuf> {
    let p =
        std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/oracle/cases.json");
    p.exists().then_some(p)
}

impl Bench {
    /// Checks a bench result read back (`report page`): every case times the same backends as
    /// the first, every scaling point the same as the first; `origin` names the file.
    pub fn check(&self, origin: &str) -> Result<(), InputError> {
        if let Some(first) = self.cases.first() {
            let keys: Vec<_> = first.median_s.keys().collect();
            if let Some((i, c)) = self
                .cases
                .iter()
                .enumerate()
                .find(|(_, c)| c.median_s.keys().collect::<Vec<_>>() != keys)
            {
                return Err(InputError::field(
                    origin,
                    format!("cases[{i}].median_s"),
                    format!(
                        "case {} times other backends than the first case ({keys:?})",
                        c.case
                    ),
                ));
            }
        }
        if let Some(first) = self.scaling.first() {
            let keys: Vec<_> = first.latency_s.keys().collect();
            if let Some(i) = self
                .scaling
                .iter()
                .position(|p| p.latency_s.keys().collect::<Vec<_>>() != keys)
            {
                return Err(InputError::field(
                    origin,
                    format!("scaling[{i}].latency_s"),
                    format!("other backends than the first point ({keys:?})"),
                ));
            }
        }
        Ok(())
    }
}

/// Reads IPOPT's measured medians per case: a JSON object `{"case index": seconds}` (from
/// `benches/peers`); keys that are not case indices are left out.
pub fn read_ipopt(path: &Path) -> Result<BTreeMap<usize, f64>, InputError> {
    let m: BTreeMap<String, f64> = crate::input::read_json(path)?;
    Ok(m.into_iter()
        .filter_map(|(k, v)| k.parse().ok().map(|k| (k, v)))
        .collect())
}
