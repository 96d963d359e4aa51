"""Inside Blender: the VDM sculpt brush settings, and a brush asset library written from brush EXRs.

This file runs under the Python that has ``bpy`` (Blender 5.0.1 from PyPI, in a venv of its own
since bpy pins numpy<2), so it imports only bpy, numpy and the standard library:

- ``blender-brush`` copies ``make_vdm_brush`` into the script it writes (assets/library.py), and the
  Blender extension ships this file and calls ``make_brush_asset`` (blender/addon/scene.py),
  so the brush settings have this one definition;
- ``blender-library`` runs ``BLENDER_PYTHON -P assets/in_blender.py SPEC.json`` (``-P`` keeps this
  package's folder off sys.path). SPEC names ``library`` (an existing .blend to add to, or null),
  ``save`` (where to write the result) and ``brushes``: each a ``name``, ``source`` (the EXR the
  brush is made from, absolute), ``exr`` (the exported brush, packed into the file), ``preview``
  (an .npy of (H, W, 3) floats in [0, 1], row 0 at the top; null: Blender's own thumbnail),
  ``description`` and ``catalog_id``.
  It prints one JSON line: the brushes added, those updated (made from the same source before)
  and all brush assets now in the file.

No brush replaces another: a brush knows the EXR it was made from (its ``SOURCE`` custom
property), a brush from the same EXR is updated under its own name, and a new one whose name is
taken gets Blender's next free name (``Grid.001``), as ``bpy.data.brushes.new`` gives it.

Facts this relies on (bpy 5.0.1, SPEC section 5): a brush made with ``brushes.new`` whose image is
loaded from a file and packed, marked with ``asset_mark`` and saved with ``save_as_mainfile``,
works from a custom asset library; area-plane mapping can only be set while an object is in
sculpt mode; an ID preview's pixels set from Python are kept in the file (8 bits per channel).
"""
import json
import sys
from pathlib import Path

SOURCE = "vdm_mitsuba_source"  # a brush's custom property: the EXR it was made from


def make_vdm_brush(bpy, name, exr):
    """A Draw sculpt brush ``name`` that displaces by the VDM in EXR file ``exr`` as baked (SPEC section 3).

    Needs an object in sculpt mode: Blender accepts area-plane mapping only there.
    """
    image = bpy.data.images.load(exr, check_existing=True)
    image.colorspace_settings.name = "Non-Color"  # displacements in brush radii, not colours
    texture = bpy.data.textures.new(name, type="IMAGE")
    texture.image = image
    texture.extension = "EXTEND"
    texture.use_clamp = False  # keep negative displacements

    brush = bpy.data.brushes.new(name, mode="SCULPT")  # a Draw brush
    brush.texture = texture
    brush.texture_slot.map_mode = "AREA_PLANE"
    brush.use_color_as_displacement = True
    if hasattr(brush, "curve_distance_falloff_preset"):  # Blender 5.0
        brush.curve_distance_falloff_preset = "CONSTANT"
    else:  # Blender 4.x
        brush.curve_preset = "CONSTANT"
    brush.stroke_method = "ANCHORED"  # click and drag: the drag sets the size; drag down for upright
    brush.strength = 1.0  # Blender squares the slider: 1 applies the displacements as baked
    return brush


def make_brush_asset(bpy, name, exr, description):
    """``make_vdm_brush`` with its image packed and named after the brush, marked as an asset of
    the open file with ``description`` (what blender-library and the Blender extension make)."""
    brush = make_vdm_brush(bpy, name, exr)
    image = brush.texture.image
    image.name = brush.name
    image.pack()  # the brush keeps working when the EXR moves or is deleted
    brush.asset_mark()
    brush.asset_data.description = description
    return brush


def remove_brush(bpy, brush):
    """Removes ``brush`` and its texture and image when nothing else uses them (so the names are free)."""
    texture = brush.texture
    bpy.data.brushes.remove(brush)
    if texture is not None and texture.users == 0:
        image = texture.image
        bpy.data.textures.remove(texture)
        if image is not None and image.users == 0:
            bpy.data.images.remove(image)


def own_brush(bpy, source):
    """The open file's own brush made from EXR ``source`` (a path as stored in ``SOURCE``), or None."""
    return next((b for b in bpy.data.brushes if b.library is None and b.get(SOURCE) == str(source)), None)


def set_preview(brush, pixels):
    """The asset's thumbnail from (H, W, 3) floats in [0, 1], row 0 at the top."""
    import numpy as np

    height, width, _ = pixels.shape
    rgba = np.ones((height, width, 4), np.float32)
    rgba[..., :3] = pixels[::-1]  # Blender's rows start at the bottom
    preview = brush.preview_ensure()
    preview.image_size = (width, height)
    preview.image_pixels_float.foreach_set(rgba.ravel())


def sculpt_object(bpy):
    """A one-triangle mesh object, active and in sculpt mode: where the brush settings can be made."""
    mesh = bpy.data.meshes.new("vdm-mitsuba sculpt")
    mesh.from_pydata([(0, 0, 0), (1, 0, 0), (0, 1, 0)], [], [(0, 1, 2)])
    obj = bpy.data.objects.new(mesh.name, mesh)
    bpy.context.scene.collection.objects.link(obj)
    bpy.context.view_layer.objects.active = obj
    bpy.ops.object.mode_set(mode="SCULPT")
    return obj


def write_library(bpy, spec):
    """Adds ``spec``'s brushes to its library file (or a new, empty one) and saves it to ``spec['save']``."""
    import numpy as np

    if spec["library"]:
        try:
            bpy.ops.wm.open_mainfile(filepath=spec["library"], load_ui=False)
        except RuntimeError as err:  # not a .blend, or one from a newer Blender
            return {"error": "Blender could not open it: " + " ".join(str(err).split())}
    else:
        bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.context.preferences.filepaths.save_version = 0  # no .blend1 backup of the temporary file
    names = {}  # entry index: the name of the brush it updates
    for k, entry in enumerate(spec["brushes"]):
        own = own_brush(bpy, entry["source"])
        if own is not None:
            names[k] = own.name
            remove_brush(bpy, own)
    obj = sculpt_object(bpy)
    added, updated = [], []
    # the updated brushes first, so each takes its own name back before a new brush could take it
    for k in sorted(range(len(spec["brushes"])), key=lambda k: k not in names):
        entry = spec["brushes"][k]
        brush = make_brush_asset(bpy, names.get(k, entry["name"]), entry["exr"], entry["description"])
        brush[SOURCE] = entry["source"]
        brush.asset_data.catalog_id = entry["catalog_id"]
        if entry["preview"] is not None:
            set_preview(brush, np.load(entry["preview"]))
        (updated if k in names else added).append(brush.name)
    bpy.ops.object.mode_set(mode="OBJECT")
    mesh = obj.data
    bpy.data.objects.remove(obj)
    bpy.data.meshes.remove(mesh)
    bpy.ops.wm.save_as_mainfile(filepath=spec["save"], check_existing=False)
    assets = sorted(b.name for b in bpy.data.brushes if b.asset_data is not None and b.library is None)
    return {"added": added, "updated": updated, "assets": assets}


def main(spec_path):
    import bpy

    report = write_library(bpy, json.loads(Path(spec_path).read_text()))
    print(json.dumps(report))
    sys.exit(2 if "error" in report else 0)


if __name__ == "__main__":  # PYTHON -P in_blender.py SPEC, or BLENDER -b --python in_blender.py -- SPEC
    main(sys.argv[sys.argv.index("--") + 1] if "--" in sys.argv else sys.argv[1])
