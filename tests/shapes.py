"""Brush shapes the tests share: (R, R, 3) float32 VDMs in brush radii, Blender's channels."""
import numpy as np

from vdm_mitsuba.vdm import pixel_positions, zero_border


def leaning_bump(resolution: int = 64, lean: float = 0.3, twist: float = 0.1, height: float = 0.5,
                 radius: float = 0.7, center: float = 0.0) -> np.ndarray:
    """A smooth bump of ``radius`` (zero beyond it) at x = ``center``, ``height`` high, leaning
    ``lean`` x its weight towards +X and sheared ``twist`` x weight x x along Y."""
    x, y = np.moveaxis(pixel_positions(resolution), -1, 0)
    w = np.clip(1 - ((x - center) ** 2 + y ** 2) / radius ** 2, 0, None) ** 2
    return np.stack([lean * w, twist * w * x, height * w], axis=-1).astype(np.float32)


def gaussian_lobe(resolution: int, width: float = 0.35, lean: float = 0.35, twist: float = 0.0,
                  height: float = 0.5) -> np.ndarray:
    """A Gaussian lobe of ``width`` radii, ``height`` high, leaning ``lean`` x its square towards +X
    (so it folds over on its far side) and twisted ``twist`` x it x y along Y; border zero."""
    x, y = np.moveaxis(pixel_positions(resolution), -1, 0)
    g = np.exp(-(x * x + y * y) / width ** 2)
    return zero_border(np.stack([lean * g * g, twist * g * y, height * g], axis=-1).astype(np.float32))


def around(vertices: np.ndarray, faces: np.ndarray, point, reach: float) -> tuple[np.ndarray, np.ndarray]:
    """The mesh's triangles with every corner within ``reach`` of ``point``, unused vertices dropped."""
    vertices, faces = np.asarray(vertices, np.float64), np.asarray(faces, np.int64)
    near = np.linalg.norm(vertices - np.asarray(point, float), axis=1) <= reach
    faces = faces[near[faces].all(axis=1)]
    used = np.unique(faces)
    index = np.full(len(vertices), -1)
    index[used] = np.arange(len(used))
    return vertices[used].astype(np.float32), index[faces].astype(np.uint32)


def sphere(radius: float, subdivisions: int, reach: float = 2.6) -> tuple[np.ndarray, np.ndarray]:
    """An icosphere of ``radius`` centred on the origin, cut to its cap within ``reach`` of the
    top (0, 0, radius): (V, 3) float32 vertices, (F, 3) faces facing out."""
    import pyvista as pv

    mesh = pv.Icosphere(radius=radius, nsub=subdivisions)
    return around(mesh.points, mesh.faces.reshape(-1, 4)[:, 1:], (0, 0, radius), reach)


def cylinder(radius: float, edge: float = 0.04, length: float = 5.0, reach: float = 2.6) -> tuple:
    """A cylinder of ``radius`` along Y, its top line at z = radius: a grid of quads split into
    triangles, ``edge`` apart round it and along it, cut within ``reach`` of (0, 0, radius)."""
    around_count, along_count = int(round(2 * np.pi * radius / edge)), int(round(length / edge)) + 1
    t, y = np.meshgrid(np.linspace(0, 2 * np.pi, around_count, endpoint=False),
                       np.linspace(-length / 2, length / 2, along_count), indexing="ij")
    vertices = np.stack([radius * np.sin(t), y, radius * np.cos(t)], axis=-1).reshape(-1, 3)
    k = np.arange(around_count * along_count).reshape(around_count, along_count)
    following = np.roll(k, -1, axis=0)
    faces = np.concatenate([np.stack([k[:, :-1], following[:, :-1], following[:, 1:]], -1).reshape(-1, 3),
                            np.stack([k[:, :-1], following[:, 1:], k[:, 1:]], -1).reshape(-1, 3)])
    return around(vertices, faces, (0, 0, radius), reach)


def l_shape(resolution: int) -> np.ndarray:
    """A smooth L, 0.4 radii high: a bar along X at y = -0.3 and one along Y at x = -0.3, both
    reaching +0.45 (no mirror symmetry)."""
    x, y = np.moveaxis(pixel_positions(resolution), -1, 0)
    bar = lambda along, across: np.exp(-(across / 0.12) ** 2) * np.clip(1 - ((along - 0.05) / 0.45) ** 8, 0, 1)  # noqa: E731
    height = np.maximum(bar(x, y + 0.3), bar(y, x + 0.3))
    return zero_border(np.stack([0.1 * height, 0 * height, 0.4 * height], axis=-1).astype(np.float32))


def remeshed(vertices: np.ndarray, faces: np.ndarray, edge: float | None = None,
             percent: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The mesh remeshed with even edges (PyMeshLab's isotropic explicit remeshing, 3 passes): of
    ``edge`` mesh units, or ``percent`` of its bounding diagonal. Every vertex new, spread evenly
    over the surface, as a remeshed sculpt has them."""
    import pymeshlab

    meshes = pymeshlab.MeshSet()
    meshes.add_mesh(pymeshlab.Mesh(np.asarray(vertices, np.float64), np.asarray(faces, np.int32)))
    length = pymeshlab.PureValue(edge) if edge is not None else pymeshlab.PercentageValue(percent)
    meshes.meshing_isotropic_explicit_remeshing(targetlen=length, iterations=3)
    return meshes.current_mesh().vertex_matrix(), meshes.current_mesh().face_matrix()
