//! Where built maps are kept: `$TROCAR_CACHE_DIR`, else the user's cache directory
//! (`$XDG_CACHE_HOME/trocar`, usually `~/.cache/trocar`), under `capmaps/`, one file per
//! robot model hash × arm × grid × build settings × format version, so each map is built once
//! and a map built with other settings (or by an earlier build algorithm) is never taken for it.
//! [`scan`] tells which files are still used and [`prune`] removes the stale ones (`trocar capmap
//! cache [--prune]`).

use super::build::{build, BuildEvent, BuildOptions, BUILD_REVISION};
use super::file::{self, Expect, FORMAT_VERSION};
use super::grid::GridParams;
use super::map::CapabilityMap;
use super::map::MapMeta;
use super::CapmapError;
use crate::robot::{Robot, Side};
use serde::Serialize;
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::time::{Duration, SystemTime};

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

/// Where the maps of the cache directory `dir` are kept.
pub fn maps_dir(dir: &Path) -> PathBuf {
    dir.join("capmaps")
}

/// Cache file of a map: keyed by robot name, model hash, arm, grid, build settings
/// ([`BuildOptions::settings_key`]) and format version.
pub fn cache_path(dir: &Path, robot: &Robot, side: Side, opts: &BuildOptions) -> PathBuf {
    maps_dir(dir).join(file_name(robot, side, &opts.grid, &opts.settings_key()))
}

fn file_name(robot: &Robot, side: Side, grid: &GridParams, settings_key: &str) -> String {
    format!(
        "{}{settings_key}-f{FORMAT_VERSION}.capmap",
        name_prefix(robot, side, grid)
    )
}

/// The first 16 digits of a model hash, as file names and messages show it.
fn short_hash(h: &str) -> &str {
    &h[..16.min(h.len())]
}

/// The file name up to the settings key: robot, model hash, arm, grid.
fn name_prefix(robot: &Robot, side: Side, grid: &GridParams) -> String {
    format!(
        "{}-{}-{}-{}-s",
        robot.name(),
        short_hash(&robot.model_hash),
        side,
        grid.key()
    )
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
/// A cached file that fails any check (model, arm, grid, recorded settings key) is never used:
/// it is rebuilt, and the reason returned.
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
        match file::load_expecting(&path, &want)
            .and_then(|map| check_settings(map, &path, &opts.settings_key()))
        {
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

/// `map` when its header records the settings key `key` (the file's name promises it).
fn check_settings(
    map: CapabilityMap,
    path: &Path,
    key: &str,
) -> Result<CapabilityMap, CapmapError> {
    match &map.meta().settings_key {
        Some(k) if k == key => Ok(map),
        found => Err(CapmapError::SettingsMismatch {
            path: path.to_path_buf(),
            found: found
                .clone()
                .map_or_else(|| "not recorded".into(), |k| format!("s{k}")),
            expected: format!("s{key}"),
        }),
    }
}

/// A file under the cache's `capmaps/` and whether this trocar can still use it.
#[derive(Debug, Clone, Serialize)]
pub struct CacheEntry {
    pub path: PathBuf,
    pub bytes: u64,
    /// From the file's header, when it could be read.
    pub robot: Option<String>,
    pub arm: Option<Side>,
    pub grid: Option<GridParams>,
    pub reachable_bins: Option<u64>,
    #[serde(flatten)]
    pub status: EntryStatus,
}

/// Whether a cached file is still used.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "status", content = "reason", rename_all = "snake_case")]
pub enum EntryStatus {
    /// [`load_or_build`] with the settings it was built with finds it and loads it.
    Current,
    /// This trocar never loads it again (why).
    Stale(String),
    /// Kept: whether it is still used cannot be told (why).
    Unknown(String),
}

/// A temporary file of a save is taken for one left by an interrupted save after this long.
pub const TEMP_FILE_AGE: Duration = Duration::from_secs(600);

/// Every file under `dir/capmaps` (sorted by name), each with its [`EntryStatus`]; `robot_named`
/// gives the current model of a robot name (None: unknown robot; asked once per name). A file is
/// *stale* only when neither this trocar nor a newer one can load it through the cache:
/// unreadable (corrupt, truncated, an older format version), built by an older build revision,
/// without recorded build settings (a header written before it recorded them: never loaded,
/// rebuilt), or a temporary file older than [`TEMP_FILE_AGE`]. Everything else this trocar does not
/// load is *unknown* and kept: maps of another model of the robot (another checkout may use
/// them), of a newer format or revision, of an unknown robot, whose settings cannot be told, or
/// not named by the cache.
pub fn scan(
    dir: &Path,
    robot_named: &dyn Fn(&str) -> Option<Robot>,
) -> Result<Vec<CacheEntry>, CapmapError> {
    let maps = maps_dir(dir);
    let listing = match std::fs::read_dir(&maps) {
        Ok(l) => l,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => {
            return Err(CapmapError::Io {
                path: maps,
                source: e,
            })
        }
    };
    let mut paths = Vec::new();
    for item in listing {
        let item = item.map_err(|e| CapmapError::Io {
            path: maps.clone(),
            source: e,
        })?;
        let meta = item.metadata().map_err(|e| CapmapError::Io {
            path: item.path(),
            source: e,
        })?;
        if meta.is_file() {
            paths.push((item.path(), meta));
        }
    }
    paths.sort_by(|a, b| a.0.cmp(&b.0));
    let mut robots: HashMap<String, Option<Robot>> = HashMap::new();
    let mut entries = Vec::with_capacity(paths.len());
    for (path, meta) in paths {
        let mut e = CacheEntry {
            bytes: meta.len(),
            robot: None,
            arm: None,
            grid: None,
            reachable_bins: None,
            status: EntryStatus::Current,
            path,
        };
        let name = e
            .path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        e.status = if name.starts_with(".capmap-") && name.ends_with(".tmp") {
            let age = meta
                .modified()
                .ok()
                .and_then(|t| SystemTime::now().duration_since(t).ok())
                .unwrap_or_default();
            if age >= TEMP_FILE_AGE {
                EntryStatus::Stale("left by an interrupted save".into())
            } else {
                EntryStatus::Unknown("a save may be writing it".into())
            }
        } else if !name.ends_with(".capmap") {
            EntryStatus::Unknown("not a capability-map file".into())
        } else {
            match file::load(&e.path) {
                Err(CapmapError::WrongVersion {
                    found, expected, ..
                }) if found > expected => EntryStatus::Unknown(format!(
                    "file format {found}, newer than this trocar's {expected}"
                )),
                Err(err) => EntryStatus::Stale(format!("unreadable: {err}")),
                Ok(map) => {
                    let m = map.meta();
                    e.robot = Some(m.robot.clone());
                    e.arm = Some(m.arm);
                    e.grid = Some(m.grid);
                    e.reachable_bins = Some(m.reachable_bins);
                    let robot = robots
                        .entry(m.robot.clone())
                        .or_insert_with(|| robot_named(&m.robot));
                    match robot {
                        None => EntryStatus::Unknown(format!("robot {} not found", m.robot)),
                        Some(r) => status_of(r, m, &name),
                    }
                }
            }
        };
        entries.push(e);
    }
    Ok(entries)
}

/// Why a map whose header does not record its build settings is stale: the cache cannot tell
/// which settings built it, so it is never loaded (it is rebuilt).
const UNRECORDED: &str = "its header does not record its build settings (rebuilt when next used)";

/// The status of a readable map `m` stored as `name`, `robot` being its robot's current model.
fn status_of(robot: &Robot, m: &MapMeta, name: &str) -> EntryStatus {
    if robot.model_hash != m.model_hash {
        // (Another checkout, or the robot's files before an edit, may still use it.)
        return EntryStatus::Unknown(format!(
            "built for another model of {} ({}; this one is {}): delete it by hand if no other checkout uses it",
            m.robot,
            short_hash(&m.model_hash),
            short_hash(&robot.model_hash)
        ));
    }
    let Some(revision) = m.build_revision else {
        return EntryStatus::Stale(UNRECORDED.into());
    };
    if let Some(other) = other_revision(revision) {
        return other;
    }
    let prefix = name_prefix(robot, m.arm, &m.grid);
    let stored_key = name
        .strip_prefix(&prefix)
        .and_then(|rest| rest.strip_suffix(&format!("-f{FORMAT_VERSION}.capmap")));
    let Some(stored_key) = stored_key else {
        return EntryStatus::Unknown("not named by the cache for its robot, arm and grid".into());
    };
    match &m.settings_key {
        Some(k) if k == stored_key => EntryStatus::Current,
        Some(k) => {
            EntryStatus::Unknown(format!("named for settings s{stored_key}, built with s{k}"))
        }
        None => EntryStatus::Stale(UNRECORDED.into()),
    }
}

/// The status of a map built by build revision `r` when it is not this trocar's: an older one's
/// is stale, a newer one's unknown.
fn other_revision(r: u32) -> Option<EntryStatus> {
    use std::cmp::Ordering::*;
    match r.cmp(&BUILD_REVISION) {
        Less => Some(EntryStatus::Stale(format!(
            "built by build revision {r} (this trocar builds revision {BUILD_REVISION})"
        ))),
        Greater => Some(EntryStatus::Unknown(format!(
            "built by build revision {r}, newer than this trocar's {BUILD_REVISION}"
        ))),
        Equal => None,
    }
}

/// Remove the stale entries (see [`scan`]); returns the removed paths and their bytes.
pub fn prune(entries: &[CacheEntry]) -> Result<(Vec<PathBuf>, u64), CapmapError> {
    let mut removed = Vec::new();
    let mut bytes = 0;
    for e in entries {
        if let EntryStatus::Stale(_) = e.status {
            std::fs::remove_file(&e.path).map_err(|err| CapmapError::Io {
                path: e.path.clone(),
                source: err,
            })?;
            removed.push(e.path.clone());
            bytes += e.bytes;
        }
    }
    Ok((removed, bytes))
}
