//! The bit sections of a loaded map checked against each other: the inverse bits must be the
//! transpose of the voxel bits (no bit past the orientations or the compact voxels), so that no
//! lookup, walk or inverse of a checksum-valid but inconsistent file indexes past a section.

use super::map::CapabilityMap;

/// `Err(message)` when `voxel_bits` and `inverse_bits` of `map` disagree.
pub(crate) fn check_bits(map: &CapabilityMap) -> Result<(), String> {
    let orientations = map.grid().orientations();
    let w = map.words_per_orientation();
    let inv = map.inverse_bits();
    let total: u64 = inv.iter().map(|x| x.count_ones() as u64).sum();
    if total != map.reachable_bin_count() {
        return Err(format!(
            "inverse_bits hold {total} reachable bins, voxel_bits {}",
            map.reachable_bin_count()
        ));
    }
    for c in 0..map.reachable_voxel_count() {
        for (k, &word) in map.voxel_orientation_bits(c).iter().enumerate() {
            let mut x = word;
            while x != 0 {
                let o = k * 64 + x.trailing_zeros() as usize;
                x &= x - 1;
                if o >= orientations {
                    return Err(format!(
                        "voxel_bits of compact voxel {c} set orientation {o} of {orientations}"
                    ));
                }
                if inv[o * w + c / 64] >> (c % 64) & 1 == 0 {
                    return Err(format!(
                        "inverse_bits lack bin (compact voxel {c}, orientation {o}) of voxel_bits"
                    ));
                }
            }
        }
    }
    Ok(())
}
