"""The page's parts (Gradio): the Generate, Fit and Library tabs and the runs panel under them,
each built over a StudioService and returning its components by name."""
import functools
import uuid
from pathlib import Path

import gradio as gr
import numpy as np

from ..axes import INIT_PRESETS
from ..brush import Brush
from ..config import FOLDER_OPTIONS, MASK_RATIOS, SNAPSHOT_EVERY, GridConfig, option_of, run_options
from ..errors import InputError
from ..exchange.meshes import MESH_SUFFIXES
from ..guidance.prompts import check_guidance_prompt, weighted_fragments
from ..initial import load_initial_vdm, region_mask
from ..jobs.stages import check_target
from ..runs.folder import QUEUED, RUNNING
from ..shape import CANVAS, MAX_STRENGTH, ShapeRequest
from .canvas import shape_canvas
from .service import LABELS, StudioService, evaluation_table, page_names
from .views import BACKGROUND, write_view

PREVIEW_RESOLUTION = 128  # VDM pixels per side of the 3D view that follows the strokes
SHAPE_FIELDS = ("init", "init_axes", "mask", "mask_ratio")  # grid options the shape and mask panels set


def field_limits(command: str) -> dict:
    """(label, lowest, highest) of each field of ``command``'s form, by API keyword: the run
    options' own (vdm_mitsuba.config) and the output options'; None for no limit."""
    return {**{option.keyword: (option.label, *option.limits) for option in run_options(command)},
            **{keyword: (option.label, *option.limits) for keyword, option in FOLDER_OPTIONS.items()}}


SETTINGS = "Settings (the command line's defaults; each flag in small type)"
AXES_NOTE = "Axes at the corner: red +X (a lean of 0 degrees), green +Y, blue +Z (the normal)."
CSS = """
#snapshots img { width: 100%; height: auto; image-rendering: pixelated; display: block; }
#snapshots figure { margin: 0 0 8px 0; }
#snapshots figcaption { font-size: var(--text-sm); color: var(--body-text-color-subdued); }
button.secondary, a.secondary { border: 1px solid var(--button-secondary-border-color) !important;
  box-shadow: var(--button-shadow); }
"""


def prompt_weights(prompt: str, guidance: str) -> str:
    """Markdown of the prompt's words with the weights the run will give them, or what is wrong."""
    if not (prompt or "").strip():
        return "*Type a prompt: `horn++` weighs horn by 1.21, `(dragon horn)1.3` by 1.3.*"
    try:
        check_guidance_prompt(prompt, guidance, "prompt")
    except InputError as err:
        return f"**Syntax:** {err.worded(page_names)}"
    fragments = weighted_fragments(prompt) if guidance == "se-sds" else [(prompt, 1.0)]
    return "Weights: " + " · ".join(f"**{text}** ×{weight:.3g}" if weight != 1 else f"{text} ×1"
                                    for text, weight in fragments)


def upload_path(value) -> str | None:
    """An upload's path (gr.File gives a path, or None when empty)."""
    return str(value) if value else None


def page_words(err: InputError, labels: bool = True, uploads=()) -> str:
    """``err`` as the page says it: with ``labels`` each setting it names by its field's label
    rather than its API keyword (``Iterations = 0: ...``, ``use Device = 'cpu'``: ``page_names``),
    and each of ``uploads`` (the paths of the files the request carried) by its own name, not the
    server's copy of it (Gradio keeps uploads as UPLOADS/<hash>/NAME)."""
    message = err.worded(page_names) if labels else str(err)
    for path in uploads:
        message = message.replace(str(path), Path(path).name)
    return message


def uploads_in(values) -> list[str]:
    """The values that are paths of files uploaded to this page (under Gradio's upload folder)."""
    folder = Path(gr.utils.get_upload_folder())
    return [str(value) for value in values if isinstance(value, (str, Path)) and folder in Path(value).parents]


def errors_to_page(function, labels: bool = True):
    """``function`` showing a bad input as an error in the page (in its words, ``page_words``)
    instead of a traceback; an API endpoint's (``labels`` False) names its keywords."""
    @functools.wraps(function)  # Gradio names the API's parameters from the signature
    def wrapped(*args, **kwargs):
        try:
            return function(*args, **kwargs)
        except InputError as err:
            raise gr.Error(page_words(err, labels, uploads_in([*args, *kwargs.values()]))) from None
    return wrapped


def height_picture(height: np.ndarray) -> str:
    """A PNG data URL of ``height`` (brush radii) grey as the shape canvas draws its strokes."""
    import base64
    import io

    from PIL import Image

    grey = (255 * np.sqrt(np.clip(height / MAX_STRENGTH, 0, 1))).round().astype(np.uint8)
    png = io.BytesIO()
    Image.fromarray(grey).save(png, format="PNG")
    return "data:image/png;base64," + base64.b64encode(png.getvalue()).decode()


def check_mask(path: str) -> None:
    region_mask(path, PREVIEW_RESOLUTION)


def check_shape_map(path: str) -> None:
    load_initial_vdm(path, PREVIEW_RESOLUTION)


def check_upload(check):
    """An upload's ``change`` handler: ``check(path)`` at once, a problem shown as a warning in the
    page's words (the run is refused with the same message if it is still there at Generate)."""
    def on_upload(value):
        if value:
            try:
                check(str(value))
            except InputError as err:
                gr.Warning(page_words(err, uploads=uploads_in([value])))
    return on_upload


def settings_form(service: StudioService, command: str) -> dict:
    """One input per run option of ``command`` (vdm_mitsuba.config.run_options), labelled for
    people with the option's label, help and flag (in small type), within its limits, and the
    output options; keyed by API keyword. The switches get a row of their own (among
    the fields, a checkbox's label wraps one word a line)."""
    fields, switches = {}, []
    with gr.Row():
        for option in run_options(command):
            if option.section == "grid" and option.field in SHAPE_FIELDS:
                continue
            default = service.defaults.get(option.keyword, option.default)
            low, high = option.limits
            common = {"label": option.label, "info": f"{option.help} · {option.flag}",
                      "elem_id": f"{command}-{option.keyword}", "min_width": 220}
            if option.invert:
                switches.append((option.keyword, common))
            elif option.choices:
                fields[option.keyword] = gr.Dropdown(list(option.choices), value=default, **common)
            elif option.type in (int, float):
                fields[option.keyword] = gr.Number(default, precision=0 if option.type is int else None,
                                                   minimum=low, maximum=high, **common)
            else:
                fields[option.keyword] = gr.Textbox(default, **common)
        snapshots = FOLDER_OPTIONS["snapshot_every"]
        fields["snapshot_every"] = gr.Number(SNAPSHOT_EVERY[command], precision=0, minimum=snapshots.limits[0],
                                             label=snapshots.label, info=f"{snapshots.help} · {snapshots.flag}",
                                             elem_id=f"{command}-snapshot_every", min_width=220)
    with gr.Row():
        for keyword, common in switches:
            fields[keyword] = gr.Checkbox(False, **common)
        half = FOLDER_OPTIONS["half"]
        fields["half"] = gr.Checkbox(False, label=LABELS["half"], info=f"{half.help} · {half.flag}",
                                     elem_id=f"{command}-half", min_width=220)
    return fields


def start_inputs(service: StudioService, preset_id: str, upload_id: str, axes_id: str) -> tuple:
    """The initial shape's controls (--init, --init-axes): a preset or library brush, or an upload."""
    preset = gr.Dropdown(service.preset_choices(), value="zero", label="Start from",
                         info="zero, the spike, or a library brush", elem_id=preset_id)
    upload = gr.File(label="or a shape map (EXR / PNG; wins over Start from)", file_types=[".exr", ".png"],
                     elem_id=upload_id)
    axes = gr.Dropdown(list(INIT_PRESETS), value=INIT_PRESETS[0], label="its channels", elem_id=axes_id)
    return preset, upload, axes


def mask_ratio_slider(prefix: str) -> gr.Slider:
    """The --mask-ratio slider with the paper's two presets as buttons (elem ids start with ``prefix``)."""
    spec = option_of("grid", "mask_ratio")
    ratio = gr.Slider(*spec.limits, GridConfig.mask_ratio, step=0.05,
                      label=f"{spec.flag} (fraction of the iterations the mask holds)", elem_id=f"{prefix}mask-ratio")
    with gr.Row():
        for (name, value), key in zip(MASK_RATIOS.items(), ("details", "structures"), strict=True):
            button = gr.Button(f"{value:g}: {name}", elem_id=f"{prefix}ratio-{key}", size="sm")
            button.click(lambda value=value: value, None, ratio, queue=False)
    return ratio


def generate_tab(service: StudioService) -> dict:
    """The Shape and Region mask sub-tabs, the prompt and the settings. Names: shape (the
    ShapeRequest's controls: canvas, direction, amount, preset, upload, axes), mask_canvas,
    mask_upload, mask_ratio, prompt, form (by API keyword), button."""
    preview_file = gr.State(None)
    with gr.Tabs():
        with gr.Tab("Shape", id="shape-tab"):
            with gr.Row():
                with gr.Column(scale=3):
                    canvas = shape_canvas("shape")
                    with gr.Row():
                        direction = gr.Slider(0, 360, 90, step=1, label="Lean direction (degrees from +X)",
                                              elem_id="lean-direction")
                        amount = gr.Slider(0, 2, 0, step=0.01, label="Lean amount (sideways per height)",
                                           elem_id="lean-amount")
                    with gr.Row():
                        preset, upload, axes = start_inputs(service, "preset", "shape-upload", "shape-axes")
                with gr.Column(scale=2):
                    view = gr.Model3D(label=f"Initial brush ({PREVIEW_RESOLUTION} px preview)", height=420,
                                      elem_id="shape-3d", clear_color=BACKGROUND)
                    view_info = gr.Markdown("", elem_id="shape-info")
                    gr.Markdown(AXES_NOTE)
        with gr.Tab("Region mask", id="mask-tab") as mask_tab:
            with gr.Row():
                with gr.Column(scale=3):
                    mask_canvas = shape_canvas("mask", mask=True)
                with gr.Column(scale=2):
                    mask_upload = gr.File(label="or a mask PNG (square, white = free)", file_types=[".png"],
                                          elem_id="mask-upload")
                    mask_ratio = mask_ratio_slider("")
    with gr.Row():
        prompt = gr.Textbox(label=f"{LABELS['prompt']} (Compel weighting: word+, word++, word-, (words)1.3)", scale=3,
                            elem_id="prompt", placeholder="A horn++ of a deer")
        weights = gr.Markdown(prompt_weights("", "se-sds"), elem_id="weights")
    with gr.Accordion(SETTINGS, open=False, elem_id="generate-settings"):
        form = settings_form(service, "generate")
    button = gr.Button("Generate", variant="primary", elem_id="run-generate")
    shape = [canvas, direction, amount, preset, upload, axes]

    for component in (prompt, form["guidance"]):
        component.change(prompt_weights, [prompt, form["guidance"]], weights, queue=False, show_progress="hidden")

    def follow(strokes, direction, amount, preset, upload, axes, previous):
        try:
            request = ShapeRequest.from_canvas(strokes, direction, amount, preset, upload_path(upload), axes)
            vdm = service.initial_shape(request, PREVIEW_RESOLUTION)
        except InputError as err:
            gr.Warning(page_words(err, uploads=uploads_in([upload_path(upload)])))
            return gr.skip(), gr.skip(), previous
        path = service.out / "previews" / f"{uuid.uuid4().hex}.glb"
        write_view(path, *Brush(vdm).mesh())
        if previous:
            Path(previous).unlink(missing_ok=True)
        return str(path), f"height up to {vdm[..., 2].max():.3g} radii · preview `{path.stem[:8]}`", str(path)

    follow_args = {"fn": follow, "inputs": [*shape, preview_file], "outputs": [view, view_info, preview_file],
                   "queue": False, "show_progress": "hidden", "trigger_mode": "always_last"}
    canvas.input(**follow_args)
    for control in (direction, amount, preset, upload, axes):
        control.change(**follow_args)

    def start_picture(preset, upload, axes):
        """The Shape canvas shows what its strokes add to (an uploaded shape map, the spike, a brush)."""
        try:
            base = service.initial_shape(ShapeRequest(start=preset, upload=upload_path(upload), axes=axes), CANVAS)
        except InputError:
            return gr.skip()  # follow() says what is wrong
        return gr.HTML(background=height_picture(base[..., 2]))

    def trace(strokes, direction, amount, preset, upload, axes):
        """The mask canvas shows the shape painted so far (grey as the shape canvas draws it)."""
        try:
            request = ShapeRequest.from_canvas(strokes, direction, amount, preset, upload_path(upload), axes)
            return gr.HTML(background=height_picture(service.initial_shape(request, CANVAS)[..., 2]))
        except InputError as err:
            gr.Warning(page_words(err, uploads=uploads_in([upload_path(upload)])))
            return gr.skip()

    for control in (preset, upload, axes):
        control.change(start_picture, [preset, upload, axes], canvas, queue=False, show_progress="hidden")
    mask_tab.select(trace, shape, mask_canvas, queue=False, show_progress="hidden")
    for control, check in ((upload, check_shape_map), (mask_upload, check_mask)):  # queued: warnings need it
        control.change(check_upload(check), control, None, show_progress="hidden")
    return {"shape": shape, "mask_canvas": mask_canvas, "mask_upload": mask_upload, "mask_ratio": mask_ratio,
            "prompt": prompt, "form": form, "button": button, "follow": follow_args}


def fit_tab(service: StudioService) -> dict:
    """Names: target, start (preset, upload, axes), mask, mask_ratio, form, button."""
    target = gr.File(label="Target: a sculpt (PLY / OBJ, brush space: base on z = 0, +Z up) or a VDM EXR",
                     file_types=[".exr", *MESH_SUFFIXES], elem_id="fit-target")
    with gr.Row():
        with gr.Column():
            gr.Markdown("Initial shape (`--init`; ignored when a mesh's UVs are baked)")
            with gr.Row():
                start = start_inputs(service, "fit-preset", "fit-init-upload", "fit-init-axes")
        with gr.Column():
            mask = gr.File(label="Region mask PNG (--mask; square, white = free; none = everywhere)",
                           file_types=[".png"], elem_id="fit-mask")
            mask_ratio = mask_ratio_slider("fit-")
    with gr.Accordion(SETTINGS, open=False, elem_id="fit-settings"):
        form = settings_form(service, "fit")
    button = gr.Button("Fit", variant="primary", elem_id="run-fit")
    for upload, check in ((target, check_target), (start[1], check_shape_map), (mask, check_mask)):
        upload.change(check_upload(check), upload, None, show_progress="hidden")  # queued: warnings need it
    return {"target": target, "start": start, "mask": mask, "mask_ratio": mask_ratio, "form": form,
            "button": button}


def runs_panel(service: StudioService) -> dict:
    """The queue, the picked run's progress, snapshots and brush so far, Stop, Resume, downloads."""
    gr.Markdown("### Runs (one at a time, in order; every tab sees the same queue)")
    table = gr.Markdown("", elem_id="queue")
    with gr.Row(equal_height=True):
        pick = gr.Dropdown(service.run_choices(), value=None, label="Run", elem_id="run-pick", scale=3)
        stop = gr.Button("Stop (saves the checkpoint)", variant="stop", interactive=False, elem_id="stop", scale=1)
        resume = gr.Button("Resume", variant="secondary", interactive=False, elem_id="resume", scale=1)
    progress = gr.HTML("", elem_id="progress")
    with gr.Row():
        with gr.Column():
            gr.Markdown("**Snapshots** (the normal maps of each view, side by side, as written; the latest first)")
            snapshots = gr.HTML("", elem_id="snapshots")
        with gr.Column():
            so_far = gr.Model3D(label="The brush so far (last snapshot, or the result)", height=320,
                                elem_id="so-far", clear_color=BACKGROUND)
            gr.Markdown(AXES_NOTE)
    with gr.Row():
        result = gr.DownloadButton("Download brush EXR", visible=False, variant="secondary", elem_id="download-exr")
        toml = gr.DownloadButton("Download its TOML", visible=False, variant="secondary", elem_id="download-toml")

    def stop_run(run_id):
        if run_id:
            run = service.runs.runs[run_id]
            if run.state not in (QUEUED, RUNNING):
                raise InputError(f"run {run_id} is {run.state}: nothing to stop")
            service.runs.stop(run_id)
            gr.Info(f"stopping {run_id}: its checkpoint is saved after this iteration")

    def resume_run(run_id):
        if run_id:
            run = service.runs.resume(run_id)
            gr.Info(f"{run.id}: {run.message}")

    stop.click(errors_to_page(stop_run), pick, None, api_visibility="private")
    resume.click(errors_to_page(resume_run), pick, None, api_visibility="private")
    return {"table": table, "pick": pick, "progress": progress, "snapshots": snapshots, "so_far": so_far,
            "result": result, "toml": toml, "stop": stop, "resume": resume}


def snapshots_html(snapshots) -> str:
    """The snapshots (PNG path, caption; latest first) as the page shows them: the latest whole at
    the column's width, the earlier ones a click away."""
    def figure(path, caption):
        iteration = int(caption.split("_")[-1])
        return (f"<figure><img src='/gradio_api/file={path}' alt='snapshot at iteration {iteration}'>"
                f"<figcaption>iteration {iteration}</figcaption></figure>")

    if not snapshots:
        return "<p>No snapshot yet.</p>"
    latest, earlier = snapshots[0], snapshots[1:]
    more = (f"<details><summary>{len(earlier)} earlier</summary>{''.join(figure(*s) for s in earlier)}</details>"
            if earlier else "")
    return figure(*latest) + more


def library_tab(service: StudioService, tabs, preset) -> dict:
    """The finished brushes; ``preset`` the Generate tab's Start from, which Use sets. Names:
    gallery, chosen."""
    gallery = gr.Gallery(service.library_items(), label="Finished brushes (12-view previews)", columns=4,
                         height=320, elem_id="library", allow_preview=False)
    with gr.Row():
        chosen = gr.Dropdown(service.preset_choices()[2:], value=None, label="Brush", elem_id="library-pick")
        use = gr.Button("Use as the next initial shape", elem_id="library-use")
        evaluate = gr.Button("Evaluate (eval figures and geometry CLIP score)", elem_id="library-eval")
    with gr.Row():
        with gr.Column():
            view = gr.Model3D(label="Brush in 3D", height=300, elem_id="library-3d", clear_color=BACKGROUND)
            gr.Markdown(AXES_NOTE)
        with gr.Column():
            settings = gr.Code(language=None, label="Prompt and settings (brush.toml)", elem_id="library-toml")
            with gr.Row():
                exr = gr.DownloadButton("EXR", visible=False, elem_id="library-exr")
                coat = gr.DownloadButton("3D-Coat EXR", visible=False, elem_id="library-3dcoat")
            blender = gr.Button("Make a Blender asset library of it (real Blender, a few seconds)",
                                elem_id="library-blender")
            blend = gr.File(label="Blender asset library (.zip: unpack into a folder registered in "
                            "Preferences > File Paths > Asset Libraries)", elem_id="library-blend")
            blend_line = gr.Markdown("", elem_id="library-blend-note")
            clip_line = gr.Markdown("", elem_id="library-clip")
            figures = gr.Markdown("", elem_id="library-figures")

    def select(event: gr.SelectData):
        items = service.library_items()
        return items[event.index][1].split(":")[0] if event.index < len(items) else gr.skip()

    def details(run_id):
        if not run_id or run_id not in service.runs.runs:
            return None, "", gr.DownloadButton(visible=False), gr.DownloadButton(visible=False), "", ""
        run = service.finished(run_id)
        return (service.view_of(run, run.vdm), (run.folder / "brush.toml").read_text(),
                gr.DownloadButton(value=str(service.named(run_id)), visible=True),
                gr.DownloadButton(value=str(service.coat_export(run_id)), visible=True), "", "")

    def use_brush(run_id):
        if not run_id:
            raise InputError("pick a finished brush first")
        return gr.Dropdown(choices=service.preset_choices(), value=run_id), gr.Tabs(selected="generate")

    def evaluate_brush(run_id):
        if not run_id:
            raise InputError("pick a finished brush first")
        figures, line = service.evaluate(run_id)
        return line, evaluation_table(figures)

    gallery.select(select, None, chosen, queue=False)
    chosen.change(errors_to_page(details), chosen, [view, settings, exr, coat, figures, clip_line])
    use.click(errors_to_page(use_brush), chosen, [preset, tabs], api_visibility="private")
    evaluate.click(errors_to_page(evaluate_brush), chosen, [clip_line, figures], api_visibility="private")
    def blender_library(run_id):
        archive, line = service.blender_library(run_id)
        return str(archive), line

    blender.click(errors_to_page(blender_library), chosen, [blend, blend_line], api_visibility="private")
    return {"gallery": gallery, "chosen": chosen}
