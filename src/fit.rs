//! Fitting the TD critic offline on logged recordings (`mpcrl critic fit`): the input paths
//! (a folder that is not a bag stands for the files in it), the transitions of every resampled
//! segment, and the fit by [`crate::critic::fit_offline`], with the file written beside it.

use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::cost::{Features, CHI};
use crate::critic::{fit_offline, OfflineFit, Transition};
use crate::dataset::{prepare, PrepareOptions};
use crate::input::InputError;
use crate::replay::Goal;

/// Expands folders that are not bags (no `metadata.yaml`) into the files they hold, sorted; other
/// paths are kept as given. A folder that holds no files is an error.
pub fn expand(paths: &[PathBuf]) -> Result<Vec<PathBuf>, InputError> {
    let mut out = Vec::new();
    for p in paths {
        if p.is_dir() && !p.join("metadata.yaml").exists() {
            let mut files: Vec<PathBuf> = std::fs::read_dir(p)
                .map_err(|e| InputError::File {
                    path: p.display().to_string(),
                    msg: e.to_string(),
                })?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|f| f.is_file())
                .collect();
            files.sort();
            if files.is_empty() {
                return Err(InputError::File {
                    path: p.display().to_string(),
                    msg: "folder holds no recordings".into(),
                });
            }
            out.extend(files);
        } else {
            out.push(p.clone());
        }
    }
    Ok(out)
}

/// Settings of an offline fit.
#[derive(Clone, Debug)]
pub struct FitOptions {
    /// Reading and cleaning of every recording.
    pub prepare: PrepareOptions,
    /// Controller period: recordings are resampled to it [s].
    pub dt: f64,
    /// Goal pose of every recording, or each segment's last pose.
    pub goal: Goal,
    /// Critic features.
    pub features: Features,
    /// Running-cost weights (diag R).
    pub weights: [f64; CHI],
    /// Discount factor of the TD target.
    pub gamma: f64,
    /// Ridge toward the previous sweep, relative to the mean feature energy.
    pub ridge: f64,
    /// Most value-iteration sweeps.
    pub max_sweeps: usize,
}

/// A fitted critic as written by `mpcrl critic fit`: the fit and what it was fitted on.
#[derive(Clone, Debug, Serialize)]
pub struct FittedCritic {
    /// The fit (features, weights ϑ, discount, sweeps, TD residual).
    #[serde(flatten)]
    pub fit: OfflineFit,
    /// Running-cost weights used.
    pub weights: [f64; CHI],
    /// Controller period the recordings were resampled to [s].
    pub dt: f64,
    /// Source of every recording, in input order.
    pub sources: Vec<String>,
    /// Where the actions came from (sorted, without repeats).
    pub actions_from: Vec<String>,
}

/// Why an offline fit produced no critic.
#[derive(Debug, thiserror::Error)]
pub enum FitError {
    /// A recording could not be read.
    #[error(transparent)]
    Input(#[from] InputError),
    /// The least-squares fit failed.
    #[error(
        "the critic fit failed (no transitions, or a singular or diverging least-squares problem)"
    )]
    Failed,
    /// Fewer transitions than the critic has weights: the fit would be the ridge's, not the data's.
    #[error(
        "the recordings give {got} transition(s), but a critic of {need} weights needs at least {need} (about one per resampled sample)"
    )]
    TooFew {
        /// Transitions found.
        got: usize,
        /// Weights of the critic.
        need: usize,
    },
}

/// Fits the critic on the transitions of every recording in `paths` (see [`expand`]); calls
/// `before_each` before reading each recording (for progress).
pub fn fit(
    paths: &[PathBuf],
    opts: &FitOptions,
    mut before_each: impl FnMut(&Path),
) -> Result<FittedCritic, FitError> {
    let mut all = Vec::new();
    let (mut sources, mut from) = (Vec::new(), Vec::new());
    for path in paths {
        before_each(path);
        let prep = prepare(path, &opts.prepare, opts.dt)?;
        for seg in &prep.segments {
            let goal = match opts.goal {
                Goal::Final => seg.pose(seg.len() - 1),
                Goal::Pose(g) => g,
            };
            let (t, how) = transitions(seg, goal);
            all.extend(t);
            from.push(how.to_string());
        }
        sources.push(prep.raw.source.clone());
    }
    if all.len() < opts.features.len() {
        return Err(FitError::TooFew {
            got: all.len(),
            need: opts.features.len(),
        });
    }
    let fit = fit_offline(
        &all,
        opts.features,
        &opts.weights,
        opts.gamma,
        opts.ridge,
        opts.max_sweeps,
    )
    .ok_or(FitError::Failed)?;
    from.sort();
    from.dedup();
    Ok(FittedCritic {
        fit,
        weights: opts.weights,
        dt: opts.dt,
        sources,
        actions_from: from,
    })
}

/// The transitions of one logged trajectory, in the frame of `goal`: χⱼ = [state, action] with
/// the action from [`crate::dataset::actions_of`]; samples whose action is unknown are left out
/// (and end the transition before them). Returns the transitions and where the actions came from.
pub fn transitions(
    tr: &crate::dataset::Trajectory,
    goal: crate::model::Pose,
) -> (Vec<Transition>, &'static str) {
    let (acts, how) = crate::dataset::actions_of(tr);
    let chis: Vec<Option<[f64; CHI]>> = (0..tr.len())
        .map(|k| {
            let s = crate::model::to_goal_frame(tr.pose(k), goal);
            let u = acts[k];
            (u[0].is_finite() && u[1].is_finite()).then_some([s[0], s[1], s[2], u[0], u[1]])
        })
        .collect();
    let mut out = Vec::with_capacity(chis.len());
    for k in 0..chis.len() {
        if let Some(chi) = chis[k] {
            out.push(Transition {
                chi,
                next: chis.get(k + 1).copied().flatten(),
            });
        }
    }
    (out, how)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A recording's transitions in the goal frame, by hand: χ = [state, logged command]; a
    /// sample without a whole command is left out and ends the transition before it, and the
    /// last sample is terminal.
    #[test]
    fn transitions_of_a_recording_by_hand() {
        let tr = crate::dataset::Trajectory {
            source: "by hand".into(),
            t: vec![0.0, 0.1, 0.2, 0.3],
            x: vec![2.0, 2.1, 2.2, 2.3],
            y: vec![1.0, 1.0, 1.0, 1.0],
            yaw: vec![0.0, 0.0, 0.0, 0.5],
            twist: None,
            cmd: Some(vec![
                [0.1, 0.2],
                [0.15, 0.25],
                // half a command is none
                [f64::NAN, 0.25],
                [0.3, 0.4],
            ]),
            heading_derived: false,
            twist_all_zero: false,
        };
        // the goal at (1, 1) facing +x: states shift by (−1, −1)
        let (trs, how) = transitions(&tr, [1.0, 1.0, 0.0]);
        assert_eq!(how, "logged command");
        let chis: Vec<[f64; CHI]> = vec![
            [1.0, 0.0, 0.0, 0.1, 0.2],
            [1.1, 0.0, 0.0, 0.15, 0.25],
            [1.3, 0.0, 0.5, 0.3, 0.4],
        ];
        assert_eq!(trs.len(), 3);
        let close =
            |a: &[f64; CHI], b: &[f64; CHI]| a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-12);
        assert!(close(&trs[0].chi, &chis[0]) && close(&trs[0].next.unwrap(), &chis[1]));
        assert!(close(&trs[1].chi, &chis[1]) && trs[1].next.is_none());
        assert!(close(&trs[2].chi, &chis[2]) && trs[2].next.is_none());
    }
}
