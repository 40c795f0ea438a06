//! Recording an episode as a dataset of the project's own: an episode on the model plant (with
//! noise and lag) written in the normalised CSV form, with a manifest (`mpcrl dataset simulate`).

use std::fmt::Write as _;
use std::path::Path;

use serde::{Deserialize, Serialize};

use super::{run_on, EpisodeConfig};
use crate::dataset::Trajectory;
use crate::model::Pose;
use crate::plant::{ModelPlant, Plant};

/// What a simulated dataset is and how it was made.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    /// Schema version of this manifest.
    pub schema_version: u32,
    /// Always true here: these data come from the model plant, not a robot.
    pub simulated: bool,
    /// Sampling period [s].
    pub dt_s: f64,
    /// Units of the CSV columns.
    pub units: std::collections::BTreeMap<String, String>,
    /// Samples.
    pub samples: usize,
    /// The episode settings (controller, backend, profile, seed, noise, lag, start, goal, …).
    pub episode: EpisodeConfig,
    /// Where the data come from, in words, with the command that made them.
    pub provenance: String,
    /// mpcrl version that wrote it.
    pub mpcrl_version: String,
}

/// Records what the controller saw (noisy poses) and what the robot did.
struct Recorder {
    inner: ModelPlant,
    t: f64,
    traj: Trajectory,
    last_obs: Pose,
}

impl Plant for Recorder {
    fn pose(&self) -> Pose {
        self.inner.pose()
    }
    fn observe(&mut self) -> Pose {
        self.last_obs = self.inner.observe();
        self.last_obs
    }
    fn apply(&mut self, u: [f64; 2], dt: f64) {
        let o = self.last_obs;
        self.traj.t.push(self.t);
        self.traj.x.push(o[0]);
        self.traj.y.push(o[1]);
        self.traj.yaw.push(o[2]);
        self.traj
            .twist
            .get_or_insert_with(Vec::new)
            .push(self.inner.velocity());
        self.traj.cmd.get_or_insert_with(Vec::new).push(u);
        self.inner.apply(u, dt);
        self.t += dt;
    }
}

/// Runs `cfg` on the model plant and returns the recorded trajectory: measured (noisy) pose, the
/// robot's actual (lagged) velocity before each step, and the applied command.
pub fn simulate(cfg: &EpisodeConfig) -> Result<Trajectory, crate::error::HarnessError> {
    let inner = ModelPlant::with_actuator(cfg.start, cfg.noise_std, cfg.actuator(), cfg.seed);
    let mut rec = Recorder {
        inner,
        t: 0.0,
        traj: Trajectory {
            source: "simulated".into(),
            ..Trajectory::default()
        },
        last_obs: cfg.start,
    };
    run_on(cfg, &mut rec)?;
    Ok(rec.traj)
}

/// Writes `states.csv` and `manifest.json` into `dir` (each through a temporary file).
pub fn write_dataset(
    dir: &Path,
    tr: &Trajectory,
    cfg: &EpisodeConfig,
    command: &str,
) -> std::io::Result<Manifest> {
    let mut csv = String::from("t,x,y,yaw,v,omega,cmd_v,cmd_omega\n");
    let tw = tr.twist.as_deref().unwrap_or(&[]);
    let cmd = tr.cmd.as_deref().unwrap_or(&[]);
    for k in 0..tr.len() {
        let _ = writeln!(
            csv,
            "{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6}",
            tr.t[k], tr.x[k], tr.y[k], tr.yaw[k], tw[k][0], tw[k][1], cmd[k][0], cmd[k][1]
        );
    }
    let units = [
        ("t", "s"),
        ("x", "m"),
        ("y", "m"),
        ("yaw", "rad"),
        ("v", "m/s"),
        ("omega", "rad/s"),
        ("cmd_v", "m/s"),
        ("cmd_omega", "rad/s"),
    ]
    .into_iter()
    .map(|(a, b)| (a.to_string(), b.to_string()))
    .collect();
    let m = Manifest {
        schema_version: 1,
        simulated: true,
        dt_s: cfg.dt,
        units,
        samples: tr.len(),
        episode: cfg.clone(),
        provenance: format!(
            "simulated by mpcrl's model plant (exact unicycle integration, seeded Gaussian measurement noise, first-order actuator lag), not recorded on a robot; x, y, yaw are the noisy measurements the controller saw, v, omega the robot's lagged velocity, cmd the applied command; made with `{command}`"
        ),
        mpcrl_version: env!("CARGO_PKG_VERSION").to_string(),
    };
    crate::io::write_atomic(&dir.join("states.csv"), csv.as_bytes())?;
    let json = serde_json::to_string_pretty(&m).map_err(std::io::Error::other)?;
    crate::io::write_atomic(&dir.join("manifest.json"), json.as_bytes())?;
    Ok(m)
}
