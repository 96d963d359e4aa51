"""vdm_mitsuba.runs.folder: the run folder's names and status, and the thread count a run records."""
import pytest
import torch

import vdm_mitsuba as vm
from vdm_mitsuba.config import RunConfig
from vdm_mitsuba.files import read_exr
from vdm_mitsuba.runs.folder import DONE, RUNNING, RunFolder, Status, slug

SMALL = dict(resolution=16, render_res=64, views=1)


def test_a_run_folder_names_everything_beside_its_exr(tmp_path):
    folder = RunFolder(tmp_path / "horn.exr", snapshot_every=5)
    assert (folder.config, folder.checkpoint, folder.snapshots, folder.preview, folder.status_path) == (
        tmp_path / "horn.toml", tmp_path / "horn.checkpoint.npz", tmp_path / "horn_snapshots", tmp_path / "horn.png",
        tmp_path / "horn.status.json")
    assert folder.status() is None and not folder.finished() and folder.snapshot_files() == []
    written = folder.write_status(RUNNING, 3, 10)
    assert folder.status() == written and written[:3] == (RUNNING, 3, 10) and isinstance(written, Status)
    for suffix in (".exr", ".toml"):
        (tmp_path / f"horn{suffix}").write_text("")
    assert not folder.finished()  # no preview yet
    (tmp_path / "horn.png").write_text("")
    assert folder.finished()
    with pytest.raises(ValueError, match="state 'started': expected one of queued, running, interrupted, done, failed"):
        folder.write_status("started", 0, 10)


def test_a_run_folder_refuses_what_it_cannot_write(tmp_path):
    with pytest.raises(vm.InputError) as raised:
        RunFolder(tmp_path / "horn.png")
    assert str(raised.value) == f"out = {str(tmp_path / 'horn.png')!r}: expected a file name ending in .exr"


def test_slug_is_one_rule():
    assert slug("  (Dragon) horn++, 1.3!  ") == "dragon_horn_1_3"
    assert slug("+++") == "brush" and len(slug("a" * 100)) == 60


def test_a_brush_made_under_one_thread_is_remade_by_its_toml_under_two(tmp_path, tiny_model):
    threads = torch.get_num_threads()
    try:
        torch.set_num_threads(1)
        made = vm.generate("a horn++", model=str(tiny_model), iterations=3, out=tmp_path / "one.exr", **SMALL)
        assert made.info["threads"] == 1
        assert "threads = 1" in (tmp_path / "one.toml").read_text()
        torch.set_num_threads(2)
        again = vm.generate(config=tmp_path / "one.toml", out=tmp_path / "again.exr")
        assert torch.get_num_threads() == 2  # the run's count is the TOML's, and torch's is given back
    finally:
        torch.set_num_threads(threads)
    assert again.info["threads"] == 1
    assert read_exr(tmp_path / "one.exr").tobytes() == read_exr(tmp_path / "again.exr").tobytes()
    assert RunConfig.load(tmp_path / "again.toml") == RunConfig.load(tmp_path / "one.toml")


def test_a_recorded_run_ends_done_with_its_preview(tmp_path, tiny_model):
    from vdm_mitsuba.config import resolve_config
    from vdm_mitsuba.runs.recorded import recorded_run

    config = resolve_config("generate", "a horn", model=str(tiny_model), iterations=2, **SMALL)
    folder = RunFolder(tmp_path / "horn.exr")
    seen = []
    recorded_run("generate", config, folder, callback=lambda i, loss, brush: seen.append(folder.status()[:3]))
    assert seen == [(RUNNING, 1, 2), (RUNNING, 2, 2)]
    assert folder.status()[:3] == (DONE, 2, 2) and folder.finished()


def test_a_resumed_run_takes_its_checkpoints_thread_count(tmp_path, tiny_model):
    settings = dict(model=str(tiny_model), iterations=4, **SMALL)
    threads = torch.get_num_threads()
    try:
        torch.set_num_threads(1)
        whole = vm.generate("a horn++", out=tmp_path / "whole.exr", **settings)
        with pytest.raises(vm.Interrupted):
            vm.generate("a horn++", out=tmp_path / "split.exr", callback=lambda i, loss, brush: i < 2, **settings)
        torch.set_num_threads(2)
        resumed = vm.generate("a horn++", out=tmp_path / "split.exr", resume=True, **settings)
    finally:
        torch.set_num_threads(threads)
    assert resumed.info["threads"] == 1
    assert resumed.vdm.tobytes() == whole.vdm.tobytes()
