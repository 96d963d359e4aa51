"""``harvest`` on sculpts ``stamp`` (Blender's dab, SPEC section 7) made on an analytic sphere: every
detail found, numbered by size, each brush the pick its TOML names; every refusal, by its line,
with nothing written. Real Blender's sculpts: tests/integration/test_harvest_blender.py."""
import functools

import numpy as np
import pytest
import shapes

import vdm_mitsuba as vm
from vdm_mitsuba.cli import main
from vdm_mitsuba.exchange.meshes import write_mesh
from vdm_mitsuba.stamp import Dab, stamp

RESOLUTION = 32
RADIUS = 4.0  # of the host sphere, brush radii
DOWN = np.radians(35)
DABS = [((0.0, 0.0, RADIUS), 1.0, shapes.leaning_bump(64, lean=0.3, height=0.5)),
        ((RADIUS * np.sin(DOWN), 0.0, RADIUS * np.cos(DOWN)), 0.6, shapes.gaussian_lobe(64, height=0.5))]


@functools.cache
def sculpt():
    """(rest, sculpted, faces): the two dabs on the sphere's cap."""
    rest, faces = shapes.sphere(RADIUS, 6, reach=4.5)
    sculpted = rest
    for at, radius, vdm in DABS:
        sculpted, _ = stamp(sculpted, faces, vdm, [Dab(at, radius)])
    return rest, sculpted, faces


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("sculpt")
    rest, sculpted, faces = sculpt()
    write_mesh(tmp / "knobs.ply", sculpted, faces)
    write_mesh(tmp / "rest.ply", rest, faces)
    write_mesh(tmp / "plain.ply", rest, faces)
    return tmp


@pytest.mark.parametrize("base", [True, False])
def test_every_detail_is_found_numbered_by_size_and_each_is_its_pick(files, base):
    said = []
    harvested = vm.harvest(files / "knobs.ply", base=files / "rest.ply" if base else None, resolution=RESOLUTION,
                           say=said.append)
    assert [h.detail.name for h in harvested] == ["knobs_01", "knobs_02"]
    sculpted = sculpt()[1]
    quarter = 0.25 * np.linalg.norm(sculpted.max(axis=0) - sculpted.min(axis=0))
    assert said == ([] if base else [  # the scale the host is estimated at, said (nothing is written)
        "host at rest estimated: the details are what curves more than a host at the scale 0.25 of the mesh's "
        f"bounding diagonal, {quarter:.4g} units; --max-radius sets it"])
    found = [h.detail for h in harvested]
    assert found[0].radius > found[1].radius
    for detail, (at, radius, _) in zip(found, DABS, strict=True):  # the largest is the first dab's
        assert np.linalg.norm(np.subtract(detail.at, at)) < 0.2 * radius, detail
    for h in harvested:
        pick = h.brush.config.pick
        assert (pick.at, pick.radius, pick.angle) == (h.detail.at, h.detail.radius, 0.0) and pick.view == "top"
        again = vm.pick(config={"pick": vars(pick)})
        np.testing.assert_array_equal(again.vdm, h.brush.vdm)


def refused(tmp_path, capsys, *arguments) -> str:
    out = tmp_path / "brushes"
    before = set(tmp_path.iterdir())
    code = main(["harvest", *map(str, arguments), "--out", str(out)])
    captured = capsys.readouterr()
    assert code == 2 and len(captured.err.strip().splitlines()) == 1, captured
    assert set(tmp_path.iterdir()) == before
    return captured.err.strip().removeprefix("vdm-mitsuba harvest: error: ")


def test_a_sculpt_with_no_detail_says_the_threshold_and_writes_nothing(files, tmp_path, capsys):
    code = main(["harvest", str(files / "plain.ply"), "--base", str(files / "rest.ply"), "--out",
                 str(tmp_path / "brushes")])
    lines = capsys.readouterr().out.splitlines()
    assert code == 0 and lines == [f"{files / 'plain.ply'}: no detail stands off the host at rest by more than "
                                   "0.000108 units with a height of at least 0.01 of its radius; nothing written"]
    assert not (tmp_path / "brushes").exists()


def test_a_base_that_does_not_match_is_refused(files, tmp_path, capsys):
    other, faces = shapes.sphere(RADIUS, 5)
    write_mesh(tmp_path / "other.ply", other, faces)
    assert refused(tmp_path, capsys, files / "knobs.ply", "--base", tmp_path / "other.ply").startswith(
        f"--base {tmp_path / 'other.ply'}: {len(other)} vertices and {len(faces)} triangles, the sculpt ")


def test_a_least_radius_above_the_largest_is_refused(files, tmp_path, capsys):
    assert refused(tmp_path, capsys, files / "knobs.ply", "--min-radius", 2, "--max-radius", 1) == (
        "--min-radius 2.0: expected at most --max-radius 1")


def test_a_folder_that_holds_files_is_refused(files, tmp_path, capsys):
    (tmp_path / "brushes").mkdir()
    (tmp_path / "brushes" / "mine.txt").write_text("kept")
    assert refused(tmp_path, capsys, files / "knobs.ply", "--base", files / "rest.ply") == (
        f"--out {tmp_path / 'brushes'}: expected a new or empty folder for the brushes")
    assert (tmp_path / "brushes" / "mine.txt").read_text() == "kept"


def test_a_closed_mesh_whose_detail_leaves_no_band_is_refused_without_the_base(tmp_path, capsys):
    """A closed sphere dabbed by a brush larger than itself: the detail's region, grown until its
    ring is at rest, is the whole sphere, with no band of host round it (pick's refusal, inside the
    line), so no detail can be picked: refused, not 'no detail'."""
    rest, faces = shapes.sphere(1.0, 4, reach=3.0)
    sculpted, _ = stamp(rest, faces, shapes.gaussian_lobe(64, width=0.5), [Dab((0.0, 0.0, 1.0), 2.0)])
    write_mesh(tmp_path / "ball.ply", sculpted, faces)
    line = refused(tmp_path, capsys, tmp_path / "ball.ply")
    assert line.startswith(f"{tmp_path / 'ball.ply'}: none of the 1 details found could be picked (the detail at ")
    # pick's own line inside: the ring on the detail, grown to the radius at rest, takes in the whole ball
    assert line.endswith("is closed (no boundary loop); expected a disk of surface (one piece, no hole, no "
                         "handle))"), line


def test_arrays_are_written_beside_the_brushes_and_every_brush_has_its_round_trip(tmp_path):
    """vm.harvest of a (vertices, faces) pair writes the sculpt into the folder, so that each TOML
    repeats its pick; the index gives every brush's round trip, on the host its pick estimated."""
    import json
    import tomllib

    from vdm_mitsuba.exchange.images import read_exr

    rest, sculpted, faces = sculpt()
    harvested = vm.harvest((sculpted, faces), resolution=RESOLUTION, out=tmp_path / "brushes")
    assert (tmp_path / "brushes" / "sculpt.ply").is_file() and len(harvested) == 2
    index = json.loads((tmp_path / "brushes" / "index.json").read_text())
    assert index["sculpt"] == str((tmp_path / "brushes" / "sculpt.ply").resolve())
    for h, row in zip(harvested, index["brushes"], strict=True):
        toml = tmp_path / "brushes" / f"{h.detail.name}.toml"
        assert tomllib.loads(toml.read_text())["pick"]["mesh"] == index["sculpt"]
        assert main(["pick", "--config", str(toml), "--out", str(tmp_path / "again.exr")]) == 0
        np.testing.assert_array_equal(read_exr(tmp_path / "again.exr"), read_exr(toml.with_suffix(".exr")))
        (tmp_path / "again.exr").unlink()
        # at 32 px a pixel is 0.06 radii: the max is the brush's own sampling (its pick distance says as much)
        assert row["round_trip"]["mean"] < 0.003 and row["round_trip"]["max"] < 1.5 * row["distance"]["max"], row


def test_inside_the_blender_application_the_folder_is_checked_against_it(tmp_path, monkeypatch):
    """The extension's runs are Blender's own Python, which has no bpy: the library is written by the
    application the add-on names in VDM_BLENDER, so harvest's folder check takes that."""
    from vdm_mitsuba.assets import library
    from vdm_mitsuba.errors import InputError
    from vdm_mitsuba.fitting.harvest import check_folder

    def no_bpy():
        raise InputError("no Python with Blender's bpy module")

    monkeypatch.setattr(library, "find_blender_python", no_bpy)
    monkeypatch.delenv("VDM_BLENDER", raising=False)
    with pytest.raises(InputError, match="bpy"):
        check_folder(tmp_path / "brushes")
    monkeypatch.setenv("VDM_BLENDER", str(tmp_path / "blender"))
    assert check_folder(tmp_path / "brushes") == tmp_path / "brushes"
