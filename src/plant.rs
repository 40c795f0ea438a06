//! Plants the episode runner closes the loop over.

use rand::rngs::Xoshiro256PlusPlus;
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};

use crate::model::{zoh_step, Pose};

/// Something that holds a robot pose, can be observed and driven.
pub trait Plant {
    /// The true pose (world frame).
    fn pose(&self) -> Pose;
    /// A measurement of the pose (world frame), possibly noisy.
    fn observe(&mut self) -> Pose;
    /// Applies the action `u` for `dt` seconds.
    fn apply(&mut self, u: [f64; 2], dt: f64);
}

/// The unicycle integrated exactly under zero-order hold, with optional seeded Gaussian
/// measurement noise and an optional first-order actuator lag.
pub struct ModelPlant {
    pose: Pose,
    /// The velocities the robot actually has (differ from the command under lag).
    actual: [f64; 2],
    lag_s: f64,
    noise: Option<(Normal<f64>, Normal<f64>)>,
    rng: Xoshiro256PlusPlus,
}

impl ModelPlant {
    /// Substeps per `apply` when the actuator lags.
    const SUBSTEPS: usize = 20;

    /// A plant at `pose`. `noise_std = [σ_position (m), σ_heading (rad)]` (zeros: no noise);
    /// `lag_s` is the actuator time constant (0: none). Callers validate the numbers.
    pub fn new(pose: Pose, noise_std: [f64; 2], lag_s: f64, seed: u64) -> Self {
        let noise = (noise_std[0] > 0.0 || noise_std[1] > 0.0).then(|| {
            (
                Normal::new(0.0, noise_std[0].max(0.0)).expect("validated noise"),
                Normal::new(0.0, noise_std[1].max(0.0)).expect("validated noise"),
            )
        });
        ModelPlant {
            pose,
            actual: [0.0; 2],
            lag_s,
            noise,
            rng: Xoshiro256PlusPlus::seed_from_u64(seed),
        }
    }
}

impl ModelPlant {
    /// The velocities the robot has now (equal to the last command without lag).
    pub fn velocity(&self) -> [f64; 2] {
        self.actual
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
        if self.lag_s <= 0.0 {
            self.actual = u;
            self.pose = zoh_step(self.pose, u, dt);
            return;
        }
        // first-order lag a' = (u − a)/τ, exact per substep; pose under the substep's mean velocity
        let h = dt / Self::SUBSTEPS as f64;
        let decay = (-h / self.lag_s).exp();
        let mean_factor = self.lag_s / h * (1.0 - decay); // mean of e^{−s/τ} over the substep
        for _ in 0..Self::SUBSTEPS {
            let mean = [0, 1].map(|i| u[i] + (self.actual[i] - u[i]) * mean_factor);
            self.pose = zoh_step(self.pose, mean, h);
            self.actual = [0, 1].map(|i| u[i] + (self.actual[i] - u[i]) * decay);
        }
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
mod tests {
    use super::*;

    #[test]
    fn lag_slows_the_response_and_noise_is_seeded() {
        let mut a = ModelPlant::new([0.0; 3], [0.0; 2], 0.0, 1);
        let mut b = ModelPlant::new([0.0; 3], [0.0; 2], 0.5, 1);
        a.apply([0.2, 0.0], 0.1);
        b.apply([0.2, 0.0], 0.1);
        assert!((a.pose()[0] - 0.02).abs() < 1e-12);
        assert!(
            b.pose()[0] > 0.0 && b.pose()[0] < 0.01 * 0.5,
            "{:?}",
            b.pose()
        );
        let mut n1 = ModelPlant::new([0.0; 3], [0.01, 0.01], 0.0, 42);
        let mut n2 = ModelPlant::new([0.0; 3], [0.01, 0.01], 0.0, 42);
        assert_eq!(n1.observe(), n2.observe());
        assert_ne!(n1.observe(), [0.0; 3]);
    }
}
