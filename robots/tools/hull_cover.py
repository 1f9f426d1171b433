"""Cover a link mesh with a few convex hulls whose surface stays near the mesh surface.

A hierarchical convex decomposition of the link's point set (mesh vertices and area-uniform surface samples, so
it works on open shells as well as closed meshes): a part is split in two by a plane while its hull's surface
overshoots the mesh surface by more than the targets (95th percentile and maximum), choosing among cuts across
its principal axes the one of least total hull volume. Each hull is then reduced to at most `max_vertices`
vertices (greedy farthest-point choice of its own vertices) and pushed out along its vertex normals until it
covers its points again, so the reduction never uncovers the part.

Used by fit_primitives.py (kind "hulls"); deterministic for a fixed numpy/scipy.
"""
from __future__ import annotations

import numpy as np
from scipy.spatial import ConvexHull, cKDTree

OVERLAP = 0.001      # points this near a cut plane go to both sides (no gap between the two hulls)
MIN_POINTS = 40      # a part with fewer points is not split again
SPACING = 0.002      # hull surface sample spacing for the overshoot estimate (m)
SPLIT_POINTS = 4000  # points on which candidate cuts are compared


def hull_planes(V):
    """Outward unit normals and offsets (n . x <= d inside) of the convex hull of V."""
    h = ConvexHull(V)
    n = h.equations[:, :3]
    d = -h.equations[:, 3]
    return n, d, h


def inside_hull(V, P, tol=1e-9):
    n, d, _ = hull_planes(V)
    return (P @ n.T - d).max(axis=1) <= tol


def hull_surface(V, spacing=SPACING, seed=0):
    """Area-uniform samples on the hull of V (about one per spacing^2), plus its vertices."""
    h = ConvexHull(V)
    tri = V[h.simplices]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    n = max(64, int(area.sum() / spacing ** 2))
    rng = np.random.default_rng(seed)
    f = rng.choice(len(tri), n, p=area / area.sum())
    u, v = rng.random(n), rng.random(n)
    flip = u + v > 1
    u[flip], v[flip] = 1 - u[flip], 1 - v[flip]
    t = tri[f]
    S = t[:, 0] + u[:, None] * (t[:, 1] - t[:, 0]) + v[:, None] * (t[:, 2] - t[:, 0])
    return np.vstack([S, V[h.vertices]])


def overshoot(V, surface_tree, seed=0):
    """Distances (m) of the hull of V's surface samples to the mesh surface (nearest dense sample)."""
    d, _ = surface_tree.query(hull_surface(V, seed=seed))
    return d


def _candidate_cuts(P):
    c = P.mean(axis=0)
    _, _, vt = np.linalg.svd(P - c, full_matrices=False)
    axes = list(vt) + [np.eye(3)[k] for k in range(3)]
    for a in axes:
        t = (P - c) @ a
        for q in (0.3, 0.5, 0.7):
            yield a, np.quantile(t, q) + c @ a


def _bad_area(Q, surface_tree, p95_mm):
    """The share of the hull of Q's surface farther than p95_mm from the mesh, times its area (m^2)."""
    S = hull_surface(Q, spacing=2 * SPACING)
    d, _ = surface_tree.query(S)
    return float(np.mean(d * 1e3 > p95_mm)) * ConvexHull(Q).area


def _split(P, surface_tree, p95_mm):
    """The plane cut of P (with OVERLAP) that leaves the least hull surface beyond p95_mm from the mesh
    (ties: least total hull volume), or None. Cuts are compared on a subsample of SPLIT_POINTS points."""
    best = None
    sub = P[np.random.default_rng(0).choice(len(P), SPLIT_POINTS, replace=False)] if len(P) > SPLIT_POINTS else P
    for a, off in _candidate_cuts(sub):
        t = sub @ a - off
        lo, hi = sub[t <= OVERLAP], sub[t >= -OVERLAP]
        if len(lo) < 4 or len(hi) < 4 or len(lo) == len(P) or len(hi) == len(P):
            continue
        try:
            key = (_bad_area(lo, surface_tree, p95_mm) + _bad_area(hi, surface_tree, p95_mm),
                   ConvexHull(lo).volume + ConvexHull(hi).volume)
        except Exception:  # degenerate (flat) side
            continue
        if best is None or key < best[0]:
            best = (key, a, off)
    if best is None:
        return None
    t = P @ best[1] - best[2]
    return P[t <= OVERLAP], P[t >= -OVERLAP]


def decompose(P, surface_tree, p95_mm, max_mm, max_parts, max_vertices):
    """Hulls (vertex arrays, reduced by reduce_hull) of parts of P that meet the overshoot targets, at most
    max_parts of them: the worst part (by overshoot beyond the targets) is split first."""
    def score(Q):
        W = reduce_hull(Q, max_vertices)
        d = overshoot(W, surface_tree) * 1e3
        return max(np.quantile(d, 0.95) - p95_mm, d.max() - max_mm), W

    def part(Q):
        s, W = score(Q)
        return s, Q, W

    parts = [part(P)]
    while len(parts) < max_parts:
        parts.sort(key=lambda s: -s[0])
        worst, Q, _ = parts[0]
        if worst <= 0 or len(Q) < MIN_POINTS:
            break
        cut = _split(Q, surface_tree, p95_mm)
        if cut is None:
            break
        parts = parts[1:] + [part(c) for c in cut]
    return [W for _, _, W in parts]


def reduce_hull(P, max_vertices, tol=0.0005):
    """At most max_vertices points whose hull, pushed out along its vertex normals, covers P: hull vertices are
    added farthest-first until every point is within tol of their hull (or the bound is reached)."""
    V = P[ConvexHull(P).vertices]
    if len(V) > max_vertices:
        c = V.mean(axis=0)
        chosen = []
        for k in range(3):  # the extremes along each axis
            chosen += [int(np.argmin(V[:, k])), int(np.argmax(V[:, k]))]
        chosen = list(dict.fromkeys(chosen))
        while len(chosen) < max_vertices:
            try:
                n, d, _ = hull_planes(V[chosen])
            except Exception:  # still flat: add the point farthest from the centroid
                rest = np.linalg.norm(V - c, axis=1)
                rest[chosen] = -1
                chosen.append(int(np.argmax(rest)))
                continue
            out = (V @ n.T - d).max(axis=1)
            out[chosen] = -np.inf
            k = int(np.argmax(out))
            if out[k] <= tol:
                break
            chosen.append(k)
        V = V[chosen]
    return push_out(V, P)


def push_out(V, P):
    """V's vertices moved out along their vertex normals until the hull covers every point of P."""
    n, d, h = hull_planes(V)
    V = V[h.vertices]
    n, d, h = hull_planes(V)
    normals = np.zeros_like(V)
    cos = np.ones(len(V))
    index = {int(v): i for i, v in enumerate(h.vertices)}
    incident = [[] for _ in V]
    for f, simplex in enumerate(h.simplices):
        for v in simplex:
            incident[index[int(v)]].append(f)
    for i, faces in enumerate(incident):
        m = n[faces].sum(axis=0)
        m /= np.linalg.norm(m)
        normals[i] = m
        cos[i] = max(0.2, float((n[faces] @ m).min()))
    gap = max(0.0, float((P @ n.T - d).max()))
    for _ in range(50):
        W = V + normals * (gap / cos)[:, None]
        if inside_hull(W, P, tol=1e-7).all():
            return W
        gap = gap * 1.2 + 1e-5
    raise RuntimeError("push_out did not cover the points")


def offset(V, d):
    """V's hull with every vertex moved d (m) out along its vertex normal (every face moves out by >= d)."""
    n, _, h = hull_planes(V)
    V = V[h.vertices]
    n, _, h = hull_planes(V)
    index = {int(v): i for i, v in enumerate(h.vertices)}
    moved = np.array(V, float)
    for i in range(len(V)):
        faces = [f for f, simplex in enumerate(h.simplices) if any(index[int(v)] == i for v in simplex)]
        m = n[faces].sum(axis=0)
        m /= np.linalg.norm(m)
        moved[i] = V[i] + m * d / max(0.2, float((n[faces] @ m).min()))
    return moved
