"""The VDM convention: an (H, W, 3) float32 array in Blender's brush space (SPEC section 3).

Channel R moves along brush X (image right), G along brush Y (image up), B along the surface
normal; values are in brush radii. The image spans [-1, 1]^2, row 0 is the +Y edge, column 0
the -X edge, and pixel (i, j) sits at x = -1 + (2j + 1)/W, y = 1 - (2i + 1)/H.
"""
import numpy as np

from .errors import InputError

MIN_RESOLUTION = 8


def check_vdm(vdm: np.ndarray, name: str = "VDM") -> np.ndarray:
    """``vdm`` as a float32 (R, R, 3) array; RGBA drops alpha. Raises InputError naming ``name``."""
    vdm = np.asarray(vdm)
    if vdm.ndim != 3 or vdm.shape[2] not in (3, 4):
        raise InputError(f"{name}: expected an image with 3 or 4 channels, got shape {vdm.shape}")
    if vdm.shape[0] != vdm.shape[1]:
        raise InputError(f"{name}: expected a square image, got {vdm.shape[1]}x{vdm.shape[0]}")
    if vdm.shape[0] < MIN_RESOLUTION:
        raise InputError(f"{name}: expected at least {MIN_RESOLUTION}x{MIN_RESOLUTION} pixels, got {vdm.shape[0]}")
    vdm = vdm[..., :3].astype(np.float32)
    bad = ~np.isfinite(vdm)
    if bad.any():
        raise InputError(f"{name}: expected finite displacements, found {int(bad.sum())} NaN/Inf values")
    return vdm


def pixel_positions(resolution: int) -> np.ndarray:
    """(R, R, 2) brush-plane (x, y) of each pixel centre, in radii."""
    c = (2 * np.arange(resolution) + 1) / resolution
    y, x = np.meshgrid(1 - c, -1 + c, indexing="ij")
    return np.stack([x, y], axis=-1)


def sample(vdm: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """Blender's lookup: bilinear at brush-plane points ``xy`` (..., 2), edges extended -> (..., 3)."""
    h, w = vdm.shape[:2]
    col = np.clip((xy[..., 0] + 1) * w / 2 - 0.5, 0, w - 1)
    row = np.clip((1 - xy[..., 1]) * h / 2 - 0.5, 0, h - 1)
    c0 = np.minimum(col.astype(int), w - 2)
    r0 = np.minimum(row.astype(int), h - 2)
    fc, fr = (col - c0)[..., None], (row - r0)[..., None]
    top = vdm[r0, c0] * (1 - fc) + vdm[r0, c0 + 1] * fc
    bottom = vdm[r0 + 1, c0] * (1 - fc) + vdm[r0 + 1, c0 + 1] * fc
    return (top * (1 - fr) + bottom * fr).astype(np.float32)


def resample(vdm: np.ndarray, resolution: int) -> np.ndarray:
    """``vdm`` resampled to (resolution, resolution, 3) as Blender would read it at those pixels."""
    if vdm.shape[0] == resolution:
        return vdm.astype(np.float32)
    return sample(vdm, pixel_positions(resolution))


def at_radius(vdm: np.ndarray, scale: float, resolution: int) -> np.ndarray:
    """(resolution, resolution, 3) the brush ``vdm`` as a brush ``scale`` x its radius would hold
    it: the same displacement in the larger brush's units, the host at rest (Blender's extended
    border) where ``vdm`` ends."""
    return sample(vdm, scale * pixel_positions(resolution)) / np.float32(scale)


def border_pixels(vdm: np.ndarray) -> np.ndarray:
    """(4R, 3) the outer ring of an (R, R, 3) VDM (corners twice): what Blender extends outwards."""
    return np.concatenate([vdm[0], vdm[-1], vdm[:, 0], vdm[:, -1]])


def zero_border(vdm: np.ndarray) -> np.ndarray:
    """Copy of ``vdm`` whose outer ring of pixels is exactly zero (Blender extends edge pixels)."""
    out = vdm.copy()
    out[0], out[-1], out[:, 0], out[:, -1] = 0, 0, 0, 0
    return out
