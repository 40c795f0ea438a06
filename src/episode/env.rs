//! The rules of the Python environments (`mpcrl/TurtleBot3-v0`, `mpcrl/TurtleBot3Replay-v0`),
//! kept here so that the environments check what the CLI checks, with the same validators:
//! goals, starts and weights as an episode file's ([`crate::problem::pose`],
//! [`crate::problem::weights`]), actions as finite numbers inside the profile's box, the
//! observation bound an episode cannot leave, and a logged recording stepped as an environment
//! whose end is `truncated` and past whose end no step is taken.

use std::path::Path;

use super::EpisodeConfig;
use crate::cost::{chi, running_cost, CHI};
use crate::input::InputError;
use crate::model::{to_goal_frame, Pose, Profile};
use crate::plant::{ModelPlant, Plant};

/// One step of [`Env`]: the observation after it, reward = −ρ(state, action)·δ from the true state
/// before it, whether the true state after it is within the stabilisation tolerances, whether
/// the episode's duration is reached, the true state after it and the physical action applied.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Transition {
    /// The observed pose after the step, goal frame.
    pub obs: Pose,
    /// −ρ·δ.
    pub reward: f64,
    /// Within the stabilisation tolerances after the step.
    pub terminated: bool,
    /// The episode's duration reached.
    pub truncated: bool,
    /// The true pose after the step, goal frame.
    pub state: Pose,
    /// The physical action [v, ω].
    pub action: [f64; 2],
}

/// An episode's plant as an environment, in the goal frame: the one the episode loop steps
/// ([`crate::episode::run_on`], any plant) and the core of `TurtleBot3-v0` and its vector form
/// (the model plant: the exact unicycle step with the episode's actuator and seeded noise),
/// rewarded with the episode's running cost; no step past the episode's duration.
pub struct Env<P: Plant = ModelPlant> {
    cfg: EpisodeConfig,
    plant: P,
    k: usize,
}

impl Env<ModelPlant> {
    /// The model plant at the start of an episode of `cfg`.
    pub fn new(cfg: EpisodeConfig) -> Self {
        let plant = ModelPlant::with_actuator(cfg.start, cfg.noise_std, cfg.actuator(), cfg.seed);
        Env { cfg, plant, k: 0 }
    }
}

impl<P: Plant> Env<P> {
    /// `plant` at the start of an episode of `cfg`.
    pub fn on(cfg: EpisodeConfig, plant: P) -> Self {
        Env { cfg, plant, k: 0 }
    }

    /// Applies the runner's `action` (inside the profile's box by construction) for one control
    /// period; the plant's failure, if it reports one, as its message.
    pub fn apply(&mut self, action: [f64; 2]) -> Result<(), String> {
        self.plant.apply(action, self.cfg.dt);
        self.k += 1;
        self.plant.fault().map_or(Ok(()), Err)
    }

    /// The settings.
    pub fn config(&self) -> &EpisodeConfig {
        &self.cfg
    }

    /// The observed pose in the goal frame (noisy when the settings ask for noise; each call
    /// draws), its heading held in [−π, π] against round-off (the observation space's closed
    /// ends).
    pub fn observe(&mut self) -> Pose {
        let mut o = to_goal_frame(self.plant.observe(), self.cfg.goal);
        o[2] = o[2].clamp(-std::f64::consts::PI, std::f64::consts::PI);
        o
    }

    /// The true pose in the goal frame.
    pub fn state(&self) -> Pose {
        to_goal_frame(self.plant.pose(), self.cfg.goal)
    }

    /// Whether the episode's duration is reached (a step would be refused).
    pub fn finished(&self) -> bool {
        self.k >= self.cfg.steps
    }

    /// Applies `action` for one control period ([`check_action`] first: an action that fails
    /// never reaches the plant); `origin` names the environment in errors.
    pub fn step(
        &mut self,
        origin: &str,
        action: &[f64],
        normalized: bool,
    ) -> Result<Transition, InputError> {
        let u = check_action(origin, action, self.cfg.profile, normalized)?;
        if self.finished() {
            return Err(InputError::File {
                path: origin.to_string(),
                msg: "step: the episode's duration is reached (the last step returned \
                      truncated): call reset()"
                    .into(),
            });
        }
        let truth = self.state();
        let rho = running_cost(&self.cfg.weights, &chi(truth, u));
        self.plant.apply(u, self.cfg.dt);
        self.k += 1;
        let state = self.state();
        Ok(Transition {
            obs: self.observe(),
            reward: -rho * self.cfg.dt,
            terminated: crate::episode::within_tolerance(&state),
            truncated: self.k >= self.cfg.steps,
            state,
            action: u,
        })
    }
}

/// How far from the goal [m] an episode of `cfg` can get: the start's distance, plus the
/// profile's top speed over the duration, plus six standard deviations of the position noise,
/// plus 1 m. The observation space of `TurtleBot3-v0` spans it.
pub fn reach(cfg: &EpisodeConfig) -> f64 {
    let local = to_goal_frame(cfg.start, cfg.goal);
    local[0].hypot(local[1])
        + cfg.profile.limits().v_max * cfg.duration
        + 6.0 * cfg.noise_std[0]
        + 1.0
}

/// Checks that an episode of `cfg` (a reset's start and goal) stays within the observation
/// bound `bound` of an environment made earlier; the error names `origin` and says why.
pub fn check_reach(origin: &str, cfg: &EpisodeConfig, bound: f64) -> Result<(), InputError> {
    let r = reach(cfg);
    if r > bound {
        return Err(InputError::field(
            origin,
            "options",
            format!(
                "the start {:?} is {:.3} m from the goal {:?}: an episode from it reaches {r:.3} m, \
                 beyond this environment's observation space (±{bound:.3} m, from the settings at \
                 make()); make the environment with this start and goal",
                cfg.start,
                {
                    let l = to_goal_frame(cfg.start, cfg.goal);
                    l[0].hypot(l[1])
                },
                cfg.goal
            ),
        ));
    }
    Ok(())
}

/// Checks an action: two finite numbers, inside the box [−1, 1]² when `normalized` (then scaled
/// by the profile's limits), else inside the profile's box ±(v_max, ω_max). Returns the physical
/// action; the error names `action` or `action[i]`, so nothing out of bounds reaches a plant.
pub fn check_action(
    origin: &str,
    a: &[f64],
    profile: Profile,
    normalized: bool,
) -> Result<[f64; 2], InputError> {
    if a.len() != 2 {
        return Err(InputError::field(
            origin,
            "action",
            format!("has {} values, expected 2 (v, ω)", a.len()),
        ));
    }
    if let Some(i) = a.iter().position(|x| !x.is_finite()) {
        return Err(InputError::field(
            origin,
            format!("action[{i}]"),
            format!("is not a finite number ({})", a[i]),
        ));
    }
    let lim = profile.limits();
    let bounds = [lim.v_max, lim.omega_max];
    let u = if normalized {
        if let Some(i) = a.iter().position(|x| x.abs() > 1.0) {
            return Err(InputError::field(
                origin,
                format!("action[{i}]"),
                format!(
                    "{} is outside the normalised box [-1, 1]",
                    crate::escape::number(a[i])
                ),
            ));
        }
        [a[0] * bounds[0], a[1] * bounds[1]]
    } else {
        [a[0], a[1]]
    };
    for (i, (x, m)) in u.iter().zip(bounds).enumerate() {
        if x.abs() > m {
            return Err(InputError::field(
                origin,
                format!("action[{i}]"),
                format!(
                    "{} is outside the profile's limits ±{m}",
                    crate::escape::number(*x)
                ),
            ));
        }
    }
    Ok(u)
}

/// The settings of a replay environment, checked as an episode file's are.
#[derive(Clone, Debug, PartialEq)]
pub struct ReplaySettings {
    /// The goal pose the logged poses are seen from.
    pub goal: Pose,
    /// The running cost's diagonal weights (finite, ≥ 0).
    pub weights: [f64; CHI],
    /// The control period the log is resampled to [s].
    pub dt: f64,
    /// The robot profile whose limits bound the actions.
    pub profile: Profile,
}

impl ReplaySettings {
    /// Validates the settings; errors name `origin` and the field (`goal`, `weights[i]`, `dt`,
    /// `profile`).
    pub fn validate(
        origin: &str,
        goal: &[f64],
        weights: &[f64],
        dt: f64,
        profile: &str,
    ) -> Result<Self, InputError> {
        let goal = crate::problem::pose(origin, "goal", Some(goal))?;
        let weights = crate::problem::weights(origin, "weights", Some(weights))?;
        let dt = crate::input::positive(origin, "dt", Some(dt))?;
        let profile = profile
            .parse()
            .map_err(|e: String| InputError::field(origin, "profile", e))?;
        Ok(ReplaySettings {
            goal,
            weights,
            dt,
            profile,
        })
    }
}

/// What a replay step returns.
#[derive(Clone, Debug, PartialEq)]
pub struct ReplayStep {
    /// The next logged pose in the goal frame.
    pub obs: Pose,
    /// −ρ(χ)·δ of the logged pose before the step and the given action.
    pub reward: f64,
    /// Whether the log has ended: the observation is its last pose.
    pub truncated: bool,
    /// The time of the pose before the step [s].
    pub t: f64,
    /// What the robot was commanded there.
    pub logged_action: [f64; 2],
}

/// A logged recording resampled to the control period, stepped as an environment: the
/// observation is the next logged pose whatever the action (for offline RL).
#[derive(Clone, Debug)]
pub struct Replay {
    /// The checked settings.
    pub settings: ReplaySettings,
    /// Times of the resampled poses [s].
    pub t: Vec<f64>,
    /// The logged poses in the goal frame (heading in [−π, π]).
    pub poses: Vec<Pose>,
    /// The logged actions (the command, else the twist, else differenced poses).
    pub logged: Vec<[f64; 2]>,
    /// Where the actions came from.
    pub action_source: String,
    k: usize,
}

impl Replay {
    /// The first segment of the recording at `path` resampled to the settings' period; at
    /// least two samples, else an error naming the file.
    pub fn load(path: &Path, settings: ReplaySettings) -> Result<Self, InputError> {
        let prepared = crate::dataset::prepare(path, &Default::default(), settings.dt)?;
        let short = || InputError::File {
            path: path.display().to_string(),
            msg: format!(
                "fewer than two samples at dt = {} s: nothing to step through",
                settings.dt
            ),
        };
        let tr = prepared.segments.into_iter().next().ok_or_else(short)?;
        if tr.len() < 2 {
            return Err(short());
        }
        let (logged, source) = crate::dataset::actions_of(&tr);
        let poses = (0..tr.len())
            .map(|i| to_goal_frame([tr.x[i], tr.y[i], tr.yaw[i]], settings.goal))
            .collect();
        Ok(Replay {
            settings,
            t: tr.t,
            poses,
            logged,
            action_source: source.to_string(),
            k: 0,
        })
    }

    /// Back to the log's first pose.
    pub fn reset(&mut self) -> Pose {
        self.k = 0;
        self.poses[0]
    }

    /// Whether the log has ended (the last step returned `truncated`).
    pub fn ended(&self) -> bool {
        self.k + 1 >= self.poses.len()
    }

    /// One step with `action` (physical, checked by [`check_action`]); past the end of the log
    /// an error that says to reset, never an index out of range.
    pub fn step(&mut self, action: &[f64]) -> Result<ReplayStep, InputError> {
        let u = check_action("TurtleBot3Replay-v0", action, self.settings.profile, false)?;
        if self.ended() {
            return Err(InputError::field(
                "TurtleBot3Replay-v0",
                "step",
                "the log has ended (the last step returned truncated): call reset()",
            ));
        }
        let k = self.k;
        let reward =
            -running_cost(&self.settings.weights, &chi(self.poses[k], u)) * self.settings.dt;
        self.k += 1;
        Ok(ReplayStep {
            obs: self.poses[self.k],
            reward,
            truncated: self.ended(),
            t: self.t[k],
            logged_action: self.logged[k],
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn actions_are_refused_by_name_outside_their_box() {
        let p = Profile::Paper;
        assert_eq!(
            check_action("e", &[1.0, -1.0], p, true).unwrap(),
            [0.22, -2.48]
        );
        for (a, n, needle) in [
            (vec![0.1], false, "has 1 values"),
            (vec![f64::NAN, 0.0], false, "action[0]"),
            (vec![0.0, 1.5], true, "normalised box"),
            (vec![0.3, 0.0], false, "±0.22"),
        ] {
            let e = check_action("e", &a, p, n).unwrap_err().to_string();
            assert!(e.contains(needle), "{a:?}: {e}");
        }
    }

    #[test]
    fn replay_settings_are_checked_as_an_episode_files() {
        for (g, w, dt, prof, needle) in [
            (
                vec![0.0, f64::NAN, 0.0],
                vec![1.0; 5],
                0.1,
                "paper",
                "goal[1]",
            ),
            (
                vec![0.0; 3],
                vec![1.0, -1.0, 1.0, 0.0, 0.0],
                0.1,
                "paper",
                "weights[1]",
            ),
            (vec![0.0; 3], vec![1.0, 1.0], 0.1, "paper", "weights"),
            (vec![0.0; 3], vec![1.0; 5], -0.1, "paper", "dt"),
            (vec![0.0; 3], vec![1.0; 5], 0.1, "nope", "profile"),
        ] {
            let e = ReplaySettings::validate("r", &g, &w, dt, prof)
                .unwrap_err()
                .to_string();
            assert!(e.contains(needle), "{e}");
        }
    }

    #[test]
    fn a_replay_ends_in_truncated_and_refuses_a_step_past_its_end() {
        let set = ReplaySettings::validate("r", &[0.0; 3], &[1.0; 5], 0.1, "paper").unwrap();
        let mut r = Replay::load(Path::new("default"), set).unwrap();
        let n = r.poses.len();
        assert!(n > 10);
        assert_eq!(r.reset(), r.poses[0]);
        for k in 0..n - 1 {
            let s = r.step(&[0.0, 0.0]).unwrap();
            assert_eq!(s.truncated, k == n - 2, "step {k} of {n}");
            assert_eq!(s.obs, r.poses[k + 1]);
            let p = r.poses[k];
            assert_eq!(s.reward, -(p[0] * p[0] + p[1] * p[1] + p[2] * p[2]) * 0.1);
        }
        let e = r.step(&[0.0, 0.0]).unwrap_err().to_string();
        assert!(e.contains("reset()"), "{e}");
        r.reset();
        assert!(r.step(&[0.0, 0.0]).is_ok());
    }
}
