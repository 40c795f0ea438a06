//! What `mpcrl bench` measures (bench.json): the targets, the oracle cases' cold timings, the
//! growth with the horizon, the long horizon's tolerances and closed loops, and the fine-step
//! sweep. [`crate::bench`] measures them; its Markdown and [`crate::figures`] read them.

use std::collections::BTreeMap;

use mpcrl_solvers::BackendKind;
use serde::{Deserialize, Serialize};

use crate::accuracy::EqualAccuracy;
use crate::actor::Controller;
use crate::environment::{Environment, Provenance};
use crate::input::InputError;
use crate::runner::SolveCounts;
use crate::stats::Latency;

/// A bound on a target's value.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Bound {
    /// The value at least this.
    AtLeast(f64),
    /// The value at most this.
    AtMost(f64),
}

impl Bound {
    /// Whether `v` meets the bound.
    pub fn meets(self, v: f64) -> bool {
        match self {
            Bound::AtLeast(r) => v >= r,
            Bound::AtMost(r) => v <= r,
        }
    }
}

/// What a target's value is.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Unit {
    /// A time [s].
    Seconds,
    /// A speed-up: how many times faster the measured backend is than its reference.
    Factor,
    /// A plain number: a ratio of costs or latencies, an exponent.
    Number,
}

/// A measured figure against its bound: one row of the bench's targets (a kernel, a backend's
/// warm step, a ratio against a peer at one N).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Target {
    /// What is measured, in words.
    pub what: String,
    /// The backend measured (None: a kernel).
    #[serde(default)]
    pub backend: Option<BackendKind>,
    /// The horizon N it is measured at (None: no horizon, or a figure over every N).
    #[serde(default)]
    pub n: Option<usize>,
    /// What the value is.
    pub unit: Unit,
    /// The bound (None: no target, reported for comparison).
    pub bound: Option<Bound>,
    /// The bound in words ("–" without one).
    pub required: String,
    /// The measured value (None: not measurable).
    pub value: Option<f64>,
    /// Whether the value meets the bound (None: no bound, or no value).
    pub met: Option<bool>,
    /// Share of solves within 1e-6 relative of the best objective (a backend's warm step).
    #[serde(default)]
    pub within_1e6: Option<f64>,
    /// Claimed statuses and the harness's verdicts over the solves of a backend's row.
    #[serde(default)]
    pub solves: Option<SolveCounts>,
}

impl Target {
    /// Sets the measured value and judges it against the bound.
    pub fn set_value(&mut self, value: Option<f64>) {
        self.value = value.filter(|v| v.is_finite());
        self.met = match (self.bound, self.value) {
            (Some(b), Some(v)) => Some(b.meets(v)),
            _ => None,
        };
    }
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
    pub fine: Option<FineSweep>,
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

/// Cold solves from zero of one fine-step case.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FineCase {
    /// Case index in the fine-step file.
    pub case: usize,
    /// Controller.
    pub controller: Controller,
    /// N.
    pub horizon_steps: usize,
    /// IPOPT's cold solve from zero, median, measured by the peer script in the same run [s].
    pub ipopt_s: f64,
    /// Median cold solve per backend [s].
    pub median_s: BTreeMap<BackendKind, f64>,
    /// Relative gap to IPOPT's best objective per backend.
    pub rel_error: BTreeMap<BackendKind, f64>,
    /// The harness's verdict per backend.
    pub verified: BTreeMap<BackendKind, bool>,
    /// Iterations of the last cold solve per backend.
    pub iterations: BTreeMap<BackendKind, u64>,
}

/// Closed-loop MPC episodes of one backend at one N (δ = h = 1.2 s / N).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FineLoop {
    /// N.
    pub horizon_steps: usize,
    /// Backend.
    pub backend: BackendKind,
    /// The control period δ = h [s].
    pub dt_s: f64,
    /// Per-step latency over all episodes.
    pub latency: Latency,
    /// Steps whose solve took longer than δ.
    pub deadline_misses: u64,
    /// Accumulated cost per start.
    pub costs: Vec<f64>,
    /// Mean iterations per step.
    pub iterations_mean: f64,
    /// Claimed statuses and verdicts over all steps.
    pub solves: SolveCounts,
    /// The steps slower than [`MAX_TAIL`](crate::bench::targets::MAX_TAIL) × p50, by cause.
    #[serde(default)]
    pub slow: SlowSplit,
}

/// The slow steps of a closed loop (over [`MAX_TAIL`](crate::bench::targets::MAX_TAIL) × its
/// p50), each counted under the first cause that applies: an episode's first step (cold), a step
/// whose action the fallback replaced, a step of more than twice the mean iterations, and the
/// rest (none of these: the machine).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct SlowSplit {
    /// All slow steps.
    pub total: u64,
    /// First steps of an episode.
    pub first: u64,
    /// Fallback steps.
    pub fallback: u64,
    /// Steps of more than twice the mean iterations.
    pub iterations: u64,
    /// The rest.
    pub other: u64,
}

/// The fine-step sweep.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FineSweep {
    /// The file's `about`.
    pub about: String,
    /// Cold solves per case.
    pub cases: Vec<FineCase>,
    /// Closed loops per (N, backend).
    pub closed_loop: Vec<FineLoop>,
    /// Fitted p of (median over the cases of each N of the cold solve) ∝ N^p, per backend and
    /// for `ipopt`.
    pub cold_exponents: BTreeMap<String, f64>,
    /// Fitted p of the closed loops' p50 step ∝ N^p per backend.
    pub warm_exponents: BTreeMap<String, f64>,
    /// The peers at matched accuracy (with `--peers`).
    #[serde(default)]
    pub peers: Option<super::peers::PeerComparison>,
}
