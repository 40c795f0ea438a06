//! Where each setting of an experiment comes from: the `[sources]` table of an experiment file.
//! Every value is one of
//!
//! - `paper: …` — stated by the seed paper (Dobriborsci & Osinenko, arXiv:2108.04857; its
//!   IFAC-PapersOnLine 55(10), 2022 version adds a third author), with what it states;
//! - `rcognita: …` — taken from rcognita, the paper's code, with the file;
//! - `chosen: …` — this project's choice, with why.
//!
//! The kinds are typed; a key that is no setting of the experiment is an error naming it. The
//! report carries the table (`settings.experiment.sources`) and its summary prints it.

use std::collections::BTreeMap;
use std::fmt;

use serde::{Deserialize, Deserializer, Serialize, Serializer};

/// Who fixed a setting.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum SourceKind {
    /// Stated by the paper.
    Paper,
    /// Taken from rcognita.
    Rcognita,
    /// Chosen by this project.
    Chosen,
}

impl SourceKind {
    /// Every kind, in the order reports list them.
    pub const ALL: [SourceKind; 3] = [SourceKind::Paper, SourceKind::Rcognita, SourceKind::Chosen];

    /// The prefix written in the file.
    pub fn name(self) -> &'static str {
        match self {
            SourceKind::Paper => "paper",
            SourceKind::Rcognita => "rcognita",
            SourceKind::Chosen => "chosen",
        }
    }

    /// How reports say it.
    pub fn phrase(self) -> &'static str {
        match self {
            SourceKind::Paper => "stated by the paper",
            SourceKind::Rcognita => "taken from rcognita",
            SourceKind::Chosen => "chosen here",
        }
    }
}

/// The source of one setting: its kind and what supports it (the paper's statement, rcognita's
/// file, or the reason for the choice).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct SettingSource {
    /// Who fixed it.
    pub kind: SourceKind,
    /// What supports it.
    pub note: String,
}

impl std::str::FromStr for SettingSource {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let (k, note) = s
            .split_once(':')
            .ok_or_else(|| format!("`{s}`: expected `paper: …`, `rcognita: …` or `chosen: …`"))?;
        let kind = SourceKind::ALL
            .into_iter()
            .find(|x| x.name() == k.trim())
            .ok_or_else(|| {
                format!(
                    "`{}` is no source (expected paper, rcognita or chosen)",
                    k.trim()
                )
            })?;
        let note = note.trim();
        if note.is_empty() {
            return Err(format!("`{s}`: say what supports it after the colon"));
        }
        Ok(SettingSource {
            kind,
            note: note.to_string(),
        })
    }
}

impl fmt::Display for SettingSource {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}", self.kind.name(), self.note)
    }
}

impl Serialize for SettingSource {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

impl<'de> Deserialize<'de> for SettingSource {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let s = String::deserialize(d)?;
        s.parse().map_err(serde::de::Error::custom)
    }
}

/// The sources of an experiment's settings, by setting name.
pub type Sources = BTreeMap<String, SettingSource>;

/// The settings an experiment file may set (the keys a `[sources]` table may name).
pub const SETTINGS: &[&str] = &[
    "name",
    "controllers",
    "backends",
    "horizons_s",
    "pred_step",
    "dt",
    "duration",
    "goal",
    "starts",
    "runs",
    "seed",
    "noise_std",
    "actuator_lag",
    "plant",
    "plant_draws",
    "weights",
    "gamma",
    "profile",
    "critic_buffer",
    "critic_features",
    "critic_ridge",
    "critic_period",
    "critic_init",
    "critic_bounds",
    "critic_pairing",
    "critic_file",
    "pretrained_backends",
    "learning_episodes",
    "probe_every",
    "backend",
    "replay",
    "baseline",
    "deadline",
    "critic_max_weight",
    "faults",
    "stationarity_tol",
];

/// The settings of each kind, in file order of [`SETTINGS`].
pub fn by_kind(sources: &Sources) -> Vec<(SourceKind, Vec<&str>)> {
    SourceKind::ALL
        .into_iter()
        .map(|k| {
            let names = SETTINGS
                .iter()
                .copied()
                .filter(|s| sources.get(*s).is_some_and(|x| x.kind == k))
                .collect();
            (k, names)
        })
        .collect()
}
