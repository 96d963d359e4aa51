"""``vdm-mitsuba eval`` on brushes from ``fit`` and from the tiny-model ``generate``, with a tiny CLIP."""
import json
from pathlib import Path

import numpy as np
import pytest

from vdm_mitsuba.brush import Brush
from vdm_mitsuba.cli import main
from vdm_mitsuba.clip import tiny_clip
from vdm_mitsuba.errors import InputError
from vdm_mitsuba.evaluation import clip_text, evaluate, evaluate_vdm
from vdm_mitsuba.initial import spike_vdm

REPO = Path(__file__).resolve().parents[1]
SMALL = ["--resolution", "16", "--render-res", "32", "--views", "2", "--quiet"]




@pytest.fixture(scope="module")
def fitted(tmp_path_factory):
    out = tmp_path_factory.mktemp("fit") / "bump.exr"
    assert main(["fit", str(REPO / "scenes" / "leaning_bump.exr"), "--out", str(out), "--iterations", "3",
                 *SMALL]) == 0
    return out


def rows(report):
    return json.loads(Path(report).read_text())["brushes"]


def test_eval_of_a_fitted_brush_prints_and_saves_every_figure(tmp_path, fitted, clip_folder, capsys):
    report = tmp_path / "report"
    assert main(["eval", str(fitted), "--prompt", "a bump leaning sideways", "--clip", str(clip_folder),
                 "--size", "32", "--out", str(report)]) == 0
    printed = capsys.readouterr().out
    (row,) = rows(tmp_path / "report.json")
    assert row["brush"] == str(fitted) and row["resolution"] == 16 and row["faces"] == 2 * 15 ** 2
    assert 0 <= row["self_intersection"] <= 1
    assert row["self_intersecting_faces"] == round(row["self_intersection"] * 450)
    assert row["border_zero"] is True and row["range"]["z"][1] > 0
    assert len(row["clip_views"]) == 12 and -1 <= row["clip_score"] <= 1
    assert row["clip_score"] == pytest.approx(np.mean(row["clip_views"]))
    markdown = (tmp_path / "report.md").read_text()
    for text in (markdown, printed):
        assert "self-intersection" in text and "geometry CLIP" in text and f"{row['clip_score']:.4f}" in text
        assert "a bump leaning sideways" in text and "**mean of 1**" in text


@pytest.fixture(scope="module")
def generated(tmp_path_factory):
    """A brush as ``generate`` makes it (tiny diffusion model, in process), its TOML beside it."""
    from vdm_mitsuba.config import GridConfig, GuidanceConfig, OptimConfig, RenderConfig, RunConfig
    from vdm_mitsuba.guidance import make_guidance, tiny_components
    from vdm_mitsuba.runs.folder import RunFolder, run_job

    out = tmp_path_factory.mktemp("gen") / "horn.exr"
    config = RunConfig(GridConfig(16, "spike"), RenderConfig(32, 2), OptimConfig(iterations=2),
                       guidance=GuidanceConfig("A horn++ of a deer", model="tiny"))
    run_job(config, make_guidance("se-sds", tiny_components(0), "A horn++ of a deer"), RunFolder(out))
    return out


def test_eval_reads_the_prompt_from_the_brush_config(tmp_path, generated, fitted, clip_folder, capsys):
    """The generated brush is scored against its TOML's prompt; the fitted one has none and is not."""
    assert main(["eval", str(generated), str(fitted), "--clip", str(clip_folder), "--size", "32",
                 "--out", str(tmp_path / "r.json")]) == 0
    horn, bump = rows(tmp_path / "r.json")
    assert horn["prompt"] == "A horn++ of a deer" and horn["clip_score"] is not None
    assert bump["prompt"] is None and bump["clip_score"] is None and bump["clip_note"] == "no prompt"
    assert "- (no prompt)" in capsys.readouterr().out


def test_clip_reads_the_prompt_without_weighting_syntax():
    assert clip_text("A horn++ of a deer") == "A horn of a deer"
    assert clip_text("(dragon horn)1.3 of a beast") == "dragon horn of a beast"
    assert clip_text("a brick wall") == "a brick wall"


def test_geometry_clip_score_follows_the_views():
    clip, vdm = tiny_clip(0), spike_vdm(16)
    row = evaluate_vdm(vdm, "a spike", clip, views=12, size=32)
    again = evaluate_vdm(vdm, "a spike", clip, views=12, size=32)
    assert row["clip_score"] == again["clip_score"]  # deterministic renders and model
    assert len(set(row["clip_views"])) > 1  # the 12 views differ
    assert evaluate_vdm(vdm, "a spike", tiny_clip(1), views=12, size=32)["clip_score"] != row["clip_score"]


def test_without_prompts_no_clip_is_loaded(tmp_path, fitted, capsys):
    """No brush has a prompt: the missing default CLIP is never looked for."""
    assert main(["eval", str(fitted), "--out", str(tmp_path / "r")]) == 0
    assert rows(tmp_path / "r.json")[0]["clip_note"] == "no prompt"


def test_a_blank_prompt_and_a_missing_clip_are_named_by_their_keywords(tmp_path, fitted):
    with pytest.raises(InputError) as raised:
        Brush.load(fitted).evaluate(" ")
    assert (str(raised.value), raised.value.keyword) == ("prompt = ' ': expected a non-empty text", "prompt")
    with pytest.raises(InputError) as raised:
        evaluate([fitted], "a bump", clip="nobody/no-such-clip", out=tmp_path / "r")
    assert (str(raised.value), raised.value.keyword) == (
        "clip nobody/no-such-clip: not a local folder and not in the local Hugging Face cache (HF_HUB_OFFLINE is "
        "set); download it on a machine with network (hf download nobody/no-such-clip --local-dir DIR), copy DIR "
        "here and pass clip='DIR'; or leave the CLIP score out with clip=None", "clip")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("extra, words", [
    (["--prompt", "a", "--prompt", "b"], ["--prompt", "2 times for 1 brush"]),
    (["--prompt", " "], ["--prompt", "non-empty"]),
    (["--prompt", "a bump", "--clip", "nobody/no-such-clip"],
     ["--clip nobody/no-such-clip", "HF_HUB_OFFLINE", "pass --clip DIR; or leave the CLIP score out with --no-clip"]),
    (["--out", "{fitted}/r"], ["{fitted}/r", "{fitted} is a file, not a folder"]),
])
def test_bad_options_are_one_line_and_write_nothing(tmp_path, fitted, capsys, monkeypatch, extra, words):
    monkeypatch.chdir(tmp_path)
    extra, words = ([text.format(fitted=fitted) for text in texts] for texts in (extra, words))
    assert main(["eval", str(fitted), "--out", "r", *extra]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and all(w in err for w in words), err
    assert sorted(p.name for p in tmp_path.iterdir()) == []


def test_a_file_that_is_not_a_vdm_is_named_and_nothing_is_written(tmp_path, fitted, capsys):
    bad = tmp_path / "bad.exr"
    bad.write_text("not an image")
    flat = tmp_path / "flat.exr"
    import OpenEXR

    with OpenEXR.File({"type": OpenEXR.scanlineimage}, {"RGB": np.zeros((16, 8, 3), np.float32)}) as exr:
        exr.write(str(flat))  # an EXR, but not a square VDM
    for brush, words in ((bad, ["bad.exr", "OpenEXR"]), (flat, ["flat.exr", "square"])):
        assert main(["eval", str(fitted), str(brush), "--out", str(tmp_path / "r")]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and all(w in err for w in words), err
    assert not (tmp_path / "r.json").exists() and not (tmp_path / "r.md").exists()
