//! The primary analysis's file (`experiments/claims.toml`): its level, bootstrap size and
//! family, the one setting every primary test is made at, the tests (one per claim of the
//! paper's results section) and the baselines, critic search and robot-like runs it asks for;
//! and its checks.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use super::CriticSolve;
use crate::claims::{Hypothesis, Scope};
use crate::cost::Features;
use crate::input::InputError;

/// The embedded primary analysis (`experiments/claims.toml`).
pub const CLAIMS_TOML: &str = include_str!("../../../experiments/claims.toml");

/// The primary analysis as written.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PrimaryConfig {
    /// Level of every interval and of the family's Holm correction.
    pub alpha: f64,
    /// Least bootstrap resamples (more when the family needs them, or near a threshold).
    pub bootstrap: usize,
    /// The family, in words.
    pub family: String,
    /// The setting every primary test is made at.
    pub setting: PrimarySetting,
    /// Where each of the setting's values comes from (paper, rcognita, chosen here).
    pub sources: BTreeMap<String, String>,
    /// Claims of the paper with no test here, each with why.
    #[serde(default)]
    pub untested: Vec<String>,
    /// The primary tests, one per claim.
    #[serde(rename = "test")]
    pub tests: Vec<PrimaryTest>,
    /// Baselines run at the primary settings: learning against structure.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub baselines: Option<super::baselines::Baselines>,
    /// The critic search: candidates judged on separate episodes, the best fixed before the
    /// primary tests run, which are then made again under it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub critic_search: Option<super::search::CriticSearch>,
    /// Runs like repeated robot runs: the primary tests made again with each run's actuator
    /// drawn from a per-recording identification.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub robot_runs: Option<crate::plant::draws::PlantDraws>,
}

/// The primary setting: a study setting at two horizons.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PrimarySetting {
    /// Critic features.
    pub critic_features: Features,
    /// TD solve.
    pub critic_solve: CriticSolve,
    /// Buffer size M.
    pub critic_buffer: usize,
    /// R's weight of v² and ω².
    pub action_weight: f64,
    /// Episode length [s].
    pub duration: f64,
    /// Prediction step [s].
    pub pred_step: f64,
    /// The short and the long horizon [s].
    pub horizons: [f64; 2],
}

/// One primary test.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PrimaryTest {
    /// The paper's claim, in words.
    pub claim: String,
    /// The hypothesis that tests it.
    pub hypothesis: Hypothesis,
    /// The horizon of a cell test [s] (none for a horizon pair's test: short against long).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub horizon: Option<f64>,
}

impl PrimaryConfig {
    /// Parses and checks a primary analysis; `origin` names it in errors.
    pub fn parse(origin: &str, text: &str) -> Result<Self, InputError> {
        let c: PrimaryConfig = toml::from_str(text).map_err(|e| InputError::Syntax {
            path: origin.to_string(),
            msg: e.to_string(),
        })?;
        let err = |f: String, m: String| Err(InputError::field(origin, f, m));
        if !(c.alpha > 0.0 && c.alpha < 0.5) {
            return err(
                "alpha".into(),
                format!("must lie in (0, 0.5), got {}", c.alpha),
            );
        }
        if !(100..=1_000_000).contains(&c.bootstrap) {
            return err(
                "bootstrap".into(),
                format!("must lie in 100 ..= 1000000, got {}", c.bootstrap),
            );
        }
        let [short, long] = c.setting.horizons;
        if !(short > 0.0 && short < long && long.is_finite()) {
            return err(
                "setting.horizons".into(),
                format!("must be [short, long] with 0 < short < long, got [{short}, {long}]"),
            );
        }
        if c.tests.is_empty() {
            return err("test".into(), "must list at least one primary test".into());
        }
        if let Some(b) = &c.baselines {
            b.check(origin)?;
        }
        if let Some(x) = &c.critic_search {
            x.check(origin)?;
        }
        if let Some(d) = &c.robot_runs {
            d.load()?;
        }
        c.check_tests(origin)?;
        Ok(c)
    }

    /// Checks each test: a horizon given exactly when its hypothesis needs one, one of the
    /// setting's (the long one for a long-horizon claim), and no test twice.
    fn check_tests(&self, origin: &str) -> Result<(), InputError> {
        let err = |f: String, m: String| Err(InputError::field(origin, f, m));
        let [short, long] = self.setting.horizons;
        for (i, t) in self.tests.iter().enumerate() {
            let pair = t.hypothesis.scope() == Scope::Pair;
            match t.horizon {
                Some(_) if pair => {
                    return err(
                        format!("test[{i}].horizon"),
                        format!(
                            "`{}` compares the two horizons: give none",
                            t.hypothesis.id()
                        ),
                    )
                }
                None if !pair => {
                    return err(
                        format!("test[{i}].horizon"),
                        format!("`{}` needs the horizon it is tested at", t.hypothesis.id()),
                    )
                }
                Some(h) if h != short && h != long => {
                    return err(
                        format!("test[{i}].horizon"),
                        format!(
                            "must be one of the setting's horizons {short} and {long}, got {h}"
                        ),
                    )
                }
                _ => {}
            }
            if t.hypothesis.scope() == Scope::LongCell && t.horizon != Some(long) {
                return err(
                    format!("test[{i}].horizon"),
                    format!(
                        "`{}` is tested at the long horizon {long}",
                        t.hypothesis.id()
                    ),
                );
            }
            if self.tests[..i]
                .iter()
                .any(|u| u.hypothesis == t.hypothesis && u.horizon == t.horizon)
            {
                return err(format!("test[{i}]"), "repeats an earlier test".into());
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bad_primary_tests_are_refused_by_field() {
        let bad = |from: &str, to: &str, field: &str| {
            let t = CLAIMS_TOML.replacen(from, to, 1);
            assert_ne!(t, CLAIMS_TOML, "{from}");
            let e = PrimaryConfig::parse("c.toml", &t).unwrap_err().to_string();
            assert!(e.contains(field), "{e}");
        };
        bad(
            "hypothesis = \"rql-below-mpc\"\nhorizon = 0.2",
            "hypothesis = \"rql-below-mpc\"\nhorizon = 0.6",
            "test[0].horizon",
        );
        bad(
            "hypothesis = \"rql-below-mpc\"\nhorizon = 0.2",
            "hypothesis = \"rql-below-mpc\"",
            "test[0].horizon",
        );
        bad(
            "hypothesis = \"mpc-better-long\"",
            "hypothesis = \"mpc-better-long\"\nhorizon = 0.2",
            ".horizon",
        );
        bad("alpha = 0.05", "alpha = 0.7", "alpha");
        bad(
            "horizons = [0.2, 1.2]",
            "horizons = [1.2, 0.2]",
            "setting.horizons",
        );
    }
}
