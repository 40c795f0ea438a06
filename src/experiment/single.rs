//! One episode as a run's report set: `mpcrl episode --out` (the model plant) and `mpcrl drive`
//! (a live robot) write the files a one-episode `mpcrl run` writes, `episodes/<id>.json`
//! included, so that `mpcrl report summarize | compare | open` read a live run and the model
//! plant's run of the same settings alike.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use crate::config::{ExperimentConfig, PlantSection};
use crate::environment::{FileDigest, Provenance};
use crate::episode::{EpisodeConfig, EpisodeResult};
use crate::error::HarnessError;
use crate::output::WrittenReport;
use crate::report::manifest;
use crate::results::{CriticMode, EpisodeFile, LiveSummary, RunCounts, RunData};

/// The one-episode experiment named `name` of `cfg`: its controller, backend, horizon and start,
/// one run with its seed. Planning it gives `cfg` back, but for `deadline_fallback`, which is a
/// drive's and no experiment's setting.
pub fn experiment_of(cfg: &EpisodeConfig, name: &str) -> ExperimentConfig {
    let backend = cfg
        .backend_settings
        .as_ref()
        .and_then(|s| match serde_json::to_value(s) {
            Ok(serde_json::Value::Object(mut m)) => {
                m.remove("backend");
                Some(BTreeMap::from([(cfg.backend, m)]))
            }
            _ => None,
        })
        .unwrap_or_default();
    ExperimentConfig {
        name: name.to_string(),
        controllers: vec![cfg.controller],
        backends: vec![cfg.backend],
        horizons_s: vec![cfg.horizon_steps as f64 * cfg.pred_step],
        pred_step: cfg.pred_step,
        dt: cfg.dt,
        duration: cfg.duration,
        goal: cfg.goal.to_vec(),
        starts: vec![cfg.start.to_vec()],
        runs: 1,
        seed: cfg.seed,
        noise_std: cfg.noise_std.to_vec(),
        actuator_lag: cfg.plant.is_none().then_some(cfg.actuator_lag),
        plant: cfg.plant.map(|a| PlantSection {
            delay_s: a.delay_s,
            lag_s: a.lag_s,
            gain: a.gain,
            source: None,
        }),
        plant_draws: None,
        weights: cfg.weights.to_vec(),
        gamma: cfg.gamma,
        profile: cfg.profile,
        critic_buffer: cfg.critic_buffer,
        critic_features: cfg.critic_features,
        critic_ridge: cfg.critic_ridge,
        critic_period: Some(cfg.critic_period),
        critic_init: Some(cfg.critic_init),
        critic_bounds: cfg.critic_bounds.map(|b| b.to_vec()),
        critic_file: cfg.critic_file.clone(),
        pretrained_backends: Vec::new(),
        critic_frozen: cfg.critic_frozen.then_some(true),
        critic_init_scale: (cfg.critic_init_scale != 1.0).then_some(cfg.critic_init_scale),
        critic_pairing: Some(cfg.critic_pairing),
        learning_episodes: None,
        probe_every: 0,
        backend,
        replay: None,
        baseline: None,
        deadline: cfg.deadline_s,
        critic_max_weight: Some(cfg.critic_max_weight),
        faults: cfg.faults.clone(),
        stationarity_tol: Some(cfg.stationarity_tol),
        sources: Default::default(),
    }
}

/// Writes the report set of one finished episode into `out` for the command `command`:
/// `episodes/<id>.json` (sealed as a run's episode files are) and the files of
/// [`crate::output::write_report_set`], the manifest listing `extra` too (files the command
/// wrote into `out` before). `input` is the digest of the settings file, when one was read.
/// The report is that of the one-episode experiment [`experiment_of`] named `name`, with the
/// `live` link and timings of a drive.
pub fn write_set(
    out: &Path,
    name: &str,
    command: &str,
    result: EpisodeResult,
    live: Option<LiveSummary>,
    input: Option<FileDigest>,
    extra: &[PathBuf],
) -> Result<WrittenReport, HarnessError> {
    let c = experiment_of(&result.config, name);
    c.check(&format!("the {command}'s settings"))?;
    let mode = if result.config.controller.uses_critic() {
        CriticMode::Online
    } else {
        CriticMode::None
    };
    let horizon_s = c.horizons_s[0];
    let id = super::plan::Slot {
        controller: result.config.controller,
        backend: result.config.backend,
        h: horizon_s,
        start: 0,
        run: 0,
        mode,
        episode: 0,
    }
    .id();
    let mut file = EpisodeFile {
        id: id.clone(),
        start: 0,
        run: 0,
        horizon_s,
        mode,
        episode: 0,
        result,
        experiment_sha256: None,
        sha256: None,
    };
    file.seal(input.as_ref().map(|d| d.sha256.as_str()));
    // an episode whose figures cannot be true is never reported
    file.check().map_err(|msg| HarnessError::Internal {
        what: format!("the {command}'s episode"),
        msg,
    })?;
    manifest::begin(out, command).map_err(|e| HarnessError::io(out.display(), e))?;
    let dir = out.join("episodes");
    std::fs::create_dir_all(&dir).map_err(|e| HarnessError::io(dir.display(), e))?;
    let path = dir.join(format!("{id}.json"));
    let text = serde_json::to_vec(&file).map_err(|e| HarnessError::Internal {
        what: path.display().to_string(),
        msg: e.to_string(),
    })?;
    crate::io::write_atomic(&path, &text).map_err(|e| HarnessError::io(path.display(), e))?;
    let data = RunData {
        config: c,
        episodes: vec![file],
        probes: BTreeMap::new(),
        replays: Vec::new(),
        accuracy: Vec::new(),
        provenance: Provenance {
            experiment: input,
            datasets: Vec::new(),
            problems: Vec::new(),
        },
        counts: RunCounts {
            total: 1,
            computed: 1,
            reused: 0,
        },
        live,
    };
    let mut files = vec![path];
    files.extend(extra.iter().cloned());
    crate::output::write_report_set(&data, out, 1, None, command, &files)
        .map_err(|e| HarnessError::io(out.display(), e))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::episode::RawEpisode;

    /// Planning the one-episode experiment of a configuration gives that configuration back.
    #[test]
    fn the_experiment_of_an_episode_plans_that_episode() {
        let mpc = RawEpisode {
            controller: Some(crate::actor::Controller::Mpc),
            backend: Some(mpcrl_solvers::BackendKind::SQP),
            horizon: Some(1.2),
            ..RawEpisode::default()
        };
        let raws = [
            mpc.clone(),
            RawEpisode {
                controller: Some(crate::actor::Controller::Rql),
                horizon: Some(0.5),
                start: Some(vec![2.0, -2.0, 1.5]),
                actuator_lag: Some(0.05),
                seed: Some(7),
                noise_std: Some(vec![0.01, 0.02]),
                deadline: Some(0.05),
                critic_frozen: Some(true),
                ..mpc.clone()
            },
            RawEpisode {
                controller: Some(crate::actor::Controller::Sql),
                backend: Some(mpcrl_solvers::BackendKind::LBFGS),
                pred_step: Some(0.2),
                plant: Some(crate::plant::Actuator {
                    delay_s: 0.03,
                    lag_s: [0.1, 0.2],
                    gain: [0.9, 1.1],
                }),
                horizon: Some(0.6),
                ..mpc.clone()
            },
        ];
        for raw in raws {
            let cfg = raw.validate("test").unwrap();
            let c = experiment_of(&cfg, "drive");
            c.check("test").unwrap();
            let (p1, p2) = super::super::plan(&c, "test").unwrap();
            assert_eq!(p1.len(), 1);
            assert!(p2.is_empty());
            let mut planned = p1[0].cfg.clone();
            // an experiment's episodes always carry their backend's settings
            assert_eq!(
                planned.backend_settings,
                Some(mpcrl_solvers::BackendSettings::default_for(cfg.backend))
            );
            planned.backend_settings = None;
            assert_eq!(planned, cfg);
        }
    }
}
