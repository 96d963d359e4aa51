"""Writes docs/harvest_steps.png and docs/harvest_contact_sheet.png: every detail of a sculpt harvested.

    python scripts/make_harvest_figures.py

The sculpt is scripts/bench_harvest.py's: four VDMs dabbed with ``stamp`` on the cap of an
icosphere of radius 3 radii. harvest_steps.png shows, from one camera above the cap: the sculpt,
and the regions of the brushes ``harvest`` found without the base (the surface within each
brush's radius of its centre). harvest_contact_sheet.png is the contact sheet the command writes
into its folder (one shaded view of each brush, numbered by size).
"""
import shutil
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
from bench_harvest import dabs
from bench_pick import cap

import vdm_mitsuba as vm
from vdm_mitsuba.exchange.images import write_png
from vdm_mitsuba.exchange.meshes import write_ply
from vdm_mitsuba.preview import contact_sheet, shaded_views
from vdm_mitsuba.stamp import Dab, stamp

DOCS = Path(__file__).resolve().parent.parent / "docs"
SIZE = 384


def main() -> int:
    rest, faces = cap()
    sculpt = rest
    for _, vdm, at, radius in dabs():
        sculpt, _ = stamp(sculpt, faces, vdm, [Dab(at, radius)])
    with tempfile.TemporaryDirectory() as folder:
        folder = Path(folder)
        write_ply(folder / "cap.ply", sculpt, faces)
        harvested = vm.harvest(folder / "cap.ply", resolution=128, out=folder / "brushes", say=print)
        shutil.copy(folder / "brushes" / "contact_sheet.png", DOCS / "harvest_contact_sheet.png")
    inside = np.zeros(len(sculpt), bool)
    for h in harvested:
        inside |= np.linalg.norm(sculpt - h.detail.at, axis=1) < h.detail.radius
    found = faces[inside[faces].all(axis=1)]
    views = [shaded_views(sculpt, mesh_faces, 1, SIZE, center=(0, 0, -0.8), distance=5.5, elevation=60.0)[0]
             for mesh_faces in (faces, found)]
    write_png(DOCS / "harvest_steps.png", contact_sheet(np.stack(views), 2))
    print(f"wrote {DOCS / 'harvest_steps.png'} and {DOCS / 'harvest_contact_sheet.png'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
