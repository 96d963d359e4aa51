"""Mesh geometry on arrays: edges, welds, connected pieces, normals, surface samples and
point-to-surface distances (files: vdm_mitsuba.exchange.meshes)."""
import numpy as np


def polygon_edges(mesh) -> np.ndarray:
    """(E, 2) int64 each polygon's sides, corner k to corner k + 1, of a pyvista PolyData."""
    from vtkmodules.util.numpy_support import vtk_to_numpy

    polys = mesh.GetPolys()
    corners = vtk_to_numpy(polys.GetConnectivityArray()).astype(np.int64)
    return polygon_sides(corners, np.diff(vtk_to_numpy(polys.GetOffsetsArray()).astype(np.int64)))


def polygon_sides(corners: np.ndarray, sizes: np.ndarray) -> np.ndarray:
    """(E, 2) int64 the sides, corner k to corner k + 1, of polygons given as (K,) corners in turn
    and (F,) sizes; a polygon of fewer than two corners has none."""
    offsets = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
    following = np.arange(len(corners)) + 1
    following[offsets[1:][sizes > 0] - 1] = offsets[:-1][sizes > 0]  # the last corner of each polygon closes it
    keep = np.repeat(sizes >= 2, sizes)
    return np.stack([corners, corners[following % max(len(corners), 1)]], axis=1)[keep]


def split_quads(vertices: np.ndarray, corners: np.ndarray, sizes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(T, 3) int64 triangles of triangles and quads given as (K,) corners and (F,) sizes (3 or 4),
    and (T,) int64 the polygon each came from: a quad split along its shorter diagonal, corners 1
    to 3 on a tie, as VTK's vtkQuad::Triangulate does (pyvista's ``triangulate``), so a PLY reads to
    the same triangles with or without VTK."""
    if not len(sizes):
        return np.zeros((0, 3), np.int64), np.zeros(0, np.int64)
    quad = sizes == 4
    start = np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(np.int64)
    c0, c1, c2, c3 = corners[start], corners[start + 1], corners[start + 2], corners[start + np.where(quad, 3, 2)]
    points = np.asarray(vertices, np.float64)
    along_02 = ((points[c0] - points[c2]) ** 2).sum(1) < ((points[c1] - points[c3]) ** 2).sum(1)
    first = np.where(along_02[:, None], np.stack([c0, c1, c2], 1), np.stack([c0, c1, c3], 1))
    second = np.where(along_02[:, None], np.stack([c0, c2, c3], 1), np.stack([c1, c2, c3], 1))
    first[~quad] = np.stack([c0, c1, c2], 1)[~quad]
    triangles = np.stack([first, second], 1).reshape(-1, 3)  # each polygon's triangles in turn
    keep = np.stack([np.ones(len(sizes), bool), quad], 1).reshape(-1)
    return triangles[keep], np.repeat(np.arange(len(sizes), dtype=np.int64), np.where(quad, 2, 1))


def triangle_edges(faces: np.ndarray) -> np.ndarray:
    """(3F, 2) int64 the sides of triangles (F, 3)."""
    faces = np.asarray(faces, np.int64)
    return np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])


def edge_counts(faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(E, 2) int64 the undirected sides of triangles (F, 3), smaller index first, sorted, and (E,)
    how many triangles have each (1 on a boundary). One integer key a side: np.unique over rows
    sorts far slower."""
    sides = np.sort(triangle_edges(faces), axis=1)
    if not len(sides):
        return sides, np.zeros(0, np.int64)
    keys = sides[:, 0] * (int(sides[:, 1].max()) + 1) + sides[:, 1]
    _, first, count = np.unique(keys, return_index=True, return_counts=True)
    return sides[first], count


def connected_pieces(count: int, edges: np.ndarray, keep: np.ndarray) -> np.ndarray:
    """(V,) a label per vertex of ``count``: the connected pieces of the vertices ``keep`` (V,) bool
    over ``edges`` (E, 2) (a vertex left out is a piece of its own)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    edges = np.asarray(edges, np.int64)
    kept = edges[keep[edges[:, 0]] & keep[edges[:, 1]]]
    graph = coo_matrix((np.ones(len(kept)), (kept[:, 0], kept[:, 1])), shape=(count, count))
    return connected_components(graph, directed=False)[1]


def weld(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The mesh with coincident vertices merged and unused ones dropped: (V', 3) vertices, (F, 3)
    int64 faces and (V,) int64 the welded index of each vertex given (-1 for an unused one).

    VTK's OBJ reader splits a vertex whose corners carry different ``vt`` or ``vn``, which
    opens the mesh along every such seam; its topology (boundary loops, parts) is that of the
    welded mesh.
    """
    vertices = np.ascontiguousarray(vertices) + 0.0  # -0.0 and 0.0 are one position
    rows = vertices.view(np.dtype((np.void, vertices.itemsize * 3))).ravel()  # one sortable key per vertex
    _, first, inverse = np.unique(rows, return_index=True, return_inverse=True)
    used, faces = np.unique(inverse[np.asarray(faces, np.int64)], return_inverse=True)
    index = np.full(len(first), -1)
    index[used] = np.arange(len(used))
    return vertices[first[used]], faces.reshape(-1, 3), index[inverse]


def surface_points(vertices: np.ndarray, faces: np.ndarray, count: int, seed: int = 0) -> np.ndarray:
    """(V + count, 3) the vertices plus ``count`` points drawn uniformly by area on the triangles,
    so a coarse mesh offers its whole surface, not only its corners."""
    if count <= 0:
        return np.asarray(vertices, np.float32)
    tri = np.asarray(vertices, np.float64)[faces.astype(np.int64)]
    area = np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    rng = np.random.default_rng(seed)
    chosen = rng.choice(len(faces), size=count, p=area / area.sum())
    a, b = rng.random((2, count, 1))
    flip = a + b > 1  # fold the unit square onto the triangle
    a, b = np.where(flip, 1 - a, a), np.where(flip, 1 - b, b)
    t = tri[chosen]
    samples = t[:, 0] + a * (t[:, 1] - t[:, 0]) + b * (t[:, 2] - t[:, 0])
    return np.concatenate([vertices, samples]).astype(np.float32)


def surface_distances(points: np.ndarray, vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(P,) exact distance from each of ``points`` (P, 3) to the nearest point of the triangles
    ``faces`` (F, 3) of ``vertices`` (V, 3): libigl's AABB tree (a C++ loop over the points,
    where VTK's locator was called once per point from Python: the ear at 512 px in 1.4 s, not 2.9)."""
    import igl

    if len(points) == 0:
        return np.zeros(0)
    squared, _, _ = igl.point_mesh_squared_distance(np.asarray(points, np.float64), np.asarray(vertices, np.float64),
                                                    np.asarray(faces, np.int64))
    return np.sqrt(squared)


REPORT_SAMPLES = 1 << 16  # points each way a run's reported distance measures at most (a 512 px grid has 4x)


def symmetric_surface_distance(a: tuple, b: tuple, a_region: np.ndarray, b_region: np.ndarray,
                               at_most: int | None = None) -> dict:
    """Distances between meshes a and b ((vertices, faces) each) over their regions of interest.

    Vertices of a in ``a_region`` are measured to b's surface and vertices of b in ``b_region``
    to a's, so a missing part shows up as well as a misplaced one. ``at_most``: measure no more
    points each way, every k-th of a region (the same points each time). Returns mean and max.
    """
    def thinned(vertices, region):
        points = np.asarray(vertices)[region]
        return points if at_most is None else points[::max(1, -(-len(points) // at_most))]

    d = np.concatenate([surface_distances(thinned(a[0], a_region), *b), surface_distances(thinned(b[0], b_region), *a)])
    if d.size == 0:
        return {"mean": 0.0, "max": 0.0, "count": 0}
    return {"mean": float(d.mean()), "max": float(d.max()), "count": int(d.size)}


def face_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(F, 3) unnormalised normals (b - a) x (c - a) of counter-clockwise triangles (F, 3)."""
    v = np.asarray(vertices, np.float64)
    a, b, c = (v[np.asarray(faces, np.int64)[:, k]] for k in range(3))
    return np.cross(b - a, c - a)


def vertex_normals(vertices: np.ndarray, faces: np.ndarray, angle_weighted: bool = True) -> np.ndarray:
    """(V, 3) unit vertex normals: the sum of the unit normals of the faces around each vertex,
    weighted by their corner angle (a mesh's normals in Blender) or not (as sculpt mode recomputes
    them after a stroke, pbvh.cc normals_calc_verts_simple)."""
    v = vertices.astype(np.float64)
    corners = v[faces]  # (F, 3, 3)
    face_n = face_normals(v, faces)
    face_n /= np.maximum(np.linalg.norm(face_n, axis=1, keepdims=True), 1e-30)
    normals = np.zeros_like(v)
    for k in range(3):
        weight = 1.0
        if angle_weighted:
            a = corners[:, (k + 1) % 3] - corners[:, k]
            b = corners[:, (k + 2) % 3] - corners[:, k]
            cos = np.einsum("ij,ij->i", a, b) / np.maximum(np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1), 1e-30)
            weight = np.arccos(np.clip(cos, -1, 1))[:, None]
        np.add.at(normals, faces[:, k], face_n * weight)
    return normals / np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-30)
