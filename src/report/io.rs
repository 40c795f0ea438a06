//! Reading a report back: the one reader of the CLI and of Python's `read_report`.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use super::manifest::SetState;
use crate::input::InputError;
use crate::results::report::{Report, SCHEMA_VERSION};

/// reports/schema.json, the JSON Schema every report.json must meet.
pub const SCHEMA: &str = include_str!("../../reports/schema.json");

/// The tidy tables a report folder may hold beside report.json (episodes.csv and groups.csv
/// are written by every run; steps.csv only when steps are kept).
pub const TABLES: [&str; 3] = ["episodes.csv", "groups.csv", "steps.csv"];

/// The most schema violations an error lists.
const MAX_LISTED: usize = 5;

fn validator() -> &'static jsonschema::Validator {
    static V: OnceLock<jsonschema::Validator> = OnceLock::new();
    V.get_or_init(|| {
        let schema: serde_json::Value =
            serde_json::from_str(SCHEMA).expect("reports/schema.json is JSON (tests/docs.rs)");
        jsonschema::validator_for(&schema).expect("reports/schema.json is a schema")
    })
}

/// A report folder as a reader gets it, every check passed.
pub struct ReportSet {
    /// The report.json read.
    pub file: PathBuf,
    /// Whether the folder is sealed by a complete manifest (else read with a warning:
    /// [`super::manifest::unsealed_warning`]).
    pub sealed: bool,
    /// report.json as JSON.
    pub json: serde_json::Value,
    /// report.json as the report.
    pub report: Report,
    /// The tidy tables of [`TABLES`] present, by name: regular files within the size limit.
    pub tables: BTreeMap<String, PathBuf>,
}

/// Refuses a report whose `schema_version` is missing or not [`SCHEMA_VERSION`].
fn check_version(origin: &str, json: &serde_json::Value) -> Result<(), InputError> {
    let version = json.get("schema_version");
    if version.and_then(serde_json::Value::as_u64) != Some(SCHEMA_VERSION.into()) {
        let got = match version {
            None if !json.is_object() => format!("missing (the file holds {})", kind(json)),
            None => "missing".to_string(),
            Some(v) => crate::escape::terminal(&v.to_string()),
        };
        return Err(InputError::field(
            origin,
            "schema_version",
            format!(
                "{got} is not the supported {SCHEMA_VERSION} (rerun `mpcrl run` to rewrite it)"
            ),
        ));
    }
    Ok(())
}

/// Refuses a report that does not meet reports/schema.json, listing the first violations.
fn check_schema(origin: &str, json: &serde_json::Value) -> Result<(), InputError> {
    let errors: Vec<String> = validator()
        .iter_errors(json)
        .take(MAX_LISTED + 1)
        .map(|e| {
            let at = e.instance_path.to_string();
            let at = if at.is_empty() { "/".to_string() } else { at };
            crate::escape::terminal(&format!("at {at}: {e}"))
        })
        .collect();
    if !errors.is_empty() {
        let more = if errors.len() > MAX_LISTED {
            "; …"
        } else {
            ""
        };
        return Err(InputError::File {
            path: origin.to_string(),
            msg: format!(
                "does not meet reports/schema.json: {}{more}",
                errors[..errors.len().min(MAX_LISTED)].join("; ")
            ),
        });
    }
    Ok(())
}

/// Refuses a report that holds a group more than once.
fn check_unique_groups(origin: &str, report: &Report) -> Result<(), InputError> {
    let mut seen = BTreeSet::new();
    for (k, g) in report.groups.iter().enumerate() {
        if !seen.insert(super::compare::key(g)) {
            return Err(InputError::field(
                origin,
                format!("groups[{k}]"),
                format!(
                    "repeats the group {} {} {} ms critic {}: a report has each group once",
                    g.controller,
                    g.backend,
                    g.horizon_ms,
                    g.critic.name()
                ),
            ));
        }
    }
    Ok(())
}

/// The tidy tables of [`TABLES`] present in `folder`, each checked a regular file within the
/// size limit.
fn read_tables(folder: &Path) -> Result<BTreeMap<String, PathBuf>, InputError> {
    let mut tables = BTreeMap::new();
    for name in TABLES {
        let p = folder.join(name);
        match std::fs::symlink_metadata(&p) {
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => continue,
            _ => {}
        }
        crate::io::check_input(&p, crate::io::MAX_RECORDING).map_err(|cause| InputError::Io {
            path: p.display().to_string(),
            cause,
        })?;
        tables.insert(name.to_string(), p);
    }
    Ok(tables)
}

/// Reads `DIR/report.json` (or a report file) with every check a reader makes: the folder's
/// report set against its manifest ([`super::manifest::verify`]: an incomplete set, or a file
/// that differs from the one listed, is refused; a folder with no manifest is read, and the
/// caller warns); the file a regular one within the size limit; its schema version; the
/// whole of it against reports/schema.json ([`SCHEMA`]) and its groups unique, sealed or not
/// (an unsealed folder may hold anything); the tidy tables beside it regular files too. Each
/// error names the file and, where there is one, the field.
pub fn read_set(path: &Path) -> Result<ReportSet, InputError> {
    let file = if path.is_dir() {
        path.join("report.json")
    } else {
        path.to_path_buf()
    };
    let folder = crate::io::folder_of(&file).to_path_buf();
    let origin = file.display().to_string();
    let named = file.file_name().is_some_and(|n| n == "report.json");
    let sealed = named && matches!(super::manifest::verify(&folder)?, SetState::Sealed(_));
    let json: serde_json::Value = crate::input::read_json(&file)?;
    check_version(&origin, &json)?;
    check_schema(&origin, &json)?;
    let report: Report = crate::input::parse_json(&origin, &json.to_string())?;
    check_unique_groups(&origin, &report)?;
    let tables = if named {
        read_tables(&folder)?
    } else {
        BTreeMap::new()
    };
    Ok(ReportSet {
        file,
        sealed,
        json,
        report,
        tables,
    })
}

/// What a JSON value is, for an error.
fn kind(v: &serde_json::Value) -> &'static str {
    match v {
        serde_json::Value::Null => "null",
        serde_json::Value::Bool(_) => "a boolean",
        serde_json::Value::Number(_) => "a number",
        serde_json::Value::String(_) => "a string",
        serde_json::Value::Array(_) => "a list",
        serde_json::Value::Object(_) => "a table",
    }
}

/// The report of [`read_set`].
pub fn load(path: &Path) -> Result<Report, InputError> {
    read_set(path).map(|s| s.report)
}
