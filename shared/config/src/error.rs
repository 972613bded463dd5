//! What can be wrong with a configuration file.

use std::fmt;
use std::path::PathBuf;
use trolley_fusion::InvalidSetting;

/// A configuration that cannot be used; every message is one line naming the file, line or
/// key.
#[derive(Debug)]
pub enum ConfigError {
    /// The file could not be read.
    Read {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// Not TOML, an unknown key, or a value of the wrong type.
    Parse {
        /// The file (none when parsing text).
        path: Option<PathBuf>,
        /// 1-based line of the fault, when known.
        line: Option<usize>,
        /// The dotted key (`serial.baud`) or section at the fault, when known.
        key: Option<String>,
        /// The parser's message, on one line.
        message: String,
    },
    /// A value out of range or inconsistent with another.
    Invalid(InvalidSetting),
}

impl ConfigError {
    /// An invalid value of `key`: `message` names it.
    pub fn invalid(key: impl Into<String>, message: impl Into<String>) -> Self {
        ConfigError::Invalid(InvalidSetting::new(key, message))
    }

    /// The key at fault, when known.
    pub fn key(&self) -> Option<&str> {
        match self {
            ConfigError::Read { .. } => None,
            ConfigError::Parse { key, .. } => key.as_deref(),
            ConfigError::Invalid(e) => Some(&e.key),
        }
    }

    /// The same error, read from `path`.
    pub(crate) fn in_file(self, file: &std::path::Path) -> Self {
        match self {
            ConfigError::Parse {
                line, key, message, ..
            } => ConfigError::Parse {
                path: Some(file.to_path_buf()),
                line,
                key,
                message,
            },
            other => other,
        }
    }
}

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ConfigError::Read { path, source } => write!(f, "{}: {source}", path.display()),
            ConfigError::Parse {
                path,
                line,
                key,
                message,
            } => {
                if let Some(p) = path {
                    write!(f, "{}: ", p.display())?;
                }
                if let Some(l) = line {
                    write!(f, "line {l}: ")?;
                }
                if let Some(k) = key {
                    write!(f, "{k}: ")?;
                }
                f.write_str(message)
            }
            ConfigError::Invalid(e) => e.fmt(f),
        }
    }
}

impl std::error::Error for ConfigError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            ConfigError::Read { source, .. } => Some(source),
            ConfigError::Parse { .. } => None,
            ConfigError::Invalid(e) => Some(e),
        }
    }
}

impl From<InvalidSetting> for ConfigError {
    fn from(e: InvalidSetting) -> Self {
        ConfigError::Invalid(e)
    }
}
