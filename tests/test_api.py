"""The public Python API: ``import vdm_mitsuba as vm`` on the tiny model, against the CLI."""
import inspect

import numpy as np
import pytest

import vdm_mitsuba as vm
from vdm_mitsuba.cli import main
from vdm_mitsuba.config import RunConfig, read_toml, run_options
from vdm_mitsuba.exchange.images import read_exr
from vdm_mitsuba.fitting.targets import displaced_pixels
from vdm_mitsuba.initial import spike_vdm
from vdm_mitsuba.stamp import VIEWS, Dab, builtin_mesh, stamp

SMALL = {"resolution": 16, "render_res": 32, "views": 2}


@pytest.fixture(scope="module")
def guide(tiny_model):
    return vm.load_guide(str(tiny_model))


def test_public_names_are_importable_and_listed():
    for name in vm.__all__:
        assert getattr(vm, name) is not None
    with pytest.raises(AttributeError):
        vm.no_such_name  # noqa: B018


def test_every_cli_flag_is_a_keyword_with_the_clis_default():
    for command, function in (("generate", vm.generate), ("fit", vm.fit), ("pick", vm.pick), ("harvest", vm.harvest)):
        signature = inspect.signature(function)
        for option in run_options(command):
            assert option.keyword in signature.parameters, option
            shown = signature.parameters[option.keyword].default
            assert shown == ((not option.default) if option.invert else option.default), option
    assert inspect.signature(vm.generate).parameters["lam"].default == 15.0
    assert inspect.signature(vm.fit).parameters["iterations"].default == 400  # fit's own defaults
    assert inspect.signature(vm.fit).parameters["coarse_res"].default == 32
    assert inspect.signature(vm.generate).parameters["coarse_res"].default == 0  # off for generate


def test_unknown_keyword_is_a_type_error_naming_it(tiny_model):
    with pytest.raises(TypeError, match="render_resolution"):
        vm.generate("a horn", model=str(tiny_model), render_resolution=64)


@pytest.mark.parametrize("keyword, value, flag, expected", [
    ("iterations", 0, "--iterations", "at least 1"),
    ("render_res", 4, "--render-res", "an integer of at least 8"),  # once named render_resolution, no keyword
    ("lam", -1.0, "--lambda", "a non-negative number")])
def test_bad_input_names_the_keyword_and_the_cli_names_the_flag(tiny_model, capsys, keyword, value, flag, expected):
    with pytest.raises(vm.InputError) as raised:
        vm.generate("a horn", model=str(tiny_model), **{keyword: value})
    assert isinstance(raised.value, ValueError)
    assert str(raised.value) == f"{keyword} = {value!r}: expected {expected}"
    assert main(["generate", "a horn", "--model", str(tiny_model), "--out", "x.exr", flag, str(value)]) == 2
    assert capsys.readouterr().err == f"vdm-mitsuba generate: error: {flag} {value!r}: expected {expected}\n"


def test_a_shared_guide_carries_nothing_from_one_run_to_the_next(guide):
    first = vm.generate("A horn++ of a deer", guide=guide, iterations=3, **SMALL)
    vm.generate("a dragon scale", guide=guide, iterations=2, init="spike", **SMALL)  # something else between
    again = vm.generate("A horn++ of a deer", guide=guide, iterations=3, **SMALL)
    assert np.abs(first.vdm).max() > 0
    assert np.array_equal(first.vdm, again.vdm)
    assert first.config.guidance.prompt == "A horn++ of a deer" and first.prompt == "A horn++ of a deer"


def test_api_brush_equals_the_clis_brush_from_its_toml_bit_for_bit(guide, tmp_path):
    brush = vm.generate("A horn++ of a deer", guide=guide, iterations=3, init="spike", out=tmp_path / "api.exr",
                        **SMALL)
    assert brush.path == tmp_path / "api.exr" and (tmp_path / "api.toml").is_file()
    assert main(["generate", "--config", str(tmp_path / "api.toml"), "--out", str(tmp_path / "cli.exr"),
                 "--quiet"]) == 0
    assert np.array_equal(read_exr(tmp_path / "api.exr"), read_exr(tmp_path / "cli.exr"))
    assert np.array_equal(read_exr(tmp_path / "cli.exr"), brush.vdm)
    assert (tmp_path / "api.toml").read_text() == (tmp_path / "cli.toml").read_text()


def test_fit_from_a_vdm_array_writes_its_target_and_the_cli_reproduces_it(tmp_path):
    target = spike_vdm(16) * 0.5
    brush = vm.fit(target, iterations=3, resolution=16, render_res=32, views=1, out=tmp_path / "a.exr")
    assert read_exr(tmp_path / "a.target.exr").tolist() == target.tolist()
    # an oracle above it: vertex-to-vertex distances can only exceed the vertex-to-surface ones fit reports
    made, wanted = vm.Brush.load(tmp_path / "a.exr").mesh()[0], vm.Brush(target).mesh()[0]
    mine, theirs = made[displaced_pixels(brush.vdm)], wanted[displaced_pixels(target)]

    def nearest(points, cloud):
        return np.sqrt(((points[:, None] - cloud[None]) ** 2).sum(-1)).min(axis=1)

    upper = np.concatenate([nearest(mine, wanted), nearest(theirs, made)]).mean()
    assert 0 < brush.info["distance"]["mean"] <= upper + 1e-6
    assert main(["fit", str(tmp_path / "a.target.exr"), "--config", str(tmp_path / "a.toml"),
                 "--out", str(tmp_path / "b.exr"), "--quiet"]) == 0
    assert np.array_equal(read_exr(tmp_path / "a.exr"), read_exr(tmp_path / "b.exr"))


def test_a_run_of_a_toml_reads_it_once_for_its_fields_and_threads(guide, tmp_path, monkeypatch):
    from vdm_mitsuba import api, config

    vm.generate("a horn", guide=guide, iterations=2, out=tmp_path / "a.exr", **SMALL)
    reads = []
    for module in (api, config):
        monkeypatch.setattr(module, "read_toml", lambda path, read=module.read_toml: reads.append(path) or read(path))
    brush = vm.generate(guide=guide, config=tmp_path / "a.toml")
    assert reads == [tmp_path / "a.toml"]
    assert brush.info["threads"] == read_toml(tmp_path / "a.toml")["result"]["threads"]


def test_a_fit_reads_its_target_file_once(tmp_path, monkeypatch):
    """check_run reads the target to check it, and the fit goes on with what it read."""
    from vdm_mitsuba.fitting import targets

    vm.Brush(spike_vdm(16) * 0.5).save(tmp_path / "t.exr")
    reads, load_target = [], targets.load_target
    monkeypatch.setattr(targets, "load_target", lambda path, fit: reads.append(path) or load_target(path, fit))
    vm.fit(tmp_path / "t.exr", iterations=1, resolution=16, render_res=32, views=1)
    assert reads == [str(tmp_path / "t.exr")]


def test_fit_from_a_mesh_pair_in_memory_writes_nothing(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    vertices, faces = vm.Brush(spike_vdm(16) * 0.5).mesh()
    brush = vm.fit((vertices, faces), iterations=2, resolution=16, render_res=32, views=1, match="surface")
    assert brush.path is None and list(tmp_path.iterdir()) == []
    assert brush.vdm.shape == (16, 16, 3)
    with pytest.raises(vm.InputError, match="vertices"):
        vm.fit((vertices[:, :2], faces), iterations=2)


def test_callback_sees_each_iteration_and_can_stop_with_a_checkpoint(guide, tmp_path):
    seen = []

    def callback(iteration, loss, brush):
        seen.append((iteration, brush.vdm.shape))
        return iteration < 2

    with pytest.raises(vm.Interrupted) as stopped:
        vm.generate("a horn", guide=guide, iterations=5, out=tmp_path / "h.exr", callback=callback, **SMALL)
    assert seen == [(1, (16, 16, 3)), (2, (16, 16, 3))]
    assert stopped.value.iteration == 2 and stopped.value.checkpoint == tmp_path / "h.checkpoint.npz"
    assert stopped.value.brush.vdm.shape == (16, 16, 3) and not (tmp_path / "h.exr").exists()
    resumed = vm.generate("a horn", guide=guide, iterations=5, out=tmp_path / "h.exr", resume=True, **SMALL)
    whole = vm.generate("a horn", guide=guide, iterations=5, **SMALL)
    assert np.array_equal(resumed.vdm, whole.vdm)
    assert not (tmp_path / "h.checkpoint.npz").exists()


def test_a_guide_refuses_a_run_that_asks_for_another_model(guide):
    with pytest.raises(vm.InputError, match="load another guide"):
        vm.generate("a horn", guide=guide, model="another/model")


def test_brush_load_save_mesh_preview_stamp_export_evaluate(tmp_path):
    brush = vm.Brush(spike_vdm(32) * 0.5)
    with pytest.raises(vm.InputError, match="nan|NaN"):
        vm.Brush(np.full((16, 16, 3), np.nan, np.float32))
    brush.save(tmp_path / "s.exr")
    loaded = vm.Brush.load(tmp_path / "s.exr")
    assert np.array_equal(loaded.vdm, brush.vdm) and loaded.config is None
    vertices, faces = loaded.mesh()
    assert vertices.shape == (32 * 32, 3) and faces.shape[1] == 3
    sheet = loaded.preview(tmp_path / "s.png", views=2, columns=2, size=32)
    assert sheet.shape == (32, 64, 3) and (tmp_path / "s.png").is_file()
    moved, _ = loaded.stamp(on="plane", at=[(0.2, 0, 0)], radius=0.5, angle=30)
    plane = builtin_mesh("plane")
    expected, _ = stamp(*plane, brush.vdm, [Dab((0.2, 0, 0), 0.5, 1.0, np.deg2rad(30))], VIEWS["top"])
    assert np.array_equal(moved, expected) and moved[:, 2].max() > 0.1
    written = loaded.export(tmp_path / "e.exr", resolution=128)
    assert read_exr(written["vdm"]).shape == (128, 128, 3)
    figures = loaded.evaluate()
    assert figures["self_intersection"] == 0 and figures["border_zero"] and figures["clip_score"] is None


def test_a_brush_shows_its_size_height_and_origin_not_its_pixels(guide, tmp_path):
    brush = vm.generate("a horn", guide=guide, iterations=2, out=tmp_path / "h.exr", **SMALL)
    height = f"{brush.vdm[..., 2].max():.3g}"
    assert repr(brush) == f"Brush(16x16 px, height up to {height} radii, prompt 'a horn', {tmp_path / 'h.exr'})"
    bump = np.zeros((32, 32, 3), np.float32)
    bump[16, 16, 2] = 0.5
    assert repr(vm.Brush(bump)) == "Brush(32x32 px, height up to 0.5 radii, no run config)"


def test_newline_prompt_brush_resumes_and_evaluates(guide, tmp_path):
    brush = vm.generate("A horn\nof a deer", guide=guide, iterations=2, out=tmp_path / "n.exr", **SMALL)
    assert RunConfig.load(tmp_path / "n.toml").guidance.prompt == "A horn\nof a deer"
    assert vm.Brush.load(tmp_path / "n.exr").prompt == brush.prompt
    assert main(["eval", str(tmp_path / "n.exr"), "--no-clip", "--out", str(tmp_path / "r")]) == 0


def test_generate_runs_coarse_to_fine_when_asked(guide):
    """The loop's schedule is generate's too (its guidance sees each level's renders)."""
    seen = []
    brush = vm.generate("a horn", guide=guide, iterations=4, coarse_res=8,
                        callback=lambda i, loss, b: seen.append(b.vdm.shape), **SMALL)
    assert brush.vdm.shape == (16, 16, 3) and seen == [(16, 16, 3)] * 4
    assert not np.array_equal(brush.vdm, vm.generate("a horn", guide=guide, iterations=4, **SMALL).vdm)


def test_fit_and_evaluate_from_a_worker_thread_then_the_process_exits_cleanly(tmp_path):
    """A render farm's worker pool, a Blender timer: the API from a thread other than the main one.
    PyMeshLab loaded first in such a thread made the interpreter abort at exit
    (malloc_consolidate(): unaligned fastbin chunk detected, status 134); the figure is now ours."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    root = Path(vm.__file__).resolve().parents[1]
    code = f"""
import threading
import vdm_mitsuba as vm
results = []
def work():
    brush = vm.fit({str(root / "scenes" / "ear.ply")!r}, resolution=32, out={str(tmp_path / "new" / "ear.exr")!r})
    results.append(brush.info["self_intersection"])
    results.append(vm.evaluate([brush.path])["brushes"][0]["self_intersection"])
worker = threading.Thread(target=work)
worker.start()
worker.join()
print(results)
"""
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(root), os.environ.get("PYTHONPATH", "")]))
    done = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=env, capture_output=True, text=True,
                          timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    assert done.stdout.strip() == "[0.0, 0.0]", done.stdout + done.stderr[-3000:]
    assert (tmp_path / "new" / "ear.exr").is_file()  # out= makes its folder
