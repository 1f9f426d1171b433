"""Tight box covers of link meshes (used by fit_primitives.py).

The points to cover are a link's mesh vertices, its surface samples and the centres of its enclosed interior
voxels. For each of a few fit frames (rotations of the link frame) the solid is voxelised: the allowed voxels are
those holding a point to cover, the enclosed interior, and every voxel whose centre lies within `reach` of the
mesh surface. Boxes made of whole allowed voxels of one frame are chosen greedily (the one covering most
uncovered points, over all frames and a spread of seed voxels) until the points are covered, so no box surface
lies farther than `reach` plus half a voxel diagonal from the mesh surface. Each box is then shrunk to the extent
of the points only it covers (in order, so the union still covers every point). Deterministic: no random numbers,
ties broken by order.
"""

import math

import numpy as np
from scipy import ndimage
from scipy.spatial import cKDTree

N_SEEDS = 16          # seed voxels tried per frame for each box
SHRINK_MARGIN = 2e-4  # m added around the points a box must cover when it is shrunk
MIRROR = np.array([1.0, -1.0, 1.0])
CLOSE_VOXELS = 2      # gaps in a shell up to about twice this many voxels are bridged before its inside is filled


def _rot(axis, a):
    c, s = math.cos(a), math.sin(a)
    i, j = [k for k in range(3) if k != axis]
    R = np.eye(3)
    R[i, i], R[i, j], R[j, i], R[j, j] = c, -s, s, c
    return R


def frames(sym):
    """Fit frames (columns: the frame's axes in the link frame). Central links: only rotations about y, whose
    boxes stay axis-aligned under the y-mirror."""
    if sym:
        return [np.eye(3), _rot(1, math.pi / 4)]
    return [np.eye(3), _rot(0, math.pi / 4), _rot(1, math.pi / 4), _rot(2, math.pi / 4)]


def _sat(M):
    """Summed-volume table with a zero border: S[i, j, k] = sum of M[:i, :j, :k]."""
    S = np.zeros(tuple(n + 1 for n in M.shape), dtype=np.int64)
    S[1:, 1:, 1:] = M.astype(np.int64).cumsum(0).cumsum(1).cumsum(2)
    return S


def _box_sum(S, lo, hi):
    a0, a1, a2 = lo
    b0, b1, b2 = hi
    return int(S[b0, b1, b2] - S[a0, b1, b2] - S[b0, a1, b2] - S[b0, b1, a2]
               + S[a0, a1, b2] + S[a0, b1, a2] + S[b0, a1, a2] - S[a0, a1, a2])


def _grow(SA, SU, seed, shape):
    """Grow a box of allowed voxels from `seed`, always by the face slab that adds most uncovered points; a
    slab adding none is taken (up to a few in a row) when no slab adds any, so a box can cross covered voxels."""
    lo = list(seed)
    hi = [s + 1 for s in seed]
    idle = 0
    while True:
        best, best_g = None, -1
        for ax in range(3):
            for side in (0, 1):
                slo, shi = list(lo), list(hi)
                if side == 0:
                    if lo[ax] == 0:
                        continue
                    slo[ax] = lo[ax] - 1
                    shi[ax] = lo[ax]
                else:
                    if hi[ax] == shape[ax]:
                        continue
                    slo[ax] = hi[ax]
                    shi[ax] = hi[ax] + 1
                vol = (shi[0] - slo[0]) * (shi[1] - slo[1]) * (shi[2] - slo[2])
                if _box_sum(SA, slo, shi) != vol:
                    continue
                g = _box_sum(SU, slo, shi)
                if g > best_g:
                    best, best_g = (ax, side), g
        if best is None:
            break
        idle = idle + 1 if best_g == 0 else 0
        if idle > 3:
            break
        ax, side = best
        if side == 0:
            lo[ax] -= 1
        else:
            hi[ax] += 1
    return lo, hi, _box_sum(SU, lo, hi)


class _Frame:
    """Voxel grid of pitch p in one fit frame (symmetric about y = 0 when sym)."""

    def __init__(self, Rf, Q, surfaces, interior_mask_pts, reach, p, sym):
        self.R = Rf
        X = Q @ Rf
        lo = X.min(axis=0) - reach - 2 * p
        hi = X.max(axis=0) + reach + 2 * p
        if sym:
            m = max(-lo[1], hi[1])
            lo[1], hi[1] = -m, m
        n = np.ceil((hi - lo) / p).astype(int)
        if sym:
            lo[1] = -n[1] * p / 2
        self.lo, self.p, self.n = lo, p, tuple(int(k) for k in n)
        self.idx = self.index(X)
        req = np.zeros(self.n, bool)
        req[self.idx[:, 0], self.idx[:, 1], self.idx[:, 2]] = True
        req = solid(req)
        ii = np.stack(np.meshgrid(*[np.arange(k) for k in self.n], indexing="ij"), -1).reshape(-1, 3)
        C = (lo + (ii + 0.5) * p) @ Rf.T  # voxel centres in the link frame
        A = np.ones(len(C), bool)
        for surf in surfaces:
            d, _ = cKDTree(surf).query(C, distance_upper_bound=reach + 1e-9)
            A &= d <= reach
        A = A.reshape(self.n) | req
        if sym:
            A &= A[:, ::-1, :]
            A |= req | req[:, ::-1, :]
        self.A = A
        self.SA = _sat(A)
        self.req = req

    def index(self, X):
        return np.clip(np.floor((X - self.lo) / self.p).astype(int), 0, np.array(self.n) - 1)

    def corners(self, lo, hi):
        return self.lo + np.asarray(lo) * self.p, self.lo + np.asarray(hi) * self.p


def _inside(Rf, lo, hi, Q, tol=1e-12):
    X = Q @ Rf
    return np.all((X >= lo - tol) & (X <= hi + tol), axis=1)


def cover(Q, surfaces, reach, pitch, sym=False, max_boxes=400, leave=None):
    """Boxes covering the points Q (link frame; for central links Q should be y-symmetric), each within
    `reach` of every surface in `surfaces` (dense surface samples, link frame). `leave(covered)` may say the
    remaining points can stay uncovered. Returns groups [(Rf, lo, hi), ...] (a box, or a box and its mirror)."""
    fr = [_Frame(Rf, Q, surfaces, None, reach, pitch, sym) for Rf in frames(sym)]
    covered = np.zeros(len(Q), bool)
    groups = []
    while not covered.all() and len(groups) < max_boxes:
        if leave is not None and leave(covered):
            break
        best = None
        unc = ~covered
        for fi, f in enumerate(fr):
            flat = np.ravel_multi_index(tuple(f.idx[unc].T), f.n)
            cnt = np.bincount(flat, minlength=int(np.prod(f.n))).reshape(f.n)
            SU = _sat(cnt)
            cand = np.argwhere(cnt > 0)
            step = max(1, len(cand) // N_SEEDS)
            for s in cand[::step][:N_SEEDS]:
                s = tuple(int(x) for x in s)
                if not f.A[s]:
                    continue
                lo, hi, gsum = _grow(f.SA, SU, s, f.n)
                if best is None or gsum > best[0]:
                    best = (gsum, fi, lo, hi)
        if best is None or best[0] == 0:
            break
        _, fi, lo, hi = best
        f = fr[fi]
        group = [(lo, hi)]
        if sym:
            ny = f.n[1]
            mlo, mhi = list(lo), list(hi)
            mlo[1], mhi[1] = ny - hi[1], ny - lo[1]
            if (mlo, mhi) != (list(lo), list(hi)):
                group.append((mlo, mhi))
        g = []
        for blo, bhi in group:
            clo, chi = f.corners(blo, bhi)
            covered |= _inside(f.R, clo, chi, Q)
            g.append((f.R, clo, chi))
        groups.append(g)
    return groups, covered


def shrink(groups, Q, half, sym, margin=SHRINK_MARGIN, rounds=2):
    """Shrink each box (group: a box, or a box and its y-mirror) to the points of Q only it covers, each
    point with the half extent `half` (interior points stand for their voxel: no slit may open between
    two boxes inside the part)."""
    groups = [list(gr) for gr in groups]

    def mask(gr):
        m = np.zeros(len(Q), bool)
        for Rf, lo, hi in gr:
            m |= _inside(Rf, lo, hi, Q)
        return m

    masks = [mask(gr) for gr in groups]
    count = np.sum(masks, axis=0)
    for _ in range(rounds):
        k = 0
        while k < len(groups):
            only = masks[k] & (count == 1)
            gr = groups[k]
            Rf, lo, hi = gr[0]
            sel = only & _inside(Rf, lo, hi, Q)
            must, h = Q[sel] @ Rf, half[sel]
            if len(gr) == 2:
                _, mlo, mhi = gr[1]
                sel = only & _inside(Rf, mlo, mhi, Q)
                must, h = np.vstack([must, Q[sel] @ Rf * MIRROR]), np.concatenate([h, half[sel]])
            elif sym:
                must, h = np.vstack([must, must * MIRROR]), np.concatenate([h, h])
            count -= masks[k]
            if len(must) == 0:
                groups.pop(k)
                masks.pop(k)
                continue
            nlo = np.maximum(lo, (must - h[:, None]).min(axis=0) - margin)
            nhi = np.minimum(hi, (must + h[:, None]).max(axis=0) + margin)
            groups[k] = [(Rf, nlo, nhi)]
            if len(gr) == 2:
                groups[k].append((Rf, np.array([nlo[0], -nhi[1], nlo[2]]), np.array([nhi[0], -nlo[1], nhi[2]])))
            masks[k] = mask(groups[k])
            count += masks[k]
            k += 1
    return groups


def solid(M, close=CLOSE_VOXELS):
    """The voxels of M and those they enclose, after bridging gaps of up to about 2 `close` voxels in the
    shell (the meshes are not all closed: parts meet with slits, or are separate shells)."""
    pad = close + 1
    P = np.pad(M, pad)
    C = ndimage.binary_closing(P, iterations=close) if close else P
    return (ndimage.binary_fill_holes(C)[pad:-pad, pad:-pad, pad:-pad]) | M


def interior_points(Q, pitch):
    """Centres of the voxels (link-frame grid) enclosed by the voxels holding points of Q, not touching them."""
    lo = Q.min(axis=0) - 2 * pitch
    n = np.ceil((Q.max(axis=0) + 2 * pitch - lo) / pitch).astype(int)
    idx = np.floor((Q - lo) / pitch).astype(int)
    M = np.zeros(tuple(n), bool)
    M[idx[:, 0], idx[:, 1], idx[:, 2]] = True
    inner = solid(M) & ~ndimage.binary_dilation(M)
    return lo + (np.argwhere(inner) + 0.5) * pitch
