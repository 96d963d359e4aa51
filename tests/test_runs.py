"""The studio's run queue (vdm_mitsuba.studio.runs) in process, on the tiny model: runs in order,
stop and resume, a restart finding its runs, a failure kept as the run's message."""
import json
import time

import numpy as np
import pytest

import vdm_mitsuba as vm
from vdm_mitsuba.config import resolve_config
from vdm_mitsuba.errors import InputError
from vdm_mitsuba.exchange.images import read_exr
from vdm_mitsuba.runs.folder import DONE, FAILED, INTERRUPTED, QUEUED, RUNNING, RunFolder
from vdm_mitsuba.studio.runs import RunQueue

SMALL = {"resolution": 16, "render_res": 32, "views": 1}


def submit(runs: RunQueue, prompt: str, model, snapshot_every=0, **options):
    config = resolve_config("generate", prompt, model=str(model), **{**SMALL, **options})
    return runs.submit(runs.new_folder(prompt), "generate", config, snapshot_every)


def wait_for(condition, timeout=120.0):
    end = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < end, "timed out"
        time.sleep(0.05)


def test_runs_finish_in_order_as_the_api_makes_them(tmp_path, tiny_model):
    runs = RunQueue(tmp_path)
    try:
        first = submit(runs, "A horn++ of a deer", tiny_model, iterations=3)
        second = submit(runs, "a dragon scale", tiny_model, iterations=2)
        assert (first.id, second.id) == ("0001-a_horn_of_a_deer", "0002-a_dragon_scale")
        assert runs.wait(second.id, 120).state == DONE and first.state == DONE
    finally:
        runs.shutdown()
    status = first.outputs.status()  # the status file, as a batch's brush has it
    assert (status.state, status.iteration, status.total, status.message) == (DONE, 3, 3, "")
    assert json.loads((first.folder / "run.json").read_text()) == {
        "id": first.id, "command": "generate", "snapshot_every": 0, "half": False, "title": "A horn++ of a deer",
        "route": ""}
    assert first.outputs.finished() and first.preview == first.folder / "brush.png"
    assert first.preview.is_file() and not first.checkpoint.exists()
    again = vm.generate(config=first.folder / "run.toml", out=tmp_path / "again.exr", snapshot_every=0)
    assert np.array_equal(read_exr(first.vdm), again.vdm)


def test_stop_and_resume_reach_the_uninterrupted_brush(tmp_path, tiny_model):
    runs = RunQueue(tmp_path)
    try:
        long = submit(runs, "a long run", tiny_model, snapshot_every=5, iterations=100)  # stopped past 6
        waiting = submit(runs, "waits its turn", tiny_model, iterations=2)
        runs.stop(waiting.id)  # queued: it never starts
        assert (waiting.state, waiting.message) == (INTERRUPTED, "stopped before it started")
        wait_for(lambda: long.state == RUNNING and long.iteration > 6)
        RunFolder(long.vdm).request_stop()  # as a terminal would: the run folder carries the request
        assert runs.wait(long.id, 60).state == INTERRUPTED
        assert 6 < long.iteration < 100 and long.checkpoint.is_file() and not long.vdm.exists()
        RunFolder(long.vdm).request_stop()  # asked again after it stopped: Resume answers it, as the add-on does
        assert runs.resume(long.id).message == "resuming"
        assert runs.resume(waiting.id).message == "starting over (no checkpoint was saved)"
        assert runs.wait(long.id, 600).state == DONE and runs.wait(waiting.id, 120).state == DONE
        with pytest.raises(InputError) as error:
            runs.resume(long.id)
        assert str(error.value) == f"run {long.id} is done: only an interrupted run can be resumed"
    finally:
        runs.shutdown()
    whole = vm.generate(config=long.folder / "run.toml", snapshot_every=0)
    assert np.array_equal(read_exr(long.vdm), whole.vdm)


def test_a_restarted_queue_finds_its_runs(tmp_path, tiny_model):
    runs = RunQueue(tmp_path)
    runs.shutdown()  # no worker: both runs stay as written
    killed = submit(runs, "killed mid-run", tiny_model, iterations=2)
    left = submit(runs, "still queued", tiny_model, iterations=2)
    killed.outputs.write_status(RUNNING, 1, 2)  # as recorded_run leaves it when the process is killed
    again = RunQueue(tmp_path)
    try:
        assert again.wait(left.id, 120).state == DONE
        assert (again.runs[killed.id].state, again.runs[killed.id].message) == (
            INTERRUPTED, "the studio stopped during this run")
    finally:
        again.shutdown()


def test_a_run_that_fails_keeps_the_reason_and_the_worker_goes_on(tmp_path, tiny_model):
    missing = tmp_path / "no-model-here"
    with pytest.raises(InputError) as error:
        vm.load_guide(str(missing))
    runs = RunQueue(tmp_path)
    try:
        failed = submit(runs, "a horn", missing, iterations=2)
        after = submit(runs, "a horn", tiny_model, iterations=1)
        assert runs.wait(after.id, 120).state == DONE
    finally:
        runs.shutdown()
    assert (failed.state, failed.message) == (FAILED, str(error.value))
    assert failed.outputs.status().state == FAILED
    assert QUEUED not in {run.state for run in runs.runs.values()}
