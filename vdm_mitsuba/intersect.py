"""Self-intersecting faces as PyMeshLab finds them, vectorised over pairs of faces.

The paper's figure is PyMeshLab's ``compute_selection_by_self_intersections_per_face``: VCG's
``Clean::SelfIntersections`` (vcglib, vcg/complex/algorithms/clean.h), in double precision.
It tests the pairs of faces whose bounding boxes overlap strictly on all three axes
(``Box3::Collide``: faces lying in one axis plane, as a brush's rest region does, are never
tested against each other), the lower index first (``TestFaceFaceIntersection``):

- three shared vertices (the same face twice): crossing; two (a shared edge): not crossing;
- one: the segment joining the midpoints of the first face's two edges at the shared vertex
  against the other triangle (Moller-Trumbore, |det| > 1e-6, within the segment), then the
  second face's segment against the first; the first hit decides: crossing when strictly
  inside (barycentrics above 1e-6, their sum below 1);
- none: Moller's interval test ("A fast triangle-triangle intersection test", JGT 2(2), 1997),
  without its epsilon, and its coplanar branch.

Which faces can cross at all is narrowed first (``crossing_candidates``): on a brush's grid most
of the surface is a height field over the brush plane, where no two faces can cross.
"""
import numpy as np

EPSIL = 1e-6  # VCG's EPSIL: the line-triangle determinant, and the strict-inside margin
CHUNK = 1 << 22  # pairs of boxes sharing a cell per batch: bounds memory whatever the mesh
ENTRIES = 32  # the broad phase's (box, cell) entries per box at most, on average


def self_intersecting_faces(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(F,) bool: which of the triangles ``faces`` (F, 3) of ``vertices`` (V, 3) cross another one,
    as PyMeshLab (VCG) selects them."""
    v = np.asarray(vertices, np.float64)
    f = np.asarray(faces, np.int64)
    crossing = np.zeros(len(f), bool)
    candidates = np.flatnonzero(crossing_candidates(v, f))
    corners = v[f[candidates]]
    for pairs in overlapping_pairs(corners.min(axis=1), corners.max(axis=1)):
        pairs = candidates[pairs]
        pairs = pairs[~(crossing[pairs[:, 0]] & crossing[pairs[:, 1]])]  # a face is counted once
        with np.errstate(invalid="ignore", divide="ignore"):  # degenerate faces: NaN fails every test, as in VCG
            hit = pairs_cross(v, f[pairs[:, 0]], f[pairs[:, 1]])
        crossing[pairs[hit].ravel()] = True
    return crossing


def crossing_candidates(v: np.ndarray, f: np.ndarray) -> np.ndarray:
    """(F,) bool: faces that may cross another one; all of them unless the mesh is a consistently
    oriented surface whose boundary is one convex loop, counter-clockwise seen from +Z (a brush's
    grid, its border at rest).

    Then at any point of the brush plane off the faces' edges, the faces over it facing +Z
    outnumber those facing away by the loop's winding number, 1 or 0 (the degree of the map to
    the plane). Two faces that cross overlap over the plane (their interiors, or at a touching
    point), and so does any face over a point two +Z faces cover: so each face of a crossing pair
    either does not face +Z or overlaps, in closed xy bounding boxes, a face that does not.
    """
    xy = v[:, :2]
    a, b, c = (xy[f[:, k]] for k in range(3))
    twice_area = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
    # a face nearly edge-on counts as not facing +Z, whatever the rounding of its area (safe: more candidates)
    facing_up = twice_area > 1e-9 * (((b - a) ** 2).sum(axis=1) + ((c - a) ** 2).sum(axis=1))
    if not _boundary_is_one_convex_loop(xy, f):
        return np.ones(len(f), bool)
    if facing_up.all():
        return ~facing_up
    lo, hi = np.minimum(np.minimum(a, b), c), np.maximum(np.maximum(a, b), c)
    origin = lo.min(axis=0)
    size = max(float(np.median((hi - lo).max(axis=1))), float((hi.max(axis=0) - origin).max()) / 4096, 1e-12)
    first, last = ((np.floor((corner - origin) / size)).astype(np.int64) for corner in (lo, hi))
    shape = tuple(last.max(axis=0) + 2)
    down = np.zeros(shape, np.int64)  # the cells the boxes of faces not facing +Z touch
    down[_cells(first[~facing_up], last[~facing_up])] = 1
    total = np.zeros((shape[0] + 1, shape[1] + 1), np.int64)  # summed-area table of ``down``
    total[1:, 1:] = down.cumsum(0).cumsum(1)
    touched = (total[last[:, 0] + 1, last[:, 1] + 1] - total[first[:, 0], last[:, 1] + 1]
               - total[last[:, 0] + 1, first[:, 1]] + total[first[:, 0], first[:, 1]]) > 0
    return ~facing_up | touched


def _cells(first: np.ndarray, last: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(rows, columns) of every cell of the 2D boxes from cells ``first`` to ``last`` (N, 2)."""
    span = last - first + 1
    count = span.prod(axis=1)
    box = np.repeat(np.arange(len(first)), count)
    local = np.arange(count.sum()) - np.repeat(np.cumsum(count) - count, count)
    return first[box, 0] + local % span[box, 0], first[box, 1] + local // span[box, 0]


def _boundary_is_one_convex_loop(xy: np.ndarray, f: np.ndarray) -> bool:
    """Whether every edge is used once each way by two faces or once by one (a consistently
    oriented surface), and those used once form one loop, convex and counter-clockwise in xy."""
    edges = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    n = len(xy)
    key = np.sort(edges[:, 0] * n + edges[:, 1])  # sorted, not np.unique: numpy 2's hashing is slow here
    if (key[1:] == key[:-1]).any():
        return False
    reverse = edges[:, 1] * n + edges[:, 0]
    found = np.minimum(np.searchsorted(key, reverse), len(key) - 1)
    border = edges[key[found] != reverse]
    starts = np.sort(border[:, 0])
    if len(border) < 3 or (starts[1:] == starts[:-1]).any():
        return False
    following = np.full(n, -1)
    following[border[:, 0]] = border[:, 1]
    loop = [int(border[0, 0])]
    for _ in range(len(border) - 1):
        loop.append(int(following[loop[-1]]))
        if loop[-1] in (-1, loop[0]):
            return False
    if following[loop[-1]] != loop[0]:
        return False
    step = np.roll(xy[loop], -1, axis=0) - xy[loop]
    after = np.roll(step, -1, axis=0)
    turn, along = step[:, 0] * after[:, 1] - step[:, 1] * after[:, 0], (step * after).sum(axis=1)
    if (np.abs(step).sum(axis=1) == 0).any() or (turn < 0).any():
        return False
    return abs(float(np.arctan2(turn, along).sum()) - 2 * np.pi) < 1e-6


def overlapping_pairs(lo: np.ndarray, hi: np.ndarray):
    """Batches of (P, 2) int64 pairs i < j of boxes ``lo``/``hi`` (N, 3) that overlap strictly on
    every axis, found through a uniform grid of cells, each batch from at most about CHUNK
    pairs of boxes sharing a cell.

    A pair is made only in the first cell both boxes touch: there, on every axis, the cell is
    the first of one box or the other (the masks of axes where it is a box's first cell, OR-ed,
    are 0b111), and in no other cell both touch is that so; so no pair is made twice.
    """
    if len(lo) < 2:
        return
    extent = (hi - lo).max(axis=1)
    size = max(2 * float(np.median(extent)), float(extent.max()) * 1e-6, 1e-12)  # 2: measured quickest
    origin = lo.min(axis=0)
    while True:  # coarser cells while a few long faces would fill too many
        first, last = ((np.floor((corner - origin) / size)).astype(np.int64) for corner in (lo, hi))
        span = last - first + 1
        if span.prod(axis=1).sum() <= ENTRIES * len(lo):
            break
        size *= 2
    dims = last.max(axis=0) + 1
    count = span.prod(axis=1)
    box = np.repeat(np.arange(len(lo)), count)
    local = np.arange(count.sum()) - np.repeat(np.cumsum(count) - count, count)
    offset = np.stack([local % span[box, 0], (local // span[box, 0]) % span[box, 1],
                       local // (span[box, 0] * span[box, 1])], axis=1)
    cell = first[box] + offset
    key = (cell[:, 0] * dims[1] + cell[:, 1]) * dims[2] + cell[:, 2]
    mask = (offset == 0) @ np.array([1, 2, 4])  # the axes on which this is the box's first cell
    order = np.lexsort((mask, key))
    key, mask, box = key[order], mask[order], box[order]
    # runs: the entries of one cell with one mask, in turn
    runs = np.flatnonzero(np.r_[True, (key[1:] != key[:-1]) | (mask[1:] != mask[:-1])])
    length = np.diff(np.r_[runs, len(key)])
    cell_of = np.cumsum(np.r_[True, key[runs][1:] != key[runs][:-1]]) - 1
    table = np.full((cell_of[-1] + 1, 8), -1)
    table[cell_of, mask[runs]] = np.arange(len(runs))
    ones, others = [], []  # pairs of runs of one cell whose masks OR to 0b111
    for m1 in range(7):
        for m2 in range(m1 + 1, 8):
            both = (table[:, m1] >= 0) & (table[:, m2] >= 0) if m1 | m2 == 7 else np.zeros(len(table), bool)
            ones.append(table[both, m1])
            others.append(table[both, m2])
    ones, others = np.concatenate(ones), np.concatenate(others)
    lo, hi = np.asfortranarray(lo), np.asfortranarray(hi)  # columns contiguous for _strict
    for i, j in _run_products(runs, length, ones, others):
        yield _strict(box[i], box[j], lo, hi)
    whole = mask == 7  # within a run whose cell is its boxes' first: every pair
    partners = np.where(whole, np.repeat(runs + length, length) - np.arange(len(key)) - 1, 0)
    for i, j in _batches(np.arange(len(key)), partners, lambda e, k: e + 1 + k):
        yield _strict(box[i], box[j], lo, hi)


def _run_products(runs, length, ones, others):
    """(i, j) entries of every pair of runs ``ones`` x ``others``, in batches."""
    sizes = length[others]
    for item, k in _batches(np.arange(len(ones)), length[ones] * sizes, lambda p, k: k, pairs=True):
        yield runs[ones[item]] + k // sizes[item], runs[others[item]] + k % sizes[item]


def _batches(items, counts, second, pairs=False):
    """For each batch of ``items`` with about CHUNK ``counts`` in all: (item per pair, its
    partner ``second(item, k)`` for k < its count) (or (item, k) with ``pairs``)."""
    total = np.cumsum(counts)
    begin = 0
    while begin < len(items):
        end = max(int(np.searchsorted(total, total[begin] - counts[begin] + CHUNK, "right")), begin + 1)
        n = counts[begin:end]
        item = np.repeat(items[begin:end], n)
        k = np.arange(n.sum()) - np.repeat(np.cumsum(n) - n, n)
        yield (np.repeat(np.arange(begin, end), n), k) if pairs else (item, second(item, k))
        begin = end


def _strict(i, j, lo, hi) -> np.ndarray:
    """(P, 2) the pairs (lower index first) of boxes i, j that overlap strictly on every axis."""
    for axis in range(3):  # one axis at a time, each on the pairs the last kept
        low, high = lo[:, axis], hi[:, axis]
        keep = (low[i] < high[j]) & (low[j] < high[i])
        i, j = i[keep], j[keep]
    return np.stack([np.minimum(i, j), np.maximum(i, j)], axis=1)


def pairs_cross(v: np.ndarray, first: np.ndarray, second: np.ndarray) -> np.ndarray:
    """(P,) bool: VCG's TestFaceFaceIntersection of faces ``first`` (P, 3), the lower index, and
    ``second`` (P, 3), vertex indices into ``v`` (V, 3)."""
    same = first[:, :, None] == second[:, None, :]  # (P, 3, 3): corner i of first is corner j of second
    shared = same.sum(axis=(1, 2))
    hit = shared == 3
    one = np.flatnonzero(shared == 1)
    at = same[one].reshape(-1, 9).argmax(axis=1)  # the first shared corner, as FindSharedVertex finds it
    hit[one] = _shared_vertex_cross(v, first[one], second[one], at // 3, at % 3)
    none = np.flatnonzero(shared == 0)
    hit[none] = _triangles_cross(v[first[none]], v[second[none]])
    return hit


def _shared_vertex_cross(v, first, second, i0, i1) -> np.ndarray:
    """Faces sharing one vertex (corner ``i0`` of ``first``, ``i1`` of ``second``): each face's
    segment between its edges' midpoints at that vertex against the other face."""
    rows = np.arange(len(first))
    half = v[first[rows, i0]] * 0.5
    crossing = np.zeros(len(first), bool)
    undecided = np.ones(len(first), bool)
    for face, corner, other in ((first, i0, second), (second, i1, first)):
        p0 = v[face[rows, (corner + 1) % 3]] * 0.5 + half
        p1 = v[face[rows, (corner + 2) % 3]] * 0.5 + half
        hits, a, b = segment_triangle(p0, p1, v[other[:, 0]], v[other[:, 1]], v[other[:, 2]])
        decided = undecided & hits
        crossing[decided] = ((a + b < 1) & (a > EPSIL) & (b > EPSIL))[decided]
        undecided &= ~hits
    return crossing


def segment_triangle(p0, p1, v0, v1, v2):
    """VCG's IntersectionSegmentTriangle of segments p0-p1 and triangles v0 v1 v2 (each (P, 3)):
    (P,) bool hits and the hit's barycentric coordinates (of v1, of v2)."""
    reach = np.all((np.minimum(np.minimum(v0, v1), v2) < np.maximum(p0, p1))
                   & (np.maximum(np.maximum(v0, v1), v2) > np.minimum(p0, p1)), axis=1)  # Box3::Collide
    direction = p1 - p0
    length = np.sqrt(_dot(direction, direction))
    direction = np.where(length[:, None] > 0, direction / length[:, None], direction)
    edge1, edge2 = v1 - v0, v2 - v0
    pvec = _cross(direction, edge2)
    det = _dot(edge1, pvec)
    tvec = p0 - v0
    qvec = _cross(tvec, edge1)
    u, w = _dot(tvec, pvec), _dot(direction, qvec)
    ahead = (det > EPSIL) & (u >= 0) & (u <= det) & (w >= 0) & (u + w <= det)
    behind = (det < -EPSIL) & (u <= 0) & (u >= det) & (w <= 0) & (u + w >= det)
    inverse = 1.0 / det
    distance = _dot(edge2, qvec) * inverse
    hits = reach & (ahead | behind) & (distance >= 0) & (distance <= length)
    return hits, u * inverse, w * inverse


def _triangles_cross(t: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Moller's NoDivTriTriIsect of triangles ``t`` and ``s`` (P, 3, 3) as VCG writes it."""
    v0, v1, v2 = t[:, 0], t[:, 1], t[:, 2]
    u0, u1, u2 = s[:, 0], s[:, 1], s[:, 2]
    n1 = _cross(v1 - v0, v2 - v0)
    norm = np.sqrt(_dot(n1, n1))
    n1 = np.where(norm[:, None] > 0, n1 / norm[:, None], n1)
    d1 = -_dot(n1, v0)
    du = [_dot(n1, u) + d1 for u in (u0, u1, u2)]
    n2 = _cross(u1 - u0, u2 - u0)
    d2 = -_dot(n2, u0)
    dv = [_dot(n2, p) + d2 for p in (v0, v1, v2)]
    apart = ((du[0] * du[1] > 0) & (du[0] * du[2] > 0)) | ((dv[0] * dv[1] > 0) & (dv[0] * dv[2] > 0))
    line = _cross(n1, n2)
    index = np.abs(line).argmax(axis=1)  # the first largest, as VCG picks it
    rows = np.arange(len(t))
    first, coplanar_v = _interval([p[rows, index] for p in (v0, v1, v2)], dv)
    second, coplanar_u = _interval([p[rows, index] for p in (u0, u1, u2)], du)
    (a, b, c, x0, x1), (d, e, f, y0, y1) = first, second
    xx, yy = x0 * x1, y0 * y1
    xxyy = xx * yy
    low1, high1 = np.sort([a * xxyy + b * x1 * yy, a * xxyy + c * x0 * yy], axis=0)
    low2, high2 = np.sort([d * xxyy + e * xx * y1, d * xxyy + f * xx * y0], axis=0)
    crossing = ~apart & ~((high1 < low2) | (high2 < low1))
    coplanar = np.flatnonzero(~apart & (coplanar_v | coplanar_u))
    crossing[coplanar] = [_coplanar_cross(n1[k], t[k], s[k]) for k in coplanar]
    return crossing


def _interval(p, d):
    """NEWCOMPUTE_INTERVALS: (A, B, C, X0, X1) of the triangle whose projections on the line are
    ``p`` and distances to the other's plane ``d`` (lists of 3 (P,) arrays), and where they are
    all zero (coplanar)."""
    d0d1, d0d2 = d[0] * d[1], d[0] * d[2]
    cases = [(d0d1 > 0, 2, 0, 1), (d0d2 > 0, 1, 0, 2), ((d[1] * d[2] > 0) | (d[0] != 0), 0, 1, 2),
             (d[1] != 0, 1, 0, 2), (d[2] != 0, 2, 0, 1)]
    out = [np.zeros_like(d0d1) for _ in range(5)]
    taken = np.zeros(len(d0d1), bool)
    for when, k, i, j in cases:  # the first case that holds, as the macro's if-else chain
        now = when & ~taken
        values = (p[k], (p[i] - p[k]) * d[k], (p[j] - p[k]) * d[k], d[k] - d[i], d[k] - d[j])
        for slot, value in zip(out, values, strict=True):
            slot[now] = value[now]
        taken |= now
    return out, ~taken


def _coplanar_cross(normal, t, s) -> bool:
    """Moller's coplanar_tri_tri: triangles ``t`` and ``s`` (3, 3) in one plane of ``normal``,
    projected on the axis plane where they are largest: crossing edges, or one inside the other."""
    a = np.abs(normal)
    i0, i1 = ((1, 2) if a[0] > a[2] else (0, 1)) if a[0] > a[1] else ((0, 1) if a[2] > a[1] else (0, 2))
    t2, s2 = t[:, [i0, i1]], s[:, [i0, i1]]
    for k in range(3):
        if any(_edges_cross(t2[k], t2[(k + 1) % 3], s2[m], s2[(m + 1) % 3]) for m in range(3)):
            return True
    return _point_in(t2[0], s2) or _point_in(s2[0], t2)


def _edges_cross(v0, v1, u0, u1) -> bool:
    """EDGE_EDGE_TEST of edge v0-v1 against u0-u1 (2D points)."""
    ax, ay = v1 - v0
    bx, by = u0 - u1
    cx, cy = v0 - u0
    f = ay * bx - ax * by
    d = by * cx - bx * cy
    if (f > 0 and 0 <= d <= f) or (f < 0 and f <= d <= 0):
        e = ax * cy - ay * cx
        return bool(0 <= e <= f) if f > 0 else bool(f <= e <= 0)
    return False


def _point_in(point, triangle) -> bool:
    """POINT_IN_TRI: the 2D ``point`` strictly on one side of all three edges of ``triangle``."""
    sides = []
    for k in range(3):
        p, q = triangle[k], triangle[(k + 1) % 3]
        a, b = q[1] - p[1], -(q[0] - p[0])
        c = -a * p[0] - b * p[1]
        sides.append(a * point[0] + b * point[1] + c)
    return sides[0] * sides[1] > 0 and sides[0] * sides[2] > 0


def _dot(a, b):
    return a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1] + a[:, 2] * b[:, 2]


def _cross(a, b):
    return np.stack([a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1], a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2],
                     a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]], axis=1)
