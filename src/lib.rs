//! mpcrl: a benchmark harness for predictive controllers of a differential-drive robot.
//!
//! The actor problems of MPC, rollout Q-learning (RQL) and stacked Q-learning (SQL) are written
//! once ([`actor::ActorProblem`], an [`mpcrl_solvers::Nlp`]) and solved by interchangeable
//! backends from [`mpcrl_solvers`]. One runner ([`runner::Stepper`]) solves every actor problem
//! of the harness and judges each result itself; episodes ([`episode`]) close the loop over a
//! plant ([`plant`]) with a TD critic ([`critic`]), replays ([`replay`]) give every backend the
//! same logged states, and [`accuracy`] compares backends at equal accuracy.
//!
//! The `mpcrl` binary only parses arguments and prints: each command calls one entry point here
//! ([`solve::solve_file`], [`episode::run`], [`dataset::inspect`], [`replay::run`], [`fit::fit`],
//! [`experiment::job::execute`] for a run, its shards and their merge, [`bench::run_into`],
//! [`tune::run_into`], [`study::run_into`], [`page::rewrite`], [`drive::drive_into`]); the
//! jobs take their folder's lock and write their manifests, and what they produce is typed in
//! [`results`].
#![warn(missing_docs)]
// index loops mirror the formulas in numerical kernels
#![allow(clippy::needless_range_loop)]

pub mod accuracy;
pub mod actor;
pub mod bench;
pub mod claims;
pub mod config;
pub mod cost;
pub mod critic;
pub mod dataset;
pub mod drive;
pub mod dual;
pub mod environment;
pub mod episode;
pub mod error;
pub mod escape;
pub mod experiment;
pub mod figures;
pub mod fit;
pub mod identify;
pub mod input;
pub mod interrupt;
pub mod io;
pub mod lock;
pub mod model;
pub mod nonfinite;
pub mod offline;
pub mod output;
pub mod page;
pub mod plant;
pub mod predict;
pub mod problem;
pub mod progress;
pub mod replay;
pub mod report;
pub mod results;
pub mod runner;
pub mod slurm;
pub mod solve;
pub mod stats;
pub mod study;
pub mod tune;

pub use mpcrl_solvers as solvers;
