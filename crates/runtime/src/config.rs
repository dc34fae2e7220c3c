//! Reading a TOML config file, one way for every process, so each error names the file (and,
//! from the parser, the line, column and key).

use std::path::{Path, PathBuf};

use serde::de::DeserializeOwned;

/// A config file that could not be used: where and why.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    // The io error is in the message, not a `source`: `{:#}` would print it twice.
    #[error("{}: {error}", path.display())]
    Read {
        path: PathBuf,
        error: std::io::Error,
    },
    /// Unparsable, an unknown or missing key, or a value the checks refuse.
    #[error("{}: {message}", path.display())]
    Invalid { path: PathBuf, message: String },
}

impl ConfigError {
    /// A value the process's own checks refused (`message` names the key).
    pub fn invalid(path: &Path, message: impl std::fmt::Display) -> Self {
        Self::Invalid {
            path: path.to_path_buf(),
            message: message.to_string(),
        }
    }
}

/// Reads and parses `path`.
pub fn load_toml<T: DeserializeOwned>(path: &Path) -> Result<T, ConfigError> {
    let text = std::fs::read_to_string(path).map_err(|error| ConfigError::Read {
        path: path.to_path_buf(),
        error,
    })?;
    toml::from_str(&text).map_err(|e| ConfigError::invalid(path, e))
}

/// `p` as seen from the directory of the config file `file` (a relative path in a config
/// file means "beside this file", wherever the process was started).
pub fn beside(file: &Path, p: &Path) -> PathBuf {
    if p.is_relative() {
        file.parent().unwrap_or(Path::new(".")).join(p)
    } else {
        p.to_path_buf()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, serde::Deserialize)]
    #[serde(deny_unknown_fields)]
    #[allow(dead_code)]
    struct Sample {
        rate_hz: f64,
    }

    #[test]
    fn errors_name_the_file_and_the_line() {
        let dir = std::env::temp_dir().join(format!("hmctr-runtime-cfg-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("bad.toml");
        std::fs::write(&p, "rate_hz = 1.0\nrate_hx = 2\n").unwrap();
        let e = load_toml::<Sample>(&p).unwrap_err().to_string();
        assert!(
            e.contains("bad.toml") && e.contains("line 2") && e.contains("rate_hx"),
            "{e}"
        );
        let e = load_toml::<Sample>(&dir.join("missing.toml"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("missing.toml"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
        assert_eq!(
            beside(Path::new("/etc/hmctr/servo.toml"), Path::new("titan2.toml")),
            Path::new("/etc/hmctr/titan2.toml")
        );
        assert_eq!(
            beside(Path::new("servo.toml"), Path::new("/a")),
            Path::new("/a")
        );
    }
}
