//! The baselines' form (`[baselines]` of experiments/claims.toml): the κ of MPC with a terminal
//! cost κ·ρ and whether RQL and SQL also run with a frozen critic; with its check.

use serde::{Deserialize, Serialize};

use crate::input::InputError;

/// The baselines the primary analysis runs (`[baselines]` of experiments/claims.toml).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Baselines {
    /// κ of MPC with a terminal cost κ·ρ.
    pub terminal_kappa: Vec<f64>,
    /// RQL and SQL with their critic frozen at a warm-up episode's final weights.
    pub frozen: bool,
}

impl Baselines {
    /// Checks κ (1 to 10 values, each finite in (0, 1e6], none twice).
    pub fn check(&self, origin: &str) -> Result<(), InputError> {
        let k = &self.terminal_kappa;
        let bad = k.len() > 10
            || k.iter().any(|x| !(x.is_finite() && *x > 0.0 && *x <= 1e6))
            || k.iter().enumerate().any(|(i, x)| k[..i].contains(x));
        if bad {
            return Err(InputError::field(
                origin,
                "baselines.terminal_kappa",
                format!("must list at most 10 distinct numbers in (0, 1e6], got {k:?}"),
            ));
        }
        Ok(())
    }
}
