//! The `[episode] allocation = { kind = "adaptive", ... }` keys: defaults, validation (every
//! error names its key) and the budget check that needs the environment's action count.

use std::path::Path;

use crate::config::{AdaptiveRuleName, AllocationConfig, Config, ConfigError};
use crate::planner::adaptive::{self, AdaptiveAllocation, StopRule};

/// The keys each rule takes besides the common ones.
fn rule_keys(rule: AdaptiveRuleName) -> &'static [&'static str] {
    match rule {
        AdaptiveRuleName::Ugapec => &["epsilon", "delta"],
        AdaptiveRuleName::Ttest => &["p"],
        AdaptiveRuleName::Voi => &["threshold"],
    }
}

fn rule_name(rule: AdaptiveRuleName) -> &'static str {
    match rule {
        AdaptiveRuleName::Ugapec => "ugapec",
        AdaptiveRuleName::Ttest => "ttest",
        AdaptiveRuleName::Voi => "voi",
    }
}

/// Checks an adaptive allocation's keys; `err(key, message)` builds the error.
pub fn validate(
    a: &AllocationConfig,
    err: &dyn Fn(&str, String) -> ConfigError,
) -> Result<(), ConfigError> {
    let AllocationConfig::Adaptive {
        rule,
        p,
        epsilon,
        delta,
        threshold,
        check_every,
        cap_factor,
        min_share,
    } = *a
    else {
        return Ok(());
    };
    let key = |k: &str| format!("episode.allocation.{k}");
    for (name, given) in [
        ("p", p.is_some()),
        ("epsilon", epsilon.is_some()),
        ("delta", delta.is_some()),
        ("threshold", threshold.is_some()),
    ] {
        if given && !rule_keys(rule).contains(&name) {
            return Err(err(
                &key(name),
                format!(
                    "not a key of rule = \"{}\" (its keys: {})",
                    rule_name(rule),
                    rule_keys(rule).join(", ")
                ),
            ));
        }
    }
    let open_unit = |name: &str, v: Option<f64>| match v {
        Some(v) if !(v > 0.0 && v < 1.0) => {
            Err(err(&key(name), format!("must lie in (0, 1), got {v}")))
        }
        _ => Ok(()),
    };
    open_unit("p", p)?;
    open_unit("delta", delta)?;
    if let Some(v) = epsilon.filter(|v| !(v.is_finite() && *v > 0.0)) {
        return Err(err(
            &key("epsilon"),
            format!("must be finite and > 0, got {v}"),
        ));
    }
    if let Some(v) = threshold.filter(|v| !(v.is_finite() && *v > 0.0)) {
        return Err(err(
            &key("threshold"),
            format!("must be finite and > 0, got {v}"),
        ));
    }
    if check_every == Some(0) {
        return Err(err(&key("check_every"), "must be >= 1, got 0".into()));
    }
    if let Some(v) = cap_factor.filter(|v| !(v.is_finite() && *v >= 1.0)) {
        return Err(err(
            &key("cap_factor"),
            format!("must be finite and >= 1 (a call may take at least the even split of what is left), got {v}"),
        ));
    }
    if let Some(v) = min_share.filter(|v| !(0.0..=1.0).contains(v)) {
        return Err(err(
            &key("min_share"),
            format!("must lie in [0, 1], got {v}"),
        ));
    }
    Ok(())
}

/// The adaptive allocation of a validated config (`None` for the other kinds), defaults
/// filled in.
pub fn resolve(a: &AllocationConfig) -> Option<AdaptiveAllocation> {
    let AllocationConfig::Adaptive {
        rule,
        p,
        epsilon,
        delta,
        threshold,
        check_every,
        cap_factor,
        min_share,
    } = *a
    else {
        return None;
    };
    let rule = match rule {
        AdaptiveRuleName::Ugapec => StopRule::UGapEc {
            epsilon: epsilon.unwrap_or(adaptive::DEFAULT_EPSILON),
            delta: delta.unwrap_or(adaptive::DEFAULT_DELTA),
        },
        AdaptiveRuleName::Ttest => StopRule::TTest {
            p: p.unwrap_or(adaptive::DEFAULT_P),
        },
        AdaptiveRuleName::Voi => StopRule::Voi {
            threshold: threshold.unwrap_or(adaptive::DEFAULT_THRESHOLD),
        },
    };
    Some(AdaptiveAllocation {
        rule,
        check_every: check_every.unwrap_or(adaptive::DEFAULT_CHECK_EVERY),
        cap_factor: cap_factor.unwrap_or(adaptive::DEFAULT_CAP_FACTOR),
        min_share: min_share.unwrap_or(adaptive::DEFAULT_MIN_SHARE),
    })
}

/// An adaptive episode must fit every call's floor K + 2 into its budget:
/// `total_simulations ≥ (steps − 1) · (K + 2)` (K from the loaded environment).
pub fn check_budget(cfg: &Config, path: &Path) -> Result<(), ConfigError> {
    if resolve(&cfg.episode.allocation).is_none() {
        return Ok(());
    }
    // A field without its data (a config assembled by hand) is checked when it is built.
    let Some(env) = cfg.environment() else {
        return Ok(());
    };
    let k = env.grid().num_actions() as u64;
    let e = &cfg.episode;
    let need = u64::from(e.steps - 1) * (k + 2);
    if u64::from(e.total_simulations) < need {
        return Err(ConfigError::Value {
            path: path.to_path_buf(),
            key: "episode.total_simulations".into(),
            message: format!(
                "must be at least (episode.steps - 1) * (actions + 2) = {need} for an adaptive allocation (every call's floor), got {}",
                e.total_simulations
            ),
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    const BASE: &str = r#"
[environment]
kind = "dynamic"
[gp]
mean = 0.0
outputscale = 1.0
lengthscale = 10.0
noise = 0.1
[episode]
steps = 50
total_simulations = 3000
"#;

    fn parse(alloc: &str) -> Result<Config, ConfigError> {
        Config::from_toml(
            &format!("{BASE}allocation = {alloc}\n"),
            Path::new("t.toml"),
        )
    }

    fn key_of(r: Result<Config, ConfigError>) -> String {
        match r {
            Err(ConfigError::Value { key, .. }) => key,
            Err(e) => format!("other error: {e}"),
            Ok(_) => "accepted".into(),
        }
    }

    #[test]
    fn defaults_fill_in_and_round_trip() {
        let cfg = parse(r#"{ kind = "adaptive", rule = "ttest" }"#).unwrap();
        let a = resolve(&cfg.episode.allocation).unwrap();
        assert_eq!(
            a.rule,
            StopRule::TTest {
                p: adaptive::DEFAULT_P
            }
        );
        assert_eq!(a.check_every, adaptive::DEFAULT_CHECK_EVERY);
        // The recorded config reads back to the same allocation.
        let again = Config::from_toml(&cfg.to_toml(), Path::new("again.toml")).unwrap();
        assert_eq!(again.episode.allocation, cfg.episode.allocation);
        let cfg =
            parse(r#"{ kind = "adaptive", rule = "ugapec", epsilon = 0.3, check_every = 4 }"#)
                .unwrap();
        let a = resolve(&cfg.episode.allocation).unwrap();
        assert_eq!(
            a.rule,
            StopRule::UGapEc {
                epsilon: 0.3,
                delta: adaptive::DEFAULT_DELTA
            }
        );
        assert_eq!(a.check_every, 4);
    }

    #[test]
    fn bad_keys_and_values_name_the_key() {
        for (alloc, key) in [
            (
                r#"{ kind = "adaptive", rule = "ttest", threshold = 0.1 }"#,
                "episode.allocation.threshold",
            ),
            (
                r#"{ kind = "adaptive", rule = "voi", p = 0.1 }"#,
                "episode.allocation.p",
            ),
            (
                r#"{ kind = "adaptive", rule = "ttest", p = 1.5 }"#,
                "episode.allocation.p",
            ),
            (
                r#"{ kind = "adaptive", rule = "ugapec", delta = 0.0 }"#,
                "episode.allocation.delta",
            ),
            (
                r#"{ kind = "adaptive", rule = "ugapec", epsilon = -1.0 }"#,
                "episode.allocation.epsilon",
            ),
            (
                r#"{ kind = "adaptive", rule = "voi", threshold = 0.0 }"#,
                "episode.allocation.threshold",
            ),
            (
                r#"{ kind = "adaptive", rule = "voi", check_every = 0 }"#,
                "episode.allocation.check_every",
            ),
            (
                r#"{ kind = "adaptive", rule = "voi", cap_factor = 0.5 }"#,
                "episode.allocation.cap_factor",
            ),
            (
                r#"{ kind = "adaptive", rule = "voi", min_share = 1.5 }"#,
                "episode.allocation.min_share",
            ),
        ] {
            assert_eq!(key_of(parse(alloc)), key, "{alloc}");
        }
        // Unknown keys and rules are parse errors that name them.
        for (alloc, word) in [
            (r#"{ kind = "adaptive", rule = "voi", bogus = 1 }"#, "bogus"),
            (r#"{ kind = "adaptive", rule = "magic" }"#, "magic"),
        ] {
            let e = parse(alloc).unwrap_err().to_string();
            assert!(e.contains(word), "{e}");
        }
        // 49 calls × (5 + 2) = 343 simulations are the least an adaptive episode needs.
        let low = BASE.replace("total_simulations = 3000", "total_simulations = 342");
        let r = Config::from_toml(
            &format!("{low}allocation = {{ kind = \"adaptive\", rule = \"voi\" }}\n"),
            Path::new("t.toml"),
        );
        assert_eq!(key_of(r), "episode.total_simulations");
        let ok = BASE.replace("total_simulations = 3000", "total_simulations = 343");
        assert!(Config::from_toml(
            &format!("{ok}allocation = {{ kind = \"adaptive\", rule = \"voi\" }}\n"),
            Path::new("t.toml"),
        )
        .is_ok());
    }
}
