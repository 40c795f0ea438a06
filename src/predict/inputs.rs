//! The recordings a prediction runs on, and the robot of each.
//!
//! A path is a recording (a file, a bag folder, a zip), or a folder of them. A folder holding
//! `csv/index.csv` (the layout of `../shared/datasets/turtlebot3`) stands for the converted
//! recordings that index lists, each once; a folder holding `index.csv` with `csv` and `robot`
//! columns likewise; any other folder for the recordings found below it (sorted; a bag folder is
//! one recording; a file whose first line is no recording's header is listed as not a recording
//! and left out). A zip holding several bags stands for each of them, unless `--member` names
//! one. The robot comes from the `robot` column of the index of the tree the recording lies in
//! (its converted CSV or its raw file); a recording outside such a tree is `unknown`.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use crate::dataset::{detect, zip_members, EMBEDDED_NAME};
use crate::input::InputError;

/// The robot of a recording found in no index.
pub const UNKNOWN_ROBOT: &str = "unknown";

/// The robot of the embedded dataset.
pub const EMBEDDED_ROBOT: &str = "simulated (embedded default dataset)";

/// One recording to run on.
#[derive(Clone, Debug, PartialEq)]
pub struct Input {
    /// Its path.
    pub path: PathBuf,
    /// The bag inside a zip holding several.
    pub member: Option<String>,
    /// The robot (an index's `robot` column, else [`UNKNOWN_ROBOT`]).
    pub robot: String,
    /// The controller that drove it, where the index's `notes` say (`controller=…`).
    pub controller: Option<String>,
}

/// The recordings of `paths`, and the files left out as not recordings.
#[derive(Clone, Debug, Default)]
pub struct Inputs {
    /// The recordings, in order.
    pub recordings: Vec<Input>,
    /// Files found in folders that are not recordings (their first line is no known header).
    pub not_recordings: Vec<String>,
}

/// Expands `paths` (see the module documentation); `member` picks the bag of every zip.
pub fn expand(paths: &[PathBuf], member: Option<&str>) -> Result<Inputs, InputError> {
    let mut out = Inputs::default();
    let mut robots = Robots::default();
    for p in paths {
        if p == Path::new(EMBEDDED_NAME) && !p.exists() {
            out.recordings.push(Input {
                path: p.clone(),
                member: None,
                robot: EMBEDDED_ROBOT.to_string(),
                controller: None,
            });
            continue;
        }
        let meta = std::fs::metadata(p).map_err(|cause| InputError::Io {
            path: p.display().to_string(),
            cause,
        })?;
        if meta.is_dir() && !p.join("metadata.yaml").exists() {
            let before = out.recordings.len();
            if let Some((index, root)) = index_of_folder(p) {
                for r in index_rows(&index)? {
                    out.recordings.push(Input {
                        path: root.join(&r.csv),
                        member: None,
                        controller: r.controller(),
                        robot: r.robot,
                    });
                }
            } else {
                let mut seen = Vec::new();
                walk(p, member, (&mut robots, &mut seen), &mut out)?;
            }
            if out.recordings.len() == before {
                return Err(InputError::File {
                    path: p.display().to_string(),
                    msg: "folder holds no recordings".into(),
                });
            }
        } else {
            push_recording(p, member, &mut robots, &mut out.recordings)?;
        }
    }
    Ok(out)
}

/// The index a folder stands for and the root its paths are relative to.
fn index_of_folder(dir: &Path) -> Option<(PathBuf, PathBuf)> {
    let nested = dir.join("csv").join("index.csv");
    if nested.is_file() {
        return Some((nested, dir.to_path_buf()));
    }
    let own = dir.join("index.csv");
    let parent = dir.parent()?.to_path_buf();
    (own.is_file() && read_index(&own).is_ok()).then_some((own, parent))
}

/// The `(csv, robot)` columns of an index.
fn read_index(path: &Path) -> Result<Vec<(String, String)>, InputError> {
    Ok(index_rows(path)?
        .into_iter()
        .map(|r| (r.csv, r.robot))
        .collect())
}

struct IndexRow {
    csv: String,
    robot: String,
    source: String,
    raw: Vec<String>,
    notes: String,
}

impl IndexRow {
    /// The controller the notes name (`controller=pid, trajectory=…`).
    fn controller(&self) -> Option<String> {
        self.notes
            .split(',')
            .find_map(|p| p.trim().strip_prefix("controller="))
            .map(|c| c.trim().to_string())
            .filter(|c| !c.is_empty())
    }
}

fn index_rows(path: &Path) -> Result<Vec<IndexRow>, InputError> {
    let p = path.display().to_string();
    let bad = |msg: String| InputError::File {
        path: p.clone(),
        msg,
    };
    let text = crate::io::read_text_input(path, crate::io::MAX_TEXT_INPUT).map_err(|cause| {
        InputError::Io {
            path: p.clone(),
            cause,
        }
    })?;
    let mut rdr = csv::Reader::from_reader(text.as_bytes());
    let h = rdr
        .headers()
        .map_err(|e| bad(format!("unreadable header: {e}")))?
        .clone();
    let col = |n: &str| h.iter().position(|c| c == n);
    let (Some(ci), Some(ri)) = (col("csv"), col("robot")) else {
        return Err(bad("an index needs the columns `csv` and `robot`".into()));
    };
    let (si, wi, ni) = (col("source"), col("raw"), col("notes"));
    let mut rows = Vec::new();
    for rec in rdr.records() {
        let r = rec.map_err(|e| bad(e.to_string()))?;
        let get = |i: Option<usize>| i.and_then(|i| r.get(i)).unwrap_or("").to_string();
        rows.push(IndexRow {
            csv: get(Some(ci)),
            robot: get(Some(ri)),
            source: get(si),
            raw: serde_json::from_str(&get(wi)).unwrap_or_default(),
            notes: get(ni),
        });
    }
    Ok(rows)
}

/// The recordings below `dir`, sorted, into `out`; `seen` holds the folders walked (canonical),
/// so that a link back up the tree is walked once.
fn walk(
    dir: &Path,
    member: Option<&str>,
    (robots, seen): (&mut Robots, &mut Vec<PathBuf>),
    out: &mut Inputs,
) -> Result<(), InputError> {
    if let Ok(c) = std::fs::canonicalize(dir) {
        if seen.contains(&c) {
            return Ok(());
        }
        seen.push(c);
    }
    let mut entries: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|cause| InputError::Io {
            path: dir.display().to_string(),
            cause,
        })?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            !p.file_name()
                .is_some_and(|n| n.to_string_lossy().starts_with('.'))
        })
        .collect();
    entries.sort();
    for p in entries {
        if p.is_dir() {
            if p.join("metadata.yaml").exists() {
                push_recording(&p, member, robots, &mut out.recordings)?;
            } else {
                walk(&p, member, (&mut *robots, &mut *seen), out)?;
            }
        } else if p.is_file() {
            match detect(&p) {
                Ok(_) => push_recording(&p, member, robots, &mut out.recordings)?,
                Err(InputError::Line {
                    line: 1, ref msg, ..
                }) if msg.starts_with("unrecognised header") => {
                    out.not_recordings.push(p.display().to_string());
                }
                Err(e) => return Err(e),
            }
        }
    }
    Ok(())
}

/// `path` (a file or a bag folder), each bag of a zip holding several unless `member` picks one.
fn push_recording(
    path: &Path,
    member: Option<&str>,
    robots: &mut Robots,
    out: &mut Vec<Input>,
) -> Result<(), InputError> {
    let (robot, controller) = robots.of(path);
    let members = match member {
        Some(m) => vec![Some(m.to_string())],
        None => {
            let names = zip_members(path)?;
            if names.len() > 1 {
                names.into_iter().map(Some).collect()
            } else {
                vec![None]
            }
        }
    };
    for m in members {
        out.push(Input {
            path: path.to_path_buf(),
            member: m,
            robot: robot.clone(),
            controller: controller.clone(),
        });
    }
    Ok(())
}

/// The robots of the indexes met so far, by the canonical path of each converted and raw file.
#[derive(Default)]
struct Robots {
    /// Index roots read (canonical), so each is read once.
    roots: Vec<PathBuf>,
    by_path: HashMap<PathBuf, (String, Option<String>)>,
}

impl Robots {
    /// The robot and controller of the recording at `path`, from the index of the tree it
    /// lies in.
    fn of(&mut self, path: &Path) -> (String, Option<String>) {
        let Ok(canon) = std::fs::canonicalize(path) else {
            return (UNKNOWN_ROBOT.to_string(), None);
        };
        for a in canon.ancestors().skip(1) {
            let index = a.join("csv").join("index.csv");
            if index.is_file() && !self.roots.iter().any(|r| r == a) {
                self.roots.push(a.to_path_buf());
                self.learn(a, &index);
            }
        }
        self.by_path
            .get(&canon)
            .cloned()
            .unwrap_or_else(|| (UNKNOWN_ROBOT.to_string(), None))
    }

    /// Reads the index of the tree at `root` (an unreadable index teaches nothing).
    fn learn(&mut self, root: &Path, index: &Path) {
        let Ok(rows) = index_rows(index) else {
            return;
        };
        for r in rows {
            let mut files = vec![root.join(&r.csv)];
            let base = root.join("raw").join(r.source.replace('/', "__"));
            for raw in &r.raw {
                let f = base.join(raw);
                // a bag kept as a folder is listed by its files, read as the folder
                if let Some(dir) = f.parent().filter(|_| raw.ends_with("metadata.yaml")) {
                    files.push(dir.to_path_buf());
                }
                files.push(f);
            }
            for f in files {
                if let Ok(c) = std::fs::canonicalize(&f) {
                    self.by_path.insert(c, (r.robot.clone(), r.controller()));
                }
            }
        }
    }
}
