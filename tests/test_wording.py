"""vdm_mitsuba.wording and vdm_mitsuba.errors: an error is data (keyword, value, expected,
hints), and each door words it with its own names: the API's keywords, a command's flags read
from its own parser, a form's labels, the JSON a program words itself."""
import json
import pickle

import pytest

from vdm_mitsuba.cli import build_parser, command_parsers
from vdm_mitsuba.errors import InputError, flag_names
from vdm_mitsuba.wording import Words, bare, by_label, hint, named, setting

PARSERS = command_parsers(build_parser())


def cli(err: InputError, command: str) -> str:
    return err.worded(flag_names(PARSERS[command]))


def test_an_error_carries_its_keyword_value_expected_and_hints():
    err = InputError(Words(named("device", "cuda"), ": no CUDA device is available here; use ", hint("device", "cpu")))
    assert str(err) == "device cuda: no CUDA device is available here; use device='cpu'"
    assert (err.keyword, err.value, err.expected) == ("device", "cuda", None)
    assert [(h.keyword, h.value) for h in err.hints] == [("device", "cpu")]
    bad = InputError.bad_value("render_res", 8, "an integer of at least 8")
    assert (str(bad), bad.keyword, bad.value, bad.expected) == (
        "render_res = 8: expected an integer of at least 8", "render_res", 8, "an integer of at least 8")
    plain = InputError("a.exr: no such file")
    assert (plain.keyword, plain.value, plain.expected, plain.hints) == (None, None, None, ())


def test_a_hint_names_the_flag_as_it_is_typed():
    err = InputError(Words(named("device", "cuda"), ": no CUDA device is available here; use ", hint("device", "cpu")))
    assert cli(err, "generate") == "--device cuda: no CUDA device is available here; use --device cpu"
    err = InputError(Words(bare("half"), ": 3D-Coat reads only 32-bit EXRs; drop ", hint("half", True), " for ",
                           hint("axes", "3dcoat")))
    assert cli(err, "export") == "--half: 3D-Coat reads only 32-bit EXRs; drop --half for --axes 3dcoat"
    err = InputError(Words(named("model", "m"), ": to use other weights, pass ", hint("model", text="ID")))
    assert str(err) == "model m: to use other weights, pass model=ID"
    assert cli(err, "generate") == "--model m: to use other weights, pass --model ID"
    spaced = InputError(Words("use ", hint("negative_prompt", "blurry, flat")))
    assert cli(spaced, "generate") == "use --negative-prompt 'blurry, flat'"  # typed as a shell takes it


def test_a_switch_is_the_flag_whose_constant_the_hint_gives():
    """--no-fade sets fade_width to 0 and --no-clip clip to None (their parsers say so)."""
    assert cli(InputError(Words("brush: border; drop ", hint("fade_width", 0), " to fade it")), "export") == \
        "brush: border; drop --no-fade to fade it"
    assert cli(InputError(Words("brush: pass ", hint("fade_width", 0.2))), "export") == "brush: pass --fade-width 0.2"
    assert cli(InputError(Words(named("clip", "c"), ": no such folder; or leave it out with ", hint("clip", None))),
               "eval") == "--clip c: no such folder; or leave it out with --no-clip"
    assert cli(InputError(Words("use ", hint("no_template", True))), "generate") == "use --no-template"


def test_what_a_command_has_no_flag_for_keeps_its_api_words():
    err = InputError(Words(named("prompt", "a horn+", "'a horn+'"), ": needs ", hint("guidance", "se-sds")))
    assert cli(err, "generate") == "prompt 'a horn+': needs --guidance se-sds"  # positional: named as it is
    assert cli(err, "eval") == "--prompt 'a horn+': needs guidance='se-sds'"  # eval has --prompt, no --guidance
    assert cli(InputError(Words("x: pass ", hint("colour", "red"))), "fit") == "x: pass colour='red'"


@pytest.mark.parametrize("path", ["runs/size=2/b.exr", "runs/device=cpu/b.exr", "runs/--x/b.exr"])
def test_a_path_reaches_every_door_unchanged(path):
    err = InputError(f"{path}: expected an OpenEXR image")
    assert str(err) == cli(err, "fit") == err.worded(by_label({"size": "Size", "device": "Device"})) == \
        f"{path}: expected an OpenEXR image"
    located = InputError.bad_value("out", path, "a file name ending in .exr")
    assert cli(located, "fit") == f"--out {path!r}: expected a file name ending in .exr"


def test_a_form_names_a_setting_by_its_label():
    labels = by_label({"iterations": "Iterations", "device": "Device"})
    assert InputError.bad_value("iterations", 0, "at least 1").worded(labels) == "Iterations = 0: expected at least 1"
    err = InputError(Words(named("device", "cuda"), ": no CUDA device; use ", hint("device", "cpu"), " or ",
                           hint("seed", 1)))
    assert err.worded(labels) == "Device cuda: no CUDA device; use Device = 'cpu' or seed=1"


def test_fields_are_json_and_word_again_as_they_were():
    err = InputError(Words(setting("resolution", 4), ": expected at least 8; or pass ", hint("mesh_frame", "brush")),
                     expected="at least 8")
    fields = json.loads(json.dumps(err.fields()))
    assert fields["message"] == str(err) and fields["keyword"] == "resolution" and fields["value"] == 4
    assert fields["expected"] == "at least 8" and fields["hints"] == [{"keyword": "mesh_frame", "text": "'brush'"}]
    again = Words.from_fields(fields["words"])
    assert again == str(err)
    assert again.worded(by_label({"resolution": "Resolution"})) == \
        "Resolution = 4: expected at least 8; or pass mesh_frame='brush'"


def test_a_located_error_keeps_its_keyword_as_the_file_wrote_it():
    """A prompt file's line names generate's keywords, as its user typed them: no flags there."""
    located = InputError.bad_value("render_res", 8, "at least 16").at("p.txt line 2")
    assert str(located) == cli(located, "batch") == "p.txt line 2: render_res = 8: expected at least 16"
    assert (located.keyword, located.value, located.expected) == ("render_res", 8, "at least 16")


def test_words_survive_pickling_and_joining():
    line = Words("baked (exact; ", Words(hint("method", "parameterise")), ")")
    assert line == "baked (exact; method='parameterise')" and len(line.parts) == 3
    assert pickle.loads(pickle.dumps(line)).worded(flag_names(PARSERS["fit"])) == "baked (exact; --method parameterise)"
    err = pickle.loads(pickle.dumps(InputError(Words(bare("resume"), ": no checkpoint"))))  # a Ray task's error
    assert (str(err), err.keyword, cli(err, "fit")) == ("resume: no checkpoint", "resume", "--resume: no checkpoint")
