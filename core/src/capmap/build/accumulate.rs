//! Per-thread accumulators: counts per bin and voxel, the voxels' representative configurations,
//! the completion's marks and new bins; and their order-independent merge.

use super::super::boxik::Normal;
use super::super::grid::{fast_floor, Bin};
use super::super::huge::HugeArray;
use super::super::map::{approach_face, quantize, REP_FACES};
use super::context::Ctx;
use super::sample::splitmix;
use crate::kinematics::{ArmScratch, CollisionScratch, Frame};
use crate::linalg::MAX_DOF;
use std::collections::{HashMap, HashSet};
use std::hash::{BuildHasherDefault, Hasher};

/// Samples counted at once (see [`Acc::flush`]).
const BATCH: usize = 64;

/// Hasher for bin indices (already well spread after a mix).
#[derive(Default)]
pub(super) struct BinHasher(u64);

impl Hasher for BinHasher {
    fn finish(&self) -> u64 {
        self.0
    }
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 = splitmix(self.0 ^ b as u64);
        }
    }
    fn write_u64(&mut self, x: u64) {
        self.0 = splitmix(self.0 ^ x);
    }
}

/// A bin first reached in the current round: its sample of least key so far.
#[derive(Clone, Copy)]
pub(super) struct NewBin {
    pub(super) key: u64,
    pub(super) q: [f64; MAX_DOF],
}

/// Whether sample (ka, qa) precedes (kb, qb): by key, ties by the configuration's bits.
fn precedes(ka: u64, qa: &[f64; MAX_DOF], kb: u64, qb: &[f64; MAX_DOF]) -> bool {
    sample_order(ka, qa, kb, qb).is_lt()
}

/// The order of [`precedes`].
pub(super) fn sample_order(
    ka: u64,
    qa: &[f64; MAX_DOF],
    kb: u64,
    qb: &[f64; MAX_DOF],
) -> std::cmp::Ordering {
    (ka, qa.map(f64::to_bits)).cmp(&(kb, qb.map(f64::to_bits)))
}

/// A collision-free sample waiting to be counted.
#[derive(Clone, Copy)]
struct Pending {
    bin: usize,
    voxel: u32,
    slot: u32,
    key: u64,
    q: [f64; MAX_DOF],
}

/// Per-thread accumulator over the build box.
pub(super) struct Acc {
    pub(super) counts: HugeArray<u8>,
    /// Collision-free samples waiting to be counted (batched so their cache misses overlap).
    pending: Vec<Pending>,
    pub(super) vox: Vec<u32>,
    pub(super) rep_key: Vec<u64>,
    pub(super) rep_q: Vec<u16>,
    pub(super) samples: u64,
    pub(super) free: u64,
    pub(super) outside: u64,
    pub(super) fk: ArmScratch,
    pub(super) cs: CollisionScratch,
    pub(super) q: Vec<f64>,
    /// Stratified: the pass's (value, sine, cosine) per grid point of each joint.
    pub(super) sc: Vec<Vec<(f64, f64, f64)>>,
    /// Collect samples in bins not in `Ctx::reached` (frontier seeds) during this round.
    pub(super) collect: bool,
    /// Whether samples are uniform (they add to the counts) or targeted (they only mark a bin
    /// and its voxel reached: count at least 1).
    pub(super) uniform: bool,
    pub(super) new_bins: HashMap<u64, NewBin, BuildHasherDefault<BinHasher>>,
    pub(super) jac: nalgebra::Matrix6xX<f64>,
    pub(super) jac0: nalgebra::Matrix6xX<f64>,
    pub(super) normal0: Normal,
    /// Scratch of the later steps (each at its own configuration).
    pub(super) normal1: Normal,
    pub(super) fk0: ArmScratch,
    /// Bins this thread tried to reach in the current round.
    pub(super) attempted: Vec<u64>,
    /// Bins reached by the current work unit of the completion phase (later seeds of the unit
    /// skip them; per unit, so which thread runs which unit does not matter).
    pub(super) unit_hits: HashSet<u64, BuildHasherDefault<BinHasher>>,
    /// Bins and voxels reached by targeted (completion) samples: bitsets, merged by OR, so a
    /// bin's count stays its uniform count (at least 1 when marked) whatever the threads.
    pub(super) marks: HugeArray<u64>,
    pub(super) vox_marks: Vec<u64>,
}

impl Acc {
    pub(super) fn new(ctx: &Ctx) -> Acc {
        let v = ctx.grid.voxel_count();
        let dof = ctx.arm.dof();
        Acc {
            counts: HugeArray::zeroed(v * ctx.o),
            pending: Vec::with_capacity(BATCH),
            vox: vec![0; v],
            rep_key: vec![u64::MAX; v * REP_FACES],
            rep_q: vec![0; v * REP_FACES * dof],
            samples: 0,
            free: 0,
            outside: 0,
            fk: ArmScratch::new(ctx.arm),
            cs: CollisionScratch::default(),
            q: vec![0.0; dof],
            sc: ctx.n.iter().map(|&n| Vec::with_capacity(n)).collect(),
            collect: false,
            uniform: true,
            new_bins: HashMap::default(),
            jac: nalgebra::Matrix6xX::zeros(dof),
            jac0: nalgebra::Matrix6xX::zeros(dof),
            normal0: Normal::default(),
            normal1: Normal::default(),
            fk0: ArmScratch::new(ctx.arm),
            attempted: Vec::new(),
            unit_hits: HashSet::default(),
            marks: HugeArray::zeroed(if ctx.reached.is_empty() {
                0
            } else {
                (v * ctx.o).div_ceil(64)
            }),
            vox_marks: vec![0; v.div_ceil(64)],
        }
    }

    /// Record a collision-free configuration `q` (in `self.q`) with pose `f`.
    #[inline(always)]
    pub(super) fn record(&mut self, ctx: &Ctx, f: &Frame, id: u64) {
        let Some(v) = ctx.grid.voxel_of(&f.p) else {
            self.free += 1;
            self.outside += 1;
            return;
        };
        let o = ctx.grid.orientation_of(&f.r);
        self.record_in(
            ctx,
            f,
            id,
            Bin {
                voxel: v,
                orientation: o,
            },
        );
    }

    /// [`Self::record`] when the bin `b` of `f` is known.
    #[inline(always)]
    pub(super) fn record_in(&mut self, ctx: &Ctx, f: &Frame, id: u64, b: Bin) {
        self.free += 1;
        let (v, o) = (b.voxel, b.orientation);
        let bin = v as usize * ctx.o + o as usize;
        // Representative: nearest the voxel centre (tie: a hash of the sample).
        let h = ctx.grid.params.voxel;
        let mut d2 = 0.0;
        for a in 0..3 {
            let centre = (fast_floor(f.p[a] / h) + 0.5) * h;
            d2 += (f.p[a] - centre) * (f.p[a] - centre);
        }
        let key = ((d2 as f32).to_bits() as u64) << 32 | (splitmix(id ^ ctx.seed) & 0xffff_ffff);
        let slot = v as usize * REP_FACES + approach_face(&f.r.column(0).into());
        #[cfg(target_arch = "x86_64")]
        // SAFETY: prefetch is a hint; the addresses are in bounds.
        unsafe {
            use std::arch::x86_64::{_mm_prefetch, _MM_HINT_T0};
            _mm_prefetch::<_MM_HINT_T0>(self.counts.as_ptr().add(bin) as *const i8);
            _mm_prefetch::<_MM_HINT_T0>(self.rep_key.as_ptr().add(slot) as *const i8);
            if self.collect {
                _mm_prefetch::<_MM_HINT_T0>(ctx.reached.as_ptr().add(bin / 64) as *const i8);
            }
        }
        let mut q = [0.0; MAX_DOF];
        q[..self.q.len()].copy_from_slice(&self.q);
        self.pending.push(Pending {
            bin,
            voxel: v,
            slot: slot as u32,
            key,
            q,
        });
        if self.pending.len() == BATCH {
            self.flush(ctx);
        }
    }

    /// Count the pending samples.
    pub(super) fn flush(&mut self, ctx: &Ctx) {
        for p in &self.pending {
            if self.uniform {
                let c = &mut self.counts[p.bin];
                *c = c.saturating_add(1);
            } else {
                self.marks[p.bin / 64] |= 1 << (p.bin % 64);
            }
            if self.collect && !ctx.was_reached(p.bin) {
                let e = self.new_bins.entry(p.bin as u64).or_insert(NewBin {
                    key: u64::MAX,
                    q: [f64::INFINITY; MAX_DOF],
                });
                if precedes(p.key, &p.q, e.key, &e.q) {
                    e.key = p.key;
                    e.q = p.q;
                }
            }
        }
        let dof = self.q.len();
        for p in &self.pending {
            let v = p.voxel as usize;
            if self.uniform {
                self.vox[v] = self.vox[v].saturating_add(1);
            } else {
                self.vox_marks[v / 64] |= 1 << (v % 64);
            }
            let slot = p.slot as usize;
            if p.key < self.rep_key[slot] {
                self.rep_key[slot] = p.key;
                for j in 0..dof {
                    self.rep_q[slot * dof + j] =
                        quantize(p.q[j], ctx.arm.lower[j], ctx.arm.upper[j]);
                }
            }
        }
        self.pending.clear();
    }

    /// Add `o` into `self` (saturating counts, OR of marks, representative of least key).
    pub(super) fn merge(&mut self, o: &Acc) {
        for (a, b) in self.counts.iter_mut().zip(o.counts.iter()) {
            *a = a.saturating_add(*b);
        }
        for (a, b) in self.vox.iter_mut().zip(&o.vox) {
            *a = a.saturating_add(*b);
        }
        for (a, b) in self.marks.iter_mut().zip(o.marks.iter()) {
            *a |= *b;
        }
        for (a, b) in self.vox_marks.iter_mut().zip(&o.vox_marks) {
            *a |= *b;
        }
        let dof = self.q.len();
        for s in 0..self.rep_key.len() {
            let (ka, kb) = (self.rep_key[s], o.rep_key[s]);
            let qa = &self.rep_q[s * dof..(s + 1) * dof];
            let qb = &o.rep_q[s * dof..(s + 1) * dof];
            if kb < ka || (kb == ka && kb != u64::MAX && qb < qa) {
                self.rep_key[s] = kb;
                self.rep_q[s * dof..(s + 1) * dof]
                    .copy_from_slice(&o.rep_q[s * dof..(s + 1) * dof]);
            }
        }
        self.samples += o.samples;
        self.free += o.free;
        self.outside += o.outside;
    }
}

/// Reachable bins and voxels of the union of the accumulators.
pub(super) fn union_counts(accs: &[Acc]) -> (u64, u64) {
    let words = accs[0].counts.len().div_ceil(64);
    let bins = (0..words)
        .map(|w| reached_word(accs, w).count_ones() as u64)
        .sum();
    let voxels = (0..accs[0].vox.len())
        .filter(|&v| accs.iter().any(|a| voxel_reached(a, v)))
        .count() as u64;
    (bins, voxels)
}

/// Whether voxel `v` is reached in `a` (counted or marked).
pub(super) fn voxel_reached(a: &Acc, v: usize) -> bool {
    a.vox[v] != 0 || a.vox_marks[v / 64] >> (v % 64) & 1 == 1
}

/// Reached bins `64 w .. 64 w + 64` of the union of the accumulators (counts or marks).
pub(super) fn reached_word(accs: &[Acc], w: usize) -> u64 {
    let n = accs[0].counts.len();
    let lo = w * 64;
    let hi = (lo + 64).min(n);
    let mut bits = 0u64;
    let mut i = lo;
    while i + 8 <= hi {
        let mut x = 0u64;
        for a in accs {
            x |= u64::from_le_bytes(a.counts[i..i + 8].try_into().expect("8 bytes"));
        }
        // High bit of every non-zero byte, gathered into 8 bits (byte k -> bit k).
        const L: u64 = 0x7f7f_7f7f_7f7f_7f7f;
        let h = (((x & L) + L) | x) & !L;
        bits |= ((h >> 7).wrapping_mul(0x0102_0408_1020_4080) >> 56) << (i - lo);
        i += 8;
    }
    for j in i..hi {
        if accs.iter().any(|a| a.counts[j] != 0) {
            bits |= 1 << (j - lo);
        }
    }
    for a in accs {
        bits |= a.marks.get(w).copied().unwrap_or(0);
    }
    bits
}
