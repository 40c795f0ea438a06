//! `mpcrl report`: summarize a report, merge sharded runs, compare two reports.

use std::path::PathBuf;

use anyhow::Result;
use clap::Subcommand;

#[derive(Subcommand)]
pub enum ReportCommand {
    /// Markdown tables of a report (DIR/report.json).
    Summarize {
        /// Report folder or file.
        dir: PathBuf,
    },
    /// Merge the episode files of sharded runs (`mpcrl run --shard I/N`) and write the full report:
    /// the shards must have run this experiment (their manifests and every episode's settings are
    /// checked); no episode is computed unless --compute-missing; the report's probes and replays
    /// are computed from the merged episodes, as `run` computes them.
    Merge {
        /// Experiment file the shards ran (default: the embedded paper.toml).
        #[arg(long)]
        config: Option<PathBuf>,
        /// Output folder of the merged report.
        #[arg(long)]
        out: PathBuf,
        /// Parallel work for probes and replays.
        #[arg(long)]
        jobs: Option<usize>,
        /// Also compute the planned episodes that no shard holds (by default merge computes no
        /// episode and names every one missing, unreadable or of other settings).
        #[arg(long)]
        compute_missing: bool,
        /// The shards' output folders.
        #[arg(required = true)]
        shards: Vec<PathBuf>,
    },
    /// Print the path of DIR/report.html (the page of a run, bench or tune); with --launch, also
    /// open it in the desktop's browser (xdg-open, or $BROWSER).
    Open {
        /// Output folder of `mpcrl run`, `bench` or `tune`.
        dir: PathBuf,
        /// Open the page in a browser, where a display exists.
        #[arg(long)]
        launch: bool,
    },
    /// Redraw the figures, the Markdown and report.html of a `bench` or `tune` folder from its
    /// stored bench.json (with ipopt.json when present) or tune.json: no measurement is repeated.
    Page {
        /// Output folder of `mpcrl bench` or `mpcrl tune`.
        dir: PathBuf,
    },
    /// Latency ratios, cost differences and new failures of report B against report A.
    Compare {
        /// Baseline report.
        a: PathBuf,
        /// New report.
        b: PathBuf,
        /// Exit with status 1 when B has new failures or misses groups of A.
        #[arg(long)]
        fail_on_regression: bool,
        /// Also a regression: a group whose mean cost differs from A's by more than this
        /// fraction of it, or whose shares of stabilised episodes or verified solves differ by
        /// more than it (e.g. 1e-6).
        #[arg(long, value_parser = parse_tolerance)]
        cost_tolerance: Option<f64>,
    },
}

/// Runs `report summarize`, `report merge`, `report open` or `report compare`.
pub fn exec(cmd: &ReportCommand) -> Result<()> {
    match cmd {
        ReportCommand::Summarize { dir } => {
            let r = mpcrl::report::load(dir)?;
            super::warn_unsealed(dir);
            print!("{}", mpcrl::report::summarize(&r));
            Ok(())
        }
        ReportCommand::Merge {
            config,
            out,
            jobs,
            compute_missing,
            shards,
        } => super::run::run(&super::run::Run {
            config: config.as_deref(),
            out: Some(out.clone()),
            jobs: *jobs,
            quiet: true,
            shard: None,
            merge: Some(super::run::Merge {
                shards,
                compute_missing: *compute_missing,
            }),
        }),
        ReportCommand::Open { dir, launch } => open(dir, *launch),
        ReportCommand::Page { dir } => page(dir),
        ReportCommand::Compare {
            a,
            b,
            fail_on_regression,
            cost_tolerance,
        } => {
            let (ra, rb) = (mpcrl::report::load(a)?, mpcrl::report::load(b)?);
            super::warn_unsealed(a);
            super::warn_unsealed(b);
            let (text, regressions) = mpcrl::report::compare_within(&ra, &rb, *cost_tolerance);
            print!("{text}");
            if *fail_on_regression && regressions > 0 {
                anyhow::bail!(
                    "{regressions} group(s) regressed (new failures, missing, or outside the tolerance)"
                );
            }
            Ok(())
        }
    }
}

fn open(dir: &std::path::Path, launch: bool) -> Result<()> {
    let page = if dir.is_dir() {
        dir.join("report.html")
    } else {
        dir.to_path_buf()
    };
    // a page whose set is incomplete or mixed is not shown
    mpcrl::report::manifest::verify(mpcrl::io::folder_of(&page))?;
    super::warn_unsealed(&page);
    if !page.is_file() {
        anyhow::bail!(
            "{}: no report page (`mpcrl run`, `bench` and `tune` write report.html in their --out folder)",
            page.display()
        );
    }
    let abs = std::path::absolute(&page)?;
    println!("{}", abs.display());
    if launch {
        let display = ["DISPLAY", "WAYLAND_DISPLAY"]
            .iter()
            .any(|v| std::env::var_os(v).is_some_and(|x| !x.is_empty()));
        let browser = std::env::var_os("BROWSER").filter(|b| !b.is_empty());
        let cmd = match (&browser, display) {
            (Some(b), _) => b.clone(),
            (None, true) => "xdg-open".into(),
            (None, false) => {
                anyhow::bail!("no display and no $BROWSER: open the path above in a browser")
            }
        };
        std::process::Command::new(&cmd)
            .arg(&abs)
            .stdin(std::process::Stdio::null())
            .spawn()
            .map_err(|e| anyhow::anyhow!("{}: {e}", cmd.to_string_lossy()))?;
    }
    Ok(())
}

fn page(dir: &std::path::Path) -> Result<()> {
    let page = mpcrl::page::rewrite(dir, &|l| eprintln!("{l}"))?;
    println!("{}", std::path::absolute(page)?.display());
    Ok(())
}

/// A relative tolerance: a finite number in [0, 1].
fn parse_tolerance(s: &str) -> Result<f64, String> {
    let v: f64 = s.trim().parse().map_err(|e| format!("{e}"))?;
    if !(0.0..=1.0).contains(&v) {
        return Err(format!(
            "must lie in 0 ..= 1, got {}",
            mpcrl::escape::number(v)
        ));
    }
    Ok(v)
}
