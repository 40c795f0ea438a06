//! `mpcrl slurm`: the job array of a sharded run and its dependent merge, printed or submitted.

use std::path::PathBuf;

use anyhow::Result;
use clap::Args;
use mpcrl::slurm::SlurmPlan;

#[derive(Args)]
pub struct SlurmArgs {
    /// Experiment file (TOML); default: the embedded experiments/paper.toml.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Number of shards (array tasks 1 … N).
    #[arg(long)]
    shards: usize,
    /// Submit only these array tasks (e.g. `3` or `2,5` to rerun failed shards); default all.
    #[arg(long, value_delimiter = ',')]
    tasks: Option<Vec<usize>>,
    /// Folder of the merged report.
    #[arg(long, default_value = "reports/paper")]
    out: PathBuf,
    /// Folder of the shards (shard I writes SHARD_DIR/I; scripts and logs go there too).
    #[arg(long, default_value = "shards")]
    shard_dir: PathBuf,
    /// CPUs per task (also each shard's --jobs).
    #[arg(long, default_value_t = 2)]
    cpus_per_task: usize,
    /// Slurm partition.
    #[arg(long)]
    partition: Option<String>,
    /// Time limit per task (MM, HH:MM:SS, D-HH, …).
    #[arg(long)]
    time: Option<String>,
    /// Memory per node (e.g. 4G).
    #[arg(long)]
    mem: Option<String>,
    /// Account to charge.
    #[arg(long)]
    account: Option<String>,
    /// Job name (the merge job gets `-merge` appended).
    #[arg(long, default_value = "mpcrl")]
    name: String,
    /// The mpcrl binary the jobs run (default: this one).
    #[arg(long)]
    binary: Option<PathBuf>,
    /// Write the scripts into SHARD_DIR and submit them with sbatch (the merge with
    /// --dependency=afterok on the array); print `array_job=ID` and `merge_job=ID`.
    #[arg(long)]
    submit: bool,
}

/// Prints the two batch scripts, or submits them.
pub fn exec(a: &SlurmArgs) -> Result<()> {
    let binary = match &a.binary {
        Some(b) => b.clone(),
        None => std::env::current_exe()?,
    };
    let abs = |p: &PathBuf| -> Result<PathBuf> {
        Ok(if p.is_absolute() {
            p.clone()
        } else {
            std::env::current_dir()?.join(p)
        })
    };
    let plan = SlurmPlan {
        config: a.config.as_ref().map(abs).transpose()?,
        shards: a.shards,
        // every task by default (up to the limit `validate` names: a huge count lists nothing)
        tasks: a
            .tasks
            .clone()
            .unwrap_or_else(|| (1..=a.shards.min(mpcrl::slurm::MAX_SHARDS)).collect()),
        out: abs(&a.out)?,
        shard_dir: abs(&a.shard_dir)?,
        cpus_per_task: a.cpus_per_task,
        partition: a.partition.clone(),
        time: a.time.clone(),
        mem: a.mem.clone(),
        account: a.account.clone(),
        binary,
        name: a.name.clone(),
    };
    plan.validate()?;
    if a.submit {
        let s = mpcrl::slurm::submit(&plan)?;
        println!("array_job={}", s.array_job);
        println!("merge_job={}", s.merge_job);
        eprintln!(
            "submitted {} (array) and {} (merge after every task succeeds); scripts in {}",
            s.array_job,
            s.merge_job,
            plan.shard_dir.display()
        );
    } else {
        println!("# array job: sbatch array.sbatch");
        print!("{}", plan.array_script());
        println!("\n# merge job: sbatch --dependency=afterok:<array job id> merge.sbatch");
        print!("{}", plan.merge_script());
    }
    Ok(())
}
