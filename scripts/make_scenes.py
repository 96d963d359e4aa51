"""Writes the example targets in scenes/ (deterministic; rerun to regenerate).

leaning_bump.exr : 128x128 VDM, a bump leaning sideways, lateral displacement up to 0.35
                   radii with a slight overhang on its far side.
ear.ply          : a sculpted ear-like lobe with a large overhang, as a displaced plane in
                   brush space (base on z = 0, +Z the normal), 256x256 vertices.
hook.ply, cave.ply: harder targets for scripts/bench_fit.py, each a 129x129 grid from edge to
                   edge of [-1, 1]^2 with UVs over [0, 1]^2 (as an artist exports a sculpted
                   Blender Grid), so ``fit`` bakes them unless told ``--method optimise``:
    hook : deeper, thinner and leaning further than the ear: a lobe 0.9 radii high and 0.2
           wide whose top leans 0.6 radii over, most of its underside facing down.
    cave : a lobe leaning 0.55 radii over a pit 0.25 radii deep dug under its overhang.
Each shape is a displacement field of the rest position, so the VDM it was made from is known
at any resolution (``shape_vdm``).
"""
from pathlib import Path

import numpy as np

# Builds example targets from the VDM convention's own helpers (pixel positions, grid mesh, PLY writer).
from vdm_mitsuba.exchange.images import write_exr
from vdm_mitsuba.exchange.meshes import write_ply
from vdm_mitsuba.grid import grid_faces, vdm_to_vertices
from vdm_mitsuba.vdm import pixel_positions, zero_border

SCENES = Path(__file__).resolve().parent.parent / "scenes"


def leaning_bump(resolution: int = 128) -> np.ndarray:
    x, y = np.moveaxis(pixel_positions(resolution), -1, 0)
    g = np.exp(-(x * x + y * y) / 0.35 ** 2)
    return zero_border(np.stack([0.35 * g * g, np.zeros_like(g), 0.5 * g], axis=-1).astype(np.float32))


def ear(resolution: int = 256) -> np.ndarray:
    x, y = np.moveaxis(pixel_positions(resolution), -1, 0)
    lobe = np.exp(-((x + 0.15) / 0.28) ** 2 - (y / 0.42) ** 2)
    cup = np.exp(-((x + 0.1) / 0.14) ** 2 - (y / 0.26) ** 2)  # the hollow facing -X
    z = 0.85 * lobe - 0.12 * cup * lobe
    lean = 0.55 * lobe ** 2  # the top folds over towards +X: a large overhang
    curl = 0.12 * lobe ** 3 * np.sign(y) * np.abs(y) ** 0.5
    return zero_border(np.stack([lean, curl, z], axis=-1).astype(np.float32))


def hook(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """(..., 3) displacement at rest positions (x, y): thin, tall, leaning far towards +X."""
    lobe = np.exp(-((x + 0.25) / 0.2) ** 2 - (y / 0.32) ** 2)
    return np.stack([0.6 * lobe ** 2, 0.05 * lobe * y, 0.9 * lobe], axis=-1)


def cave(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """(..., 3) displacement: a lobe leaning over towards +X above a pit under its overhang."""
    lobe = np.exp(-((x + 0.15) / 0.24) ** 2 - (y / 0.36) ** 2)
    pit = np.exp(-((x - 0.32) / 0.13) ** 2 - (y / 0.22) ** 2)
    return np.stack([0.55 * lobe ** 2, np.zeros_like(x), 0.75 * lobe - 0.25 * pit], axis=-1)


def claw(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """(..., 3) displacement: deeper, thinner and leaning further than the hook (1.1 radii high,
    0.15 wide, its top 0.85 radii over): most of it is underside. Made by scripts/bench_fit.py."""
    lobe = np.exp(-((x + 0.3) / 0.15) ** 2 - (y / 0.3) ** 2)
    return np.stack([0.85 * lobe ** 2, 0.05 * lobe * y, 1.1 * lobe], axis=-1)


SHAPES = {"hook": hook, "cave": cave}


def shape_vdm(shape, resolution: int) -> np.ndarray:
    """(R, R, 3) the VDM a shape's mesh was made from, at the pixel centres of R."""
    x, y = np.moveaxis(pixel_positions(resolution), -1, 0)
    return zero_border(shape(x, y).astype(np.float32))


def shape_mesh(shape, count: int = 129) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Vertices (n^2, 3), faces and UVs (n^2, 2) of a count x count grid from edge to edge,
    displaced by ``shape`` (its border vertices stay at rest, as a sculpt's would)."""
    k = np.linspace(-1, 1, count)
    y, x = np.meshgrid(k[::-1], k, indexing="ij")
    moved = shape(x, y)
    moved[[0, -1]], moved[:, [0, -1]] = 0, 0
    rest = np.stack([x, y, np.zeros_like(x)], axis=-1)
    vertices = (rest + moved).reshape(-1, 3).astype(np.float32)
    return vertices, grid_faces(count), ((rest[..., :2].reshape(-1, 2) + 1) / 2).astype(np.float32)


def remeshed_mesh(shape, count: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Vertices and faces of ``shape`` on an irregular triangulation, as a remeshed sculpt has
    (voxel remesh, dynamic topology; such meshes have lost their UVs): about ``count`` vertices
    spread evenly over the displaced surface (rest points drawn with the density of its area),
    a Delaunay triangulation of their rest positions, the border at rest on [-1, 1]^2."""
    from scipy.spatial import Delaunay

    rng = np.random.default_rng(seed)
    k = np.linspace(-1, 1, 512)
    y, x = np.meshgrid(k, k, indexing="ij")
    surface = np.stack([x, y, np.zeros_like(x)], axis=-1) + shape(x, y)
    area = np.linalg.norm(np.cross(np.gradient(surface, k, axis=1), np.gradient(surface, k, axis=0)), axis=-1).ravel()
    cells = rng.choice(area.size, size=count, p=area / area.sum())
    inner = np.clip(np.stack([x.ravel()[cells], y.ravel()[cells]], 1) + rng.uniform(-1, 1, (count, 2)) / 512,
                    -0.995, 0.995)
    side = np.linspace(-1, 1, int(np.sqrt(count)) + 1)
    ring = np.unique(np.concatenate([np.stack([side, np.full_like(side, s)], 1) for s in (-1, 1)]
                                    + [np.stack([np.full_like(side, s), side], 1) for s in (-1, 1)]), axis=0)
    rest = np.concatenate([ring, inner])
    moved = shape(rest[:, 0], rest[:, 1])
    moved[: len(ring)] = 0
    vertices = np.concatenate([rest, np.zeros((len(rest), 1))], axis=1) + moved
    return vertices.astype(np.float32), Delaunay(rest).simplices.astype(np.uint32)


if __name__ == "__main__":
    write_exr(SCENES / "leaning_bump.exr", leaning_bump())
    write_ply(SCENES / "ear.ply", vdm_to_vertices(ear()), grid_faces(256))
    for name, shape in SHAPES.items():
        write_ply(SCENES / f"{name}.ply", *shape_mesh(shape))
    print("wrote", *sorted(p.name for p in SCENES.iterdir()))
