"""Every run option is defined once (vdm_mitsuba.config.Option): its flag, limits and choices reach
the field's own check, the command line, the studio's form and the Blender add-on from there."""
import gradio as gr
import pytest

from vdm_mitsuba import cli
from vdm_mitsuba.blender.extension import built
from vdm_mitsuba.cli.extension import command_flags
from vdm_mitsuba.config import FOLDER_OPTIONS, option_of, resolve_config, run_options
from vdm_mitsuba.errors import InputError
from vdm_mitsuba.studio.forms import settings_form
from vdm_mitsuba.studio.service import StudioService


def doors(tmp_path, command: str, keyword: str) -> dict:
    """What each door shows of option ``keyword`` of ``command``: the CLI's argparse action, the
    studio form's field and the add-on's field in built.json."""
    parser = cli.build_parser()
    sub = next(a for a in parser._actions if a.dest == "command").choices[command]
    action = next(a for a in sub._actions if a.dest == keyword)
    with gr.Blocks():
        field = settings_form(StudioService(tmp_path / "studio"), command)[keyword]
    addon = {o["keyword"]: o for o in built(command_flags())["options"]}.get(keyword)
    return {"action": action, "field": field, "addon": addon}


def test_a_limit_changed_in_its_definition_reaches_every_door(tmp_path, monkeypatch, capsys):
    spec = option_of("render", "views")
    assert spec.limits == (1, None)
    monkeypatch.setattr(spec, "limits", (2, 6))
    seen = doors(tmp_path, "generate", "views")
    assert (seen["field"].minimum, seen["field"].maximum) == (2, 6)  # the studio's number input
    assert (seen["addon"]["min"], seen["addon"]["max"]) == (2, 6)  # the add-on's property
    assert seen["action"].option_strings == [spec.flag]
    with pytest.raises(InputError, match=r"^views = 1: expected at least 2$"):  # the API's and a TOML's check
        resolve_config("generate", "a horn", views=1)
    assert resolve_config("generate", "a horn", views=6).render.views == 6
    with pytest.raises(InputError, match=r"^views = 7: expected at least 2$"):
        resolve_config("generate", "a horn", views=7)
    status = cli.main(["generate", "a horn", "--out", str(tmp_path / "h.exr"), "--views", "1"])  # the CLI's
    assert status == 2 and "--views 1: expected at least 2" in capsys.readouterr().err
    assert not (tmp_path / "h.exr").exists()


def test_choices_changed_in_their_definition_reach_every_door(tmp_path, monkeypatch):
    spec = option_of("guidance", "name")
    monkeypatch.setattr(spec, "choices", ("se-sds", "sds"))
    seen = doors(tmp_path, "generate", "guidance")
    assert tuple(seen["action"].choices) == ("se-sds", "sds")
    assert [choice[0] for choice in seen["field"].choices] == ["se-sds", "sds"]
    assert seen["addon"]["choices"] == ["se-sds", "sds"]
    with pytest.raises(InputError, match="^guidance = 'csd': expected"):
        resolve_config("generate", "a horn", guidance="csd")


def test_folder_options_carry_their_flags(tmp_path):
    parser = cli.build_parser()
    for command in ("fit", "generate"):
        sub = next(a for a in parser._actions if a.dest == "command").choices[command]
        flags = {flag for action in sub._actions for flag in action.option_strings}
        assert {option.flag for option in FOLDER_OPTIONS.values()} <= flags
        assert {option.flag for option in run_options(command)} <= flags
    assert built(command_flags())["snapshot_every"]["flag"] == FOLDER_OPTIONS["snapshot_every"].flag
