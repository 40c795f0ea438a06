//! The `mpcrl` command line: parses the arguments and runs the command (see [`cli`]).

mod cli;

use std::process::ExitCode;

use clap::Parser;
use cli::{Cli, Command};

fn main() -> ExitCode {
    let result = match &Cli::parse().command {
        Command::Solve(a) => cli::solve::exec(a),
        Command::Episode(a) => cli::episode::exec(a),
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
            eprintln!("error: {}", mpcrl::error::shorten(&format!("{e:#}")));
            ExitCode::FAILURE
        }
    }
}
