//! The one list of backends.
//!
//! Each [`Entry`] names a backend and holds everything the harness needs of it: its typed
//! settings with their defaults, its constructor, how it honours the bounds and what it is. The
//! harness refers to a backend only by its [`BackendKind`], a key into this list, and to its
//! settings only through [`BackendSettings`]. A backend is added by its file in this crate and one
//! [`Entry`] in [`builtin`], or, from outside the crate, one call of [`register`].

use std::fmt;
use std::str::FromStr;
use std::sync::{LazyLock, PoisonError, RwLock, RwLockReadGuard};

use serde::de::{DeserializeOwned, Error as _};
use serde::{Deserialize, Deserializer, Serialize, Serializer};
use serde_json::{Map, Value};

use crate::backend::{Backend, SolverError};
use crate::{Lbfgs, LbfgsSettings, NelderMead, NelderMeadSettings, Panoc, PanocSettings};
use crate::{Sqp, SqpSettings};

type Build = dyn Fn(&Value) -> Result<Box<dyn Backend + Send>, SolverError> + Send + Sync;
type Canonical = dyn Fn(Value) -> Result<Value, String> + Send + Sync;
type Bounds = dyn Fn(&Value) -> String + Send + Sync;

/// One backend of the registry: its name, settings, constructor, bounds text and provenance.
pub struct Entry {
    name: &'static str,
    about: &'static str,
    iterates_to_convergence: bool,
    tolerance: Option<&'static str>,
    defaults: Value,
    canonical: Box<Canonical>,
    build: Box<Build>,
    bounds: Box<Bounds>,
}

impl Entry {
    /// A backend named `name` (the key of the command line, experiment files and reports),
    /// described by `about` (method and provenance), with typed settings `S` whose defaults are
    /// `defaults`, built by `build` and whose bounds handling `bounds` writes from its settings.
    ///
    /// `S` must deserialise from a complete or partial table (`#[serde(default)]`) and refuse
    /// unknown fields (`#[serde(deny_unknown_fields)]`).
    pub fn new<S>(
        name: &'static str,
        about: &'static str,
        defaults: S,
        build: fn(S) -> Result<Box<dyn Backend + Send>, SolverError>,
        bounds: fn(&S) -> String,
    ) -> Entry
    where
        S: Serialize + DeserializeOwned + 'static,
    {
        let typed = |v: &Value| S::deserialize(v).map_err(|e| e.to_string());
        Entry {
            name,
            about,
            iterates_to_convergence: true,
            tolerance: None,
            defaults: serde_json::to_value(&defaults).unwrap_or(Value::Null),
            canonical: Box::new(move |v| {
                let s = typed(&v)?;
                serde_json::to_value(&s).map_err(|e| e.to_string())
            }),
            build: Box::new(move |v| {
                let s = typed(v).map_err(|reason| SolverError::Settings {
                    field: "settings",
                    reason,
                })?;
                build(s)
            }),
            bounds: Box::new(move |v| match typed(v) {
                Ok(s) => bounds(&s),
                Err(e) => format!("(settings not readable: {e})"),
            }),
        }
    }

    /// Marks a backend whose planned end is a fixed number of iterations (sqp-rti): the harness
    /// does not count an unverified point of it as a failure.
    pub fn single_iteration(mut self) -> Entry {
        self.iterates_to_convergence = false;
        self
    }

    /// Names the setting that is the backend's stopping tolerance, which the bench's
    /// equal-accuracy comparison sweeps.
    pub fn tolerance_setting(mut self, field: &'static str) -> Entry {
        self.tolerance = Some(field);
        self
    }
}

fn boxed<B: Backend + Send + 'static>(
    b: Result<B, SolverError>,
) -> Result<Box<dyn Backend + Send>, SolverError> {
    Ok(Box::new(b?))
}

/// The built-in backends as one list: each line makes a [`BackendKind`] constant and its
/// registry entry, so the constants' keys are the entries' positions by construction.
macro_rules! builtin {
    ($( $(#[$doc:meta])* $konst:ident => $entry:expr ),* $(,)?) => {
        /// The built-in backends' positions, in the list's order.
        #[allow(non_camel_case_types, clippy::upper_case_acronyms)]
        #[repr(u16)]
        enum Builtin { $($konst),* }

        impl BackendKind {
            $( $(#[$doc])* pub const $konst: BackendKind = BackendKind(Builtin::$konst as u16); )*
        }

        /// The backends of this crate, in the order of reports and the command line.
        fn builtin() -> Vec<Entry> {
            vec![$($entry),*]
        }
    };
}

builtin! {
    /// Sequential quadratic programming with Clarabel QP subproblems.
    SQP => Entry::new("sqp", "sequential quadratic programming; box QPs by KKT-checked active-set steps, Clarabel when no guess passes (this crate)",
        SqpSettings::default(), |s| boxed(Sqp::new(s)), SqpSettings::bounds_handling),
    /// SQP's real-time iteration.
    SQP_RTI => Entry::new("sqp-rti", "SQP's real-time iteration: one QP step per control step from the shifted solution (acados' SQP-RTI)",
        SqpSettings { max_iter: 1, ..SqpSettings::default() }, |s| boxed(Sqp::real_time_iteration(s)), SqpSettings::bounds_handling).single_iteration(),
    /// argmin L-BFGS.
    LBFGS => Entry::new("lbfgs", "argmin's L-BFGS with a Moré–Thuente line search over a sine reparameterisation of the box",
        LbfgsSettings::default(), |s| boxed(Lbfgs::new(s)), LbfgsSettings::bounds_handling).tolerance_setting("tol_stationary"),
    /// argmin Nelder–Mead.
    NELDER_MEAD => Entry::new("nelder-mead", "argmin's Nelder–Mead simplex with restarts, projection and a penalty",
        NelderMeadSettings::default(), |s| boxed(NelderMead::new(s)), NelderMeadSettings::bounds_handling),
    /// OpEn's PANOC.
    PANOC => Entry::new("panoc", "OpEn's PANOC (optimization_engine), the external peer",
        PanocSettings::default(), |s| boxed(Panoc::new(s)), PanocSettings::bounds_handling).tolerance_setting("tolerance"),
}

static REGISTRY: LazyLock<RwLock<Vec<&'static Entry>>> = LazyLock::new(|| {
    let entries = builtin().into_iter().map(|e| &*Box::leak(Box::new(e)));
    RwLock::new(entries.collect())
});

/// The registry's entries, read in place (no copy of the list): the guard is held only as long
/// as the caller's expression; a registration that panicked leaves the list whole (entries are
/// only pushed), so a poisoned lock is read as it is.
fn entries() -> RwLockReadGuard<'static, Vec<&'static Entry>> {
    REGISTRY.read().unwrap_or_else(PoisonError::into_inner)
}

/// Adds a backend to the registry (after the built-in ones) and returns its key. Refused when
/// the name is taken.
pub fn register(entry: Entry) -> Result<BackendKind, String> {
    let mut r = match REGISTRY.write() {
        Ok(r) => r,
        Err(poisoned) => poisoned.into_inner(),
    };
    if r.iter().any(|e| e.name == entry.name) {
        return Err(format!(
            "a backend named `{}` is registered already",
            entry.name
        ));
    }
    let index = u16::try_from(r.len()).map_err(|_| "too many backends".to_string())?;
    r.push(Box::leak(Box::new(entry)));
    Ok(BackendKind(index))
}

/// Which backend: a key into the registry, ordered as the registry lists them. Strings appear
/// only at the command line and file boundary.
#[derive(Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct BackendKind(u16);

impl BackendKind {
    fn entry(self) -> &'static Entry {
        // a BackendKind is made only here (the constants, `all`, `named`, `from_index`,
        // `register`) and the registry never shrinks: every key names its own entry, and no
        // index is ever taken for another backend's
        entries()[usize::from(self.0)]
    }

    /// The backend at position `index` of the registry; an index past the last registered
    /// backend is an error naming the count.
    pub fn from_index(index: usize) -> Result<BackendKind, String> {
        let n = entries().len();
        if index >= n {
            return Err(format!(
                "no backend at index {index}: {n} are registered (0 ..= {})",
                n - 1
            ));
        }
        u16::try_from(index)
            .map(BackendKind)
            .map_err(|_| format!("no backend at index {index}"))
    }

    /// Every registered backend, in the order of reports and the command line.
    pub fn all() -> Vec<BackendKind> {
        (0..entries().len())
            .filter_map(|i| u16::try_from(i).ok().map(BackendKind))
            .collect()
    }

    /// The backend of a name, if one is registered.
    pub fn named(name: &str) -> Option<BackendKind> {
        let i = entries().iter().position(|e| e.name == name)?;
        u16::try_from(i).ok().map(BackendKind)
    }

    /// The position in the registry (colours of figures, tables).
    pub fn index(self) -> usize {
        usize::from(self.0)
    }

    /// The name used on the command line and in reports.
    pub fn name(self) -> &'static str {
        self.entry().name
    }

    /// What the backend is: method and provenance.
    pub fn about(self) -> &'static str {
        self.entry().about
    }

    /// Whether the backend iterates to convergence (all but a real-time iteration).
    pub fn iterates_to_convergence(self) -> bool {
        self.entry().iterates_to_convergence
    }

    /// The setting that is the backend's stopping tolerance, if it names one.
    pub fn tolerance_setting(self) -> Option<&'static str> {
        self.entry().tolerance
    }
}

impl fmt::Debug for BackendKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl fmt::Display for BackendKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for BackendKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        BackendKind::named(s).ok_or_else(|| {
            let names: Vec<&str> = entries().iter().map(|e| e.name).collect();
            format!(
                "unknown backend `{s}` (expected one of: {})",
                names.join(", ")
            )
        })
    }
}

impl Serialize for BackendKind {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.name())
    }
}

impl<'de> Deserialize<'de> for BackendKind {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let s = String::deserialize(d)?;
        s.parse().map_err(D::Error::custom)
    }
}

/// The complete, validated-in-type settings of one backend. They serialise as a table of the
/// backend's typed settings with a `backend` key naming it.
#[derive(Clone, Debug, PartialEq)]
pub struct BackendSettings {
    kind: BackendKind,
    values: Value,
}

impl BackendSettings {
    /// Default settings of a backend.
    pub fn default_for(kind: BackendKind) -> Self {
        BackendSettings {
            kind,
            values: kind.entry().defaults.clone(),
        }
    }

    /// The backend's defaults with the fields of `overrides` replaced. The error names the
    /// field that is unknown or of the wrong type.
    pub fn with_overrides(
        kind: BackendKind,
        overrides: &Map<String, Value>,
    ) -> Result<Self, String> {
        let mut values = kind.entry().defaults.clone();
        if let Value::Object(m) = &mut values {
            for (k, v) in overrides {
                m.insert(k.clone(), v.clone());
            }
        }
        let values = (kind.entry().canonical)(values)?;
        Ok(BackendSettings { kind, values })
    }

    /// Settings from a backend's typed settings (`S` must be that backend's settings type).
    pub fn of<S: Serialize>(kind: BackendKind, typed: &S) -> Result<Self, String> {
        match serde_json::to_value(typed).map_err(|e| e.to_string())? {
            Value::Object(m) => Self::with_overrides(kind, &m),
            _ => Err("settings must serialise as a table".into()),
        }
    }

    /// These settings with one field replaced.
    pub fn with(&self, field: &str, value: Value) -> Result<Self, String> {
        let mut m = Map::new();
        m.insert(field.to_string(), value);
        if let Value::Object(own) = &self.values {
            for (k, v) in own {
                m.entry(k.clone()).or_insert_with(|| v.clone());
            }
        }
        Self::with_overrides(self.kind, &m)
    }

    /// The value of one field.
    pub fn get(&self, field: &str) -> Option<&Value> {
        self.values.get(field)
    }

    /// The typed settings (`S` must be this backend's settings type).
    pub fn typed<S: DeserializeOwned>(&self) -> Result<S, String> {
        S::deserialize(&self.values).map_err(|e| e.to_string())
    }

    /// Which backend these settings belong to.
    pub fn kind(&self) -> BackendKind {
        self.kind
    }

    /// How the backend honours the box bounds, in words written from these settings: the one
    /// source of this text (each entry's settings type writes it; reports and the runner read it
    /// here).
    pub fn bounds_handling(&self) -> String {
        (self.kind.entry().bounds)(&self.values)
    }

    /// Builds the backend; `Err` names the setting out of range.
    pub fn build(&self) -> Result<Box<dyn Backend + Send>, SolverError> {
        (self.kind.entry().build)(&self.values)
    }
}

/// Builds a backend from its settings ([`BackendSettings::build`]).
pub fn make_backend(settings: &BackendSettings) -> Result<Box<dyn Backend + Send>, SolverError> {
    settings.build()
}

impl Serialize for BackendSettings {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut m = Map::new();
        m.insert("backend".into(), Value::String(self.kind.name().into()));
        if let Value::Object(own) = &self.values {
            m.extend(own.clone());
        }
        m.serialize(s)
    }
}

impl<'de> Deserialize<'de> for BackendSettings {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let mut m = Map::<String, Value>::deserialize(d)?;
        let kind = match m.remove("backend") {
            Some(Value::String(name)) => name.parse().map_err(D::Error::custom)?,
            _ => return Err(D::Error::missing_field("backend")),
        };
        Self::with_overrides(kind, &m).map_err(D::Error::custom)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_named_keys_are_the_builtin_order() {
        for (k, name) in [
            (BackendKind::SQP, "sqp"),
            (BackendKind::SQP_RTI, "sqp-rti"),
            (BackendKind::LBFGS, "lbfgs"),
            (BackendKind::NELDER_MEAD, "nelder-mead"),
            (BackendKind::PANOC, "panoc"),
        ] {
            assert_eq!(k.name(), name);
            assert_eq!(name.parse::<BackendKind>(), Ok(k));
        }
        assert!(!BackendKind::SQP_RTI.iterates_to_convergence());
        assert!(BackendKind::SQP.iterates_to_convergence());
    }

    #[test]
    fn an_unknown_index_is_an_error() {
        let all = BackendKind::all();
        for k in &all {
            assert_eq!(BackendKind::from_index(k.index()), Ok(*k));
        }
        let e = BackendKind::from_index(all.len() + 3).unwrap_err();
        assert!(
            e.contains(&format!("no backend at index {}", all.len() + 3)),
            "{e}"
        );
        assert!(BackendKind::from_index(usize::MAX).is_err());
    }

    #[test]
    fn settings_round_trip_and_name_the_bad_field() {
        for k in BackendKind::all() {
            let s = BackendSettings::default_for(k);
            let text = serde_json::to_string(&s).unwrap();
            let back: BackendSettings = serde_json::from_str(&text).unwrap();
            assert_eq!(back, s, "{k}");
            assert!(s.build().is_ok(), "{k}");
        }
        assert_eq!(
            BackendSettings::default_for(BackendKind::SQP_RTI).get("max_iter"),
            Some(&Value::from(1))
        );
        let mut m = Map::new();
        m.insert("max_itr".into(), Value::from(3));
        let e = BackendSettings::with_overrides(BackendKind::SQP, &m).unwrap_err();
        assert!(e.contains("max_itr"), "{e}");
        let e = "ipopt".parse::<BackendKind>().unwrap_err();
        assert!(e.contains("sqp, sqp-rti, lbfgs, nelder-mead, panoc"), "{e}");
        let bad = BackendSettings::default_for(BackendKind::PANOC)
            .with("tolerance", Value::from(-1.0))
            .unwrap();
        assert!(bad.build().is_err());
    }
}
