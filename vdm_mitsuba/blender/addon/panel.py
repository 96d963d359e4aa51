"""3D View > Sidebar > VDM, in Object, Sculpt and Edit Mode: the six ways to a brush, and the runs."""
import bpy

from . import settings
from .folders import preferences
from .runs import INTERRUPTED, RUNNING, known_runs


def fields(box, options, *keys):
    for key in keys:
        box.prop(options, key)


def section(layout, title: str, icon: str, options=None, *keys):
    """A box headed ``title`` with the fields ``keys`` of ``options``."""
    box = layout.box()
    box.label(text=title, icon=icon)
    fields(box, options, *keys)
    return box


class VDM_MITSUBA_PT_panel(bpy.types.Panel):
    bl_label = "VDM Brushes"
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "VDM"

    @classmethod
    def poll(cls, context):
        return context.mode in ("OBJECT", "SCULPT", "EDIT_MESH")

    def draw(self, context):
        layout, options = self.layout, context.scene.vdm_mitsuba

        box = section(layout, "Brush from Sculpt", "SCULPTMODE_HLT", options, "sculpt_resolution")
        box.operator("vdm_mitsuba.brush_from_sculpt").resolution = options.sculpt_resolution
        box.operator("vdm_mitsuba.brush_from_selection").resolution = options.sculpt_resolution  # in Edit Mode
        box.prop(options, "details_base")  # without a Multires: the host at rest (none: estimated)
        box.operator("vdm_mitsuba.brushes_from_details").resolution = options.sculpt_resolution

        box = section(layout, "Brush from Text", "FONT_DATA")
        if not preferences().guidance:  # how to get it: the extension does not carry it
            for line in settings.guidance_steps():
                box.label(text=line)
        box.prop(options, "prompt", text="")
        box.label(text=options.weights or "Weights: word+ = 1.1, word++ = 1.21, (words)1.3")
        fields(box, options, *settings.GENERATE_OPTIONS, "init_from_sculpt")  # the options generate is given
        obj = context.active_object
        if obj is not None and obj.type == "MESH":
            box.prop_search(options, "mask_group", obj, "vertex_groups")
        if options.mask_group:
            box.prop(options, "mask_ratio", expand=True)
        settings.copy_options(options, box.operator("vdm_mitsuba.brush_from_text"))

        box = section(layout, "Import", "IMPORT", options, "in_axes")
        box.operator("vdm_mitsuba.import_vdm").in_axes = options.in_axes

        box = section(layout, "Save to a Library", "ASSET_MANAGER", options, "library_file", "catalog")
        save = box.operator("vdm_mitsuba.save_library")
        save.filename, save.catalog = options.library_file, options.catalog

        runs = known_runs()
        # the runs going on or stopped (this session's or an earlier one's), and the latest whatever it became
        shown = [run for run in runs if run.state in (RUNNING, INTERRUPTED) or run is runs[-1]]
        for run in shown:
            draw_run(layout.box(), run, snapshot=run is shown[-1])


def draw_run(box, run, snapshot: bool) -> None:
    """A run's line, its folder while it runs, Cancel or Resume and Clear, and its latest snapshot."""
    box.label(text=run.line(), icon="TIME" if run.state == RUNNING else "INFO")
    if run.state == RUNNING:
        box.label(text=str(run.folder))
        box.operator("vdm_mitsuba.cancel", icon="CANCEL").folder = run.folder.name
    elif run.state == INTERRUPTED:
        box.operator("vdm_mitsuba.resume", icon="PLAY").folder = run.folder.name
        box.operator("vdm_mitsuba.clear", icon="TRASH").folder = run.folder.name
    views = run.snapshot() if snapshot and run.state != "failed" else None
    if views is not None and views.is_file():
        image = bpy.data.images.load(str(views), check_existing=True)
        box.template_icon(icon_value=image.preview_ensure().icon_id, scale=8)


CLASSES = (VDM_MITSUBA_PT_panel,)
