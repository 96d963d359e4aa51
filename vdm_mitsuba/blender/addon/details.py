"""Brushes from Details: the sculpt and its host at rest as the files ``vdm-mitsuba harvest``
reads, and the brushes its library holds, appended to the open file.

The host at rest (SPEC section 8), first of:

- a Multires modifier: the sculpt is the object evaluated at the modifier's sculpt level, the
  host its base subdivided to that level by a fresh Multires of the same settings (no
  displacement). Multires and Subdivision Surface list a level's vertices in one order (the
  base's, then each edge's, then each face's: Blender's subdiv_foreach.cc), so the two files
  correspond vertex by vertex; a count that differs is refused, saying both.
- the mesh object chosen in the panel (scene.vdm_mitsuba.details_base), with the sculpt's vertices;
- none: harvest estimates it.

Both files are Blender's PLY exporter's, the object's transform applied, polygons kept (not
triangulated: the exporter would split a quad by its shape, which the sculpt changes), no UVs.
"""
from pathlib import Path

import bpy

from .scene import UserError, mode

MULTIRES = "MULTIRES"
SETTINGS = ("quality", "uv_smooth", "boundary_smooth", "use_creases", "use_custom_normals")  # the subdivision's own


def export_evaluated(context, obj, path: Path) -> int:
    """Writes ``obj`` as its viewport modifiers evaluate it; its vertex count. The active object
    and the selection are left as they were."""
    active, selected = context.view_layer.objects.active, [o for o in context.view_layer.objects if o.select_get()]
    try:
        with mode(context, obj, "OBJECT"):
            for other in context.view_layer.objects:
                other.select_set(other == obj)
            bpy.ops.wm.ply_export(filepath=str(path), export_selected_objects=True, apply_modifiers=True,
                                  export_uv=False, export_normals=False, export_colors="NONE",
                                  export_triangulated_mesh=False, forward_axis="Y", up_axis="Z", ascii_format=False)
    finally:
        for other in context.view_layer.objects:
            other.select_set(other in selected)
        context.view_layer.objects.active = active
    return vertex_count(context, obj)


def vertex_count(context, obj) -> int:
    """How many vertices ``obj`` has as its viewport modifiers evaluate it."""
    evaluated = obj.evaluated_get(context.evaluated_depsgraph_get())
    try:
        return len(evaluated.to_mesh().vertices)
    finally:
        evaluated.to_mesh_clear()


def export_host(context, obj, sculpt: Path, rest: Path, what: str) -> str:
    """Writes the sculpt to ``sculpt`` and its host at rest to ``rest`` when one is known; which
    host, in words ('' when it is to be estimated: nothing is written to ``rest``)."""
    multires = next((m for m in obj.modifiers if m.type == MULTIRES), None)
    if multires is not None:
        with mode(context, obj, "OBJECT"):  # a copy made in Sculpt Mode would say it is in it
            return export_multires(context, obj, multires, sculpt, rest, what)
    export_evaluated(context, obj, sculpt)
    base = context.scene.vdm_mitsuba.details_base
    if base is None:
        return ""
    if base == obj:
        raise UserError(f"{what}: the mesh at rest is {obj.name!r} itself: choose the mesh as it was before the "
                        "details")
    counts = vertex_count(context, obj), export_evaluated(context, base, rest)
    if counts[0] != counts[1]:
        rest.unlink()
        raise UserError(f"{what}: the mesh at rest {base.name!r} has {counts[1]} vertices, the sculpt {obj.name!r} "
                        f"{counts[0]}: choose the mesh the sculpt was made from (the same vertices)")
    return f"the mesh at rest {base.name!r}"


def export_multires(context, obj, multires, sculpt: Path, rest: Path, what: str) -> str:
    """The sculpt at ``multires``' sculpt level, and its base subdivided to that level."""
    level = multires.sculpt_levels
    if level == 0:
        raise UserError(f"{what}: the Multires of {obj.name!r} sculpts at level 0 (its base): subdivide it and "
                        "sculpt the details at a higher level")
    shown = {m.name: m.show_viewport for m in obj.modifiers}
    viewport = multires.levels
    try:  # the sculpt level alone, as Sculpt Mode shows it
        for m in obj.modifiers:
            m.show_viewport = m == multires
        multires.levels = level
        count = export_evaluated(context, obj, sculpt)
    finally:
        multires.levels = viewport
        for m in obj.modifiers:
            m.show_viewport = shown[m.name]
    copy = obj.copy()
    copy.data = obj.data.copy()
    copy.modifiers.clear()
    context.scene.collection.objects.link(copy)
    try:
        fresh = copy.modifiers.new("Multires", MULTIRES)
        for key in SETTINGS:
            setattr(fresh, key, getattr(multires, key))
        context.view_layer.objects.active = copy
        for _ in range(level):  # a fresh modifier's levels clamp to 0: subdivided as the artist did
            bpy.ops.object.multires_subdivide(modifier=fresh.name, mode="CATMULL_CLARK")
        at_rest = export_evaluated(context, copy, rest)
    finally:
        mesh = copy.data
        bpy.data.objects.remove(copy)
        bpy.data.meshes.remove(mesh)
        context.view_layer.objects.active = obj
    if at_rest != count:
        raise UserError(f"{what}: {obj.name!r}'s base subdivided to level {level} has {at_rest} vertices, its "
                        f"Multires at that level {count}: apply the modifiers above it, or choose the mesh at rest "
                        "in the panel")
    return f"the base of {obj.name!r} subdivided to its Multires sculpt level {level}"
