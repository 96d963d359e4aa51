"""Exact bake of a UV-mapped displaced plane into a VDM, as Blender's VDM Brush Baker does.

A square plane sculpted in Blender, ZBrush or 3D-Coat keeps its UVs over [0, 1]^2: the UV of a
surface point is where it rested, (x, y) = (2u - 1, 2v - 1). So pixel (i, j), whose centre has
u = (j + 0.5) / R, v = 1 - (i + 0.5) / R (vdm.py's pixel positions), holds the surface point with
that UV minus its rest position (2u - 1, 2v - 1, 0). The point is found by rasterising the
mesh's triangles in UV space and interpolating their corners' positions barycentrically: exact
to the mesh, no optimisation.
"""
from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from ..vdm import pixel_positions

# Pixels: a centre this close outside a triangle still counts as on it, so float32 UVs of
# vertices that sit exactly on pixel centres (the grid's own UVs) cover those centres.
EDGE_TOLERANCE = 1e-3
CHUNK = 1 << 21  # candidate (pixel, triangle) pairs per batch: bounds memory at 2048 px


class UVError(InputError):
    """The mesh's UVs do not allow an exact bake; the message is the one-line reason."""


@dataclass(frozen=True)
class Raster:
    """The pixel centres that fall on each UV triangle: one row per (pixel, triangle) pair.

    pixel  : (K,) int64 flat pixel index i * R + j.   face : (K,) int64 triangle index.
    weights: (K, 3) float64 barycentric weights of the triangle's corners at the centre.
    depth  : (K,) float64 distance in pixels from the centre to the triangle's nearest edge,
             negative outside (down to -EDGE_TOLERANCE).
    """

    pixel: np.ndarray
    face: np.ndarray
    weights: np.ndarray
    depth: np.ndarray


def signed_areas(uv_triangles: np.ndarray) -> np.ndarray:
    """(F,) signed UV areas of triangles (F, 3, 2); positive when counter-clockwise."""
    a, b, c = np.moveaxis(np.asarray(uv_triangles, np.float64), 1, 0)
    return 0.5 * ((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0]))


def rasterise(uv_triangles: np.ndarray, resolution: int) -> Raster:
    """Every (pixel centre, triangle) pair of an R x R VDM with the centre on the UV triangle.

    uv_triangles : (F, 3, 2) UVs of each triangle's corners. Degenerate triangles cover nothing.
    """
    # Pixel coordinates (column, row) of the corners: pixel (i, j)'s centre is (j, i).
    uv = np.asarray(uv_triangles, np.float64)
    corners = np.stack([uv[..., 0] * resolution - 0.5, (1 - uv[..., 1]) * resolution - 0.5], axis=-1)
    lo = np.clip(np.ceil(corners.min(axis=1) - EDGE_TOLERANCE), 0, resolution).astype(np.int64)
    hi = np.clip(np.floor(corners.max(axis=1) + EDGE_TOLERANCE), -1, resolution - 1).astype(np.int64)
    span = np.maximum(hi - lo + 1, 0)  # (F, 2) columns and rows of each bounding box
    twice_area = np.abs(2 * signed_areas(uv)) * resolution ** 2
    count = np.where(twice_area > 1e-12, span[:, 0] * span[:, 1], 0)
    parts, start = [], 0
    ends = np.cumsum(count)
    while start < len(count):  # batches of whole triangles, about CHUNK candidates each
        stop = max(int(np.searchsorted(ends, ends[start] - count[start] + CHUNK, "right")), start + 1)
        parts.append(_rasterise_batch(corners, lo, span, count, np.arange(start, stop), resolution))
        start = stop
    return Raster(*(np.concatenate([p[k] for p in parts]) for k in range(4)))


def _rasterise_batch(corners, lo, span, count, faces, resolution):
    n = count[faces]
    face = np.repeat(faces, n)
    local = np.arange(n.sum()) - np.repeat(np.cumsum(n) - n, n)  # index inside the bounding box
    col = lo[face, 0] + local % span[face, 0]
    row = lo[face, 1] + local // span[face, 0]
    a, b, c = (corners[face, k] for k in range(3))
    q = np.stack([col, row], axis=-1).astype(np.float64)
    cross = lambda p, r: p[:, 0] * r[:, 1] - p[:, 1] * r[:, 0]  # noqa: E731
    twice = cross(b - a, c - a)
    w1, w2 = cross(q - a, c - a) / twice, cross(b - a, q - a) / twice
    weights = np.stack([1 - w1 - w2, w1, w2], axis=-1)
    # weight_k times the corner's altitude is the signed distance to the opposite edge
    edges = np.stack([np.linalg.norm(c - b, axis=1), np.linalg.norm(a - c, axis=1), np.linalg.norm(b - a, axis=1)], -1)
    depth = (weights * np.abs(twice)[:, None] / edges).min(axis=1)
    keep = depth >= -EDGE_TOLERANCE
    return row[keep] * resolution + col[keep], face[keep], weights[keep], depth[keep]


def uv_problem(uv_triangles: np.ndarray, raster: Raster, resolution: int, cover: bool = True) -> str | None:
    """Why these UVs cannot be baked at ``resolution``, in one line, or None if they can.

    They must not fold (no triangle mirrored against the others, no two triangles overlapping
    at a pixel centre) and, with ``cover``, must cover every pixel centre of [0, 1]^2.
    """
    area = signed_areas(uv_triangles)
    mirrored = int((area * np.sign(area.sum()) < -1e-12).sum())
    if mirrored:
        return f"{mirrored} of {len(area)} UV triangles are folded over (mirrored against the rest)"
    inside = np.bincount(raster.pixel[raster.depth > EDGE_TOLERANCE], minlength=resolution ** 2)
    if (inside > 1).any():
        return f"UV triangles overlap at {int((inside > 1).sum())} pixel centres (the UVs fold)"
    missed = np.bincount(raster.pixel, minlength=resolution ** 2) == 0
    if cover and missed.any():
        i, j = np.divmod(int(np.flatnonzero(missed)[0]), resolution)
        return (f"the UVs leave {int(missed.sum())} of {resolution}x{resolution} pixel centres uncovered "
                f"(the first at u = {(j + 0.5) / resolution:.4g}, v = {1 - (i + 0.5) / resolution:.4g}); "
                "expected them to cover [0, 1]^2")
    return None


def bake(vertices: np.ndarray, faces: np.ndarray, uvs: np.ndarray, resolution: int,
         cover: bool = True) -> np.ndarray:
    """(R, R, 3) float32 VDM of a displaced plane with UVs, exact to the mesh.

    vertices : (V, 3) brush-space positions in radii, +Z the normal.  faces : (F, 3) triangles.
    uvs : (V, 2) texture coordinates over [0, 1]^2, v = 1 at the +Y edge. Raises UVError.
    cover : the UVs must cover the square; else pixels outside them stay at rest (a computed
            map of a plane whose border ring lies inside the square: round, or at pixel centres).
    """
    return points_to_vdm(*bake_points(vertices, faces, uvs, resolution, cover), resolution)


def points_to_vdm(pixel: np.ndarray, surface: np.ndarray, resolution: int) -> np.ndarray:
    """(R, R, 3) float32 VDM: the ``surface`` points (P, 3) at ``pixel`` (P,) (``bake_points``)
    less their pixel centres' rest positions; the other pixels at rest (zero)."""
    rest = np.concatenate([pixel_positions(resolution).reshape(-1, 2), np.zeros((resolution ** 2, 1))], axis=1)
    points = rest.copy()
    points[pixel] = surface
    return (points - rest).reshape(resolution, resolution, 3).astype(np.float32)


def bake_points(vertices: np.ndarray, faces: np.ndarray, uvs: np.ndarray, resolution: int,
                cover: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """The pixels the UVs cover, (P,) flat indices i * R + j in order, and (P, 3) float64 the
    surface point at each one's centre: ``bake``'s arguments, before the rest positions are taken
    off. Raises UVError."""
    faces = np.asarray(faces, np.int64)
    uv_triangles = np.asarray(uvs, np.float64)[faces]
    raster = rasterise(uv_triangles, resolution)
    problem = uv_problem(uv_triangles, raster, resolution, cover)
    if problem is not None:
        raise UVError(problem)
    # One triangle per pixel: the one the centre lies deepest in (shared edges and corners
    # give every candidate the same point, up to rounding).
    order = np.lexsort((raster.depth, raster.pixel))
    last = np.append(raster.pixel[order][1:] != raster.pixel[order][:-1], True)
    chosen = order[last]  # sorted by pixel, one per covered pixel
    corners = np.asarray(vertices, np.float64)[faces[raster.face[chosen]]]  # (P, 3, 3)
    return raster.pixel[chosen], np.einsum("pk,pkd->pd", raster.weights[chosen], corners)
