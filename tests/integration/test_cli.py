"""Bad input to ``vdm-mitsuba fit``: a one-line error naming it, exit status 2, nothing written."""
import json
import tomllib

import numpy as np
import OpenEXR
import pytest
from PIL import Image

from vdm_mitsuba.cli import main
from vdm_mitsuba.config import RunConfig
from vdm_mitsuba.exchange.images import write_exr
from vdm_mitsuba.exchange.meshes import write_ply
from vdm_mitsuba.grid import grid_faces, vdm_to_vertices
from vdm_mitsuba.initial import spike_vdm


def write_raw_exr(path, channels):
    with OpenEXR.File({}, channels) as exr:
        exr.write(str(path))


@pytest.fixture
def target(tmp_path):
    write_exr(tmp_path / "target.exr", spike_vdm(16))
    return tmp_path / "target.exr"


def run_fit(tmp_path, target, *extra):
    out = tmp_path / "out" / "brush.exr"
    out.parent.mkdir(exist_ok=True)
    code = main(["fit", str(target), "--out", str(out), "--resolution", "8", "--iterations", "1",
                 "--render-res", "16", "--quiet", *extra])
    return code, out


def assert_refused(capsys, code, out, *words):
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert len(err.splitlines()) == 1, err
    for word in words:
        assert word in err, err
    assert list(out.parent.iterdir()) == [], "nothing may be written"


def test_non_square_image(tmp_path, capsys):
    write_raw_exr(tmp_path / "wide.exr", {"RGB": np.zeros((8, 16, 3), np.float32)})
    assert_refused(capsys, *run_fit(tmp_path, tmp_path / "wide.exr"), "wide.exr", "square")


def test_two_channel_image(tmp_path, capsys):
    write_raw_exr(tmp_path / "rg.exr", {"R": np.zeros((16, 16), np.float32), "G": np.zeros((16, 16), np.float32)})
    assert_refused(capsys, *run_fit(tmp_path, tmp_path / "rg.exr"), "rg.exr", "R, G and B")


def test_nan_in_vdm(tmp_path, capsys):
    vdm = spike_vdm(16)
    vdm[5, 5, 0] = np.inf
    write_raw_exr(tmp_path / "inf.exr", {"RGB": vdm})
    assert_refused(capsys, *run_fit(tmp_path, tmp_path / "inf.exr"), "inf.exr", "NaN/Inf")


def test_unreadable_mesh(tmp_path, capsys):
    (tmp_path / "junk.ply").write_bytes(b"this is not a ply file\n")
    assert_refused(capsys, *run_fit(tmp_path, tmp_path / "junk.ply"), "junk.ply")


def test_empty_mesh(tmp_path, capsys):
    (tmp_path / "empty.ply").write_text("ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\n"
                                        "property float y\nproperty float z\nelement face 0\n"
                                        "property list uchar int vertex_indices\nend_header\n")
    assert_refused(capsys, *run_fit(tmp_path, tmp_path / "empty.ply"), "empty.ply", "triangles")


def test_mesh_outside_brush_space(tmp_path, capsys):
    write_ply(tmp_path / "big.ply", vdm_to_vertices(spike_vdm(8)) * 10, grid_faces(8))
    assert_refused(capsys, *run_fit(tmp_path, tmp_path / "big.ply", "--mesh-frame", "brush"), "big.ply", "brush space")


def test_mask_of_other_aspect_ratio(tmp_path, capsys, target):
    Image.fromarray(np.full((16, 32), 255, np.uint8)).save(tmp_path / "mask.png")
    assert_refused(capsys, *run_fit(tmp_path, target, "--mask", str(tmp_path / "mask.png")), "mask.png", "square")


def test_all_black_mask(tmp_path, capsys, target):
    Image.fromarray(np.zeros((32, 32), np.uint8)).save(tmp_path / "mask.png")
    assert_refused(capsys, *run_fit(tmp_path, target, "--mask", str(tmp_path / "mask.png")),
                   "mask.png", "black everywhere")


def test_resolution_below_eight(tmp_path, capsys, target):
    code, out = run_fit(tmp_path, target, "--resolution", "4")
    assert_refused(capsys, code, out, "resolution", "at least 8")


def test_zero_iterations(tmp_path, capsys, target):
    assert_refused(capsys, *run_fit(tmp_path, target, "--iterations", "0"), "iterations", "at least 1")


def test_output_folders_are_made_and_named_in_the_line(tmp_path, capsys):
    """--out new/deeper/b.exr makes the folders, and the line naming the brush says so (a mistyped
    folder is seen); a part of the path that is a file is refused, nothing written."""
    sculpt = tmp_path / "sculpt.ply"
    write_ply(sculpt, vdm_to_vertices(spike_vdm(16)), grid_faces(16))  # baked: no optimisation
    out = tmp_path / "new" / "deeper" / "b.exr"
    assert main(["fit", str(sculpt), "--out", str(out), "--resolution", "16", "--quiet"]) == 0
    printed = capsys.readouterr().out
    assert out.is_file() and out.with_suffix(".toml").is_file()
    assert f"wrote {out} and {out.with_suffix('.toml')} (made the folder {tmp_path / 'new'}); " in printed, printed
    assert main(["fit", str(sculpt), "--out", str(out), "--resolution", "16", "--quiet"]) == 0
    assert "made the folder" not in capsys.readouterr().out  # it is there now
    code = main(["fit", str(sculpt), "--out", str(sculpt / "b.exr"), "--resolution", "16", "--quiet"])
    err = capsys.readouterr().err
    assert code == 2 and err == f"vdm-mitsuba fit: error: {sculpt / 'b.exr'}: {sculpt} is a file, not a folder\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["new", "sculpt.ply"]


def test_missing_target(tmp_path, capsys):
    assert_refused(capsys, *run_fit(tmp_path, tmp_path / "absent.exr"), "absent.exr", "no such file")


def test_good_run_writes_vdm_and_config(tmp_path, capsys, target):
    code, out = run_fit(tmp_path, target, "--iterations", "2")
    assert code == 0
    assert sorted(p.name for p in out.parent.iterdir()) == ["brush.exr", "brush.status.json", "brush.toml"]
    status = json.loads((out.parent / "brush.status.json").read_text())  # what a client of the run folder reads
    assert (status["state"], status["iteration"], status["total"], status["checkpoint"]) == ("done", 2, 2, None)
    assert "wrote" in capsys.readouterr().out
    written = tomllib.loads((out.parent / "brush.toml").read_text())
    import torch

    assert written["result"] == {"skipped_steps": 0, "threads": torch.get_num_threads()}  # the run's, recorded
    config = RunConfig.load(out.parent / "brush.toml")
    assert RunConfig.from_dict(tomllib.loads(config.to_toml({"skipped_steps": 3}))) == config


# One error of each kind, in the API's words (its keywords) and the CLI's (the flags of fit's own parser).
KINDS = {
    "setting": ({"render_res": 4}, ["--render-res", "4"], "render_res = 4: expected an integer of at least 8",
                "--render-res 4: expected an integer of at least 8"),
    "hint": ({"device": "cuda"}, ["--device", "cuda"],
             "device cuda: no CUDA device is available here; use device='cpu'",
             "--device cuda: no CUDA device is available here; use --device cpu"),
}


@pytest.mark.parametrize("kind", KINDS)
def test_one_error_of_each_kind_through_the_api_and_the_cli(tmp_path, capsys, target, kind):
    import vdm_mitsuba as vm

    keywords, flags, api_words, cli_words = KINDS[kind]
    with pytest.raises(vm.InputError) as raised:
        vm.fit(target, out=tmp_path / "api.exr", resolution=8, iterations=1, **keywords)
    assert str(raised.value) == api_words
    code, out = run_fit(tmp_path, target, *flags)
    assert capsys.readouterr().err == f"vdm-mitsuba fit: error: {cli_words}\n" and code == 2
    assert list(out.parent.iterdir()) == [] and not (tmp_path / "api.status.json").exists()


@pytest.mark.parametrize("folder", ["size=2", "device=cpu", "--x"])
def test_a_path_that_reads_like_flags_reaches_the_message_as_it_is(tmp_path, capsys, folder):
    """A path is the user's text: no keyword in it becomes a flag (--size 2, --device cpu)."""
    import vdm_mitsuba as vm

    broken = tmp_path / folder / "b.exr"
    broken.parent.mkdir()
    broken.write_bytes(b"not an EXR")
    with pytest.raises(vm.InputError) as raised:
        vm.fit(broken, resolution=8)
    assert str(raised.value).startswith(f"{broken}: expected an OpenEXR image")
    code, _ = run_fit(tmp_path, broken)
    assert code == 2 and capsys.readouterr().err == f"vdm-mitsuba fit: error: {raised.value}\n"
def _cut(path, keep: float = 0.5):
    """``path`` cut to ``keep`` of its bytes, as a download or a copy stopped part-way leaves it."""
    data = path.read_bytes()
    path.write_bytes(data[:int(len(data) * keep)])
    return path


def _bad_files(tmp_path) -> dict:
    """An unreadable file of each kind a command reads: {name: (path, the reason said)}."""
    from vdm_mitsuba.exchange.images import write_png

    text = {name: tmp_path / name for name in ("text.exr", "text.png", "text.toml")}
    for path in text.values():
        path.write_text("[[ not what its name says\n")
    write_exr(tmp_path / "cut.exr", spike_vdm(64))
    write_png(tmp_path / "cut.png", np.random.default_rng(0).random((64, 64, 3)))
    write_ply(tmp_path / "cut.ply", vdm_to_vertices(spike_vdm(16)), grid_faces(16))
    (tmp_path / "lost.obj").write_text("v 0 0 0\nv 1 0 0\n+v 0 1 0\nf 1 2 3\n")  # a v line lost to corruption
    return {"text.exr": (text["text.exr"], "expected an OpenEXR image"),
            "cut.exr": (_cut(tmp_path / "cut.exr"), "expected an OpenEXR image"),
            "text.png": (text["text.png"], "expected a readable PNG image (no PNG signature)"),
            "cut.png": (_cut(tmp_path / "cut.png"), "expected a readable PNG image (its IDAT chunk runs past the end"),
            "cut.ply": (_cut(tmp_path / "cut.ply"), "the file ends inside its 256 vertex records"),
            "lost.obj": (tmp_path / "lost.obj", "line 4: a face uses vertex 3, but the file has 2 (v lines"),
            "text.toml": (text["text.toml"], "expected a readable TOML run config")}


@pytest.mark.parametrize("command, bad", [
    (["fit", "{bad}"], "text.exr"), (["fit", "{bad}"], "cut.exr"),
    (["fit", "{target}", "--mask", "{bad}"], "text.png"),
    (["generate", "a horn", "--init", "{bad}"], "text.png"), (["generate", "a horn", "--mask", "{bad}"], "cut.png"),
    (["fit", "{bad}"], "cut.ply"), (["fit", "{bad}"], "lost.obj"),
    (["fit", "{target}", "--config", "{bad}"], "text.toml"),
])
def test_every_unreadable_input_file_is_one_line_and_nothing_else(tmp_path, capfd, target, command, bad):
    """Text named as an image, files cut short, a mesh with a line lost: one line naming the file,
    nothing from the readers' own logs (VTK's dump of its request, OpenEXR's and libpng's notes)
    on stdout or stderr; the cut PNG, PLY and the OBJ used to stop the process (a segmentation
    fault, malloc(): invalid size)."""
    path, why = _bad_files(tmp_path)[bad]
    out = tmp_path / "out" / "b.exr"
    argv = [word.format(bad=path, target=target) for word in command] + ["--out", str(out), "--resolution", "8"]
    capfd.readouterr()
    assert main(argv) == 2
    printed, err = capfd.readouterr()
    assert printed == "" and err.startswith(f"vdm-mitsuba {command[0]}: error: {path}: {why}"), err
    assert err.count("\n") == 1, err
    assert not out.parent.exists()
