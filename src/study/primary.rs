//! The pre-registered primary analysis (`experiments/claims.toml`): one test per claim of the
//! paper's results section, at one setting fixed before any run, with its level, family and
//! bootstrap size. `mpcrl study` runs the primary setting's two horizons whatever its design, and
//! writes the primary table apart from the exploratory sensitivity table. Here are its two
//! settings and the analysis; its form is [`crate::config::study::primary`], its table
//! [`crate::results::study::Primary`].

use crate::claims::{self, Cell, ClaimOptions, Verdict};
use crate::config::study::primary::{PrimaryConfig, PrimarySetting};
use crate::results::study::{Primary, PrimaryRow, Setting};
use crate::stats::holm;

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

impl PrimaryConfig {
    /// The two study settings of the primary analysis (short, long).
    pub fn settings(&self) -> [Setting; 2] {
        self.setting.horizons.map(|h| self.setting.at(h))
    }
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
    use crate::config::study::primary::CLAIMS_TOML;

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
    fn holm_thresholds_by_hand() {
        let t = holm_thresholds(&[0.04, 0.001, f64::NAN, 0.01], 0.05);
        assert_eq!(t[1], 0.05 / 3.0);
        assert_eq!(t[3], 0.05 / 2.0);
        assert_eq!(t[0], 0.05);
        assert!(t[2].is_nan());
    }
}
