//! The differential-drive (unicycle) model, robot limit profiles and the goal frame.

use std::f64::consts::PI;
use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

/// A robot's action limits: |v| ≤ `v_max`, |ω| ≤ `omega_max`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Limits {
    /// Linear speed limit [m/s].
    pub v_max: f64,
    /// Angular speed limit [rad/s].
    pub omega_max: f64,
}

impl Limits {
    /// Saturates an action to the limits; a non-finite component becomes 0.
    pub fn saturate(&self, u: [f64; 2]) -> [f64; 2] {
        let s = |v: f64, m: f64| if v.is_finite() { v.clamp(-m, m) } else { 0.0 };
        [s(u[0], self.v_max), s(u[1], self.omega_max)]
    }

    /// Whether an action is finite and within the limits.
    pub fn admits(&self, u: [f64; 2]) -> bool {
        u[0].is_finite()
            && u[1].is_finite()
            && u[0].abs() <= self.v_max
            && u[1].abs() <= self.omega_max
    }
}

/// Named robot limit profiles.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Profile {
    /// The seed paper's limits: 0.22 m/s, 2.48 rad/s.
    Paper,
    /// TurtleBot3 Burger per ROBOTIS' specification: 0.22 m/s, 2.84 rad/s.
    Burger,
    /// TurtleBot3 Waffle (Pi) per ROBOTIS' specification: 0.26 m/s, 1.82 rad/s.
    Waffle,
    /// rcognita's ROS preset (`presets/main_3wrobot_ros.py`): 0.22 m/s, ω clipped at 2.0 rad/s.
    Rcognita,
}

impl Profile {
    /// Every profile.
    pub const ALL: [Profile; 4] = [
        Profile::Paper,
        Profile::Burger,
        Profile::Waffle,
        Profile::Rcognita,
    ];

    /// The profile's limits.
    pub fn limits(self) -> Limits {
        match self {
            Profile::Paper => Limits {
                v_max: 0.22,
                omega_max: 2.48,
            },
            Profile::Burger => Limits {
                v_max: 0.22,
                omega_max: 2.84,
            },
            Profile::Waffle => Limits {
                v_max: 0.26,
                omega_max: 1.82,
            },
            Profile::Rcognita => Limits {
                v_max: 0.22,
                omega_max: 2.0,
            },
        }
    }

    /// The profile's name.
    pub fn name(self) -> &'static str {
        match self {
            Profile::Paper => "paper",
            Profile::Burger => "burger",
            Profile::Waffle => "waffle",
            Profile::Rcognita => "rcognita",
        }
    }
}

impl fmt::Display for Profile {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Profile {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        Profile::ALL
            .into_iter()
            .find(|p| p.name() == s)
            .ok_or_else(|| {
                format!("unknown profile `{s}` (expected one of: paper, burger, waffle, rcognita)")
            })
    }
}

/// A planar pose `[x, y, θ]` (m, m, rad).
pub type Pose = [f64; 3];

/// Moves an angle into [−π, π] by adding or subtracting 2π only when it lies outside
/// (so −π stays −π and π stays π).
pub fn wrap_heading(mut a: f64) -> f64 {
    if !a.is_finite() {
        return a;
    }
    if !(-PI..=PI).contains(&a) {
        a = (a + PI).rem_euclid(2.0 * PI) - PI;
    }
    a
}

/// How far past ±π an observed heading error may stay on its branch before it is wrapped [rad]
/// (see [`continue_heading`]): 0.5 rad is 50 times the measurement noise of the paper protocol
/// (0.01 rad), and about 0.2 s of turning at the paper's 2.48 rad/s.
pub const HEADING_HYSTERESIS: f64 = 0.5;

/// The heading error the controller is given, from the wrapped observation `a` ∈ [−π, π] and
/// the previous one (`None` at the first step): `a` moved by a multiple of 2π to lie closest to
/// `prev`, as long as that keeps it within ±(π + [`HEADING_HYSTERESIS`]); otherwise `a` itself.
///
/// Without it, a robot heading away from the goal (start 4 of the protocol, θ = π) with
/// measurement noise is seen at +π and −π on alternate steps, and each actor problem starts from
/// the other side of the circle. With it, the seen heading is continuous near ±π (noise does not
/// flip it), stays bounded (it never winds up over several turns: once a turn carries it past
/// ±(π + 0.5) it is wrapped, a single jump), and is the plain wrapped angle away from ±π.
pub fn continue_heading(a: f64, prev: Option<f64>) -> f64 {
    let Some(p) = prev.filter(|p| p.is_finite()) else {
        return a;
    };
    if !a.is_finite() {
        return a;
    }
    let turns = ((p - a) / (2.0 * PI)).round();
    let near = a + turns * 2.0 * PI;
    if near.abs() <= PI + HEADING_HYSTERESIS {
        near
    } else {
        a
    }
}

/// Expresses a world-frame pose in the goal frame: translate by the goal position, rotate by
/// −θ_g, and wrap the heading error θ − θ_g into [−π, π].
pub fn to_goal_frame(pose: Pose, goal: Pose) -> Pose {
    let (s, c) = goal[2].sin_cos();
    let (dx, dy) = (pose[0] - goal[0], pose[1] - goal[1]);
    [
        c * dx + s * dy,
        -s * dx + c * dy,
        wrap_heading(pose[2] - goal[2]),
    ]
}

/// Inverse of [`to_goal_frame`] (up to the 2π wrap of the heading).
pub fn from_goal_frame(local: Pose, goal: Pose) -> Pose {
    let (s, c) = goal[2].sin_cos();
    [
        goal[0] + c * local[0] - s * local[1],
        goal[1] + s * local[0] + c * local[1],
        local[2] + goal[2],
    ]
}

/// The unicycle vector field `[v cos θ, v sin θ, ω]`.
pub fn unicycle(pose: Pose, u: [f64; 2]) -> [f64; 3] {
    let (s, c) = pose[2].sin_cos();
    [u[0] * c, u[0] * s, u[1]]
}

/// One explicit Euler step of length `h`: the prediction model of the actors.
pub fn euler_step(pose: Pose, u: [f64; 2], h: f64) -> Pose {
    let f = unicycle(pose, u);
    [pose[0] + h * f[0], pose[1] + h * f[1], pose[2] + h * f[2]]
}

/// Exact integration of the unicycle over `dt` with the action held constant (zero-order hold).
pub fn zoh_step(pose: Pose, u: [f64; 2], dt: f64) -> Pose {
    let [x, y, th] = pose;
    let [v, w] = u;
    let th1 = th + w * dt;
    if (w * dt).abs() < 1e-6 {
        // second-order series of the arc, accurate to O((ω dt)³)
        let mid = th + 0.5 * w * dt;
        let (s, c) = mid.sin_cos();
        [x + v * dt * c, y + v * dt * s, th1]
    } else {
        [
            x + v / w * (th1.sin() - th.sin()),
            y - v / w * (th1.cos() - th.cos()),
            th1,
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrap_moves_only_outside_values() {
        assert_eq!(wrap_heading(-PI), -PI);
        assert_eq!(wrap_heading(PI), PI);
        assert_eq!(wrap_heading(1.0), 1.0);
        assert!((wrap_heading(3.0 * PI / 2.0) + PI / 2.0).abs() < 1e-15);
        assert!((wrap_heading(-3.0 * PI / 2.0) - PI / 2.0).abs() < 1e-15);
        assert!((wrap_heading(7.0 * PI + 0.1) - (-PI + 0.1)).abs() < 1e-12);
    }

    #[test]
    fn a_heading_near_pi_stays_on_its_side_under_noise_and_wraps_once_when_turned_past() {
        // noise around ±π: wrapped observations alternate sign, the seen heading does not
        let noise = [0.004, -0.007, 0.009, -0.002, 0.006, -0.010, 0.001];
        let mut prev = None;
        let mut seen = Vec::new();
        for e in noise {
            let a = wrap_heading(PI + e);
            let s = continue_heading(a, prev);
            seen.push(s);
            prev = Some(s);
        }
        // the first is the wrapped value (π + 0.004 → −π + 0.004), the rest stay beside it
        assert!((seen[0] - (-PI + 0.004)).abs() < 1e-12, "{seen:?}");
        for (s, e) in seen.iter().zip(noise) {
            assert!((s - (-PI + e)).abs() < 1e-12, "{s} for noise {e}");
        }
        // a steady turn from 2.5 rad upward by 0.1 rad per step: continuous to π + 0.5, then one
        // jump of −2π, never beyond π + 0.5
        let mut prev = None;
        let mut jumps = 0;
        let mut last: Option<f64> = None;
        for k in 0..30 {
            let truth = 2.5 + 0.1 * k as f64;
            let s = continue_heading(wrap_heading(truth), prev);
            assert!(s.abs() <= PI + HEADING_HYSTERESIS + 1e-12, "{s}");
            if let Some(l) = last {
                let d = s - l;
                if (d + 2.0 * PI - 0.1).abs() < 1e-9 {
                    jumps += 1;
                    assert!(
                        l > PI + HEADING_HYSTERESIS - 0.1 - 1e-9,
                        "wrapped early at {l}"
                    );
                } else {
                    assert!((d - 0.1).abs() < 1e-9, "step {k}: {l} -> {s}");
                }
            }
            last = Some(s);
            prev = Some(s);
        }
        assert_eq!(jumps, 1);
        // away from ±π it is the wrapped angle itself
        assert_eq!(continue_heading(0.3, Some(0.25)), 0.3);
        assert_eq!(continue_heading(-1.0, None), -1.0);
        assert!(continue_heading(f64::NAN, Some(1.0)).is_nan());
        // the branch nearest the previous heading, by whole turns: from 0, −2.8 is nearest
        // itself (its other branch, −2.8 + 2π = 3.48, lies within π + 0.5 but 3.48 away); from
        // 3.0, −2.8 + 2π is nearest (0.48 away against 5.8)
        assert_eq!(continue_heading(-2.8, Some(0.0)), -2.8);
        assert_eq!(continue_heading(-2.8, Some(3.0)), -2.8 + 2.0 * PI);
    }

    #[test]
    fn goal_frame_round_trip() {
        let goal = [1.0, -2.0, 2.5];
        for pose in [[0.3, 0.4, 0.1], [-5.0, 2.0, -3.0], [1.0, -2.0, 2.5]] {
            let back = from_goal_frame(to_goal_frame(pose, goal), goal);
            assert!((back[0] - pose[0]).abs() < 1e-12 && (back[1] - pose[1]).abs() < 1e-12);
            assert!((wrap_heading(back[2] - pose[2])).abs() < 1e-12);
        }
        // the goal itself is the origin of its frame
        assert_eq!(to_goal_frame(goal, goal), [0.0, 0.0, 0.0]);
    }

    #[test]
    fn zoh_matches_fine_euler() {
        let (p, u) = ([0.1, -0.2, 0.7], [0.2, 1.3]);
        let mut q = p;
        let m = 100_000;
        for _ in 0..m {
            q = euler_step(q, u, 0.1 / m as f64);
        }
        let z = zoh_step(p, u, 0.1);
        for i in 0..3 {
            assert!((z[i] - q[i]).abs() < 1e-6, "{z:?} vs {q:?}");
        }
        let z0 = zoh_step(p, [0.2, 1e-9], 0.1);
        assert!((z0[0] - (0.1 + 0.02 * 0.7_f64.cos())).abs() < 1e-9);
    }

    fn close(a: [f64; 3], b: [f64; 3], tol: f64) -> bool {
        a.iter().zip(b).all(|(x, y)| (x - y).abs() <= tol)
    }

    /// Arcs and lines by hand: a quarter circle of radius v/ω = 2/π, and straight lines along
    /// the heading (ω = 0, and below the series threshold).
    #[test]
    fn zoh_by_hand() {
        let q = zoh_step([0.0, 0.0, 0.0], [1.0, PI / 2.0], 1.0);
        assert!(close(q, [2.0 / PI, 2.0 / PI, PI / 2.0], 1e-12), "{q:?}");
        let q = zoh_step([1.0, 1.0, PI], [0.5, -PI], 1.0);
        // radius 0.5/π, turning right from heading π by half a circle: y rises by 2r, x stays
        assert!(close(q, [1.0, 1.0 + 1.0 / PI, 0.0], 1e-12), "{q:?}");
        let (c, s) = (0.7_f64.cos(), 0.7_f64.sin());
        let line = zoh_step([0.1, -0.2, 0.7], [0.2, 0.0], 0.1);
        assert!(
            close(line, [0.1 + 0.02 * c, -0.2 + 0.02 * s, 0.7], 1e-15),
            "{line:?}"
        );
        // ω dt = 5e-7 (series branch): the arc's chord at the mid heading, to O((ω dt)³)
        let tiny = zoh_step([0.1, -0.2, 0.7], [0.2, 5e-6], 0.1);
        let mid: f64 = 0.7 + 2.5e-7;
        let want = [0.1 + 0.02 * mid.cos(), -0.2 + 0.02 * mid.sin(), 0.7 + 5e-7];
        assert!(close(tiny, want, 1e-15), "{tiny:?}");
    }

    /// The prediction model by hand: x̂ + h·(v cos θ, v sin θ, ω).
    #[test]
    fn euler_by_hand() {
        assert_eq!(unicycle([5.0, 5.0, 0.0], [0.2, -1.0]), [0.2, 0.0, -1.0]);
        let q = euler_step([1.0, 2.0, PI / 2.0], [0.2, 1.0], 0.1);
        assert!(close(q, [1.0, 2.02, PI / 2.0 + 0.1], 1e-15), "{q:?}");
    }

    /// A goal at (1, 2) facing +y: a point one metre ahead of it is (1, 0, ·) in its frame, one
    /// metre to its left (−x in the world) is (0, 1, ·); headings relative to the goal's.
    #[test]
    fn goal_frame_by_hand() {
        let goal = [1.0, 2.0, PI / 2.0];
        let ahead = to_goal_frame([1.0, 3.0, PI / 2.0], goal);
        assert!(close(ahead, [1.0, 0.0, 0.0], 1e-15), "{ahead:?}");
        let left = to_goal_frame([0.0, 2.0, PI], goal);
        assert!(close(left, [0.0, 1.0, PI / 2.0], 1e-15), "{left:?}");
        // a heading error past π is wrapped: world −π/2 against the goal's π/2 is ±π
        let behind = to_goal_frame([1.0, 1.0, -PI / 2.0], goal);
        assert!(close(behind, [-1.0, 0.0, -PI], 1e-15), "{behind:?}");
        let back = from_goal_frame([1.0, 0.0, 0.25], goal);
        assert!(close(back, [1.0, 3.0, PI / 2.0 + 0.25], 1e-15), "{back:?}");
        let back = from_goal_frame([0.0, 1.0, -0.5], goal);
        assert!(close(back, [0.0, 2.0, PI / 2.0 - 0.5], 1e-15), "{back:?}");
    }

    /// The profiles' limits as the paper and ROBOTIS' specifications give them, and what
    /// `admits` and `saturate` make of actions on, inside and outside them.
    #[test]
    fn limits_by_hand() {
        let want = [
            (Profile::Paper, "paper", 0.22, 2.48),
            (Profile::Burger, "burger", 0.22, 2.84),
            (Profile::Waffle, "waffle", 0.26, 1.82),
            (Profile::Rcognita, "rcognita", 0.22, 2.0),
        ];
        for (p, name, v, w) in want {
            assert_eq!(
                p.limits(),
                Limits {
                    v_max: v,
                    omega_max: w
                }
            );
            assert_eq!(p.name(), name);
            assert_eq!(p.to_string(), name);
            assert_eq!(name.parse::<Profile>(), Ok(p));
        }
        assert!("Paper".parse::<Profile>().is_err());
        let l = Profile::Paper.limits();
        assert!(l.admits([0.22, -2.48]) && l.admits([-0.22, 2.48]) && l.admits([0.0, 0.0]));
        assert!(!l.admits([0.2201, 0.0]) && !l.admits([0.0, -2.4801]));
        assert!(!l.admits([f64::NAN, 0.0]) && !l.admits([0.0, f64::INFINITY]));
        assert_eq!(l.saturate([1.0, -9.0]), [0.22, -2.48]);
        assert_eq!(l.saturate([f64::NAN, 0.5]), [0.0, 0.5]);
    }
}
