"""The Blender extension in real Blender 5.0.1 (.venv-blender): the linux-x64 zip that
``vdm-mitsuba blender-extension`` builds (its wheels fetched from the package index once, into
the user's cache) installed with Blender's own installer, enabled, and used as a script would
(blender_extension_driver.py: one Blender process for every check, then a second on the same
folders, as Blender started again). Blender runs bare: a fresh user folder and home, PATH the
system's alone, none of this project's variables, its Python nothing but bpy and its own
dependencies; the brushes from sculpts, selections and files run on the zip's wheels, and the
text guidance is this checkout (a two-line vdm-mitsuba script set in the add-on's Preferences).
Skipped without Blender, failed instead under VDM_REQUIRE_BLENDER=1."""
import json
import os
import re
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from test_blender import blender_python

from vdm_mitsuba.blender.extension import PLATFORMS, SHARED, build_extension, built, panel_options
from vdm_mitsuba.cli import main
from vdm_mitsuba.cli.extension import command_flags
from vdm_mitsuba.diffusion import DEFAULT_MODEL, NEGATIVE_PROMPT
from vdm_mitsuba.errors import InputError
from vdm_mitsuba.exchange.export import export_brush
from vdm_mitsuba.exchange.images import read_exr, write_exr
from vdm_mitsuba.exchange.meshes import read_mesh_file
from vdm_mitsuba.initial import load_mask, spike_vdm
from vdm_mitsuba.stamp import Dab, builtin_mesh, stamp

ROOT = Path(__file__).resolve().parents[2]
DRIVER = Path(__file__).with_name("blender_extension_driver.py")
DABS = [Dab((0.1, -0.2, 0.0), 0.8, 1.0)]
# Blender's user folder, so every run folder, sculpt and brush path has a space and a non-ASCII letter
USER = "blender user ü"


@pytest.fixture(scope="module")
def linux_zip(tmp_path_factory):
    """The linux-x64 zip, as `vdm-mitsuba blender-extension --platform linux-x64` writes it."""
    tmp = tmp_path_factory.mktemp("zips")
    assert main(["blender-extension", "--out", str(tmp), "--platform", "linux-x64"]) == 0
    (path,) = tmp.glob("*.zip")
    return path


@pytest.fixture(scope="module")
def extension(tmp_path_factory, tiny_model, linux_zip):
    python = blender_python()
    tmp = tmp_path_factory.mktemp("extension")
    zipped = linux_zip
    guidance = tmp / "guidance" / "vdm-mitsuba"  # the text guidance: this checkout, as an artist's environment
    guidance.parent.mkdir()
    guidance.write_text(f'#!/bin/sh\nPYTHONPATH="{ROOT}" exec "{sys.executable}" -m vdm_mitsuba.cli "$@"\n')
    guidance.chmod(0o755)
    vertices, faces = builtin_mesh("plane")
    np.save(tmp / "plane_vertices.npy", vertices)
    np.save(tmp / "plane_faces.npy", faces)
    imports, library, flagged = tmp / "imports", tmp / "library", tmp / "size=2 device=cpu --x"
    for folder in (imports, library, flagged):
        folder.mkdir()
    (flagged / "bad.exr").write_bytes(b"not an EXR")  # a path that reads like flags reaches the report as it is
    shutil.copy(ROOT / "scenes" / "leaning_bump.exr", imports / "bump.exr")
    write_exr(imports / "horn.exr", spike_vdm(128)[..., [0, 2, 1]] * np.float32([-1, 1, 1]))  # the authors' axes
    (imports / "horn.toml").write_text('[guidance]\nprompt = "a spiral  horn"\n')
    write_exr(tmp / "bump_changed.exr", 0.5 * read_exr(imports / "bump.exr"))  # copied over bump.exr, imported again
    spec = {"zip": str(zipped), "out": str(tmp), "model": str(tiny_model), "library": str(library),
            "guidance": str(guidance), "ear": str(ROOT / "scenes" / "ear.ply"),
            "imports": [str(imports / "bump.exr"), str(imports / "horn.exr")], "changed": str(tmp / "bump_changed.exr"),
            "missing": str(tmp / "nowhere" / "vdm-mitsuba"), "flagged": str(flagged / "bad.exr"),
            "plane": {"vertices": str(tmp / "plane_vertices.npy"), "faces": str(tmp / "plane_faces.npy"),
                      "dabs": [{"location": d.location, "radius": d.radius, "strength": d.strength} for d in DABS]}}
    (tmp / "spec.json").write_text(json.dumps(spec))
    # bare: no venv on PATH, no variable of this project; one thread: the tiny model's runs are
    # quicker, and the same in every process (SPEC section 6)
    (tmp / "home").mkdir()
    env = {"PATH": "/usr/bin:/bin", "HOME": str(tmp / "home"), "LANG": "C.UTF-8",
           "BLENDER_USER_RESOURCES": str(tmp / USER), "OMP_NUM_THREADS": "1"}
    for session in ([], ["--restarted"]):  # the second: Blender started again on the same folders
        done = subprocess.run([python, str(DRIVER), str(tmp / "spec.json"), *session], env=env, capture_output=True,
                              text=True, timeout=900)
        assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    with np.load(tmp / "arrays.npz") as arrays:
        return {"report": json.loads((tmp / "report.json").read_text()), "arrays": dict(arrays), "tmp": tmp,
                "imports": imports, "restarted": json.loads((tmp / "restarted.json").read_text()),
                "imported": {"horn": imports / "horn.exr", "bump": ROOT / "scenes" / "leaning_bump.exr"}}


def validator() -> Path | None:
    """Blender's own extension validator (bl_pkg's blender_ext.py, in the bpy wheel of .venv-blender)."""
    found = sorted(ROOT.glob(".venv-blender/lib/python3.*/site-packages/bpy/*/scripts/addons_core/bl_pkg/cli/"
                             "blender_ext.py"))
    return found[-1] if found else None


def check_zip(path: Path, platform: str) -> int:
    """One platform's zip as extensions.blender.org takes it: Blender's validator passes it; its
    manifest names that one platform and lists every wheel it holds, each with tags of that
    platform (or none) for Python 3.11 and 3.13, this package's own among them and numpy not; it
    names no path of the machine that built it; at most 150 MB. Its size."""
    python = ROOT / ".venv-blender" / "bin" / "python"
    if validator() is None:
        if os.environ.get("VDM_REQUIRE_BLENDER") == "1":
            pytest.fail("no .venv-blender with Blender's blender_ext.py (run: bash scripts/setup_blender.sh)")
        pytest.skip("no .venv-blender with Blender's blender_ext.py (run: bash scripts/setup_blender.sh)")
    done = subprocess.run([str(python), str(validator()), "validate", str(path)], capture_output=True, text=True)
    assert done.returncode == 0 and "Success" in done.stdout, done.stdout + done.stderr
    with zipfile.ZipFile(path) as archive:
        import tomllib

        manifest = tomllib.loads(archive.read("blender_manifest.toml").decode())
        held = sorted(name for name in archive.namelist() if name.startswith("wheels/"))
        assert manifest["platforms"] == [platform]
        assert sorted(w.removeprefix("./") for w in manifest["wheels"]) == held
        tags = {name.split("/")[-1].removesuffix(".whl").split("-")[-1] for name in held}
        wanted = {"windows-x64": ("win_amd64",), "macos-arm64": ("macosx_", "arm64"),
                  "macos-x64": ("macosx_", "x86_64"), "linux-x64": ("manylinux", "x86_64")}[platform]
        assert all(tag == "any" or (tag.startswith(wanted[0]) and tag.endswith(wanted[-1])) for tag in tags), tags
        names = {name.split("/")[-1].split("-")[0].lower() for name in held}
        assert names == {"vdm_mitsuba", "scipy", "openexr", "libigl", "pillow", "tqdm", "tomli_w"}, names
        pythons = {name.split("-")[-3] for name in held if not name.endswith("-none-any.whl")}
        assert {"cp311", "cp313"} <= pythons | {"cp312"} and "cp311" in pythons, pythons  # libigl: cp312-abi3
        here = [str(ROOT), sys.prefix, str(Path.home()), str(path.parent)]
        for name in archive.namelist():
            data = archive.read(name)
            if name.endswith("vdm_mitsuba-0.1.0-py3-none-any.whl"):
                import io

                with zipfile.ZipFile(io.BytesIO(data)) as wheel:
                    data = b"".join(wheel.read(n) for n in wheel.namelist())
            elif name.endswith(".whl"):
                continue  # the index's own wheels, unmodified
            for place in here:
                assert place.encode() not in data, (name, place)
    size = path.stat().st_size
    assert size <= 150 * 2 ** 20, size
    return size


def test_zip_holds_the_add_on_and_what_it_shares_with_the_package(linux_zip):
    """The brush settings, names and sizes and the errors' wording are the package's own modules;
    options, limits, the snapshot interval and the run folder's file names its tables'."""
    assert linux_zip.name == "vdm_mitsuba-0.1.0-linux_x64.zip"
    print(f"{linux_zip.name}: {check_zip(linux_zip, 'linux-x64') / 2 ** 20:.1f} MB")
    with zipfile.ZipFile(linux_zip) as archive:
        manifest = archive.read("blender_manifest.toml").decode()
        for module, name in SHARED.items():
            assert archive.read(name) == Path(module.__file__).read_bytes(), name
        assert set(SHARED.values()) == {"blender_assets.py", "naming.py", "wording.py", "retry.py"}
        described = json.loads(archive.read("built.json"))
        assert described == built(command_flags()) and described["options"] == panel_options()
        assert described["flags"]["pick"]["up_axis"] == "--up-axis" and described["flags"][""]["error_json"]
        assert (described["fit_resolution"]["min"], described["fit_resolution"]["max"]) == (8, None)
        assert described["snapshot_every"]["default"] == 500
        assert described["run_files"] == {"status": ".status.json", "stop": ".stop"}
        assert described["text_commands"] == ["generate", "prompt-weights"]
        assert "__init__.py" in archive.namelist()
    assert 'type = "add-on"' in manifest and 'blender_version_min = "4.3.0"' in manifest
    assert 'license = ["SPDX:GPL-3.0-or-later"]' in manifest


@pytest.mark.slow
def test_a_zip_for_every_platform(tmp_path):
    """All four zips, their wheels fetched for each platform's tags (a minute the first time)."""
    assert main(["blender-extension", "--out", str(tmp_path), "--platform", "all"]) == 0
    for platform in PLATFORMS:
        path = tmp_path / f"vdm_mitsuba-0.1.0-{platform.replace('-', '_')}.zip"
        print(f"{path.name}: {check_zip(path, platform) / 2 ** 20:.1f} MB")


def test_the_add_on_imports_only_bpy_numpy_and_the_standard_library():
    """Blender's Python has none of this package's dependencies (bpy 5.0's own venv, numpy<2)."""
    import ast
    import sys

    for module in sorted((ROOT / "vdm_mitsuba" / "blender" / "addon").glob("*.py")):
        for node in ast.walk(ast.parse(module.read_text())):
            if isinstance(node, ast.Import | ast.ImportFrom) and not getattr(node, "level", 0):
                names = [node.module] if isinstance(node, ast.ImportFrom) else [a.name for a in node.names]
                for name in names:
                    top = name.split(".")[0]
                    assert top in ("bpy", "numpy") or top in sys.stdlib_module_names, (module.name, name)


def test_installed_with_blenders_installer(extension):
    report = extension["report"]
    assert report["install"] == ["FINISHED"] and report["panel"]
    assert report["guidance"] == ""  # none until the artist sets one
    assert report["runs_folder"].startswith(str(extension["tmp"] / USER))  # not the user's configuration


def test_runs_are_blenders_own_python_on_the_zips_wheels_with_blenders_numpy(extension):
    """fit, pick and export run as Blender's Python (sys.executable) -P -m vdm_mitsuba.cli, importing
    the package, scipy, libigl, OpenEXR and pillow from the wheels Blender installed out of the zip
    and numpy from Blender's own Python (1.26 in bpy 5.0.1): the extension carries none."""
    python, tmp = extension["report"]["python"], extension["tmp"]
    blender = Path(blender_python())
    assert python["argv"] == [python["sys_executable"], "-P", "-m", "vdm_mitsuba.cli"], python
    assert Path(python["sys_executable"]).parent == blender.parent, python
    modules = python["modules"]
    assert modules, python["stderr"]
    assert modules["numpy"] == python["blender_numpy"] and modules["numpy"][0].startswith("1.26."), modules["numpy"]
    assert Path(modules["numpy"][1]).is_relative_to(blender.parents[1]), modules["numpy"]  # .venv-blender's
    wheels = tmp / USER / "extensions" / ".local"
    for name in ("scipy", "igl", "OpenEXR", "PIL", "vdm_mitsuba"):
        assert Path(modules[name][1]).is_relative_to(wheels), (name, modules[name])
    assert "numpy" not in python["wheels"] and "vdm_mitsuba" in python["wheels"], python["wheels"]


def test_brush_from_sculpt_makes_the_ear_brush(extension):
    """scenes/ear.ply, imported by Blender's PLY importer, through Brush from Sculpt on the zip's
    wheels: the brush's surface lies on the ear's (pyvista's closest points, not fit's measure)."""
    import pyvista as pv

    from vdm_mitsuba.grid import vdm_to_vertices

    ear = extension["report"]["ear"]
    assert ear["result"] == ["FINISHED"] and ear["new_brushes"] == ["ear"], ear
    vdm = read_exr(ear["source"])
    assert vdm.shape == (128, 128, 3)
    points = vdm_to_vertices(vdm).reshape(-1, 3)
    displaced = np.linalg.norm(vdm.reshape(-1, 3), axis=1) > 1e-4
    vertices, faces = read_mesh_file(ROOT / "scenes" / "ear.ply")[:2]
    surface = pv.PolyData(vertices.astype(np.float64), np.hstack([np.full((len(faces), 1), 3), faces]).astype(np.int64))
    _, closest = surface.find_closest_cell(points[displaced].astype(np.float64), return_closest_point=True)
    distance = np.linalg.norm(closest - points[displaced], axis=1)
    print(f"ear brush from Blender: {displaced.sum()} displaced pixels, distance to the ear mean "
          f"{distance.mean():.2e}, max {distance.max():.2e} radii")
    assert displaced.sum() > 1000
    assert distance.mean() < 0.002 and distance.max() < 0.02


def test_the_panel_says_how_to_get_the_text_guidance(extension):
    """Before a guidance environment is set: its steps on the panel, this system's line among them."""
    drawn = [d[1] for d in extension["report"]["panel_unset"] if d[0] == "label"]
    assert "Brush from Text needs the text guidance, which the extension does not carry:" in drawn
    assert 'a Python 3.11+ environment of its own with: pip install "vdm-mitsuba[text]"' in drawn
    assert any(line.startswith("Linux: torch's CUDA build and an NVIDIA driver 535+") for line in drawn), drawn


# What the add-on reports, whole: the CLI's errors worded with the operator's own fields' labels.
BAD = {
    "no object": "Brush from sculpt: no active object: select the sculpted mesh",
    "not a mesh": "Brush from text: 'Empty' is not a mesh (its type is EMPTY): select the sculpted mesh",
    "refused by fit": "Brush from Sculpt: sculpt.ply: expected a mesh with triangles, found 3 vertices and 0 faces",
    "no guidance": "Brush from Text needs the text guidance: an environment with vdm-mitsuba[text], its vdm-mitsuba "
                   "set in Preferences > Add-ons > vdm-mitsuba > Text Guidance (docs/install.md)",
    "missing guidance": "could not start (No such file or directory): set the vdm-mitsuba of an environment with "
                        "vdm-mitsuba[text] in Preferences > Add-ons > vdm-mitsuba > Text Guidance",
    "prompt syntax": "Brush from Text: Prompt 'A (horn': unbalanced parentheses, a '(' without its ')'; "
                     "weighting syntax is word+, word++, word-, (some words)1.3",
    "setting": "Brush from Text: Guidance scale (CFG) = 0.0: expected a number in (0, 1000]",
    "hint": "Brush from Text: Device cuda: no CUDA device is available here; use Device = 'cpu'",
}


def test_brush_from_texts_fields_are_generates_run_options(extension):
    """Each field's label, default and limits are the run option's (vdm_mitsuba.config), as the
    studio's: the default model is the mirror, not the withdrawn id."""
    fields = extension["report"]["text_fields"]
    for option in panel_options():
        field = fields[option["keyword"]]
        assert (field["name"], field["default"]) == (option["label"], option["default"]), option["keyword"]
        for bound in ("min", "max"):
            if option[bound] is not None:
                assert field[bound] == option[bound], (option["keyword"], bound)
    assert fields["model"]["default"] == DEFAULT_MODEL and fields["negative_prompt"]["default"] == NEGATIVE_PROMPT


@pytest.mark.parametrize("case", BAD)
def test_bad_input_is_one_line_and_leaves_nothing(extension, case):
    outcome = extension["report"]["bad"][case]
    error = outcome["error"]
    assert error.startswith("Error: ") and BAD[case] in error and "\n" not in error, error
    if case not in ("missing guidance",):
        assert error == f"Error: {BAD[case]}"
    assert outcome["new_brushes"] == [] and outcome["new_runs"] == []


def test_a_path_that_reads_like_flags_reaches_the_report_unchanged(extension):
    flagged = extension["tmp"] / "size=2 device=cpu --x" / "bad.exr"
    outcome = extension["report"]["bad"]["flagged path"]
    assert outcome["error"].startswith(f"Error: Import VDM: {flagged}: expected an OpenEXR image ("), outcome
    assert "\n" not in outcome["error"] and outcome["new_brushes"] == [] and outcome["new_runs"] == []


def test_panel_shows_the_prompt_weights_or_the_syntax_error(extension):
    weights = extension["report"]["weights"]
    assert weights["good"] == "A ×1  ·  horn ×1.21  ·  of a deer ×1"
    assert weights["bad"] == ("Syntax: Prompt 'A (horn': unbalanced parentheses, a '(' without its ')'; "
                              "weighting syntax is word+, word++, word-, (some words)1.3")


def check_brush(brush, name, source_name):
    assert brush["name"] == name and brush["is_asset"] and brush["packed"]
    assert brush["map_mode"] == "AREA_PLANE" and brush["use_color_as_displacement"]
    assert brush["falloff"] == "CONSTANT" and brush["stroke_method"] == "ANCHORED" and brush["strength"] == 1
    assert brush["extension"] == "EXTEND" and not brush["use_clamp"] and brush["colorspace"] == "Non-Color"
    assert Path(brush["source"]).name == source_name


def test_brush_from_sculpt_sculpts_as_stamp_does(extension, tmp_path):
    sculpt = extension["report"]["sculpt"]
    # named as its EXR is (the package's slug of the object's name), so a library of it names it alike
    assert sculpt["result"] == ["FINISHED"] and sculpt["new_brushes"] == ["sculpt"] and len(sculpt["new_runs"]) == 1
    assert sculpt["active"] == "sculpt" and sculpt["mode"] == "SCULPT"
    check_brush(sculpt["brush"], "sculpt", "sculpt.exr")
    source = Path(sculpt["brush"]["source"])
    # the run folder is one the CLI reads: its config names the exported sculpt wherever it is run
    assert f'target = "{source.parent / "sculpt.ply"}"' in source.with_suffix(".toml").read_text()
    export_brush(source, tmp_path / "expected.exr", resolution=128)
    np.testing.assert_array_equal(extension["arrays"]["sculpt_pixels"], read_exr(tmp_path / "expected.exr"))

    vertices, faces = builtin_mesh("plane")
    sculpted = np.load(sculpt["vertices"])
    ours, _ = stamp(vertices, faces, read_exr(source), DABS, (sculpt["view_right"], sculpt["view_up"]))
    moved = np.abs(sculpted - vertices).max(axis=1) > 0
    difference = float(np.abs(sculpted - ours).max()) / DABS[0].radius
    print(f"Blender dab with the extension's brush vs stamp of the run's EXR: {moved.sum()} vertices moved, "
          f"max difference {difference:.2e} brush radii")
    assert moved.sum() > 500
    assert difference <= 1e-5


def test_brush_from_text_starts_from_the_sculpt_inside_its_mask(extension, tmp_path):
    text = extension["report"]["text"]
    assert text["result"] == ["FINISHED"] and text["new_brushes"] == ["A horn++ of a deer"]
    assert text["active"] == "A horn++ of a deer" and text["mode"] == "SCULPT"
    check_brush(text["brush"], "A horn++ of a deer", "brush.exr")
    run = Path(text["brush"]["source"]).parent
    config = (run / "brush.toml").read_text()
    assert f'init = "{run / "init.exr"}"' in config and f'mask = "{run / "mask.png"}"' in config
    assert "mask_ratio = 1.0" in config
    brush, init, mask = read_exr(run / "brush.exr"), read_exr(run / "init.exr"), load_mask(run / "mask.png", 32)
    held = mask == 0  # the vertex group's unpainted half (x < 0) stays at the fitted sculpt
    assert held[:, :12].all() and not held[:, 20:].any()
    # held vertices do not move; their displacements (position - rest) round to float32
    np.testing.assert_allclose(brush[held], init[held], rtol=0, atol=1e-6)
    changed = float(np.abs(brush[~held] - init[~held]).max())
    assert np.abs(init).max() > 0.1 and changed > 1e-5, changed
    export_brush(run / "brush.exr", tmp_path / "expected.exr", resolution=128)
    np.testing.assert_array_equal(extension["arrays"]["text_pixels"], read_exr(tmp_path / "expected.exr"))
    # the run folder is one the CLI reads: its config repeats the brush bit for bit
    assert main(["generate", "--config", str(run / "brush.toml"), "--out", str(tmp_path / "again.exr"), "--quiet"]) == 0
    np.testing.assert_array_equal(read_exr(tmp_path / "again.exr"), brush)


def test_import_makes_brushes_in_the_chosen_channels(extension, tmp_path):
    imported = extension["report"]["import"]
    assert imported["result"] == ["FINISHED"] and imported["new_brushes"] == ["a spiral horn", "bump"]
    for name, stem in (("a spiral horn", "horn"), ("bump", "bump")):
        brush = imported["brushes"][name]
        check_brush(brush, name, f"{stem}.exr")
        assert brush["in_axes"] == "text2vdm"
        export_brush(extension["imported"][stem], tmp_path / f"{stem}.exr", source="text2vdm")
        np.testing.assert_array_equal(extension["arrays"][f"import_{name}"], read_exr(tmp_path / f"{stem}.exr"))


def test_library_holds_the_files_brushes_as_they_are(extension):
    library = extension["report"]["library"]
    names = ["A horn++ of a deer", "a spiral horn", "bump", "sculpt"]
    assert library["result"] == ["FINISHED"] and library["listed"] == names
    assert library["image_differences"] == {name: 0.0 for name in names}
    assert library["new_runs"] == []  # its work folder is gone; the library is in the registered folder


def test_no_brush_replaces_another(extension, tmp_path):
    """The same object sculpted, brushed, sculpted anew and brushed again: two brushes, the second
    under Blender's next free name, each with its own run's pixels. The same EXR imported again
    after it changed on disk: its own brush updated, no second one."""
    twice = extension["report"]["twice"]
    # named as their EXR is (the package's slug of the object's name)
    assert [twice[k]["new_brushes"] for k in ("0", "1")] == [["twice"], ["twice.001"]]
    for k, name in (("0", "twice"), ("1", "twice.001")):
        check_brush(twice[k]["brush"], name, "twice.exr")
        export_brush(twice[k]["brush"]["source"], tmp_path / f"{k}.exr", resolution=128)
        np.testing.assert_array_equal(extension["arrays"][f"twice_{k}"], read_exr(tmp_path / f"{k}.exr"))
    first, second = (extension["arrays"][f"twice_{k}"] for k in ("0", "1"))
    assert np.abs(second).max() > 1.5 * np.abs(first).max()  # the taller bump's brush
    assert twice["0"]["brush"]["source"] != twice["1"]["brush"]["source"]  # a run folder each

    again = extension["report"]["import_again"]
    assert again["result"] == ["FINISHED"] and again["new_brushes"] == [] and again["named"] == ["bump"]
    check_brush(again["brush"], "bump", "bump.exr")
    export_brush(extension["tmp"] / "bump_changed.exr", tmp_path / "changed.exr", source="text2vdm")
    np.testing.assert_array_equal(extension["arrays"]["import_again"], read_exr(tmp_path / "changed.exr"))
    assert not np.array_equal(extension["arrays"]["import_again"], extension["arrays"]["import_bump"])


def test_background_run_reports_progress_to_its_end(extension):
    background = extension["report"]["background"]
    assert background["result"] == ["FINISHED"] and background["timer"] and background["state"] == "done"
    progress = [s for s in background["statuses"] if re.fullmatch(
        r"A dragon scale surface: generate \d+/60, loss [-+.e\d]+, ETA \d\d:\d\d", s)]
    assert progress, background["statuses"]
    assert background["brush"] == background["exr"]
    assert Path(background["snapshot"]).name == "iter_000060.png"


def test_cancel_is_a_stop_file_and_the_checkpoint_is_kept(extension):
    cancelled = extension["report"]["cancelled"]
    assert cancelled["stop_file"] and not cancelled["stop_file_after"]  # asked through the run folder, answered
    assert cancelled["state"] == "interrupted" and cancelled["checkpoint_kept"]
    status = cancelled["status"]  # the run folder's own record of it
    assert status["state"] == "interrupted" and status["checkpoint"] == cancelled["checkpoint"]
    assert status["iteration"] >= 6
    assert cancelled["message"] == f"stopped at iteration {status['iteration']}; checkpoint kept: Resume continues"


def test_blender_started_again_lists_the_run_and_resumes_it_to_the_uninterrupted_brush(extension):
    """The run resumed in the first session was running when that Blender quit: quitting asked
    it to stop (its stop file), and the next Blender finds it in the runs folder and resumes it
    to exactly the brush an uninterrupted run makes."""
    first, again = extension["report"], extension["restarted"]
    quit_run = first["quit"]
    assert first["resumed"]["result"] == ["FINISHED"] and quit_run["state"] == "running" and quit_run["iteration"] >= 11
    assert again["listed"][quit_run["folder"]] in ("running", "interrupted")
    assert again["listed"][first["between"]["folder"]] == "interrupted"
    assert again["quit_run"]["state"] == "interrupted", again["quit_run"]
    assert re.fullmatch(r"stopped at iteration \d+; checkpoint kept: Resume continues", again["quit_run"]["message"])
    resumed = again["resumed"]
    assert resumed["result"] == ["FINISHED"] and resumed["state"] == "done" and resumed["brush"] == resumed["exr"]
    assert resumed["exr"] != first["background"]["exr"]
    np.testing.assert_array_equal(read_exr(resumed["exr"]), read_exr(first["background"]["exr"]))


def test_a_run_stopped_between_its_commands_is_cleared(extension):
    between, again = extension["report"]["between"], extension["restarted"]
    assert between["state"] == "interrupted" and between["step"] == 1
    assert between["message"] == "stopped between its commands; Resume runs it again"
    assert again["cleared"]["result"] == ["FINISHED"] and again["cleared"]["gone"]
    # the run folders left: one per brush made (the twice-brushed sculpt's two and the re-import, the
    # selection's five, the details' one and the ear included), none for checks, failures or the cleared run
    assert len(extension["report"]["runs"]) == 17 and len(again["runs"]) == 16


def test_a_run_its_blender_never_saw_end_is_finished_by_the_next(extension):
    """A Blender killed mid-run leaves its command going; the next one lists the run, sees that
    command end by its status file, starts the command left with the executable its Preferences
    name, and makes the brush."""
    first, again = extension["report"]["orphan"], extension["restarted"]["orphan"]
    assert first["result"] == ["FINISHED"] and first["step"] == 0 and first["commands"] == ["generate", "export"]
    assert again["listed"] == "running"
    assert (again["state"], again["message"], again["step"]) == ("done", "", 1)
    assert again["brush"] == again["exr"] and read_exr(again["exr"]).shape == (32, 32, 3)


def test_panel_offers_every_way_to_a_brush_and_the_run(extension):
    """The panel as drawn with a cancelled run: its fields, the operators with the fields passed
    on, the run's line with Resume, and its latest snapshot."""
    drawn = extension["report"]["panel_draw"]
    operators = [d[1] for d in drawn if d[0] == "operator"]
    assert operators == ["vdm_mitsuba.brush_from_sculpt", "vdm_mitsuba.brush_from_selection",
                         "vdm_mitsuba.brushes_from_details", "vdm_mitsuba.brush_from_text", "vdm_mitsuba.import_vdm",
                         "vdm_mitsuba.save_library",
                         "vdm_mitsuba.resume", "vdm_mitsuba.clear"]
    passed = {d[2] for d in drawn if d[0] == "set" and d[1] == "vdm_mitsuba.brush_from_text"}
    assert {"prompt", "model", "iterations", "resolution", "init_from_sculpt", "mask_group", "mask_ratio"} <= passed
    assert ["prop", "mask_group", "vertex_groups"] in drawn and ["prop", "mask_ratio"] in drawn
    assert ["prop", "details_base"] in drawn
    assert ["label", extension["report"]["weights"]["good"]] in drawn
    cancelled = extension["report"]["cancelled"]
    assert ["label", f"A dragon scale surface: interrupted: {cancelled['message']}"] in drawn
    assert ["set", "vdm_mitsuba.resume", "folder"] in drawn and ["set", "vdm_mitsuba.clear", "folder"] in drawn
    image = next(d[1] for d in drawn if d[0] == "image")
    assert Path(image).parent == Path(cancelled["checkpoint"]).parent / "brush_snapshots"


def test_prompt_weights_and_extension_bad_input(tmp_path, capsys):
    assert main(["prompt-weights", "A horn++ of a deer"]) == 0
    assert json.loads(capsys.readouterr().out)["fragments"] == [
        {"text": "A", "weight": 1.0}, {"text": "horn", "weight": 1.1 ** 2}, {"text": "of a deer", "weight": 1.0}]
    cases = [(["prompt-weights", "A horn+", "--guidance", "sds"],
              "prompt 'A horn+': weighting syntax (word+, (words)1.3) needs --guidance se-sds, sds takes plain text"),
             (["blender-extension", "--out", str(tmp_path / "x.zip")],
              f"--out {tmp_path / 'x.zip'}: expected a folder (one zip per platform goes into it)")]
    for argv, message in cases:
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert message in err and err.count("\n") == 1, err
    with pytest.raises(InputError) as raised:  # from Python, named by its keyword
        build_extension(tmp_path, command_flags(), "linux-arm64")
    assert (str(raised.value), raised.value.keyword) == (
        "platform = 'linux-arm64': expected one of windows-x64, macos-arm64, macos-x64, linux-x64 or all", "platform")
    assert list(tmp_path.iterdir()) == []


SELECTION_BAD = {
    "object mode": "Brush from selection: 'Cap' is in Object Mode: select the detail's faces in Edit Mode",
    "nothing selected": "Brush from selection: no face of 'Cap' is selected: select the detail's faces in Edit Mode",
    "closed": "Brush from selection: the selected faces of 'Icosphere' have no border (a closed surface): select a "
              "patch of the surface around the detail",
    "modifier": "Brush from selection: 'Cap' has modifiers (Subdivision): apply them first, since the selection "
                "names the mesh's own faces",
    "refused by pick": "Brush from Selection: faces faces.txt: the selection reaches the mesh's own border",
}


@pytest.mark.parametrize("case", SELECTION_BAD)
def test_brush_from_selection_bad_input_is_one_line_and_leaves_nothing(extension, case):
    outcome = extension["report"]["selection"]["bad"][case]
    error = outcome["error"]
    assert error.startswith("Error: ") and SELECTION_BAD[case] in error and "\n" not in error, error
    assert outcome["new_brushes"] == [] and outcome["new_runs"] == []


def border_plane(vertices, triangles, selected) -> tuple:
    """The selection's border seen along its normal, as docs/blender.md defines them: (the border
    vertices (B, 2) in the plane through their mean, that plane's (origin, (2, 3) axes, normal))."""
    corners = vertices[triangles[selected]].astype(np.float64)
    areas = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]) / 2
    normal = areas.sum(axis=0) / np.linalg.norm(areas.sum(axis=0))
    edges = np.sort(np.concatenate([triangles[selected][:, [0, 1]], triangles[selected][:, [1, 2]],
                                    triangles[selected][:, [2, 0]]]), axis=1)
    unique, counts = np.unique(edges, axis=0, return_counts=True)
    border = vertices[np.unique(unique[counts == 1])].astype(np.float64)
    origin = border.mean(axis=0)
    first = np.cross(normal, [1.0, 0.0, 0.0])
    first /= np.linalg.norm(first)
    axes = np.stack([first, np.cross(normal, first)])
    return (border - origin) @ axes.T, (origin, axes, normal)


def geometric_circle(points) -> np.ndarray:
    """The centre of the circle nearest 2D ``points`` in distance (scipy's least squares on
    |p - c| - r, not the add-on's algebraic fit)."""
    from scipy.optimize import least_squares

    def residuals(x):
        return np.linalg.norm(points - x[:2], axis=1) - x[2]

    start = points.mean(axis=0)
    return least_squares(residuals, [*start, np.linalg.norm(points - start, axis=1).mean()]).x[:2]


def picked_at(source: Path) -> tuple:
    """The centre and radius the run gave pick: its brush TOML's [pick] table."""
    import tomllib

    table = tomllib.loads(source.with_suffix(".toml").read_text())["pick"]
    return np.array(table["at"], np.float64), float(table["radius"])


@pytest.mark.parametrize("case", ["viewport", "no view"])
def test_brush_from_selection_is_picks_brush(extension, tmp_path, case):
    """The operator's brush equals vm.pick's of the same sculpt for the centre and radius it gave
    pick, which are the docs': the centre the cursor seen along the selection's normal when it lies
    within the border (the viewport case: on the sculpted surface), else the centre of the circle
    that fits the border (no view, the cursor away); the radius the largest distance from it to
    the border in that plane; the viewport's screen axes (the ones Blender's strokes use) or top."""
    import vdm_mitsuba as vm

    report = extension["report"]["selection"][case]
    # named as its EXR is (the package's slug of 'Cap pick'), as Brush from Sculpt's brushes are
    assert report["result"] == ["FINISHED"] and report["new_brushes"] == ["cap_pick"] and len(report["new_runs"]) == 1
    assert report["active"] == "cap_pick" and report["mode"] == "SCULPT"
    check_brush(report["brush"], "cap_pick", "cap_pick.exr")
    tmp = extension["tmp"]
    vertices, triangles = np.load(tmp / "selection_vertices.npy"), np.load(tmp / "selection_triangles.npy")
    selected = np.load(tmp / "selection_faces.npy")
    border, (origin, axes, normal) = border_plane(vertices, triangles, selected)
    source = Path(report["brush"]["source"])
    at, radius = picked_at(source)
    in_plane = (at - origin) @ axes.T
    if case == "viewport":
        expected, view, centred = (np.array(report["cursor"]) - origin) @ axes.T, (report["right"], report["up"]), \
            "the 3D cursor"
    else:
        expected, view, centred = geometric_circle(border), "top", "the centre of the selection's border"
    assert f"centred at {centred}" in report["brush"]["description"], report["brush"]["description"]
    offset = float(np.linalg.norm(in_plane - expected))
    ring = float(np.linalg.norm(border - in_plane, axis=1).max())
    print(f"Brush from Selection ({case}): centre {offset / radius:.1e} radii from the docs' in the border's plane, "
          f"radius {radius:.4g}")
    assert offset < (1e-5 if case == "viewport" else 0.01) * radius
    assert abs(ring - radius) < 1e-5 * radius
    # the sculpt the run exported: the mesh's own vertices and faces, in world coordinates; picked
    # from that file here too, since its float32 positions are Blender's own rounding of the transform
    exported = read_mesh_file(source.with_name("sculpt.ply"))
    np.testing.assert_array_equal(exported.faces, triangles)
    np.testing.assert_allclose(exported.vertices, vertices, rtol=0, atol=1e-5)
    expected = vm.pick(source.with_name("sculpt.ply"), at=tuple(at), radius=radius, view=view,
                       faces=tmp / "selection_faces.npy", resolution=128, up_axis="Z")
    difference = float(np.abs(read_exr(source) - expected.vdm).max())
    print(f"Brush from Selection ({case}) vs vm.pick: max difference {difference:.1e} radii")
    assert difference <= 1e-5
    export_brush(source, tmp_path / "expected.exr", resolution=128)
    np.testing.assert_array_equal(np.load(tmp / f"selection_{case}_pixels.npy"), read_exr(tmp_path / "expected.exr"))


@pytest.mark.parametrize("case", ["at rest", "on top", "away"])
def test_brush_from_selection_centred_on_what_stays_is_the_dabbed_vdm(extension, case):
    """The faces within the dab's radius selected, the cap unturned, top view: with the 3D cursor
    at the dab's centre on the host at rest, on the sculpted surface above it, or away from the
    selection, the brush, scaled from its radius to the dab's, is the VDM Blender dabbed (the
    pixels of step 3's brush): the symmetric surface distance in the dab's radii."""
    from vdm_mitsuba.grid import grid_faces, vdm_to_vertices
    from vdm_mitsuba.meshes import symmetric_surface_distance

    dabbed = extension["report"]["selection"]["dabbed"]
    report = dabbed[case]
    assert report["result"] == ["FINISHED"] and len(report["new_brushes"]) == 1, report
    centred = "the centre of the selection's border" if case == "away" else "the 3D cursor"
    assert f"centred at {centred}" in report["description"], report["description"]
    at, radius = picked_at(Path(report["source"]))
    truth = extension["arrays"]["sculpt_pixels"]
    picked = read_exr(report["source"])
    faces = grid_faces(len(truth))
    shown = [np.linalg.norm(v, axis=-1).ravel() > 1e-3 for v in (picked, truth)]
    found = symmetric_surface_distance((vdm_to_vertices(picked) * radius / dabbed["radius"], faces),
                                       (vdm_to_vertices(truth), faces), *shown)
    print(f"Brush from Selection, cursor {case}: centre {np.linalg.norm(at - dabbed['centre']) / dabbed['radius']:.4f} "
          f"radii from the dab's, radius {radius / dabbed['radius']:.4f} of its; from the dabbed VDM "
          f"{found['mean']:.4f} / {found['max']:.4f} radii (mean / max)")
    assert found["mean"] < 0.005 and found["max"] < 0.04


def test_brushes_from_details_of_a_multires_sculpt_are_harvests(extension, tmp_path):
    """A grid under a Multires subdivided three times, dabbed twice at its sculpt level, through
    Brushes from Details: the host at rest it exported is the base subdivided to that level (the
    sculpt equals it, vertex by vertex, outside the dabs), and the brushes in the open file are
    those of the CLI's harvest of the same two files (1e-5): its EXRs, the library's images
    (export's of them), its catalog named after the sculpt, packed assets."""
    from vdm_mitsuba.assets.library import read_catalogs

    details = extension["report"]["details"]
    outcome, record, folder = details["multires"], details["record"], Path(details["folder"])
    assert outcome["result"] == ["FINISHED"], outcome
    assert details["levels"] == [3, 3, 3]
    assert record["host"] == "the base of 'Knobs' subdivided to its Multires sculpt level 3"
    sculpt, rest = read_mesh_file(folder / "knobs.ply"), read_mesh_file(folder / "knobs_rest.ply")
    assert sculpt.vertices.shape == rest.vertices.shape  # (their quads may split otherwise: pick checks polygons)
    moved = np.linalg.norm(sculpt.vertices - rest.vertices, axis=1)
    near = np.zeros(len(moved), bool)
    for location, radius in details["dabs"]:  # sculpting moves vertices a little past the radius (SPEC section 7)
        near |= np.linalg.norm(rest.vertices - location, axis=1) < 1.5 * radius
    print(f"Multires sculpt: {len(moved)} vertices, outside the dabs {moved[~near].max():.1e} units from the host at "
          f"rest, inside up to {moved[near].max():.3f}")
    assert len(moved) > 10000 and moved[~near].max() < 1e-5 and moved[near].max() > 0.05
    assert main(["harvest", str(folder / "knobs.ply"), "--base", str(folder / "knobs_rest.ply"), "--resolution",
                 "128", "--out", str(tmp_path / "cli")]) == 0
    names = sorted(path.stem for path in (tmp_path / "cli").glob("*.exr"))
    assert not list((folder / "brushes").glob("*.png"))  # no VTK in Blender's runs: no previews, no sheet
    assert names == ["knobs_01", "knobs_02"] == outcome["new_brushes"] == record["brushes"], (names, outcome)
    catalog = read_catalogs(tmp_path / "cli" / "blender_assets.cats.txt")["knobs"]
    for name in names:
        brush = details["brushes"][name]
        assert brush["is_asset"] and brush["packed"] and brush["catalog_id"] == catalog, brush
        ours, theirs = read_exr(brush["source"]), read_exr(tmp_path / "cli" / f"{name}.exr")
        export_brush(tmp_path / "cli" / f"{name}.exr", tmp_path / f"{name}_blender.exr")
        image = float(np.abs(extension["arrays"][f"details_{name}"] - read_exr(tmp_path / f"{name}_blender.exr")).max())
        print(f"{name}: the operator's EXR {np.abs(ours - theirs).max():.1e} from the CLI's, its image in the open "
              f"file {image:.1e} from export's of it")
        assert np.abs(ours - theirs).max() <= 1e-5 and image <= 1e-5


DETAILS_BAD = {
    "other vertices": r"Error: Brushes from details: the mesh at rest 'Knobs' has \d+ vertices, the sculpt 'Plain' "
                      r"\d+: choose the mesh the sculpt was made from \(the same vertices\)",
    "no detail": r"Error: Brushes from Details: plain\.ply: no detail curves more than [\d.e+-]+ / unit \(the host's "
                 r"scale: --max-radius\) with a height of at least [\d.]+ of its radius; nothing written",
}


@pytest.mark.parametrize("case", DETAILS_BAD)
def test_brushes_from_details_bad_input_is_one_line_and_leaves_nothing(extension, case):
    outcome = extension["report"]["details"]["bad"][case]
    assert re.fullmatch(DETAILS_BAD[case], outcome["error"]), outcome
    assert outcome["new_brushes"] == [] and outcome["new_runs"] == []


@pytest.mark.slow
def test_the_same_brushes_with_numpy_1_26_and_2(linux_zip, tmp_path):
    """fit (a computed map and a UV bake), pick and export on the zip's wheels in Blender's Python
    (numpy 1.26, scipy 1.15) give the bytes this venv's numpy 2 and scipy 1.17 give (measured:
    bit for bit)."""
    import pyvista as pv

    from vdm_mitsuba.exchange.meshes import write_ply

    site = tmp_path / "site"
    with zipfile.ZipFile(linux_zip) as archive:
        for name in archive.namelist():
            if name.startswith("wheels/") and "cp313" not in name and "abi3" not in name:
                archive.extract(name, tmp_path)
    for wheel in (tmp_path / "wheels").glob("*.whl"):
        zipfile.ZipFile(wheel).extractall(site)
    plane = pv.Plane(i_size=2, j_size=2, i_resolution=32, j_resolution=32).triangulate()
    vertices = np.asarray(plane.points, np.float32)
    vertices[:, 2] = 0.2 * np.exp(-(vertices[:, 0] ** 2 + vertices[:, 1] ** 2) / 0.1)
    write_ply(tmp_path / "uvs.ply", vertices, plane.faces.reshape(-1, 4)[:, 1:], plane.active_texture_coordinates)
    assert main(["stamp", str(ROOT / "scenes" / "leaning_bump.exr"), "--on", "sphere", "--at", "0", "0", "1",
                 "--radius", "0.4", "--out", str(tmp_path / "stamped.ply")]) == 0
    commands = [["fit", str(ROOT / "scenes" / "ear.ply"), "--out", "ear.exr", "--resolution", "128", "--quiet"],
                ["fit", str(tmp_path / "uvs.ply"), "--out", "uvs.exr", "--resolution", "128", "--quiet"],
                ["pick", str(tmp_path / "stamped.ply"), "--at", "0", "0", "1", "--radius", "0.4", "--resolution", "128",
                 "--out", "picked.exr", "--quiet"],
                ["export", "ear.exr", "--out", "ear_blender.exr", "--resolution", "128"]]
    pythons = {"1.26": ([blender_python(), "-P"], {"PYTHONPATH": str(site), "PYTHONNOUSERSITE": "1"}),
               "2": ([sys.executable], {"PYTHONPATH": str(ROOT)})}
    for version, (python, env) in pythons.items():
        (tmp_path / version).mkdir()
        for command in commands:
            done = subprocess.run([*python, "-m", "vdm_mitsuba.cli", *command], cwd=tmp_path / version,
                                  capture_output=True, text=True,
                                  env={"PATH": "/usr/bin:/bin", "HOME": str(tmp_path), "OMP_NUM_THREADS": "1", **env})
            assert done.returncode == 0, done.stderr[-2000:]
    probe = subprocess.run([*pythons["1.26"][0], "-c", "import numpy, scipy; print(numpy.__version__, "
                            "scipy.__version__)"], env={**pythons["1.26"][1], "PATH": "/usr/bin:/bin"},
                           capture_output=True, text=True)
    assert probe.stdout.startswith("1.26.") and " 1.15." in probe.stdout, probe.stdout + probe.stderr
    import numpy

    assert int(numpy.__version__.split(".")[0]) == 2
    for name in ("ear", "uvs", "picked", "ear_blender"):
        np.testing.assert_array_equal(read_exr(tmp_path / "1.26" / f"{name}.exr"),
                                      read_exr(tmp_path / "2" / f"{name}.exr"), err_msg=name)


def test_save_to_library_runs_the_blender_application_the_add_on_names(tmp_path, monkeypatch, capsys):
    """Inside the Blender application (whose Python has no bpy) the add-on names the application
    in VDM_BLENDER, and blender-library runs it as `BLENDER --background --factory-startup
    --python-exit-code 1 --python in_blender.py -- SPEC`. No Blender application here: a stand-in
    checks those arguments, runs .venv-blender's Python on the script and prints a last line of its
    own, as the application does."""
    python = blender_python()
    blender = tmp_path / "blender"
    blender.write_text('#!/bin/sh\n[ "$1 $2 $3 $4 $5 $7" = "--background --factory-startup --python-exit-code 1 '
                       f'--python --" ] || exit 9\n"{python}" "$6" "$7" "$8"\nstatus=$?\necho "Blender quit"\n'
                       'exit $status\n')
    blender.chmod(0o755)
    monkeypatch.setenv("VDM_BLENDER", str(blender))
    assert main(["blender-library", str(ROOT / "scenes" / "leaning_bump.exr"), "--out",
                 str(tmp_path / "lib" / "brushes.blend")]) == 0
    assert "added 'leaning_bump'" in capsys.readouterr().out
    assert (tmp_path / "lib" / "brushes.blend").is_file()
