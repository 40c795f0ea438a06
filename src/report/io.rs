//! Reading a report back.

use std::path::Path;

use super::schema::{Report, SCHEMA_VERSION};
use crate::input::InputError;

/// Reads `DIR/report.json` (or a report file) and checks its schema version. The folder's
/// report set is checked against its manifest first ([`super::manifest::verify`]): an
/// incomplete set, or a file that differs from the one listed, is refused; a folder with no
/// manifest is read (the CLI warns: [`super::manifest::is_unsealed`]).
pub fn load(path: &Path) -> Result<Report, InputError> {
    let file = if path.is_dir() {
        path.join("report.json")
    } else {
        path.to_path_buf()
    };
    let folder = crate::io::folder_of(&file);
    if file.file_name().is_some_and(|n| n == "report.json") {
        super::manifest::verify(folder)?;
    }
    #[derive(serde::Deserialize)]
    struct Version {
        schema_version: Option<u32>,
    }
    let v: Version = crate::input::read_json(&file)?;
    if v.schema_version != Some(SCHEMA_VERSION) {
        return Err(InputError::field(
            &file.display().to_string(),
            "schema_version",
            format!(
                "{} is not the supported {SCHEMA_VERSION} (rerun `mpcrl run` to rewrite it)",
                v.schema_version
                    .map_or_else(|| "missing".to_string(), |n| n.to_string())
            ),
        ));
    }
    crate::input::read_json(&file)
}
