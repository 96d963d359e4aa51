"""scripts/paper_suite.py: the paper's prompt list, a tiny-model batch, resume after an interruption, bad lists."""
import importlib.util
import json
import os
import signal
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import pytest

from vdm_mitsuba.config import RunConfig
from vdm_mitsuba.initial import initial_vdm, load_mask

REPO = Path(__file__).resolve().parents[1]
SCRIPT = REPO / "scripts" / "paper_suite.py"
_spec = importlib.util.spec_from_file_location("paper_suite", SCRIPT)
suite = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(suite)

SMALL = ["--resolution", "16", "--render-res", "32", "--views", "2", "--view-size", "32", "--quiet"]
PROMPTS = "A brick wall surface with neat brick\nA horn of a deer (d)\nA human ear (f)\n"




def test_the_default_list_is_the_papers_forty_with_their_base_meshes():
    entries, categories = suite.read_prompts(suite.PROMPTS)
    assert len(entries) == 40 and len({e.name for e in entries}) == 40
    assert Counter(categories) == {"surface": 20, "a": 7, "b": 3, "c": 1, "d": 6, "e": 2, "f": 1}
    assert entries[0].prompt == "A blanket surface with many flowers" and entries[31].prompt == "A horn of a dragon"
    assert entries[31].name == "32_a_horn_of_a_dragon"
    for entry, category in zip(entries, categories, strict=True):  # every base mesh and mask loads
        grid = RunConfig.from_dict({"guidance": {"prompt": entry.prompt}, "grid": entry.overrides}).grid
        if category == "surface":  # zero start, no mask, as the paper's comparison
            assert (grid.init, grid.mask) == ("zero", "")
        else:  # the category's shape, its mask held all the way
            assert grid.mask_ratio == 1.0 and load_mask(grid.mask, 16).max() == 1.0
            assert initial_vdm(grid.init, 16)[..., 2].max() > 0.1


def results(out):
    return json.loads((out / "results.json").read_text())["rows"]


def test_an_interrupted_suite_keeps_finished_brushes_and_completes_on_rerun(tmp_path, tiny_model, capsys):
    prompts, out = tmp_path / "p.txt", tmp_path / "out"
    prompts.write_text(PROMPTS)
    args = ["--prompts", str(prompts), "--model", str(tiny_model), "--out", str(out), "--iterations", "12", *SMALL]
    run = subprocess.Popen([sys.executable, str(SCRIPT), *args], cwd=REPO, stderr=subprocess.PIPE, text=True,
                           env=dict(os.environ, OMP_NUM_THREADS="1"))
    deadline = time.time() + 120
    while not (out / "brushes" / "results.json").exists() and time.time() < deadline:  # the batch's table
        time.sleep(0.05)
    run.send_signal(signal.SIGTERM)
    _, err = run.communicate(timeout=120)
    assert run.returncode in (130, -signal.SIGTERM), err  # stopped mid-way, by its handler or by the signal
    first = out / "brushes" / "01_a_brick_wall_surface_with_neat_brick.exr"
    kept = [row["brush"] for row in json.loads((out / "brushes" / "results.json").read_text())["brushes"]]
    assert kept[0] == first.stem and len(kept) < 3 and first.with_suffix(".toml").is_file()
    assert not (out / "results.json").exists()  # the suite's table comes once every brush is made
    stamp = first.stat().st_mtime_ns

    assert suite.main(args) == 0
    printed = capsys.readouterr().out
    assert f"kept {first.name}" in printed and first.stat().st_mtime_ns == stamp  # not redone
    rows = results(out)
    assert [row["index"] for row in rows] == [1, 2, 3] and [row["category"] for row in rows] == ["surface", "d", "f"]
    assert all(row["border_zero"] and 0 <= row["self_intersection"] <= 1 for row in rows)
    for row in rows:
        brush = out / "brushes" / row["name"]
        assert all(brush.with_suffix(s).is_file() for s in (".exr", ".toml", ".png"))
        assert not brush.with_suffix(".checkpoint.npz").exists()
    assert RunConfig.load(out / "brushes" / f"{rows[1]['name']}.toml").grid.init == "spike"
    table = (out / "results.md").read_text()
    assert "3 of 3 brushes" in table and "A human ear" in table and "**mean of 3**" in table
    assert (out / "contact_sheet.png").stat().st_size > 0


@pytest.mark.parametrize("text, words", [
    ("A torn cloth surface\n\nA goat horn (d)\n", ["line 2 is empty"]),
    ("A goat horn (d)\nA torn cloth surface\na goat  horn (d)\n", ["line 3 repeats line 1", "goat"]),
    ("", ["the file is empty"]),
    (None, ["no_such.txt"]),
])
def test_bad_prompt_lists_are_one_line_and_write_nothing(tmp_path, capsys, text, words):
    prompts = tmp_path / ("p.txt" if text is not None else "no_such.txt")
    if text is not None:
        prompts.write_text(text)
    assert suite.main(["--prompts", str(prompts), "--model", "nobody/none", "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and prompts.name in err and all(w in err for w in words), err
    assert not (tmp_path / "out").exists()


def test_a_prompt_guidance_cannot_read_is_named_by_its_line(tmp_path, tiny_model, capsys):
    prompts = tmp_path / "p.txt"
    prompts.write_text("A torn cloth surface\nA (horn of a deer (d)\n")
    assert suite.main(["--prompts", str(prompts), "--model", str(tiny_model), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "line 2" in err and "parenthes" in err, err
    assert not (tmp_path / "out").exists()
