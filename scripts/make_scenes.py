"""Writes the example targets in scenes/ (deterministic; rerun to regenerate).

leaning_bump.exr : 128x128 VDM, a bump leaning sideways, lateral displacement up to 0.35
                   radii with a slight overhang on its far side.
ear.ply          : a sculpted ear-like lobe with a large overhang, as a displaced plane in
                   brush space (base on z = 0, +Z the normal), 256x256 vertices.
"""
from pathlib import Path

import numpy as np

# Builds example targets from the VDM convention's own helpers (pixel positions, grid mesh, PLY writer).
from vdm_mitsuba.files import write_exr
from vdm_mitsuba.grid import grid_faces, vdm_to_vertices
from vdm_mitsuba.meshes import write_ply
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


if __name__ == "__main__":
    write_exr(SCENES / "leaning_bump.exr", leaning_bump())
    write_ply(SCENES / "ear.ply", vdm_to_vertices(ear()), grid_faces(256))
    print("wrote", *sorted(p.name for p in SCENES.iterdir()))
