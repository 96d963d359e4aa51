"""vdm_mitsuba.jobs.checks: one check before any run, the same refusals for every door."""
import numpy as np
import pytest

import vdm_mitsuba as vm
from vdm_mitsuba.config import resolve_config
from vdm_mitsuba.exchange.images import write_exr, write_png
from vdm_mitsuba.initial import spike_vdm


def test_a_cfg_scale_out_of_range_is_refused_before_any_model():
    config = resolve_config("generate", "a horn", cfg_scale=5000.0)
    with pytest.raises(vm.InputError) as raised:
        vm.check_run("generate", config)
    assert str(raised.value) == "cfg_scale = 5000.0: expected a number in (0, 1000]"


def test_a_weighted_negative_prompt_is_refused():
    config = resolve_config("generate", "a horn", negative_prompt="blurry++")
    with pytest.raises(vm.InputError) as raised:
        vm.check_run("generate", config)
    assert str(raised.value) == "negative_prompt = 'blurry++': expected plain text, the negative prompt is not weighted"


def test_files_are_read_as_the_run_reads_them(tmp_path):
    write_png(tmp_path / "black.png", np.zeros((8, 8), np.float32))
    with pytest.raises(vm.InputError) as raised:
        vm.check_run("generate", resolve_config("generate", "a horn", mask=str(tmp_path / "black.png")))
    assert str(raised.value) == (f"{tmp_path / 'black.png'}: the mask is black everywhere inside the border, so "
                                 "nothing could move; expected white where the brush may change")
    with pytest.raises(vm.InputError) as raised:
        vm.check_run("generate", resolve_config("generate", "a horn", init=str(tmp_path / "none.exr")))
    assert str(raised.value) == f"{tmp_path / 'none.exr'}: no such file"
    with pytest.raises(vm.InputError) as raised:
        vm.check_run("fit", resolve_config("fit", str(tmp_path / "sculpt.stl")))
    assert str(raised.value) == f"{tmp_path / 'sculpt.stl'}: expected a VDM (.exr) or a mesh (.ply, .obj)"
    write_exr(tmp_path / "spike.exr", spike_vdm(16))
    vm.check_run("fit", resolve_config("fit", str(tmp_path / "spike.exr"), init="spike"))  # nothing wrong


def test_the_command_must_match_the_config():
    with pytest.raises(vm.InputError) as raised:
        vm.check_run("generate", resolve_config("fit", "t.exr"))
    assert str(raised.value) == "generate: expected a config with a [guidance] section"


def test_initial_shape_is_the_runs_init_and_paints_over_it(tmp_path):
    assert np.array_equal(vm.initial_shape("spike", 16), spike_vdm(16))
    height = np.zeros((32, 32), np.float32)
    height[12:20, 12:20] = 0.5
    painted = vm.initial_shape("zero", 16, height=height, direction=90.0, amount=0.4)
    assert painted[8, 8, 2] == pytest.approx(0.5) and painted[8, 8, 1] == pytest.approx(0.2)
    assert np.abs(painted[0]).max() == 0  # the border stays at rest
    with pytest.raises(vm.InputError) as raised:
        vm.initial_shape("spike", 16, axes="zbrush")
    assert (str(raised.value), raised.value.keyword) == ("axes = 'zbrush': expected one of blender, text2vdm, 3dcoat",
                                                         "axes")


def test_region_mask_of_an_image_and_its_refusals():
    image = np.zeros((20, 20, 4), np.float32)  # RGBA: the colour's mean, as a PNG mask is read
    image[5:15, 5:15] = 1
    mask = vm.region_mask(image, 10)
    assert mask.shape == (10, 10) and mask[5, 5] == 1 and mask[0, 0] == 0
    with pytest.raises(vm.InputError) as raised:
        vm.region_mask(np.ones((8, 16)), 10)
    assert str(raised.value) == "mask: expected a square mask like the VDM grid, got 16x8"
