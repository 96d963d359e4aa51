"""``vdm-mitsuba studio`` in a real headless Chromium (Playwright) and through gradio_client,
on the tiny model; every brush it makes is checked against the CLI's run of its saved TOML."""
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pytest

from vdm_mitsuba.brush import Brush
from vdm_mitsuba.cli import main
from vdm_mitsuba.clip import load_clip
from vdm_mitsuba.config import RunConfig
from vdm_mitsuba.errors import InputError
from vdm_mitsuba.exchange.images import read_exr, read_png, write_png
from vdm_mitsuba.exchange.meshes import write_obj
from vdm_mitsuba.grid import grid_faces, grid_uvs, vdm_to_vertices
from vdm_mitsuba.initial import load_initial_vdm, spike_vdm
from vdm_mitsuba.vdm import pixel_positions

REPO = Path(__file__).resolve().parents[2]
# screenshots of each part of the page (the ones in docs/ come from here)
SHOTS = Path(os.environ.get("VDM_STUDIO_SCREENSHOTS", Path(tempfile.gettempdir()) / "vdm-studio-screenshots"))
SMALL = {"resolution": 16, "render_res": 32, "views": 1}
CHROMIUM_FLAGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update",
                  "--disable-sync", "--no-first-run"]


class Server:
    """A studio in its own process (as a user starts it), stopped with SIGTERM."""

    def __init__(self, out: Path, model: Path, clip: Path, port: int):
        self.out, self.clip, self.port = out, clip, port
        env = {**os.environ, "PYTHONPATH": str(REPO), "OMP_NUM_THREADS": "1", "HF_HUB_OFFLINE": "1"}
        self.process = subprocess.Popen([sys.executable, "-m", "vdm_mitsuba.cli", "studio", "--port", str(self.port),
                                         "--out", str(out), "--model", str(model), "--clip", str(clip)], env=env,
                                        cwd=out.parent,
                                        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        self.first_line = self.process.stdout.readline()
        assert f"http://127.0.0.1:{self.port}/" in self.first_line, self.first_line + self.process.stdout.read()
        self.url = f"http://127.0.0.1:{self.port}/"

    def stop(self) -> str:
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGTERM)
        try:
            output, _ = self.process.communicate(timeout=60)
        except subprocess.TimeoutExpired:
            self.process.kill()
            output, _ = self.process.communicate()
        return output


@pytest.fixture(scope="module")
def server(tiny_model, clip_folder, tmp_path_factory, free_port):
    server = Server(tmp_path_factory.mktemp("studio") / "out", tiny_model, clip_folder, free_port())
    yield server
    server.stop()


@pytest.fixture(scope="module")
def browser(tmp_path_factory):
    from playwright.sync_api import sync_playwright

    with sync_playwright() as playwright:
        context = playwright.chromium.launch_persistent_context(
            str(tmp_path_factory.mktemp("chromium-profile")), executable_path=shutil.which("chromium"),
            headless=True, args=CHROMIUM_FLAGS, viewport={"width": 1400, "height": 1100}, accept_downloads=True)
        context.set_default_timeout(90_000)  # a page waiting on a busy 2-core machine, not a hung one
        yield context
        context.close()


def open_page(browser, url):
    page = browser.new_page()
    page.goto(url)
    page.wait_for_function("document.querySelector('#shape .count')?.textContent")  # its script has run
    page.wait_for_timeout(1500)  # the page settles: without this wait one run never saw the 3D view answer
    return page


def drag(page, x0: float, y0: float, side: float, points):
    """One mouse stroke through ``points``, fractions of the square of ``side`` px at (x0, y0)."""
    page.mouse.move(x0 + points[0][0] * side, y0 + points[0][1] * side)
    page.mouse.down()
    for x, y in points[1:]:
        page.mouse.move(x0 + x * side, y0 + y * side, steps=4)
    page.mouse.up()


def stroke(page, points):
    """Draws one stroke on the shape canvas through ``points`` (fractions of the canvas)."""
    canvas = page.query_selector("#shape canvas").bounding_box()
    drag(page, canvas["x"], canvas["y"], canvas["width"], points)


def mask_stroke(page, points):
    """Draws one stroke on the region mask's canvas through ``points`` (fractions of the canvas)."""
    canvas = page.query_selector("#mask canvas").bounding_box()
    drag(page, canvas["x"], canvas["y"], canvas["width"], points)


def shape_info(page, condition: str):
    """Waits until the 3D view's caption meets ``condition`` (JavaScript of its ``text``); returns it."""
    page.wait_for_function(f"(text => {condition})(document.querySelector('#shape-info').innerText)")
    return page.inner_text("#shape-info")


def set_number(page, elem_id: str, value):
    field = page.locator(f"#{elem_id} input").first
    field.fill(str(value))
    field.press("Enter")


def open_settings(page):
    page.locator("#generate-settings").get_by_text("Settings").first.click()
    page.wait_for_selector("#generate-resolution input")


def fill_settings(page, command="generate", **values):
    for keyword, value in values.items():
        set_number(page, f"{command}-{keyword}", value)
    page.wait_for_timeout(300)
    for keyword, value in values.items():  # a field filled while the accordion still mounted shows its default
        if float(page.locator(f"#{command}-{keyword} input").first.input_value()) != value:
            set_number(page, f"{command}-{keyword}", value)
    for keyword, value in values.items():
        page.wait_for_function(f"+document.querySelector('#{command}-{keyword} input').value === {value}")


def latest_run(out: Path) -> Path:
    return sorted((out / "runs").iterdir())[-1]


def wait_state(folder: Path, states, timeout=120.0) -> dict:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if (folder / "brush.status.json").is_file():
            state = json.loads((folder / "brush.status.json").read_text())
            if state["state"] in states:
                return state
        time.sleep(0.2)
    raise AssertionError(f"{folder} did not reach {states}: {(folder / 'brush.status.json').read_text()}")


def cli_generate(config: Path, out: Path, *extra) -> np.ndarray:
    assert main(["generate", "--config", str(config), "--out", str(out), "--quiet", *extra]) == 0
    return read_exr(out)


def shot(page, name: str, selector: str | None = None, top: str | None = None):
    """A screenshot of ``selector`` (default the window), with ``top`` scrolled to the window's top."""
    SHOTS.mkdir(parents=True, exist_ok=True)
    if top is not None:
        page.evaluate(f"document.querySelector({json.dumps(top)}).scrollIntoView()")
        page.wait_for_timeout(500)
    (page.locator(selector).first if selector else page).screenshot(path=str(SHOTS / f"{name}.png"))


def test_page_paints_a_shape_and_mask_runs_and_the_cli_reproduces_it(server, browser, tmp_path, capsys):
    page = open_page(browser, server.url)
    glb_times = []
    page.on("response", lambda r: glb_times.append((time.monotonic(), r.url)) if r.url.endswith(".glb") else None)
    raised, flat = "/height up to 0\\.[1-9]/.test(text)", "text.includes('height up to 0 radii')"
    shape_info(page, flat)  # the initial brush is shown, flat, before the first stroke
    assert page.inner_text("#shape .count") == "0 strokes"
    stroke(page, [(0.2, 0.2), (0.25, 0.25)])  # warm up: the viewer loads its shaders once
    page.wait_for_function("document.querySelector('#shape .count').textContent === '1 stroke'")
    shape_info(page, raised)
    page.click("#shape button[aria-label='Undo']")
    shape_info(page, flat)
    page.click("#shape button[aria-label='Redo']")
    shape_info(page, raised)
    page.click("#shape button[aria-label='Clear']")
    shape_info(page, flat)
    delays = []
    for bend in (0.45, 0.44, 0.46):  # the same stroke three times: paint over paint, the same height
        before = page.inner_text("#shape-info").split("preview")[-1].strip()  # the first 8 hex of its GLB name
        stroke(page, [(0.35, 0.5), (0.5, bend), (0.65, 0.5)])
        drawn = time.monotonic()
        preview = shape_info(page, f"{raised} && !text.includes({json.dumps(before)})").split("preview")[-1].strip()
        answered = time.monotonic()
        while not any(preview in url for _, url in glb_times) and time.monotonic() < answered + 5:
            page.wait_for_timeout(10)
        fetched = [t for t, url in glb_times if preview in url]
        assert fetched, "the 3D view fetched no mesh after the stroke"
        delays.append((answered - drawn, fetched[0] - drawn))
    with capsys.disabled():  # shown in the quiet default run too
        print(f"\nstroke to 3D view ({128} px preview), three strokes: the server's answer "
              f"{', '.join(f'{a:.3f}' for a, _ in delays)} s, the mesh fetched by the viewer "
              f"{', '.join(f'{d:.3f}' for _, d in delays)} s after mouse-up")
    # The goal, for the middle of three strokes: on this shared 2-core machine one stroke in
    # twenty took up to 0.28 s at load 3 (median 0.08 s), so a single slow one is not a failure.
    assert sorted(d for _, d in delays)[1] < 0.5, delays
    page.fill("#shape input[name=size]", "40")  # the next stroke's: a wide hard eraser
    page.fill("#shape input[name=softness]", "0")
    page.click("#shape button[aria-label='Erase']")
    stroke(page, [(0.6, 0.5), (0.7, 0.5)])  # rubs out the stroke's right end
    page.click("#shape button[aria-label='Erase']")
    set_number(page, "lean-amount", 0.6)
    set_number(page, "lean-direction", 0)
    page.wait_for_timeout(800)
    shot(page, "studio_shape", "#shape-3d")
    shot(page, "studio_generate")

    page.get_by_role("tab", name="Region mask").click()
    page.wait_for_selector("#mask canvas")
    # the shape painted so far under the mask's strokes (the same canvas, the same tools)
    page.wait_for_function("document.querySelector('#mask .board').style.backgroundImage.includes('data:image/png')")
    assert page.inner_text("#mask .count") == "0 strokes"
    mask_stroke(page, [(0.3, 0.5), (0.7, 0.5)])
    page.wait_for_function("document.querySelector('#mask .count').textContent === '1 stroke'")
    page.click("#ratio-details")
    page.wait_for_timeout(800)
    shot(page, "studio_mask")

    page.fill("#prompt textarea", "A horn++ of a deer")
    page.wait_for_function("document.querySelector('#weights').innerText.includes('horn ×1.21')")
    page.fill("#prompt textarea", "A (horn of a deer")
    page.wait_for_function("document.querySelector('#weights').innerText.includes('unbalanced parentheses')")
    page.fill("#prompt textarea", "A horn++ of a deer")
    page.wait_for_function("document.querySelector('#weights').innerText.includes('horn ×1.21')")
    open_settings(page)
    fill_settings(page, iterations=4, snapshot_every=2, **SMALL)
    page.click("#run-generate")
    page.wait_for_function("document.querySelector('#progress').innerText.includes('done')", timeout=120_000)
    page.wait_for_selector("#download-exr", state="visible")
    folder = latest_run(server.out)
    page.wait_for_function("[...document.querySelectorAll('#snapshots img')].every(i => i.complete && i.naturalWidth)"
                           " && document.querySelectorAll('#snapshots img').length === 2")
    assert page.inner_text("#snapshots figcaption") == "iteration 4"  # the latest first, whole
    assert page.inner_text("#snapshots summary") == "1 earlier"
    natural_w, natural_h, shown_w, shown_h, right, box_right = page.evaluate(
        "(() => { const i = document.querySelector('#snapshots img'), r = i.getBoundingClientRect();"
        " return [i.naturalWidth, i.naturalHeight, r.width, r.height, r.right,"
        " document.querySelector('#snapshots').getBoundingClientRect().right]; })()")
    assert (natural_w, natural_h) == (32, 32)  # one view of 32 px
    assert abs(shown_w / shown_h - natural_w / natural_h) < 0.01 and shown_w >= 8 * natural_w and right <= box_right
    assert page.locator("#stop").is_disabled() and page.locator("#resume").is_disabled()  # nothing to act on
    shot(page, "studio_run", top="#queue")
    with page.expect_download() as download:
        page.click("#download-exr")
    assert download.value.suggested_filename == "a_horn_of_a_deer.exr"  # named after the prompt
    downloaded = tmp_path / "downloaded.exr"
    download.value.save_as(downloaded)

    config = (folder / "brush.toml").read_text()
    assert f'init = "{folder / "init.exr"}"' in config and f'mask = "{folder / "mask.png"}"' in config, config
    assert "mask_ratio = 0.5" in config and 'prompt = "A horn++ of a deer"' in config, config
    init = read_exr(folder / "init.exr")
    assert init[..., 2].max() > 0.2 and np.abs(init[..., 0]).max() > 0.1  # the stroke, leaned towards +X
    x = pixel_positions(init.shape[0])[..., 0]
    assert init[..., 2][x > 0.2].max() < 0.25 * init[..., 2][x < -0.2].max()  # its right end erased
    assert np.allclose(init[..., 0], 0.6 * init[..., 2], atol=1e-6)
    mask = read_png(folder / "mask.png")
    assert 0 < mask.mean() < 0.5
    assert sorted(p.name for p in (folder / "brush_snapshots").iterdir()) == [
        "iter_000002.exr", "iter_000002.png", "iter_000004.exr", "iter_000004.png"]
    assert np.array_equal(read_exr(downloaded), read_exr(folder / "brush.exr"))
    assert np.array_equal(read_exr(downloaded), cli_generate(folder / "brush.toml", tmp_path / "cli.exr"))
    assert RunConfig.load(folder / "run.toml") == RunConfig.load(folder / "brush.toml")  # less brush.toml's [result]

    page.get_by_role("tab", name="Library").click()
    page.wait_for_selector("#library img")
    page.locator("#library img").first.click()
    page.wait_for_selector("#library-3dcoat", state="visible")
    assert "A horn++ of a deer" in page.inner_text("#library-toml")
    page.click("#library-eval")
    page.wait_for_function("document.querySelector('#library-clip').innerText.includes('Geometry CLIP score')")
    page.wait_for_function("document.querySelector('#library-figures').innerText.includes('Geometry CLIP score')")
    expected = Brush.load(folder / "brush.exr").evaluate(clip=load_clip(str(server.clip)))
    assert f"Geometry CLIP score {expected['clip_score']:.4f}" in page.inner_text("#library-clip")
    figures = page.inner_text("#library-figures")  # a table: each figure, what it means, the paper's
    assert f"{100 * expected['self_intersection']:.2f} % ({expected['self_intersecting_faces']} of" in figures
    assert "0.77 %" in figures and f"{expected['clip_score']:.4f}" in figures and "clip_score" not in figures
    with page.expect_download() as download:
        page.click("#library-3dcoat")
    download.value.save_as(tmp_path / "3dcoat.exr")
    assert read_exr(tmp_path / "3dcoat.exr").shape == (128, 128, 3)  # resampled to the smallest size tools take
    shot(page, "studio_library", top="#library-clip")
    page.click("#library-use")
    page.wait_for_function(f"document.querySelector('#preset input').value.includes({json.dumps(folder.name)})")
    page.close()


def test_stop_resume_and_a_second_tab_sees_the_queue(server, browser, tmp_path):
    # A run long enough that an idle machine is still running it when Stop is clicked: 200
    # iterations at SMALL once took 8 s in CI and ended before the page showed it running
    TOTAL, SLOWER = 200, {**SMALL, "resolution": 32, "render_res": 64, "views": 2}
    page = open_page(browser, server.url)
    page.fill("#prompt textarea", "a dragon scale")
    open_settings(page)
    fill_settings(page, iterations=TOTAL, snapshot_every=5, **SLOWER)
    page.click("#run-generate")
    page.wait_for_function("document.querySelector('#progress').innerText.includes('running')", timeout=60_000)
    folder = latest_run(server.out)
    other = open_page(browser, server.url)  # a second tab: the same runs, from the server
    other.wait_for_function(f"document.querySelector('#queue').innerText.includes({json.dumps(folder.name)})")
    page.wait_for_function(f"/running \\d+\\/{TOTAL}/.test(document.querySelector('#progress').innerText) && "
                           f"parseInt(document.querySelector('#progress').innerText.match(/(\\d+)\\/{TOTAL}/)[1]) > 6",
                           timeout=180_000)  # a busy 2-core machine takes its time
    page.wait_for_function("!document.querySelector('#stop').disabled && document.querySelector('#resume').disabled")
    shot(page, "studio_running", top="#queue")
    page.click("#stop")
    state = wait_state(folder, ["interrupted"])
    assert 0 < state["iteration"] < TOTAL and (folder / "brush.checkpoint.npz").is_file()
    assert not (folder / "brush.exr").exists()
    page.wait_for_function("document.querySelector('#progress').innerText.includes('interrupted')")
    page.wait_for_function("document.querySelector('#stop').disabled && !document.querySelector('#resume').disabled")
    shot(page, "studio_stopped", top="#queue")
    page.click("#resume")
    wait_state(folder, ["done"], timeout=600.0)
    assert not (folder / "brush.checkpoint.npz").exists()
    other.wait_for_function("document.querySelector('#queue').innerText.includes('done')")
    whole = cli_generate(folder / "brush.toml", tmp_path / "whole.exr")  # never stopped
    assert np.array_equal(read_exr(folder / "brush.exr"), whole)
    other.close()
    page.close()


def test_bad_uploads_and_settings_are_answered_in_the_pages_words_and_make_no_run(server, browser, tmp_path):
    broken, junk, wide = tmp_path / "broken.exr", tmp_path / "junk.png", tmp_path / "wide.png"
    broken.write_bytes(b"not an exr at all")
    junk.write_bytes(b"not a png either")
    write_png(wide, np.ones((16, 32, 3)))
    faceless = tmp_path / "points.ply"
    faceless.write_text("ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
                        "property float z\nend_header\n0 0 0\n1 0 0\n0 1 0\n")
    runs_before = sorted((server.out / "runs").iterdir())
    page = open_page(browser, server.url)
    page.fill("#prompt textarea", "a horn")
    open_settings(page)
    fill_settings(page, iterations=2, **SMALL)

    def answered(expected: str, action) -> None:
        """``action`` brings a new toast with ``expected``, naming no server path."""
        toasts = page.locator(".toast-body", has_text=expected)
        before = toasts.count()
        action()
        try:
            page.wait_for_function(f"[...document.querySelectorAll('.toast-body')].filter(t => t.innerText"
                                   f".includes({json.dumps(expected)})).length > {before}")  # the context's 90 s
        except Exception:
            raise AssertionError(f"no toast {expected!r}: {page.locator('.toast-body').all_inner_texts()}") from None
        text = toasts.last.inner_text()
        assert "/tmp" not in text and str(server.out) not in text, text

    def upload(selector: str, path: Path):
        return lambda: page.set_input_files(f"{selector} input[type=file]", str(path))

    for path, expected in ((broken, "broken.exr: expected an OpenEXR image"),
                           (junk, "junk.png: expected a readable PNG image (no PNG signature)"),
                           (wide, "wide.png: expected a square image, got 32x16")):
        answered(expected, upload("#shape-upload", path))  # at upload, before any Generate
        answered(expected, lambda: page.click("#run-generate"))  # and Generate refuses it the same way
        page.locator("#shape-upload button[aria-label='Clear']").first.click()
    page.set_input_files("#shape-upload input[type=file]", str(REPO / "scenes" / "leaning_bump.exr"))
    # a good shape map is drawn on the canvas, as the start the strokes add to
    page.wait_for_function("document.querySelector('#shape .board').style.backgroundImage.includes('data:image/png')")
    page.locator("#shape-upload button[aria-label='Clear']").first.click()
    page.get_by_role("tab", name="Region mask").click()
    answered("wide.png: expected a square mask like the VDM grid, got 32x16", upload("#mask-upload", wide))
    page.locator("#mask-upload button[aria-label='Clear']").first.click()
    set_number(page, "generate-lr", 0)  # the CLI's lower bound is open: the page names the field
    answered("Learning rate = 0: expected a positive learning rate", lambda: page.click("#run-generate"))
    set_number(page, "generate-lr", 0.005)
    set_number(page, "generate-iterations", 0)  # under the field's own limit
    answered("Value 0 is less than minimum value 1.", lambda: page.click("#run-generate"))
    shot(page, "studio_bad_input")
    page.get_by_role("tab", name="Fit").click()
    answered("points.ply: expected a mesh with triangles", upload("#fit-target", faceless))
    page.locator("#fit-target button[aria-label='Clear']").first.click()
    page.set_input_files("#fit-target input[type=file]", str(REPO / "scenes" / "leaning_bump.exr"))
    broken_init, wide_mask = tmp_path / "broken_init.exr", tmp_path / "wide_mask.png"  # names no toast had yet
    shutil.copyfile(broken, broken_init)
    shutil.copyfile(wide, wide_mask)
    answered("broken_init.exr: expected an OpenEXR image", upload("#fit-init-upload", broken_init))
    answered("broken_init.exr: expected an OpenEXR image", lambda: page.click("#run-fit"))
    page.locator("#fit-init-upload button[aria-label='Clear']").first.click()
    answered("wide_mask.png: expected a square mask", upload("#fit-mask", wide_mask))
    answered("wide_mask.png: expected a square mask", lambda: page.click("#run-fit"))
    assert sorted((server.out / "runs").iterdir()) == runs_before
    page.close()
    assert open_page(browser, server.url).inner_text("#queue")  # still serving


def test_a_baked_fit_shows_its_route_and_its_uploads_name(server, browser, tmp_path):
    sculpt = write_obj(tmp_path / "Horn Sculpt.obj", vdm_to_vertices(spike_vdm(32)), grid_faces(32), grid_uvs(32))
    page = open_page(browser, server.url)
    page.get_by_role("tab", name="Fit").click()
    page.set_input_files("#fit-target input[type=file]", str(sculpt))
    page.locator("#fit-settings").get_by_text("Settings").first.click()
    page.wait_for_selector("#fit-resolution input")
    fill_settings(page, "fit", resolution=32)
    page.click("#run-fit")
    page.wait_for_function("document.querySelector('#progress').innerText.includes('baked, no iterations')",
                           timeout=120_000)  # the picked run: the new one, once the page has picked it
    progress = page.inner_text("#progress")
    assert "done baked, no iterations needed" in progress and "baked from the mesh's UVs (exact)" in progress, progress
    assert page.evaluate("(p => p.value === p.max)(document.querySelector('#progress progress'))")
    folder = latest_run(server.out)
    assert folder.name.endswith("-horn_sculpt")
    row = next(line for line in page.inner_text("#queue").splitlines() if folder.name in line)
    assert "baked" in row and "Horn Sculpt.obj" in row, row
    page.wait_for_selector("#download-exr", state="visible")
    assert page.locator("#stop").is_disabled() and page.locator("#resume").is_disabled()
    shot(page, "studio_fit", top="#queue")
    with page.expect_download() as download:
        page.click("#download-exr")
    assert download.value.suggested_filename == "horn_sculpt.exr"
    download.value.save_as(tmp_path / "fit.exr")
    assert np.array_equal(read_exr(tmp_path / "fit.exr"), read_exr(folder / "brush.exr"))
    page.close()


def test_files_outside_the_studio_are_not_served(server):
    import httpx

    inside = next((server.out / "runs").glob("*/brush.toml"), None)
    for path in ["/gradio_api/file=/etc/passwd", f"/gradio_api/file={server.out}/../../../etc/passwd",
                 "/gradio_api/file=../../../../etc/passwd", "/gradio_api/file=%2Fetc%2Fpasswd",
                 f"/gradio_api/file={REPO / 'pyproject.toml'}", "/file=/etc/passwd", "/static/../../../etc/passwd"]:
        response = httpx.get(server.url.rstrip("/") + path)
        assert response.status_code in (403, 404), (path, response.status_code)
        assert "root:" not in response.text
    if inside is not None:  # its own files are served
        assert httpx.get(f"{server.url}gradio_api/file={inside}").status_code == 200
    too_big = httpx.post(f"{server.url}gradio_api/upload", files={"files": ("big.png", b"0" * (65 * 2 ** 20))})
    assert too_big.status_code == 413


def test_api_generate_and_fit_through_gradio_client(server, tmp_path):
    from gradio_client import Client, handle_file

    client = Client(server.url, verbose=False)
    bump = REPO / "scenes" / "leaning_bump.exr"
    first = client.submit("A horn++ of a deer", iterations=3, init="spike", api_name="/generate", **SMALL)
    second = client.submit("a dragon scale", iterations=2, init_file=handle_file(str(bump)), init_axes="text2vdm",
                           api_name="/generate", **SMALL)  # at once: both finish
    paths = [Path(first.result(timeout=120)), Path(second.result(timeout=120))]
    # Submitted at once, they may be queued in either order: each run folder is found by its prompt.
    folders = {RunConfig.load(folder / "brush.toml").guidance.prompt: folder
               for folder in sorted((server.out / "runs").iterdir())[-2:]}
    folders = [folders["A horn++ of a deer"], folders["a dragon scale"]]
    for path, folder in zip(paths, folders, strict=True):
        assert np.array_equal(read_exr(path), read_exr(folder / "brush.exr"))
        assert np.array_equal(read_exr(path), cli_generate(folder / "brush.toml", tmp_path / f"{folder.name}.exr"))
    assert 'init = "spike"' not in (folders[0] / "brush.toml").read_text()  # the spike, written as init.exr
    assert np.array_equal(read_exr(folders[0] / "init.exr"), spike_vdm(16))
    uploaded = read_exr(folders[1] / "init.exr")  # the upload read in the authors' channels, as --init-axes does
    assert np.array_equal(uploaded, load_initial_vdm(bump, 16, "text2vdm"))
    assert not np.allclose(uploaded, load_initial_vdm(bump, 16, "blender"))

    broken = tmp_path / "broken.exr"
    broken.write_bytes(b"not an exr at all")
    runs_before = sorted((server.out / "runs").iterdir())
    for init, expected in (("zero", "expected an OpenEXR image"), ("spike", "expected one initial shape, not both")):
        with pytest.raises(Exception, match=expected):
            client.predict("a horn", init=init, init_file=handle_file(str(broken if init == "zero" else bump)),
                           api_name="/generate", **SMALL)
    assert sorted((server.out / "runs").iterdir()) == runs_before

    mask = tmp_path / "mask.png"
    write_png(mask, (np.linalg.norm(pixel_positions(32), axis=-1) < 0.6).astype(np.float32))
    fitted = Path(client.predict(handle_file(str(folders[0] / "brush.exr")), iterations=3, init="spike",
                                 mask=handle_file(str(mask)), mask_ratio=0.5, api_name="/fit", **SMALL))
    folder = latest_run(server.out)
    assert np.array_equal(read_exr(fitted), read_exr(folder / "brush.exr"))
    config = (folder / "brush.toml").read_text()
    assert f'init = "{folder / "init.exr"}"' in config and f'mask = "{folder / "mask.png"}"' in config, config
    assert "mask_ratio = 0.5" in config and np.array_equal(read_exr(folder / "init.exr"), spike_vdm(16))
    assert main(["fit", str(folder / "target.exr"), "--config", str(folder / "brush.toml"),
                 "--out", str(tmp_path / "fit.exr"), "--quiet"]) == 0
    assert np.array_equal(read_exr(fitted), read_exr(tmp_path / "fit.exr"))
    with pytest.raises(Exception, match="Value 0 is less than minimum value 1."):  # the field's own limit
        client.predict("a horn", iterations=0, api_name="/generate", **SMALL)
    with pytest.raises(Exception, match="^lr = 0: expected a positive learning rate$"):  # the API's keyword
        client.predict("a horn", lr=0, api_name="/generate", **SMALL)


def test_sigterm_keeps_the_checkpoint_and_a_restart_offers_resume(tiny_model, browser, tmp_path, free_port):
    from gradio_client import Client

    out, missing = tmp_path / "out", tmp_path / "no-clip-here"  # a CLIP that is not there
    server = Server(out, tiny_model, missing, free_port())
    try:
        Client(server.url, verbose=False).submit("a horn", iterations=60, snapshot_every=0, api_name="/generate",
                                                 **SMALL)
        end = time.monotonic() + 60
        while not list(out.glob("runs/*/brush.status.json")) or json.loads(
                next(out.glob("runs/*/brush.status.json")).read_text())["iteration"] < 3:
            assert time.monotonic() < end, "the run did not start"
            time.sleep(0.2)
    finally:
        output = server.stop()
    assert server.process.returncode == 0, output
    folder = latest_run(out)
    state = json.loads((folder / "brush.status.json").read_text())
    assert state["state"] == "interrupted" and (folder / "brush.checkpoint.npz").is_file(), output
    assert not (folder / "brush.exr").exists()

    again = Server(out, tiny_model, missing, free_port())
    try:
        page = open_page(browser, again.url)
        page.wait_for_function("document.querySelector('#queue').innerText.includes('interrupted')")
        page.get_by_role("tab", name="Library").click()
        shot(page, "studio_after_restart")
        page.click("#resume")
        wait_state(folder, ["done"], timeout=180)
        # Evaluate without its CLIP: the other figures, one line with the load error, still serving.
        page.wait_for_selector("#library img")
        page.locator("#library img").first.click()
        page.wait_for_selector("#library-exr", state="visible")
        page.click("#library-eval")
        page.wait_for_function("document.querySelector('#library-figures').innerText.includes('Self-intersection')")
        with pytest.raises(InputError) as error:
            load_clip(str(missing))
        assert page.inner_text("#library-clip").strip() == f"No CLIP score: {error.value}"
        assert open_page(browser, again.url).inner_text("#queue")
        page.close()
    finally:
        again.stop()
    assert np.array_equal(read_exr(folder / "brush.exr"), cli_generate(folder / "brush.toml", tmp_path / "cli.exr"))

