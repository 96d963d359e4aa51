"""The GPU path where there is no GPU: scripts/gpu_check.py runs through its CPU switch, and
``--device cuda`` is refused in one line by each command that takes it."""
import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from vdm_mitsuba.backend import check_device
from vdm_mitsuba.cli import main
from vdm_mitsuba.errors import InputError
from vdm_mitsuba.exchange.images import write_exr
from vdm_mitsuba.initial import spike_vdm

REPO = Path(__file__).resolve().parents[1]
no_gpu = pytest.mark.skipif(torch.cuda.is_available(), reason="checks the refusal where there is no GPU")


def load_script(name):
    spec = importlib.util.spec_from_file_location(name, REPO / "scripts" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_gpu_check_runs_on_the_cpu_path_and_prints_its_figures():
    result = subprocess.run([sys.executable, str(REPO / "scripts" / "gpu_check.py"), "--device", "cpu", "--grid", "16",
                             "--render-res", "16", "--fit-resolution", "16", "--fit-iterations", "2",
                             "--tiny-iterations", "1", "--sd21-iterations", "0"],
                            capture_output=True, text=True, cwd=REPO, timeout=300)
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout)
    assert report["doctor"][0]["item"] == "LLVM (Dr.Jit's llvm backend)" and report["doctor"][0]["ok"]
    # llvm against llvm: the same seeded render twice, so any difference is a bug in the check
    assert report["render"]["normals_max_diff"] == 0 and report["render"]["gradient_max_diff"] == 0
    assert report["render"]["gradient_max"] > 0
    assert 0 < report["fit"]["mean_distance"] < report["fit"]["max_distance"] < 1
    assert report["tiny"]["s_per_iteration"] > 0 and report["tiny"]["peak_rss_mb"] > 0
    assert "sd21" not in report


@no_gpu
def test_cuda_is_refused_in_one_line(tmp_path, capsys):
    with pytest.raises(InputError) as raised:
        check_device("cuda")
    assert str(raised.value) == "device cuda: no CUDA device is available here; use device='cpu'"
    write_exr(tmp_path / "b.exr", spike_vdm(16))
    assert main(["eval", str(tmp_path / "b.exr"), "--prompt", "a bump", "--device", "cuda",
                 "--out", str(tmp_path / "r")]) == 2
    suite = load_script("paper_suite")
    (tmp_path / "p.txt").write_text("A horn of a deer (d)\n")
    assert suite.main(["--prompts", str(tmp_path / "p.txt"), "--device", "cuda", "--out", str(tmp_path / "s")]) == 2
    assert load_script("gpu_check").main([]) == 2
    errors = capsys.readouterr().err.strip().splitlines()
    line = ": error: --device cuda: no CUDA device is available here; use --device cpu"  # the commands name flags
    assert len(errors) == 3 and all(e.endswith(line) for e in errors), errors
    assert sorted(p.name for p in tmp_path.iterdir()) == ["b.exr", "p.txt"]
