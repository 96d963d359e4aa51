"""vdm_mitsuba.naming: the names and tool sizes every door (and the Blender add-on) gives brushes."""
from vdm_mitsuba.naming import RESOLUTIONS, brush_name, prompt_of, slug, tool_resolution


def test_slug_is_one_rule():
    assert slug("  (Dragon) horn++, 1.3!  ") == "dragon_horn_1_3"
    assert slug("+++") == "brush" and len(slug("a" * 100)) == 60


def test_a_brush_is_named_by_its_prompt_else_its_file():
    assert brush_name("out/horn.exr", prompt_of({"guidance": {"prompt": " A  horn++\tof a deer "}})) == \
        "A horn++ of a deer"
    for tables in ({}, {"guidance": {"prompt": "  "}}, {"guidance": "horn"}, {"guidance": {"prompt": 3}}):
        assert prompt_of(tables) is None and brush_name("out/horn.exr", prompt_of(tables)) == "horn"


def test_the_tool_size_is_the_nearest_at_or_above():
    assert [tool_resolution(r) for r in (8, 128, 129, 512, 1500, 4096)] == [128, 128, 256, 512, 2048, 2048]
    assert all(tool_resolution(size) == size for size in RESOLUTIONS)
