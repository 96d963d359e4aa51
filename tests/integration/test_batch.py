"""``vdm-mitsuba batch``: prompt files, a local batch stopped and resumed, a real Ray cluster with a
worker killed mid-brush, and bad input. Every brush is checked against a plain ``generate --config``
of its own TOML, bit for bit."""
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from vdm_mitsuba.cli import main
from vdm_mitsuba.config import RunConfig
from vdm_mitsuba.errors import Interrupted
from vdm_mitsuba.exchange.images import read_exr
from vdm_mitsuba.jobs.batch import run_batch
from vdm_mitsuba.jobs.prompt_file import read_prompts
from vdm_mitsuba.runs.folder import DONE, RunFolder

REPO = Path(__file__).resolve().parents[2]
SUITE = REPO / "scenes" / "suite"
SMALL = {"resolution": 16, "render_res": 32, "views": 2}
SMALL_FLAGS = ["--resolution", "16", "--render-res", "32", "--views", "2", "--quiet"]



def assert_like_generate(tmp_path, exr: Path) -> None:
    """``exr`` equals, bit for bit, what ``generate --config`` of its TOML makes in a plain shell
    (torch's default thread count, whatever count the brush was made with)."""
    again = tmp_path / "again" / exr.name
    again.parent.mkdir(exist_ok=True)
    env = {key: value for key, value in os.environ.items() if key != "OMP_NUM_THREADS"}
    subprocess.run([sys.executable, "-m", "vdm_mitsuba.cli", "generate", "--config", str(exr.with_suffix(".toml")),
                    "--out", str(again), "--quiet", "--snapshot-every", "0"], env=env, cwd=REPO, check=True,
                   capture_output=True)
    made, reference = read_exr(exr), read_exr(again)
    assert np.abs(made).max() > 1e-4, exr
    assert np.array_equal(made, reference), (exr.name, np.abs(made - reference).max())


def test_a_local_batch_stopped_mid_brush_keeps_the_finished_one_and_resumes_the_other(tmp_path, tiny_model):
    prompts = tmp_path / "p.txt"
    prompts.write_text("A horn++ of a deer | init=spike\n"

                           f"An ear of the devil | init={SUITE / 'f_init.exr'} mask={SUITE / 'f_mask.png'} "
                           "mask_ratio=0.5\n")
    entries, out = read_prompts(prompts), tmp_path / "out"
    settings = dict(model=str(tiny_model), iterations=24, snapshot_every=5, **SMALL)

    def stop_second_at_13(entry, iteration, loss, brush):
        return not (entry.name == entries[1].name and iteration == 13)

    with pytest.raises(Interrupted) as stopped:
        run_batch(entries, out, callback=stop_second_at_13, **settings)
    assert stopped.value.iteration == 13
    first, second = (out / f"{e.name}.exr" for e in entries)
    assert first.is_file() and first.with_suffix(".png").is_file() and not second.exists()
    assert second.with_suffix(".checkpoint.npz").is_file()
    assert [row["brush"] for row in json.loads((out / "results.json").read_text())["brushes"]] == [entries[0].name]
    stamp = first.stat().st_mtime_ns

    lines, resumed = [], []
    rows = run_batch(entries, out, callback=lambda entry, iteration, *_: resumed.append((entry.name, iteration)),
                     report=lines.append, **settings)
    assert first.stat().st_mtime_ns == stamp and f"kept {first.name}" in lines[0]
    assert "resuming from its checkpoint" in lines[1]
    assert resumed == [(entries[1].name, k) for k in range(14, 25)]  # on from where it stopped
    assert [row["brush"] for row in rows] == [e.name for e in entries] and rows[0]["seconds"] > 0
    assert not second.with_suffix(".checkpoint.npz").exists()
    assert RunFolder(second).status()[:3] == (DONE, 24, 24)
    table = (out / "results.md").read_text()
    assert "2 of 2 brushes" in table and "An ear of the devil" in table and "**mean of 2**" in table
    assert RunConfig.load(second.with_suffix(".toml")).grid.mask == str(SUITE / "f_mask.png")
    for exr in (first, second):
        assert_like_generate(tmp_path, exr)


def test_a_worker_loads_each_model_once(tiny_model, monkeypatch):
    from vdm_mitsuba.jobs import batch

    monkeypatch.setattr(batch, "_GUIDES", {})  # a fresh worker process's cache
    config = RunConfig.from_dict({"guidance": {"prompt": "a horn", "model": str(tiny_model)}})
    other = RunConfig.from_dict({"guidance": {"prompt": "a scale", "model": str(tiny_model), "precision": "bf16"}})
    guide = batch._worker_guide(config)
    same = RunConfig.from_dict({"guidance": {"prompt": "a scale", "model": str(tiny_model)}})
    assert batch._worker_guide(same) is guide
    assert batch._worker_guide(other) is not guide and batch._worker_guide(other).precision == "bf16"


def client_server_port(free_port) -> list[str]:
    """A free port for the Ray Client server where Ray would start one (ray[client], with grpc, is
    installed: it would take 10001, maybe another cluster's); plain ``ray``, which setup.sh
    installs, starts none and refuses the flag."""
    try:
        import grpc  # noqa: F401
    except ImportError:
        return []
    return ["--ray-client-server-port", str(free_port())]


@pytest.fixture
def ray_cluster(tmp_path, free_port):
    """A real Ray head on 127.0.0.1 with 2 CPUs on free ports, stopped (it and its workers) at the end.

    ``ray start --block`` keeps the cluster's processes under one process that stops them all on
    SIGTERM, so this cluster ends without ``ray stop`` ending other Ray clusters on the machine.
    Token authentication is off (RAY_AUTH_MODE=disabled) whatever ~/.ray/auth_token holds: the cluster
    is this test's alone, on loopback.
    """
    port = free_port()
    log = open(tmp_path / "ray_start.log", "w")
    head = subprocess.Popen([str(Path(sys.executable).with_name("ray")), "start", "--head", "--block",
                             "--port", str(port), "--node-ip-address", "127.0.0.1", "--num-cpus", "2",
                             *client_server_port(free_port), "--dashboard-port", str(free_port()),
                             "--include-dashboard=false", "--disable-usage-stats"],
                            stdout=log, stderr=subprocess.STDOUT, start_new_session=True,
                            env=dict(os.environ, RAY_USAGE_STATS_ENABLED="0", RAY_AUTH_MODE="disabled"))
    try:
        deadline = time.time() + 60
        while "block forever" not in (tmp_path / "ray_start.log").read_text():
            assert head.poll() is None and time.time() < deadline, (tmp_path / "ray_start.log").read_text()
            time.sleep(0.2)
        yield f"127.0.0.1:{port}"
    finally:
        head.terminate()
        try:
            head.wait(timeout=60)
        except subprocess.TimeoutExpired:
            os.killpg(head.pid, signal.SIGKILL)
        log.close()


def read_progress(exr: Path):
    """(iteration, pid) from a brush's status file, or None while there is none."""
    status = RunFolder(exr).status() if exr.parent.is_dir() else None
    return None if status is None else (status.iteration, status.pid)


def test_a_ray_batch_survives_a_killed_worker_and_matches_generate(tmp_path, tiny_model, ray_cluster, capsys):
    prompts, out, every = tmp_path / "p.txt", tmp_path / "out", 5
    prompts.write_text("A horn++ of a deer | init=spike\nA dragon scale surface\nA torn cloth surface | seed=7\n")
    entries = read_prompts(prompts)
    batch = subprocess.Popen([sys.executable, "-m", "vdm_mitsuba.cli", "batch", str(prompts), "--out", str(out),
                              "--ray", ray_cluster, "--model", str(tiny_model), "--iterations", "40",
                              "--snapshot-every", str(every), *SMALL_FLAGS],
                             cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    victim = None
    deadline = time.time() + 240
    while victim is None and batch.poll() is None and time.time() < deadline:
        for entry in entries:  # a worker between two checkpoints, past its first
            seen = read_progress(out / f"{entry.name}.exr")
            if seen and seen[0] > every and seen[0] % every in (2, 3):
                os.kill(seen[1], signal.SIGKILL)
                killed_at, victim = time.time(), entry
                reached = max(seen[0], (read_progress(out / f"{entry.name}.exr") or seen)[0])
                break
        time.sleep(0.01)
    if victim is None:
        batch.kill()
        pytest.fail(f"no worker was caught mid-brush; the batch said: {batch.communicate()[1][-3000:]}")
    checkpoint = out / f"{victim.name}.checkpoint.npz"
    with np.load(checkpoint) as saved:
        resumed_from = int(saved["iteration"])
    stdout, stderr = batch.communicate(timeout=240)
    assert batch.returncode == 0, stderr
    redone = reached - resumed_from
    message = (f"SIGKILLed worker pid {seen[1]} on {victim.name!r} at iteration {reached}; its retry resumed from "
               f"the checkpoint at iteration {resumed_from}: {redone} iteration(s) redone (checkpoints every {every})")
    with capsys.disabled():  # shown in the quiet default run too
        print("\n" + message)
    assert 0 <= redone < every, message
    snapshots = out / f"{victim.name}_snapshots"
    # the retry went on from the checkpoint: what the killed worker wrote was kept, the rest written after
    assert (snapshots / f"iter_{resumed_from:06d}.exr").stat().st_mtime < killed_at, message
    assert (snapshots / f"iter_{resumed_from + every:06d}.exr").stat().st_mtime > killed_at, message
    for entry in entries:
        exr = out / f"{entry.name}.exr"
        assert exr.with_suffix(".png").is_file() and not exr.with_suffix(".checkpoint.npz").exists()
        assert_like_generate(tmp_path, exr)
    assert "3 of 3 brushes" in (out / "results.md").read_text()


@pytest.mark.parametrize("text, words", [
    ("A torn cloth surface\n\nA goat horn\n", ["line 2 is empty"]),
    ("A goat horn\nA torn cloth surface\na goat  horn\n", ["line 3 repeats line 1", "goat"]),
    ("", ["the file is empty"]),
    ("A goat horn | colour=red\n", ["line 1", "'colour=red'", "keyword=value"]),
    ("A goat horn | iterations=many\n", ["line 1", "iterations = 'many'", "an integer"]),
    ("A goat horn | model=other\n", ["line 1", "model=", "whole batch"]),
    ("A goat horn | mask_ratio=2\n", ["line 1", "mask_ratio = 2", "[0, 1]"]),
    ("A (goat horn\n", ["line 1", "parenthes"]),
    (None, ["no_such.txt"]),
])
def test_bad_prompt_files_are_one_line_and_write_nothing(tmp_path, capsys, text, words):
    prompts = tmp_path / ("p.txt" if text is not None else "no_such.txt")
    if text is not None:
        prompts.write_text(text)
    assert main(["batch", str(prompts), "--model", "nobody/none", "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and all(w in err for w in words), err
    assert not (tmp_path / "out").exists()


def test_a_ray_address_with_no_cluster_is_one_line_within_30_s_and_starts_nothing(tmp_path, capsys, free_port):
    prompts = tmp_path / "p.txt"
    prompts.write_text("A goat horn\n")
    port = free_port()
    start = time.time()
    assert main(["batch", str(prompts), "--model", "nobody/none", "--out", str(tmp_path / "out"),
                 "--ray", f"127.0.0.1:{port}"]) == 2
    err = capsys.readouterr().err.strip()
    assert time.time() - start < 30
    assert len(err.splitlines()) == 1 and f"127.0.0.1:{port}" in err and "no Ray cluster" in err, err
    assert not (tmp_path / "out").exists()
    assert main(["batch", str(prompts), "--out", str(tmp_path / "out"), "--ray", "nowhere"]) == 2
    assert "HOST:PORT" in capsys.readouterr().err


def test_a_library_in_a_folder_that_cannot_be_made_is_refused_before_any_brush(tmp_path, capsys):
    prompts = tmp_path / "p.txt"
    prompts.write_text("A goat horn\n")
    assert main(["batch", str(prompts), "--model", "nobody/none", "--out", str(tmp_path / "out"),
                 "--library", str(prompts / "lib.blend")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "p.txt is a file, not a folder" in err, err
    assert not (tmp_path / "out").exists()


def test_a_library_for_brushes_blender_cannot_take_is_refused_before_any_brush(tmp_path, capsys):
    prompts = tmp_path / "p.txt"
    prompts.write_text("A goat horn\n")
    assert main(["batch", str(prompts), "--model", "nobody/none", "--out", str(tmp_path / "out"),
                 "--resolution", "16", "--library", str(tmp_path / "out" / "lib.blend")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--library" in err and "line 1" in err and "128" in err, err
    assert not (tmp_path / "out").exists()
