"""``export``: a brush EXR as the file a sculpting tool reads, plus the displaced plane as a mesh.

The steps, each over (R, R, 3) arrays in brush radii: the input preset's channels -> Blender's
(axes.py), resample to the output size (vdm.resample, Blender's own lookup), fade to zero at
the inscribed circle, check the border, then Blender's channels -> the output preset's.
"""
from pathlib import Path

import numpy as np

from .. import axes
from ..errors import InputError
from ..grid import grid_faces, grid_uvs, vdm_to_vertices
from ..naming import RESOLUTIONS
from ..vdm import border_pixels, pixel_positions, resample
from ..wording import Words, bare, hint
from .atomic import check_output_path
from .images import read_exr, write_exr
from .meshes import write_obj, write_ply


def check_export_resolution(resolution: int) -> int:
    if resolution not in RESOLUTIONS:
        raise InputError.bad_value("resolution", resolution, f"a power of two from 128 to 2048 "
                                   f"({', '.join(map(str, RESOLUTIONS))}, the sizes Blender's VDM Brush Baker writes)")
    return int(resolution)


def circle_fade(resolution: int, width: float) -> np.ndarray:
    """(R, R) weights: 1 up to radius ``end`` - ``width``, smoothstep down to exactly 0 at ``end``
    and beyond, where ``end`` = 1 - 1/R is the radius of the border pixel centres nearest the middle.

    Blender moves only vertices inside the brush radius, so whatever lies past the inscribed
    circle is never seen, and a brush that does not reach zero there leaves a step in the
    surface at the radius; the fade closes it, and zeroes the whole border ring, which Blender
    extends (texture extension EXTEND) out to the radius.
    """
    r = np.linalg.norm(pixel_positions(resolution), axis=-1)
    t = np.clip((1 - 1 / resolution - r) / width, 0, 1)
    return (t * t * (3 - 2 * t)).astype(np.float32)


def border_max(vdm: np.ndarray) -> float:
    """Largest |value| on the outer ring of pixels, in brush radii."""
    return float(np.abs(border_pixels(vdm)).max())


def check_fade_width(fade_width: float) -> float:
    if fade_width and not 0 < fade_width <= 1:
        raise InputError.bad_value("fade_width", fade_width, "a width in brush radii in (0, 1]")
    return float(fade_width or 0)


def prepare(vdm: np.ndarray, resolution: int | None = None, source: str = "blender", fade_width: float = 0.1,
            need_zero_border: bool = True, name: str = "brush") -> np.ndarray:
    """(R', R', 3) brush in Blender's channels, resampled and faded, with an exactly zero border.

    ``resolution`` None keeps the input's size, which must then be one of RESOLUTIONS.
    ``fade_width`` (brush radii) of 0 turns the fade off; the border must then already be zero
    where ``need_zero_border`` says the target needs it, as Blender repeats the border pixels
    (texture extension EXTEND).
    """
    vdm = axes.to_blender(vdm, source)
    if resolution is None and vdm.shape[0] not in RESOLUTIONS:
        raise InputError(Words(f"{name}: {vdm.shape[0]}x{vdm.shape[0]} pixels is not a power of two from 128 to "
                               "2048 (the sizes Blender's VDM Brush Baker writes); pass ",
                               hint("resolution", text="N"), " to resample it"))
    vdm = resample(vdm, check_export_resolution(resolution or vdm.shape[0]))
    if check_fade_width(fade_width):
        return vdm * circle_fade(vdm.shape[0], fade_width)[..., None]
    border = border_max(vdm)
    if need_zero_border and border > 0:
        raise InputError(Words(f"{name}: border pixels reach {border:.3g} brush radii, but Blender repeats the "
                               "border (texture extension EXTEND) so it must be exactly zero; drop ",
                               hint("fade_width", 0), " to fade the brush to zero at its inscribed circle"))
    return vdm


def export_brush(source_path, out, resolution: int | None = None, half: bool = False, source: str = "blender",
                 target: str = "blender", flip_x: bool = False, flip_y: bool = False, fade_width: float = 0.1,
                 ply=None, obj=None) -> dict:
    """Reads ``source_path`` (channels of preset ``source``) and exports it with ``export_vdm``."""
    axes.check_preset(source, "in_axes")
    outputs = [check_output_path(p).resolve() for p in (out, ply, obj) if p is not None]  # before reading
    if Path(source_path).resolve() in outputs:
        raise InputError(f"{out}: the input and the outputs must be different files")
    vdm = axes.to_blender(read_exr(source_path), source)
    return export_vdm(vdm, out, resolution, half, target, flip_x, flip_y, fade_width, ply, obj, str(source_path))


def export_vdm(vdm: np.ndarray, out, resolution: int | None = None, half: bool = False, target: str = "blender",
               flip_x: bool = False, flip_y: bool = False, fade_width: float = 0.1, ply=None, obj=None,
               name: str = "brush") -> dict:
    """Writes an (R, R, 3) brush in Blender's channels as ``out`` (and ``ply`` / ``obj`` meshes);
    returns what was written.

    The meshes are the grid of the written brush in Blender's convention whatever ``target`` is:
    one vertex per pixel, brush radii, +Z the normal (what ZBrush makes a brush from).
    """
    axes.check_preset(target)
    check_fade_width(fade_width)
    if resolution is not None:
        check_export_resolution(resolution)
    if target == "3dcoat" and half:
        raise InputError(Words(bare("half"), ": 3D-Coat reads only 32-bit EXRs as vector displacement; drop ",
                               hint("half", True), " for ", hint("axes", "3dcoat")))
    outputs = [check_output_path(p) for p in (out, ply, obj) if p is not None]
    if Path(out).suffix.lower() != ".exr":
        raise InputError(f"{out}: expected an output file name ending in .exr")
    if len({p.resolve() for p in outputs}) < len(outputs):
        raise InputError(f"{out}: the outputs must be different files")
    vdm = prepare(vdm, resolution, "blender", fade_width, need_zero_border=target != "text2vdm", name=name)
    vertices, faces = vdm_to_vertices(vdm), grid_faces(vdm.shape[0])
    # Meshes first: the EXR is the main result and appears last, only when everything else worked.
    if ply is not None:
        write_ply(ply, vertices, faces)
    if obj is not None:
        write_obj(obj, vertices, faces, grid_uvs(vdm.shape[0]))
    write_exr(out, axes.from_blender(vdm, target, flip_x, flip_y), half=half)
    return {"vdm": Path(out), "resolution": vdm.shape[0], "meshes": [Path(p) for p in (ply, obj) if p is not None]}
