//! Runs like repeated robot runs: each run's actuator (delay, lags and gains of v and ω) drawn
//! from the per-recording identification of a real robot (`mpcrl dataset identify`, its
//! `recording` rows), instead of one actuator for every run.
//!
//! A recording's estimate is its true response plus estimation error, so drawing the raw
//! estimates makes the runs differ more than the robot does. Where the identification gives a
//! recording's estimate an interval, the estimate is shrunk toward the robot's pooled one by its
//! own error (empirical Bayes, method of moments): with the recordings' estimates xᵢ, their
//! standard errors sᵢ = (hiᵢ − loᵢ)/3.92 from the 95 % intervals, μ the pooled value and
//! τ² = max(0, var(x) − mean(s²)) the spread between recordings, the drawn value is
//! μ + τ²/(τ² + sᵢ²)·(xᵢ − μ). `mpcrl dataset identify` gives single recordings point estimates
//! only (no interval): those are drawn as they are, so the runs' spread is an upper bound on the
//! robot's run-to-run spread (the noise-only runs, one actuator for all, are the lower one).
//! Only recordings whose five parameters are all identified are drawn from, and only those whose
//! actuator is a valid one ([`Actuator::check`]: a positive gain, a delay and lags in range).
//!
//! A draw depends on the episode's seed alone, so MPC, RQL and SQL of one (start, run) meet the
//! same robot: the comparison stays paired.

use serde::{Deserialize, Serialize};

use super::identify_csv::{read_table, Row, Table};
use super::Actuator;
use crate::input::InputError;

/// The embedded identification (reports/reference/identify/identify.csv, made by the command
/// README names): 360 recordings of a real TurtleBot3 Waffle.
pub const EMBEDDED_IDENTIFICATION: &str =
    include_str!("../../reports/reference/identify/identify.csv");

/// The parameters drawn, as the identification's columns name them.
pub const PARAMETERS: [&str; 5] = ["delay_s", "lag_v_s", "lag_omega_s", "gain_v", "gain_omega"];

/// Where runs' actuators are drawn from (an experiment's `[plant_draws]`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlantDraws {
    /// An identify.csv written by `mpcrl dataset identify`, or `embedded` (the kept reference's).
    pub identification: String,
    /// The robot whose recordings are drawn (its `robot` column); absent: the file's only robot.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub robot: Option<String>,
}

/// One recording's shrunk actuator.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Drawable {
    /// The recording (its `group` column).
    pub recording: String,
    /// Its actuator after shrinkage.
    pub actuator: Actuator,
}

/// The actuators runs are drawn from, with what was left out and why.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Draws {
    /// The robot.
    pub robot: String,
    /// Its recordings in the identification.
    pub recordings: usize,
    /// Recordings with a parameter not identified (left out).
    pub not_identified: usize,
    /// Recordings whose shrunk actuator is not a valid one (left out).
    pub invalid: usize,
    /// Per parameter ([`PARAMETERS`]): the pooled value μ, the spread τ between recordings and
    /// the RMS standard error of a recording's estimate (NaN: point estimates, not shrunk).
    #[serde(with = "shrinkage_serde")]
    pub shrinkage: Vec<[f64; 3]>,
    /// The recordings drawn from.
    pub drawable: Vec<Drawable>,
}

impl PlantDraws {
    /// Reads the identification and shrinks its recordings' estimates; errors name the file,
    /// line and column.
    pub fn load(&self) -> Result<Draws, InputError> {
        if self.identification == "embedded" {
            Draws::parse(
                "embedded reports/reference/identify/identify.csv",
                EMBEDDED_IDENTIFICATION,
                self.robot.as_deref(),
            )
        } else {
            let p = std::path::Path::new(&self.identification);
            let text = crate::input::read_text(p)?;
            Draws::parse(&self.identification, &text, self.robot.as_deref())
        }
    }
}

/// [`Draws::shrinkage`] with `null` for a number that is not finite.
mod shrinkage_serde {
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    pub fn serialize<S: Serializer>(v: &[[f64; 3]], s: S) -> Result<S::Ok, S::Error> {
        let o: Vec<[Option<f64>; 3]> = v
            .iter()
            .map(|r| r.map(|x| x.is_finite().then_some(x)))
            .collect();
        o.serialize(s)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<[f64; 3]>, D::Error> {
        let o: Vec<[Option<f64>; 3]> = Deserialize::deserialize(d)?;
        Ok(o.into_iter()
            .map(|r| r.map(|x| x.unwrap_or(f64::NAN)))
            .collect())
    }
}

/// Per parameter: the pooled value μ (the robot's own estimate, else the recordings' mean), the
/// spread τ between recordings and the RMS standard error (NaN: point estimates, not shrunk).
fn shrinkage(full: &[&Row], pooled: Option<&[f64; 5]>) -> Vec<[f64; 3]> {
    let n = full.len() as f64;
    (0..5)
        .map(|p| {
            let xs: Vec<f64> = full.iter().map(|r| r.values[p].0).collect();
            let mean = xs.iter().sum::<f64>() / n;
            let mu = pooled.map_or(mean, |v| v[p]);
            let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0);
            // shrunk only when every recording's estimate has its interval
            let se2 = full.iter().map(|r| r.values[p].1.powi(2)).sum::<f64>() / n;
            let tau2 = if se2.is_finite() {
                (var - se2).max(0.0)
            } else {
                var
            };
            [mu, tau2.sqrt(), se2.sqrt()]
        })
        .collect()
}

/// A recording's actuator, each estimate shrunk toward μ by τ²/(τ² + s²) (1 when s is unknown).
fn shrunk(r: &Row, shrinkage: &[[f64; 3]]) -> Actuator {
    let s = |p: usize| {
        let [mu, tau, _] = shrinkage[p];
        let (x, se, _) = r.values[p];
        let (t2, s2) = (tau * tau, se * se);
        let b = if !s2.is_finite() || t2 + s2 == 0.0 {
            1.0
        } else {
            t2 / (t2 + s2)
        };
        mu + b * (x - mu)
    };
    Actuator {
        delay_s: s(0),
        lag_s: [s(1), s(2)],
        gain: [s(3), s(4)],
    }
}

impl Draws {
    /// The draws of `robot` (None: the only robot) from an identify.csv's text; `origin` names it.
    pub fn parse(origin: &str, text: &str, robot: Option<&str>) -> Result<Draws, InputError> {
        let Table {
            robots,
            pooled,
            rows,
        } = read_table(origin, text)?;
        let robot = match robot {
            Some(name) if robots.iter().any(|r| r == name) => name.to_string(),
            Some(name) => {
                return Err(InputError::field(
                    origin,
                    "plant_draws.robot",
                    format!("no recordings of {name:?} (the file has {robots:?})"),
                ))
            }
            None if robots.len() == 1 => robots[0].clone(),
            None => {
                return Err(InputError::field(
                    origin,
                    "plant_draws.robot",
                    format!("the file has several robots {robots:?}: name one"),
                ))
            }
        };
        let mine: Vec<&Row> = rows
            .iter()
            .filter(|(r, _)| *r == robot)
            .map(|(_, row)| row)
            .collect();
        let full: Vec<&Row> = mine
            .iter()
            .copied()
            .filter(|r| r.values.iter().all(|v| v.2))
            .collect();
        if full.len() < 2 {
            return Err(InputError::File {
                path: origin.into(),
                msg: format!(
                    "{} recording(s) of {robot:?} have all five parameters identified: at least 2 are needed to draw from",
                    full.len()
                ),
            });
        }
        let pooled = pooled.iter().find(|(r, _)| *r == robot).map(|(_, v)| v);
        let shrinkage = shrinkage(&full, pooled);
        let mut drawable = Vec::new();
        let mut invalid = 0;
        for r in &full {
            let a = shrunk(r, &shrinkage);
            if a.check().is_ok() {
                drawable.push(Drawable {
                    recording: r.recording.clone(),
                    actuator: a,
                });
            } else {
                invalid += 1;
            }
        }
        if drawable.is_empty() {
            return Err(InputError::File {
                path: origin.into(),
                msg: format!("no recording of {robot:?} gives a valid actuator"),
            });
        }
        Ok(Draws {
            robot,
            recordings: mine.len(),
            not_identified: mine.len() - full.len(),
            invalid,
            shrinkage,
            drawable,
        })
    }

    /// The recording drawn for an episode of seed `seed` (the same for every controller).
    pub fn pick(&self, seed: u64) -> &Drawable {
        // splitmix64 of the seed: neighbouring seeds draw unrelated recordings
        let mut z = seed.wrapping_add(0x9E37_79B9_7F4A_7C15);
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        &self.drawable[(z % self.drawable.len() as u64) as usize]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const HEAD: &str = "group_kind,group,robot,delay_s,delay_s_lo,delay_s_hi,delay_s_identified,lag_v_s,lag_v_s_lo,lag_v_s_hi,lag_v_s_identified,lag_omega_s,lag_omega_s_lo,lag_omega_s_hi,lag_omega_s_identified,gain_v,gain_v_lo,gain_v_hi,gain_v_identified,gain_omega,gain_omega_lo,gain_omega_hi,gain_omega_identified\n";

    fn row(kind: &str, name: &str, d: [f64; 3], g: [f64; 3], id_omega: bool) -> String {
        format!(
            "{kind},{name},R,{},{},{},true,0.05,0.04,0.06,true,0.05,0.04,0.06,{id_omega},1,0.9,1.1,true,{},{},{},true\n",
            d[0], d[1], d[2], g[0], g[1], g[2]
        )
    }

    /// Shrinkage by hand: two recordings with delays 0.1 and 0.3, each ±0.098 (s = 0.05): var =
    /// 0.02, mean s² = 0.0025, τ² = 0.0175, B = 0.0175/0.02 = 0.875 toward the pooled 0.2.
    #[test]
    fn estimates_shrink_toward_the_pooled_value_by_their_error() {
        let t = format!(
            "{HEAD}{}{}{}{}",
            row("robot", "R", [0.2, 0.19, 0.21], [0.9, 0.8, 1.0], true),
            row("recording", "a", [0.1, 0.002, 0.198], [0.9, 0.8, 1.0], true),
            row("recording", "b", [0.3, 0.202, 0.398], [0.9, 0.8, 1.0], true),
            row(
                "recording",
                "c",
                [0.3, 0.202, 0.398],
                [0.9, 0.8, 1.0],
                false
            ),
        );
        let d = Draws::parse("i.csv", &t, None).unwrap();
        assert_eq!((d.recordings, d.not_identified, d.invalid), (3, 1, 0));
        let delays: Vec<f64> = d.drawable.iter().map(|x| x.actuator.delay_s).collect();
        let b = 0.0175 / 0.02;
        assert!((delays[0] - (0.2 - b * 0.1)).abs() < 1e-12, "{delays:?}");
        assert!((delays[1] - (0.2 + b * 0.1)).abs() < 1e-12, "{delays:?}");
        // estimates no more spread than their errors: all shrunk onto the pooled value
        let lag = d.drawable[0].actuator.lag_s[0];
        assert!((lag - 0.05).abs() < 1e-12);
    }

    #[test]
    fn point_estimates_are_drawn_as_they_are() {
        let t = format!(
            "{HEAD}{}{}",
            row(
                "recording",
                "a",
                [0.1, f64::NAN, f64::NAN],
                [0.9, 0.8, 1.0],
                true
            ),
            row(
                "recording",
                "b",
                [0.3, f64::NAN, f64::NAN],
                [0.9, 0.8, 1.0],
                true
            ),
        )
        .replace("NaN", "");
        let d = Draws::parse("i.csv", &t, None).unwrap();
        let delays: Vec<f64> = d.drawable.iter().map(|x| x.actuator.delay_s).collect();
        assert_eq!(delays, vec![0.1, 0.3]);
        assert!(d.shrinkage[0][2].is_nan());
    }

    #[test]
    fn a_negative_gain_is_left_out_and_bad_rows_are_named_by_line() {
        let t = format!(
            "{HEAD}{}{}{}",
            row("recording", "a", [0.1, 0.09, 0.11], [0.9, 0.89, 0.91], true),
            row(
                "recording",
                "b",
                [0.1, 0.09, 0.11],
                [-0.5, -0.51, -0.49],
                true
            ),
            row("recording", "c", [0.1, 0.09, 0.11], [0.8, 0.79, 0.81], true),
        );
        let d = Draws::parse("i.csv", &t, None).unwrap();
        assert_eq!((d.drawable.len(), d.invalid), (2, 1));
        let bad = t.replacen("0.9,0.89,0.91", "0.9,x,0.91", 1);
        let e = Draws::parse("i.csv", &bad, None).unwrap_err().to_string();
        assert!(
            e.contains("i.csv: line 2") && e.contains("gain_omega_lo"),
            "{e}"
        );
        let e = Draws::parse("i.csv", &t, Some("Burger"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("plant_draws.robot"), "{e}");
    }

    #[test]
    fn the_embedded_identification_draws_a_spread_of_valid_actuators() {
        let d = PlantDraws {
            identification: "embedded".into(),
            robot: None,
        }
        .load()
        .unwrap();
        assert_eq!(d.recordings, 360);
        assert!(d.drawable.len() > 100, "{}", d.drawable.len());
        let delays: Vec<f64> = (0..200u64).map(|s| d.pick(s).actuator.delay_s).collect();
        let lo = delays.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = delays.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        assert!(hi - lo > 0.02, "the runs' delays differ: [{lo}, {hi}]");
        // the same seed, the same robot
        assert_eq!(d.pick(17), d.pick(17));
    }
}
