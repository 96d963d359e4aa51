"""``vdm-mitsuba generate`` end to end on the tiny model folder, resume, and bad input."""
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
from vdm_mitsuba.exchange.images import read_exr

REPO = Path(__file__).resolve().parents[1]
SMALL = ["--resolution", "16", "--render-res", "64", "--views", "2"]


def generate(tmp_path, tiny_model, *extra, out="brush.exr", prompt=("A horn++ of a deer",)):
    return main(["generate", *prompt, "--model", str(tiny_model), "--out", str(tmp_path / out), "--quiet",
                 *SMALL, *extra])


def test_generate_writes_brush_config_and_snapshots(tmp_path, tiny_model):
    """Into a folder that does not exist yet: the run makes it, its first snapshot before the brush."""
    assert generate(tmp_path, tiny_model, "--iterations", "4", "--snapshot-every", "2", out="new/brush.exr") == 0
    tmp_path = tmp_path / "new"
    vdm = read_exr(tmp_path / "brush.exr")
    assert vdm.shape == (16, 16, 3) and np.isfinite(vdm).all() and np.abs(vdm).max() > 0
    assert vdm[0].max() == vdm[-1].max() == vdm[:, 0].max() == vdm[:, -1].max() == 0
    config = RunConfig.load(tmp_path / "brush.toml")
    assert config.guidance.prompt == "A horn++ of a deer" and config.guidance.model == str(tiny_model)
    assert config.optim.iterations == 4 and config.grid.resolution == 16
    snaps = sorted(p.name for p in (tmp_path / "brush_snapshots").iterdir())
    assert snaps == ["iter_000002.exr", "iter_000002.png", "iter_000004.exr", "iter_000004.png"]
    assert not (tmp_path / "brush.checkpoint.npz").exists(), "a finished run leaves no checkpoint"


def test_config_file_fills_fields_and_flags_win(tmp_path, tiny_model):
    (tmp_path / "run.toml").write_text('[guidance]\nprompt = "a scale+ of a dragon"\nname = "se-sds"\n'
                                       '[optim]\niterations = 3\nseed = 5\n')
    assert main(["generate", "--config", str(tmp_path / "run.toml"), "--model", str(tiny_model), "--out",
                 str(tmp_path / "b.exr"), "--quiet", "--iterations", "2", *SMALL]) == 0
    config = RunConfig.load(tmp_path / "b.toml")
    assert config.guidance.prompt == "a scale+ of a dragon" and config.optim.seed == 5
    assert config.optim.iterations == 2


def test_bf16_precision_runs_and_is_recorded(tmp_path, tiny_model):
    assert generate(tmp_path, tiny_model, "--iterations", "2", "--precision", "bf16") == 0
    assert np.isfinite(read_exr(tmp_path / "brush.exr")).all()
    assert RunConfig.load(tmp_path / "brush.toml").guidance.precision == "bf16"


def test_sigterm_saves_a_checkpoint_and_resume_matches_an_uninterrupted_run(tmp_path, tiny_model):
    args = [sys.executable, "-m", "vdm_mitsuba.cli", "generate", "a horn++ of a deer", "--model", str(tiny_model),
            "--quiet", "--iterations", "60", "--snapshot-every", "2", *SMALL]
    env = dict(os.environ, OMP_NUM_THREADS="1")
    subprocess.run(args + ["--out", str(tmp_path / "whole.exr")], check=True, cwd=REPO, env=env, timeout=300)

    run = subprocess.Popen(args + ["--out", str(tmp_path / "split.exr")], cwd=REPO, env=env,
                           stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 120
    while not (tmp_path / "split.checkpoint.npz").exists() and time.time() < deadline:
        time.sleep(0.05)
    run.send_signal(signal.SIGTERM)
    _, err = run.communicate(timeout=120)
    assert run.returncode == 130, err
    assert "--resume" in err and not (tmp_path / "split.exr").exists()
    subprocess.run(args + ["--out", str(tmp_path / "split.exr"), "--resume"], check=True, cwd=REPO, env=env,
                   timeout=300)
    whole, split = read_exr(tmp_path / "whole.exr"), read_exr(tmp_path / "split.exr")
    assert np.abs(whole).max() > 1e-3
    assert np.array_equal(split, whole), np.abs(split - whole).max()


@pytest.mark.parametrize("extra, words", [
    (["--iterations", "0"], ["iterations", "at least 1"]),
    (["--cfg-scale", "0"], ["--cfg-scale", "(0, 1000]"]),
    (["--cfg-scale", "5000"], ["--cfg-scale", "(0, 1000]"]),
    (["--device", "cuda"], ["--device cuda", "no CUDA device"]),
    (["--resume"], ["--resume", "no checkpoint"]),
    (["--precision", "fp16"], ["--precision 'fp16': expected bf16 or fp32 on the CPU (fp16 is for the cuda device)"]),
])
def test_bad_run_options(tmp_path, tiny_model, capsys, extra, words):
    assert generate(tmp_path, tiny_model, "--iterations", "2", *extra) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and all(w in err for w in words), err
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("prompt, words", [
    ("", ["prompt", "non-empty"]),
    ("a (horn of a deer", ["error: prompt 'a (horn of a deer'", "parenthes"]),  # positional: named as it is
    ("a (horn)x1 of a deer", ["error: prompt 'a (horn)x1 of a deer'"]),
    ("horn " * 80, ["error: prompt 'horn horn", "token"]),
])
def test_bad_prompts(tmp_path, tiny_model, capsys, prompt, words):
    assert generate(tmp_path, tiny_model, "--iterations", "1", prompt=(prompt,)) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and all(w in err for w in words), err
    assert list(tmp_path.iterdir()) == []


def test_incomplete_model_folder_names_the_missing_part(tmp_path, tiny_model, capsys):
    broken = tmp_path / "broken"
    broken.mkdir()
    for part in ("unet", "text_encoder", "tokenizer", "scheduler"):
        (broken / part).symlink_to(tiny_model / part)
    out = tmp_path / "out"
    out.mkdir()
    assert main(["generate", "a horn", "--model", str(broken), "--out", str(out / "b.exr"), "--quiet", *SMALL]) == 2
    assert "vae/config.json" in capsys.readouterr().err and list(out.iterdir()) == []


def test_resume_with_another_config_is_refused(tmp_path, tiny_model, capsys):
    assert generate(tmp_path, tiny_model, "--iterations", "2", "--snapshot-every", "1") == 0
    # A finished run removes its checkpoint: make one by stopping a run at its first snapshot.
    from vdm_mitsuba.guidance import load_components, make_guidance
    from vdm_mitsuba.runs.folder import build_optimisation, save_checkpoint

    config = RunConfig.load(tmp_path / "brush.toml")
    run = build_optimisation(config, make_guidance("se-sds", load_components(str(tiny_model)), "A horn++ of a deer"))
    run.step()
    save_checkpoint(tmp_path / "brush.checkpoint.npz", run, config, threads=1)
    assert generate(tmp_path, tiny_model, "--iterations", "2", "--seed", "9", "--resume") == 2
    err = capsys.readouterr().err
    assert "different config" in err and "optim.seed 201 -> 9" in err
