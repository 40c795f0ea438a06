//! Running cost and critic features over χ = [x, y, θ, v, ω].

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

/// Length of χ = [x, y, θ, v, ω].
pub const CHI: usize = 5;

/// The running cost ρ(χ) = χᵀ diag(w) χ.
pub fn running_cost(w: &[f64; CHI], chi: &[f64; CHI]) -> f64 {
    (0..CHI).map(|i| w[i] * chi[i] * chi[i]).sum()
}

/// Builds χ from a state and an action.
pub fn chi(state: [f64; 3], u: [f64; 2]) -> [f64; CHI] {
    [state[0], state[1], state[2], u[0], u[1]]
}

/// Critic feature maps φ(χ).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Features {
    /// The paper's: every χᵢχⱼ with i ≤ j, row-major (15 features).
    Quadratic,
    /// rcognita's default: χᵢ² only (5 features).
    QuadNomix,
}

impl Features {
    /// Number of features.
    pub fn len(self) -> usize {
        match self {
            Features::Quadratic => CHI * (CHI + 1) / 2,
            Features::QuadNomix => CHI,
        }
    }

    /// Always false: a feature map has at least one feature.
    pub fn is_empty(self) -> bool {
        false
    }

    /// The name used in files and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Features::Quadratic => "quadratic",
            Features::QuadNomix => "quad-nomix",
        }
    }

    /// Writes φ(χ) into `out` (length [`Features::len`]).
    pub fn eval(self, chi: &[f64; CHI], out: &mut [f64]) {
        match self {
            Features::Quadratic => {
                let mut k = 0;
                for i in 0..CHI {
                    for j in i..CHI {
                        out[k] = chi[i] * chi[j];
                        k += 1;
                    }
                }
            }
            Features::QuadNomix => {
                for i in 0..CHI {
                    out[i] = chi[i] * chi[i];
                }
            }
        }
    }

    /// The symmetric matrix M with χᵀMχ = θ·φ(χ).
    pub fn matrix(self, theta: &[f64]) -> [[f64; CHI]; CHI] {
        let mut m = [[0.0; CHI]; CHI];
        match self {
            Features::Quadratic => {
                let mut k = 0;
                for i in 0..CHI {
                    for j in i..CHI {
                        if i == j {
                            m[i][i] = theta[k];
                        } else {
                            m[i][j] = 0.5 * theta[k];
                            m[j][i] = 0.5 * theta[k];
                        }
                        k += 1;
                    }
                }
            }
            Features::QuadNomix => {
                for i in 0..CHI {
                    m[i][i] = theta[i];
                }
            }
        }
        m
    }

    /// Weights θ for which θ·φ(χ) equals the running cost χᵀ diag(w) χ.
    pub fn weights_of_running_cost(self, w: &[f64; CHI]) -> Vec<f64> {
        let mut theta = vec![0.0; self.len()];
        match self {
            Features::Quadratic => {
                let mut k = 0;
                for i in 0..CHI {
                    for j in i..CHI {
                        if i == j {
                            theta[k] = w[i];
                        }
                        k += 1;
                    }
                }
            }
            Features::QuadNomix => theta.copy_from_slice(w),
        }
        theta
    }
}

impl fmt::Display for Features {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Features {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "quadratic" => Ok(Features::Quadratic),
            "quad-nomix" => Ok(Features::QuadNomix),
            _ => Err(format!(
                "unknown critic features `{s}` (expected quadratic or quad-nomix)"
            )),
        }
    }
}

/// A critic Q̂(χ) = θ·φ(χ).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Critic {
    /// Feature map.
    pub features: Features,
    /// Weights, one per feature.
    pub theta: Vec<f64>,
}

impl Critic {
    /// Q̂(χ).
    pub fn value(&self, chi: &[f64; CHI]) -> f64 {
        let m = self.features.matrix(&self.theta);
        (0..CHI)
            .map(|i| chi[i] * (0..CHI).map(|j| m[i][j] * chi[j]).sum::<f64>())
            .sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The paper's 15 features (upper triangle of χχᵀ) and rcognita's 5 (`quad-nomix`), under
    /// the names the files and the command line use.
    #[test]
    fn feature_maps_by_name_and_size() {
        for (f, name, len) in [
            (Features::Quadratic, "quadratic", 15),
            (Features::QuadNomix, "quad-nomix", 5),
        ] {
            assert_eq!(f.name(), name);
            assert_eq!(f.to_string(), name);
            assert_eq!(f.len(), len);
            assert!(!f.is_empty());
            assert_eq!(name.parse::<Features>(), Ok(f));
            assert_eq!(f.weights_of_running_cost(&[1.0; CHI]).len(), len);
        }
        assert!("Quadratic".parse::<Features>().is_err());
    }

    #[test]
    fn matrix_form_equals_feature_form() {
        let chi = [0.3, -1.2, 0.7, 0.1, -2.0];
        for f in [Features::Quadratic, Features::QuadNomix] {
            let theta: Vec<f64> = (0..f.len()).map(|k| (k as f64 * 0.37).sin()).collect();
            let mut phi = vec![0.0; f.len()];
            f.eval(&chi, &mut phi);
            let direct: f64 = theta.iter().zip(&phi).map(|(a, b)| a * b).sum();
            let c = Critic { features: f, theta };
            assert!((c.value(&chi) - direct).abs() < 1e-12);
        }
        // φ order of the oracle's README: χ₀χ₀, χ₀χ₁, …, χ₀χ₄, χ₁χ₁, …
        let mut phi = vec![0.0; 15];
        Features::Quadratic.eval(&chi, &mut phi);
        assert_eq!(phi[1], chi[0] * chi[1]);
        assert_eq!(phi[5], chi[1] * chi[1]);
        assert_eq!(phi[14], chi[4] * chi[4]);
    }

    #[test]
    fn running_cost_as_critic() {
        let w = [1.0, 10.0, 1.0, 0.5, 0.2];
        let chi = [0.3, -1.2, 0.7, 0.1, -2.0];
        for f in [Features::Quadratic, Features::QuadNomix] {
            let c = Critic {
                features: f,
                theta: f.weights_of_running_cost(&w),
            };
            assert!((c.value(&chi) - running_cost(&w, &chi)).abs() < 1e-12);
        }
    }
}
