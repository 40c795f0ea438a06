//! The checks of an experiment file, before anything is planned: fields, the plant, the plan's
//! size, duplicates, the backends' settings, the replay section and every planned episode.

use std::path::Path;

use mpcrl_solvers::{make_backend, BackendSettings};

use super::{sources, ExperimentConfig, MAX_EPISODES, MAX_RUN_STEPS};
use crate::actor::Controller;
use crate::input::InputError;

impl ExperimentConfig {
    /// Checks the whole experiment before anything is planned: fields, duplicates, the plan's
    /// size, and every planned episode as an episode would be checked.
    pub fn check(&self, origin: &str) -> Result<(), InputError> {
        let err = |f: &str, m: &str| Err::<(), _>(InputError::field(origin, f, m));
        if self.name.is_empty() || self.name.contains(['/', '\\']) || self.name.starts_with('.') {
            return err("name", "must be a plain folder name");
        }
        for (f, empty) in [
            ("controllers", self.controllers.is_empty()),
            ("backends", self.backends.is_empty()),
            ("horizons_s", self.horizons_s.is_empty()),
            ("starts", self.starts.is_empty()),
        ] {
            if empty {
                return err(f, "must not be empty");
            }
        }
        if self.runs == 0 {
            return err("runs", "must be at least 1");
        }
        self.check_plant(origin)?;
        let episodes = self.planned_episodes(origin)?;
        self.check_duplicates(origin)?;
        // the prediction step is a whole number of control periods (rcognita: 6 · dt)
        let periods = self.pred_step / self.dt;
        if !(periods.is_finite()
            && periods >= 1.0
            && (periods - periods.round()).abs() <= 1e-9 * periods)
        {
            return Err(InputError::field(
                origin,
                "pred_step",
                format!(
                    "{} s is not a whole multiple of the control period dt = {} s",
                    self.pred_step, self.dt
                ),
            ));
        }
        if let Some(k) = self
            .sources
            .keys()
            .find(|k| !sources::SETTINGS.contains(&k.as_str()))
        {
            return Err(InputError::field(
                origin,
                format!("sources.{k}"),
                "names no setting of an experiment",
            ));
        }
        if let Some(b) = self
            .pretrained_backends
            .iter()
            .find(|b| !self.backends.contains(b))
        {
            return Err(InputError::field(
                origin,
                "pretrained_backends",
                format!("`{b}` is not among `backends`"),
            ));
        }
        for (&kind, table) in &self.backend {
            let field = format!("backend.{kind}");
            let s = BackendSettings::with_overrides(kind, table)
                .map_err(|e| InputError::field(origin, &field, e))?;
            make_backend(&s).map_err(|e| InputError::field(origin, &field, e.to_string()))?;
        }
        self.check_replay(origin)?;
        self.check_episodes(origin, episodes)
    }

    /// Exactly one of `actuator_lag` and `[plant]`, the plant's values in range.
    fn check_plant(&self, origin: &str) -> Result<(), InputError> {
        let err = |f: &str, m: &str| Err::<(), _>(InputError::field(origin, f, m));
        if let Some(d) = &self.plant_draws {
            if self.actuator_lag.is_some() || self.plant.is_some() {
                return err(
                    "plant_draws",
                    "draws each run's actuator: give neither actuator_lag nor a [plant] table",
                );
            }
            d.load()?;
            return Ok(());
        }
        match (&self.actuator_lag, &self.plant) {
            (None, None) => {
                return err(
                    "actuator_lag",
                    "missing: give actuator_lag (the default model plant) or a [plant] table",
                )
            }
            (Some(_), Some(_)) => {
                return err(
                    "actuator_lag",
                    "a [plant] table names the lags (plant.lag_s): give one or the other",
                )
            }
            (None, Some(p)) => p
                .actuator()
                .check()
                .map_err(|(f, m)| InputError::field(origin, format!("plant.{f}"), m))?,
            (Some(_), None) => {}
        }
        Ok(())
    }

    /// The plan's size (episodes), within [`MAX_EPISODES`].
    fn planned_episodes(&self, origin: &str) -> Result<f64, InputError> {
        let err = |f: &str, m: &str| Err::<f64, _>(InputError::field(origin, f, m));
        // the plan's size, before anything is planned or compared: exactly what `plan` makes
        // (every controller × backend × horizon × start × run, plus, for the critic actors on
        // each pre-trained backend, a warm-up per horizon and start and the pre-trained runs)
        let (h, st, r) = (
            self.horizons_s.len() as f64,
            self.starts.len() as f64,
            self.runs as f64,
        );
        let critics = self.controllers.iter().filter(|c| c.uses_critic()).count() as f64;
        let pre = self.pretrained_backends.len() as f64;
        let chain = match self.learning_episodes {
            None => 1.0,
            Some(k) if (2..=1000).contains(&k) => k as f64,
            Some(k) => {
                return err(
                    "learning_episodes",
                    &format!("must lie in 2 ..= 1000 episodes, got {k}"),
                )
            }
        };
        let episodes =
            self.controllers.len() as f64 * self.backends.len() as f64 * h * st * r * chain
                + critics * pre * h * st * (1.0 + r);
        if episodes > MAX_EPISODES as f64 {
            return err(
                "runs",
                &format!("the plan has {episodes:.0} episodes, above the limit of {MAX_EPISODES}"),
            );
        }
        Ok(episodes)
    }

    /// No controller, backend, horizon or start listed twice, no two horizons in one
    /// millisecond.
    fn check_duplicates(&self, origin: &str) -> Result<(), InputError> {
        let err = |f: &str, m: &str| Err::<(), _>(InputError::field(origin, f, m));
        if let Some(x) = twice(&self.controllers) {
            return err("controllers", &format!("lists {} twice", x.name()));
        }
        if let Some(x) = twice(&self.backends) {
            return err("backends", &format!("lists {x} twice"));
        }
        if let Some(x) = twice(&self.pretrained_backends) {
            return err("pretrained_backends", &format!("lists {x} twice"));
        }
        if let Some(x) = twice_sorted(&self.horizons_s, |h| h.to_bits()) {
            return err("horizons_s", &format!("lists {x} s twice"));
        }
        self.check_starts(origin)?;
        // horizons are keyed by whole milliseconds (episode ids, groups): each must have its own
        if let Some(h) = self.horizons_s.iter().find(|h| !(**h > 0.0 && **h <= 1e6)) {
            return err("horizons_s", &format!("{h} s is outside (0, 10^6] s"));
        }
        if let Some(h) = twice_sorted(&self.horizons_s, |&h| super::horizon_ms(h)) {
            return err(
                "horizons_s",
                &format!(
                    "two horizons round to the same {} ms as {h} s (horizons are told apart by whole milliseconds)",
                    super::horizon_ms(h)
                ),
            );
        }
        Ok(())
    }

    /// Every start a finite pose, named by its index (`starts[k]`), and no pose twice: starts
    /// are compared as poses, ±0 equal and headings modulo 2π (π and −π are one heading), since
    /// the same pose twice would be counted twice by the intervals.
    fn check_starts(&self, origin: &str) -> Result<(), InputError> {
        let mut seen: Vec<[u64; 3]> = Vec::with_capacity(self.starts.len());
        for (k, s) in self.starts.iter().enumerate() {
            let p = crate::problem::pose(origin, &format!("starts[{k}]"), Some(s))?;
            let key = pose_key(p);
            if let Some(j) = seen.iter().position(|q| *q == key) {
                return Err(InputError::field(
                    origin,
                    format!("starts[{k}]"),
                    format!(
                        "{s:?} is the same pose as starts[{j}] {:?} (poses are compared with ±0 equal and headings modulo 2π)",
                        self.starts[j]
                    ),
                ));
            }
            seen.push(key);
        }
        Ok(())
    }

    /// The replay section's settings.
    fn check_replay(&self, origin: &str) -> Result<(), InputError> {
        let err = |f: &str, m: &str| Err::<(), _>(InputError::field(origin, f, m));
        // the replay runs after every episode: its settings are checked before the first
        if let Some(r) = &self.replay {
            if r.controllers.is_empty() || r.horizons_s.is_empty() {
                return err("replay", "controllers and horizons_s must not be empty");
            }
            if let Some(x) = twice(&r.controllers) {
                return err("replay.controllers", &format!("lists {} twice", x.name()));
            }
            if let Some(x) = twice_sorted(&r.horizons_s, |h| h.to_bits()) {
                return err("replay.horizons_s", &format!("lists {x} s twice"));
            }
            for &h in &r.horizons_s {
                crate::problem::horizon_steps(origin, None, Some(h), self.pred_step)
                    .map_err(|e| InputError::field(origin, "replay.horizons_s", e.to_string()))?;
            }
            if let Some(g) = &r.goal {
                crate::problem::pose(origin, "replay.goal", Some(g))?;
            }
            let path = Path::new(&r.dataset);
            if crate::dataset::embedded(path).is_none() && !path.is_dir() {
                crate::input::check_recording(path)
                    .map_err(|e| InputError::field(origin, "replay.dataset", e.to_string()))?;
            }
        }
        Ok(())
    }

    /// Every planned episode validates as an episode would, and the run's kept steps stay
    /// within [`MAX_RUN_STEPS`].
    fn check_episodes(&self, origin: &str, episodes: f64) -> Result<(), InputError> {
        let err = |f: &str, m: &str| Err::<(), _>(InputError::field(origin, f, m));
        let mut steps = 0;
        for (i, _) in self.starts.iter().enumerate() {
            for &h in &self.horizons_s {
                let e = self
                    .episode_raw(Controller::Mpc, self.backends[0], h, i, 0)
                    .validate(origin)?;
                crate::episode::check_kept_steps(e.steps, e.dt)
                    .map_err(|m| InputError::field(origin, "duration", m))?;
                steps = e.steps;
            }
        }
        // a run keeps every episode's records until its report is written
        let kept = episodes * steps as f64;
        if kept > MAX_RUN_STEPS as f64 {
            return err(
                "duration",
                &format!(
                    "{episodes:.0} episodes of {steps} steps keep {kept:.0} steps in memory, above the limit of {MAX_RUN_STEPS}"
                ),
            );
        }
        Ok(())
    }
}

// a value listed twice would run (and count) its episodes twice
fn twice<T: PartialEq + std::fmt::Debug>(v: &[T]) -> Option<&T> {
    v.iter()
        .enumerate()
        .find(|(i, x)| v[..*i].contains(x))
        .map(|(_, x)| x)
}
/// The first value listed twice, found by sorting (long lists stay fast).
fn twice_sorted<T: Clone, K: Ord>(v: &[T], key: impl Fn(&T) -> K) -> Option<T> {
    let mut idx: Vec<usize> = (0..v.len()).collect();
    idx.sort_by_key(|&i| key(&v[i]));
    idx.windows(2)
        .find(|w| key(&v[w[0]]) == key(&v[w[1]]))
        .map(|w| v[w[0]].clone())
}

/// A pose as a comparable key: −0 as +0, the heading taken modulo 2π.
pub(crate) fn pose_key(p: crate::model::Pose) -> [u64; 3] {
    let h = p[2].rem_euclid(std::f64::consts::TAU);
    // a heading a hair below 2π rounds to 2π itself: that is heading 0
    let h = if h >= std::f64::consts::TAU { 0.0 } else { h };
    [p[0] + 0.0, p[1] + 0.0, h + 0.0].map(f64::to_bits)
}
