"""vdm_mitsuba.jobs.prompt_file: prompt files, a line's own run options, and what is refused."""
from pathlib import Path

import pytest

from vdm_mitsuba.errors import InputError
from vdm_mitsuba.jobs.prompt_file import Entry, parse_prompts, read_prompts


def test_prompt_lines_with_overrides_become_entries(tmp_path):
    (tmp_path / "shapes").mkdir()
    prompts = tmp_path / "p.txt"
    prompts.write_text("A horn++ of a deer | init=spike mask=shapes/m.png mask_ratio=0.5\n"
                       "A  dragon scale surface\n"
                       "A horn of a deer? | iterations=7 no_template=true init=\"shapes/an init.exr\"\n")
    first, second, third = read_prompts(prompts)
    assert first.prompt == "A horn++ of a deer" and first.name == "a_horn_of_a_deer"
    assert first.overrides == {"init": "spike", "mask": str(tmp_path / "shapes" / "m.png"), "mask_ratio": 0.5}
    assert second == Entry("A dragon scale surface", "a_dragon_scale_surface", f"{prompts} line 2", {})
    assert third.name == "a_horn_of_a_deer_2"  # the same slug as line 1: made unique
    assert third.overrides == {"iterations": 7, "no_template": True, "init": str(tmp_path / "shapes" / "an init.exr")}


@pytest.mark.parametrize("lines, message", [
    (["A horn", "", "b"], "p.txt line 2 is empty; expected one prompt on every line"),
    (["A goat horn", "a goat  horn"], "p.txt line 2 repeats line 1 ('a goat horn')"),
    (["A goat horn | iterations=many"], "p.txt line 1: iterations = 'many': expected an integer"),
    (["A goat horn | no_template=yes"], "p.txt line 1: no_template = 'yes': expected true or false"),
    (["A goat horn | model=x"], "p.txt line 1: model= is set for the whole batch (one loaded model), not per line"),
    (["| init=spike"], "p.txt line 1 is an override without a prompt; expected one prompt on every line"),
    (["A goat horn |"], "p.txt line 1: expected keyword=value overrides after '|'"),
])
def test_bad_lines_are_refused_naming_the_line(lines, message):
    with pytest.raises(InputError) as raised:
        parse_prompts(lines, Path("p.txt"))
    assert str(raised.value) == message


def test_an_unknown_keyword_lists_the_ones_a_line_may_set():
    with pytest.raises(InputError) as raised:
        parse_prompts(["A goat horn | colour=red"], Path("p.txt"))
    assert str(raised.value).startswith("p.txt line 1: 'colour=red': expected keyword=value with a generate keyword "
                                        "(resolution, init, ")
    assert "model" not in str(raised.value) and "cfg_scale" in str(raised.value)
