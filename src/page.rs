//! `mpcrl report page`: a bench's or a tune's page (and its whole set) drawn again from the
//! stored results it was written with, under the folder's lock.

use std::path::{Path, PathBuf};

use crate::error::HarnessError;

/// Redraws the set of `dir` from its bench.json (with ipopt.json) or tune.json: locks the
/// folder (a stale lock taken over is said through `note`), verifies those sources against the
/// manifest, checks them and writes the set again. Returns the page's path.
pub fn rewrite(dir: &Path, note: &dyn Fn(&str)) -> Result<PathBuf, HarnessError> {
    // the page and the manifest are rewritten: no other writer may hold the folder meanwhile
    let _lock = crate::lock::take(dir, "report page", None, note)?;
    let (bench, tune) = (dir.join("bench.json"), dir.join("tune.json"));
    // the page is redrawn only from the stored results the set was written with
    crate::report::manifest::verify_sources(dir, &["bench.json", "ipopt.json", "tune.json"])?;
    let written = if bench.is_file() {
        let b: crate::results::bench::Bench = crate::input::read_json(&bench)?;
        b.check(&bench.display().to_string())?;
        let ip = dir.join("ipopt.json");
        let ipopt = ip
            .is_file()
            .then(|| crate::bench::read_ipopt(&ip))
            .transpose()?;
        crate::bench::write(&b, ipopt.as_ref(), dir)
    } else if tune.is_file() {
        let t: crate::results::tune::Tune = crate::input::read_json(&tune)?;
        crate::tune::write(&t, dir)
    } else {
        return Err(HarnessError::Refused {
            msg: format!(
                "{}: neither bench.json nor tune.json (a run's page is written by `mpcrl run`)",
                crate::escape::terminal(&dir.display().to_string())
            ),
        });
    };
    written.map_err(HarnessError::written)?;
    Ok(dir.join("report.html"))
}
