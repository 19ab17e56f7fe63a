//! The `[gp]` table: the belief's hyperparameters as a file spells them, their checks, and
//! the table `gpomcp fit` prints.

use serde::{Deserialize, Serialize};

use crate::gp::{GpError, Hyperparams};
use crate::limits::{LimitError, MAX_GP_MAGNITUDE, MIN_GP_OUTPUTSCALE};

/// GP hyperparameters, in workspace units.
// The file's spelling of [`Hyperparams`]: one `lengthscale` or three `lengthscales`, which
// a written config must repeat as given (the domain type always holds three).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct GpConfig {
    pub mean: f64,
    pub outputscale: f64,
    /// One lengthscale for every input dimension (isotropic RBF)...
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lengthscale: Option<f64>,
    /// ...or one per dimension (x, y, third axis).
    #[serde(
        default,
        skip_serializing_if = "Option::is_none",
        deserialize_with = "crate::limits::exact_array"
    )]
    pub lengthscales: Option<[f64; 3]>,
    /// Observation-noise variance.
    pub noise: f64,
}

impl GpConfig {
    /// The hyperparameters (NaN lengthscales when neither key is given, which
    /// [`GpConfig::validate`] refuses).
    pub fn hyperparams(&self) -> Hyperparams {
        Hyperparams {
            mean: self.mean,
            outputscale: self.outputscale,
            lengthscales: self
                .lengthscales
                .unwrap_or([self.lengthscale.unwrap_or(f64::NAN); 3]),
            noise: self.noise,
        }
    }

    /// The `[gp]` table of fitted hyperparameters: one `lengthscale` unless `per_dimension`.
    pub fn from_hyperparams(h: &Hyperparams, per_dimension: bool) -> Self {
        Self {
            mean: h.mean,
            outputscale: h.outputscale,
            lengthscale: (!per_dimension).then_some(h.lengthscales[0]),
            lengthscales: per_dimension.then_some(h.lengthscales),
            noise: h.noise,
        }
    }

    /// The table as TOML, headed `[gp]`, ready to paste into a config.
    pub fn to_toml_table(&self) -> String {
        #[derive(Serialize)]
        struct Table<'a> {
            gp: &'a GpConfig,
        }
        toml::to_string(&Table { gp: self }).expect("finite hyperparameters serialise")
    }

    /// Checks the table: one lengthscale key, every value as [`Hyperparams::validate`]
    /// wants it, then within the magnitudes where the GP's figures stay finite.
    pub fn validate(&self) -> Result<(), LimitError> {
        match (self.lengthscale, self.lengthscales) {
            (Some(_), Some(_)) => {
                return Err(LimitError::new(
                    "gp.lengthscale",
                    "give either `lengthscale` or `lengthscales`, not both",
                ))
            }
            (None, None) => {
                return Err(LimitError::new(
                    "gp.lengthscale",
                    "missing: give `lengthscale` (isotropic) or `lengthscales` (per dimension)",
                ))
            }
            _ => {}
        }
        self.hyperparams().validate().map_err(|e| match e {
            GpError::BadHyperparameter {
                name,
                expected,
                value,
            } => {
                let key = match (name, self.lengthscales.is_some()) {
                    ("lengthscale", true) => "gp.lengthscales".to_string(),
                    (n, _) => format!("gp.{n}"),
                };
                LimitError::new(&key, format!("must be {expected}, got {value}"))
            }
            other => LimitError::new("gp", other.to_string()),
        })?;
        check_magnitudes(self)
    }
}

/// The `[gp]` key a lengthscale came from: `gp.lengthscales` when given per dimension.
fn lengthscale_key(g: &GpConfig) -> &'static str {
    if g.lengthscales.is_some() {
        "gp.lengthscales"
    } else {
        "gp.lengthscale"
    }
}

/// The GP's values within the magnitudes where its figures stay finite
/// ([`crate::limits::MAX_GP_MAGNITUDE`]: `gp.mean = 1e308` made the map metrics ∞), and
/// each lengthscale large enough that −1/(2ℓ²) is finite (ℓ² underflowing to 0 made the
/// kernel's diagonal 0 × ∞ = NaN). Run after the basic checks (finite, > 0).
fn check_magnitudes(g: &GpConfig) -> Result<(), LimitError> {
    if g.mean.abs() > MAX_GP_MAGNITUDE {
        return Err(LimitError::new(
            "gp.mean",
            format!(
                "|mean| must be at most {MAX_GP_MAGNITUDE:e} (so that squared errors over a whole grid stay finite), got {:?}",
                g.mean
            ),
        ));
    }
    for (key, v, lo) in [
        ("gp.outputscale", g.outputscale, MIN_GP_OUTPUTSCALE),
        ("gp.noise", g.noise, 0.0),
    ] {
        if !(lo..=MAX_GP_MAGNITUDE).contains(&v) {
            return Err(LimitError::new(
                key,
                format!(
                    "must lie in [{lo:e}, {MAX_GP_MAGNITUDE:e}] (so that the GP's products and the metrics' squares stay finite and normal), got {v:?}"
                ),
            ));
        }
    }
    for l in g.lengthscales.unwrap_or([g.lengthscale.unwrap_or(1.0); 3]) {
        // The kernel's own factor (gp::Kernel::new). Only its overflow is refused: a
        // lengthscale merely small against the cell spacing makes the kernel between
        // cells exactly 0 (the kernel's exp returns 0 below e^-708), which computes
        // correctly and ran before; 1/(2ℓ²) = ∞ makes the value at distance 0 ∞ · 0 = NaN.
        if !(-0.5 / (l * l)).is_finite() {
            return Err(LimitError::new(
                lengthscale_key(g),
                format!("{l:e} is too small: 1/(2ℓ²) overflows, leaving the kernel's value at distance 0 undefined"),
            ));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    #[test]
    fn a_fitted_gp_table_reads_back_as_the_same_hyperparameters() {
        let h = crate::gp::Hyperparams {
            mean: 0.1,
            outputscale: 2.5e-3,
            lengthscales: [1.25, 3.0, 0.1 + 0.2],
            noise: 1e-7,
        };
        for per_dimension in [false, true] {
            let text = super::GpConfig::from_hyperparams(&h, per_dimension).to_toml_table();
            assert!(text.starts_with("[gp]\n"), "{text}");
            #[derive(serde::Deserialize)]
            struct T {
                gp: super::GpConfig,
            }
            let back: T = toml::from_str(&text).unwrap();
            assert_eq!(back.gp.mean, h.mean);
            assert_eq!(back.gp.noise, h.noise);
            match per_dimension {
                true => assert_eq!(back.gp.lengthscales, Some(h.lengthscales)),
                false => assert_eq!(back.gp.lengthscale, Some(1.25)),
            }
        }
    }
}
