//! Where built maps are kept: `$TROCAR_CACHE_DIR`, else the user's cache directory
//! (`$XDG_CACHE_HOME/trocar`, usually `~/.cache/trocar`), under `capmaps/`, one file per
//! robot model hash × arm × grid × build settings × format version, so each map is built once
//! and a map built with other settings (or by an earlier build algorithm) is never taken for it.

use super::build::{build, BuildEvent, BuildOptions};
use super::file::{self, Expect, FORMAT_VERSION};
use super::map::CapabilityMap;
use super::CapmapError;
use crate::robot::{Robot, Side};
use std::path::{Path, PathBuf};

/// Environment variable overriding the cache directory.
pub const CACHE_DIR_ENV: &str = "TROCAR_CACHE_DIR";

/// The trocar cache directory.
pub fn cache_dir() -> PathBuf {
    if let Some(d) = std::env::var_os(CACHE_DIR_ENV).filter(|d| !d.is_empty()) {
        return PathBuf::from(d);
    }
    dirs::cache_dir()
        .unwrap_or_else(std::env::temp_dir)
        .join("trocar")
}

/// Cache file of a map: keyed by robot name, model hash, arm, grid, build settings
/// ([`BuildOptions::settings_key`]) and format version.
pub fn cache_path(dir: &Path, robot: &Robot, side: Side, opts: &BuildOptions) -> PathBuf {
    dir.join("capmaps").join(format!(
        "{}-{}-{}-{}-s{}-f{}.capmap",
        robot.name(),
        &robot.model_hash[..16.min(robot.model_hash.len())],
        side,
        opts.grid.key(),
        opts.settings_key(),
        FORMAT_VERSION
    ))
}

/// How [`load_or_build`] got its map.
#[derive(Debug)]
pub enum CacheOutcome {
    Loaded(PathBuf),
    /// Built and stored; `refused` is why an existing file was not used.
    Built {
        path: PathBuf,
        refused: Option<CapmapError>,
    },
}

/// The map of `side` at `opts.grid` from the cache, or built (with `opts`) and stored there.
/// A cached file that fails any check is never used: it is rebuilt, and the reason returned.
pub fn load_or_build(
    dir: &Path,
    robot: &Robot,
    side: Side,
    opts: &BuildOptions,
    progress: &(dyn Fn(BuildEvent) + Sync),
) -> Result<(CapabilityMap, CacheOutcome), CapmapError> {
    let path = cache_path(dir, robot, side, opts);
    let want = Expect {
        robot: robot.name(),
        model_hash: &robot.model_hash,
        arm: side,
        grid: Some(opts.grid),
    };
    let refused = if path.is_file() {
        match file::load_expecting(&path, &want) {
            Ok(map) => return Ok((map, CacheOutcome::Loaded(path))),
            Err(e) => Some(e),
        }
    } else {
        None
    };
    let (map, _) = build(robot, side, opts, progress)?;
    file::save(&map, &path)?;
    Ok((map, CacheOutcome::Built { path, refused }))
}
