"""Initial shapes and region masks painted by hand (the paper's supplementary, "Interface Design
for Shape Control": the artist draws the VDM that initialises the base mesh).

A painting is an RGBA layer (H, W, 4) uint8 as an image editor returns it: where it is opaque,
its brightness is the height, so white paints full strength and grey less; an erased pixel is
transparent and adds nothing. The lean shears the volume sideways in proportion to its height,
which is what gives horns, ears and wings their direction.
"""
import numpy as np
from scipy.ndimage import gaussian_filter

from .errors import InputError
from .vdm import check_vdm, resample, zero_border


def _check_layer(layer: np.ndarray, name: str) -> np.ndarray:
    layer = np.asarray(layer)
    if layer.ndim != 3 or layer.shape[2] != 4:
        raise InputError(f"{name}: expected an RGBA painting (H, W, 4), got shape {layer.shape}")
    if layer.shape[0] != layer.shape[1]:
        raise InputError(f"{name}: expected a square painting like the VDM grid, got {layer.shape[1]}x{layer.shape[0]}")
    return layer


def painted_height(layer: np.ndarray) -> np.ndarray:
    """(H, W) float32 in [0, 1]: coverage (alpha) times brightness (mean of R, G, B) of a layer."""
    layer = _check_layer(layer, "shape painting").astype(np.float32) / 255
    return (layer[..., 3] * layer[..., :3].mean(axis=-1)).astype(np.float32)


def painted_mask(layer: np.ndarray) -> np.ndarray:
    """(H, W) float32 region mask: 1 where anything is painted (free to move), 0 elsewhere."""
    return (_check_layer(layer, "mask painting")[..., 3] > 0).astype(np.float32)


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


def painted_vdm(height: np.ndarray, resolution: int, strength: float = 0.5, softness: float = 0.0,
                direction: float = 0.0, amount: float = 0.0, base: np.ndarray | None = None) -> np.ndarray:
    """(R, R, 3) float32 initial VDM in brush radii (Blender's axes): ``base`` (an (R', R', 3) VDM,
    resampled; zero if None) raised by the painted ``height`` (H, H) in [0, 1] times ``strength``
    radii after ``soften``, then leaned by (``direction``, ``amount``), with a zero border."""
    if not (np.isfinite(strength) and strength >= 0):
        raise InputError(f"strength {strength!r}: expected a non-negative height in brush radii")
    raised = np.repeat(soften(height, softness)[..., None] * strength, 3, axis=-1)
    vdm = resample(raised, resolution)
    vdm[..., :2] = 0
    if base is not None:
        vdm = vdm + resample(check_vdm(base, "base shape"), resolution)
    return zero_border(lean(vdm, direction, amount))
