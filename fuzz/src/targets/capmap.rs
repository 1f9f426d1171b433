//! The capability-map file reader: whole files ([`file`]), and header and sections behind a valid
//! prefix ([`header`]); every map that loads is then queried the way the nodes and the planner do.

use crate::targets::Outcome;
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use std::path::Path;
use trocar::capmap::file::{self, FORMAT_VERSION, MAGIC};
use trocar::capmap::validate::nth_reachable_bin;
use trocar::capmap::{CapabilityMap, MirroredMap};

/// Most bins and voxels queried per map.
const QUERIES: usize = 64;

/// A map file's bytes, as read from a shared cache.
pub fn file(data: &[u8]) -> Outcome {
    let map = file::from_bytes(data, Path::new("fuzz.capmap")).map_err(|e| e.to_string())?;
    query(&map);
    Ok(())
}

/// The JSON header, a NUL byte, then the payload: put behind a prefix with the right lengths and
/// checksum, so that mutations reach the header and section checks.
pub fn header(data: &[u8]) -> Outcome {
    let cut = data.iter().position(|&b| b == 0).unwrap_or(data.len());
    let (json, payload) = (&data[..cut], data.get(cut + 1..).unwrap_or(&[]));
    file(&assemble(json, payload))
}

/// A file of `json` (space-padded) and `payload` (zero-padded) with a valid prefix.
pub fn assemble(json: &[u8], payload: &[u8]) -> Vec<u8> {
    let mut meta = json.to_vec();
    meta.resize(json.len().div_ceil(8) * 8, b' ');
    let mut body = payload.to_vec();
    body.resize(payload.len().div_ceil(8) * 8, 0);
    let mut out = Vec::with_capacity(64 + meta.len() + body.len());
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
    out.extend_from_slice(&(meta.len() as u32).to_le_bytes());
    out.extend_from_slice(&(body.len() as u64).to_le_bytes());
    out.resize(64, 0);
    out.extend_from_slice(&meta);
    out.extend_from_slice(&body);
    fix_checksum(&mut out);
    out
}

/// Store the right CRC-32 (of the file with bytes 24..28 zeroed) in a file of at least 64 bytes.
pub fn fix_checksum(out: &mut [u8]) {
    let mut h = crc32fast::Hasher::new();
    h.update(&out[..24]);
    h.update(&[0; 4]);
    h.update(&out[28..]);
    let crc = h.finalize();
    out[24..28].copy_from_slice(&crc.to_le_bytes());
}

/// Look up, walk and summarise `map` as the server, the planner and `trocar capmap` do.
fn query(map: &CapabilityMap) {
    let g = map.grid();
    let mirrored = MirroredMap::new(map);
    let n = map.reachable_voxel_count();
    for c in (0..n).step_by(n.div_ceil(QUERIES).max(1)) {
        let v = map.compact_voxel(c);
        let p = g.voxel_center(v);
        std::hint::black_box((map.voxel_configurations(c), map.voxel_orientations(c)));
        for o in [0, g.orientations() as u32 / 2] {
            let pose = Isometry3::from_parts(Translation3::from(p), UnitQuaternion::identity());
            let rot = Isometry3::rotation(Vector3::new(0.3, 0.2, o as f64 * 0.01));
            std::hint::black_box((map.lookup(&(pose * rot)), mirrored.lookup(&pose)));
        }
    }
    let total = map.reachable_bin_count();
    for i in (0..total).step_by(total.div_ceil(QUERIES as u64).max(1) as usize) {
        let b = nth_reachable_bin(map, i);
        std::hint::black_box((map.representative(b), map.bin_count(b), map.reachable(b)));
    }
    for (b, count) in map.reachable_bins().take(QUERIES) {
        std::hint::black_box((b, count));
    }
    std::hint::black_box(map.stats(None));
    let inv = map.inverse();
    std::hint::black_box(inv.iter().take(QUERIES).count());
    for p in [
        Vector3::zeros(),
        Vector3::new(0.3, 0.2, 0.1),
        Vector3::new(1e6, -1e6, 1e6),
    ] {
        let pose = Isometry3::from_parts(Translation3::from(p), UnitQuaternion::identity());
        std::hint::black_box(map.lookup(&pose));
    }
}
