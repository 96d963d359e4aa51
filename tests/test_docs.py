"""The examples of docs/api.md, run as written but for the model and the run settings, so the
docs cannot rot: the tiny model, and settings small enough for a test."""
import re
from pathlib import Path

import numpy as np

from vdm_mitsuba.exchange.images import read_exr

DOC = Path(__file__).resolve().parents[1] / "docs" / "api.md"
SMALL = "dict(resolution=16, render_res=32, views=1, iterations=3)"


def examples() -> list[str]:
    blocks = re.findall(r"```python\n(.*?)```", DOC.read_text(), re.S)
    return [block for block in blocks if "vm." in block and block.strip() != "import vdm_mitsuba as vm"]


def run_example(code: str, tmp_path, monkeypatch, model=None) -> dict:
    if model is not None:
        code, found = re.subn(r"^MODEL = .*$", f"MODEL = {str(model)!r}", code, flags=re.M)
        assert found == 1, "the example names its model on a MODEL = line"
    code = re.sub(r"^SETTINGS = .*$", f"SETTINGS = {SMALL}", code, flags=re.M)
    monkeypatch.chdir(tmp_path)
    namespace = {}
    exec(compile(code, str(DOC), "exec"), namespace)
    return namespace


def test_the_doc_has_the_three_examples():
    assert len(examples()) == 3


def test_batch_example_makes_each_brush_once_from_one_guide(tmp_path, monkeypatch, tiny_model, capsys):
    run_example(examples()[0], tmp_path, monkeypatch, tiny_model)
    for name in ("horn", "scales", "ear"):
        assert read_exr(tmp_path / f"{name}.exr").shape == (16, 16, 3)
        assert (tmp_path / f"{name}.toml").is_file() and (tmp_path / f"{name}.png").is_file()
    assert capsys.readouterr().out.count("3 iterations") == 3


def test_fit_example_fits_the_numpy_bump(tmp_path, monkeypatch):
    namespace = run_example(examples()[1], tmp_path, monkeypatch)
    assert np.array_equal(read_exr(tmp_path / "bump.target.exr"), namespace["target"])
    assert (tmp_path / "bump.exr").is_file() and namespace["distance"]["mean"] > 0


def test_brush_example_previews_stamps_exports_and_evaluates(tmp_path, monkeypatch):
    namespace = run_example(examples()[2], tmp_path, monkeypatch)
    assert namespace["sheet"].shape == (256, 1024, 3) and (tmp_path / "spike.png").is_file()
    assert namespace["vertices"].shape[1] == 3 and read_exr(tmp_path / "spike_3dcoat.exr").shape == (256, 256, 3)
    assert namespace["figures"]["border_zero"]
