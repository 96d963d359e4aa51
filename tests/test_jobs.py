"""vdm_mitsuba.runs.folder and .recorded: the run folder's names and status, its stop file, and
the thread count a run records."""
from pathlib import Path

import pytest
import torch

import vdm_mitsuba as vm
from vdm_mitsuba.config import RunConfig
from vdm_mitsuba.exchange.images import read_exr
from vdm_mitsuba.runs.folder import DONE, FAILED, INTERRUPTED, RUNNING, RunFolder, Status

SMALL = dict(resolution=16, render_res=64, views=1)


def test_a_run_folder_names_everything_beside_its_exr(tmp_path):
    folder = RunFolder(tmp_path / "horn.exr", snapshot_every=5)
    assert (folder.config, folder.checkpoint, folder.snapshots, folder.preview, folder.status_path) == (
        tmp_path / "horn.toml", tmp_path / "horn.checkpoint.npz", tmp_path / "horn_snapshots", tmp_path / "horn.png",
        tmp_path / "horn.status.json")
    assert folder.stop_path == tmp_path / "horn.stop" and not folder.stop_requested()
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
    from vdm_mitsuba.jobs.recorded import recorded_run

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


def test_a_stop_file_stops_the_run_and_resume_continues_to_the_same_brush(tmp_path, tiny_model, one_thread,
                                                                         monkeypatch):
    """The stop file is the request any process can make, on any system (a signal reaches only
    the run's own main thread, and Windows has no SIGINT to send). The status names its files by
    absolute paths, for a client in another folder."""
    settings = dict(model=str(tiny_model), iterations=6, snapshot_every=2, **SMALL)
    whole = vm.generate("a horn++", out=tmp_path / "whole.exr", **settings)
    monkeypatch.chdir(tmp_path)
    folder = RunFolder(Path("split.exr"))

    def ask_at_3(iteration, loss, brush):
        if iteration == 3:
            folder.request_stop()  # as another process would: a file beside the run

    with pytest.raises(vm.Interrupted) as stopped:
        vm.generate("a horn++", out=folder.vdm, callback=ask_at_3, **settings)
    assert stopped.value.iteration == 3 and not folder.stop_requested()  # honoured, and taken back
    status = folder.status()
    assert (status.state, status.iteration, status.total, status.checkpoint) == (INTERRUPTED, 3, 6,
                                                                                str(tmp_path / "split.checkpoint.npz"))
    assert status.snapshot == str(tmp_path / "split_snapshots" / "iter_000002.exr")
    assert status.snapshot_views == str(tmp_path / "split_snapshots" / "iter_000002.png")
    resumed = vm.generate("a horn++", out=folder.vdm, resume=True, **settings)
    assert resumed.vdm.tobytes() == whole.vdm.tobytes()
    status = folder.status()
    assert (status.state, status.iteration, status.total, status.checkpoint) == (DONE, 6, 6, None)
    assert isinstance(status.loss, float) and status.snapshot == str(tmp_path / "split_snapshots" / "iter_000006.exr")


def test_a_run_that_fails_after_it_began_says_why_and_a_refused_one_leaves_nothing(tmp_path, tiny_model, one_thread):
    settings = dict(model=str(tiny_model), iterations=4, **SMALL)

    def refuse_at_2(iteration, loss, brush):
        if iteration == 2:
            raise vm.InputError.bad_value("iterations", 4, "a run that is not refused at iteration 2")

    with pytest.raises(vm.InputError):
        vm.generate("a horn++", out=tmp_path / "failed.exr", callback=refuse_at_2, **settings)
    status = RunFolder(tmp_path / "failed.exr").status()
    assert (status.state, status.iteration) == (FAILED, 2)
    assert status.message == "iterations = 4: expected a run that is not refused at iteration 2"
    assert (status.reason["keyword"], status.reason["value"], status.reason["expected"]) == (
        "iterations", 4, "a run that is not refused at iteration 2")
    assert status.reason["words"][0] == {"keyword": "iterations", "form": "setting", "text": "4"}
    with pytest.raises(vm.InputError, match="^device cuda: no CUDA device"):  # refused once the run began
        vm.generate("a horn++", out=tmp_path / "refused.exr", device="cuda", **settings)
    assert not [p.name for p in tmp_path.iterdir() if p.name.startswith("refused")]  # not even a status
