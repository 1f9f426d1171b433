//! Where trocar's data directories (`robots/`, `config/`) are found, first match wins:
//!
//! | order | where | when |
//! |---|---|---|
//! | 1 | `$TROCAR_ROBOTS_DIR` / `$TROCAR_CONFIG_DIR` | set (it must then be a directory) |
//! | 2 | `<prefix>/share/trocar/<dir>` | the executable runs from `<prefix>/lib/trocar/` (a colcon / ament install) |
//! | 3 | the source tree the library was compiled from | the executable is not in `<prefix>/lib/trocar/` and runs from a cargo target directory, or was started by cargo (`cargo run`, `cargo test`) |
//!
//! An installed binary therefore never reads the build tree, and when nothing matches the error names
//! the environment variables.

use std::path::{Path, PathBuf};

/// The package name of an install (`<prefix>/lib/trocar`, `<prefix>/share/trocar`).
pub const PACKAGE: &str = "trocar";

/// One of the data directories.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DataDir {
    /// `robots/`: one directory per robot model.
    Robots,
    /// `config/`: tools, procedures, ROS parameters.
    Config,
}

impl DataDir {
    /// The directory's name in the source tree and under `share/trocar/`.
    pub fn name(self) -> &'static str {
        match self {
            DataDir::Robots => "robots",
            DataDir::Config => "config",
        }
    }

    /// The environment variable that overrides the lookup.
    pub fn env(self) -> &'static str {
        match self {
            DataDir::Robots => crate::robot::ROBOTS_DIR_ENV,
            DataDir::Config => crate::task::CONFIG_DIR_ENV,
        }
    }
}

/// A data directory that could not be found.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum DataDirError {
    #[error("${var} is '{}', which is not a directory", path.display())]
    EnvNotADirectory { var: &'static str, path: PathBuf },
    #[error("no {name} directory found: set ${var} (or install trocar so that {} exists); {why}", install.display())]
    NotFound {
        name: &'static str,
        var: &'static str,
        install: PathBuf,
        why: String,
    },
}

/// The data directory `dir` (see the module docs for the order).
pub fn locate(dir: DataDir) -> Result<PathBuf, DataDirError> {
    let exe = std::env::current_exe().ok();
    locate_with(
        dir,
        std::env::var_os(dir.env()).map(PathBuf::from),
        exe.as_deref(),
        std::env::var_os("CARGO").is_some(),
    )
}

/// The data directory `dir`, or where it was looked for when not found (the variable's value or the
/// install's `share/trocar/<dir>`, which then does not exist): for listings and paths that fail
/// later anyway; [`locate`] gives the error that names the variables.
pub fn located_or_expected(dir: DataDir) -> PathBuf {
    locate(dir).unwrap_or_else(|e| match e {
        DataDirError::EnvNotADirectory { path, .. } => path,
        DataDirError::NotFound { install, .. } => install,
    })
}

/// [`locate`] with its inputs given: the variable's value, the executable, whether cargo started it.
fn locate_with(
    dir: DataDir,
    env: Option<PathBuf>,
    exe: Option<&Path>,
    run_by_cargo: bool,
) -> Result<PathBuf, DataDirError> {
    if let Some(path) = env.filter(|p| !p.as_os_str().is_empty()) {
        return if path.is_dir() {
            Ok(path)
        } else {
            Err(DataDirError::EnvNotADirectory {
                var: dir.env(),
                path,
            })
        };
    }
    let install = exe
        .and_then(install_prefix)
        .map(|prefix| prefix.join("share").join(PACKAGE).join(dir.name()));
    if let Some(p) = install.as_ref().filter(|p| p.is_dir()) {
        return Ok(p.clone());
    }
    let from_target = exe.is_some_and(in_cargo_target_dir);
    let source = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("..")
        .join(dir.name());
    if install.is_none() && (from_target || run_by_cargo) && source.is_dir() {
        return Ok(source);
    }
    let why = match (exe, &install, from_target || run_by_cargo) {
        (None, _, _) => "the executable's path is unknown".to_string(),
        (Some(_), Some(p), _) => format!("the install has no {}", p.display()),
        (Some(e), None, false) => format!(
            "{} is neither in <prefix>/lib/{PACKAGE}/ nor in a cargo target directory",
            e.display()
        ),
        (Some(_), None, true) => format!("the source tree's {} is gone", source.display()),
    };
    Err(DataDirError::NotFound {
        name: dir.name(),
        var: dir.env(),
        install: install
            .unwrap_or_else(|| Path::new("<prefix>/share").join(PACKAGE).join(dir.name())),
        why,
    })
}

/// `<prefix>` of an executable at `<prefix>/lib/trocar/<name>`.
fn install_prefix(exe: &Path) -> Option<PathBuf> {
    let pkg_dir = exe.parent()?;
    let lib = pkg_dir.parent()?;
    if pkg_dir.file_name()? == PACKAGE && lib.file_name()? == "lib" {
        lib.parent().map(Path::to_path_buf)
    } else {
        None
    }
}

/// Whether an ancestor of `exe` is a cargo target directory (cargo marks it with `CACHEDIR.TAG`).
fn in_cargo_target_dir(exe: &Path) -> bool {
    exe.ancestors()
        .skip(1)
        .any(|d| d.join("CACHEDIR.TAG").is_file())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tmp(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("trocar-data-dir-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn the_variable_wins_and_must_be_a_directory() {
        let d = tmp("env");
        let got = locate_with(DataDir::Robots, Some(d.clone()), None, true).unwrap();
        assert_eq!(got, d);
        let missing = d.join("nope");
        let e = locate_with(DataDir::Robots, Some(missing), None, true).unwrap_err();
        assert!(e.to_string().starts_with("$TROCAR_ROBOTS_DIR is '"), "{e}");
    }

    #[test]
    fn an_installed_executable_reads_share_and_never_the_source_tree() {
        let prefix = tmp("install");
        let exe = prefix.join("lib").join(PACKAGE).join("placement");
        std::fs::create_dir_all(exe.parent().unwrap()).unwrap();
        let e = locate_with(DataDir::Config, None, Some(&exe), false).unwrap_err();
        let msg = e.to_string();
        assert!(
            msg.contains("$TROCAR_CONFIG_DIR") && msg.contains("share/trocar/config"),
            "{msg}"
        );
        let share = prefix.join("share").join(PACKAGE).join("config");
        std::fs::create_dir_all(&share).unwrap();
        assert_eq!(
            locate_with(DataDir::Config, None, Some(&exe), false).unwrap(),
            share
        );
    }

    #[test]
    fn the_source_tree_only_from_a_target_dir_or_cargo() {
        let target = tmp("target");
        std::fs::write(
            target.join("CACHEDIR.TAG"),
            "Signature: 8a477f597d28d172789f06886806bc55",
        )
        .unwrap();
        let exe = target.join("release").join("placement");
        let source = Path::new(env!("CARGO_MANIFEST_DIR")).join("../robots");
        assert_eq!(
            locate_with(DataDir::Robots, None, Some(&exe), false).unwrap(),
            source
        );
        let elsewhere = tmp("elsewhere").join("placement");
        assert_eq!(
            locate_with(DataDir::Robots, None, Some(&elsewhere), true).unwrap(),
            source
        );
        let e = locate_with(DataDir::Robots, None, Some(&elsewhere), false).unwrap_err();
        assert!(
            e.to_string().contains("nor in a cargo target directory"),
            "{e}"
        );
    }
}
