"""Shaded, uniform-albedo renders of a mesh (VTK off-screen through pyvista), contact sheets, turntables.

The paper scores brushes by CLIP on shaded uniform-albedo renders from 12 views (section 4);
its views are not given, so ``orbit_cameras`` spaces 12 azimuths 30 degrees apart at 30 degrees
elevation, 2.8 radii away with a 45 degree field of view: the training cameras (SPEC section 1)
at the middle of their elevation range.

Headless machines: VTK 9.7's wheel tries X first; with no display we ask it for its EGL window,
which renders through Mesa's llvmpipe (Debian's libegl1, libegl-mesa0 and libgl1-mesa-dri,
installed by scripts/setup.sh).
"""
import importlib.util
import os
from typing import NamedTuple

import numpy as np

from .errors import InputError
from .exchange.atomic import atomic_path


def can_render() -> bool:
    """Whether VTK is here to render previews: the Blender extension carries none (its runs write
    their brushes and TOMLs, and Blender draws its own thumbnails)."""
    return importlib.util.find_spec("pyvista") is not None


def check_counts(**counts) -> None:
    """A one-line InputError naming the first of ``counts`` (views, columns, size, frames of
    renders: keyword=value) that is not a positive integer."""
    for name, value in counts.items():
        if not (isinstance(value, int) and value >= 1):
            raise InputError.bad_value(name, value, "a positive integer")


def _use_egl_without_display():
    if not os.environ.get("DISPLAY") and not os.environ.get("WAYLAND_DISPLAY"):
        os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")


def orbit_cameras(n_views: int, distance: float = 2.8, elevation: float = 30.0, center=(0, 0, 0),
                  frame=None) -> np.ndarray:
    """(N, 3) camera positions around ``center``: azimuths 360/N degrees apart from the -Y side.

    ``frame`` rows are (X, Y, up), the identity by default: the orbit lies in the X-Y plane
    raised by ``elevation`` degrees towards ``up``. Azimuth 0 looks along +Y, so brush +X is
    screen-right there.
    """
    frame = np.eye(3) if frame is None else np.asarray(frame, float)
    az = np.deg2rad(-90 + 360 * np.arange(n_views) / n_views)
    el = np.deg2rad(elevation)
    local = np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.full_like(az, np.sin(el))], axis=1)
    return np.asarray(center, float) + distance * local @ frame


class Sheet(NamedTuple):
    """A preview's contact sheet: views around the brush (12, as the paper scores), columns, pixels
    per view, and a turntable's frames."""

    views: int = 12
    columns: int = 4
    size: int = 256
    frames: int = 36


SHEET = Sheet()


def shaded_views(vertices: np.ndarray, faces: np.ndarray, n_views: int = SHEET.views, size: int = SHEET.size,
                 center=(0, 0, 0), frame=None, distance: float = 2.8, elevation: float = 30.0, fov: float = 45.0,
                 albedo: float = 0.8, background: float = 1.0) -> np.ndarray:
    """(N, size, size, 3) float32 renders in [0, 1] of the mesh ((V, 3) vertices, (F, 3) faces).

    One grey albedo, smooth shading, no specular, VTK's default light kit; cameras from
    ``orbit_cameras`` looking at ``center`` with ``frame``'s third row up.
    """
    _use_egl_without_display()
    import pyvista as pv

    up = (0.0, 0.0, 1.0) if frame is None else tuple(np.asarray(frame, float)[2])
    mesh = pv.PolyData(np.asarray(vertices, np.float32),
                       np.hstack([np.full((len(faces), 1), 3), faces]).astype(np.int64))
    plotter = pv.Plotter(off_screen=True, window_size=(size, size))
    try:
        plotter.set_background([background] * 3)
        plotter.add_mesh(mesh, color=[albedo] * 3, smooth_shading=True, specular=0.0)
        images = []
        for position in orbit_cameras(n_views, distance, elevation, center, frame):
            # camera_position (not camera.position) also stops pyvista resetting it on first render
            plotter.camera_position = [tuple(position), tuple(np.asarray(center, float)), up]
            plotter.camera.view_angle = fov
            plotter.reset_camera_clipping_range()
            plotter.render()  # screenshot() alone returns the first frame again
            images.append(plotter.screenshot(return_img=True)[..., :3])
    finally:
        plotter.close()
    return (np.stack(images) / 255.0).astype(np.float32)


def contact_sheet(images: np.ndarray, columns: int) -> np.ndarray:
    """(rows H, columns W, 3) grid of (N, H, W, 3) images, row by row; empty cells are white."""
    n, h, w, c = images.shape
    rows = -(-n // columns)
    sheet = np.ones((rows * h, columns * w, c), images.dtype)
    for k, image in enumerate(images):
        sheet[(k // columns) * h:(k // columns + 1) * h, (k % columns) * w:(k % columns + 1) * w] = image
    return sheet


def write_gif(path, images: np.ndarray, fps: float = 12.0):
    """Writes (N, H, W, 3) images in [0, 1] as a looping GIF (Pillow), atomically."""
    from PIL import Image

    frames = [Image.fromarray((np.clip(im, 0, 1) * 255 + 0.5).astype(np.uint8)) for im in images]
    with atomic_path(path) as tmp:
        frames[0].save(tmp, format="GIF", save_all=True, append_images=frames[1:], duration=round(1000 / fps), loop=0)


def shaded_renders(vdm: np.ndarray, views: int, size: int) -> np.ndarray:
    """(views, size, size, 3) shaded uniform-albedo renders of an (R, R, 3) VDM's grid mesh."""
    from .grid import grid_faces, vdm_to_vertices

    return shaded_views(vdm_to_vertices(vdm), grid_faces(vdm.shape[0]), views, size)
