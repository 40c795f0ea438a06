//! Every CasADi peer of `benches/peers/peers.py` against the fine-step oracle (IPOPT's optima from
//! 8 starts at tol 1e-10 in `reports/reference/bench/fine_cases.json`): each peer, at the
//! tolerance the kept bench holds it at (`reports/reference/bench/bench.json`), solves every case
//! cold from zero; every answer the harness verifies must have its objective within 1e-6 of the
//! optimum, as `tests/fine_oracle.rs` asks of the backends. A peer the kept bench held at a
//! matched tolerance must verify every case; one that matched none (its failures counted in the
//! bench) must verify at least as many cases as the bench counted, and its failures are printed.
//!
//! The peers need Python with CasADi 3.8.2: `MPCRL_PEERS_PYTHON`, else `target/peers-venv` (made by
//! `benches/peers/run.sh`). Without it the test skips with a message, except under CI (or
//! `MPCRL_REQUIRE_PEERS=1`), where it fails.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

use mpcrl::bench::peers::{load_fine, verify_cold, PEER_NAMES};
use mpcrl::results::peers::RTI_PEER;

const FINE: &str = "reports/reference/bench/fine_cases.json";
const BENCH: &str = "reports/reference/bench/bench.json";

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// A Python that imports CasADi, or `None` (with a message) when absent and not required.
fn python() -> Option<PathBuf> {
    let candidates: Vec<PathBuf> = std::env::var_os("MPCRL_PEERS_PYTHON")
        .map(PathBuf::from)
        .into_iter()
        .chain(std::iter::once(root().join("target/peers-venv/bin/python")))
        .collect();
    for p in candidates {
        let ok = Command::new(&p)
            .args(["-c", "import casadi"])
            .output()
            .is_ok_and(|o| o.status.success());
        if ok {
            return Some(p);
        }
    }
    let required = common::ci() || std::env::var("MPCRL_REQUIRE_PEERS").is_ok_and(|v| v == "1");
    assert!(
        !required,
        "no Python with CasADi (CI and MPCRL_REQUIRE_PEERS=1 require it): set MPCRL_PEERS_PYTHON or run benches/peers/run.sh"
    );
    eprintln!(
        "skipping: no Python with CasADi (set MPCRL_PEERS_PYTHON, or run benches/peers/run.sh to make target/peers-venv)"
    );
    None
}

/// A peer as the kept bench holds it: its tolerance, whether every cold answer verified there, and
/// how many did.
struct Held {
    name: String,
    tol: f64,
    all_verified: bool,
    verified: usize,
}

/// Each peer's tolerance in the kept bench: the matched one, or (none matched) the tightest tried,
/// where its failures are counted.
fn held_tolerances() -> Vec<Held> {
    let text = std::fs::read_to_string(root().join(BENCH)).unwrap();
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    let peers = v["fine"]["peers"]["peers"]
        .as_array()
        .expect("the kept bench has a peers comparison");
    peers
        .iter()
        .filter(|p| p["name"] != RTI_PEER)
        .map(|p| {
            let name = p["name"].as_str().unwrap().to_string();
            let tried: Vec<(f64, usize)> = p["tried"]
                .as_array()
                .unwrap_or_else(|| panic!("the kept bench tried no tolerance of {name}"))
                .iter()
                .map(|t| (t[0].as_f64().unwrap(), t[1].as_u64().unwrap() as usize))
                .collect();
            let all_verified = p["all_verified"].as_bool().unwrap();
            let tol = if all_verified {
                p["matched"].as_f64().unwrap()
            } else {
                tried.iter().map(|t| t.0).fold(f64::INFINITY, f64::min)
            };
            let verified = tried
                .iter()
                .find(|t| t.0 == tol)
                .unwrap_or_else(|| panic!("{name}: its tolerance {tol:e} is not among those tried"))
                .1;
            Held {
                name,
                tol,
                all_verified,
                verified,
            }
        })
        .collect()
}

#[test]
fn every_peer_reaches_the_fine_step_optima_and_is_verified() {
    let Some(py) = python() else { return };
    let held = held_tolerances();
    for name in PEER_NAMES.iter().filter(|n| **n != RTI_PEER) {
        assert!(
            held.iter().any(|h| h.name == *name),
            "{name} is not in the kept bench"
        );
    }
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("peers.json");
    let at: Vec<String> = held
        .iter()
        .map(|h| format!("{}={:e}", h.name, h.tol))
        .collect();
    let run = Command::new(&py)
        .arg(root().join("benches/peers/peers.py"))
        .arg(root().join(FINE))
        .arg(&out)
        .args(["--at", &at.join(",")])
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "peers.py failed: {}",
        String::from_utf8_lossy(&run.stderr)
    );
    let fine = load_fine(Path::new(&root().join(FINE))).unwrap();
    let verified = verify_cold(&out, &fine).unwrap();
    let mut failures = Vec::new();
    for h in &held {
        let name = &h.name;
        let Some(v) = verified.iter().find(|v| &v.peer == name) else {
            failures.push(format!("{name}: no answers"));
            continue;
        };
        assert_eq!(v.tolerance, Some(h.tol), "{name} ran at another tolerance");
        assert_eq!(v.cases.len(), fine.len(), "{name}: not every case answered");
        let mut unverified = Vec::new();
        for (case, (ok, gap, _)) in &v.cases {
            if !ok {
                unverified.push(*case);
            } else if gap.is_nan() || *gap > 1e-6 {
                // a verified answer must be the oracle's optimum
                failures.push(format!(
                    "{name} at {:e}, case {case}: verified, but {gap:.2e} from the oracle's optimum",
                    h.tol
                ));
            }
        }
        let now = v.cases.len() - unverified.len();
        if h.all_verified && !unverified.is_empty() {
            failures.push(format!(
                "{name} at {:e}: the kept bench verified every case, now cases {unverified:?} fail",
                h.tol
            ));
        } else if now < h.verified {
            failures.push(format!(
                "{name} at {:e}: {now} cases verify, the kept bench counted {}",
                h.tol, h.verified
            ));
        } else if !unverified.is_empty() {
            // the bench counts these as failures of the peer (its profile and ratios); reported
            eprintln!(
                "{name} at {:e}: cases {unverified:?} unverified, counted as failures in the bench",
                h.tol
            );
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}
