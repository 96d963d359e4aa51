"""The page's parts (Gradio): the Generate, Fit and Library tabs and the runs panel under them,
each built over a StudioService and returning its components by name."""
import uuid
from pathlib import Path

import gradio as gr

from ..brush import Brush
from ..errors import InputError
from ..exchange.meshes import MESH_SUFFIXES
from ..jobs.stages import check_target
from ..runs.folder import QUEUED, RUNNING
from ..shape import CANVAS, ShapeRequest
from .canvas import shape_canvas
from .forms import PREVIEW_RESOLUTION, check_mask, check_shape_map, mask_ratio_slider, settings_form, start_inputs
from .service import LABELS, StudioService, evaluation_table
from .views import BACKGROUND, height_picture, write_view
from .words import check_upload, errors_to_page, page_words, prompt_weights, upload_path, uploads_in

SETTINGS = "Settings (the command line's defaults; each flag in small type)"
AXES_NOTE = "Axes at the corner: red +X (a lean of 0 degrees), green +Y, blue +Z (the normal)."
CSS = """
#snapshots img { width: 100%; height: auto; image-rendering: pixelated; display: block; }
#snapshots figure { margin: 0 0 8px 0; }
#snapshots figcaption { font-size: var(--text-sm); color: var(--body-text-color-subdued); }
button.secondary, a.secondary { border: 1px solid var(--button-secondary-border-color) !important;
  box-shadow: var(--button-shadow); }
"""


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
