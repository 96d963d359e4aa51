"""vdm_mitsuba.cli.args: an error worded with API keywords, worded for the command line."""
import argparse

from vdm_mitsuba.cli import build_parser
from vdm_mitsuba.cli.args import FLAGS, VALUE_FLAGS, flag_hints, flag_message
from vdm_mitsuba.errors import InputError


def cli(message: str, keyword: str | None = None, command: str = "") -> str:
    return flag_message(InputError(message, keyword), command)


def test_a_hint_names_the_flag_as_it_is_typed():
    assert cli("device cuda: no CUDA device is available here; use device='cpu'", "device") == \
        "--device cuda: no CUDA device is available here; use --device cpu"
    assert cli("half: 3D-Coat reads only 32-bit EXRs; drop half=True for axes='3dcoat'", "half") == \
        "--half: 3D-Coat reads only 32-bit EXRs; drop --half for --axes 3dcoat"
    assert cli("MESH: a closed mesh; expected a plane, or mesh_frame='brush' for one") == \
        "MESH: a closed mesh; expected a plane, or --mesh-frame brush for one"
    assert cli("model m: to use other weights, pass model=ID (used unchecked)", "model") == \
        "--model m: to use other weights, pass --model ID (used unchecked)"


def test_a_runs_note_names_flags_as_typed():
    assert flag_hints("read as brush space turned from Y up (mesh_frame='brush' up_axis='Y')") == \
        "read as brush space turned from Y up (--mesh-frame brush --up-axis Y)"
    assert flag_hints("optimised (method='optimise')") == "optimised (--method optimise)"


def test_a_keyword_whose_flag_has_another_name():
    assert cli("brush: border pixels reach 0.02; drop fade_width=0 to fade it") == \
        "brush: border pixels reach 0.02; drop --no-fade to fade it"
    assert cli("clip c: no such folder; or leave the CLIP score out with clip=None", "clip") == \
        "--clip c: no such folder; or leave the CLIP score out with --no-clip"
    assert cli("use no_template=True") == "use --no-template"


def test_what_is_no_flag_or_the_users_text_stays_as_it_is():
    assert cli("x: pass colour='red' or DRJIT_LIBLLVM_PATH=/lib, keyword=value") == \
        "x: pass colour='red' or DRJIT_LIBLLVM_PATH=/lib, keyword=value"
    # a prompt and a prompt file's overrides are quoted, in the keywords a prompt file takes
    assert cli("p.txt:2: 'render_res=8x mask=m.png': expected an integer") == \
        "p.txt:2: 'render_res=8x mask=m.png': expected an integer"
    assert cli("prompt \"a dragon's horn device=cpu\": needs guidance='se-sds'", "prompt", "eval") == \
        "--prompt \"a dragon's horn device=cpu\": needs --guidance se-sds"
    # generate's prompt is positional: named as it is, its hints still as flags
    assert cli("prompt 'a horn+': needs guidance='se-sds', sds takes plain text", "prompt", "generate") == \
        "prompt 'a horn+': needs --guidance se-sds, sds takes plain text"


def test_every_flag_named_is_one_a_command_takes():
    commands = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction)).choices
    taken = {flag for command in commands.values() for action in command._actions for flag in action.option_strings}
    assert set(FLAGS.values()) | set(VALUE_FLAGS.values()) <= taken
