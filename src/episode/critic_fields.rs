//! The critic's episode settings validated: buffer, update period, box, file, largest weight,
//! ridge and the factor on the initial weights.

use std::path::Path;

use super::config::RawEpisode;
use crate::input::InputError;

/// The critic's validated fields.
pub(super) struct CriticFields {
    pub(super) critic_buffer: usize,
    pub(super) critic_period: usize,
    pub(super) critic_bounds: Option<[f64; 2]>,
    pub(super) file: Option<crate::cost::Critic>,
    pub(super) critic_max_weight: f64,
    pub(super) critic_ridge: f64,
    pub(super) critic_init_scale: f64,
}

impl RawEpisode {
    /// The critic's fields, its file read.
    pub(super) fn critic_fields(&self, origin: &str) -> Result<CriticFields, InputError> {
        let err = |f: &str, m: String| InputError::field(origin, f, m);
        let critic_buffer = self.critic_buffer.unwrap_or(10);
        if !(2..=100_000).contains(&critic_buffer) {
            return Err(err(
                "critic_buffer",
                format!("must lie in 2 ..= 100000, got {critic_buffer}"),
            ));
        }
        let critic_period = self.critic_period.unwrap_or(1);
        if critic_period == 0 {
            return Err(err("critic_period", "must be at least 1".into()));
        }
        let critic_bounds = match &self.critic_bounds {
            None => None,
            Some(b) => match b.as_slice() {
                [lo, hi]
                    if crate::input::in_range(*lo) && crate::input::in_range(*hi) && lo < hi =>
                {
                    Some([*lo, *hi])
                }
                _ => {
                    return Err(err(
                        "critic_bounds",
                        format!("must be [lo, hi] with lo < hi, both within ±1e12, got {b:?}"),
                    ))
                }
            },
        };
        let critic_file = match &self.critic {
            Some(path) => Some(
                crate::replay::load_critic(Path::new(path))
                    .map_err(|e| InputError::field(origin, "critic", e.to_string()))?,
            ),
            None => None,
        };
        // a critic file's features must agree with features asked for explicitly
        if let (Some(c), Some(f)) = (&critic_file, self.critic_features) {
            if c.features != f {
                return Err(err(
                    "critic_features",
                    format!(
                        "`{}` disagrees with the critic file's `{}` ({}): drop one",
                        f.name(),
                        c.features.name(),
                        self.critic.as_deref().unwrap_or("")
                    ),
                ));
            }
        }
        let critic_max_weight = crate::input::positive(
            origin,
            "critic_max_weight",
            Some(self.critic_max_weight.unwrap_or(1e6)),
        )?;
        let critic_ridge = crate::input::positive(
            origin,
            "critic_ridge",
            Some(self.critic_ridge.unwrap_or(100.0)),
        )?;
        let critic_init_scale = self.critic_init_scale.unwrap_or(1.0);
        if !(critic_init_scale.is_finite() && critic_init_scale > 0.0 && critic_init_scale <= 1e6) {
            return Err(err(
                "critic_init_scale",
                format!("must lie in (0, 1e6], got {critic_init_scale}"),
            ));
        }
        Ok(CriticFields {
            critic_buffer,
            critic_period,
            critic_bounds,
            file: critic_file,
            critic_max_weight,
            critic_ridge,
            critic_init_scale,
        })
    }
}
