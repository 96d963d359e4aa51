"""``Brush``: a VDM with the settings that made it, and what can be done with it.

    brush = vm.Brush.load("horn.exr")
    sheet = brush.preview("horn.png")           # (H, W, 3) contact sheet, also written
    vertices, faces = brush.stamp(on="sphere", at=[(0, 0, 1)], radius=0.5)
    figures = brush.evaluate()                  # the ``eval`` figures as a dict
"""
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import axes as axis_presets
from .config import RunConfig
from .errors import InputError, WriteFailed
from .evaluation import SIZE, VIEWS
from .exchange.atomic import atomic_path, check_output_path
from .exchange.images import read_exr, write_exr
from .naming import config_path
from .preview import SHEET, check_counts
from .vdm import check_vdm

# What a run reports that its TOML keeps in [result]: the skipped (non-finite) steps, and torch's
# thread count, which a run of the TOML uses again (vdm_mitsuba.runs.folder.torch_threads).
RESULT_KEYS = ("skipped_steps", "threads")


@dataclass
class Brush:
    """A VDM brush.

    vdm    : (R, R, 3) float32 displacements in brush radii, Blender's convention (R = brush X,
             G = brush Y, B = the surface normal; row 0 the brush's +Y edge).
    config : the resolved settings of the run that made it (what OUT.toml holds), or None.
    path   : the EXR it was loaded from or saved to, or None.
    info   : facts of the run: ``iteration``, ``skipped_steps`` (non-finite gradients), ``threads``
             (torch's), for a fit its ``distance`` to the target, etc.; RESULT_KEYS are saved in
             the TOML's [result].
    """

    vdm: np.ndarray
    config: RunConfig | None = None
    path: Path | None = None
    info: dict = field(default_factory=dict)

    def __post_init__(self):
        self.vdm = check_vdm(self.vdm, "Brush.vdm")

    def __repr__(self) -> str:
        """What a console shows (not the million numbers of ``vdm``): size, height, origin."""
        made = f"prompt {self.prompt!r}" if self.prompt else "fit" if self.config is not None and \
            self.config.fit is not None else "no run config"
        where = f", {self.path}" if self.path is not None else ""
        return f"Brush({self.resolution}x{self.resolution} px, height up to {self.vdm[..., 2].max():.3g} radii, " \
               f"{made}{where})"

    @property
    def resolution(self) -> int:
        return self.vdm.shape[0]

    @property
    def prompt(self) -> str | None:
        """The text prompt that made it, if it was generated."""
        guidance = self.config.guidance if self.config is not None else None
        return guidance.prompt if guidance is not None else None

    @classmethod
    def load(cls, path, axes: str = "blender") -> "Brush":
        """Reads a brush EXR (half or float32) whose channels follow preset ``axes`` (``blender``,
        ``text2vdm`` for the authors' released EXRs, ``3dcoat``), and the TOML beside it, if any."""
        path = Path(path)
        axis_presets.check_preset(axes)
        vdm = axis_presets.to_blender(read_exr(path), axes)
        settings = config_path(path)
        config = RunConfig.load(settings) if settings.is_file() else None
        return cls(vdm, config, path)

    def save(self, path, half: bool = False) -> Path:
        """Writes PATH.exr (float32, or half) and its settings as PATH.toml beside it, each atomically;
        the brush first, so no TOML names a brush that is not there: one the brush could not be
        written beside is removed (WriteFailed is raised on), as is a stale PATH.toml of another
        brush when this one has no settings."""
        path = check_output_path(path)
        if path.suffix.lower() != ".exr":
            raise InputError(f"{path}: expected a file name ending in .exr")
        settings = path.with_suffix(".toml")
        write_exr(path, self.vdm, half=half)
        try:
            if self.config is None:
                settings.unlink(missing_ok=True)
            else:
                result = {key: self.info[key] for key in RESULT_KEYS if key in self.info}
                with atomic_path(settings) as tmp:
                    tmp.write_text(self.config.to_toml(result))
        except WriteFailed:
            settings.unlink(missing_ok=True)  # another brush's: the one written has none now
            raise
        self.path = path
        return path

    def mesh(self) -> tuple[np.ndarray, np.ndarray]:
        """The displaced grid: vertices (R*R, 3) float32 in brush radii (+Z the normal), faces (F, 3)."""
        from .grid import grid_faces, vdm_to_vertices

        return vdm_to_vertices(self.vdm), grid_faces(self.resolution)

    def preview(self, path=None, views: int = SHEET.views, columns: int = SHEET.columns, size: int = SHEET.size,
                turntable=None, frames: int = SHEET.frames) -> np.ndarray:
        """(H, W, 3) float contact sheet of ``views`` shaded renders around the brush; written as
        PNG ``path`` when given, and a GIF ``turntable`` of ``frames`` views all the way round."""
        from .exchange.images import write_png
        from .preview import contact_sheet, shaded_views, write_gif

        check_counts(views=views, columns=columns, size=size, frames=frames)
        _check_suffix(path, ".png", "a PNG file name")
        _check_suffix(turntable, ".gif", "a GIF file name")
        vertices, faces = self.mesh()
        if turntable is not None:
            write_gif(turntable, shaded_views(vertices, faces, frames, size))
        sheet = contact_sheet(shaded_views(vertices, faces, views, size), columns)
        if path is not None:
            write_png(path, sheet)
        return sheet

    def stamp(self, on="plane", at=((0.0, 0.0, 0.0),), radius: float = 1.0, strength: float = 1.0,
              angle: float = 0.0, view="top", out=None, png=None, up_axis: str = "Z") -> tuple[np.ndarray, np.ndarray]:
        """Sculpts one Blender VDM dab per point of ``at`` onto a mesh; returns (vertices, faces).

        on     : 'plane' (256x256 over [-1.5, 1.5]^2), 'sphere' (unit icosphere), a PLY/OBJ path,
                 or a (vertices (V, 3), faces (F, 3)) pair, in mesh units.
        at     : (D, 3) dab centres on the surface, mesh units, applied in order.
        radius : brush radius in mesh units.  strength: Blender's slider (squared, as Blender does).
        angle  : brush rotation in degrees, counter-clockwise on screen.  view: the Blender view
                 the dabs are made in, as ``pick`` takes it: a name of vdm_mitsuba.stamp.VIEWS,
                 'RX,RY,RZ,UX,UY,UZ' or a (right (3,), up (3,)) pair of square unit screen axes in
                 the mesh's coordinates (a view orbited anywhere).
        up_axis: the mesh's up axis, which turns the named views as pick's ``up_axis`` does
                 (Z: the mesh's axes are Blender's; Y for Blender's OBJ export).
        out    : a .ply / .obj to write the sculpted mesh to; ``png``: a PNG of 4 shaded views
                 around the first dab. Both are checked before any work.
        """
        from .exchange.meshes import MESH_SUFFIXES, read_mesh, write_mesh
        from .stamp import Dab, builtin_mesh, stamp

        _check_suffix(out, MESH_SUFFIXES, "a mesh file name")
        _check_suffix(png, ".png", "a PNG file name")
        axes = stamp_view(view, up_axis)
        if not radius > 0:
            raise InputError.bad_value("radius", radius, "a positive radius in mesh units")
        if isinstance(on, str) and on in ("plane", "sphere"):
            vertices, faces = builtin_mesh(on)
        elif isinstance(on, (str, Path)):
            vertices, faces = read_mesh(on)
        else:
            vertices, faces = (np.asarray(a) for a in on)
        points = np.asarray(at, np.float64).reshape(-1, 3)
        dabs = [Dab(tuple(point), radius, strength, np.deg2rad(angle)) for point in points]
        moved, frames = stamp(vertices, faces, self.vdm, dabs, axes)
        sheet = None
        if png is not None:  # rendered before anything is written: a failure leaves nothing
            from .preview import contact_sheet, shaded_views

            views = shaded_views(moved, faces, 4, 384, center=dabs[0].location, frame=frames[0], distance=2.8 * radius)
            sheet = contact_sheet(views, 2)
        if out is not None:
            write_mesh(out, moved, faces)
        if sheet is not None:
            from .exchange.images import write_png

            write_png(png, sheet)
        return moved, faces

    def export(self, out, resolution: int | None = None, half: bool = False, axes: str = "blender",
               flip_x: bool = False, flip_y: bool = False, fade_width: float = 0.1, ply=None, obj=None) -> dict:
        """Writes the brush as a sculpting tool reads it (see ``vdm-mitsuba export``): resampled
        to ``resolution`` (128..2048, default as it is), faded to zero at the inscribed circle over
        ``fade_width`` radii (0 for none), in preset ``axes``' channels; optionally the displaced
        plane as ``ply`` / ``obj`` meshes. Returns what was written."""
        from .exchange.export import export_vdm

        _check_suffix(ply, ".ply", "a mesh file name")
        _check_suffix(obj, ".obj", "a mesh file name")
        outputs = [check_output_path(p).resolve() for p in (out, ply, obj) if p is not None]
        if self.path is not None and Path(self.path).resolve() in outputs:
            raise InputError(f"{out}: the input and the outputs must be different files")
        return export_vdm(self.vdm, out, resolution, half, axes, flip_x, flip_y, fade_width, ply, obj,
                          name=str(self.path or "brush"))

    def evaluate(self, prompt: str | None = None, clip=None, views: int = VIEWS, size: int = SIZE,
                 device: str = "cpu") -> dict:
        """The ``eval`` figures: self-intersection, flipped faces, ranges, border and, when ``clip``
        is given (a CLIP hub id or folder, or a loaded vdm_mitsuba.clip.Clip) and there is a prompt
        (``prompt``, else the brush's own), the geometry CLIP score of ``views`` shaded renders."""
        from .evaluation import clip_text, evaluate_vdm

        prompt = prompt if prompt is not None else self.prompt
        if prompt is not None and not prompt.strip():
            raise InputError.bad_value("prompt", prompt, "a non-empty text")
        if isinstance(clip, (str, Path)):
            from .clip import load_clip

            clip = load_clip(str(clip), device)
        if clip is not None and prompt is not None:
            clip.check_text(clip_text(prompt))
        return evaluate_vdm(self.vdm, prompt, clip, views, size, note="no clip given")


def stamp_view(view, up_axis: str = "Z") -> tuple[np.ndarray, np.ndarray]:
    """(right (3,), up (3,)) of a stamp's ``view`` in the mesh's axes, every view pick takes but
    'auto' (a stamp has no region to look at): a named view turned by ``up_axis``, or the screen
    axes given ('RX,RY,RZ,UX,UY,UZ' or a pair). InputError naming the view otherwise."""
    from .axes import UP_AXES
    from .stamp import VIEWS, screen_axes, square_axes, view_vectors

    expected = f"{', '.join(VIEWS)} or RX,RY,RZ,UX,UY,UZ (two square unit vectors)"
    if up_axis not in UP_AXES:
        raise InputError.bad_value("up_axis", up_axis, " or ".join(UP_AXES))
    if not isinstance(view, str):
        numbers = np.asarray(view, np.float64).ravel()
        view = ",".join(map(repr, numbers.tolist())) if numbers.size == 6 else str(view)
    try:
        vectors = None if view == "auto" else view_vectors(view)
    except ValueError:
        vectors = None
    if vectors is None or not square_axes(*vectors):
        raise InputError.bad_value("view", view, expected)
    return screen_axes(view, up_axis, None)[1:]


def _check_suffix(path, suffixes, what: str) -> None:
    """An output ``path`` (or None) ending in one of ``suffixes``, in a folder that exists."""
    suffixes = (suffixes,) if isinstance(suffixes, str) else tuple(suffixes)
    if path is not None:
        if Path(path).suffix.lower() not in suffixes:
            raise InputError(f"{path}: expected {what} ending in {' or '.join(suffixes)}")
        check_output_path(path)
