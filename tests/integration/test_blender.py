"""Against real Blender 5.0.1: a VDM sculpt dab equals ``stamp``, Blender reads what ``export`` wrote,
and a ``blender-library`` asset library works from Blender's asset system after its EXRs are gone.

Blender comes from PyPI's bpy wheel in its own venv (bpy 5.0.1 pins numpy<2; this package needs
numpy 2): ``bash scripts/setup_blender.sh`` makes .venv-blender. The test finds Blender's Python
in $VDM_BLENDER_PYTHON, then .venv-blender, then this interpreter; without one it is skipped,
unless VDM_REQUIRE_BLENDER=1 (CI), which makes it fail.
"""
import contextlib
import io
import json
import os
import shutil
import subprocess
import uuid
from pathlib import Path

import numpy as np
import pytest
import pyvista as pv

from vdm_mitsuba.assets.library import (
    CATALOGS_FILE,
    find_blender_python,
    read_catalogs,
    write_brush_script,
    write_library,
)
from vdm_mitsuba.errors import InputError
from vdm_mitsuba.exchange.export import export_brush
from vdm_mitsuba.exchange.images import read_exr, write_exr
from vdm_mitsuba.initial import spike_vdm
from vdm_mitsuba.preview import shaded_renders
from vdm_mitsuba.stamp import Dab, builtin_mesh, stamp
from vdm_mitsuba.vdm import pixel_positions

ROOT = Path(__file__).resolve().parents[2]


def blender_python() -> str:
    try:
        python = find_blender_python()
        if subprocess.run([python, "-c", "import bpy"], capture_output=True).returncode == 0:
            return python
        message = f"{python} has no bpy (run: bash scripts/setup_blender.sh)"
    except InputError as err:
        message = str(err)
    if os.environ.get("VDM_REQUIRE_BLENDER") == "1":
        pytest.fail(message)
    pytest.skip(message)


def run_blender(python, tmp, name, vertices, faces, dabs, **inputs):
    """Sculpts ``dabs`` on the mesh in Blender with the brush that ``inputs`` give (blender_dab.py's
    ``script`` and ``images``, or ``library`` and ``brushes``); returns its report."""
    np.save(tmp / f"{name}_vertices.npy", vertices)
    np.save(tmp / f"{name}_faces.npy", faces)
    out = tmp / name
    out.mkdir()
    spec = {"vertices": str(tmp / f"{name}_vertices.npy"), "faces": str(tmp / f"{name}_faces.npy"), "out": str(out),
            "dabs": [{"location": d.location, "radius": d.radius, "strength": d.strength} for d in dabs], **inputs}
    (out / "spec.json").write_text(json.dumps(spec))
    done = subprocess.run([python, str(Path(__file__).with_name("blender_dab.py")), str(out / "spec.json")],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    return json.loads(done.stdout.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def blender_run(tmp_path_factory):
    """Export the example brush (float32 and half) and make the brush in Blender with the
    generated script; sculpt two overlapping dabs on the built-in plane (the second on an already
    sculpted surface) and one on a sphere, and read both EXRs back through Blender."""
    python = blender_python()
    tmp = tmp_path_factory.mktemp("blender")
    export_brush(ROOT / "scenes" / "leaning_bump.exr", tmp / "brush.exr", resolution=256)
    export_brush(ROOT / "scenes" / "leaning_bump.exr", tmp / "brush_half.exr", half=True)
    write_brush_script(tmp / "brush.exr", tmp / "make_brush.py")
    plane = builtin_mesh("plane")
    plane_dabs = [Dab((0.1, -0.2, 0.0), 0.8, 0.7), Dab((0.45, 0.1, 0.0), 0.5, 1.0)]
    sphere = pv.Icosphere(radius=1.0, nsub=5)
    sphere = np.asarray(sphere.points, np.float32), sphere.faces.reshape(-1, 4)[:, 1:].astype(np.uint32)
    sphere_dabs = [Dab(tuple(np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])), 0.6, 1.0)]
    return {"tmp": tmp,
            "plane": (plane, plane_dabs, run_blender(python, tmp, "plane", *plane, plane_dabs,
                                                     script=str(tmp / "make_brush.py"),
                                                     images=[str(tmp / "brush.exr"), str(tmp / "brush_half.exr")])),
            "sphere": (sphere, sphere_dabs, run_blender(python, tmp, "sphere", *sphere, sphere_dabs,
                                                       script=str(tmp / "make_brush.py"), images=[]))}


def test_brush_script_makes_a_vdm_brush(blender_run):
    report = blender_run["plane"][2]
    assert report["version"].startswith("5.")
    settings = report["settings"]
    assert settings["active"] == settings["name"] == "brush" and settings["is_asset"]
    assert settings["map_mode"] == "AREA_PLANE" and settings["use_color_as_displacement"]
    assert settings["falloff"] == "CONSTANT" and settings["stroke_method"] == "ANCHORED"
    assert settings["extension"] == "EXTEND" and not settings["use_clamp"] and settings["colorspace"] == "Non-Color"


@pytest.mark.parametrize("mesh", ["plane", "sphere"])
def test_blender_dab_equals_stamp(blender_run, mesh):
    (vertices, faces), dabs, report = blender_run[mesh]
    sculpted = np.load(report["vertices"])
    ours, _ = stamp(vertices, faces, read_exr(blender_run["tmp"] / "brush.exr"), dabs,
                    (report["view_right"], report["view_up"]))
    moved = np.abs(sculpted - vertices).max(axis=1) > 0
    radius = min(d.radius for d in dabs)  # differences in radii of the smallest dab
    difference = float(np.abs(sculpted - ours).max()) / radius
    print(f"Blender {report['version']} vs stamp on the {mesh}: {moved.sum()} vertices moved, "
          f"max difference {difference:.2e} brush radii")
    assert moved.sum() > 500
    assert difference < 1e-5


@pytest.mark.parametrize("name", ["brush.exr", "brush_half.exr"])
def test_blender_reads_what_export_wrote(blender_run, name):
    info = blender_run["plane"][2]["images"][str(blender_run["tmp"] / name)]
    assert info["is_float"]
    np.testing.assert_array_equal(np.load(info["pixels"]), read_exr(blender_run["tmp"] / name))


def test_brush_script_is_python_naming_the_exr(tmp_path, capsys):
    from vdm_mitsuba.cli import main

    export_brush(ROOT / "scenes" / "leaning_bump.exr", tmp_path / "my brush.exr")
    assert main(["blender-brush", str(tmp_path / "my brush.exr"), "--out", str(tmp_path / "make.py"),
                 "--name", "Horn"]) == 0
    text = (tmp_path / "make.py").read_text()
    compile(text, "make.py", "exec")
    assert repr(str((tmp_path / "my brush.exr").resolve())) in text and "NAME = 'Horn'" in text
    capsys.readouterr()
    assert main(["blender-brush", str(tmp_path / "missing.exr"), "--out", str(tmp_path / "other.py")]) == 2
    assert "missing.exr: no such file" in capsys.readouterr().err
    assert not (tmp_path / "other.py").exists()


def ripples(resolution: int, height: float) -> np.ndarray:
    """(R, R, 3) rings along the normal, ``height`` radii high, dying out by 0.8 radii: a surface detail.

    They end well inside export's fade: rings that reach it (0.02 cos(6 r)) differed from stamp by
    1e-3 radii near the rim in Blender 5.0.1, an open question about stamp, not the library."""
    r = np.linalg.norm(pixel_positions(resolution), axis=-1)
    vdm = np.zeros((resolution, resolution, 3), np.float32)
    vdm[..., 2] = height * np.cos(10 * r) * np.exp(-(r / 0.5) ** 4)
    return vdm


@pytest.fixture(scope="module")
def library_run(tmp_path_factory):
    """A library written in two goes: a horn (prompt in its TOML) and ripples with the default
    catalogs, then through the CLI, in one --catalog at 256 px, the leaning bump, the horn's EXR
    changed (updating its brush) and other ripples of the same name (a brush of their own:
    ripples.001). The source EXRs are deleted; then a fresh Blender registers the folder as an
    asset library, activates each brush from it and sculpts a dab."""
    from vdm_mitsuba.cli import main

    python = blender_python()
    tmp = tmp_path_factory.mktemp("library")
    source, library, expected = tmp / "source", tmp / "library", tmp / "expected"
    for folder in (source, library, expected):
        folder.mkdir()
    horn, prompt = source / "horn.exr", "a horn  of a deer"  # the name collapses the double space
    write_exr(horn, spike_vdm(128))
    horn.with_suffix(".toml").write_text(f'[guidance]\nprompt = "{prompt}"\n')
    write_exr(source / "ripples.exr", ripples(128, 0.04))
    shutil.copy(ROOT / "scenes" / "leaning_bump.exr", source / "bump.exr")
    first = write_library([horn, source / "ripples.exr"], library / "brushes.blend")
    catalogs_first = read_catalogs(library / CATALOGS_FILE)

    write_exr(horn, spike_vdm(128, height=0.5))
    (source / "other").mkdir()
    write_exr(source / "other" / "ripples.exr", ripples(128, 0.08))
    with contextlib.redirect_stdout(io.StringIO()) as printed:
        status = main(["blender-library", str(source / "bump.exr"), str(horn), str(source / "other" / "ripples.exr"),
                       "--out", str(library / "brushes.blend"), "--catalog", "Text2VDM/bumps", "--resolution", "256"])
    names = {"ripples": "ripples", "horn": "a horn of a deer", "bump": "bump", "other/ripples": "ripples.001"}
    export_brush(source / "ripples.exr", expected / "ripples.exr")
    for stem in ("horn", "bump", "other/ripples"):
        (expected / stem).parent.mkdir(exist_ok=True)
        export_brush(source / f"{stem}.exr", expected / f"{stem}.exr", resolution=256)
    shutil.rmtree(source)  # the library must not need them

    plane = builtin_mesh("plane")
    dabs = [Dab((0.1, -0.2, 0.0), 0.7, 1.0)]
    report = run_blender(python, tmp, "sculpt", *plane, dabs, library=str(library / "brushes.blend"),
                         brushes=list(names.values()))
    return {"first": first, "catalogs_first": catalogs_first, "status": status, "printed": printed.getvalue(),
            "names": names,
            "expected": expected, "library": library, "plane": plane, "dabs": dabs, "report": report}


def test_library_lists_brushes_and_keeps_earlier_ones(library_run):
    run = library_run
    assert run["first"].added == ["a horn of a deer", "ripples"] and run["first"].updated == []
    assert run["status"] == 0 and "added 'bump', 'ripples.001'; updated (from the same EXR) 'a horn of a deer'; " \
        "4 in all" in run["printed"], run["printed"]
    assert run["report"]["listed"] == sorted(run["names"].values())
    # nothing beside the library but its catalogs: no .blend1 backup, no temporary file
    assert sorted(p.name for p in run["library"].iterdir()) == [CATALOGS_FILE, "brushes.blend"]


def test_library_catalogs(library_run):
    run = library_run
    text = (run["library"] / CATALOGS_FILE).read_text()
    assert [line for line in text.splitlines() if line and not line.startswith("#")][0] == "VERSION 1"
    catalogs = read_catalogs(run["library"] / CATALOGS_FILE)
    assert set(run["catalogs_first"]) == {"geometric structures", "surface details"}
    assert sorted(catalogs) == ["Text2VDM/bumps", "geometric structures", "surface details"]
    assert {path: catalogs[path] for path in run["catalogs_first"]} == run["catalogs_first"]  # IDs kept
    for line in text.splitlines()[-3:]:
        cid, path, simple = line.split(":")
        assert str(uuid.UUID(cid)) == cid and simple == path.replace("/", "-")
    brushes = run["report"]["brushes"]
    assert brushes["ripples"]["catalog_id"] == catalogs["surface details"]
    assert brushes["a horn of a deer"]["catalog_id"] == brushes["bump"]["catalog_id"] == catalogs["Text2VDM/bumps"]
    assert brushes["ripples.001"]["catalog_id"] == catalogs["Text2VDM/bumps"]


@pytest.mark.parametrize("stem", ["ripples", "horn", "bump", "other/ripples"])
def test_library_brush_from_the_asset_system(library_run, stem):
    """Each brush, activated from the registered library after its EXR was deleted: the settings
    of blender-brush, the packed image equal to what export writes, our thumbnail, and a dab equal
    to stamp's."""
    run = library_run
    name = run["names"][stem]
    brush = run["report"]["brushes"][name]
    assert brush["active"] == brush["name"] == name and brush["is_asset"]
    assert brush["library"].endswith("brushes.blend") and brush["packed"]
    assert brush["map_mode"] == "AREA_PLANE" and brush["use_color_as_displacement"]
    assert brush["falloff"] == "CONSTANT" and brush["stroke_method"] == "ANCHORED" and brush["strength"] == 1
    assert brush["extension"] == "EXTEND" and not brush["use_clamp"] and brush["colorspace"] == "Non-Color"
    assert "anchored stroke" in brush["description"]
    assert stem != "horn" or "'a horn  of a deer'" in brush["description"]

    expected = read_exr(run["expected"] / f"{stem}.exr")
    np.testing.assert_array_equal(np.load(brush["image"]["pixels"]), expected)
    thumbnail = np.load(brush["preview"])
    assert thumbnail.shape == (256, 256, 3)
    assert np.abs(thumbnail - shaded_renders(expected, 1, 256)[0]).max() <= 1 / 255 + 1e-6  # stored as 8 bits

    (vertices, faces), dabs = run["plane"], run["dabs"]
    sculpted = np.load(brush["vertices"])
    ours, _ = stamp(vertices, faces, expected, dabs, (run["report"]["view_right"], run["report"]["view_up"]))
    moved = np.abs(sculpted - vertices).max(axis=1) > 0
    difference = float(np.abs(sculpted - ours).max()) / dabs[0].radius
    print(f"library brush {name!r} from Blender's asset system vs stamp: {moved.sum()} vertices moved, "
          f"max difference {difference:.2e} brush radii")
    assert moved.sum() > 500
    assert difference < 1e-5


def _write_raw_exr(path, channels: dict):
    import OpenEXR

    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    with OpenEXR.File(header, channels) as exr:
        exr.write(str(path))


def test_library_bad_input_is_one_line_and_writes_nothing(tmp_path, capsys, monkeypatch):
    """Needs no Blender: every input is checked before Blender starts."""
    from vdm_mitsuba.cli import main

    good = tmp_path / "good.exr"
    write_exr(good, spike_vdm(128))
    _write_raw_exr(tmp_path / "grey.exr", {"Y": np.zeros((128, 128), np.float32)})
    nan = spike_vdm(128)
    nan[5, 7, 2] = np.nan
    _write_raw_exr(tmp_path / "nan.exr", {"RGB": nan})
    out = tmp_path / "lib"
    out.mkdir()
    cases = [([str(tmp_path / "grey.exr")], out / "a.blend", [], "grey.exr: expected R, G and B channels"),
             ([str(tmp_path / "nan.exr")], out / "a.blend", [], "nan.exr: expected finite displacements"),
             ([str(tmp_path / "missing.exr")], out / "a.blend", [], "missing.exr: no such file"),
             ([str(good)], tmp_path / "good.exr" / "a.blend", [], "good.exr is a file, not a folder"),
             ([str(good)], out / "a.txt", [], "a.txt: expected a library file name ending in .blend"),
             ([str(good)], out / "a.blend", ["--catalog", "horns:big"], "--catalog 'horns:big': expected"),
             ([str(good), str(tmp_path / "." / "good.exr")], out / "a.blend", [], "good.exr: given twice")]
    for brushes, target, flags, message in cases:
        capsys.readouterr()
        assert main(["blender-library", *brushes, "--out", str(target), *flags]) == 2, message
        err = capsys.readouterr().err
        assert message in err and err.count("\n") == 1, err
    with pytest.raises(InputError) as raised:  # from Python, named by its keyword
        write_library([good], out / "a.blend", catalog="horns:big")
    assert (str(raised.value), raised.value.keyword) == (
        "catalog = 'horns:big': expected a catalog path like 'Text2VDM/horns' (parts separated by '/', none empty, "
        "no ':')", "catalog")
    monkeypatch.setenv("VDM_BLENDER_PYTHON", str(tmp_path / "no-blender" / "python"))
    assert main(["blender-library", str(good), "--out", str(out / "a.blend")]) == 2
    assert "run: bash scripts/setup_blender.sh" in capsys.readouterr().err
    assert list(out.iterdir()) == []


def test_library_refuses_a_file_that_is_not_a_blend(tmp_path, capsys):
    from vdm_mitsuba.cli import main

    blender_python()  # the command finds the same Blender
    write_exr(tmp_path / "good.exr", spike_vdm(128))
    (tmp_path / "old.blend").write_text("not a blend file")
    assert main(["blender-library", str(tmp_path / "good.exr"), "--out", str(tmp_path / "old.blend")]) == 2
    err = capsys.readouterr().err
    assert "old.blend: Blender could not open it" in err and err.count("\n") == 1, err
    assert (tmp_path / "old.blend").read_text() == "not a blend file"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["good.exr", "old.blend"]


def list_brushes(python: str, blend: Path) -> list[str]:
    """The brush assets of ``blend``, as a fresh Blender lists them."""
    listed = subprocess.run([python, "-c", "import bpy, sys\n"
                             "with bpy.data.libraries.load(sys.argv[1], assets_only=True)"
                             " as (found, _):\n    print('|'.join(sorted(found.brushes)))", str(blend)],
                            capture_output=True, text=True, check=True)
    return listed.stdout.strip().splitlines()[-1].split("|")


def test_batch_library_holds_every_brush_by_its_prompt(tmp_path, tiny_model, capsys, monkeypatch):
    from vdm_mitsuba.cli import main

    python = blender_python()
    monkeypatch.setenv("VDM_BLENDER_PYTHON", python)
    prompts, out = tmp_path / "p.txt", tmp_path / "out"
    prompts.write_text("A horn++ of a deer | init=spike\nA dragon scale surface\n")
    assert main(["batch", str(prompts), "--out", str(out), "--model", str(tiny_model), "--resolution", "128",
                 "--render-res", "32", "--views", "1", "--iterations", "2", "--quiet",
                 "--library", str(out / "brushes.blend")]) == 0
    assert "Asset Libraries" in capsys.readouterr().out
    assert list_brushes(python, out / "brushes.blend") == ["A dragon scale surface", "A horn++ of a deer"]


def test_studio_offers_finished_brushes_as_blender_libraries_named_and_resampled(tmp_path, tiny_model, monkeypatch):
    import zipfile

    from vdm_mitsuba.shape import ShapeRequest
    from vdm_mitsuba.studio.service import MaskRequest, StudioService

    python = blender_python()
    monkeypatch.setenv("VDM_BLENDER_PYTHON", python)
    studio = StudioService(tmp_path / "studio", model=str(tiny_model))
    settings = {"resolution": 16, "render_res": 32, "views": 1, "iterations": 2, "model": str(tiny_model),
                "snapshot_every": 0, "half": False}
    uploaded = tmp_path / "upload" / "Leaning Bump.exr"  # a fit is named after the file the artist uploaded
    uploaded.parent.mkdir()
    shutil.copyfile(ROOT / "scenes" / "leaning_bump.exr", uploaded)
    try:
        made = studio.submit_generate("A horn++ of a deer", ShapeRequest(start="spike"), MaskRequest(), settings)
        fitted = studio.submit_fit(str(uploaded), ShapeRequest(), MaskRequest(),
                                   {k: v for k, v in settings.items() if k != "model"})
        assert studio.runs.wait(fitted.id, timeout=300).state == "done" and made.state == "done"
        libraries = [studio.blender_library(run.id) for run in (made, fitted)]
    finally:
        studio.close()
    expected = [("a_horn_of_a_deer", "A horn++ of a deer"), ("leaning_bump", "leaning_bump")]
    for (archive, line), (stem, name) in zip(libraries, expected, strict=True):
        assert line == (f'Blender library {stem}_blender_library.zip: the brush "{name}", resampled from 16 to '
                        "128 px (Blender's VDM brushes are 128 to 2048 px).")
        with zipfile.ZipFile(archive) as zipped:
            assert sorted(zipped.namelist()) == sorted([CATALOGS_FILE, f"{stem}.blend"])
            zipped.extractall(tmp_path / stem)
        assert list_brushes(python, tmp_path / stem / f"{stem}.blend") == [name]
