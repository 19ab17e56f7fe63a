//! A config with some of its keys replaced by dotted paths (`"reward.c" = 3.0`): the
//! combinations of a sweep, validated like a file.

use std::path::PathBuf;

use super::file::value_error;
use super::{Config, ConfigError, EnvironmentConfig, InterpolationKind};

impl Config {
    /// This config with dotted keys replaced ("reward.c" = 3.0, a sweep's parameters),
    /// validated like a file. An unknown key or a value of the wrong type is an error
    /// naming the key; an integer given for a float key is taken as that float. Field data
    /// is loaded again only when a key under `environment` changes.
    pub fn with_overrides(
        &self,
        overrides: &[(String, toml::Value)],
    ) -> Result<Config, ConfigError> {
        let path = self
            .source
            .clone()
            .unwrap_or_else(|| PathBuf::from("<config>"));
        let err = value_error(&path);
        // Two keys of one subtree ("reward" and "reward.c", or one key twice) would apply
        // in list order, the later silently overriding part of the earlier.
        if let Some((first, second)) = overlapping_keys(overrides.iter().map(|(k, _)| k.as_str())) {
            return Err(err(
                second,
                format!("overlaps `{first}`: one names a part of the other, which the later would silently override; give the table or the keys inside it, not both"),
            ));
        }
        let base = toml::Value::try_from(self).expect("a config serialises");
        let apply = |value: &mut toml::Value, key: &str, v: &toml::Value| {
            if matches!(key, "seed" | "backend") {
                return Err(err(
                    key,
                    "not a sweep key (seeds and the backend are given separately)".into(),
                ));
            }
            set_dotted(value, key, v.clone()).map_err(|m| err(key, m))
        };
        // Each key alone first, so a bad one is named even when several change.
        for (key, v) in overrides {
            let mut one = base.clone();
            apply(&mut one, key, v)?;
            one.try_into::<Config>()
                .map_err(|e| err(key, e.to_string().trim_end().to_string()))?;
        }
        let mut value = base;
        for (key, v) in overrides {
            apply(&mut value, key, v)?;
        }
        let mut cfg: Config = value.try_into().map_err(|e| {
            let keys: Vec<&str> = overrides.iter().map(|(k, _)| k.as_str()).collect();
            err(&keys.join(", "), e.to_string().trim_end().to_string())
        })?;
        cfg.validate(&path)?;
        cfg.source = self.source.clone();
        if overrides.iter().any(|(k, _)| {
            k == "environment"
                || k.starts_with("environment.")
                || k == "limits"
                || k.starts_with("limits.")
        }) {
            // An interpolation the file left to the format is resolved again for the new
            // data (a sweep over files of two formats), unless a key names it.
            let named = overrides
                .iter()
                .any(|(k, _)| k == "environment" || k == "environment.interpolation");
            if let (EnvironmentConfig::Field { interpolation, .. }, true, false) =
                (&mut cfg.environment, self.interpolation_from_format, named)
            {
                *interpolation = InterpolationKind::Auto;
            }
            cfg.load_field(&path)?;
        } else {
            cfg.field = self.field.clone();
            cfg.obstacles = self.obstacles.clone();
            cfg.interpolation_from_format = self.interpolation_from_format;
        }
        super::adaptive::check_budget(&cfg, &path)?;
        Ok(cfg)
    }
}

/// The first pair of dotted keys that set overlapping parts of a config: the same key
/// twice, or one key a prefix of the other at a dot ("reward" and "reward.c", in either
/// order). Returns (the earlier key, the later one) in `keys`' order. Linear in the keys'
/// total length (a hash set of every key and its dotted prefixes), so a file of many keys
/// costs no quadratic scan.
pub fn overlapping_keys<'a>(keys: impl IntoIterator<Item = &'a str>) -> Option<(&'a str, &'a str)> {
    // Every key seen, and every dotted prefix of one (mapped to the key it came from).
    let mut whole: std::collections::HashSet<&'a str> = Default::default();
    let mut prefixes: std::collections::HashMap<&'a str, &'a str> = Default::default();
    for key in keys {
        if let Some(earlier) = whole.get(key).or_else(|| prefixes.get(key)) {
            return Some((earlier, key));
        }
        for (i, _) in key.match_indices('.') {
            if let Some(earlier) = whole.get(&key[..i]) {
                return Some((earlier, key));
            }
        }
        whole.insert(key);
        for (i, _) in key.match_indices('.') {
            prefixes.entry(&key[..i]).or_insert(key);
        }
    }
    None
}

/// Sets `key` ("a.b.c") in a TOML table, creating missing tables on the way (an unknown
/// key then fails deserialisation, naming the field).
fn set_dotted(root: &mut toml::Value, key: &str, value: toml::Value) -> Result<(), String> {
    let parts: Vec<&str> = key.split('.').collect();
    if parts.iter().any(|p| p.is_empty()) {
        return Err("not a dotted key path such as \"reward.c\"".into());
    }
    let mut cur = root;
    for (i, part) in parts.iter().enumerate() {
        let table = cur
            .as_table_mut()
            .ok_or_else(|| format!("`{}` is not a table", parts[..i].join(".")))?;
        if i + 1 == parts.len() {
            let value = match (table.get(*part), value) {
                // Integers for float keys ("reward.c" = [0, 1, 3]) mean those floats.
                (Some(toml::Value::Float(_)), toml::Value::Integer(n)) => {
                    toml::Value::Float(n as f64)
                }
                (_, v) => v,
            };
            table.insert(part.to_string(), value);
            return Ok(());
        }
        cur = table
            .entry(part.to_string())
            .or_insert_with(|| toml::Value::Table(toml::map::Map::new()));
    }
    unreachable!("the loop returns at the last part")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::planner::baselines::PlannerKind;

    fn base() -> Config {
        crate::config::test_base()
    }

    #[test]
    fn overrides_set_dotted_keys_and_name_bad_ones() {
        let b = base();
        let c = b
            .with_overrides(&[
                ("reward.c".into(), toml::Value::Integer(3)),
                ("planner.gamma".into(), toml::Value::Float(0.5)),
                ("planner.kind".into(), toml::Value::String("greedy".into())),
            ])
            .unwrap();
        assert_eq!(c.reward.c, 3.0);
        assert_eq!(c.planner.gamma, 0.5);
        assert_eq!(c.planner.kind, PlannerKind::Greedy);
        assert_eq!(b.reward.c, 10.0, "the base is untouched");
        let bad = |key: &str, v: toml::Value| {
            let e = b
                .with_overrides(&[
                    ("reward.c".into(), toml::Value::Float(1.0)),
                    (key.into(), v),
                ])
                .unwrap_err()
                .to_string();
            assert!(e.contains(&format!("`{key}`")), "{key}: {e}");
            e
        };
        bad("reward.cc", toml::Value::Float(1.0));
        bad("rewrd.c", toml::Value::Float(1.0));
        let e = bad("planner.gamma", toml::Value::String("high".into()));
        assert!(e.contains("invalid type"), "{e}");
        let e = bad("planner.gamma", toml::Value::Float(1.5));
        assert!(e.contains("(0, 1)"), "{e}");
        bad("reward.c.x", toml::Value::Float(1.0));
        bad("seed", toml::Value::Integer(1));
        let e = bad("episode.steps", toml::Value::Integer(500));
        assert!(e.contains("200"), "{e}");
    }
}
