"""Writes the initial shapes and region masks of the paper suite's base-mesh categories (scenes/suite/).

    python scripts/make_suite_scenes.py [--preview docs/suite_bases.png]

The paper's geometric-structure prompts name a base mesh a-f (supplementary table) but its
figure of them is not available, so these are designed to fit the prompts of each category.
Heights follow the paper's convention (brush radii, 1 = half the grid's edge); every mask
holds the whole initial shape with room to grow, and falls from white to black over 0.06 radii.

  a  low round dome, round mask         lip, spine, monster mouth/eye, skeleton hand, shells
  b  tall narrow ridge along Y, leaning  dragon/angel wing, devil's ear; elongated mask
  c  fin: a thin ridge along X, highest  dorsal fin; mask a flat ellipse along X
     towards -X and swept back to +X
  d  the default spike (initial.spike_vdm; --init spike), round mask    horns, tentacle
  e  broad low patch, wide oval mask     pauldron, beard
  f  ear-like lobe leaning over to +X    human ear; oval mask
     (a smaller scenes/ear.ply)

Files: {a,b,c,e,f}_init.exr (128x128, half float; d uses --init spike) and {a..f}_mask.png
(128x128 grey). The loop resamples both to the grid's resolution.
"""
import argparse
from pathlib import Path

import numpy as np

# Builds the suite's initial shapes and masks from the VDM convention's own helpers.
from vdm_mitsuba.exchange.images import write_exr, write_png
from vdm_mitsuba.vdm import pixel_positions, zero_border

SUITE = Path(__file__).resolve().parent.parent / "scenes" / "suite"
RESOLUTION = 128
EDGE = 0.06  # radii over which a mask falls from 1 to 0


def _xy(resolution: int = RESOLUTION):
    return np.moveaxis(pixel_positions(resolution), -1, 0)


def _vdm(x=None, y=None, z=None) -> np.ndarray:
    parts = [np.zeros((RESOLUTION, RESOLUTION)) if c is None else c for c in (x, y, z)]
    return zero_border(np.stack(parts, axis=-1).astype(np.float32))


def ellipse_mask(ax: float, ay: float, cx: float = 0.0, cy: float = 0.0) -> np.ndarray:
    """(R, R) 1 inside the ellipse with semi-axes (ax, ay) about (cx, cy), 0 outside, a smooth edge."""
    x, y = _xy()
    r = np.sqrt(((x - cx) / ax) ** 2 + ((y - cy) / ay) ** 2)  # 1 on the ellipse
    t = np.clip((1 - r) * min(ax, ay) / EDGE, 0, 1)
    return (t * t * (3 - 2 * t)).astype(np.float32)


def _bell(u: np.ndarray) -> np.ndarray:
    """(1 - u^2)^2 on |u| < 1, 0 outside: a smooth bump of unit height."""
    return np.clip(1 - u * u, 0, None) ** 2


def dome():
    x, y = _xy()
    return _vdm(z=0.25 * _bell(np.hypot(x, y) / 0.6))


def wing_ridge():
    x, y = _xy()
    ridge = np.exp(-(x / 0.12) ** 2) * _bell(y / 0.7) ** 0.5
    return _vdm(x=0.15 * ridge ** 2, z=0.5 * ridge)  # its top leans towards +X


def fin():
    x, y = _xy()
    along = np.clip((x + 0.6) / 0.4, 0, None) * np.exp(-np.clip(x + 0.2, 0, None) / 0.25)  # steep front, long back
    height = 0.45 * along * (x < 0.6) * np.exp(-(y / 0.08) ** 2)
    return _vdm(x=0.6 * height ** 2, z=height)


def patch():
    x, y = _xy()
    return _vdm(z=0.3 * _bell(np.hypot(x / 0.7, y / 0.55)) ** 0.6)


def lobe():
    x, y = _xy()
    shape = np.exp(-((x + 0.1) / 0.22) ** 2 - (y / 0.36) ** 2)
    return _vdm(x=0.3 * shape ** 2, z=0.55 * shape - 0.08 * shape ** 4)


INITS = {"a": dome, "b": wing_ridge, "c": fin, "e": patch, "f": lobe}
MASKS = {"a": (0.8, 0.8), "b": (0.4, 0.85), "c": (0.85, 0.3), "d": (0.55, 0.55), "e": (0.9, 0.75),
         "f": (0.5, 0.65, 0.05, 0.0)}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preview", type=Path, help="also write a picture of each category: shaded view and mask")
    args = parser.parse_args(argv)
    SUITE.mkdir(parents=True, exist_ok=True)
    for name, make in INITS.items():
        write_exr(SUITE / f"{name}_init.exr", make(), half=True)
    for name, axes in MASKS.items():
        write_png(SUITE / f"{name}_mask.png", ellipse_mask(*axes))
    if args.preview:
        from vdm_mitsuba.initial import spike_vdm
        from vdm_mitsuba.preview import contact_sheet, shaded_renders

        tiles = []  # per category: the initial shape seen from 30 degrees round the -Y side, then its mask
        for name in "abcdef":
            vdm = spike_vdm(RESOLUTION) if name == "d" else INITS[name]()
            tiles += [shaded_renders(vdm, 12, RESOLUTION)[1], np.repeat(ellipse_mask(*MASKS[name])[..., None], 3, -1)]
        write_png(args.preview, contact_sheet(np.stack(tiles), 4))
    print("wrote", *sorted(p.name for p in SUITE.iterdir()))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
