"""Writes docs/pick_steps.png and docs/pick_preview.png: a brush picked off a curved sculpt.

    python scripts/make_pick_figures.py

The sculpt is scripts/bench_pick.py's: the ear of scenes/ear.ply dabbed with ``stamp`` at radius
1, top view, 20 degrees down the cap of an icosphere of radius 3 radii. pick_steps.png shows,
from one camera above the dab: the sculpt, the region pick takes (the piece inside the ring of
vertices at rest at distance 1), the host at rest under it (here the cap before the dab; pick
estimates it from the band around the region), and the picked brush on its plane. The preview
is the one ``vdm-mitsuba pick`` writes beside the brush.
"""
import shutil
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_pick import DOWN, SPHERE, cap
from make_scenes import ear

import vdm_mitsuba as vm
from vdm_mitsuba.exchange.images import write_png
from vdm_mitsuba.exchange.meshes import write_ply
from vdm_mitsuba.preview import contact_sheet, shaded_views
from vdm_mitsuba.stamp import Dab, stamp

DOCS = Path(__file__).resolve().parent.parent / "docs"
SIZE = 384


def main() -> int:
    rest, faces = cap()
    at = np.array([SPHERE * np.sin(DOWN), 0.0, SPHERE * np.cos(DOWN) - SPHERE])
    sculpt, frames = stamp(rest, faces, ear(256), [Dab(tuple(at), 1.0)])
    frame = frames[0]
    inside = np.linalg.norm(rest - at, axis=1) < 1
    region = faces[inside[faces].any(axis=1)]
    with tempfile.TemporaryDirectory() as folder:
        write_ply(Path(folder) / "sculpt.ply", sculpt, faces)
        brush = vm.pick(str(Path(folder) / "sculpt.ply"), at=at, radius=1.0, resolution=256,
                        out=Path(folder) / "ear.exr")
        shutil.copy(Path(folder) / "ear.png", DOCS / "pick_preview.png")
    around = dict(n_views=1, size=SIZE, center=at, frame=frame, distance=3.2, elevation=40.0)
    views = [shaded_views(sculpt, faces, **around), shaded_views(sculpt, region, **around),
             shaded_views(rest, faces, **around),
             shaded_views(*brush.mesh(), n_views=1, size=SIZE, distance=3.2, elevation=40.0)]
    write_png(DOCS / "pick_steps.png", contact_sheet(np.concatenate(views), 4))
    print(f"wrote {DOCS / 'pick_steps.png'} and {DOCS / 'pick_preview.png'}; {brush.info['frame']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
