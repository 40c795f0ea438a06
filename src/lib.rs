//! mpcrl: a benchmark harness for predictive controllers of a differential-drive robot.
//!
//! The actor problems of MPC, rollout Q-learning (RQL) and stacked Q-learning (SQL) are written
//! once ([`actor::ActorProblem`], an [`mpcrl_solvers::Nlp`]) and solved by interchangeable
//! backends from [`mpcrl_solvers`]. The episode runner ([`episode`]) closes the loop over a
//! plant ([`plant`]) with a TD critic ([`critic`]).
//!
//! The `mpcrl` binary only parses arguments and prints: each command calls one entry point here
//! ([`solve::solve_file`], [`episode::run`], [`dataset::inspect`], [`replay::run`], [`fit::fit`],
//! [`experiment::run`] with [`output::write_report`], [`output::merge_shards`], [`bench::run`],
//! [`tune::run`]).
#![warn(missing_docs)]
// index loops mirror the formulas in numerical kernels
#![allow(clippy::needless_range_loop)]

pub mod actor;
pub mod bench;
pub mod cost;
pub mod critic;
pub mod dataset;
pub mod dual;
pub mod episode;
pub mod experiment;
pub mod figures;
pub mod fit;
pub mod model;
pub mod output;
pub mod plant;
pub mod problem;
pub mod replay;
pub mod report;
pub mod solve;
pub mod stats;
pub mod tune;

pub use mpcrl_solvers as solvers;
