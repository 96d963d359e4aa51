"""Real Blender, driven by test_blender_extension.py: ``BLENDER_PYTHON blender_extension_driver.py SPEC.json``.

Runs under the Python that has ``bpy`` (.venv-blender), with BLENDER_USER_RESOURCES set to a
temporary folder by the test. It installs the extension zip with Blender's own installer, then
uses the add-on as a script would: each operator with ``wait=True``, the background path driven
by calling the add-on's timer function (the bpy module runs no event loop, SPEC section 6).
SPEC names ``zip``, ``out`` (a folder), ``model`` (the tiny model), ``guidance`` (the text
guidance's vdm-mitsuba, set in the add-on's Preferences), ``ear`` (scenes/ear.ply), ``plane``
(``vertices`` / ``faces`` .npy and ``dabs``), ``imports`` (EXRs), ``changed`` (an EXR copied over
the first import before it is imported again), ``missing`` (a guidance that does not exist) and
``flagged`` (a broken EXR in a folder named like flags).
It writes one JSON report to OUT/report.json, and ends as Blender quits; run again with
``--restarted`` it is the next Blender session on the same folders, and writes OUT/restarted.json.
"""
import importlib
import json
import shutil
import subprocess
import sys
import time
from pathlib import Path

import bpy
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))  # beside this file: blender_dab's sculpting, the hosts
import blender_dab
import blender_hosts

ADDON = "bl_ext.user_default.vdm_mitsuba"
TINY = dict(iterations=3, resolution=32, render_res=32, views=1, snapshot_every=0)


def attempt(operator, **properties) -> dict:
    """Calls ``operator``; its result, or the error it reported (Blender raises it as RuntimeError)."""
    before = local_brushes()
    runs_before = sorted(p.name for p in runs_folder().iterdir())
    try:
        outcome = {"result": sorted(operator(**properties))}
    except RuntimeError as err:
        outcome = {"error": str(err).strip()}
    return dict(outcome, new_brushes=sorted(set(local_brushes()) - set(before)),
                new_runs=sorted(set(p.name for p in runs_folder().iterdir()) - set(runs_before)))


def local_brushes() -> list:
    """The file's own brushes (sculpt mode links Blender's Essentials, such as Draw, the first time)."""
    return sorted(b.name for b in bpy.data.brushes if b.library is None)


def runs_folder() -> Path:
    return Path(bpy.utils.extension_path_user(ADDON, path="runs", create=True))


def grid(name: str, cuts: int, bump: float = 0.2):
    """A sculpted Grid: size 1 scaled by 2 (its transform is part of the sculpt), so the exported
    mesh is the plane of size 2 at the origin, Z up, that fit reads as brush space; a leaning bump
    that dies out well inside the brush radius (export's fade leaves it as it is)."""
    if bpy.context.object is not None and bpy.context.object.mode != "OBJECT":
        bpy.ops.object.mode_set(mode="OBJECT")
    bpy.ops.mesh.primitive_grid_add(x_subdivisions=cuts, y_subdivisions=cuts, size=1)
    obj = bpy.context.active_object
    obj.name, obj.scale = name, (2, 2, 2)
    co = np.empty(len(obj.data.vertices) * 3, np.float32)
    obj.data.vertices.foreach_get("co", co)
    co = co.reshape(-1, 3)
    height = bump * np.exp(-((2 * co[:, 0]) ** 2 + (2 * co[:, 1] + 0.2) ** 2) / 0.05)
    co[:, 2] += height
    co[:, 0] += 0.3 * height
    obj.data.vertices.foreach_set("co", co.ravel())
    obj.data.update()
    return obj


def activate(name: str):
    bpy.ops.brush.asset_activate(asset_library_type="LOCAL", relative_asset_identifier="Brush/" + name)
    return bpy.context.tool_settings.sculpt.brush


def brush_report(name: str) -> dict:
    brush = bpy.data.brushes[name]
    settings = blender_dab.brush_settings(brush)
    pixels, info = blender_dab.image_pixels(brush.texture.image)
    return dict(settings, source=brush["vdm_mitsuba_source"], in_axes=brush["vdm_mitsuba_in_axes"], pixels=pixels)


class Layout:
    """Records what the panel draws. Blender makes a UILayout only while it draws a region, which
    the bpy module never does (SPEC section 6), so this stands in for it; each property and
    operator property the panel names is looked up in Blender's own RNA, as a real layout would."""

    def __init__(self):
        self.drawn = []

    def box(self):
        return self

    def label(self, text="", icon="NONE"):
        self.drawn.append(["label", text])

    def prop(self, data, key, **_):
        self.drawn.append(["prop", data.bl_rna.properties[key].identifier])

    def prop_search(self, data, key, search_data, search_key):
        self.drawn.append(["prop", data.bl_rna.properties[key].identifier, search_key])

    def operator(self, idname, icon="NONE"):
        module, name = idname.split(".")
        rna = getattr(getattr(bpy.ops, module), name).get_rna_type()
        self.drawn.append(["operator", idname])
        drawn = self.drawn

        class Properties:
            def __setattr__(self, key, value):
                drawn.append(["set", idname, rna.properties[key].identifier])
        return Properties()

    def template_icon(self, icon_value, scale=1.0):
        image = next(i for i in bpy.data.images if i.preview is not None and i.preview.icon_id == icon_value)
        self.drawn.append(["image", bpy.path.abspath(image.filepath)])


def draw_panel() -> list:
    panel = type("Panel", (), {"layout": Layout()})()
    bpy.types.VDM_MITSUBA_PT_panel.draw(panel, bpy.context)
    return panel.layout.drawn


def drive(run_list, run, stop_at=None) -> list:
    """Calls the add-on's timer (runs.poll_runs) as Blender would until ``run`` ends (or reaches
    iteration ``stop_at``)."""
    seen = []
    while run_list.poll_runs() is not None and run.state == "running":
        seen.append(run.line())
        if stop_at is not None and run.iteration >= stop_at:
            break
        time.sleep(0.1)
    return seen


def main(spec_path):
    spec = json.loads(Path(spec_path).read_text())
    out = Path(spec["out"])
    report, arrays = {}, {}
    for obj in list(bpy.data.objects):  # the start-up file's cube, camera and light
        bpy.data.objects.remove(obj)
    report["install"] = sorted(bpy.ops.extensions.package_install_files(filepath=spec["zip"], repo="user_default",
                                                                        enable_on_install=True))
    run_list, weights = (importlib.import_module(f"{ADDON}.{name}") for name in ("runs", "weights"))
    preferences = bpy.context.preferences.addons[ADDON].preferences
    report["guidance"] = preferences.guidance
    report["panel"] = hasattr(bpy.types, "VDM_MITSUBA_PT_panel")
    report["python"] = python_of_runs(out)
    ops = bpy.ops.vdm_mitsuba
    rna = ops.brush_from_text.get_rna_type().properties  # Brush from Text's fields as Blender made them
    report["text_fields"] = {p.identifier: {"name": p.name, "default": p.default,
                                            **({"min": p.hard_min, "max": p.hard_max} if p.type in ("INT", "FLOAT")
                                               else {})}
                             for p in rna if p.identifier != "rna_type"}

    # 1. bad input: one line each, no brush, no run folder left
    bad = report["bad"] = {}
    report["panel_unset"] = draw_panel()  # how to get the text guidance, before there is one
    bad["no guidance"] = attempt(ops.brush_from_text, prompt="A horn", model=spec["model"], wait=True, **TINY)
    preferences.guidance = spec["guidance"]
    bad["no object"] = attempt(ops.brush_from_sculpt, wait=True)
    bpy.ops.object.empty_add()
    bad["not a mesh"] = attempt(ops.brush_from_text, prompt="A horn", init_from_sculpt=True, wait=True)
    points = bpy.data.meshes.new("points")
    points.from_pydata([(0, 0, 0), (0.5, 0, 0.1), (0, 0.5, 0)], [], [])
    bpy.context.scene.collection.objects.link(bpy.data.objects.new("points", points))
    bpy.context.view_layer.objects.active = bpy.data.objects["points"]
    bad["refused by fit"] = attempt(ops.brush_from_sculpt, resolution=128, wait=True)
    grid("Sculpt", 64)
    preferences.guidance = spec["missing"]
    bad["missing guidance"] = attempt(ops.brush_from_text, prompt="A horn", model=spec["model"], wait=True, **TINY)
    preferences.guidance = spec["guidance"]
    bad["prompt syntax"] = attempt(ops.brush_from_text, prompt="A (horn", model=spec["model"], wait=True, **TINY)
    for case, field in (("setting", {"cfg_scale": 0.0}), ("hint", {"device": "cuda"})):  # refused by generate
        bad[case] = attempt(ops.brush_from_text, prompt="A horn", model=spec["model"], wait=True, **TINY, **field)
    flagged = Path(spec["flagged"])
    bad["flagged path"] = attempt(ops.import_vdm, directory=str(flagged.parent), files=[{"name": flagged.name}],
                                  wait=True)

    # 2. the panel's weights line: the prompt's Compel weights, or its syntax error
    settings = bpy.context.scene.vdm_mitsuba
    bpy.context.scene.vdm_mitsuba.prompt = "A horn++ of a deer"  # its update starts prompt-weights
    other = bpy.data.scenes.new("other")
    other.vdm_mitsuba.prompt = "A (horn"
    while weights.poll_weights() is not None:
        time.sleep(0.2)
    report["weights"] = {"good": settings.weights, "bad": other.vdm_mitsuba.weights}
    bpy.data.scenes.remove(other)

    # 3. brush from sculpt, then a dab with it on the plane
    report["sculpt"] = attempt(ops.brush_from_sculpt, resolution=128, wait=True)
    report["sculpt"].update(mode=bpy.context.object.mode, active=bpy.context.tool_settings.sculpt.brush.name)
    report["sculpt"]["brush"] = brush_report("sculpt")
    arrays["sculpt_pixels"] = report["sculpt"]["brush"].pop("pixels")
    plane = spec["plane"]
    obj = blender_dab.make_mesh(np.load(plane["vertices"]), np.load(plane["faces"]))
    bpy.ops.object.mode_set(mode="SCULPT")
    activate("sculpt")
    report["sculpt"]["vertices"] = blender_dab.sculpt(obj, plane["dabs"], out / "sculpt_dab.npy")
    right, up = blender_dab.view_axes(blender_dab.viewport()[1].spaces.active.region_3d)
    report["sculpt"].update(view_right=right, view_up=up)

    # 4. brush from text: initial shape from the sculpt, mask from its painted vertex group
    sculpt = grid("Masked", 32)
    group = sculpt.vertex_groups.new(name="mask")
    for v in sculpt.data.vertices:
        group.add([v.index], 1.0 if v.co.x > 0 else 0.0, "REPLACE")
    report["text"] = attempt(ops.brush_from_text, prompt="A horn++ of a deer", model=spec["model"],
                             init_from_sculpt=True, mask_group="mask", mask_ratio="1", wait=True, **TINY)
    text = brush_report("A horn++ of a deer")
    arrays["text_pixels"] = text.pop("pixels")
    report["text"].update(brush=text, mode=sculpt.mode, active=bpy.context.tool_settings.sculpt.brush.name)

    # 5. import two EXRs at once, in the authors' channels
    imports = [Path(p) for p in spec["imports"]]
    report["import"] = attempt(ops.import_vdm, directory=str(imports[0].parent),
                               files=[{"name": p.name} for p in imports],
                               in_axes="text2vdm", wait=True)
    report["import"]["brushes"] = {}
    for name in report["import"]["new_brushes"]:
        info = brush_report(name)
        arrays[f"import_{name}"] = info.pop("pixels")
        report["import"]["brushes"][name] = info

    # 6. save the file's brushes to a registered asset library, then read it back
    bpy.context.preferences.filepaths.asset_libraries.new(name="vdm test", directory=spec["library"])
    report["library"] = attempt(ops.save_library, library="vdm test", filename="brushes", wait=True)
    blend = Path(spec["library"]) / "brushes.blend"
    with bpy.data.libraries.load(str(blend), assets_only=True) as (found, _):
        report["library"]["listed"] = sorted(found.brushes)
    with bpy.data.libraries.load(str(blend)) as (found, loaded):
        loaded.images = list(found.images)
    differences = {}
    for image in loaded.images:  # appended as NAME.001 beside this file's NAME
        mine = bpy.data.images[image.name.rsplit(".", 1)[0]]
        differences[mine.name] = float(np.abs(blender_dab.image_pixels(image)[0]
                                              - blender_dab.image_pixels(mine)[0]).max())
    report["library"]["image_differences"] = differences

    # 7. brush from selection (before the background runs, which must still run as Blender quits)
    report["selection"] = brush_from_selection(out)
    # 7b. brushes from details: a Multires sculpt through harvest
    report["details"] = brushes_from_details(arrays)

    # 8. no brush replaces another: the same object sculpted, brushed, sculpted anew and brushed
    # again gives two brushes; the same EXR imported again (changed on disk) updates its own brush
    twice = report["twice"] = {}
    obj = grid("Twice", 32)
    twice[0] = attempt(ops.brush_from_sculpt, resolution=128, wait=True)
    bpy.ops.object.mode_set(mode="OBJECT")  # the sculpt changed: its bump twice as tall
    co = np.empty(len(obj.data.vertices) * 3, np.float32)
    obj.data.vertices.foreach_get("co", co)
    co[2::3] *= 2
    obj.data.vertices.foreach_set("co", co)
    obj.data.update()
    twice[1] = attempt(ops.brush_from_sculpt, resolution=128, wait=True)
    for k in (0, 1):
        (name,) = twice[k]["new_brushes"]
        info = twice[k]["brush"] = brush_report(name)
        arrays[f"twice_{k}"] = info.pop("pixels")
    shutil.copy(spec["changed"], imports[0])
    again = report["import_again"] = attempt(ops.import_vdm, directory=str(imports[0].parent),
                                             files=[{"name": imports[0].name}], in_axes="text2vdm", wait=True)
    again["brush"] = brush_report(imports[0].stem)
    arrays["import_again"] = again["brush"].pop("pixels")
    again["named"] = sorted(b.name for b in bpy.data.brushes if b.library is None and b.name.startswith("bump"))

    # 8b. the ear sculpt (scenes/ear.ply, brush space) imported with Blender's PLY importer, brushed
    bpy.ops.object.mode_set(mode="OBJECT")
    bpy.ops.wm.ply_import(filepath=spec["ear"])
    report["ear"] = attempt(ops.brush_from_sculpt, resolution=128, wait=True)
    report["ear"]["source"] = bpy.data.brushes["ear"]["vdm_mitsuba_source"]

    # 9. the background path: driven to its end; and cancelled part-way (through its stop file),
    # resumed, and still running when Blender quits
    long = dict(TINY, iterations=60, snapshot_every=5)  # long enough that the driver sees it at iteration 6 and 11
    background = report["background"] = attempt(ops.brush_from_text, prompt="A dragon scale surface",
                                                 model=spec["model"], **long)
    run = run_list.latest()
    background["timer"] = bpy.app.timers.is_registered(run_list.poll_runs)
    background["statuses"] = drive(run_list, run)
    background.update(state=run.state, exr=str(run.output(0)), snapshot=str(run.snapshot()),
                      brush=bpy.data.brushes["A dragon scale surface"]["vdm_mitsuba_source"])
    cancelled = report["cancelled"] = attempt(ops.brush_from_text, prompt="A dragon scale surface",
                                              model=spec["model"], **long)
    run = run_list.latest()
    drive(run_list, run, stop_at=6)  # after the first snapshot
    ops.cancel()
    cancelled["stop_file"] = run.stop_file().is_file()  # the request, in the run folder
    cancelled["statuses"] = drive(run_list, run)
    cancelled.update(state=run.state, message=run.message, checkpoint=str(run.checkpoint()),
                     checkpoint_kept=run.checkpoint() is not None, stop_file_after=run.stop_file().is_file(),
                     status=run.status())
    bpy.context.scene.vdm_mitsuba.mask_group = "mask"
    report["panel_draw"] = draw_panel()
    report["resumed"] = attempt(ops.resume)  # in the background, past its next checkpoint, then Blender quits
    drive(run_list, run, stop_at=11)
    report["quit"] = {"folder": run.folder.name, "iteration": run.iteration, "state": run.state}

    # 10. a run stopped between its commands (two imports, cancelled during the first), cleared next session
    between = report["between"] = attempt(ops.import_vdm, directory=str(imports[0].parent),
                                          files=[{"name": p.name} for p in imports], in_axes="blender")
    stopped = run_list.latest()
    ops.cancel(folder=stopped.folder.name)
    drive(run_list, stopped)
    between.update(state=stopped.state, message=stopped.message, step=stopped.step, folder=stopped.folder.name)

    # 11. a run whose Blender never saw it end (killed mid-run: nothing asked it to stop): its first
    # command goes on alone, and the next Blender starts the one left (generate, then export)
    orphan = report["orphan"] = attempt(ops.brush_from_text, prompt="A knot of wood", model=spec["model"],
                                        **dict(TINY, iterations=20))
    run = run_list.latest()
    run_list.RUNS.remove(run)  # this Blender forgets it, as a killed one does
    orphan.update(folder=run.folder.name, step=run.step, commands=[step[0] for step in run.steps])

    report["runs"] = sorted(p.name for p in runs_folder().iterdir())
    report["runs_folder"] = str(runs_folder())
    np.savez(out / "arrays.npz", **arrays)
    (out / "report.json").write_text(json.dumps(report, indent=1))
    bpy.utils._on_exit()  # what Blender calls as it quits (WM_exit_ex; the bpy module does not): add-ons unregister


def python_of_runs(out: Path) -> dict:
    """What the add-on's runs of fit, pick and export run on: the interpreter and environment of
    its command line, asked which numpy, scipy, libigl, OpenEXR and vdm_mitsuba it imports; and
    the numpy of this Blender."""
    runs = importlib.import_module(ADDON + ".runs")
    argv, env = runs.command_line(["fit"], "", out / "error.json")
    probe = ("import json, numpy, scipy, igl, OpenEXR, PIL, vdm_mitsuba; print(json.dumps({m.__name__: "
             "[getattr(m, '__version__', ''), m.__file__] for m in (numpy, scipy, igl, OpenEXR, PIL, vdm_mitsuba)}))")
    done = subprocess.run([*argv[:2], "-c", probe], env=env, capture_output=True, text=True, cwd=out)
    import numpy

    return {"argv": argv[:4], "sys_executable": sys.executable, "modules": json.loads(done.stdout or "{}"),
            "stderr": done.stderr, "blender_numpy": [numpy.__version__, numpy.__file__],
            "wheels": sorted(p.name for p in Path(runs.wheels_folder()).iterdir())}


def restarted(spec_path):
    """A second Blender on the same user folder and runs folder: the runs of the first are listed
    again; the one running when it quit is resumed to its end, the stopped import cleared, the one
    it forgot finished."""
    spec = json.loads(Path(spec_path).read_text())
    out = Path(spec["out"])
    first = json.loads((out / "report.json").read_text())
    if ADDON not in bpy.context.preferences.addons:
        bpy.ops.preferences.addon_enable(module=ADDON)
    bpy.context.preferences.addons[ADDON].preferences.guidance = spec["guidance"]  # unsaved preferences: set again
    run_list = importlib.import_module(ADDON + ".runs")
    ops = bpy.ops.vdm_mitsuba
    runs = {run.folder.name: run for run in run_list.known_runs()}
    report = {"listed": {name: run.state for name, run in runs.items()}}
    quit_run = runs[first["quit"]["folder"]]
    drive(run_list, quit_run)  # it may still be finishing its iteration when this Blender starts
    report["quit_run"] = {"state": quit_run.state, "message": quit_run.message, "iteration": quit_run.iteration}
    report["resumed"] = attempt(ops.resume, folder=quit_run.folder.name, wait=True)
    report["resumed"].update(state=quit_run.state, exr=str(quit_run.output(0)),
                             brush=bpy.data.brushes["A dragon scale surface"]["vdm_mitsuba_source"])
    report["cleared"] = attempt(ops.clear, folder=first["between"]["folder"])
    report["cleared"]["gone"] = not (runs_folder() / first["between"]["folder"]).exists()
    orphan = runs[first["orphan"]["folder"]]
    report["orphan"] = {"listed": report["listed"][orphan.folder.name]}
    drive(run_list, orphan)
    brush = bpy.data.brushes.get("A knot of wood")
    report["orphan"].update(state=orphan.state, message=orphan.message, step=orphan.step, exr=str(orphan.output(0)),
                            brush=brush["vdm_mitsuba_source"] if brush is not None else None)
    report["runs"] = sorted(p.name for p in runs_folder().iterdir())
    (out / "restarted.json").write_text(json.dumps(report, indent=1))


def brush_from_selection(out: Path) -> dict:
    """7. Brush from Selection on an icosphere cap sculpted with the Sculpt brush, then moved,
    turned and scaled (pick works in the exported world coordinates): the faces around the dab
    selected in Edit Mode, the 3D cursor on them, run in the viewport; the cursor away, run with
    no 3D view (the selection's centre, top view); and bad input. Writes the sculpt's world
    vertices, its triangles and the selected faces as OUT/selection_*.npy."""
    ops, assets = bpy.ops.vdm_mitsuba, importlib.import_module(ADDON + ".blender_assets")
    bpy.ops.object.mode_set(mode="OBJECT")
    obj = blender_hosts.sphere_cap(radius=3, subdivisions=7, lowest=0.5)
    obj.name = "Cap"
    bpy.ops.object.mode_set(mode="SCULPT")
    activate("sculpt")  # the VDM brush step 3 made
    bpy.ops.object.mode_set(mode="OBJECT")
    rest, location = blender_hosts.positions(obj), np.array([0.4, -0.3, np.sqrt(9 - 0.25)])
    blender_hosts.dab_once(obj, rest, {"location": location.tolist(), "radius": 1.0})
    obj.location, obj.rotation_euler, obj.scale = (1.0, -2.0, 0.5), (0.4, -0.3, 0.2), (1.5, 1.5, 1.5)
    bpy.context.view_layer.update()  # matrix_world
    transform = np.array(obj.matrix_world)
    world = blender_hosts.positions(obj) @ transform[:3, :3].T + transform[:3, 3]
    triangles = blender_hosts.triangles(obj)  # the cap's polygons are triangles: the same numbers
    inside = np.linalg.norm(rest - location, axis=1) < 0.95
    selected = np.flatnonzero(inside[triangles].all(axis=1))
    np.save(out / "selection_vertices.npy", world)
    np.save(out / "selection_triangles.npy", triangles)
    np.save(out / "selection_faces.npy", selected)
    report = {"bad": {}}
    report["bad"]["object mode"] = attempt(ops.brush_from_selection, resolution=128, wait=True)

    def select(faces):
        """Exactly ``faces`` selected in Edit Mode, face select mode (a new primitive has everything selected)."""
        bpy.ops.object.mode_set(mode="EDIT")
        bpy.context.tool_settings.mesh_select_mode = (False, False, True)
        bpy.ops.mesh.select_all(action="DESELECT")
        bpy.ops.object.mode_set(mode="OBJECT")
        chosen = np.zeros(len(obj.data.polygons), bool)
        chosen[faces] = True
        obj.data.polygons.foreach_set("select", chosen)  # held in Edit Mode (SPEC section 7)
        bpy.ops.object.mode_set(mode="EDIT")

    select([])
    report["bad"]["nothing selected"] = attempt(ops.brush_from_selection, resolution=128, wait=True)
    select(np.arange(len(obj.data.polygons)))  # the whole cap: no surface around it for the host
    report["bad"]["refused by pick"] = attempt(ops.brush_from_selection, resolution=128, wait=True)
    select(selected)
    obj.modifiers.new("Subdivision", "SUBSURF")
    report["bad"]["modifier"] = attempt(ops.brush_from_selection, resolution=128, wait=True)
    obj.modifiers.remove(obj.modifiers["Subdivision"])
    window, area, region = blender_dab.viewport()
    nearest = selected[np.argmin(np.linalg.norm(rest[triangles[selected]].mean(axis=1) - location, axis=1))]
    cases = {"viewport": (world[triangles[nearest]].mean(axis=0), {"window": window, "area": area, "region": region}),
             "no view": (np.zeros(3), {})}
    for case, (cursor, override) in cases.items():
        bpy.context.scene.cursor.location = cursor
        with bpy.context.temp_override(**override):
            report[case] = attempt(ops.brush_from_selection, resolution=128, wait=True)
        (name,) = report[case]["new_brushes"]  # named as its EXR is (naming.brush_name)
        report[case].update(cursor=cursor.tolist(), mode=obj.mode, active=bpy.context.tool_settings.sculpt.brush.name,
                            brush={k: v for k, v in brush_report(name).items() if k != "pixels"})
        brush = bpy.data.brushes[name]
        np.save(out / f"selection_{case}_pixels.npy", blender_dab.image_pixels(brush.texture.image)[0])
        assets.remove_brush(bpy, brush)  # the next case's brush is new whether or not names are reused
        bpy.ops.object.mode_set(mode="EDIT")
    # the screen axes Blender's strokes use (blender_dab.view_axes: the inverse perspective matrix)
    right, up = blender_dab.view_axes(area.spaces.active.region_3d)
    report["viewport"].update(right=right, up=up)
    # the cap unturned (moved and scaled still): in top view the brush's axes are the dab's, so the
    # brush is the dabbed VDM; the cursor at the dab's centre on the host at rest, on the sculpted
    # surface above that centre, and away from the selection
    bpy.ops.object.mode_set(mode="OBJECT")
    obj.rotation_euler = (0.0, 0.0, 0.0)
    bpy.context.view_layer.update()
    transform = np.array(obj.matrix_world)
    normal = location / np.linalg.norm(location)  # the sphere's, at the dab
    hit, top, *_ = obj.ray_cast(tuple(location + 2 * normal), tuple(-normal))
    assert hit
    cursors = {"at rest": location, "on top": np.array(top), "away": location + 0.9 * np.array([1.0, -1.0, 0.0])}
    report["dabbed"] = {"centre": (transform[:3, :3] @ location + transform[:3, 3]).tolist(), "radius": 1.5}
    for case, cursor in cursors.items():
        world_cursor = transform[:3, :3] @ cursor + transform[:3, 3]
        bpy.context.scene.cursor.location = world_cursor
        bpy.ops.object.mode_set(mode="EDIT")
        outcome = report["dabbed"][case] = attempt(ops.brush_from_selection, resolution=128, wait=True)
        (name,) = outcome["new_brushes"]
        brush = bpy.data.brushes[name]
        outcome.update(cursor=world_cursor.tolist(), source=brush["vdm_mitsuba_source"],
                       description=brush.asset_data.description)
        assets.remove_brush(bpy, brush)
    bpy.ops.object.mode_set(mode="OBJECT")
    bpy.ops.mesh.primitive_ico_sphere_add(subdivisions=2)  # closed: every face selected has no border
    bpy.ops.object.mode_set(mode="EDIT")
    bpy.ops.mesh.select_all(action="SELECT")
    report["bad"]["closed"] = attempt(ops.brush_from_selection, resolution=128, wait=True)
    return report


def brushes_from_details(arrays: dict) -> dict:
    """7b. Brushes from Details on a Multires sculpt: a grid plane, its Multires subdivided three
    times, two dabs of step 3's brush at its sculpt level; then a mesh at rest chosen in the panel
    whose vertices are not the sculpt's, and a flat grid (no detail). The brushes' pixels into
    ``arrays`` (details_NAME)."""
    ops = bpy.ops.vdm_mitsuba
    bpy.ops.object.mode_set(mode="OBJECT")
    bpy.ops.mesh.primitive_grid_add(x_subdivisions=16, y_subdivisions=16, size=4, location=(0, 0, 0))  # not the cursor
    obj = bpy.context.active_object
    obj.name = "Knobs"
    obj.modifiers.new("Multires", "MULTIRES")
    for _ in range(3):
        bpy.ops.object.multires_subdivide(modifier="Multires", mode="CATMULL_CLARK")
    bpy.ops.object.mode_set(mode="SCULPT")
    activate("sculpt")
    blender_dab.build_curve_tables(bpy.context.tool_settings.sculpt.brush)
    window, area, region = blender_dab.viewport()
    dabs = [((-0.8, 0.4, 0.0), 0.6), ((0.9, -0.6, 0.0), 0.45)]
    for location, radius in dabs:
        blender_dab.dab(window, area, region, location, radius, 1.0)
    multires = obj.modifiers["Multires"]
    report = {"levels": [multires.levels, multires.sculpt_levels, multires.total_levels], "dabs": dabs}
    before = set(runs_folder().iterdir())
    report["multires"] = attempt(ops.brushes_from_details, resolution=128, wait=True)
    (folder,) = set(runs_folder().iterdir()) - before
    report["folder"] = str(folder)
    report["record"] = json.loads((folder / "run.json").read_text())["finish"]
    report["brushes"] = {}
    for name in report["multires"]["new_brushes"]:
        brush = bpy.data.brushes[name]
        pixels, _ = blender_dab.image_pixels(brush.texture.image)
        arrays[f"details_{name}"] = pixels
        report["brushes"][name] = {"source": brush["vdm_mitsuba_source"], "is_asset": brush.asset_data is not None,
                                   "catalog_id": brush.asset_data.catalog_id if brush.asset_data else None,
                                   "packed": brush.texture.image.packed_file is not None}
    bpy.ops.object.mode_set(mode="OBJECT")
    bpy.ops.mesh.primitive_grid_add(x_subdivisions=8, y_subdivisions=8, size=2)
    bpy.context.active_object.name = "Plain"
    bpy.context.scene.vdm_mitsuba.details_base = obj  # the multires' base: 289 vertices, not the plain one's 64
    report["bad"] = {"other vertices": attempt(ops.brushes_from_details, resolution=128, wait=True)}
    bpy.context.scene.vdm_mitsuba.details_base = None
    report["bad"]["no detail"] = attempt(ops.brushes_from_details, resolution=128, wait=True)  # flat, estimated
    return report


if __name__ == "__main__":
    (restarted if sys.argv[2:] == ["--restarted"] else main)(sys.argv[1])
