//! `--set key.path=value` overrides of a config file, for the measurement programs and the
//! agent's commands: applied to the file's TOML before it is deserialized, so an override goes
//! through the same strict parsing (unknown keys, wrong types) and the same range checks as a
//! value written in the file.

use std::fmt;
use std::str::FromStr;

/// One override: a dotted key path and a TOML value.
#[derive(Debug, Clone, PartialEq)]
pub struct Override {
    /// Dotted key path, e.g. `perception.face_views`.
    pub key: String,
    /// The value, as TOML.
    pub value: toml::Value,
}

/// Why an override could not be read or applied.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum OverrideError {
    /// Not `key=value`.
    #[error("`{0}`: expected KEY=VALUE, e.g. perception.face_views=1")]
    Syntax(String),
    /// The key path is empty or has an empty part.
    #[error("`{0}`: the key path has an empty part")]
    EmptyKey(String),
    /// A part of the path names a value that is not a table.
    #[error("{key}: `{at}` is a value, not a section")]
    NotASection {
        /// The override's key.
        key: String,
        /// The part of the path that is not a table.
        at: String,
    },
}

impl FromStr for Override {
    type Err = OverrideError;

    /// `KEY=VALUE`, the value as TOML (`1`, `0.5`, `false`, `"model"`, `[0.4, 0.1]`); a value that
    /// is not TOML is taken as a string, so `perception.rim_anchor=model` works unquoted.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let (key, raw) = s
            .split_once('=')
            .ok_or_else(|| OverrideError::Syntax(s.into()))?;
        let key = key.trim();
        if key.is_empty() || key.split('.').any(|p| p.trim().is_empty()) {
            return Err(OverrideError::EmptyKey(s.into()));
        }
        let raw = raw.trim();
        let value = format!("v = {raw}")
            .parse::<toml::Table>()
            .ok()
            .and_then(|mut t| t.remove("v"))
            .unwrap_or_else(|| toml::Value::String(raw.into()));
        Ok(Override {
            key: key.into(),
            value,
        })
    }
}

impl fmt::Display for Override {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}={}", self.key, self.value)
    }
}

/// Sets every override in `table`, creating sections as needed; later overrides win.
pub fn apply(table: &mut toml::Table, overrides: &[Override]) -> Result<(), OverrideError> {
    for o in overrides {
        let parts: Vec<&str> = o.key.split('.').map(str::trim).collect();
        let (last, sections) = parts
            .split_last()
            .ok_or_else(|| OverrideError::EmptyKey(o.key.clone()))?;
        let mut t = &mut *table;
        for (i, p) in sections.iter().enumerate() {
            let entry = t
                .entry((*p).to_string())
                .or_insert_with(|| toml::Value::Table(toml::Table::new()));
            t = match entry {
                toml::Value::Table(inner) => inner,
                _ => {
                    return Err(OverrideError::NotASection {
                        key: o.key.clone(),
                        at: parts[..=i].join("."),
                    })
                }
            };
        }
        t.insert((*last).to_string(), o.value.clone());
    }
    Ok(())
}
