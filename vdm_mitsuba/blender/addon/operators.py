"""The add-on's operators: each checks its input, makes a run folder and starts a background run
of the CLI (runs.py); ``wait=True`` polls that same run to its end before returning, for scripts
and tests. Every failure is one line in Blender's report and leaves no brush and no run folder.
The runs of earlier sessions are found again in the runs folder (runs.known_runs): Cancel,
Resume and Clear act on them as on this session's; what a finished run makes is scene.finish's."""
import shutil
import sys
import time
import tomllib
from pathlib import Path

import bpy
from bpy.props import BoolProperty, CollectionProperty, EnumProperty, StringProperty

from . import details, scene, selection, settings
from .folders import labels, new_folder, preferences, runs_folder
from .naming import brush_name, config_prompt, slug, tool_resolution
from .runs import BUILT, DONE, INTERRUPTED, RUNNING, NoGuidance, Run, chosen, cli, guidance, known_runs, watch
from .scene import UserError, finish


def start(operator, run: Run, resume: bool = False):
    """Starts ``run`` (or resumes it) in the background, or with ``operator.wait`` to its end; the
    operator's result."""
    runs = known_runs()  # read before this run records itself
    try:
        run.resume(guidance()) if resume else run.start(guidance())
    except NoGuidance:
        operator.report({"ERROR"}, NO_GUIDANCE)
        return {"CANCELLED"}
    except OSError as err:
        if run.steps[run.step][0] in BUILT["text_commands"]:
            why = (f"the text guidance {preferences().guidance!r} could not start ({err.strerror}): set the "
                   "vdm-mitsuba of an environment with vdm-mitsuba[text] in Preferences > Add-ons > vdm-mitsuba > "
                   "Text Guidance")
        else:  # the wheels missing (a zip of another platform), or Blender's own Python
            why = err.strerror if err.filename == "vdm_mitsuba" else f"{sys.executable} could not start: {err.strerror}"
        operator.report({"ERROR"}, f"{run.title}: {why}")
        return {"CANCELLED"}
    if run in runs:  # resumed: it becomes the newest
        runs.remove(run)
    runs.append(run)
    if not operator.wait:
        watch()
        operator.report({"INFO"}, f"{run.name}: running in {run.folder}")
        return {"FINISHED"}
    return finish_waiting(operator, run)


NO_GUIDANCE = ("Brush from Text needs the text guidance: an environment with vdm-mitsuba[text], its vdm-mitsuba "
               "set in Preferences > Add-ons > vdm-mitsuba > Text Guidance (docs/install.md)")


def finish_waiting(operator, run: Run):
    while run.poll(finish):
        time.sleep(0.2)
    if run.state != DONE:
        operator.report({"ERROR"}, run.message)
        return {"CANCELLED"}
    operator.report({"INFO"}, f"{run.name}: done")
    return {"FINISHED"}


# The files a run's commands read are named by absolute paths, which its TOML records: `generate
# --config` / `fit --config` of it repeat the run from any folder.


class RunOperator:
    """An operator whose work is a run; ``make_run`` raises UserError for bad input."""

    wait: BoolProperty(name="Wait", description="Run to the end before returning (scripts, tests)", default=False,
                       options={"SKIP_SAVE"})

    def execute(self, context):
        before = set(runs_folder().iterdir())
        try:
            run = self.make_run(context)
        except (UserError, RuntimeError) as err:  # RuntimeError: Blender's exporter or image writer
            for folder in set(runs_folder().iterdir()) - before:  # the one this run had begun
                shutil.rmtree(folder, ignore_errors=True)
            self.report({"ERROR"}, str(err).strip().splitlines()[0])
            return {"CANCELLED"}
        return start(self, run)

    def brush_run(self, name: str, folder: Path, steps: list, exr: str, description: str, sculpt) -> Run:
        """A run whose last command exports ``exr`` (RUN/NAME_blender.exr) for a brush ``name``."""
        return Run(name, folder, steps, self.bl_label, labels(self),
                   {"kind": "brush", "name": name, "exr": exr, "description": description,
                    "sculpt": sculpt.name if sculpt is not None else None, "in_axes": "blender"})


def export_step(exr: str, resolution: int) -> list:
    return cli("export", exr, out=exr.replace(".exr", "_blender.exr"), resolution=tool_resolution(resolution))


class MeshBrushOperator(RunOperator):
    """A run whose brush is baked off a mesh, at a resolution of its own."""

    resolution: settings.sculpt_resolution()


class VDM_MITSUBA_OT_brush_from_sculpt(MeshBrushOperator, bpy.types.Operator):
    """A VDM brush from the active sculpted mesh (vdm-mitsuba fit)"""

    bl_idname = "vdm_mitsuba.brush_from_sculpt"
    bl_label = "Brush from Sculpt"
    bl_options = {"REGISTER"}

    def make_run(self, context):
        obj = scene.sculpt_object(context, "Brush from sculpt")
        folder = new_folder(obj.name)
        scene.export_sculpt(context, obj, folder / "sculpt.ply")
        exr = slug(obj.name) + ".exr"
        steps = [cli("fit", folder / "sculpt.ply", out=exr, resolution=self.resolution),
                 export_step(exr, self.resolution)]
        description = f"VDM brush of the sculpt {obj.name!r}, made by vdm-mitsuba fit in {folder}."
        # named as a library of its EXR names it (no prompt: the file's stem)
        return self.brush_run(brush_name(exr, None), folder, steps, exr, description, obj)


class VDM_MITSUBA_OT_brush_from_selection(MeshBrushOperator, bpy.types.Operator):
    """A VDM brush from the faces selected in Edit Mode, picked off the surface around them
    (vdm-mitsuba pick): centred at the 3D cursor when it lies within their border, seen from this view"""

    bl_idname = "vdm_mitsuba.brush_from_selection"
    bl_label = "Brush from Selection"
    bl_options = {"REGISTER"}

    def make_run(self, context):
        what = "Brush from selection"
        obj = scene.sculpt_object(context, what)
        if obj.mode != "EDIT":
            raise UserError(f"{what}: {obj.name!r} is in {obj.mode.title()} Mode: select the detail's faces "
                            "in Edit Mode")
        shown = [m.name for m in obj.modifiers if m.show_viewport]
        if shown:  # the sculpt would not be what is seen: the file holds the mesh's own polygons
            raise UserError(f"{what}: {obj.name!r} has modifiers ({', '.join(shown)}): apply them first, since the "
                            "selection names the mesh's own faces")
        obj.update_from_editmode()  # the selection as Edit Mode has it
        region = selection.selected_region(obj, context.scene.cursor.location, what)
        right, up = selection.view_axes(context)
        name = f"{obj.name} pick"
        folder = new_folder(name)
        scene.export_sculpt(context, obj, folder / "sculpt.ply", polygons=True)
        (folder / "faces.txt").write_text("".join(f"{face}\n" for face in region.faces))
        exr = slug(name) + ".exr"
        steps = [cli("pick", folder / "sculpt.ply", at=[f"{c:.9g}" for c in region.centre],
                     radius=f"{region.radius:.9g}", view=",".join(f"{c:.9g}" for c in (*right, *up)),
                     faces=folder / "faces.txt", up_axis="Z", resolution=self.resolution, out=exr),
                 export_step(exr, self.resolution)]
        description = (f"VDM brush picked by vdm-mitsuba pick off {len(region.faces)} faces of {obj.name!r}, "
                       f"centred at {region.centred}, radius {region.radius:.4g}, in {folder}.")
        self.report({"INFO"}, f"{self.bl_label}: centred at {region.centred}")
        return self.brush_run(brush_name(exr, None), folder, steps, exr, description, obj)


class VDM_MITSUBA_OT_brushes_from_details(MeshBrushOperator, bpy.types.Operator):
    """Every detail of the active sculpt as a brush (vdm-mitsuba harvest), in a catalog named after
    it: the host at rest its Multires base, else the mesh at rest chosen in the panel, else estimated"""

    bl_idname = "vdm_mitsuba.brushes_from_details"
    bl_label = "Brushes from Details"
    bl_options = {"REGISTER"}

    def make_run(self, context):
        what = "Brushes from details"
        obj = scene.sculpt_object(context, what)
        stem = slug(obj.name)  # harvest names the brushes and their catalog after the sculpt's file
        folder = new_folder(f"{obj.name} details")
        sculpt, rest = folder / f"{stem}.ply", folder / f"{stem}_rest.ply"
        host = details.export_host(context, obj, sculpt, rest, what)
        steps = [cli("harvest", sculpt, base=rest if host else None, resolution=self.resolution, out="brushes")]
        return Run(f"{obj.name} details", folder, steps, self.bl_label, labels(self),
                   {"kind": "harvest", "out": "brushes", "stem": stem, "host": host or "estimated", "brushes": []})

    def execute(self, context):
        done = super().execute(context)
        run = known_runs()[-1] if done == {"FINISHED"} and self.wait else None
        for name in run.finish["brushes"] if run is not None else ():  # one line per brush
            self.report({"INFO"}, f"{self.bl_label}: brush {name!r} in catalog {run.finish['stem']!r} (host at rest: "
                                  f"{run.finish['host']})")
        return done


class VDM_MITSUBA_OT_brush_from_text(RunOperator, bpy.types.Operator):
    """A VDM brush from a prompt (vdm-mitsuba generate), optionally starting from the active sculpt
    and masked by one of its vertex groups"""

    bl_idname = "vdm_mitsuba.brush_from_text"
    bl_label = "Brush from Text"
    bl_options = {"REGISTER"}
    __annotations__ = settings.text_options()

    def make_run(self, context):
        if not self.prompt.strip():
            raise UserError("Brush from text: the prompt is empty: type what to sculpt, e.g. A horn++ of a deer")
        if not guidance():
            raise UserError(NO_GUIDANCE)
        obj = None
        if self.init_from_sculpt or self.mask_group:
            obj = scene.sculpt_object(context, "Brush from text")
            if self.mask_group and self.mask_group not in obj.vertex_groups:
                raise UserError(f"Brush from text: {obj.name!r} has no vertex group {self.mask_group!r} for the mask")
        name = " ".join(self.prompt.split())
        folder = new_folder(name)
        steps, given = [], {}
        if self.init_from_sculpt:
            scene.export_sculpt(context, obj, folder / "sculpt.ply")
            steps.append(cli("fit", folder / "sculpt.ply", out="init.exr", resolution=self.resolution))
            given["init"] = folder / "init.exr"
        if self.mask_group:
            scene.write_mask(obj, self.mask_group, folder / "mask.png")
            given.update(mask=folder / "mask.png", mask_ratio=self.mask_ratio)
        generate = cli("generate", self.prompt, out="brush.exr", **given, **settings.generate_options(self))
        steps += [generate, export_step("brush.exr", self.resolution)]
        description = f"Text2VDM brush for {self.prompt!r}, made by vdm-mitsuba generate in {folder}."
        return self.brush_run(name, folder, steps, "brush.exr", description, obj)


class VDM_MITSUBA_OT_import_vdm(RunOperator, bpy.types.Operator):
    """VDM brush EXRs as brush assets of this file (vdm-mitsuba export reads them)"""

    bl_idname = "vdm_mitsuba.import_vdm"
    bl_label = "Import VDM"
    bl_options = {"REGISTER"}

    filepath: StringProperty(subtype="FILE_PATH", options={"SKIP_SAVE"})
    directory: StringProperty(subtype="DIR_PATH", options={"SKIP_SAVE"})
    files: CollectionProperty(type=bpy.types.OperatorFileListElement, options={"SKIP_SAVE"})
    filter_glob: StringProperty(default="*.exr", options={"HIDDEN"})
    in_axes: EnumProperty(name="Channels", items=settings.AXES, default="blender")

    def invoke(self, context, event):
        context.window_manager.fileselect_add(self)
        return {"RUNNING_MODAL"}

    def make_run(self, context):
        paths = ([Path(self.directory) / f.name for f in self.files if f.name] if self.files
                 else [Path(self.filepath)] if self.filepath else [])
        if not paths:
            raise UserError("Import VDM: no file chosen: pick one or more brush EXRs")
        for path in paths:
            if path.suffix.lower() != ".exr" or not path.is_file():
                raise UserError(f"Import VDM: {path}: expected an existing brush EXR")
        folder = new_folder(paths[0].stem)
        names = [brush_name(path, config_prompt(path, toml_tables)) for path in paths]
        steps = [cli("export", path, in_axes=self.in_axes, out=f"{k}_blender.exr") for k, path in enumerate(paths)]
        return Run(names[0] if len(names) == 1 else f"{len(names)} brushes", folder, steps, self.bl_label,
                   labels(self), {"kind": "import", "sources": [str(path) for path in paths], "names": names,
                                  "in_axes": self.in_axes})


def toml_tables(path: Path) -> dict:
    """A TOML file's tables; none for one that cannot be read (its brush is named by its file)."""
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError):
        return {}


def library_items(self, context):
    # Blender keeps no reference to a dynamic enum's strings: they must live on in Python
    LIBRARY_ITEMS[:] = [(lib.name, lib.name, lib.path) for lib in context.preferences.filepaths.asset_libraries] or [
        ("", "(no asset library)", "register one in Preferences > File Paths > Asset Libraries")]
    return LIBRARY_ITEMS


LIBRARY_ITEMS = []


class VDM_MITSUBA_OT_save_library(RunOperator, bpy.types.Operator):
    """This file's VDM brushes into a registered asset library folder (vdm-mitsuba blender-library)"""

    bl_idname = "vdm_mitsuba.save_library"
    bl_label = "Save to Library"
    bl_options = {"REGISTER"}

    library: EnumProperty(name="Library", items=library_items)
    filename: StringProperty(name="File", default="vdm-mitsuba.blend")
    catalog: StringProperty(name="Catalog", description="e.g. Text2VDM/horns (default: by height)", default="")

    def make_run(self, context):
        library = context.preferences.filepaths.asset_libraries.get(self.library)
        if library is None:
            raise UserError("Save to library: no asset library chosen: register a folder in Preferences > "
                            "File Paths > Asset Libraries")
        brushes = scene.vdm_brushes()
        if not brushes:
            raise UserError("Save to library: this file has no brushes made by vdm-mitsuba")
        gone = [b for b in brushes if not Path(b[scene.SOURCE]).is_file()]
        if gone:
            raise UserError(f"Save to library: brush {gone[0].name!r}: its file {gone[0][scene.SOURCE]} is gone")
        out = Path(bpy.path.abspath(library.path)) / (self.filename if self.filename.endswith(".blend")
                                                      else self.filename + ".blend")
        groups = {}  # blender-library reads one channel preset and writes one size per call
        for brush in brushes:
            key = (brush[scene.AXES], brush.texture.image.size[0])
            groups.setdefault(key, []).append(brush[scene.SOURCE])
        steps = [cli("blender-library", *sources, in_axes=axes, resolution=size, out=out, catalog=self.catalog or None)
                 for (axes, size), sources in sorted(groups.items())]
        folder = new_folder("library")
        return Run(f"library {out.name}", folder, steps, self.bl_label, labels(self), {"kind": "library"})


class OnARun:
    """An operator on one run of the runs folder, this session's or an earlier one's, in the
    ``state`` it acts on: ``folder`` names it (default: the latest in that state)."""

    folder: StringProperty(name="Run", description="the run's folder (default: the latest it can act on)",
                           default="", options={"SKIP_SAVE"})
    state, missing = INTERRUPTED, "no stopped run"

    def execute(self, context):
        run = chosen(self.folder, self.state)
        if run is None:
            self.report({"ERROR"}, f"{self.bl_label}: {self.missing}")
            return {"CANCELLED"}
        return self.act(run)


class VDM_MITSUBA_OT_cancel(OnARun, bpy.types.Operator):
    """Stops the running run; its checkpoint is kept for Resume"""

    bl_idname = "vdm_mitsuba.cancel"
    bl_label = "Cancel"
    state, missing = RUNNING, "nothing is running"

    def act(self, run):
        run.cancel()
        return {"FINISHED"}


class VDM_MITSUBA_OT_resume(OnARun, bpy.types.Operator):
    """Continues a stopped run from its checkpoint"""

    bl_idname = "vdm_mitsuba.resume"
    bl_label = "Resume"

    wait: BoolProperty(name="Wait", default=False, options={"SKIP_SAVE"})

    def act(self, run):
        return start(self, run, resume=True)


class VDM_MITSUBA_OT_clear(OnARun, bpy.types.Operator):
    """Removes a stopped run, its folder and checkpoint with it"""

    bl_idname = "vdm_mitsuba.clear"
    bl_label = "Clear"

    def act(self, run):
        run.clear()
        known_runs().remove(run)
        return {"FINISHED"}


CLASSES = (VDM_MITSUBA_OT_brush_from_sculpt, VDM_MITSUBA_OT_brush_from_selection,
           VDM_MITSUBA_OT_brushes_from_details, VDM_MITSUBA_OT_brush_from_text,
           VDM_MITSUBA_OT_import_vdm, VDM_MITSUBA_OT_save_library, VDM_MITSUBA_OT_cancel, VDM_MITSUBA_OT_resume,
           VDM_MITSUBA_OT_clear)
