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
    harvested = vm.harvest(files / "knobs.ply", base=files / "rest.ply" if base else None, resolution=RESOLUTION)
    assert [h.detail.name for h in harvested] == ["knobs_01", "knobs_02"]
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
