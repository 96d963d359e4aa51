"""A computed UV map for a sculpted plane without usable UVs, so it can be baked exactly.

A sculpted plane is a disk whose border stays at rest: one boundary loop, flat on z = 0 in
brush space. Holding that loop where it rests, (u, v) = ((x + 1) / 2, (y + 1) / 2), and placing
every other vertex at the mean of its neighbours (a harmonic map with uniform weights, one
sparse solve) maps the mesh onto the plane without folding when the loop is convex (Tutte
1963). On a sculpted grid the uniform weights give back the grid's own rest positions whatever
the sculpt did to it; on every target scripts/bench_fit.py measures, remeshed ones too, they
bake closer to the mesh (max distance) than cotangent weights or a SLIM refinement (docs/fit.md).
"""
import numpy as np

from ..meshes import edge_counts
from .bake import UVError, signed_areas
from .frame import FLAT


def disk_problem(vertices: np.ndarray, faces: np.ndarray) -> str | None:
    """Why the mesh is not a sculpted plane that ``harmonic_uvs`` can map, in one line, or None.

    vertices : (V, 3) brush space, welded (meshes.weld).  faces : (F, 3) triangles.
    """
    import igl

    problem = topology_problem(faces, "the mesh", "a hole in the plane")
    if problem is not None:
        return problem
    height = float(np.abs(np.asarray(vertices)[igl.boundary_loop(np.asarray(faces, np.int64)), 2]).max())
    if height > FLAT:
        return f"its border is displaced up to {height:.3g} radii off the z = 0 plane"
    return None


def topology_problem(faces: np.ndarray, subject: str, hole: str) -> str | None:
    """Why triangles (F, 3) of welded vertices are not a disk, in one line about ``subject``, or
    None: several parts, a non-manifold edge, no boundary, several boundary loops (``hole`` says
    what that is), or a handle (Euler characteristic V - E + F below 1)."""
    import igl

    faces = np.asarray(faces, np.int64)
    used = np.unique(faces)
    parts = int(np.unique(igl.vertex_components(faces)[used]).size)
    if parts > 1:
        return f"{subject} has {parts} separate parts"
    if not igl.is_edge_manifold(faces)[0]:
        return f"{subject} is not manifold (an edge is shared by more than two triangles)"
    loops = igl.boundary_loop_all(faces)
    if not loops:
        return f"{subject} is closed (no boundary loop)"
    if len(loops) > 1:
        return f"{subject} has {len(loops)} boundary loops ({hole})"
    euler = len(used) - len(edge_counts(faces)[0]) + len(faces)
    if euler != 1:
        return f"{subject} has {(1 - euler) // 2 or 1} handle{'s' * (euler < -1)} (a tunnel through it)"
    return None


def harmonic_uvs(vertices: np.ndarray, faces: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """(V, 2) float64 UVs of a sculpted plane (``disk_problem`` None): its boundary loop at its rest
    (x, y), the rest the uniform harmonic map over ``edges`` (E, 2), the sides of the polygons the
    file had. Those, not the triangles' sides: a quad grid split along diagonals that vary with the
    sculpt (VTK splits a quad by its shape) would bend the map where the 4-neighbour mean gives
    back the grid's rest positions. Raises UVError when the map folds a triangle (a boundary that
    is not convex can make it)."""
    import igl
    from scipy.sparse.linalg import spsolve

    faces, count = np.asarray(faces, np.int64), len(vertices)
    loop = np.asarray(igl.boundary_loop(faces), np.int64)
    laplacian = uniform_laplacian(edges, count)
    inner = np.setdiff1d(np.arange(count), loop)
    xy = np.zeros((count, 2))
    xy[loop] = np.asarray(vertices, np.float64)[loop, :2]  # the ring where it rests
    # each inner vertex at the mean of its neighbours: L_ii xy_i = -L_ib xy_b
    xy[inner] = spsolve(laplacian[inner][:, inner].tocsc(), -(laplacian[inner][:, loop] @ xy[loop])).reshape(-1, 2)
    uvs = (xy + 1) / 2
    flipped = int((signed_areas(uvs[faces]) <= 0).sum())
    if flipped:
        raise UVError(f"the computed map folds {flipped} of {len(faces)} triangles (its boundary is not convex)")
    return uvs


def uniform_laplacian(edges: np.ndarray, count: int):
    """(count, count) scipy CSR graph Laplacian with uniform weights over ``edges`` (E, 2): each
    vertex's number of neighbours on the diagonal, -1 for each neighbour (an edge given twice,
    as two polygons share it, counts once)."""
    import scipy.sparse as sp

    edges = np.asarray(edges, np.int64)
    both = np.concatenate([edges, edges[:, ::-1]])
    adjacency = sp.csr_matrix((np.ones(len(both)), (both[:, 0], both[:, 1])), shape=(count, count))
    adjacency.data[:] = 1.0
    return (sp.diags(np.asarray(adjacency.sum(axis=1)).ravel()) - adjacency).tocsr()


def worst_stretch(vertices: np.ndarray, faces: np.ndarray, uvs: np.ndarray) -> float:
    """The largest factor by which the map from the brush plane ((2u - 1, 2v - 1), radii) to the
    surface stretches a triangle in some direction: 1 for the plane at rest, 5 where a pixel is
    spread over five pixel widths of surface (an overhang's underside squeezed into few pixels)."""
    faces = np.asarray(faces, np.int64)
    p = np.asarray(vertices, np.float64)[faces]
    q = 2 * np.asarray(uvs, np.float64)[faces]
    surface = np.stack([p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]], axis=-1)  # (F, 3, 2)
    plane = np.stack([q[:, 1] - q[:, 0], q[:, 2] - q[:, 0]], axis=-1)  # (F, 2, 2)
    keep = np.abs(np.linalg.det(plane)) > 1e-12
    if not keep.any():
        return 1.0
    jacobian = surface[keep] @ np.linalg.inv(plane[keep])  # (F, 3, 2): plane -> surface
    gram = np.einsum("fki,fkj->fij", jacobian, jacobian)  # its largest eigenvalue is the stretch squared
    a, b, c = gram[:, 0, 0], gram[:, 0, 1], gram[:, 1, 1]
    return float(np.sqrt((a + c) / 2 + np.sqrt(((a - c) / 2) ** 2 + b * b)).max())


UNTANGLE_RINGS = 8  # rings of neighbours a fold's patch grows by, at most, before the whole region is re-placed


def untangle(plane: np.ndarray, faces: np.ndarray, edges: np.ndarray, held: np.ndarray) -> np.ndarray:
    """(N, 2) ``plane`` with no triangle folded: each fold's patch (its vertices, grown ring by
    ring over ``edges`` (E, 2), never the ``held`` (N,) bool) re-placed by Tutte's map, each free
    vertex at the mean of its neighbours, the patch's edge where it is. A patch whose edge is convex
    is bijective (Tutte 1963); where growing does not settle it, the whole region is re-placed with
    its boundary loop on a circle by arc length (convex, so bijective on any tessellation). The
    vertices outside the patches stay exactly where they are.

    plane : (N, 2) places on the brush plane.  faces : (F, 3) over them, counter-clockwise."""
    import igl

    plane = np.array(plane, np.float64)
    folded = signed_areas(plane[faces]) <= 0
    if not folded.any():
        return plane
    laplacian = uniform_laplacian(edges, len(plane))
    adjacency = (laplacian != 0).astype(np.int8)
    free = np.zeros(len(plane), bool)
    free[faces[folded]] = True
    free &= ~held
    for _ in range(UNTANGLE_RINGS):
        free = (adjacency @ free.astype(np.int8) > 0) & ~held  # one ring further
        trial = _tutte(plane, laplacian, free)
        if (signed_areas(trial[faces]) > 0).all():
            return trial
    loop = np.asarray(igl.boundary_loop(np.asarray(faces, np.int64)), np.int64)
    sides = np.linalg.norm(plane[loop] - plane[np.roll(loop, -1)], axis=1)
    turn = 2 * np.pi * np.concatenate([[0.0], np.cumsum(sides)[:-1]]) / sides.sum()
    start = np.arctan2(*plane[loop[0], ::-1])
    size = float(np.linalg.norm(plane[loop], axis=1).mean())
    x, y = plane[loop].T
    way = 1.0 if (x * np.roll(y, -1) - np.roll(x, -1) * y).sum() > 0 else -1.0  # the loop's own turn
    circle = plane.copy()
    circle[loop] = size * np.stack([np.cos(start + way * turn), np.sin(start + way * turn)], axis=1)
    inner = np.ones(len(plane), bool)
    inner[loop] = False
    return _tutte(circle, laplacian, inner)


def _tutte(plane: np.ndarray, laplacian, free: np.ndarray) -> np.ndarray:
    """``plane`` with each ``free`` vertex at the mean of its neighbours, the others held: L_ff x_f = -L_fh x_h."""
    from scipy.sparse.linalg import spsolve

    placed = plane.copy()
    rows = laplacian[free]
    placed[free] = spsolve(rows[:, free].tocsc(), -(rows[:, ~free] @ plane[~free])).reshape(-1, 2)
    return placed
