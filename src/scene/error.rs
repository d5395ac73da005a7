//! The error type of the scene module.
//!
//! Every variant displays as exactly one line that starts with the file it is
//! about (a scene file, an OBJ, a keyframe folder, an env map or an export
//! target), optionally followed by `:line` or `:line:column`.

use std::fmt;
use std::path::{Path, PathBuf};

/// An error while reading, validating or writing scene data.
///
/// `Display` is always a single line that names the file (see
/// `docs/scene-format.md`, "Errors").
#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    /// A file could not be read or written (not found, permission, ...).
    #[error("{}: {message}", path.display())]
    Io { path: PathBuf, message: String },

    /// A problem in a scene file: TOML syntax, unknown key, wrong type,
    /// missing key or a value out of range. `pos` is the 1-based
    /// (line, column) of the offending text when known.
    #[error("{}{}: {message}", path.display(), Pos(*pos))]
    Scene {
        path: PathBuf,
        pos: Option<(usize, usize)>,
        message: String,
    },

    /// A file referenced by a scene key does not exist.
    #[error("{}: {key}: file not found: {}", scene.display(), missing.display())]
    NotFound {
        scene: PathBuf,
        key: String,
        missing: PathBuf,
    },

    /// A malformed or unusable OBJ file; `line` is 1-based when known.
    #[error("{}{}: {message}", path.display(), Line(*line))]
    Obj {
        path: PathBuf,
        line: Option<usize>,
        message: String,
    },

    /// A keyframe folder that is empty, has a gap, or whose frames disagree.
    #[error("{}: {message}", path.display())]
    Animation { path: PathBuf, message: String },

    /// An environment map that cannot be decoded.
    #[error("{}: {message}", path.display())]
    EnvMap { path: PathBuf, message: String },

    /// An error in a file that a scene file refers to, prefixed with the scene
    /// file and the key that named it.
    #[error("{}: {key}: {inner}", scene.display())]
    In {
        scene: PathBuf,
        key: String,
        inner: Box<SceneError>,
    },
}

struct Pos(Option<(usize, usize)>);

impl fmt::Display for Pos {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.0 {
            Some((l, c)) => write!(f, ":{l}:{c}"),
            None => Ok(()),
        }
    }
}

struct Line(Option<usize>);

impl fmt::Display for Line {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.0 {
            Some(l) => write!(f, ":{l}"),
            None => Ok(()),
        }
    }
}

/// Collapse any multi-line text (e.g. a message from a dependency) into one line.
pub(crate) fn one_line(s: impl AsRef<str>) -> String {
    let parts: Vec<&str> = s
        .as_ref()
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty())
        .collect();
    parts.join("; ")
}

impl SceneError {
    pub(crate) fn io(path: &Path, err: &std::io::Error) -> SceneError {
        let message = match err.kind() {
            std::io::ErrorKind::NotFound => "file not found".to_string(),
            _ => one_line(err.to_string()),
        };
        SceneError::Io {
            path: path.to_path_buf(),
            message,
        }
    }

    pub(crate) fn obj(path: &Path, line: Option<usize>, message: impl AsRef<str>) -> SceneError {
        SceneError::Obj {
            path: path.to_path_buf(),
            line,
            message: one_line(message),
        }
    }

    pub(crate) fn animation(path: &Path, message: impl AsRef<str>) -> SceneError {
        SceneError::Animation {
            path: path.to_path_buf(),
            message: one_line(message),
        }
    }

    pub(crate) fn envmap(path: &Path, message: impl AsRef<str>) -> SceneError {
        SceneError::EnvMap {
            path: path.to_path_buf(),
            message: one_line(message),
        }
    }

    /// Wrap an error about a referenced file with the scene file and key.
    pub(crate) fn within(self, scene: &Path, key: &str) -> SceneError {
        SceneError::In {
            scene: scene.to_path_buf(),
            key: key.to_string(),
            inner: Box::new(self),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn display_is_one_line_and_names_the_file() {
        let e = SceneError::Scene {
            path: PathBuf::from("scenes/x.toml"),
            pos: Some((3, 1)),
            message: one_line("first\nsecond"),
        };
        assert_eq!(e.to_string(), "scenes/x.toml:3:1: first; second");
        let e = SceneError::obj(Path::new("a.obj"), Some(7), "bad")
            .within(Path::new("s.toml"), "object.mesh");
        assert_eq!(e.to_string(), "s.toml: object.mesh: a.obj:7: bad");
        let e = SceneError::NotFound {
            scene: PathBuf::from("s.toml"),
            key: "object.mesh".into(),
            missing: PathBuf::from("/abs/b.obj"),
        };
        assert_eq!(
            e.to_string(),
            "s.toml: object.mesh: file not found: /abs/b.obj"
        );
    }
}
