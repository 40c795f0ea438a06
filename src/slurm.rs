//! Sweeps on a Slurm cluster: the job array of `mpcrl run --shard I/N` and the dependent
//! `mpcrl report merge`, as batch scripts (`mpcrl slurm`), and their submission with `sbatch`.
//!
//! The array job runs shard `$SLURM_ARRAY_TASK_ID` of N into `SHARD_DIR/<task>`; the merge job
//! waits for every task with `--dependency=afterok:<array job>` (a failed shard keeps it from
//! running), gathers the episode files and writes the report, reusing every episode. A failed
//! shard is rerun with `--tasks <ids>`: the rerun gets a merge of its own, since Slurm never
//! releases a merge whose dependency failed.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::Command;

use crate::error::HarnessError;
use crate::input::InputError;

/// What to submit.
#[derive(Clone, Debug, PartialEq)]
pub struct SlurmPlan {
    /// Experiment file (None: the embedded paper protocol).
    pub config: Option<PathBuf>,
    /// Shards N (array tasks 1 … N).
    pub shards: usize,
    /// The array tasks to submit (default 1 … N); a rerun names the failed ones.
    pub tasks: Vec<usize>,
    /// The merged report's folder.
    pub out: PathBuf,
    /// The shards' folder: shard I writes `SHARD_DIR/I`; the scripts and logs go there too.
    pub shard_dir: PathBuf,
    /// CPUs per task, also `--jobs` of each shard.
    pub cpus_per_task: usize,
    /// Partition (`--partition`).
    pub partition: Option<String>,
    /// Time limit per task (`--time`, Slurm's forms: `MM`, `HH:MM:SS`, `D-HH`).
    pub time: Option<String>,
    /// Memory per node (`--mem`, e.g. `4G`).
    pub mem: Option<String>,
    /// Account (`--account`).
    pub account: Option<String>,
    /// The mpcrl binary the jobs run.
    pub binary: PathBuf,
    /// Job name prefix.
    pub name: String,
}

/// `1-4,7,9-10`: task ids as Slurm's array ranges (sorted, duplicates dropped).
fn ranges(tasks: &[usize]) -> String {
    let mut t = tasks.to_vec();
    t.sort_unstable();
    t.dedup();
    let mut out: Vec<String> = Vec::new();
    let mut i = 0;
    while i < t.len() {
        let mut j = i;
        while j + 1 < t.len() && t[j + 1] == t[j] + 1 {
            j += 1;
        }
        out.push(if j > i {
            format!("{}-{}", t[i], t[j])
        } else {
            t[i].to_string()
        });
        i = j + 1;
    }
    out.join(",")
}

/// Single-quotes `s` for a POSIX shell.
fn quote(s: &str) -> String {
    format!("'{}'", s.replace('\'', r"'\''"))
}

fn path(p: &Path) -> String {
    quote(&p.display().to_string())
}

/// The most shards (array tasks) a plan may have.
pub const MAX_SHARDS: usize = 10_000;

impl SlurmPlan {
    /// Checks the plan: shard counts, task ids, and option values that would break a script line.
    pub fn validate(&self) -> Result<(), InputError> {
        let err = |f: &str, m: String| Err(InputError::field("command line", f, m));
        if !(1..=MAX_SHARDS).contains(&self.shards) {
            return err(
                "shards",
                format!("must lie in 1 ..= {MAX_SHARDS}, got {}", self.shards),
            );
        }
        if let Some(t) = self.tasks.iter().find(|t| **t == 0 || **t > self.shards) {
            return err(
                "tasks",
                format!("task {t} is not among 1 ..= {}", self.shards),
            );
        }
        if self.tasks.is_empty() {
            return err("tasks", "must name at least one task".into());
        }
        for (f, p) in [("shard-dir", &self.shard_dir), ("out", &self.out)] {
            // `#SBATCH` lines are not parsed by a shell: no white space in these paths
            if p.display().to_string().chars().any(char::is_whitespace) {
                return err(f, format!("`{}` must not contain white space", p.display()));
            }
        }
        if !(1..=1024).contains(&self.cpus_per_task) {
            return err(
                "cpus-per-task",
                format!("must lie in 1 ..= 1024, got {}", self.cpus_per_task),
            );
        }
        for (f, v) in [
            ("partition", &self.partition),
            ("time", &self.time),
            ("mem", &self.mem),
            ("account", &self.account),
            ("name", &Some(self.name.clone())),
        ] {
            if let Some(v) = v {
                let ok = !v.is_empty()
                    && v.chars()
                        .all(|c| c.is_ascii_alphanumeric() || "-_:.,+".contains(c));
                if !ok {
                    return err(
                        f,
                        format!("`{v}` must be letters, digits and - _ : . , + only"),
                    );
                }
            }
        }
        Ok(())
    }

    fn header(&self, s: &mut String, name: &str) {
        let _ = writeln!(s, "#!/bin/sh");
        let _ = writeln!(s, "#SBATCH --job-name={name}");
        let _ = writeln!(s, "#SBATCH --cpus-per-task={}", self.cpus_per_task);
        for (flag, v) in [
            ("partition", &self.partition),
            ("time", &self.time),
            ("mem", &self.mem),
            ("account", &self.account),
        ] {
            if let Some(v) = v {
                let _ = writeln!(s, "#SBATCH --{flag}={v}");
            }
        }
    }

    fn config_arg(&self) -> String {
        self.config
            .as_ref()
            .map_or(String::new(), |c| format!(" --config {}", path(c)))
    }

    /// The array job's script: one shard per task.
    pub fn array_script(&self) -> String {
        let mut s = String::new();
        self.header(&mut s, &self.name);
        let _ = writeln!(s, "#SBATCH --array={}", ranges(&self.tasks));
        let _ = writeln!(
            s,
            "#SBATCH --output={}/slurm-%A_%a.out",
            self.shard_dir.display()
        );
        let _ = writeln!(
            s,
            "exec {} run --quiet --jobs {}{} --shard \"${{SLURM_ARRAY_TASK_ID}}/{}\" --out {}/\"${{SLURM_ARRAY_TASK_ID}}\"",
            path(&self.binary),
            self.cpus_per_task,
            self.config_arg(),
            self.shards,
            path(&self.shard_dir)
        );
        s
    }

    /// The merge job's script: every shard's episodes, then the report.
    pub fn merge_script(&self) -> String {
        let mut s = String::new();
        self.header(&mut s, &format!("{}-merge", self.name));
        let _ = writeln!(
            s,
            "#SBATCH --output={}/slurm-merge-%j.out",
            self.shard_dir.display()
        );
        let shards: Vec<String> = (1..=self.shards)
            .map(|i| path(&self.shard_dir.join(i.to_string())))
            .collect();
        let _ = writeln!(
            s,
            "exec {} report merge --jobs {}{} --out {} {}",
            path(&self.binary),
            self.cpus_per_task,
            self.config_arg(),
            path(&self.out),
            shards.join(" ")
        );
        s
    }
}

/// The two jobs submitted.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Submitted {
    /// The array job's id.
    pub array_job: String,
    /// The merge job's id.
    pub merge_job: String,
    /// The scripts written (array, merge).
    pub scripts: [PathBuf; 2],
}

fn sbatch(args: &[&str]) -> Result<String, HarnessError> {
    let out = Command::new("sbatch")
        .arg("--parsable")
        .args(args)
        .output()
        .map_err(|e| HarnessError::io("sbatch (is Slurm installed and SLURM_CONF set?)", e))?;
    if !out.status.success() {
        return Err(HarnessError::Internal {
            what: format!("sbatch {}", args.join(" ")),
            msg: String::from_utf8_lossy(&out.stderr).trim().to_string(),
        });
    }
    let text = String::from_utf8_lossy(&out.stdout);
    // `--parsable` prints `id` or `id;cluster`
    let id = text.trim().split(';').next().unwrap_or("").to_string();
    if id.is_empty() || !id.chars().all(|c| c.is_ascii_digit()) {
        return Err(HarnessError::Internal {
            what: "sbatch".into(),
            msg: format!("unexpected output `{}`", text.trim()),
        });
    }
    Ok(id)
}

/// Writes both scripts into the shard folder and submits them: the array, then the merge with
/// `--dependency=afterok:<array>`.
pub fn submit(plan: &SlurmPlan) -> Result<Submitted, HarnessError> {
    plan.validate()?;
    let tag = plan
        .tasks
        .iter()
        .map(usize::to_string)
        .collect::<Vec<_>>()
        .join("_");
    let array = plan.shard_dir.join(format!("array-{tag}.sbatch"));
    let merge = plan.shard_dir.join(format!("merge-{tag}.sbatch"));
    crate::io::write_atomic(&array, plan.array_script().as_bytes())
        .map_err(|e| HarnessError::io(array.display(), e))?;
    crate::io::write_atomic(&merge, plan.merge_script().as_bytes())
        .map_err(|e| HarnessError::io(merge.display(), e))?;
    let array_job = sbatch(&[&array.display().to_string()])?;
    let merge_job = sbatch(&[
        &format!("--dependency=afterok:{array_job}"),
        &merge.display().to_string(),
    ])?;
    Ok(Submitted {
        array_job,
        merge_job,
        scripts: [array, merge],
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plan() -> SlurmPlan {
        SlurmPlan {
            config: Some("exp's.toml".into()),
            shards: 4,
            tasks: vec![1, 2, 3, 4],
            out: "reports/paper".into(),
            shard_dir: "shards".into(),
            cpus_per_task: 2,
            partition: Some("short".into()),
            time: Some("01:00:00".into()),
            mem: None,
            account: None,
            binary: "mpcrl".into(),
            name: "mpcrl".into(),
        }
    }

    #[test]
    fn scripts_quote_paths_and_carry_the_cluster_options() {
        let p = plan();
        p.validate().unwrap();
        let a = p.array_script();
        assert!(a.contains("#SBATCH --array=1-4\n"));
        assert_eq!(ranges(&[9, 1, 2, 3, 7, 10, 2]), "1-3,7,9-10");
        assert!(a.contains("#SBATCH --partition=short\n#SBATCH --time=01:00:00\n"));
        assert!(a.contains(r"--config 'exp'\''s.toml'"));
        assert!(a.contains(
            "--shard \"${SLURM_ARRAY_TASK_ID}/4\" --out 'shards'/\"${SLURM_ARRAY_TASK_ID}\""
        ));
        let m = p.merge_script();
        assert!(m.contains("report merge --jobs 2 --config 'exp'\\''s.toml' --out 'reports/paper' 'shards/1' 'shards/2' 'shards/3' 'shards/4'\n"));
    }

    #[test]
    fn bad_plans_name_the_option() {
        for (p, field) in [
            (
                SlurmPlan {
                    shards: 0,
                    ..plan()
                },
                "shards",
            ),
            (
                SlurmPlan {
                    tasks: vec![5],
                    ..plan()
                },
                "tasks",
            ),
            (
                SlurmPlan {
                    partition: Some("a\nb".into()),
                    ..plan()
                },
                "partition",
            ),
            (
                SlurmPlan {
                    time: Some("1 h; rm".into()),
                    ..plan()
                },
                "time",
            ),
        ] {
            let e = p.validate().unwrap_err().to_string();
            assert!(e.contains(field), "{e}");
        }
    }
}
