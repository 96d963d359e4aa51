"""What the add-on reads from and adds to the open file: the sculpt as a mesh file, a vertex
group as a region mask, and brushes (assets/in_blender.py's settings, shipped as blender_assets.py,
packed, marked as assets).

Facts this relies on (bpy 5.0.1): Blender's PLY exporter applies the object's modifiers and
transform (``apply_modifiers``, world coordinates) and writes UVs as ``s t``, Z up with
``forward_axis='Y', up_axis='Z'`` (SPEC section 6); area-plane mapping can only be set in sculpt
mode, and a brush asset of the open file is activated with ``brush.asset_activate``.
"""
import contextlib
import os
import shutil

import bpy
import numpy as np

from . import blender_assets

SOURCE = blender_assets.SOURCE  # a brush's custom properties: the EXR it came from,
AXES = "vdm_mitsuba_in_axes"  # and that EXR's channels


class UserError(Exception):
    """Something the artist can fix; its text is the one-line report."""


def sculpt_object(context, what: str):
    """The active object, which must be a mesh."""
    obj = context.active_object
    if obj is None:
        raise UserError(f"{what}: no active object: select the sculpted mesh")
    if obj.type != "MESH":
        raise UserError(f"{what}: {obj.name!r} is not a mesh (its type is {obj.type}): select the sculpted mesh")
    return obj


def export_sculpt(context, obj, path, polygons: bool = False) -> None:
    """Writes ``obj`` as Blender's PLY exporter does: modifiers and transform applied, UVs, Z up;
    ``polygons``: the mesh's own polygons instead, in Blender's order, without modifiers and UVs
    (a face's index in the file is its index in Blender, for ``pick --faces``)."""
    with mode(context, obj, "OBJECT"):
        selected = [o for o in context.view_layer.objects if o.select_get()]
        for other in selected:
            other.select_set(False)
        obj.select_set(True)
        try:
            bpy.ops.wm.ply_export(filepath=str(path), export_selected_objects=True, apply_modifiers=not polygons,
                                  export_uv=not polygons, export_normals=False, export_colors="NONE",
                                  export_triangulated_mesh=not polygons, forward_axis="Y", up_axis="Z",
                                  ascii_format=False)
        finally:
            obj.select_set(False)
            for other in selected:
                other.select_set(True)


def write_mask(obj, group: str, path) -> None:
    """The weights of vertex group ``group`` of ``obj`` as a square grey PNG region mask (white =
    free to move): each vertex at its UV (the brush plane's rest position), else at its (x, y)
    over [-1, 1]^2; the pixels between vertices take the nearest painted value."""
    mesh = obj.data
    index = obj.vertex_groups[group].index
    weights = np.array([next((g.weight for g in v.groups if g.group == index), 0.0) for v in mesh.vertices])
    if mesh.uv_layers.active is not None:
        corners = np.empty(len(mesh.loops) * 2, np.float32)
        mesh.uv_layers.active.data.foreach_get("uv", corners)
        vertex = np.empty(len(mesh.loops), np.int64)
        mesh.loops.foreach_get("vertex_index", vertex)
        uv = np.zeros((len(mesh.vertices), 2))
        np.add.at(uv, vertex, corners.reshape(-1, 2))
        uv /= np.maximum(np.bincount(vertex, minlength=len(mesh.vertices)), 1)[:, None]
    else:
        positions = np.empty(len(mesh.vertices) * 3, np.float32)
        mesh.vertices.foreach_get("co", positions)
        uv = (positions.reshape(-1, 3)[:, :2] + 1) / 2
    size = int(np.clip(round(np.sqrt(len(weights))), 16, 1024))  # about one vertex per pixel
    column = np.clip(np.rint(uv[:, 0] * (size - 1)), 0, size - 1).astype(int)
    row = np.clip(np.rint((1 - uv[:, 1]) * (size - 1)), 0, size - 1).astype(int)  # row 0: the brush's +Y edge
    total, count = np.zeros((size, size)), np.zeros((size, size))
    np.add.at(total, (row, column), weights)
    np.add.at(count, (row, column), 1)
    mask = np.where(count > 0, total / np.maximum(count, 1), np.nan)
    while np.isnan(mask).any():  # grow the painted pixels into the empty ones
        grown = mask.copy()
        for axis in (0, 1):
            for shift in (1, -1):
                neighbour = np.roll(mask, shift, axis)
                grown = np.where(np.isnan(grown), neighbour, grown)
        mask = grown
    image = bpy.data.images.new("vdm-mitsuba mask", size, size, alpha=False, is_data=True)
    try:
        rgba = np.ones((size, size, 4), np.float32)
        rgba[..., :3] = mask[::-1, :, None]  # Blender's rows start at the bottom
        image.pixels.foreach_set(rgba.ravel())
        image.filepath_raw, image.file_format = str(path), "PNG"
        image.save()
    finally:
        bpy.data.images.remove(image)


@contextlib.contextmanager
def mode(context, obj, wanted: str):
    """``obj``, made active, in mode ``wanted`` for a block, then back in its own (a sculpt in
    Sculpt Mode is exported from Object Mode, where its strokes are in the mesh)."""
    context.view_layer.objects.active = obj
    was = obj.mode
    if was != wanted:
        bpy.ops.object.mode_set(mode=wanted)
    try:
        yield
    finally:
        if obj.mode != was:
            bpy.ops.object.mode_set(mode=was)


def add_brush(context, name: str, exr, description: str, source, in_axes: str, sculpt=None):
    """A brush asset of the open file from EXR ``exr`` (what ``export`` wrote), activated as the
    sculpt brush on mesh ``sculpt`` (left in sculpt mode), or on a stand-in mesh removed
    afterwards. ``source`` and ``in_axes`` say what Save to Library hands to ``blender-library``.

    No brush replaces another: the brush made from the same ``source`` before is updated under
    its own name; else the brush is ``name``, or Blender's next free name (``Grid.001``) when
    that is taken."""
    source = str(source)
    own = blender_assets.own_brush(bpy, source)
    if own is not None:
        name = own.name
        blender_assets.remove_brush(bpy, own)
    stand_in = None
    if sculpt is None or sculpt.name not in context.view_layer.objects:
        was = context.active_object
        if was is not None and was.mode != "OBJECT":
            bpy.ops.object.mode_set(mode="OBJECT")
        stand_in = blender_assets.sculpt_object(bpy)
    else:
        context.view_layer.objects.active = sculpt
        if sculpt.mode != "SCULPT":
            bpy.ops.object.mode_set(mode="SCULPT")
    brush = blender_assets.make_brush_asset(bpy, name, str(exr), description)
    brush[SOURCE], brush[AXES] = source, in_axes
    bpy.ops.brush.asset_activate(asset_library_type="LOCAL", relative_asset_identifier="Brush/" + brush.name)
    if stand_in is not None:
        mesh = stand_in.data
        bpy.ops.object.mode_set(mode="OBJECT")
        bpy.data.objects.remove(stand_in)
        bpy.data.meshes.remove(mesh)
        if was is not None:
            context.view_layer.objects.active = was
    return brush


def vdm_brushes():
    """The open file's own brushes made by this add-on, with the EXRs they came from."""
    return [b for b in bpy.data.brushes if b.library is None and SOURCE in b]


# --- what a run makes in the open file when its last command has succeeded --------------------


def finish(run) -> None:
    """What ``run`` (runs.Run) makes, by the kind its record names: a brush, imported brushes, or
    nothing here (a library is written where it was asked for)."""
    FINISHES[run.finish["kind"]](run, run.finish)


def finish_brush(run, made: dict) -> None:
    """The brush from what export wrote (RUN/NAME_blender.exr)."""
    source = run.folder / made["exr"]
    add_brush(bpy.context, made["name"], source.with_name(source.stem + "_blender.exr"), made["description"],
              source, made["in_axes"], bpy.data.objects.get(made["sculpt"]) if made["sculpt"] else None)


def finish_import(run, made: dict) -> None:
    for k, (path, name) in enumerate(zip(made["sources"], made["names"], strict=True)):
        active = bpy.context.active_object
        add_brush(bpy.context, name, run.folder / f"{k}_blender.exr",
                  f"VDM brush imported by vdm-mitsuba from {path} (channels {made['in_axes']}).", path,
                  made["in_axes"], active if active is not None and active.type == "MESH" else None)


def finish_library(run, made: dict) -> None:
    shutil.rmtree(run.folder, ignore_errors=True)  # its work is in the library


def finish_harvest(run, made: dict) -> None:
    """The brushes of harvest's library (RUN/brushes/STEM.blend: one per detail, packed, in the
    catalog named after the sculpt) appended to the open file; their names into ``made``."""
    blend = run.folder / made["out"] / f"{made['stem']}.blend"
    if not blend.is_file():  # no detail found: harvest said the threshold it looked with
        raise UserError(run.last_line().replace(f"{run.folder}{os.sep}", ""))
    with bpy.data.libraries.load(str(blend), link=False, assets_only=True) as (found, loaded):
        loaded.brushes = list(found.brushes)
    for brush in loaded.brushes:
        brush[AXES] = "blender"  # its SOURCE is harvest's EXR, as Save to Library reads it
    made["brushes"] = sorted(brush.name for brush in loaded.brushes)  # harvest numbers them largest first


FINISHES = {"brush": finish_brush, "import": finish_import, "library": finish_library, "harvest": finish_harvest}
