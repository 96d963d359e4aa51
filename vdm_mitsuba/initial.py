"""Initial shapes and region masks from presets and files (paper section 3.1): zero, spike, an EXR VDM
or a PNG shape map, and a grey PNG mask; vdm_mitsuba.shape paints them by hand.

Initial VDMs follow the paper's convention: values in [0, 1], where 1 moves a vertex by half
the mesh's edge length (one brush radius) along that positive axis.
"""
from pathlib import Path

import numpy as np

from .errors import InputError
from .exchange.images import read_exr, read_png
from .vdm import check_vdm, pixel_positions, resample, zero_border

SPIKE_HEIGHT = 0.8  # radii along +Z; the authors scale their shape maps by 0.8
SPIKE_RADIUS = 0.3  # base radius in radii: leaves room inside the unit disk for growth
SPIKE_SHARPNESS = 2.0  # profile exponent: 1 is a cone, larger is a thinner spike


def zero_vdm(resolution: int) -> np.ndarray:
    """(R, R, 3) zeros: the flat plane, the paper's default."""
    return np.zeros((resolution, resolution, 3), np.float32)


def spike_vdm(resolution: int, height: float = SPIKE_HEIGHT, radius: float = SPIKE_RADIUS,
              sharpness: float = SPIKE_SHARPNESS) -> np.ndarray:
    """(R, R, 3) one central spike along +Z: z = height * (1 - r / radius)^sharpness for r < radius.

    Seeds protruding structures (horns, ears): it tilts the Laplacian's smoothing towards growth.
    """
    r = np.linalg.norm(pixel_positions(resolution), axis=-1)
    vdm = zero_vdm(resolution)
    vdm[..., 2] = height * np.clip(1 - r / radius, 0, None) ** sharpness
    return vdm


# The authors' shape maps add 0.8 x value / 255 to their vertex (x, y, z), y their normal (SPEC section 2).
TEXT2VDM_SHAPE_SCALE = 0.8


def load_initial_vdm(path, resolution: int, axes: str = "blender") -> np.ndarray:
    """(R, R, 3) a user VDM: an EXR (brush radii, as written) or a PNG shape map, resampled.

    ``axes`` names the file's channels. ``blender``: EXR as Blender reads it; PNG values in [0, 1]
    (the paper's convention), R = X, G = Y, B = normal, full strength. ``text2vdm``: the authors'
    files: their EXRs (normal in G, see vdm_mitsuba.axes) and their shape maps, which their code
    reads with OpenCV as B, G, R and scales by 0.8, so X = -0.8 B, Y = 0.8 R, normal = 0.8 G.
    """
    from .axes import check_preset, to_blender

    path = Path(path)
    check_preset(axes, "init_axes")
    if path.suffix.lower() == ".exr":
        vdm = read_exr(path)
    elif path.suffix.lower() == ".png":
        pixels = read_png(path)
        if pixels.ndim != 3 or pixels.shape[2] not in (3, 4):
            raise InputError(f"{path}: expected an RGB shape map (R = X, G = Y, B = normal), got shape {pixels.shape}")
        vdm = check_vdm(pixels, str(path))
        if axes == "text2vdm":  # (x, y, z) of their vertex = 0.8 (B, G, R) of the file
            vdm = TEXT2VDM_SHAPE_SCALE * vdm[..., ::-1]
    else:
        raise InputError(f"{path}: expected an .exr VDM or a .png shape map")
    return zero_border(resample(to_blender(vdm, axes), resolution))


def initial_vdm(init: str, resolution: int, axes: str = "blender") -> np.ndarray:
    """The initial VDM named by ``init``: 'zero', 'spike' or a file path in ``axes``' channels."""
    if init == "zero":
        return zero_vdm(resolution)
    if init == "spike":
        return spike_vdm(resolution)
    return load_initial_vdm(init, resolution, axes)


def initial_shape(init="zero", resolution: int = 512, axes: str = "blender", height: np.ndarray | None = None,
                  direction: float = 0.0, amount: float = 0.0) -> np.ndarray:
    """(R, R, 3) float32 the initial VDM of a run (the ``init`` a run reads, or what a page paints).

    init      : 'zero', 'spike', an EXR VDM / PNG shape map path in ``axes``' channels (as
                ``--init``), or an (H, W, 3) VDM array in brush radii (e.g. a finished brush's).
    height    : (H, H) painted height in brush radii added along +Z (vdm_mitsuba.shape.strokes_height),
                or None; with it or a lean, the sum is leaned by (``direction`` degrees
                counter-clockwise from +X, ``amount`` x height) and its border zeroed.
    """
    from .axes import check_preset
    from .shape import painted_vdm

    check_preset(axes)  # named as this function takes it (a run's is init_axes)
    base = check_vdm(init, "init") if isinstance(init, np.ndarray) else initial_vdm(init, resolution, axes)
    if height is None and amount == 0 and base.shape[0] == resolution:
        return base
    if height is None:
        height = np.zeros((resolution, resolution), np.float32)
    return painted_vdm(height, resolution, direction, amount, base)


def load_mask(path, resolution: int) -> np.ndarray:
    """(R, R) float32 region mask in [0, 1] from a grey PNG (white = free to move), resampled.

    The image must be square like the grid, so the mask is not stretched.
    """
    return region_mask(read_png(path), resolution, str(path))


def region_mask(mask, resolution: int, name: str = "mask") -> np.ndarray:
    """(R, R) float32 region mask in [0, 1] (white = free to move) of ``mask``: a grey PNG path
    (as ``--mask``) or an (H, W) / (H, W, 3 or 4) image array in [0, 1] (its colour's mean), resampled;
    a painted one is an (H, W) array (the studio's mask canvas: vdm_mitsuba.shape.painted_region).

    The image must be square like the grid, so the mask is not stretched, and not black
    everywhere inside its border.
    """
    if not isinstance(mask, np.ndarray):
        return load_mask(mask, resolution)
    pixels = np.asarray(mask, np.float32)
    if pixels.ndim == 3:
        pixels = pixels[..., :3].mean(axis=-1)
    if pixels.ndim != 2 or pixels.shape[0] != pixels.shape[1]:
        size = "x".join(map(str, pixels.shape[1::-1])) if pixels.ndim >= 2 else str(pixels.shape)
        raise InputError(f"{name}: expected a square mask like the VDM grid, got {size}")
    grey = np.repeat(pixels[..., None], 3, axis=-1)
    mask = resample(grey, resolution)[..., 0].clip(0, 1)
    if not (mask[1:-1, 1:-1] > 0).any():
        raise InputError(f"{name}: the mask is black everywhere inside the border, so nothing could move; "
                         "expected white where the brush may change")
    return mask
