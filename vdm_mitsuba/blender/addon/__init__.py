"""vdm-mitsuba for Blender 4.3+: VDM sculpt brushes from the sculpt in front of you, from faces
selected on any mesh, from a prompt and from EXR files, and a library of them, in 3D View >
Sidebar > VDM.

The add-on holds no heavy dependency: every piece of work is a run of the vdm-mitsuba command
line (its path in the add-on's preferences) in a folder of its own, in the background
(runs.py), so Blender keeps responding; each run folder is one the CLI reads (``vdm-mitsuba
generate --config RUN/brush.toml`` repeats it) and keeps its record, so a Blender started again
lists its runs: quitting asks the running ones to stop with their checkpoints, and Resume
continues them. Built by ``vdm-mitsuba blender-extension``.
"""
import bpy

from . import operators, panel, runs, settings, weights

CLASSES = settings.CLASSES + operators.CLASSES + panel.CLASSES


def register():
    for cls in CLASSES:
        bpy.utils.register_class(cls)
    bpy.types.Scene.vdm_mitsuba = bpy.props.PointerProperty(type=settings.VDM_MITSUBA_PG_settings)
    bpy.app.timers.register(runs.poll_runs, first_interval=1.0)  # finds the runs an earlier session left


def unregister():
    for run in runs.RUNS:
        run.cancel()  # each keeps its checkpoint; the next session lists it, to Resume or Clear
    for timer in (runs.poll_runs, weights.poll_weights):
        if bpy.app.timers.is_registered(timer):
            bpy.app.timers.unregister(timer)
    del bpy.types.Scene.vdm_mitsuba
    for cls in reversed(CLASSES):
        bpy.utils.unregister_class(cls)
