"""The studio without a browser: its service (vdm_mitsuba.studio.service), the timer's updates
(vdm_mitsuba.studio.timer) and the page object's life (vdm_mitsuba.studio.page)."""
import dataclasses
import json
import re
from pathlib import Path

import numpy as np
import pytest

from vdm_mitsuba.brush import Brush
from vdm_mitsuba.clip import load_clip
from vdm_mitsuba.config import resolve_config, run_options
from vdm_mitsuba.errors import InputError
from vdm_mitsuba.exchange.images import read_exr
from vdm_mitsuba.exchange.meshes import write_obj
from vdm_mitsuba.grid import grid_faces, grid_uvs, vdm_to_vertices
from vdm_mitsuba.initial import spike_vdm
from vdm_mitsuba.jobs.checks import check_run
from vdm_mitsuba.runs.folder import DONE, RunFolder
from vdm_mitsuba.shape import ShapeRequest, lean
from vdm_mitsuba.studio.forms import field_limits
from vdm_mitsuba.studio.service import MaskRequest, RunView, StudioService, run_name
from vdm_mitsuba.studio.timer import Board, tick

SMALL = {"resolution": 16, "render_res": 32, "views": 1}


def settings(model, **options) -> dict:
    return {"model": str(model), "iterations": 1, "snapshot_every": 0, "half": False, **SMALL, **options}


@pytest.fixture
def service(tmp_path, clip_folder):
    service = StudioService(tmp_path / "out", clip=str(clip_folder))
    yield service
    service.close()


@pytest.mark.parametrize("options, expected", [
    ({"cfg_scale": 5000.0}, "cfg_scale = 5000.0: expected a number in (0, 1000]"),
    ({"negative_prompt": "ugly++"}, "negative_prompt = 'ugly++': expected plain text, the negative prompt is "
                                    "not weighted"),
    ({"guidance": "sds"}, "prompt 'A horn++ of a deer': weighting syntax (word+, (words)1.3) needs "
                          "guidance='se-sds', sds takes plain text"),  # the API's words
])
def test_guidance_inputs_are_refused_before_a_run_folder_exists(service, tiny_model, options, expected):
    with pytest.raises(InputError) as error:
        service.submit_generate("A horn++ of a deer", ShapeRequest(), MaskRequest(), settings(tiny_model, **options))
    assert str(error.value) == expected
    assert list((service.out / "runs").iterdir()) == [] and service.runs.runs == {}


def test_the_page_words_errors_with_its_fields_labels_and_paths_as_they_are(service, tiny_model, tmp_path):
    """The studio's door: one error of each kind in the page's words (``page_words``), beside the API's."""
    from vdm_mitsuba.studio.words import page_words

    def refused(prompt, shape=None, **options) -> InputError:
        with pytest.raises(InputError) as raised:
            service.submit_generate(prompt, shape or ShapeRequest(), MaskRequest(), settings(tiny_model, **options))
        return raised.value

    setting = refused("a horn", cfg_scale=5000.0)
    assert page_words(setting) == "Guidance scale (CFG) = 5000.0: expected a number in (0, 1000]"
    hint = refused("A horn++ of a deer", guidance="sds")
    assert page_words(hint) == ("Prompt 'A horn++ of a deer': weighting syntax (word+, (words)1.3) needs "
                                "Guidance = 'se-sds', sds takes plain text")
    assert page_words(hint, labels=False) == str(hint)  # the API endpoint's: keywords
    flagged = tmp_path / "size=2 device=cpu --x" / "shape.png"
    flagged.parent.mkdir()
    flagged.write_bytes(b"not a PNG")
    path = refused("a horn", ShapeRequest(upload=str(flagged)))
    assert page_words(path) == str(path) and str(path).startswith(f"{flagged}: expected ")  # a path as it is
    # a run refused once it began (its device): the runs panel words its status's reason
    run = service.submit_generate("a horn", ShapeRequest(), MaskRequest(), settings(tiny_model, device="cuda"))
    run = service.runs.wait(run.id, timeout=120)
    assert run.state == "failed" and run.reason["keyword"] == "device"
    assert "Device cuda: no CUDA device is available here; use Device = 'cpu'" in service.describe(run).progress


def test_a_bad_snapshot_count_leaves_no_folder(service, tiny_model):
    with pytest.raises(InputError) as error:
        service.submit_generate("a horn", ShapeRequest(), MaskRequest(), settings(tiny_model, snapshot_every=-1))
    assert str(error.value) == "snapshot_every = -1: expected 0 (none) or a positive count"
    assert list((service.out / "runs").iterdir()) == []


def test_a_shape_request_is_frozen_and_becomes_the_runs_init(service, tiny_model):
    request = ShapeRequest(start="spike")
    with pytest.raises(dataclasses.FrozenInstanceError):
        request.start = "zero"
    stroke = {"points": [[0.5, 0.5]], "size": 0.2, "strength": 0.4, "softness": 0.0, "erase": False}
    assert ShapeRequest.from_canvas(json.dumps([stroke]), 90, 0.5) == ShapeRequest((stroke,), (90.0, 0.5))
    with pytest.raises(InputError) as error:
        ShapeRequest.from_canvas("{}", 0, 0)
    assert str(error.value) == "shape strokes: expected a JSON list of strokes, got dict"
    run = service.submit_generate("a horn", request, MaskRequest(), settings(tiny_model))
    assert np.array_equal(read_exr(run.folder / "init.exr"), spike_vdm(16))
    assert service.runs.wait(run.id, 120).state == DONE, run.message


def test_library_evaluate_loads_its_clip_once_and_says_why_there_is_no_score(service, tiny_model, clip_folder):
    """StudioService.evaluate (what the Library's Evaluate shows), on a run the worker finishes."""
    run = service.submit_generate("A horn++ of a deer", ShapeRequest(start="spike"), MaskRequest(),
                                  settings(tiny_model))
    assert service.runs.wait(run.id, 120).state == DONE, run.message
    assert service._clips == {}  # lazily: nothing loaded before the first Evaluate
    figures, line = service.evaluate(run.id)
    brush = Brush.load(run.vdm)
    assert figures == brush.evaluate(clip=load_clip(str(clip_folder))) and figures["clip_score"] is not None
    assert line == f"Geometry CLIP score {figures['clip_score']:.4f} ({clip_folder}, 12 views)."
    (clip,) = service._clips.values()
    assert service.evaluate(run.id)[0] == figures and next(iter(service._clips.values())) is clip  # loaded once
    geometry = brush.evaluate()
    assert geometry["clip_score"] is None and "self_intersection" in geometry
    missing = service.out.parent / "no-clip-here"
    with pytest.raises(InputError) as error:
        load_clip(str(missing))
    for clip, expected in ((str(missing), f"No CLIP score: {error.value}"),
                           (None, "No CLIP score: the studio was started with --no-clip.")):
        other = StudioService(service.out, clip=clip)
        try:
            assert other.evaluate(run.id) == (geometry, expected)
        finally:
            other.close()


def test_a_baked_fit_says_what_it_did_and_is_named_after_its_upload(service, tmp_path):
    sculpt = write_obj(tmp_path / "Horn Sculpt.obj", vdm_to_vertices(spike_vdm(32)), grid_faces(32), grid_uvs(32))
    run = service.submit_fit(str(sculpt), ShapeRequest(), MaskRequest(), {**SMALL, "snapshot_every": 0,
                                                                           "half": False})
    assert service.runs.wait(run.id, 120).state == DONE, run.message
    assert run.message.startswith("baked from the mesh's UVs (exact); Z-up mesh in brush space (1.938 radii wide, "
                                  "centred on the origin): read as it is; distance to the target: mean "), run.message
    assert (run.id, run.title, run.route, run_name(run)) == ("0001-horn_sculpt", "Horn Sculpt.obj", "bake",
                                                             "horn_sculpt")
    view = service.describe(run)
    assert "<progress value='1' max='1'" in view.progress and "baked, no iterations needed" in view.progress
    assert f"| {run.id} | fit | **done** | baked | Horn Sculpt.obj |" in service.table()
    assert [Path(p).name for p in view.downloads] == ["horn_sculpt.exr", "horn_sculpt.toml"]
    assert np.array_equal(read_exr(view.downloads[0]), read_exr(run.vdm))
    run.message = f"stopped at iteration 7; checkpoint saved to {run.checkpoint}"  # as a stop says it
    assert "<br>stopped at iteration 7; checkpoint saved to brush.checkpoint.npz" in service.describe(run).progress
    assert str(service.out) not in service.table()


def test_a_studio_closed_before_it_was_launched_closes(tmp_path):
    from vdm_mitsuba.studio import Studio

    studio = Studio(tmp_path / "out")
    studio.close()
    assert not studio.service.runs._worker.is_alive()


def board(run=None, choices=(("0001-a (done)", "0001-a"),), library=()):
    return Board("| table |", choices, library, ("zero", "spike"), run)


def test_the_timer_sends_only_what_changed_and_never_overrides_a_pick():
    run = RunView("0001-a", "<b>done</b>", (("a.png", "iter_000002"),), "a.glb", ("brush.exr", "brush.toml"),
                  (False, False))
    updates, shown = tick(board(run), False, {})
    assert updates == {"table": "| table |", "progress": "<b>done</b>", "snapshots": (("a.png", "iter_000002"),),
                       "so_far": "a.glb", "downloads": ("brush.exr", "brush.toml"), "controls": (False, False),
                       "library": (),
                       "presets": ("zero", "spike"), "pick": ((("0001-a (done)", "0001-a"),), "0001-a")}
    assert tick(board(run), True, shown)[0] == {}  # nothing changed, the artist's pick kept
    newer = (("0002-b (running)", "0002-b"), ("0001-a (done)", "0001-a"))
    updates, shown = tick(board(run, newer), True, shown)
    assert updates == {"pick": (newer, None)}  # new choices, the pick left alone
    other = dataclasses.replace(run, id="0002-b", progress="<b>running</b>", downloads=(None, None),
                                controls=(True, False))
    assert tick(board(other, newer), True, shown)[0] == {"progress": "<b>running</b>", "downloads": (None, None),
                                                         "controls": (True, False)}


def test_the_docs_example_queues_a_leaned_spike_and_evaluates_it(tmp_path, tiny_model, monkeypatch):
    doc = Path(__file__).resolve().parents[1] / "docs" / "studio.md"
    (code,) = [block for block in re.findall(r"```python\n(.*?)```", doc.read_text(), re.S) if "StudioService" in block]
    code, found = re.subn(r"^SETTINGS = .*$", f"SETTINGS = {settings(tiny_model)!r}", code, flags=re.M)
    assert found == 1
    monkeypatch.chdir(tmp_path)
    namespace = {}
    exec(compile(code, str(doc), "exec"), namespace)
    run = namespace["run"]
    assert run.state == DONE and "self_intersection" in namespace["figures"]
    assert namespace["clip_line"].startswith("No CLIP score: ")  # the default CLIP is not in this cache
    assert np.array_equal(read_exr(run.folder / "init.exr"), lean(spike_vdm(16), 0.0, 0.6))


def open_bounds(command: str, keyword: str) -> set:
    """The bounds of ``keyword`` the CLI refuses itself (its option's open limits)."""
    option = next((o for o in run_options(command) if o.keyword == keyword), None)
    return set() if option is None else {bound for bound, is_open in zip(option.limits, option.open, strict=True)
                                         if is_open}


def run_keywords(command: str) -> set:
    return {option.keyword for option in run_options(command)} | {"snapshot_every"}


@pytest.mark.parametrize("command, keyword", [(c, k) for c in ("generate", "fit")
                                              for k, (_, low, high) in field_limits(c).items()
                                              if (low is not None or high is not None) and k in run_keywords(c)])
def test_each_fields_limits_are_the_clis(command, keyword, tiny_model):
    """A field's bound is what the CLI accepts (but an open one), a step past it what the CLI refuses."""
    _, low, high = field_limits(command)[keyword]
    step = 1 if isinstance(low if low is not None else high, int) else 0.01
    positional, model = ("a horn", {"model": str(tiny_model)}) if command == "generate" else ("", {})

    def run(value):
        if keyword == "snapshot_every":
            return RunFolder(None, snapshot_every=value)
        # the other elevation where it lets this one reach its bound
        paired = {"elevation_min": {"elevation_max": 89}, "elevation_max": {"elevation_min": low}}.get(keyword, {})
        check_run(command, resolve_config(command, positional, **model, **{keyword: value, **paired}))

    for bound, past in ((low, -step), (high, step)):
        if bound is None:
            continue
        with pytest.raises(InputError):
            run(bound + past)
        if bound not in open_bounds(command, keyword):
            run(bound)


def test_a_3d_view_is_clay_shaded_with_the_axis_marker(tmp_path):
    import pyvista as pv

    from vdm_mitsuba.studio.views import AXES, CLAY, write_view

    vertices, faces = Brush(spike_vdm(16)).mesh()
    read = pv.read(str(write_view(tmp_path / "view.glb", vertices, faces)))
    mesh = read.combine() if isinstance(read, pv.MultiBlock) else read
    assert mesh.n_points == len(vertices) + 8 * len(AXES)  # a box per axis
    colors = np.asarray(mesh.point_data["COLOR_0"])[:, :3]
    brush, marker = colors[:len(vertices)], colors[len(vertices):].reshape(len(AXES), 8, 3)
    assert np.allclose(brush / CLAY, (brush / CLAY)[:, :1], atol=1e-5)  # grey clay, lit
    assert brush[:, 0].max() - brush[:, 0].min() > 0.2  # with contrast between lit and turned-away faces
    for axis, box in zip(AXES, marker, strict=True):  # red +X, green +Y, blue +Z
        assert np.argmax(box[0]) == np.argmax(axis) and np.allclose(box, box[0])


def test_a_fits_notes_name_the_page_fields(service, tmp_path):
    sculpt = write_obj(tmp_path / "sculpt.obj", vdm_to_vertices(spike_vdm(32)), grid_faces(32), grid_uvs(32))
    run = service.submit_fit(str(sculpt), ShapeRequest(), MaskRequest(), {**SMALL, "snapshot_every": 0,
                                                                           "half": False, "mesh_frame": "brush"})
    assert service.runs.wait(run.id, 120).state == DONE, run.message
    assert "; read as brush space, as it is (Mesh frame = 'brush'); " in run.message, run.message
