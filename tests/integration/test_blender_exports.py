"""Sculpts exported by real Blender 5.0.1 as artists export them give the brush of the same sculpt
in brush space: OBJ with the exporter's defaults (Y up), PLY (Z up), a scaled and moved object,
files without UVs, a round plane (tests/integration/blender_exports.py writes them all).

Blender is found by tests/integration/test_blender.py's ``blender_python``
(vdm_mitsuba.assets.library.find_blender_python); without it these tests are skipped, unless
VDM_REQUIRE_BLENDER=1 (CI), which makes them fail.
"""
import subprocess
from pathlib import Path

import numpy as np
import pytest
from test_blender import blender_python  # tests/ is on the path through its conftest.py

import vdm_mitsuba as vm

HERE = Path(__file__).resolve().parent
RESOLUTION = 64
Y_UP = "Y-up mesh (Blender's, ZBrush's and 3D-Coat's OBJ default)"
IN_BRUSH_SPACE = "Z-up mesh in brush space (2 radii wide, centred on the origin): read as it is"
MOVED_Y_UP = f"{Y_UP}, {{shape}}0.2 units wide at (3, 2, -1): read into brush space as X = x, Y = -z, Z = y, " \
             "1 radius = 0.1 units"
MOVED_Z_UP = "Z-up mesh, {shape}0.2 units wide at (3, 1, 2): read into brush space as X = x, Y = y, Z = z, " \
             "1 radius = 0.1 units"
# file, the frame line fit prints, the route; each against PLANE_brush.obj (OBJ, forward Y, up Z)
EXPORTS = [
    ("brush_no_uvs.obj", IN_BRUSH_SPACE, "parameterise"),
    ("default.obj", f"{Y_UP}, {{shape}}2 units wide at (0, 0, 0): read into brush space as X = x, Y = -z, Z = y, "
                    "1 radius = 1 unit", "bake"),
    ("default.ply", IN_BRUSH_SPACE, "bake"),
    ("moved.obj", MOVED_Y_UP, "bake"),
    ("moved.ply", MOVED_Z_UP, "bake"),
    ("moved_no_uvs.ply", MOVED_Z_UP, "parameterise"),
]


@pytest.fixture(scope="module")
def exports(tmp_path_factory):
    """The folder Blender wrote every export into, in one run."""
    folder = tmp_path_factory.mktemp("blender_exports")
    done = subprocess.run([blender_python(), str(HERE / "blender_exports.py"), str(folder)],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    return folder


@pytest.mark.parametrize("plane", ["square", "round"])
@pytest.mark.parametrize("name, frame, route", EXPORTS)
def test_an_export_gives_the_brush_of_its_brush_space_file(exports, plane, name, frame, route):
    reference = vm.fit(exports / f"{plane}_brush.obj", resolution=RESOLUTION)
    # the cone leans 0.3 of its height along +X and 0.15 along -Y: a wrong sign or axis shows
    assert reference.vdm[..., 0].max() > 0.1 and reference.vdm[..., 1].min() < -0.05
    assert reference.info["frame"] == IN_BRUSH_SPACE
    brush = vm.fit(exports / f"{plane}_{name}", resolution=RESOLUTION)
    assert brush.info["frame"] == frame.format(shape="round, " if plane == "round" else "")
    # Blender's round plane has no UVs over the square: both files take the computed map
    assert brush.config.fit.method == ("parameterise" if plane == "round" else route)
    assert np.abs(brush.vdm - reference.vdm).max() < 1e-5


def test_the_exporters_defaults_go_into_the_toml_and_its_config_repeats_the_brush(exports, tmp_path, capsys):
    from vdm_mitsuba.cli import main
    from vdm_mitsuba.exchange.images import read_exr

    out = tmp_path / "a.exr"
    assert main(["fit", str(exports / "square_moved.obj"), "--out", str(out), "--resolution", "32", "--quiet"]) == 0
    printed = capsys.readouterr().out.splitlines()
    assert printed[0] == f"{exports / 'square_moved.obj'}: {MOVED_Y_UP.format(shape='')}"
    assert printed[1].startswith("baked from the mesh's UVs (exact); the map's worst stretch 1.68x; wrote ")
    config = vm.RunConfig.load(out.with_suffix(".toml")).fit
    assert (config.mesh_frame, config.up_axis, config.method) == ("auto", "Y", "bake")
    again = tmp_path / "b.exr"
    assert main(["fit", str(exports / "square_moved.obj"), "--config", str(out.with_suffix(".toml")),
                 "--out", str(again), "--quiet"]) == 0
    assert np.array_equal(read_exr(out), read_exr(again))
    # read as if in brush space, the same file is a plane standing on its edge: refused
    assert main(["fit", str(exports / "square_default.obj"), "--out", str(tmp_path / "c.exr"), "--up-axis", "Z",
                 "--quiet"]) == 2
    assert capsys.readouterr().err == (f"vdm-mitsuba fit: error: {exports / 'square_default.obj'}: its border is "
                                       "displaced up to 1 radii off the plane of its boundary ring (Z up); expected "
                                       "the border at rest, within 0.001 radii (a brush is zero at its edge)\n")
    assert not (tmp_path / "c.exr").exists() and not (tmp_path / "c.toml").exists()
