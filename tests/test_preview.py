"""``preview``: off-screen shaded renders (VTK through EGL on a machine without a display)."""
import os
import subprocess
import sys

import numpy as np
from PIL import Image
from shapes import leaning_bump

from vdm_mitsuba.exchange.images import write_exr
from vdm_mitsuba.grid import grid_faces, vdm_to_vertices
from vdm_mitsuba.preview import contact_sheet, orbit_cameras, shaded_views


def bump_at(x0):
    """An upright bump of radius 0.32 at x = ``x0`` (shapes.leaning_bump, no lean)."""
    return leaning_bump(64, lean=0.0, twist=0.0, height=0.6, radius=0.1 ** 0.5, center=x0)


def test_cameras_orbit_at_the_training_radius_and_elevation():
    cams = orbit_cameras(12)
    np.testing.assert_allclose(np.linalg.norm(cams, axis=1), 2.8)
    np.testing.assert_allclose(cams[:, 2], 2.8 * np.sin(np.deg2rad(30)))
    np.testing.assert_allclose(cams[0], [0, -2.8 * np.cos(np.deg2rad(30)), 1.4], atol=1e-12)


def test_views_show_the_mesh_where_it_is():
    """Seen from the first camera (on the -Y side, up +Z), a bump at brush +X is right of centre."""
    vdm = bump_at(0.5)
    images = shaded_views(vdm_to_vertices(vdm), grid_faces(64), n_views=4, size=96)
    assert images.shape == (4, 96, 96, 3) and images.dtype == np.float32
    assert 0 <= images.min() and images.max() <= 1
    assert (images[:, 0, 0] == 1).all()  # white background in the corner
    flat = shaded_views(vdm_to_vertices(np.zeros_like(vdm)), grid_faces(64), n_views=1, size=96)[0]
    changed = np.abs(images[0] - flat).sum(-1) > 0.05
    columns = np.nonzero(changed.any(axis=0))[0]
    assert columns.mean() > 48 + 10
    assert not np.allclose(images[0], images[2])  # the views differ


def test_contact_sheet_places_views_row_by_row():
    images = np.stack([np.full((2, 3, 3), k, np.float32) for k in range(5)])
    sheet = contact_sheet(images, 2)
    assert sheet.shape == (6, 6, 3)
    assert sheet[0, 3, 0] == 1 and sheet[2, 0, 0] == 2 and sheet[4, 0, 0] == 4 and sheet[4, 3, 0] == 1


def test_cli_writes_a_sheet_and_a_turntable_without_a_display(tmp_path):
    write_exr(tmp_path / "brush.exr", bump_at(0.0))
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY", "VTK_DEFAULT_OPENGL_WINDOW")}
    done = subprocess.run([sys.executable, "-m", "vdm_mitsuba.cli", "preview", str(tmp_path / "brush.exr"),
                           "--out", str(tmp_path / "sheet.png"), "--size", "64",
                               "--turntable", str(tmp_path / "turn.gif"),
                           "--frames", "6"], capture_output=True, text=True, env=env, timeout=120)
    assert done.returncode == 0, done.stderr
    assert "X server" not in done.stderr
    assert Image.open(tmp_path / "sheet.png").size == (4 * 64, 3 * 64)
    assert Image.open(tmp_path / "turn.gif").n_frames == 6
