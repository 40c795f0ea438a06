//! Reading input: the error that names the file, line or field of bad input ([`InputError`]),
//! the bounded readers of text and JSON files, and the checks of a number's range every reader
//! shares. Everything that reads user files (problems, experiments, episodes, recordings) builds
//! on this module and on [`crate::io`]; nothing here knows a robot.

use std::path::Path;

use serde::de::DeserializeOwned;

/// Bad input: a file that cannot be read or parsed, or a field with a bad value.
#[derive(Debug, thiserror::Error)]
pub enum InputError {
    /// The file could not be read.
    #[error("{}: {cause}", crate::escape::terminal(path))]
    Io {
        /// File path.
        path: String,
        /// The I/O error (in the message, not a separate source: printed once).
        cause: std::io::Error,
    },
    /// The file is not valid JSON/TOML.
    #[error("{}: {msg}", crate::escape::terminal(path))]
    Syntax {
        /// File path.
        path: String,
        /// Parser message (with line and column).
        msg: String,
    },
    /// A line of a text file is bad.
    #[error("{}: line {line}: {msg}", crate::escape::terminal(path))]
    Line {
        /// File path.
        path: String,
        /// 1-based line number.
        line: u64,
        /// What is wrong.
        msg: String,
    },
    /// A record of a binary file (a bag message) is bad.
    #[error("{}: record {record}: {msg}", crate::escape::terminal(path))]
    Record {
        /// File path.
        path: String,
        /// Record number or id.
        record: u64,
        /// What is wrong.
        msg: String,
    },
    /// The file as a whole is unusable (wrong format, empty, corrupt).
    #[error("{}: {msg}", crate::escape::terminal(path))]
    File {
        /// File path.
        path: String,
        /// What is wrong.
        msg: String,
    },
    /// A field is missing or has a bad value.
    #[error("{}: field `{field}`: {msg}", crate::escape::terminal(path))]
    Field {
        /// File path (or `command line`).
        path: String,
        /// Field name, with an index where it helps (`state[1]`).
        field: String,
        /// What is wrong.
        msg: String,
    },
}

impl InputError {
    /// A field error.
    pub fn field(path: &str, field: impl Into<String>, msg: impl Into<String>) -> Self {
        InputError::Field {
            path: path.to_string(),
            field: field.into(),
            msg: msg.into(),
        }
    }
}

/// Reads a text input (experiment, episode, problem, critic, oracle files) through
/// [`crate::io::read_text_input`] with [`crate::io::MAX_TEXT_INPUT`], the error naming the file.
pub fn read_text(path: &Path) -> Result<String, InputError> {
    crate::io::read_text_input(path, crate::io::MAX_TEXT_INPUT).map_err(|source| InputError::Io {
        path: path.display().to_string(),
        cause: source,
    })
}

/// Checks a recording (CSV, `.db3`, zip) with [`crate::io::check_input`] and
/// [`crate::io::MAX_RECORDING`] before it is opened, the error naming the file.
pub fn check_recording(path: &Path) -> Result<(), InputError> {
    crate::io::check_input(path, crate::io::MAX_RECORDING).map_err(|source| InputError::Io {
        path: path.display().to_string(),
        cause: source,
    })
}

/// Reads a JSON file into `T`. Falls back to JSON5 only to read `NaN`/`Infinity` literals, so
/// that validation can name the field that holds them.
pub fn read_json<T: DeserializeOwned>(path: &Path) -> Result<T, InputError> {
    let p = path.display().to_string();
    let text = read_text(path)?;
    parse_json(&p, &text)
}

/// Parses JSON text (see [`read_json`]); `origin` names the source in errors.
pub fn parse_json<T: DeserializeOwned>(origin: &str, text: &str) -> Result<T, InputError> {
    let syntax = |inner: &serde_json::Error| -> InputError {
        let what = if inner.is_eof() {
            "truncated or empty JSON"
        } else {
            "invalid JSON"
        };
        InputError::Syntax {
            path: origin.to_string(),
            msg: format!("{what}: {inner}"),
        }
    };
    let mut de = serde_json::Deserializer::from_str(text);
    let value = match serde_path_to_error::deserialize::<_, T>(&mut de) {
        Ok(v) => v,
        Err(e) => {
            let path = e.path().to_string();
            let inner = e.into_inner();
            if inner.is_syntax() || inner.is_eof() {
                // NaN and Infinity are not JSON: read them as JSON5 so validation can name the
                // field; but not text nested past serde_json's limit, which the JSON5 parser
                // would follow until the stack overflows (an abort, not an error)
                if nesting(text) > MAX_NESTING {
                    return Err(syntax(&inner));
                }
                return json5::from_str::<T>(text).map_err(|_| syntax(&inner));
            }
            return Err(if path == "." || path.is_empty() {
                InputError::Syntax {
                    path: origin.to_string(),
                    msg: inner.to_string(),
                }
            } else {
                InputError::field(origin, path, inner.to_string())
            });
        }
    };
    de.end().map_err(|e| syntax(&e))?;
    Ok(value)
}

/// The deepest nesting of lists and tables a JSON input may have (serde_json's own limit).
const MAX_NESTING: usize = 128;

/// The deepest nesting of `[` and `{` in `text`, outside strings, in one pass.
fn nesting(text: &str) -> usize {
    let (mut depth, mut max, mut in_str, mut escaped) = (0usize, 0usize, false, false);
    for b in text.bytes() {
        if in_str {
            match b {
                _ if escaped => escaped = false,
                b'\\' => escaped = true,
                b'"' => in_str = false,
                _ => {}
            }
            continue;
        }
        match b {
            b'"' => in_str = true,
            b'[' | b'{' => {
                depth += 1;
                max = max.max(depth);
            }
            b']' | b'}' => depth = depth.saturating_sub(1),
            _ => {}
        }
    }
    max
}

/// The largest magnitude any number of an input may have (a pose, a weight, a time, a critic
/// weight, a recorded position): products of a few such numbers over 10⁸ steps stay far inside
/// f64, so no cost, objective or report figure overflows to `inf`.
pub const MAX_MAGNITUDE: f64 = 1e12;

/// A number written on a command line or in a list (`1.5`, ` 2`); the error quotes it as given.
pub fn number(text: &str) -> Result<f64, String> {
    text.trim()
        .parse::<f64>()
        .map_err(|_| format!("`{text}` is not a number"))
}

/// Comma-separated numbers (`1, 2.5,3`), each read by [`number`].
pub fn numbers(text: &str) -> Result<Vec<f64>, String> {
    text.split(',').map(number).collect()
}

/// Whether `v` is a finite number within [`MAX_MAGNITUDE`].
pub fn in_range(v: f64) -> bool {
    v.is_finite() && v.abs() <= MAX_MAGNITUDE
}

/// "not a finite number" or "above 10¹² in magnitude": why `v` fails [`in_range`].
pub fn out_of_range(v: f64) -> String {
    if v.is_finite() {
        format!("{v:e} is above the limit of 1e12 in magnitude")
    } else {
        format!("not a finite number ({v})")
    }
}

/// Validates a list of `len` numbers within [`MAX_MAGNITUDE`], the error naming the element.
pub(crate) fn finite_list(
    origin: &str,
    field: &str,
    v: Option<&[f64]>,
    len: usize,
) -> Result<Vec<f64>, InputError> {
    let v = v.ok_or_else(|| InputError::field(origin, field, "missing"))?;
    if v.len() != len {
        return Err(InputError::field(
            origin,
            field,
            format!("expected {len} numbers, got {}", v.len()),
        ));
    }
    if let Some(i) = v.iter().position(|x| !in_range(*x)) {
        return Err(InputError::field(
            origin,
            format!("{field}[{i}]"),
            out_of_range(v[i]),
        ));
    }
    Ok(v.to_vec())
}

/// Validates a finite number > 0 (at most [`MAX_MAGNITUDE`]).
pub fn positive(origin: &str, field: &str, v: Option<f64>) -> Result<f64, InputError> {
    match v {
        None => Err(InputError::field(origin, field, "missing")),
        Some(x) if in_range(x) && x > 0.0 => Ok(x),
        Some(x) => Err(InputError::field(
            origin,
            field,
            format!("must be a finite number > 0 and at most 1e12, got {x:e}"),
        )),
    }
}
