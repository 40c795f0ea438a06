//! Numbers that may be NaN or infinite in JSON outputs: JSON has no such numbers, so they are
//! written as `null` (as serde_json writes them) and `null` reads back as NaN, so that a report,
//! an episode file or a study holding an unusable objective or an empty summary can be read again
//! (`#[serde(with = "crate::nonfinite")]`).

use serde::{Deserialize, Deserializer, Serializer};

/// Writes a finite number as itself and anything else as `null`.
pub fn serialize<S: Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
    if v.is_finite() {
        s.serialize_f64(*v)
    } else {
        s.serialize_none()
    }
}

/// Reads a number, or `null` as NaN.
pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

#[cfg(test)]
mod tests {
    #[derive(serde::Serialize, serde::Deserialize)]
    struct T {
        #[serde(with = "super")]
        v: f64,
    }

    #[test]
    fn non_finite_numbers_round_trip_as_null() {
        for v in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            let text = serde_json::to_string(&T { v }).unwrap();
            assert_eq!(text, r#"{"v":null}"#);
            assert!(serde_json::from_str::<T>(&text).unwrap().v.is_nan());
        }
        let text = serde_json::to_string(&T { v: -2.5 }).unwrap();
        assert_eq!(serde_json::from_str::<T>(&text).unwrap().v, -2.5);
        assert!(serde_json::from_str::<T>(r#"{"v":"x"}"#).is_err());
    }
}
