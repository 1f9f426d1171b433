//! The capability-map file (the I/O edge of `capmap`): versioned, checksummed, memory-mapped.
//!
//! Layout (little-endian):
//!
//! | bytes | content |
//! |---|---|
//! | 0..8 | magic `TROCAPMP` |
//! | 8..12 | format version ([`FORMAT_VERSION`]) |
//! | 12..16 | length of the JSON header |
//! | 16..24 | length of the payload |
//! | 24..28 | CRC-32 of the whole file with these four bytes zeroed |
//! | 28..64 | zero |
//! | 64.. | JSON header ([`MapMeta`]: robot, arm, model hash, grid, box, samples, convergence, sections), space-padded to 8 bytes |
//! | then | payload: the sections of [`CapabilityMap`], each 8-byte aligned |
//!
//! Loading memory-maps the file and refuses, each with its own [`CapmapError`], a file that is not a
//! map, of another version, truncated, with a wrong checksum, with an inconsistent header, or with
//! another direction lattice; [`load_expecting`] also refuses another model, arm or grid.
//! Saving writes a temporary file in the target directory, syncs it and renames it over the
//! target, so a reader never sees a half-written map (and a mapped file is never modified in place).

use super::grid::Grid;
use super::map::{CapabilityMap, MapMeta, Storage};
use super::{CapmapError, GridParams};
use crate::robot::Side;
use std::io::Write;
use std::path::{Path, PathBuf};

pub const MAGIC: &[u8; 8] = b"TROCAPMP";
/// Bumped whenever the layout or the meaning of any stored array changes.
pub const FORMAT_VERSION: u32 = 4;
const PREFIX: usize = 64;

#[cfg(target_endian = "big")]
compile_error!("capability-map files are little-endian and memory-mapped as is");

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> CapmapError + '_ {
    move |source| CapmapError::Io {
        path: path.to_path_buf(),
        source,
    }
}

fn checksum(bytes: &[u8]) -> u32 {
    let mut h = crc32fast::Hasher::new();
    h.update(&bytes[..24]);
    h.update(&[0u8; 4]);
    h.update(&bytes[28..]);
    h.finalize()
}

/// The file's bytes (prefix, header, payload).
pub fn to_bytes(map: &CapabilityMap) -> Vec<u8> {
    let mut meta = serde_json::to_vec(map.meta()).expect("map metadata serializes");
    while !meta.len().is_multiple_of(8) {
        meta.push(b' ');
    }
    let payload = map.payload();
    let mut out = Vec::with_capacity(PREFIX + meta.len() + payload.len());
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
    out.extend_from_slice(&(meta.len() as u32).to_le_bytes());
    out.extend_from_slice(&(payload.len() as u64).to_le_bytes());
    out.extend_from_slice(&[0u8; 4]);
    out.resize(PREFIX, 0);
    out.extend_from_slice(&meta);
    out.extend_from_slice(payload);
    let crc = checksum(&out);
    out[24..28].copy_from_slice(&crc.to_le_bytes());
    out
}

/// Save atomically (temporary file + rename); creates the directory.
pub fn save(map: &CapabilityMap, path: &Path) -> Result<(), CapmapError> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    };
    std::fs::create_dir_all(&dir).map_err(io(&dir))?;
    let bytes = to_bytes(map);
    let mut tmp = tempfile::Builder::new()
        .prefix(".capmap-")
        .suffix(".tmp")
        .tempfile_in(&dir)
        .map_err(io(&dir))?;
    tmp.write_all(&bytes).map_err(io(tmp.path()))?;
    tmp.as_file().sync_all().map_err(io(path))?;
    tmp.persist(path).map_err(|e| CapmapError::Io {
        path: path.to_path_buf(),
        source: e.error,
    })?;
    Ok(())
}

/// Parse and check a prefix + header; returns (meta, payload offset).
fn parse(bytes: &[u8], path: &Path) -> Result<(MapMeta, usize), CapmapError> {
    let p = || path.to_path_buf();
    if bytes.len() >= 8 && &bytes[..8] != MAGIC {
        return Err(CapmapError::NotAMap { path: p() });
    }
    if bytes.len() < PREFIX {
        return Err(CapmapError::Truncated {
            path: p(),
            expected: PREFIX as u64,
            actual: bytes.len() as u64,
        });
    }
    let u32_at = |o: usize| u32::from_le_bytes(bytes[o..o + 4].try_into().expect("4 bytes"));
    let version = u32_at(8);
    if version != FORMAT_VERSION {
        return Err(CapmapError::WrongVersion {
            path: p(),
            found: version,
            expected: FORMAT_VERSION,
        });
    }
    let meta_len = u32_at(12) as u64;
    let payload_len = u64::from_le_bytes(bytes[16..24].try_into().expect("8 bytes"));
    let expected = (PREFIX as u64)
        .saturating_add(meta_len)
        .saturating_add(payload_len);
    if (bytes.len() as u64) < expected {
        return Err(CapmapError::Truncated {
            path: p(),
            expected,
            actual: bytes.len() as u64,
        });
    }
    let stored = u32_at(24);
    let computed = checksum(bytes);
    if stored != computed {
        return Err(CapmapError::Corrupt {
            path: p(),
            stored,
            computed,
        });
    }
    let bad = |message: String| CapmapError::BadHeader { path: p(), message };
    if bytes.len() as u64 != expected {
        return Err(bad(format!(
            "{} bytes after the payload",
            bytes.len() as u64 - expected
        )));
    }
    if !meta_len.is_multiple_of(8) {
        return Err(bad("header length is not a multiple of 8".into()));
    }
    if !payload_len.is_multiple_of(8) {
        return Err(bad("payload length is not a multiple of 8".into()));
    }
    let meta_bytes = &bytes[PREFIX..PREFIX + meta_len as usize];
    let meta: MapMeta =
        serde_json::from_slice(meta_bytes).map_err(|e| bad(format!("JSON header: {e}")))?;
    Ok((meta, PREFIX + meta_len as usize))
}

/// Load a map file (memory-mapped) after checking its integrity.
pub fn load(path: &Path) -> Result<CapabilityMap, CapmapError> {
    let f = std::fs::File::open(path).map_err(io(path))?;
    // SAFETY: maps are only ever replaced by rename (never written in place), so the mapped
    // file does not change under us; all bytes are validated before use.
    let mm = unsafe { memmap2::Mmap::map(&f) }.map_err(io(path))?;
    let (meta, offset) = parse(&mm, path)?;
    assemble(meta, Storage::Mapped { map: mm, offset }, path)
}

/// Load a map from the bytes of a map file (copied, not mapped), with every check of [`load`];
/// `path` is only used in messages.
pub fn from_bytes(bytes: &[u8], path: &Path) -> Result<CapabilityMap, CapmapError> {
    let (meta, offset) = parse(bytes, path)?;
    let payload = &bytes[offset..];
    let mut words = vec![0u64; payload.len().div_ceil(8)];
    bytemuck::cast_slice_mut::<u64, u8>(&mut words)[..payload.len()].copy_from_slice(payload);
    assemble(meta, Storage::Owned(words), path)
}

/// The grid, the section table and the direction lattice of a parsed header checked against the
/// payload.
fn assemble(meta: MapMeta, storage: Storage, path: &Path) -> Result<CapabilityMap, CapmapError> {
    // The sections first: a header's grid is only built once the payload holds what it implies.
    super::map::check_sections(&meta, storage.bytes().len()).map_err(|message| {
        CapmapError::BadHeader {
            path: path.to_path_buf(),
            message,
        }
    })?;
    let grid = Grid::new(meta.grid, meta.bbox).map_err(|e| CapmapError::BadHeader {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    let map = CapabilityMap::from_storage(meta, grid, storage, path)?;
    let stored = map.stored_directions();
    let same = map
        .grid()
        .lattice()
        .directions()
        .iter()
        .enumerate()
        .all(|(k, d)| stored[3 * k] == d.x && stored[3 * k + 1] == d.y && stored[3 * k + 2] == d.z);
    if !same {
        return Err(CapmapError::LatticeMismatch {
            path: path.to_path_buf(),
        });
    }
    Ok(map)
}

/// What a loaded map must be for.
#[derive(Debug, Clone, PartialEq)]
pub struct Expect<'a> {
    pub robot: &'a str,
    pub model_hash: &'a str,
    pub arm: Side,
    pub grid: Option<GridParams>,
}

/// Check a loaded map against expectations (model, arm, grid).
pub fn check(map: &CapabilityMap, path: &Path, want: &Expect) -> Result<(), CapmapError> {
    let m = map.meta();
    if m.model_hash != want.model_hash {
        return Err(CapmapError::ModelMismatch {
            path: path.to_path_buf(),
            found_robot: m.robot.clone(),
            found: m.model_hash.chars().take(16).collect(),
            expected_robot: want.robot.to_string(),
            expected: want.model_hash.chars().take(16).collect(),
        });
    }
    if m.arm != want.arm {
        return Err(CapmapError::ArmMismatch {
            path: path.to_path_buf(),
            found: m.arm,
            expected: want.arm,
        });
    }
    if let Some(g) = want.grid {
        if m.grid != g {
            return Err(CapmapError::GridMismatch {
                path: path.to_path_buf(),
                found: m.grid.to_string(),
                expected: g.to_string(),
            });
        }
    }
    Ok(())
}

/// [`load`] and [`check`].
pub fn load_expecting(path: &Path, want: &Expect) -> Result<CapabilityMap, CapmapError> {
    let map = load(path)?;
    check(&map, path, want)?;
    Ok(map)
}
