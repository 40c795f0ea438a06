//! The `mpcrl` command line: parses the arguments and runs the command (see [`cli`]).

mod cli;

use std::process::ExitCode;

use clap::Parser;
use cli::{Cli, Command};

fn main() -> ExitCode {
    let cli = Cli::parse();
    // the resumable commands stop at the next step on SIGINT/SIGTERM (a second signal exits)
    if matches!(
        &cli.command,
        Command::Run(_)
            | Command::Tune(_)
            | Command::Study(_)
            | Command::Report(cli::report::ReportCommand::Merge { .. })
            | Command::Episode(_)
    ) {
        if let Err(e) = mpcrl::interrupt::install() {
            eprintln!("warning: no SIGINT/SIGTERM handler: {e}");
        }
    }
    if matches!(&cli.command, Command::Drive(_)) {
        if let Err(e) = mpcrl::interrupt::install_for_robot() {
            eprintln!("warning: no SIGINT/SIGTERM handler: {e}");
        }
    }
    let result = match &cli.command {
        Command::Solve(a) => cli::solve::exec(a),
        Command::Episode(a) => cli::episode::exec(a),
        Command::Drive(a) => cli::drive::exec(a),
        Command::Dataset(c) => cli::dataset::exec(c),
        Command::Replay(a) => cli::replay::exec(a),
        Command::Critic(c) => cli::critic::exec(c),
        Command::Run(a) => cli::run::exec(a),
        Command::Report(c) => cli::report::exec(c),
        Command::Bench(a) => cli::bench::exec(a),
        Command::Tune(a) => cli::tune::exec(a),
        Command::Slurm(a) => cli::slurm::exec(a),
        Command::Study(a) => cli::study::exec(a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            if let Some(mpcrl::error::HarnessError::Interrupted { signal }) = e.downcast_ref() {
                eprintln!("{e}");
                // the shell's convention: 128 + the signal's number
                return ExitCode::from(128 + (*signal as u8));
            }
            eprintln!("error: {}", mpcrl::error::shorten(&format!("{e:#}")));
            ExitCode::FAILURE
        }
    }
}
