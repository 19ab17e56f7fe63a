//! TOML files read once, for every kind: a config, a sweep and a grid search each read and
//! parse their file here, so a file that cannot be read or parsed is the same error naming
//! it, and a bad value is an error naming the file and its key.

use std::path::{Path, PathBuf};

use serde::de::DeserializeOwned;

use super::ConfigError;
use crate::limits::LimitError;

/// The text of the file at `path`.
pub fn read_text(path: &Path) -> Result<String, ConfigError> {
    std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
        path: path.to_path_buf(),
        source,
    })
}

/// TOML text parsed into `T` (unknown keys and wrong types are errors of serde's, naming
/// them); `path` names the text in errors.
pub fn parse<T: DeserializeOwned>(text: &str, path: &Path) -> Result<T, ConfigError> {
    toml::from_str(text).map_err(|e| ConfigError::Parse {
        path: path.to_path_buf(),
        message: e.to_string().trim_end().to_string(),
    })
}

/// The file at `path`, read and parsed into `T`.
pub fn read<T: DeserializeOwned>(path: &Path) -> Result<T, ConfigError> {
    parse(&read_text(path)?, path)
}

/// A file that `path`'s file names (`data = "x.csv"`, `base = "b.toml"`), relative to
/// its directory.
pub fn relative(path: &Path, name: &Path) -> PathBuf {
    path.parent().unwrap_or(Path::new(".")).join(name)
}

/// The error of a value in the file at `path`: `err(key, message)`.
pub fn value_error(path: &Path) -> impl Fn(&str, String) -> ConfigError + '_ {
    move |key, message| ConfigError::Value {
        path: path.to_path_buf(),
        key: key.to_string(),
        message,
    }
}

/// A keyed check's error as the error of a value in the file at `path`.
pub fn limit_error(path: &Path) -> impl Fn(LimitError) -> ConfigError + '_ {
    move |l| ConfigError::Value {
        path: path.to_path_buf(),
        key: l.key,
        message: l.message,
    }
}
