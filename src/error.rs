//! The harness's error type: bad input, a backend that could not be built or run, and output I/O.
//!
//! [`InputError`] (defined in [`crate::input`], re-exported here) names the file, line or field
//! of bad input. [`HarnessError`] adds what is not the user's input: a backend that refused its
//! settings or problem, and writing outputs.

use mpcrl_solvers::{BackendKind, SolverError};

pub use crate::input::InputError;

/// Everything that can stop a harness operation.
#[derive(Debug, thiserror::Error)]
pub enum HarnessError {
    /// Bad input (file, line or field named).
    #[error(transparent)]
    Input(#[from] InputError),
    /// A backend could not be built or could not run.
    #[error("backend {backend}: {cause}")]
    Solver {
        /// Which backend.
        backend: BackendKind,
        /// Why (in the message, not a separate source: printed once).
        cause: SolverError,
    },
    /// Writing an output (a report, step records, an episode file) failed.
    #[error("{}: {cause}", crate::escape::terminal(path))]
    Io {
        /// What was being written.
        path: String,
        /// The I/O error (in the message, not a separate source: printed once).
        cause: std::io::Error,
    },
    /// Writing an output failed with an I/O error that names its file itself (a writer's).
    #[error("{cause}")]
    Written {
        /// The I/O error (in the message, not a separate source: printed once).
        cause: std::io::Error,
    },
    /// Stopped by SIGINT or SIGTERM ([`crate::interrupt`]) before the work was done.
    #[error("stopped by {}: the files written are whole; run the same command again to resume", crate::interrupt::signal_name(*signal))]
    Interrupted {
        /// The signal's number.
        signal: i32,
    },
    /// The plant failed (a live robot's link or odometry): the message names the topic or domain.
    #[error("robot: {msg}")]
    Plant {
        /// What went wrong.
        msg: String,
    },
    /// A command refused before doing its work (a locked output folder, an output over an
    /// input, shards of another experiment, a baseline that does not read): the message whole.
    #[error("{msg}")]
    Refused {
        /// Why.
        msg: String,
    },
    /// Anything else the harness itself could not do (thread pool, serialisation).
    #[error("{what}: {msg}")]
    Internal {
        /// What failed.
        what: String,
        /// Why.
        msg: String,
    },
}

impl HarnessError {
    /// `Err(Interrupted)` when a stop was asked for ([`crate::interrupt::requested`]).
    pub fn check_interrupt() -> Result<(), HarnessError> {
        if crate::interrupt::requested() {
            Err(HarnessError::Interrupted {
                signal: crate::interrupt::signal().unwrap_or(2),
            })
        } else {
            Ok(())
        }
    }

    /// An output I/O error at `path`.
    pub fn io(path: impl std::fmt::Display, source: std::io::Error) -> Self {
        HarnessError::Io {
            path: path.to_string(),
            cause: source,
        }
    }

    /// An output I/O error whose message names its file already (a writer's error).
    pub fn written(source: std::io::Error) -> Self {
        HarnessError::Written { cause: source }
    }
}

/// The longest line of an error message kept whole (in characters).
pub const MAX_MESSAGE_LINE: usize = 300;
/// The most lines of an error message kept.
pub const MAX_MESSAGE_LINES: usize = 60;

/// An error message fit to print: every control character but the line breaks shown escaped
/// ([`crate::escape::terminal`]: input bytes quoted in a message cannot drive the terminal),
/// every number written with more than 17 digits (a 300-digit
/// `1e300`) in scientific form, every line cut at [`MAX_MESSAGE_LINE`] characters and the message at
/// [`MAX_MESSAGE_LINES`] lines, each cut saying how much was left out.
pub fn shorten(msg: &str) -> String {
    let lines: Vec<&str> = msg.lines().collect();
    let mut out: Vec<String> = lines
        .iter()
        .take(MAX_MESSAGE_LINES)
        .map(|l| cut_line(&short_numbers(&crate::escape::terminal(l))))
        .collect();
    if lines.len() > MAX_MESSAGE_LINES {
        out.push(format!(
            "… ({} more lines)",
            lines.len() - MAX_MESSAGE_LINES
        ));
    }
    out.join("\n")
}

fn cut_line(l: &str) -> String {
    let n = l.chars().count();
    if n <= MAX_MESSAGE_LINE {
        return l.to_string();
    }
    let head: String = l.chars().take(MAX_MESSAGE_LINE).collect();
    format!("{head}… ({} more characters)", n - MAX_MESSAGE_LINE)
}

/// Rewrites each number (a run of digits with at most one `.`) of more than 17 digits as
/// `d.dddddde±x`, unless it is part of a word (a path, a name).
fn short_numbers(l: &str) -> String {
    let b = l.as_bytes();
    let mut out = String::with_capacity(l.len());
    let (mut i, mut last) = (0, 0);
    while i < b.len() {
        if !b[i].is_ascii_digit() {
            i += 1;
            continue;
        }
        let start = i;
        let mut dot = false;
        while i < b.len() && (b[i].is_ascii_digit() || (b[i] == b'.' && !dot)) {
            dot |= b[i] == b'.';
            i += 1;
        }
        let token = l[start..i].trim_end_matches('.');
        let end = start + token.len();
        let digits = token.bytes().filter(u8::is_ascii_digit).count();
        // digits inside a word (a path, a name, a digest) are left as they are
        let wordy = |c: u8| c.is_ascii_alphanumeric() || matches!(c, b'_' | b'/' | b'\\' | b'.');
        let inside = (start > 0 && wordy(b[start - 1]))
            || (start > 1 && b[start - 1] == b'-' && wordy(b[start - 2]))
            || b.get(end)
                .is_some_and(|&c| c.is_ascii_alphanumeric() || c == b'_');
        if digits > 17 && !inside {
            if let Ok(v) = token.parse::<f64>() {
                out.push_str(&l[last..start]);
                out.push_str(&format!("{v:.6e}"));
                last = end;
            }
        }
        i = end.max(start + 1);
    }
    out.push_str(&l[last..]);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn long_numbers_and_lines_are_cut() {
        let big = format!("got {}", 1e300);
        assert!(big.len() > 300);
        assert_eq!(shorten(&big), "got 1.000000e300");
        assert_eq!(
            shorten(&format!("x = -{}, y = 0.5", 2.5e40)),
            "x = -2.500000e40, y = 0.5"
        );
        // digits in a path or a name stay as they are
        let path = "/data/run-1717171717123456789/x.toml: id r12345678901234567890x";
        assert_eq!(shorten(path), path);
        assert_eq!(shorten(&format!("(got {})", 1e25)), "(got 1.000000e25)");
        // short numbers, digests and versions stay as they are
        let s = "line 12: 0.1 s, 1.2.3, sha 3f9a0012";
        assert_eq!(shorten(s), s);
        let long = "a".repeat(200_000);
        let c = shorten(&long);
        assert!(c.starts_with(&"a".repeat(MAX_MESSAGE_LINE)));
        assert!(c.ends_with(&format!(
            "… ({} more characters)",
            200_000 - MAX_MESSAGE_LINE
        )));
        let many = "x\n".repeat(1000);
        let c = shorten(&many);
        assert_eq!(c.lines().count(), MAX_MESSAGE_LINES + 1);
        assert!(c.ends_with(&format!("({} more lines)", 1000 - MAX_MESSAGE_LINES)));
        // escape sequences quoted from an input are shown, not sent
        assert_eq!(
            shorten("bad name `\u{1b}[2J`\nnext"),
            "bad name `\\u{1b}[2J`\nnext"
        );
        // multi-byte characters are cut on a character boundary
        assert!(shorten(&"é".repeat(1000)).starts_with('é'));
    }
}
