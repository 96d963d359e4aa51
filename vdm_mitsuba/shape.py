"""Initial shapes and region masks painted by hand (strokes, softness, lean), as the studio paints
them; vdm_mitsuba.initial reads them from presets and files. After the paper's supplementary,
"Interface Design for Shape Control": the artist draws the VDM that initialises the base mesh.

A shape is a list of strokes as the studio's canvas sends them; each raises the height by its own
strength and softness (what the sliders said when it was drawn), or erases. A mask is a
list of strokes too, on the mask canvas (``painted_region``). The lean shears the volume sideways in
proportion to its height, which is what gives horns, ears and wings their direction. A
``ShapeRequest`` is the whole of what the artist asked the initial shape to be.
"""
import functools
import json
import math
from dataclasses import dataclass

import numpy as np
from scipy.ndimage import gaussian_filter

from .errors import InputError
from .vdm import check_vdm, resample, zero_border

STROKE_KEYS = {"points", "size", "strength", "softness", "erase"}
CANVAS = 256  # canvas pixels per side: the page's drawing and the server's height (brush's [-1, 1]^2)
MAX_STRENGTH = 1.5  # radii: the canvas's strength slider's top, drawn white


@dataclass(frozen=True)
class ShapeRequest:
    """An initial shape as asked for: ``strokes`` (the canvas's, ``strokes_height``) raising the
    ``start`` (zero, spike or a library brush's run id) or the ``upload`` (an EXR VDM / PNG shape
    map in ``axes``' channels, which wins over ``start``), then leaned by ``lean`` (direction in
    degrees from +X, amount; ``lean``)."""

    strokes: tuple = ()
    lean: tuple[float, float] = (0.0, 0.0)
    start: str = "zero"
    upload: str | None = None
    axes: str = "blender"

    @classmethod
    def from_canvas(cls, strokes: str | None, direction: float, amount: float, start: str = "zero",
                    upload: str | None = None, axes: str = "blender") -> "ShapeRequest":
        """The request of the page's controls; ``strokes`` the canvas's JSON text (None: no strokes)."""
        return cls(tuple(parse_strokes(strokes)), (float(direction), float(amount)), start,
                   str(upload) if upload else None, axes)


def parse_strokes(text: str | None) -> list:
    """The canvas's stroke list from its JSON text (None or empty: no strokes)."""
    try:
        strokes = json.loads(text or "[]")
    except json.JSONDecodeError as err:
        raise InputError(f"shape strokes: expected the canvas's JSON list of strokes ({err})") from None
    if not isinstance(strokes, list):
        raise InputError(f"shape strokes: expected a JSON list of strokes, got {type(strokes).__name__}")
    return strokes


def _check_stroke(stroke, index: int) -> None:
    name = f"stroke {index}"
    if not isinstance(stroke, dict) or set(stroke) != STROKE_KEYS:
        raise InputError(f"{name}: expected an object with keys {sorted(STROKE_KEYS)}, got {stroke!r:.80}")
    points = np.asarray(stroke["points"], dtype=np.float64)
    if points.ndim != 2 or points.shape[1] != 2 or len(points) == 0 or not np.isfinite(points).all():
        raise InputError(f"{name}: expected points as a non-empty list of [x, y] canvas fractions")
    for key in ("size", "strength", "softness"):
        value = stroke[key]
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
            raise InputError(f"{name}: {key} {value!r}: expected a non-negative number")
    if not isinstance(stroke["erase"], bool):
        raise InputError(f"{name}: erase {stroke['erase']!r}: expected true or false")


def _coverage(points: np.ndarray, radius: float, size: int) -> np.ndarray:
    """(size, size) 1 where a pixel centre lies within ``radius`` of the polyline ``points``
    (canvas fractions), computed on the stroke's bounding box only."""
    cover = np.zeros((size, size), np.float32)
    low = np.clip(np.floor((points.min(axis=0) - radius) * size).astype(int), 0, size)
    high = np.clip(np.ceil((points.max(axis=0) + radius) * size).astype(int) + 1, 0, size)
    v, u = np.meshgrid((np.arange(low[1], high[1]) + 0.5) / size, (np.arange(low[0], high[0]) + 0.5) / size,
                       indexing="ij")
    pixels = np.stack([u, v], axis=-1)
    near = np.linalg.norm(pixels - points[0], axis=-1) <= radius  # a single click is a dot
    for a, b in zip(points[:-1], points[1:], strict=True):
        ab = b - a
        t = np.clip((pixels - a) @ ab / max(ab @ ab, 1e-12), 0, 1)
        near |= np.linalg.norm(pixels - a - t[..., None] * ab, axis=-1) <= radius
    cover[low[1]:high[1], low[0]:high[0]] = near
    return cover


@functools.lru_cache(maxsize=128)  # the page re-sends every stroke after each one: only the new one is drawn
def _softened(shape_json: str, size: int) -> np.ndarray:
    """(size, size) read-only coverage of the stroke ``shape_json`` ([points, size, softness]) softened."""
    points, width, softness = json.loads(shape_json)
    cover = soften(_coverage(np.asarray(points, np.float64), width / 2, size), softness)
    cover.flags.writeable = False  # shared by later calls
    return cover


def strokes_height(strokes: list, size: int) -> np.ndarray:
    """(size, size) float32 height in brush radii of ``strokes`` painted in order on a canvas
    spanning the brush's [-1, 1]^2 (row 0 at +Y). Each stroke is a dict: ``points`` [[x, y], ...]
    in canvas fractions (x right, y down, 0..1), ``size`` its width in canvas fractions,
    ``strength`` its height in radii, ``softness`` its blur in radii (``soften``), ``erase``. A
    stroke's height is its coverage softened times its strength; painting keeps the higher of it
    and what is there (a stroke over another does not pile up, as paint over paint), erasing
    scales what is there by one minus the softened coverage."""
    height = np.zeros((size, size), np.float32)
    for index, stroke in enumerate(strokes):
        _check_stroke(stroke, index)
        cover = _softened(json.dumps([stroke["points"], stroke["size"], stroke["softness"]]), size)
        if stroke["erase"]:
            height *= 1 - cover
        else:
            height = np.maximum(height, stroke["strength"] * cover)
    return height


def painted_region(strokes: list, size: int = CANVAS) -> np.ndarray:
    """(size, size) float32 region mask in [0, 1] of the mask canvas's ``strokes`` (white = free
    to move; the canvas paints at strength 1): their coverage, softened by each stroke's softness."""
    return np.clip(strokes_height(strokes, size), 0, 1)


def soften(height: np.ndarray, softness: float) -> np.ndarray:
    """``height`` blurred by a Gaussian of ``softness`` brush radii (0: as painted)."""
    if not softness >= 0:
        raise InputError(f"softness {softness!r}: expected a non-negative width in brush radii")
    if softness == 0:
        return height.astype(np.float32)
    sigma = softness * height.shape[0] / 2  # the painting spans two brush radii
    return gaussian_filter(height.astype(np.float32), sigma, mode="constant")


def lean(vdm: np.ndarray, direction: float, amount: float) -> np.ndarray:
    """Copy of ``vdm`` (R, R, 3) sheared sideways: each point moves ``amount`` x its height along
    the brush-plane ``direction`` (degrees counter-clockwise from +X, so 90 leans towards +Y)."""
    angle = np.deg2rad(direction)
    out = vdm.astype(np.float32).copy()
    out[..., 0] += amount * np.cos(angle) * vdm[..., 2]
    out[..., 1] += amount * np.sin(angle) * vdm[..., 2]
    return out


def painted_vdm(height: np.ndarray, resolution: int, direction: float = 0.0, amount: float = 0.0,
                base: np.ndarray | None = None) -> np.ndarray:
    """(R, R, 3) float32 initial VDM in brush radii (Blender's axes): ``base`` (an (R', R', 3) VDM,
    resampled; zero if None) raised by the painted ``height`` (H, H) in radii (``strokes_height``),
    then leaned by (``direction``, ``amount``), with a zero border."""
    raised = np.repeat(np.asarray(height, np.float32)[..., None], 3, axis=-1)
    vdm = resample(raised, resolution)
    vdm[..., :2] = 0
    if base is not None:
        vdm = vdm + resample(check_vdm(base, "base shape"), resolution)
    return zero_border(lean(vdm, direction, amount))
