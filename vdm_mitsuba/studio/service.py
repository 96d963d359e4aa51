"""The studio's run service, with no page in it: submit a run request, evaluate a finished brush,
make a Blender library of it, describe a run for the page. The page (vdm_mitsuba.studio.page)
and its API endpoints call only this; a script can too.

A request is checked whole before its run folder exists (``vm.check_run`` of its config: the
settings, the guidance's inputs, the target; the shape and the mask as the run will read them),
so a refused request leaves nothing behind.
"""
import os
import shutil
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .. import api
from ..brush import Brush
from ..clip import DEFAULT_CLIP
from ..config import FOLDER_OPTIONS, resolve_config, run_options
from ..errors import InputError
from ..exchange.atomic import atomic_path
from ..exchange.images import write_exr, write_png
from ..initial import initial_shape, region_mask
from ..jobs.checks import check_run
from ..naming import RESOLUTIONS, slug, tool_resolution
from ..runs.folder import DONE, INTERRUPTED, QUEUED, RUNNING
from ..shape import CANVAS, ShapeRequest, painted_region, strokes_height
from ..wording import Words, by_label
from .runs import Run, RunQueue
from .views import write_view

RECENT = 20  # runs listed in the queue table
PAPER_SELF_INTERSECTION = 0.0077  # Text2VDM's Table 1 (its 40 brushes; docs/evaluation.md)
PAPER_CLIP_SCORE = 0.2556


# The page's names of the keywords an error can name: each field's label.
LABELS = {"prompt": "Prompt",
          **{option.keyword: option.label for command in ("generate", "fit") for option in run_options(command)},
          **{keyword: option.label for keyword, option in FOLDER_OPTIONS.items()}}
page_names = by_label(LABELS)


@dataclass(frozen=True)
class MaskRequest:
    """A region mask as asked for: an ``upload`` (a square PNG) or else the mask canvas's ``strokes``
    (``painted_region``), held for the ``ratio`` of the iterations; neither: no mask."""

    strokes: tuple = ()
    upload: str | None = None
    ratio: float = 1.0


@dataclass(frozen=True)
class RunView:
    """What the runs panel shows of one run: its progress line (HTML), its snapshots (PNG,
    caption; latest first), a GLB of the brush so far, once finished its EXR and TOML, and
    whether Stop and Resume can act on it."""

    id: str
    progress: str
    snapshots: tuple = ()
    so_far: str | None = None
    downloads: tuple = (None, None)
    controls: tuple = (False, False)


class StudioService:
    """The runs under ``out`` and what can be done with them. model, device: the requests'
    defaults (the CLI's otherwise); clip: the CLIP hub id or folder Evaluate scores with (as
    ``eval --clip``; on ``device``, default cpu), None for no CLIP score."""

    def __init__(self, out, model: str | None = None, device: str | None = None, clip: str | None = DEFAULT_CLIP):
        self.out = Path(out).resolve()
        self.out.mkdir(parents=True, exist_ok=True)
        (self.out / "previews").mkdir(exist_ok=True)
        self.runs = RunQueue(self.out, page_names)
        self.defaults = {k: v for k, v in (("model", model), ("device", device)) if v is not None}
        self.clip = clip
        self._clips: dict = {}  # loaded at the first Evaluate (api.cached_clip), kept for the next

    def close(self, timeout: float = 60.0) -> None:
        """Stops the running run (its checkpoint saved) and the worker."""
        self.runs.shutdown(timeout)

    # --- finished brushes ---

    def finished(self, run_id: str) -> Run:
        """The library's finished run ``run_id``."""
        run = self.runs.runs.get(run_id)
        if run is None or run.state != DONE:
            raise InputError(f"brush {run_id!r}: expected a finished brush of the library")
        return run

    def evaluate(self, run_id: str) -> tuple[dict, str]:
        """The ``eval`` figures of the finished brush ``run_id`` (``Brush.evaluate``) with its
        geometry CLIP score when the studio's CLIP loads, and a line on that score: its value, or
        why there is none (no prompt, --no-clip, or the CLIP's load error; the figures still come)."""
        brush, clip, missing = Brush.load(self.finished(run_id).vdm), None, None
        if self.clip is None:
            missing = "the studio was started with --no-clip."
        elif brush.prompt is None:
            missing = "a fitted brush has no prompt to score against."
        else:
            try:
                clip = api.cached_clip(self.clip, self.defaults.get("device", "cpu"), self._clips)
            except InputError as err:
                missing = str(err)
        figures = brush.evaluate(clip=clip)
        if clip is None:
            return figures, f"No CLIP score: {missing}"
        views = len(figures["clip_views"])
        return figures, f"Geometry CLIP score {figures['clip_score']:.4f} ({clip.name}, {views} views)."

    def named(self, run_id: str, suffix: str = ".exr") -> Path:
        """The finished brush ``run_id``'s EXR (or TOML, ``suffix`` .toml) under the run's name, for
        downloads and libraries: runs/ID/named/NAME.exr, NAME the prompt's or the uploaded
        target's (a hard link to brush.exr, made once)."""
        run = self.finished(run_id)
        path = run.folder / "named" / f"{run_name(run)}{suffix}"
        if not path.is_file():
            path.parent.mkdir(exist_ok=True)
            os.link(run.vdm.with_suffix(suffix), path)
        return path

    def blender_library(self, run_id: str) -> tuple[Path, str]:
        """The finished brush ``run_id`` as a Blender asset library (runs/ID/blender_library/NAME.blend
        with its catalog file, made by real Blender; the brush named by its prompt, or the uploaded
        target's name), zipped for download, and a line saying what it holds: unpack it into a
        folder registered in Blender's Preferences > File Paths > Asset Libraries. A brush of a
        size Blender's VDM Brush Baker does not write is resampled to one, as the 3D-Coat export is."""
        import zipfile

        from ..assets.library import write_library

        run, exr = self.finished(run_id), self.named(run_id)
        self.named(run_id, ".toml")  # beside the EXR: the library names a generated brush by its prompt
        size = Brush.load(run.vdm).resolution
        resolution = None if size in RESOLUTIONS else tool_resolution(size)
        folder = run.folder / "blender_library"
        folder.mkdir(exist_ok=True)
        library = write_library([exr], folder / f"{exr.stem}.blend", resolution=resolution)
        archive = run.folder / f"{exr.stem}_blender_library.zip"
        with atomic_path(archive) as tmp, zipfile.ZipFile(tmp, "w") as zipped:
            for path in sorted(folder.iterdir()):
                zipped.write(path, path.name)
        (name,) = library.added + library.updated
        resampled = "" if resolution is None else (f", resampled from {size} to {resolution} px (Blender's VDM "
                                                   f"brushes are {RESOLUTIONS[0]} to {RESOLUTIONS[-1]} px)")
        return archive, f"Blender library {archive.name}: the brush \"{name}\"{resampled}."

    def coat_export(self, run_id: str) -> Path:
        """The finished brush ``run_id`` for 3D-Coat under the run's name (made once): its sculpting
        tools take powers of two from 128 to 2048, so it is resampled to the nearest at or above
        its own size."""
        run = self.finished(run_id)
        path = run.folder / "named" / f"{run_name(run)}_3dcoat.exr"
        if not path.is_file():
            path.parent.mkdir(exist_ok=True)
            brush = Brush.load(run.vdm)
            brush.export(path, tool_resolution(brush.resolution), axes="3dcoat")
        return path

    # --- requests ---

    def base_shape(self, shape: ShapeRequest):
        """What the request's strokes add to, as ``vm.initial_shape``'s ``init``: an uploaded EXR /
        PNG shape map, else zero, spike or a library brush's VDM."""
        if shape.upload:
            return shape.upload
        if shape.start in ("zero", "spike"):
            return shape.start
        run = self.runs.runs.get(shape.start)
        if run is None or run.state != DONE:
            raise InputError(f"initial shape {shape.start!r}: expected zero, spike or a finished brush of the library")
        return Brush.load(run.vdm).vdm

    def initial_shape(self, shape: ShapeRequest, resolution: int) -> np.ndarray:
        """(R, R, 3) the base shape raised by the request's strokes, leaned (``vm.initial_shape``)."""
        height = strokes_height(list(shape.strokes), CANVAS)
        return initial_shape(self.base_shape(shape), resolution, shape.axes, height, *shape.lean)

    def submit_generate(self, prompt: str, shape: ShapeRequest, mask: MaskRequest, settings: dict) -> Run:
        """Queues a generate run of ``prompt`` from ``shape`` under ``mask``; ``settings`` the run
        options by API keyword, with ``snapshot_every`` and ``half``."""
        settings, snapshot_every, half = _outputs(settings)
        check_run("generate", resolve_config("generate", prompt, mask_ratio=mask.ratio, **settings))
        inputs = self._shape_files(shape, mask, settings["resolution"])
        return self._submit("generate", prompt, settings, snapshot_every, half, inputs)

    def submit_fit(self, target: str | None, shape: ShapeRequest, mask: MaskRequest, settings: dict) -> Run:
        """Queues a fit run of ``target`` (an uploaded PLY / OBJ mesh or VDM EXR) from ``shape``
        under ``mask``, as ``submit_generate``."""
        settings, snapshot_every, half = _outputs(settings)
        if not target:
            raise InputError("target: expected a PLY / OBJ mesh or a VDM EXR to fit")
        target = Path(target)
        check_run("fit", resolve_config("fit", str(target), mask_ratio=mask.ratio, **settings))
        shape_files = self._shape_files(shape, MaskRequest((), mask.upload, mask.ratio), settings["resolution"])

        def inputs(folder):
            copy = folder / f"target{target.suffix.lower()}"
            shutil.copyfile(target, copy)
            return {"target": copy, **shape_files(folder)}
        return self._submit("fit", target.name, settings, snapshot_every, half, inputs)

    def _shape_files(self, shape: ShapeRequest, mask: MaskRequest, resolution: int):
        """What writes a run's initial shape (init.exr, made and checked here) and mask (mask.png)
        into its folder; returns their fields."""
        init = self.initial_shape(shape, resolution)
        painted = painted_region(list(mask.strokes)) if mask.strokes and not mask.upload else None
        if painted is not None and not painted.any():
            painted = None  # strokes that paint nothing: no mask
        if mask.upload:
            region_mask(mask.upload, resolution)
        elif painted is not None:
            region_mask(painted, resolution, "mask painting")

        def write(folder: Path) -> dict:
            path = folder / "mask.png"
            if mask.upload:
                shutil.copyfile(mask.upload, path)
            elif painted is not None:
                write_png(path, painted)
            return {"init": str(write_exr(folder / "init.exr", init)), "mask_ratio": mask.ratio,
                    "mask": str(path) if mask.upload or painted is not None else ""}
        return write

    def _submit(self, command: str, title: str, settings: dict, snapshot_every: int, half: bool, write_inputs) -> Run:
        """Writes a run's inputs into a new folder and queues it, named by ``title`` (the prompt, or
        the uploaded target's file name); a failure leaves no folder."""
        folder = self.runs.new_folder(Path(title).stem if command == "fit" else title)
        try:
            written = write_inputs(folder)
            positional = str(written.pop("target")) if command == "fit" else title
            config = resolve_config(command, positional, **settings, **written)
            return self.runs.submit(folder, command, config, snapshot_every, half, title)
        except BaseException:
            shutil.rmtree(folder, ignore_errors=True)
            raise

    # --- what the page shows ---

    def view_of(self, run: Run, vdm_path: Path) -> str:
        """A GLB of one of ``run``'s EXRs (the brush or a snapshot) in its view/ folder, made once."""
        glb = run.folder / "view" / f"{vdm_path.stem}.glb"
        if not glb.is_file():
            glb.parent.mkdir(exist_ok=True)
            write_view(glb, *Brush.load(vdm_path).mesh())
        return str(glb)

    def describe(self, run: Run) -> RunView:
        """What the runs panel shows of ``run`` now."""
        running = run.state == RUNNING
        eta = f" · ETA {run.eta:.0f} s" if running and run.eta is not None else ""
        rate = f" · {run.rate:.2f} it/s" if running and run.rate else ""
        value, end, count = run.iteration, run.total, f"{run.iteration}/{run.total} it"
        if baked(run):  # nothing to iterate: the bar is full and says why
            value, end, count = 1, 1, "baked, no iterations needed"
        progress = (f"<progress value='{value}' max='{end}' style='width:60%'></progress> "
                    f"<b>{run.state}</b> {count}{rate}{eta}" + (f"<br>{said(run)}" if run.message else ""))
        written = run.snapshots
        snapshots = tuple((str(p.with_suffix(".png")), p.stem) for p in written[-6:][::-1]
                          if p.with_suffix(".png").is_file())
        done = run.state == DONE and run.vdm.is_file()
        so_far = self.view_of(run, run.vdm) if done else (self.view_of(run, written[-1]) if written else None)
        downloads = (str(self.named(run.id)), str(self.named(run.id, ".toml"))) if done else (None, None)
        return RunView(run.id, progress, snapshots, so_far, downloads, (run.state in (QUEUED, RUNNING),
                                                                        run.state == INTERRUPTED))

    def newest_first(self) -> list[Run]:
        return list(reversed(list(self.runs.runs.values())))

    def run_choices(self) -> list[tuple[str, str]]:
        return [(f"{r.id} ({r.state})", r.id) for r in self.newest_first()]

    def preset_choices(self) -> list:
        return ["zero", "spike"] + [(f"library: {r.id}", r.id) for r in self.runs.runs.values() if r.state == DONE]

    def library_items(self) -> list[tuple[str, str]]:
        return [(str(r.preview), f"{r.id}: {r.title}") for r in self.newest_first()
                if r.state == DONE and r.preview.is_file()]

    def table(self) -> str:
        rows = ["| run | kind | state | iterations | prompt / target | note |", "|---|---|---|---|---|---|"]
        for r in self.newest_first()[:RECENT]:
            count = "baked" if baked(r) else f"{r.iteration}/{r.total}"
            rows.append(f"| {r.id} | {r.command} | **{r.state}** | {count} | "
                        f"{r.title.replace('|', '/')} | {said(r).replace('|', '/')} |")
        return "\n".join(rows) if len(rows) > 2 else "*No runs yet.*"


def _outputs(settings: dict) -> tuple[dict, int, bool]:
    """``settings`` less the output options, and those: snapshot_every, half."""
    settings = dict(settings)
    return settings, int(settings.pop("snapshot_every")), bool(settings.pop("half"))


def run_name(run: Run) -> str:
    """A finished brush's file name: its prompt's, or the uploaded target's ('ear.obj' -> 'ear')."""
    return slug(Path(run.title).stem if run.command == "fit" else run.title)


def baked(run: Run) -> bool:
    """Whether ``run`` is a fit finished without iterating (baked from the target's UVs or a map)."""
    return run.state == DONE and run.command == "fit" and run.iteration == 0


def evaluation_table(figures: dict) -> str:
    """Markdown of ``Brush.evaluate``'s figures for people: each figure, what it means, and the
    paper's reference where it has one (the CLIP score's absence is said once, on its own line)."""
    def share(count: int, ratio: float) -> str:
        return f"{100 * ratio:.2f} % ({count} of {figures['faces']} faces)"

    extent = ", ".join(f"{axis} {low:+.2f} to {high:+.2f}" for axis, (low, high) in figures["range"].items())
    clip = "—" if figures["clip_score"] is None else f"{figures['clip_score']:.4f}"
    rows = [
        ("Self-intersection", share(figures["self_intersecting_faces"], figures["self_intersection"]),
         "faces passing through others: the brush folds into itself (lower is better)",
         f"{100 * PAPER_SELF_INTERSECTION:.2f} %"),
        ("Flipped faces", share(figures["flipped_faces"], figures["flipped"]),
         "faces turned away from the surface: a fold, or an overhang's underside (not a defect by itself)", ""),
        ("Reach (brush radii)", extent, "how far the brush moves the surface along X, Y and Z (the normal)", ""),
        ("Edge at rest", "yes" if figures["border_zero"] else "**no**",
         "Blender repeats a brush's edge pixels, so they must not move anything", ""),
        ("Geometry CLIP score", clip, "how well renders of the shape match the prompt (higher is better)",
         f"{PAPER_CLIP_SCORE:.4f}"),
    ]
    lines = ["| figure | this brush | what it means | Text2VDM (paper) |", "|---|---|---|---|"]
    lines += [f"| {name} | {value} | {meaning} | {paper or '—'} |" for name, value, meaning, paper in rows]
    return "\n".join(lines)


def said(run: Run) -> str:
    """``run``'s message in the page's words: a failure's keywords by their fields' labels, its
    own files by name, not by the server's path."""
    message = Words.from_fields(run.reason["words"]).worded(page_names) if run.reason else run.message
    return message.replace(f"{run.folder}/", "")
