//! What `mpcrl study` produces (study.json): the study with each setting's result and status,
//! the setting itself (its id names its folder), the primary table with its variants, the
//! baselines' rows and the critic search's scored candidates and selection.

use serde::{Deserialize, Serialize};

use crate::actor::Controller;
use crate::claims::{ClaimRow, Claims};
use crate::config::study::primary::PrimaryConfig;
use crate::config::study::search::Candidate;
use crate::config::study::{CriticSolve, StudyConfig};
use crate::cost::Features;
use crate::critic::CriticPairing;
use crate::stats::Interval;

/// Whether a setting's verdicts count.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", tag = "kind")]
pub enum SettingStatus {
    /// Run and tested on every claim.
    Tested,
    /// Not run: its actions cannot reach a costed state.
    Degenerate {
        /// Why.
        reason: String,
    },
    /// Run, but below the study's verified-share threshold: in no verdict.
    Unreliable {
        /// Share of its solves the harness verified.
        verified: f64,
        /// The threshold.
        min_verified: f64,
    },
}

/// The result of one setting.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SettingResult {
    /// Its id (its folder under the study's output).
    pub id: String,
    /// What differs from the base.
    pub change: String,
    /// The setting.
    pub setting: Setting,
    /// N of the actor.
    pub horizon_steps: usize,
    /// Tested, degenerate or unreliable.
    pub status: SettingStatus,
    /// Mean accumulated cost of MPC, RQL and SQL with two-level bootstrap intervals (empty for
    /// a degenerate setting).
    pub cost: [Interval; 3],
    /// Solves the harness verified ÷ solves, over the setting's episodes (NaN when not run).
    #[serde(with = "crate::nonfinite")]
    pub verified_share: f64,
    /// Episodes behind it.
    pub episodes: usize,
    /// Starts behind it.
    pub starts: usize,
    /// Episodes of MPC, RQL and SQL that stabilised (within the tolerances for the hold time
    /// up to the end), out of their episodes.
    #[serde(default)]
    pub stabilised: [[usize; 2]; 3],
}

/// The study.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Study {
    /// The study file as read.
    pub config: StudyConfig,
    /// Machine and build.
    pub environment: crate::environment::Environment,
    /// The inputs' digests.
    pub provenance: crate::environment::Provenance,
    /// The starts every setting ran from.
    pub starts: Vec<Vec<f64>>,
    /// The base experiment's control period [s] (a setting's own when it gives one).
    #[serde(default, with = "crate::nonfinite")]
    pub base_dt: f64,
    /// Per setting, the base first.
    pub settings: Vec<SettingResult>,
    /// The pre-registered primary analysis (experiments/claims.toml): one test per claim at one
    /// setting, one family (absent in files written before it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub primary: Option<Primary>,
    /// The exploratory sensitivity analysis: the paper's claims across every tested setting.
    #[serde(alias = "claims")]
    pub exploratory: Claims,
    /// Wall time of the run [s] (episodes reused from an earlier run take none).
    pub wall_s: f64,
    /// Episodes computed in this invocation and reused from earlier episode files.
    #[serde(default)]
    pub counts: crate::results::RunCounts,
    /// `episodes.csv`: every episode of the study, the setting id in front (not in study.json).
    #[serde(skip)]
    pub episodes_csv: String,
}

/// One combination of the axes.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Setting {
    /// Critic features.
    pub critic_features: Features,
    /// TD solve.
    pub critic_solve: CriticSolve,
    /// Buffer size M.
    pub critic_buffer: usize,
    /// Action weight of R.
    pub action_weight: f64,
    /// Episode length [s].
    pub duration: f64,
    /// Prediction step [s].
    pub pred_step: f64,
    /// Horizon [s].
    pub horizon: f64,
    /// The control period [s] when it is not the base experiment's (an extra setting's).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dt: Option<f64>,
    /// Which action a critic sample pairs with its state (the critic search's rcognita pairing;
    /// default `applied`).
    #[serde(default, skip_serializing_if = "CriticPairing::is_applied")]
    pub critic_pairing: CriticPairing,
}

impl Setting {
    /// A file-name-safe id, e.g. `f15-ridge100-m10-a0-t20-h0.1-H1.2`.
    pub fn id(&self) -> String {
        let f = self.critic_features.len();
        let solve = match self.critic_solve {
            CriticSolve::Ridge(l) => format!("ridge{l}"),
            CriticSolve::Bounded => "bounded".into(),
        };
        let dt = self.dt.map_or(String::new(), |d| format!("-d{d}"));
        let pair = match self.critic_pairing {
            CriticPairing::Applied => "",
            CriticPairing::PreviousAction => "-prev",
        };
        format!(
            "f{f}-{solve}-m{}{pair}-a{}-t{}-h{}-H{}{dt}",
            self.critic_buffer, self.action_weight, self.duration, self.pred_step, self.horizon
        )
    }

    /// What differs from `base`, in words ("base" when nothing does).
    pub fn change_from(&self, base: &Setting) -> String {
        let mut d = Vec::new();
        if self.critic_features != base.critic_features {
            d.push(format!("{} features", self.critic_features.len()));
        }
        if self.critic_solve != base.critic_solve {
            d.push(self.critic_solve.label());
        }
        if self.critic_buffer != base.critic_buffer {
            d.push(format!("M = {}", self.critic_buffer));
        }
        if self.critic_pairing != base.critic_pairing {
            d.push("previous-action pairing".into());
        }
        if self.action_weight != base.action_weight {
            d.push(format!("action weights {}", self.action_weight));
        }
        if self.duration != base.duration {
            d.push(format!("{} s episodes", self.duration));
        }
        if self.pred_step != base.pred_step {
            d.push(format!("h = {} s", self.pred_step));
        }
        if self.horizon != base.horizon {
            d.push(format!("horizon {} s", self.horizon));
        }
        if self.dt != base.dt {
            if let Some(dt) = self.dt {
                d.push(format!("δ = {dt} s"));
            }
        }
        if d.is_empty() {
            "base".into()
        } else {
            d.join(", ")
        }
    }
}

/// The primary table.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Primary {
    /// The analysis as written.
    pub config: PrimaryConfig,
    /// The ids of its two settings (short, long).
    pub settings: [String; 2],
    /// Why the analysis could not be made at all (a setting degenerate or unreliable), if so.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub not_made: Option<String>,
    /// One row per primary test, in its order: corrected by Holm across the primary tests.
    pub rows: Vec<PrimaryRow>,
    /// The bootstrap resamples used (the most of any test).
    pub bootstrap_used: usize,
    /// The baselines at each primary setting, the setting's own MPC, RQL and SQL first.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub baselines: Vec<BaselineRow>,
    /// The critic search's candidates as scored on their separate episodes, and the one chosen.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub critic_selection: Option<Selection>,
    /// The actuators the robot-like runs drew from.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub robot_draws: Option<crate::plant::draws::Draws>,
    /// The primary tests made again: under the chosen critic, and in robot-like runs.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub variants: Vec<Variant>,
}

/// The primary tests made again under other conditions (same tests, level and family rule).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Variant {
    /// Its name (`best-critic`, `robot-runs`).
    pub name: String,
    /// What differs from the primary run, in words.
    pub change: String,
    /// The ids of its two settings (short, long).
    pub settings: [String; 2],
    /// Why it could not be made, if so.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub not_made: Option<String>,
    /// One row per primary test, corrected by Holm across the variant's tests.
    pub rows: Vec<PrimaryRow>,
    /// The bootstrap resamples used.
    pub bootstrap_used: usize,
}

impl Variant {
    /// The variant `name` (`change` in words) from an analysis of its two settings.
    pub fn of(name: &str, change: String, p: Primary) -> Self {
        Variant {
            name: name.into(),
            change,
            settings: p.settings,
            not_made: p.not_made,
            rows: p.rows,
            bootstrap_used: p.bootstrap_used,
        }
    }
}

/// One primary test with its result.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PrimaryRow {
    /// The claim.
    pub claim: String,
    /// The test as made, its `corrected` verdict by Holm across the primary family.
    pub row: ClaimRow,
}

/// One candidate as scored on the selection episodes.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Scored {
    /// The candidate.
    pub candidate: Candidate,
    /// The ids of its two selection settings (short, long).
    pub settings: [String; 2],
    /// Its score: the mean over its RQL and SQL episodes at both horizons of the correlation
    /// of Q̂ with the Monte-Carlo return (an episode without one counts 0).
    #[serde(with = "crate::nonfinite")]
    pub score: f64,
    /// The same mean per controller (RQL, SQL).
    pub corr: [f64; 2],
    /// Episodes of RQL and SQL that stabilised (hold time included), out of their episodes,
    /// at the long horizon.
    pub stabilised_long: [[usize; 2]; 2],
    /// Median final distance to the goal of RQL and SQL at the long horizon [m].
    pub final_distance_long: [f64; 2],
    /// Share of the selection episodes' solves the harness verified.
    #[serde(with = "crate::nonfinite")]
    pub verified_share: f64,
}

/// The search's outcome.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Selection {
    /// The rule, in words.
    pub rule: String,
    /// Every candidate, in the order written.
    pub scored: Vec<Scored>,
    /// The chosen one (index into `scored`).
    pub best: usize,
    /// Whether its score reaches [`CRITIC_CORR_MIN`](crate::claims::CRITIC_CORR_MIN) (a critic
    /// that learns).
    pub learns: bool,
}

/// A baseline.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum BaselineKind {
    /// MPC with a terminal cost κ·ρ.
    Terminal {
        /// κ.
        kappa: f64,
    },
    /// RQL and SQL with a frozen pre-trained critic.
    Frozen,
}

/// One row of the baselines' table.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BaselineRow {
    /// Horizon [s].
    pub horizon_s: f64,
    /// What the row is, in words.
    pub label: String,
    /// The baseline (None for the primary setting's own MPC, RQL and SQL).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub kind: Option<BaselineKind>,
    /// The controller whose episodes these are.
    pub controller: Controller,
    /// Mean accumulated cost [two-level interval over starts].
    pub cost: Interval,
    /// Episodes stabilised, out of its episodes.
    pub stabilised: [usize; 2],
    /// Mean paired difference from MPC (this − MPC; negative: cheaper), over the (start,
    /// seed) pairs both ran.
    pub vs_mpc: Interval,
    /// For a baseline, the mean paired difference from the learner it stands beside (this −
    /// the online critic's controller: RQL for a terminal cost, the same controller for a
    /// frozen critic).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub vs_learner: Option<Interval>,
}
