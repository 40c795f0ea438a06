//! The library's progress ([`mpcrl::progress::Progress`]) rendered as an indicatif bar on
//! stderr.

use std::sync::Arc;

use indicatif::{ProgressBar, ProgressStyle};
use mpcrl::progress::Progress;

/// A bar on stderr.
#[derive(Debug)]
pub struct Bar(ProgressBar);

impl Progress for Bar {
    fn begin(&self, total: u64) {
        self.0.set_length(total);
        self.0.set_position(0);
    }
    fn phase(&self, name: &str) {
        self.0.set_message(name.to_string());
    }
    fn advance(&self, n: u64) {
        self.0.inc(n);
    }
    fn end(&self) {
        self.0.finish_and_clear();
    }
    fn note(&self, line: &str) {
        self.0.suspend(|| eprintln!("{line}"));
    }
}

/// No bar, the notes on stderr (`--quiet`).
#[derive(Debug)]
pub struct Notes;

impl Progress for Notes {
    fn note(&self, line: &str) {
        eprintln!("{line}");
    }
}

/// A bar over `n` recordings (the dataset commands: predict, identify, critic fit).
pub fn recordings(n: usize) -> ProgressBar {
    let pb = ProgressBar::new(n as u64);
    pb.set_style(
        ProgressStyle::with_template("{elapsed} [{bar:30}] {pos}/{len} recordings")
            .expect("static template"),
    );
    pb
}

/// The paths written, for the closing line of a command.
pub fn paths(written: &[std::path::PathBuf]) -> String {
    written
        .iter()
        .map(|p| p.display().to_string())
        .collect::<Vec<_>>()
        .join(", ")
}

/// A bar, or nothing when `quiet`.
pub fn bar(quiet: bool) -> Arc<dyn Progress> {
    if quiet {
        return Arc::new(Notes);
    }
    let b = ProgressBar::new(0);
    b.set_style(
        ProgressStyle::with_template("{elapsed_precise} [{bar:40}] {pos}/{len} {msg} (eta {eta})")
            .expect("static template")
            .progress_chars("=> "),
    );
    Arc::new(Bar(b))
}

/// The end of a dataset command (identify, predict): its summary on stdout, then the files
/// that were not recordings and one line of counts, time and the files written on stderr.
pub fn finished(
    summary: &str,
    not_recordings: &[String],
    counts: std::fmt::Arguments<'_>,
    started: std::time::Instant,
    written: &[std::path::PathBuf],
) {
    print!("{summary}");
    for f in not_recordings {
        eprintln!("not a recording, left out: {f}");
    }
    eprintln!(
        "{counts} in {:.1} s -> {}",
        started.elapsed().as_secs_f64(),
        paths(written)
    );
}
