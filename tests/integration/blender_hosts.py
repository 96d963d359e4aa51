"""Real Blender, driven by test_pick_blender.py: ``BLENDER_PYTHON blender_hosts.py SPEC.json``.

Makes the curved hosts that ``pick`` is tested on, sculpts them with Blender's own VDM draw
brush and exports them as an artist would. Runs under the Python that has ``bpy`` (bpy and
numpy only). SPEC names:

- ``out``: a folder; ``script``: the make_brush.py of the VDM to dab (``blender-brush`` writes it);
- ``hosts``: NAME -> ``{"kind": "sphere", "radius", "subdivisions", "lowest"}`` (an icosphere's
  cap: the vertices below z = ``lowest`` deleted) or ``{"kind": "cylinder", "radius",
  "segments", "length", "rings"}`` (an open tube along Y, ``rings`` cuts along its length);
- ``sculpts``: each ``{"name", "host", "location", "radius", "decimate", "voxel", "dyntopo"}``: one
  dab at ``location`` (on the host, mesh units) of ``radius``, strength 1, constant falloff, area
  plane, on the host at rest; ``decimate`` (a ratio, or null) and ``voxel`` (a voxel size, or
  null) also write the sculpt re-tessellated; ``dyntopo`` (a detail per mesh unit, or null) dabs
  a copy of the host with Dynamic Topology on (constant detail), which re-tessellates what the
  stroke touches as it sculpts. Or
  ``"dabs"``: a list of ``{"location", "radius", "script"}``, dabbed in turn, each with the brush
  its own make_brush.py makes (``script`` left out: the brush already active).

It writes HOST_rest.ply / .obj (the host at rest, for ``--base``) and NAME.ply / .obj (the
sculpt), with Blender's exporters and their defaults (PLY Z up, OBJ Y up with UVs and normals),
NAME_decimated.ply / .obj (a Decimate modifier, collapse, applied) and NAME_voxel.ply / .obj
(a Remesh modifier, voxel) where asked, and
NAME_sculpted.npy (the (V, 3) sculpted vertices in Blender's order; HOST_rest.npy and
HOST_faces.npy the rest vertices and triangles), and prints one JSON line: Blender's version
and each file's vertex and polygon counts.

The view: the start-up file's viewport is a user perspective view, and the bpy module cannot
turn it (its matrices are recomputed only when it redraws, which never happens: SPEC section
6; RegionView3D.update crashes). So while it dabs, the object is turned by the view's own
rotation: in the mesh's coordinates the viewport is then Blender's top view (screen right +X,
up +Y, looking down -Z), as if the artist had pressed numpad 7. The turn is undone before the
export, which writes the mesh's coordinates.
"""
import json
import sys
from pathlib import Path

import bpy

# isort: split
import bmesh  # importable once bpy is
import numpy as np
from mathutils import Matrix, Vector

sys.path.insert(0, str(Path(__file__).resolve().parent))
import blender_dab  # beside this file, which Blender's Python does not put on sys.path


def sphere_cap(radius: float, subdivisions: int, lowest: float):
    bpy.ops.mesh.primitive_ico_sphere_add(subdivisions=subdivisions, radius=radius)
    obj = bpy.context.active_object
    with edited(obj) as mesh:
        bmesh.ops.delete(mesh, geom=[v for v in mesh.verts if v.co.z < lowest], context="VERTS")
    return obj


def tube(radius: float, segments: int, length: float, rings: int):
    """A cylinder without its caps along Y, ``rings`` cuts across its length (quads)."""
    bpy.ops.mesh.primitive_cylinder_add(vertices=segments, radius=radius, depth=length, end_fill_type="NOTHING",
                                        rotation=(np.pi / 2, 0, 0))
    bpy.ops.object.transform_apply(rotation=True)
    obj = bpy.context.active_object
    with edited(obj) as mesh:
        along = [e for e in mesh.edges if abs((e.verts[0].co - e.verts[1].co).y) > length / 2]
        bmesh.ops.subdivide_edges(mesh, edges=along, cuts=rings, use_grid_fill=True)
    return obj


class edited:
    """The object's mesh as a BMesh for a ``with`` block, written back at its end."""

    def __init__(self, obj):
        self.obj = obj

    def __enter__(self):
        self.mesh = bmesh.new()
        self.mesh.from_mesh(self.obj.data)
        return self.mesh

    def __exit__(self, *_):
        self.mesh.to_mesh(self.obj.data)
        self.mesh.free()
        self.obj.data.update()


HOSTS = {"sphere": sphere_cap, "cylinder": tube}


def positions(obj) -> np.ndarray:
    co = np.empty(len(obj.data.vertices) * 3, np.float32)
    obj.data.vertices.foreach_get("co", co)
    return co.reshape(-1, 3)


def triangles(obj) -> np.ndarray:
    """(F, 3) the mesh's polygons as triangle fans, in Blender's polygon order."""
    return np.array([(p.vertices[0], p.vertices[k], p.vertices[k + 1])
                     for p in obj.data.polygons for k in range(1, len(p.vertices) - 1)], np.int64)


def export(obj, path: Path) -> dict:
    """``obj`` alone written by Blender's exporter for ``path``'s suffix, with its defaults."""
    bpy.ops.object.select_all(action="DESELECT")
    obj.select_set(True)
    if path.suffix == ".obj":
        bpy.ops.wm.obj_export(filepath=str(path), export_selected_objects=True)
    else:
        bpy.ops.wm.ply_export(filepath=str(path), export_selected_objects=True)
    return {"vertices": len(obj.data.vertices), "polygons": len(obj.data.polygons)}


def export_both(obj, out: Path, stem: str) -> dict:
    return {f"{stem}{suffix}": export(obj, out / f"{stem}{suffix}") for suffix in (".ply", ".obj")}


def top_view_turn() -> Matrix:
    """The rotation that makes the viewport Blender's top view in an object's own coordinates:
    its columns the view's screen right, up and towards the viewer, in world coordinates."""
    right, up = (Vector(axis) for axis in blender_dab.view_axes(blender_dab.viewport()[1].spaces.active.region_3d))
    return Matrix((right, up, right.cross(up))).transposed().to_4x4()


def dab_once(obj, rest: np.ndarray, sculpt: dict) -> np.ndarray:
    """The host at ``rest`` dabbed once as ``sculpt`` says, in top view; its (V, 3) sculpted vertices."""
    obj.data.vertices.foreach_set("co", rest.ravel())
    obj.data.update()
    bpy.context.view_layer.objects.active = obj
    obj.matrix_world = top_view_turn()
    bpy.ops.object.mode_set(mode="SCULPT")
    window, area, region = blender_dab.viewport()
    if sculpt.get("dyntopo"):
        with bpy.context.temp_override(window=window, area=area, region=region):
            bpy.ops.sculpt.dynamic_topology_toggle()
        settings = bpy.context.scene.tool_settings.sculpt
        settings.detail_type_method, settings.constant_detail_resolution = "CONSTANT", sculpt["dyntopo"]
    # the stroke's location is in the object's own coordinates
    for one in sculpt.get("dabs", [sculpt]):
        if "script" in one:  # this dab's own brush, made and made active as an artist's Run Script does
            exec(compile(Path(one["script"]).read_text(), one["script"], "exec"), {"__name__": "__main__"})
        blender_dab.dab(window, area, region, one["location"], one["radius"], 1.0)
    bpy.ops.object.mode_set(mode="OBJECT")  # writes the strokes into the mesh
    obj.matrix_world = Matrix.Identity(4)
    return positions(obj)


def copied(obj):
    """A copy of ``obj`` and its mesh, in the scene."""
    copy = obj.copy()
    copy.data = obj.data.copy()
    bpy.context.scene.collection.objects.link(copy)
    return copy


def decimated(obj, ratio: float):
    """A copy of ``obj`` re-tessellated by a Decimate modifier (collapse, ``ratio``), applied."""
    copy = copied(obj)
    copy.modifiers.new("Decimate", "DECIMATE").ratio = ratio
    bpy.context.view_layer.objects.active = copy
    bpy.ops.object.modifier_apply(modifier="Decimate")
    return copy


def voxel_remeshed(obj, size: float):
    """A copy of ``obj`` remeshed by a Remesh modifier (voxel, ``size``), applied, as Sculpt Mode's
    Voxel Remesh does: every vertex new, spread evenly over the surface."""
    copy = obj.copy()
    copy.data = obj.data.copy()
    bpy.context.scene.collection.objects.link(copy)
    modifier = copy.modifiers.new("Remesh", "REMESH")
    modifier.mode, modifier.voxel_size = "VOXEL", size
    bpy.context.view_layer.objects.active = copy
    bpy.ops.object.modifier_apply(modifier="Remesh")
    return copy


def remove(obj):
    mesh = obj.data
    bpy.data.objects.remove(obj)
    bpy.data.meshes.remove(mesh)


def main(spec_path):
    spec = json.loads(Path(spec_path).read_text())
    out = Path(spec["out"])
    for obj in list(bpy.data.objects):  # the start-up file's cube, camera and light
        bpy.data.objects.remove(obj)
    blender_dab.make_mesh(np.zeros((3, 3), np.float32), np.array([[0, 1, 2]]))  # sculpt mode for the brush script
    exec(compile(Path(spec["script"]).read_text(), spec["script"], "exec"), {"__name__": "__main__"})
    bpy.ops.object.mode_set(mode="OBJECT")
    remove(bpy.data.objects["grid"])

    files, hosts = {}, {}
    for name, host in spec["hosts"].items():
        obj = HOSTS[host["kind"]](**{k: v for k, v in host.items() if k != "kind"})
        obj.name = name
        hosts[name] = obj, positions(obj)
        np.save(out / f"{name}_rest.npy", hosts[name][1])
        np.save(out / f"{name}_faces.npy", triangles(obj))
        files.update(export_both(obj, out, f"{name}_rest"))
    for sculpt in spec["sculpts"]:
        obj, rest = hosts[sculpt["host"]]
        if sculpt.get("dyntopo"):  # its stroke re-tessellates the mesh: the host itself is left as it is
            obj = copied(obj)
        np.save(out / f"{sculpt['name']}_sculpted.npy", dab_once(obj, rest, sculpt))
        files.update(export_both(obj, out, sculpt["name"]))
        if sculpt.get("decimate"):
            copy = decimated(obj, sculpt["decimate"])
            files.update(export_both(copy, out, f"{sculpt['name']}_decimated"))
            remove(copy)
        if sculpt.get("voxel"):
            copy = voxel_remeshed(obj, sculpt["voxel"])
            files.update(export_both(copy, out, f"{sculpt['name']}_voxel"))
            remove(copy)
        if sculpt.get("dyntopo"):
            remove(obj)
    print(json.dumps({"version": bpy.app.version_string, "files": files}))


if __name__ == "__main__":
    main(sys.argv[1])
