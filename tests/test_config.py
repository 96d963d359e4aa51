"""vdm_mitsuba.config: the frozen per-stage configs, the run options, and the words of their errors."""
import pytest

import vdm_mitsuba as vm
from vdm_mitsuba import config as cfg
from vdm_mitsuba.config import RunConfig, read_toml, recorded_threads, resolve_config, run_options


def refused(**keywords) -> str:
    with pytest.raises(vm.InputError) as raised:
        resolve_config("generate", "a horn", **keywords)
    return str(raised.value)


def test_a_bad_keyword_is_named_as_the_api_takes_it():
    assert refused(render_res=4) == "render_res = 4: expected an integer of at least 8"  # not render_resolution
    assert refused(coarse_res=3) == "coarse_res = 3: expected 0 (off) or a grid resolution of at least 8"
    assert refused(lam=-1.0) == "lam = -1.0: expected a non-negative number"
    assert refused(guidance="vsd") == "guidance = 'vsd': expected se-sds or sds or csd"
    assert refused(elevation_min=-5.0) == ("elevation_min = -5.0: expected at least 0 degrees for generate "
                                           "(below the plane is for fit)")
    assert refused(elevation_min=50.0, elevation_max=40.0) == \
        "elevation_max = 40.0: expected at least elevation_min (50.0)"
    assert refused(precision="fp16") == ("precision = 'fp16': expected bf16 or fp32 on the CPU "
                                         "(fp16 is for the cuda device)")


def test_every_count_names_its_own_keyword():
    named = {}
    for option in run_options("generate"):
        if option.type is int and option.keyword != "seed":  # any integer is a seed
            with pytest.raises(vm.InputError) as raised:
                resolve_config("generate", "a horn", **{option.keyword: -1000})
            named[option.keyword] = raised.value.keyword
            assert str(raised.value).startswith(f"{option.keyword} = -1000: expected ")
    assert named == {k: k for k in ("resolution", "render_res", "views", "iterations", "coarse_res")}


def test_a_bad_field_of_a_file_is_named_as_the_file_has_it(tmp_path):
    (tmp_path / "run.toml").write_text("[render]\nresolution = 4\n")
    with pytest.raises(vm.InputError) as raised:
        resolve_config("generate", "a horn", config=tmp_path / "run.toml")
    assert str(raised.value) == f"{tmp_path / 'run.toml'}: [render] resolution = 4: expected an integer of at least 8"
    with pytest.raises(vm.InputError) as raised:
        RunConfig.load(tmp_path / "run.toml")
    assert str(raised.value) == f"{tmp_path / 'run.toml'}: [render] resolution = 4: expected an integer of at least 8"
    assert resolve_config("generate", "a horn", config=tmp_path / "run.toml", render_res=64).render.resolution == 64


def test_one_toml_reader_one_message(tmp_path):
    (tmp_path / "bad.toml").write_text("[grid\n")
    with pytest.raises(vm.InputError) as raised:
        read_toml(tmp_path / "bad.toml")
    assert str(raised.value).startswith(f"{tmp_path / 'bad.toml'}: expected a readable TOML run config (")
    for reader in (RunConfig.load, lambda path: resolve_config("generate", "a", config=path)):
        with pytest.raises(vm.InputError) as again:
            reader(tmp_path / "bad.toml")
        assert str(again.value) == str(raised.value)


def test_run_options_parse_text_as_their_fields_take_it():
    options = {option.keyword: option for option in run_options("generate")}
    assert options["iterations"].parse(" 40 ") == 40 and options["lam"].parse("7.5") == 7.5
    assert options["no_template"].parse("True") is True and options["init"].parse("spike") == "spike"
    for keyword, text, expected in (("iterations", "4.5", "an integer"), ("lr", "fast", "a number"),
                                    ("no_template", "yes", "true or false")):
        with pytest.raises(vm.InputError) as raised:
            options[keyword].parse(text)
        assert str(raised.value) == f"{keyword} = {text!r}: expected {expected}" and raised.value.keyword == keyword


def test_configs_built_with_keywords_round_trip_through_toml(tmp_path):
    config = RunConfig(grid=cfg.GridConfig(resolution=64, init="spike", mask_ratio=0.5),
                       render=cfg.RenderConfig(resolution=128, views=2, elevation_min=5.0),
                       optim=cfg.OptimConfig(iterations=30, lam=7.5, coarse_resolution=16),
                       guidance=cfg.GuidanceConfig(prompt="a horn++", cfg_scale=7.5, use_template=False))
    (tmp_path / "c.toml").write_text(config.to_toml({"skipped_steps": 0, "threads": 3}))
    assert RunConfig.load(tmp_path / "c.toml") == config
    assert recorded_threads(tmp_path / "c.toml") == 3 and recorded_threads(config) is None


def test_a_recorded_thread_count_must_be_one(tmp_path):
    (tmp_path / "c.toml").write_text('[guidance]\nprompt = "a"\n[result]\nthreads = 0\n')
    with pytest.raises(vm.InputError) as raised:
        recorded_threads(tmp_path / "c.toml")
    assert str(raised.value) == f"{tmp_path / 'c.toml'}: [result] threads = 0: expected a positive thread count"


def test_the_cli_names_the_flag_of_every_keyword():
    """A config field's error, as generate's and fit's own parsers name it."""
    from vdm_mitsuba.cli import build_parser, command_parsers
    from vdm_mitsuba.errors import flag_names

    parsers = command_parsers(build_parser())
    for command in ("generate", "fit", "pick"):
        for option in run_options(command):
            err = vm.InputError.bad_value(option.keyword, 0, "something")
            assert err.worded(flag_names(parsers[command])) == f"{option.flag} 0: expected something"
    with pytest.raises(vm.InputError) as raised:
        cfg.OptimConfig(lam=-1.0)
    assert str(raised.value) == "lam = -1.0: expected a non-negative number"
    assert raised.value.worded(flag_names(parsers["fit"])) == "--lambda -1.0: expected a non-negative number"
    assert (raised.value.keyword, raised.value.value, raised.value.expected) == ("lam", -1.0, "a non-negative number")
    assert vm.InputError("a file: no such file").worded(flag_names(parsers["fit"])) == "a file: no such file"


def test_toml_round_trip_of_every_field_with_hard_prompts(tmp_path):
    from dataclasses import fields

    hard = 'A "horn"++ \\of a\ndeer, ÿ 鹿 🦌\ttab'
    config = RunConfig(
        grid=cfg.GridConfig(resolution=64, init="spike", init_axes="text2vdm", mask="m a\\sk.png", mask_ratio=0.5),
        render=cfg.RenderConfig(resolution=128, views=3, fov=40.0, radius=3.0, elevation_min=5.0, elevation_max=50.0,
                                device="cuda", normal_space="camera"),
        optim=cfg.OptimConfig(iterations=7, lr=0.01, lam=3.5, laplacian="combinatorial", lr_decay=0.8,
                              lr_decay_every=10, grad_clip=5.0, seed=3, laplacian_reg=0.25, coarse_resolution=16,
                              final_share=0.3),
        fit=cfg.FitConfig(target='t"arget.ply', match="surface", surface_weight=2.0, method="bake",
                          surface_samples=100, mesh_frame="brush", up_axis="NEGATIVE_Y"),
        guidance=cfg.GuidanceConfig(prompt=hard, name="csd", model="some\\model", cfg_scale=7.5, use_template=False,
                                    negative_prompt="bad\nthings", precision="fp16"))
    for section in ("grid", "render", "optim", "fit", "guidance"):  # every field differs from its default
        part = getattr(config, section)
        assert all(getattr(part, f.name) != f.default for f in fields(part)), section
    (tmp_path / "c.toml").write_text(config.to_toml())
    assert RunConfig.load(tmp_path / "c.toml") == config


def test_a_value_where_a_table_belongs_is_a_one_line_error(tmp_path):
    (tmp_path / "c.toml").write_text("grid = 5\n")
    with pytest.raises(vm.InputError, match=r"grid = 5: expected a \[grid\] table"):
        RunConfig.load(tmp_path / "c.toml")
    (tmp_path / "d.toml").write_text("[grid]\nresolution = 'big'\n")
    with pytest.raises(vm.InputError) as raised:
        RunConfig.load(tmp_path / "d.toml")
    assert str(raised.value) == f"{tmp_path / 'd.toml'}: [grid] resolution = 'big': expected an integer of at least 8"
