//! The manifest of a report set: the files one command wrote into one folder (`mpcrl run`,
//! `tune`, `bench`, `report merge | page`), each with its sha256, so that a folder whose files
//! come from different runs, or whose write stopped half-way (a full disk, a kill), is refused by
//! every reader instead of being shown.
//!
//! A writer calls [`begin`] before its first file: it replaces any earlier manifest with one
//! marked incomplete. It then writes its files (each through a temporary file and a rename) and
//! calls [`seal`] last, which hashes them and writes the complete manifest. A reader calls
//! [`verify`]: an incomplete manifest, a listed file missing or with other bytes, is an error
//! naming the file. A folder with no manifest at all was written before manifests existed (or
//! by hand); it is read with a warning ([`SetState::Unsealed`]).

use std::collections::BTreeMap;
use std::io::Read;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::input::InputError;

/// The manifest's file name inside a report folder.
pub const MANIFEST: &str = "manifest.json";
/// Its format tag.
pub const FORMAT: &str = "mpcrl-report-set/1";
/// The most files a manifest lists.
const MAX_FILES: usize = 10_000;

/// What a report folder's manifest says.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Manifest {
    /// [`FORMAT`].
    pub format: String,
    /// Which command wrote the set (`run`, `tune`, `bench`, `page`).
    pub command: String,
    /// False from [`begin`] until [`seal`]: a set being written, or one whose write stopped.
    pub complete: bool,
    /// Path relative to the folder (with `/`) → sha256 of its bytes (hex).
    pub files: BTreeMap<String, String>,
}

/// The sha256 (hex) of a file's bytes, read in blocks.
pub fn file_sha256(path: &Path) -> std::io::Result<String> {
    use sha2::{Digest, Sha256};
    let mut f = std::fs::File::open(path)?;
    let mut h = Sha256::new();
    let mut buf = vec![0u8; 1 << 16];
    loop {
        let n = f.read(&mut buf)?;
        if n == 0 {
            break;
        }
        h.update(&buf[..n]);
    }
    Ok(format!("{:x}", h.finalize()))
}

fn write(out: &Path, m: &Manifest) -> std::io::Result<()> {
    let text = serde_json::to_string_pretty(m).map_err(std::io::Error::other)?;
    crate::io::write_atomic(&out.join(MANIFEST), text.as_bytes())
}

/// Marks the set in `out` as being written (replacing any earlier manifest), before the first
/// file of a new set is written; the folder is created.
pub fn begin(out: &Path, command: &str) -> std::io::Result<()> {
    std::fs::create_dir_all(out)?;
    write(
        out,
        &Manifest {
            format: FORMAT.into(),
            command: command.into(),
            complete: false,
            files: BTreeMap::new(),
        },
    )
}

/// The name of `path` relative to `out`, with `/` between components.
fn relative(out: &Path, path: &Path) -> std::io::Result<String> {
    let rel = path.strip_prefix(out).map_err(|_| {
        std::io::Error::other(format!(
            "{} is not inside the report folder {}",
            path.display(),
            out.display()
        ))
    })?;
    let parts: Vec<String> = rel
        .components()
        .map(|c| c.as_os_str().to_string_lossy().into_owned())
        .collect();
    Ok(parts.join("/"))
}

/// Hashes `files` (paths inside `out`) and writes the complete manifest: the set's last write.
pub fn seal(out: &Path, command: &str, files: &[PathBuf]) -> std::io::Result<Manifest> {
    let mut listed = BTreeMap::new();
    for f in files {
        let digest = file_sha256(f)
            .map_err(|e| std::io::Error::new(e.kind(), format!("{}: {e}", f.display())))?;
        listed.insert(relative(out, f)?, digest);
    }
    let m = Manifest {
        format: FORMAT.into(),
        command: command.into(),
        complete: true,
        files: listed,
    };
    write(out, &m)?;
    Ok(m)
}

/// What [`verify`] found in a report folder.
#[derive(Clone, Debug, PartialEq)]
pub enum SetState {
    /// A complete manifest whose every file is there with its bytes.
    Sealed(Manifest),
    /// No manifest: a folder written before manifests existed, or by hand. Readers go on and
    /// say so ([`unsealed_warning`]).
    Unsealed,
}

/// The warning a reader prints for an [`SetState::Unsealed`] folder.
pub fn unsealed_warning(dir: &Path) -> String {
    format!(
        "warning: {}: no {MANIFEST}, so its files cannot be checked to come from one run \
         (written before manifests existed, or by hand)",
        crate::escape::terminal(&dir.display().to_string())
    )
}

/// Checks the report set in `dir` against its manifest: the manifest must be complete and
/// every listed file must be there with the listed sha256. The error names the manifest or the
/// first file that differs.
pub fn verify(dir: &Path) -> Result<SetState, InputError> {
    let path = dir.join(MANIFEST);
    let origin = path.display().to_string();
    match std::fs::symlink_metadata(&path) {
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(SetState::Unsealed),
        _ => {}
    }
    let m: Manifest = crate::input::read_json(&path)?;
    let bad = |msg: String| InputError::File {
        path: origin.clone(),
        msg,
    };
    if m.format != FORMAT {
        return Err(InputError::field(
            &origin,
            "format",
            format!("`{}` is not `{FORMAT}`", crate::escape::terminal(&m.format)),
        ));
    }
    if !m.complete {
        return Err(bad(format!(
            "the report set is incomplete: `mpcrl {}` stopped while writing it (a full disk, a \
             kill), so its files may come from different runs; run the command again",
            crate::escape::terminal(&m.command)
        )));
    }
    if m.files.len() > MAX_FILES {
        return Err(bad(format!(
            "lists {} files, over {MAX_FILES}",
            m.files.len()
        )));
    }
    for (name, want) in &m.files {
        let rel = Path::new(name);
        if rel.is_absolute()
            || rel
                .components()
                .any(|c| !matches!(c, std::path::Component::Normal(_)))
        {
            return Err(bad(format!(
                "lists `{}`, which is not a path inside the folder",
                crate::escape::terminal(name)
            )));
        }
        check_listed(dir, name, want)?;
    }
    Ok(SetState::Sealed(m))
}

/// Checks only the listed `sources` of the set in `dir` (the stored JSON a page is redrawn from,
/// `report page`): each one the manifest lists must have its listed bytes. The derived files
/// may be missing or stale, since they are all written again, and an incomplete or missing
/// manifest is no error for the same reason.
pub fn verify_sources(dir: &Path, sources: &[&str]) -> Result<(), InputError> {
    let path = dir.join(MANIFEST);
    if std::fs::symlink_metadata(&path).is_err() {
        return Ok(());
    }
    let m: Manifest = crate::input::read_json(&path)?;
    if !m.complete {
        return Ok(());
    }
    for name in sources {
        if let Some(want) = m.files.get(*name) {
            check_listed(dir, name, want)?;
        }
    }
    Ok(())
}

/// Checks that the file `name` listed in the manifest of `dir` is a readable regular file whose
/// sha256 is `want`; the error names the file.
fn check_listed(dir: &Path, name: &str, want: &str) -> Result<(), InputError> {
    let file = dir.join(name);
    let err = |msg: String| InputError::File {
        path: file.display().to_string(),
        msg,
    };
    crate::io::check_input(&file, crate::io::MAX_RECORDING)
        .map_err(|e| err(format!("listed in {MANIFEST} but unreadable: {e}")))?;
    let got = file_sha256(&file).map_err(|e| err(e.to_string()))?;
    if got != want {
        return Err(err(format!(
            "its bytes are not those {MANIFEST} lists (sha256 {}…, listed {}…): the file was \
             changed, or comes from another run, after the set was written",
            &got[..12],
            crate::escape::terminal(&want.chars().take(12).collect::<String>())
        )));
    }
    Ok(())
}

/// Whether `dir` has no manifest at all (a folder [`verify`] reads as [`SetState::Unsealed`]),
/// without reading anything: for the warning a command prints ([`unsealed_warning`]).
pub fn is_unsealed(dir: &Path) -> bool {
    std::fs::symlink_metadata(dir.join(MANIFEST))
        .is_err_and(|e| e.kind() == std::io::ErrorKind::NotFound)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_sealed_set_verifies_and_a_changed_file_or_an_unfinished_write_does_not() {
        let d = tempfile::tempdir().unwrap();
        let out = d.path();
        assert_eq!(verify(out).unwrap(), SetState::Unsealed);
        begin(out, "run").unwrap();
        std::fs::write(out.join("report.json"), "{}").unwrap();
        std::fs::create_dir_all(out.join("figures")).unwrap();
        std::fs::write(out.join("figures/a.svg"), "<svg/>").unwrap();
        // written but not sealed: a stopped write
        let e = verify(out).unwrap_err().to_string();
        assert!(e.contains("incomplete") && e.contains(MANIFEST), "{e}");
        let files = [out.join("report.json"), out.join("figures/a.svg")];
        let m = seal(out, "run", &files).unwrap();
        assert_eq!(m.files.len(), 2);
        assert!(m.files.contains_key("figures/a.svg"));
        assert!(matches!(verify(out).unwrap(), SetState::Sealed(_)));
        std::fs::write(out.join("figures/a.svg"), "<svg></svg>").unwrap();
        let e = verify(out).unwrap_err().to_string();
        assert!(e.contains("a.svg") && e.contains("not those"), "{e}");
        std::fs::remove_file(out.join("figures/a.svg")).unwrap();
        let e = verify(out).unwrap_err().to_string();
        assert!(e.contains("a.svg") && e.contains("unreadable"), "{e}");
    }

    #[test]
    fn a_manifest_naming_a_file_outside_its_folder_is_refused() {
        let d = tempfile::tempdir().unwrap();
        let m = Manifest {
            format: FORMAT.into(),
            command: "run".into(),
            complete: true,
            files: [("../x".to_string(), "00".to_string())].into(),
        };
        write(d.path(), &m).unwrap();
        let e = verify(d.path()).unwrap_err().to_string();
        assert!(e.contains("not a path inside"), "{e}");
    }
}
