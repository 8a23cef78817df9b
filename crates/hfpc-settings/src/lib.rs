//! Strict TOML settings with `--set dotted.key=value` overrides: the loading rules every hfpc
//! process shares, whether it reads a whole deployment (`hfpc-config`) or only a driver's own
//! settings (`hfpc-driver`).
//!
//! Loading is strict: every type error names its dotted key (via `serde_path_to_error`) and an
//! override that does not fit the tree names the key and why. Semantic checks belong to the
//! caller, which names the key too, so a bad setting always answers "which key, and why".

use serde::de::DeserializeOwned;
use std::path::{Path, PathBuf};

/// A configuration error: the dotted key and why it was refused.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("cannot read config file {path}: {source}")]
    Io {
        /// File that failed.
        path: PathBuf,
        /// Cause.
        source: std::io::Error,
    },
    /// TOML syntax error.
    #[error("config file {path} is not valid TOML: {message}")]
    Syntax {
        /// File that failed.
        path: PathBuf,
        /// Parser message (with line and column).
        message: String,
    },
    /// A key has the wrong type, is unknown, or is missing.
    #[error("config key `{key}`: {message}")]
    Key {
        /// Dotted key path (e.g. `motors[0].resistance_ohm`).
        key: String,
        /// Why it was refused.
        message: String,
    },
    /// A `--set key=value` override is malformed.
    #[error("override `{0}`: expected dotted.key=value")]
    Override(String),
}

impl ConfigError {
    /// A refused key and the reason.
    pub fn key(key: impl Into<String>, message: impl Into<String>) -> Self {
        ConfigError::Key {
            key: key.into(),
            message: message.into(),
        }
    }
}

/// Read `path` as TOML and apply `overrides` (each `dotted.key=value`) to the tree.
pub fn load_value(path: &Path, overrides: &[String]) -> Result<toml::Value, ConfigError> {
    let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    parse_value(&text, path, overrides)
}

/// Parse TOML `text` (`origin` names it in messages) and apply `overrides`.
pub fn parse_value(
    text: &str,
    origin: &Path,
    overrides: &[String],
) -> Result<toml::Value, ConfigError> {
    let mut value: toml::Value = toml::from_str(text).map_err(|e| ConfigError::Syntax {
        path: origin.to_path_buf(),
        message: e.to_string(),
    })?;
    for o in overrides {
        apply_override(&mut value, o)?;
    }
    Ok(value)
}

/// Deserialize a settings tree; a wrong type, an unknown or a missing key names its dotted path.
pub fn deserialize<T: DeserializeOwned>(value: toml::Value) -> Result<T, ConfigError> {
    serde_path_to_error::deserialize(value).map_err(|e| {
        let key = e.path().to_string();
        ConfigError::key(key, e.into_inner().to_string())
    })
}

/// The directory a settings file's relative paths are resolved against.
pub fn base_dir(path: &Path) -> PathBuf {
    path.parent()
        .map(Path::to_path_buf)
        .unwrap_or_else(|| PathBuf::from("."))
}

/// A key is `name(.name|[index])*`, names of letters, digits, `_` and `-`: `a..b`, `.a`, `]a`,
/// `a[x]` name nothing.
fn well_formed(key: &str) -> bool {
    let name = |s: &str| {
        !s.is_empty()
            && s.bytes()
                .all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-')
    };
    let mut rest = key;
    let mut first = true;
    while !rest.is_empty() {
        if let Some(r) = rest.strip_prefix('[') {
            let Some(end) = r.find(']') else {
                return false;
            };
            if first || end == 0 || !r[..end].bytes().all(|b| b.is_ascii_digit()) {
                return false;
            }
            rest = &r[end + 1..];
        } else {
            let r = if first {
                rest
            } else {
                match rest.strip_prefix('.') {
                    Some(r) => r,
                    None => return false,
                }
            };
            let end = r.find(['.', '[']).unwrap_or(r.len());
            if !name(&r[..end]) {
                return false;
            }
            rest = &r[end..];
        }
        first = false;
    }
    !first
}

/// Apply one `dotted.key=value` override to a TOML tree. The value is parsed as a TOML value
/// (`1e-3`, `true`, `[1, 2]`, `"text"`); a bare word that is not valid TOML is taken as a string.
/// Array elements are addressed as `key[i]` or `key.i`.
pub fn apply_override(root: &mut toml::Value, spec: &str) -> Result<(), ConfigError> {
    let (key, raw) = spec
        .split_once('=')
        .ok_or_else(|| ConfigError::Override(spec.to_string()))?;
    let key = key.trim();
    if !well_formed(key) {
        return Err(ConfigError::Override(spec.to_string()));
    }
    let raw = raw.trim();
    let value = match toml::from_str::<toml::Table>(&format!("v = {raw}")) {
        Ok(mut t) => t.remove("v").unwrap_or(toml::Value::String(raw.into())),
        Err(_) => toml::Value::String(raw.to_string()),
    };
    let parts: Vec<String> = key
        .replace('[', ".")
        .replace(']', "")
        .split('.')
        .map(str::to_string)
        .collect();
    let mut cur = root;
    for (i, part) in parts.iter().enumerate() {
        let last = i + 1 == parts.len();
        cur = match cur {
            toml::Value::Table(t) => {
                if last {
                    t.insert(part.clone(), value);
                    return Ok(());
                }
                t.entry(part.clone())
                    .or_insert_with(|| toml::Value::Table(toml::Table::new()))
            }
            toml::Value::Array(a) => {
                let idx: usize = part.parse().map_err(|_| {
                    ConfigError::key(key, format!("`{part}` is not an index of an array"))
                })?;
                let len = a.len();
                let slot = a.get_mut(idx).ok_or_else(|| {
                    ConfigError::key(key, format!("index {idx} out of range (len {len})"))
                })?;
                if last {
                    *slot = value;
                    return Ok(());
                }
                slot
            }
            _ => {
                return Err(ConfigError::key(
                    key,
                    format!("`{part}` is inside a value that is not a table"),
                ))
            }
        };
    }
    Ok(())
}
