//! Plants the episode runner closes the loop over.

use std::collections::VecDeque;

use rand::rngs::Xoshiro256PlusPlus;
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

use crate::model::{zoh_step, Pose};

pub mod draws;
mod identify_csv;

/// Something that holds a robot pose, can be observed and driven.
pub trait Plant {
    /// The true pose (world frame).
    fn pose(&self) -> Pose;
    /// A measurement of the pose (world frame), possibly noisy.
    fn observe(&mut self) -> Pose;
    /// Applies the action `u` for `dt` seconds.
    fn apply(&mut self, u: [f64; 2], dt: f64);
    /// A failure of the plant since the last call (a live robot's stale odometry, a link that
    /// broke), which ends the episode with an error; simulated plants never fail.
    fn fault(&mut self) -> Option<String> {
        None
    }
}

impl<T: Plant + ?Sized> Plant for &mut T {
    fn pose(&self) -> Pose {
        (**self).pose()
    }
    fn observe(&mut self) -> Pose {
        (**self).observe()
    }
    fn apply(&mut self, u: [f64; 2], dt: f64) {
        (**self).apply(u, dt)
    }
    fn fault(&mut self) -> Option<String> {
        (**self).fault()
    }
}

/// How the commands reach the motion: a pure delay, then for v and ω each a gain and a
/// first-order lag, `a' = (g·u(t − d) − a)/τ`. The default model plant has no delay, unit gains
/// and one lag for both ([`Actuator::lag`]); `mpcrl dataset identify` fits all five to logged
/// recordings, and an experiment's `[plant]` table names them.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Actuator {
    /// Pure delay between a command and its first effect [s].
    pub delay_s: f64,
    /// First-order time constants of v and ω [s] (0: none).
    pub lag_s: [f64; 2],
    /// Gains of v and ω, commanded to realised.
    pub gain: [f64; 2],
}

impl Actuator {
    /// The largest delay an actuator may have [s].
    pub const MAX_DELAY_S: f64 = 5.0;
    /// The largest time constant [s].
    pub const MAX_LAG_S: f64 = 100.0;
    /// The largest gain.
    pub const MAX_GAIN: f64 = 10.0;

    /// One lag `tau` for both velocities, no delay, unit gains (the default model plant's).
    pub fn lag(tau: f64) -> Self {
        Actuator {
            delay_s: 0.0,
            lag_s: [tau, tau],
            gain: [1.0, 1.0],
        }
    }

    /// Checks every number; the error names the field (`delay_s`, `lag_s`, `gain`).
    pub fn check(&self) -> Result<(), (&'static str, String)> {
        if !(self.delay_s.is_finite() && (0.0..=Self::MAX_DELAY_S).contains(&self.delay_s)) {
            return Err((
                "delay_s",
                format!(
                    "must be a finite number in [0, {}] s, got {:e}",
                    Self::MAX_DELAY_S,
                    self.delay_s
                ),
            ));
        }
        if let Some(t) = self
            .lag_s
            .iter()
            .find(|t| !(t.is_finite() && (0.0..=Self::MAX_LAG_S).contains(*t)))
        {
            return Err((
                "lag_s",
                format!(
                    "each must be a finite number in [0, {}] s, got {t:e}",
                    Self::MAX_LAG_S
                ),
            ));
        }
        if let Some(g) = self
            .gain
            .iter()
            .find(|g| !(g.is_finite() && **g > 0.0 && **g <= Self::MAX_GAIN))
        {
            return Err((
                "gain",
                format!(
                    "each must be a finite number in (0, {}], got {g:e}",
                    Self::MAX_GAIN
                ),
            ));
        }
        Ok(())
    }
}

/// The unicycle integrated exactly under zero-order hold, with optional seeded Gaussian
/// measurement noise and an [`Actuator`] between the command and the motion. The robot starts at
/// rest, under a zero command.
pub struct ModelPlant {
    pose: Pose,
    /// The velocities the robot actually has (differ from the command under lag).
    actual: [f64; 2],
    actuator: Actuator,
    /// Time since the start [s].
    t: f64,
    /// The gained command in effect (after the delay).
    target: [f64; 2],
    /// Gained commands not yet in effect: (time they take effect, command).
    pending: VecDeque<(f64, [f64; 2])>,
    noise: Option<(Normal<f64>, Normal<f64>)>,
    rng: Xoshiro256PlusPlus,
}

impl ModelPlant {
    /// Substeps per `apply` when the actuator lags.
    const SUBSTEPS: usize = 20;

    /// A plant at `pose`. `noise_std = [σ_position (m), σ_heading (rad)]` (zeros: no noise);
    /// `lag_s` is the actuator time constant (0: none). Callers validate the numbers.
    pub fn new(pose: Pose, noise_std: [f64; 2], lag_s: f64, seed: u64) -> Self {
        Self::with_actuator(pose, noise_std, Actuator::lag(lag_s), seed)
    }

    /// A plant at `pose` with `actuator` between the command and the motion (see
    /// [`ModelPlant::new`]). Callers validate the numbers ([`Actuator::check`]).
    pub fn with_actuator(pose: Pose, noise_std: [f64; 2], actuator: Actuator, seed: u64) -> Self {
        let noise = (noise_std[0] > 0.0 || noise_std[1] > 0.0).then(|| {
            (
                Normal::new(0.0, noise_std[0].max(0.0)).expect("validated noise"),
                Normal::new(0.0, noise_std[1].max(0.0)).expect("validated noise"),
            )
        });
        ModelPlant {
            pose,
            actual: [0.0; 2],
            actuator,
            t: 0.0,
            target: [0.0; 2],
            pending: VecDeque::new(),
            noise,
            rng: Xoshiro256PlusPlus::seed_from_u64(seed),
        }
    }

    /// The velocities the robot has now (equal to the last command without lag).
    pub fn velocity(&self) -> [f64; 2] {
        self.actual
    }

    /// Moves over `dt` under the constant gained command `w`: exactly without lag, else with
    /// the first-order lag exact per substep and the pose under each substep's mean velocity.
    fn advance(&mut self, w: [f64; 2], dt: f64, substeps: usize) {
        let lag = self.actuator.lag_s;
        if lag[0] <= 0.0 && lag[1] <= 0.0 {
            self.actual = w;
            self.pose = zoh_step(self.pose, w, dt);
            return;
        }
        let h = dt / substeps as f64;
        // per velocity: the decay over a substep and the mean of e^{−s/τ} over it (0 without lag)
        let decay = lag.map(|tau| if tau > 0.0 { (-h / tau).exp() } else { 0.0 });
        let mean_factor = [0, 1].map(|i| {
            if lag[i] > 0.0 {
                lag[i] / h * (1.0 - decay[i])
            } else {
                0.0
            }
        });
        for _ in 0..substeps {
            let mean = [0, 1].map(|i| w[i] + (self.actual[i] - w[i]) * mean_factor[i]);
            self.pose = zoh_step(self.pose, mean, h);
            self.actual = [0, 1].map(|i| w[i] + (self.actual[i] - w[i]) * decay[i]);
        }
    }
}

impl Plant for ModelPlant {
    fn pose(&self) -> Pose {
        self.pose
    }

    fn observe(&mut self) -> Pose {
        match &self.noise {
            None => self.pose,
            Some((p, h)) => [
                self.pose[0] + p.sample(&mut self.rng),
                self.pose[1] + p.sample(&mut self.rng),
                self.pose[2] + h.sample(&mut self.rng),
            ],
        }
    }

    fn apply(&mut self, u: [f64; 2], dt: f64) {
        let a = self.actuator;
        let w = [u[0] * a.gain[0], u[1] * a.gain[1]];
        if a.delay_s <= 0.0 {
            self.target = w;
            self.advance(w, dt, Self::SUBSTEPS);
            self.t += dt;
            return;
        }
        // the command takes effect `delay_s` after it is applied; until then the earlier ones hold
        self.pending.push_back((self.t + a.delay_s, w));
        let end = self.t + dt;
        let eps = 1e-12 * (1.0 + end.abs());
        while self.t < end - eps {
            while let Some(&(at, next)) = self.pending.front() {
                if at <= self.t + eps {
                    self.target = next;
                    self.pending.pop_front();
                } else {
                    break;
                }
            }
            let until = self.pending.front().map_or(end, |&(at, _)| at.min(end));
            let span = until - self.t;
            // substeps in proportion to the span's share of dt (at least one), the share's
            // round-off aside: a whole period's span of 0.1000…03 s takes 20 substeps, not 21
            let n = ((Self::SUBSTEPS as f64 * span / dt - 1e-9).ceil() as usize).max(1);
            self.advance(self.target, span, n);
            self.t = until;
        }
        self.t = end;
    }
}

/// Presents logged poses in order, whatever the action: every controller and backend replayed
/// over it solves the identical sequence of states.
pub struct ReplayPlant {
    poses: Vec<Pose>,
    k: usize,
}

impl ReplayPlant {
    /// A plant over `poses` (world frame), at the first one. `poses` must not be empty.
    pub fn new(poses: Vec<Pose>) -> Self {
        assert!(!poses.is_empty(), "a replay needs at least one pose");
        ReplayPlant { poses, k: 0 }
    }

    /// Index of the current pose.
    pub fn index(&self) -> usize {
        self.k
    }

    /// Number of poses.
    pub fn len(&self) -> usize {
        self.poses.len()
    }

    /// Always false: a replay plant holds at least one pose.
    pub fn is_empty(&self) -> bool {
        false
    }

    /// Whether the last pose has been reached.
    pub fn finished(&self) -> bool {
        self.k + 1 >= self.poses.len()
    }
}

impl Plant for ReplayPlant {
    fn pose(&self) -> Pose {
        self.poses[self.k]
    }

    fn observe(&mut self) -> Pose {
        self.poses[self.k]
    }

    fn apply(&mut self, _u: [f64; 2], _dt: f64) {
        if self.k + 1 < self.poses.len() {
            self.k += 1;
        }
    }
}

#[cfg(test)]
mod tests;
