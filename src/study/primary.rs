//! The pre-registered primary analysis (`experiments/claims.toml`): one test per claim of the
//! paper's results section, at one setting fixed before any run, with its level, family and
//! bootstrap size. `mpcrl study` runs the primary setting's two horizons whatever its design, and
//! writes the primary table apart from the exploratory sensitivity table.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use super::{CriticSolve, Setting};
use crate::claims::{self, Cell, ClaimOptions, ClaimRow, Hypothesis, Scope, Verdict};
use crate::cost::Features;
use crate::input::InputError;
use crate::stats::holm;

/// The embedded primary analysis (`experiments/claims.toml`).
pub const CLAIMS_TOML: &str = include_str!("../../experiments/claims.toml");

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

impl PrimarySetting {
    /// The study setting at horizon `h`.
    pub fn at(&self, h: f64) -> Setting {
        Setting {
            critic_features: self.critic_features,
            critic_solve: self.critic_solve,
            critic_buffer: self.critic_buffer,
            action_weight: self.action_weight,
            duration: self.duration,
            pred_step: self.pred_step,
            horizon: h,
            dt: None,
            critic_pairing: Default::default(),
        }
    }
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

    /// The two study settings of the primary analysis (short, long).
    pub fn settings(&self) -> [Setting; 2] {
        self.setting.horizons.map(|h| self.setting.at(h))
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
    pub baselines: Vec<super::baselines::Row>,
    /// The critic search's candidates as scored on their separate episodes, and the one chosen.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub critic_selection: Option<super::search::Selection>,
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

/// The primary analysis over the study's cells: `cell_of(id)` gives a tested setting's cell
/// (None when it was degenerate or unreliable, with why). The primary family is corrected
/// jointly; the bootstrap grows (×4, up to [`claims::MAX_BOOTSTRAP`]) while a p-value lies
/// within three Monte-Carlo errors of its Holm threshold or of α.
pub fn analyse(
    c: &PrimaryConfig,
    seed: u64,
    ids: [String; 2],
    cell_of: &dyn Fn(&str) -> Result<Cell, String>,
) -> Primary {
    let [short, long] = c.settings();
    let mut out = Primary {
        config: c.clone(),
        settings: ids.clone(),
        not_made: None,
        rows: Vec::new(),
        bootstrap_used: 0,
        baselines: Vec::new(),
        critic_selection: None,
        robot_draws: None,
        variants: Vec::new(),
    };
    let cells = match (cell_of(&ids[0]), cell_of(&ids[1])) {
        (Ok(a), Ok(b)) => [a, b],
        (Err(e), _) | (_, Err(e)) => {
            out.not_made = Some(e);
            return out;
        }
    };
    let m = c.tests.len();
    let mut b = c.bootstrap.max(claims::bootstrap_for_family(m, c.alpha));
    loop {
        let o = ClaimOptions {
            bootstrap: b,
            seed,
            alpha: c.alpha,
        };
        let all = claims::evaluate(&cells, &[(0, 1)], long.horizon, &o, &c.family);
        let mut rows: Vec<PrimaryRow> = c
            .tests
            .iter()
            .map(|t| {
                let h = t
                    .horizon
                    .map_or(vec![short.horizon, long.horizon], |h| vec![h]);
                let row = all
                    .rows
                    .iter()
                    .find(|r| r.hypothesis == t.hypothesis && r.horizons_s == h)
                    .cloned()
                    .expect("every hypothesis is tested on the primary cells");
                PrimaryRow {
                    claim: t.claim.clone(),
                    row,
                }
            })
            .collect();
        let p: Vec<f64> = rows.iter().map(|r| r.row.interval.p).collect();
        for (r, rejected) in rows.iter_mut().zip(holm(&p, c.alpha)) {
            r.row.corrected = match r.row.verdict {
                Verdict::NotTestable => Verdict::NotTestable,
                v if rejected => v,
                _ => Verdict::Undecided,
            };
        }
        let thresholds = holm_thresholds(&p, c.alpha);
        let mut near = false;
        for (r, t) in rows.iter_mut().zip(&thresholds) {
            let (p, e) = (r.row.interval.p, r.row.interval.p_mc_error);
            r.row.near_threshold =
                p.is_finite() && [c.alpha, *t].iter().any(|t| (p - t).abs() <= 3.0 * e);
            near |= r.row.near_threshold;
        }
        if !near || b >= claims::MAX_BOOTSTRAP {
            out.bootstrap_used = rows.iter().map(|r| r.row.bootstrap).max().unwrap_or(b);
            out.rows = rows;
            return out;
        }
        b = (4 * b).min(claims::MAX_BOOTSTRAP);
    }
}

/// Each finite p-value's Holm threshold α/(m − i), i its rank from 0 (NaN for the others).
fn holm_thresholds(p: &[f64], alpha: f64) -> Vec<f64> {
    let mut order: Vec<usize> = (0..p.len()).filter(|&i| p[i].is_finite()).collect();
    order.sort_by(|&a, &b| p[a].total_cmp(&p[b]));
    let m = order.len();
    let mut t = vec![f64::NAN; p.len()];
    for (i, &k) in order.iter().enumerate() {
        t[k] = alpha / (m - i) as f64;
    }
    t
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_embedded_analysis_parses_and_names_a_source_for_every_value() {
        let c = PrimaryConfig::parse("experiments/claims.toml", CLAIMS_TOML).unwrap();
        for k in [
            "critic_features",
            "critic_solve",
            "critic_buffer",
            "action_weight",
            "duration",
            "pred_step",
            "horizons",
            "runs",
        ] {
            assert!(c.sources.contains_key(k), "no source for {k}");
        }
        assert!(
            c.setting.action_weight > 0.0,
            "R positive-definite, as the paper's text says"
        );
        assert_eq!(c.setting.horizons, [0.2, 1.2]);
        assert_eq!(
            c.settings().map(|s| s.id()),
            [
                "f15-ridge100-m10-a0.01-t20-h0.1-H0.2".to_string(),
                "f15-ridge100-m10-a0.01-t20-h0.1-H1.2".to_string()
            ]
        );
    }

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

    #[test]
    fn holm_thresholds_by_hand() {
        let t = holm_thresholds(&[0.04, 0.001, f64::NAN, 0.01], 0.05);
        assert_eq!(t[1], 0.05 / 3.0);
        assert_eq!(t[3], 0.05 / 2.0);
        assert_eq!(t[0], 0.05);
        assert!(t[2].is_nan());
    }
}
