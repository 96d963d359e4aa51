"""The faults a run meets (issue 33), each on the tiny model through the CLI: a run killed with
SIGKILL resumes bit for bit, a second run into a held output is refused in one line, a hold left by
a run that is gone is taken over, a cut checkpoint, a corrupt TOML or status file is bad input
left as it is, a full disk and an output path that is a folder are one line with no TOML
left without its EXR."""
import errno
import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from vdm_mitsuba.cli import main
from vdm_mitsuba.errors import InputError
from vdm_mitsuba.exchange.images import read_exr
from vdm_mitsuba.runs.hold import Held, hold, hold_path

REPO = Path(__file__).resolve().parents[1]
SMALL = ["--resolution", "16", "--render-res", "32", "--views", "1", "--quiet"]
ITERATIONS = ["--iterations", "30", "--snapshot-every", "2"]
ENV = dict(os.environ, OMP_NUM_THREADS="1", PYTHONPATH=str(REPO))


def arguments(tiny_model, out: Path, *extra) -> list[str]:
    return ["generate", "a horn++ of a deer", "--model", str(tiny_model), "--out", str(out), *SMALL, *ITERATIONS,
            *extra]


def command(tiny_model, out: Path, *extra) -> list[str]:
    return [sys.executable, "-m", "vdm_mitsuba.cli", *arguments(tiny_model, out, *extra)]


def wait_for(condition, timeout=180.0):
    end = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < end, "timed out"
        time.sleep(0.05)


def iteration(out: Path) -> int:
    try:
        return json.loads(out.with_suffix(".status.json").read_text())["iteration"]
    except (OSError, ValueError):
        return 0


@pytest.fixture(scope="module")
def whole(tmp_path_factory, tiny_model) -> np.ndarray:
    """The uninterrupted run's brush, made here on one torch thread as the runs below are (OMP_NUM_THREADS)."""
    import torch

    out = tmp_path_factory.mktemp("whole") / "whole.exr"
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        assert main(arguments(tiny_model, out)) == 0
    finally:
        torch.set_num_threads(threads)
    return read_exr(out)


def test_a_killed_run_resumes_bit_for_bit_taking_over_its_hold(tmp_path, tiny_model, whole):
    out = tmp_path / "split.exr"
    run = subprocess.Popen(command(tiny_model, out), cwd=REPO, env=ENV)
    wait_for(lambda: iteration(out) >= 10 and out.with_suffix(".checkpoint.npz").exists())
    run.send_signal(signal.SIGKILL)
    run.wait(timeout=60)
    assert json.loads(hold_path(out).read_text())["pid"] == run.pid, "SIGKILL leaves the hold file behind"
    resumed = subprocess.run(command(tiny_model, out, "--resume"), cwd=REPO, env=ENV, timeout=600,
                             capture_output=True, text=True)
    assert resumed.returncode == 0, resumed.stderr
    assert f"{out}: took over its hold from pid {run.pid} on {socket.gethostname()}" in resumed.stderr
    assert np.abs(whole).max() > 1e-3
    assert np.array_equal(read_exr(out), whole), np.abs(read_exr(out) - whole).max()
    assert not hold_path(out).exists()


def test_a_second_run_into_a_held_output_is_refused_and_the_first_brush_is_whole(tmp_path, tiny_model, whole,
                                                                                 capsys):
    out = tmp_path / "two.exr"
    first = subprocess.Popen(command(tiny_model, out), cwd=REPO, env=ENV)
    wait_for(lambda: iteration(out) >= 2)
    first.send_signal(signal.SIGSTOP)  # alive and holding OUT however fast the rest of it would run
    second = ["generate", "a dragon scale", "--model", str(tiny_model), "--out", str(out), *SMALL]
    try:
        assert main(second) == 2
    finally:
        first.send_signal(signal.SIGCONT)
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert err.startswith(f"vdm-mitsuba generate: error: {out}: held by the run of pid {first.pid} on "
                          f"{socket.gethostname()} since "), err
    assert err.endswith("; choose another --out or stop that run"), err
    assert json.loads(out.with_suffix(".status.json").read_text())["pid"] == first.pid
    assert first.wait(timeout=600) == 0
    assert np.array_equal(read_exr(out), whole)


def test_a_hold_left_by_a_run_that_is_gone_is_taken_over(tmp_path, capsys):
    out = tmp_path / "stale.exr"
    gone = subprocess.run([sys.executable, "-c", "import os, signal, sys; from vdm_mitsuba.runs.hold import hold\n"
                           "with hold(sys.argv[1]): os.kill(os.getpid(), signal.SIGKILL)", str(out)],
                          cwd=REPO, env=ENV, timeout=60)
    assert gone.returncode == -signal.SIGKILL
    left = json.loads(hold_path(out).read_text())
    with hold(out):
        assert json.loads(hold_path(out).read_text())["pid"] == os.getpid()
        refused = []
        other = threading.Thread(target=lambda: refused.append(_refusal(out)))
        other.start()
        other.join()
        with hold(out):  # re-entrant in the thread that holds it
            pass
        assert hold_path(out).exists()
    assert not hold_path(out).exists()
    assert f"{out}: took over its hold from pid {left['pid']} on {left['host']} since {left['since']}, a run " \
           "that is gone" in capsys.readouterr().err
    assert refused[0].startswith(f"{out}: held by the run of pid {os.getpid()}"), refused


def _refusal(out: Path) -> str:
    try:
        with hold(out):
            return "not refused"
    except Held as err:
        return str(err)


def test_a_hold_of_another_host_is_not_taken_over(tmp_path):
    out = tmp_path / "far.exr"
    hold_path(out).write_text(json.dumps({"pid": 1, "host": "elsewhere", "since": "2026-12-23T20:00:00Z"}))
    assert _refusal(out) == (f"{out}: held by the run of pid 1 on elsewhere since 2026-12-23T20:00:00Z (another "
                             f"host: if that run is gone, delete {hold_path(out)}); choose another out or stop "
                             "that run")


def stopped_run(tmp_path, tiny_model) -> Path:
    """A run stopped at its first snapshot, its checkpoint kept: the folder's files."""
    import vdm_mitsuba as vm

    with pytest.raises(vm.Interrupted):
        vm.generate("a horn", model=str(tiny_model), resolution=16, render_res=64, views=2, iterations=4,
                    out=tmp_path / "cut.exr", snapshot_every=2, callback=lambda k, loss, brush: k < 2)
    return tmp_path / "cut.exr"


def listing(folder: Path) -> dict:
    return {p.relative_to(folder): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def test_a_cut_checkpoint_is_refused_in_one_line_and_left_as_it_is(tmp_path, tiny_model, capsys):
    out = stopped_run(tmp_path, tiny_model)
    capsys.readouterr()  # the stopped run's notes
    checkpoint = out.with_suffix(".checkpoint.npz")
    checkpoint.write_bytes(checkpoint.read_bytes()[: checkpoint.stat().st_size // 2])  # a copy that stopped
    before = listing(tmp_path)
    assert main(["generate", "a horn", "--model", str(tiny_model), "--out", str(out), "--resolution", "16",
                 "--render-res", "64", "--views", "2", "--iterations", "4", "--snapshot-every", "2", "--quiet",
                 "--resume"]) == 2
    err = capsys.readouterr().err.strip()
    assert err == (f"vdm-mitsuba generate: error: {checkpoint}: a damaged checkpoint (BadZipFile: File is not a zip "
                   "file); run without --resume to start again (the checkpoint is left as it is)"), err
    assert listing(tmp_path) == before, "nothing written, nothing deleted"


def test_a_corrupt_toml_or_status_file_is_refused_in_one_line(tmp_path, tiny_model, capsys):
    config = tmp_path / "run.toml"
    config.write_text("[optim]\niterations = 4\n[grid\n")
    out = tmp_path / "brush.exr"
    args = ["generate", "a horn", "--model", str(tiny_model), "--out", str(out), *SMALL]
    assert main([*args, "--config", str(config)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"vdm-mitsuba generate: error: {config}: expected a readable TOML run config ("), err
    assert len(err.splitlines()) == 1
    status = out.with_suffix(".status.json")
    status.write_text('{"state": "running", "iter')  # cut short
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"vdm-mitsuba generate: error: {status}: a damaged status file (JSONDecodeError: "), err
    assert err.endswith("; delete it to run into --out again (the status file is left as it is)"), err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["brush.status.json", "run.toml"]
    assert status.read_text() == '{"state": "running", "iter'


@pytest.fixture
def small_disk(tmp_path, monkeypatch):
    """A folder on a 600 kB tmpfs filled up to 3 pages (where mount is allowed: root), so the brush's
    EXR cannot be written after the hold and status files; else OSError(ENOSPC) injected where a
    temporary EXR is made. Yields (folder, which ran)."""
    disk = tmp_path / "disk"
    disk.mkdir()
    mounted = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=600k", "tmpfs", str(disk)],
                             capture_output=True).returncode == 0
    if mounted:
        free = os.statvfs(disk).f_bavail * os.statvfs(disk).f_frsize
        (disk / "filler").write_bytes(b"\0" * (free - 3 * 4096))
        yield disk, "tmpfs"
        subprocess.run(["umount", str(disk)], check=True)
        return
    import vdm_mitsuba.exchange.atomic as atomic

    real = atomic.tempfile.mkstemp

    def full(*args, suffix="", **kwargs):
        if suffix == ".exr":
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return real(*args, suffix=suffix, **kwargs)

    monkeypatch.setattr(atomic.tempfile, "mkstemp", full)
    yield disk, "injected"


def test_a_full_disk_is_one_line_and_leaves_no_toml_without_its_exr(small_disk, tiny_model, capsys):
    disk, kind = small_disk
    out = disk / "x.exr"
    assert main(["generate", "a horn", "--model", str(tiny_model), "--out", str(out), "--resolution", "32",
                 "--render-res", "64", "--views", "2", "--iterations", "2", "--snapshot-every", "0", "--quiet"]) == 1
    *notes, err = capsys.readouterr().err.strip().splitlines()
    assert err == f"vdm-mitsuba generate: error: {out}: could not be written (No space left on device)", (kind, err)
    assert all("used as it is, unchecked" in note for note in notes), notes  # the tiny model's one note
    assert sorted(p.name for p in disk.iterdir()) == sorted(["x.status.json"] + (["filler"] if kind == "tmpfs" else []))
    status = json.loads(out.with_suffix(".status.json").read_text())
    assert status["state"] == "failed" and status["message"] == f"{out}: could not be written (No space left on device)"


def test_an_output_path_that_is_a_folder_is_one_line(tmp_path, tiny_model, capsys):
    (tmp_path / "x.exr").mkdir()
    assert main(["generate", "a horn", "--model", str(tiny_model), "--out", str(tmp_path / "x.exr"), *SMALL,
                 "--iterations", "2"]) == 2
    err = capsys.readouterr().err.strip()
    assert err == (f"vdm-mitsuba generate: error: {tmp_path / 'x.exr'}: expected a file to write, found a folder "
                   "(Is a directory)"), err
    assert [p.name for p in tmp_path.iterdir()] == ["x.exr"] and not any((tmp_path / "x.exr").iterdir())


def test_brush_load_with_a_corrupt_toml_beside_it_is_bad_input(tmp_path):
    import vdm_mitsuba as vm

    brush = vm.Brush(np.zeros((8, 8, 3), np.float32))
    brush.save(tmp_path / "b.exr")
    (tmp_path / "b.toml").write_bytes(b"\xff\xfe not toml")
    with pytest.raises(InputError, match=r"b\.toml: expected a readable TOML run config"):
        vm.Brush.load(tmp_path / "b.exr")
