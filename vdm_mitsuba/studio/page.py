"""The studio's web page (Gradio) over a StudioService: the tabs, the timer that follows the runs,
and the ``generate`` and ``fit`` API endpoints (docs/studio.md)."""
import gradio as gr

from ..axes import INIT_PRESETS
from ..clip import DEFAULT_CLIP
from ..errors import InputError
from ..runs.folder import DONE
from ..shape import ShapeRequest, parse_strokes
from . import tabs
from .service import MaskRequest, StudioService
from .timer import Board, tick
from .views import snapshots_html
from .words import errors_to_page, upload_path

MAX_UPLOAD = "64mb"


def api_shape(init: str, init_file, init_axes: str) -> ShapeRequest:
    """The initial shape of an API call: ``init`` zero, spike or a library brush id, or ``init_file``
    an uploaded EXR VDM / PNG shape map in ``init_axes``' channels (not both)."""
    if init_file and init != "zero":
        raise InputError(f"init {init!r} and init_file: expected one initial shape, not both")
    return ShapeRequest(start=init, upload=upload_path(init_file), axes=init_axes)


class Studio:
    """The page over the runs of ``out`` (StudioService's arguments)."""

    def __init__(self, out, model: str | None = None, device: str | None = None, clip: str | None = DEFAULT_CLIP):
        self.service = StudioService(out, model, device, clip)
        self.out = self.service.out
        self.page = None  # the served Blocks, once launched

    def build(self) -> gr.Blocks:
        service = self.service
        with gr.Blocks(title="vdm-mitsuba studio", analytics_enabled=False) as page:  # the page runs offline
            gr.Markdown(f"## vdm-mitsuba studio\nBrushes and runs in `{self.out}`.")
            shown = gr.State({})
            with gr.Tabs() as tab_set:
                with gr.Tab("Generate", id="generate"):
                    generate = tabs.generate_tab(service)
                with gr.Tab("Fit", id="fit"):
                    fit = tabs.fit_tab(service)
                with gr.Tab("Library", id="library"):
                    library = tabs.library_tab(service, tab_set, generate["shape"][3])
            panel = tabs.runs_panel(service)
            pick = panel["pick"]

            def queued(run):
                gr.Info(f"queued run {run.id}")
                return gr.Dropdown(choices=service.run_choices(), value=run.id)

            def run_generate(prompt, strokes, direction, amount, preset, upload, axes, mask_strokes, mask_file, ratio,
                             **settings):
                shape = ShapeRequest.from_canvas(strokes, direction, amount, preset, upload_path(upload), axes)
                mask = MaskRequest(tuple(parse_strokes(mask_strokes)), upload_path(mask_file), ratio)
                return queued(service.submit_generate(prompt, shape, mask, settings))

            generate["button"].click(
                errors_to_page(run_generate), [generate["prompt"], *generate["shape"], generate["mask_canvas"],
                                               generate["mask_upload"], generate["mask_ratio"]],
                pick, inputs_kwargs=generate["form"], api_visibility="private")

            def run_fit(target, preset, upload, axes, mask_file, ratio, **settings):
                shape = ShapeRequest(start=preset, upload=upload_path(upload), axes=axes)
                mask = MaskRequest(upload=upload_path(mask_file), ratio=ratio)
                return queued(service.submit_fit(upload_path(target), shape, mask, settings))

            fit["button"].click(errors_to_page(run_fit), [fit["target"], *fit["start"], fit["mask"],
                                                          fit["mask_ratio"]],
                                pick, inputs_kwargs=fit["form"], api_visibility="private")
            self._api_endpoints(generate, fit)
            self._follow_runs(panel, library, [generate["shape"][3], fit["start"][0], library["chosen"]], shown)
            pick.change(lambda: {}, None, shown, queue=False)  # show the newly picked run in full
            page.load(**generate["follow"])  # the initial brush, flat, before the first stroke
        return page

    def _follow_runs(self, panel: dict, library: dict, presets: list, shown) -> None:
        """The timer: each second, what changed in the runs (vdm_mitsuba.studio.timer)."""
        service = self.service

        def board(run_id) -> Board:
            choices = tuple(service.run_choices())
            run = service.runs.runs.get(run_id or (choices[0][1] if choices else None))
            return Board(service.table(), choices, tuple(service.library_items()), tuple(service.preset_choices()),
                         None if run is None else service.describe(run))

        def follow(run_id, seen):
            updates, now = tick(board(run_id), bool(run_id), seen or {})
            out = {shown: now}
            for name, value in updates.items():
                if name == "controls":
                    out[panel["stop"]], out[panel["resume"]] = (gr.Button(interactive=can) for can in value)
                elif name == "downloads":
                    out[panel["result"]] = gr.DownloadButton(value=value[0], visible=value[0] is not None)
                    out[panel["toml"]] = gr.DownloadButton(value=value[1], visible=value[1] is not None)
                elif name == "pick":
                    choices, value = value
                    out[panel["pick"]] = gr.Dropdown(choices=list(choices), **({} if value is None else
                                                                              {"value": value}))
                elif name == "library":
                    out[library["gallery"]] = list(value)
                elif name == "presets":
                    for index, dropdown in enumerate(presets):  # Start from (twice) has zero and spike first
                        out[dropdown] = gr.Dropdown(choices=list(value) if index < 2 else list(value)[2:])
                elif name == "snapshots":
                    out[panel[name]] = snapshots_html(value)
                else:
                    out[panel[name]] = value
            return out

        outputs = [panel[k] for k in ("table", "progress", "snapshots", "so_far", "result", "toml", "pick", "stop",
                                      "resume")]
        gr.Timer(1.0).tick(follow, [panel["pick"], shown], [*outputs, shown, library["gallery"], *presets],
                           queue=False, show_progress="hidden")

    def _api_endpoints(self, generate: dict, fit: dict) -> None:
        """``generate`` and ``fit`` for gradio_client: the prompt or target first, then the CLI's
        options by keyword; each waits for its run (queued behind the others) and returns brush.exr."""
        service = self.service
        init = gr.Textbox("zero", visible=False, label="init: zero, spike or a library brush id")
        init_file = gr.File(visible=False, label="init_file: an EXR VDM or PNG shape map (instead of init)")
        init_axes = gr.Dropdown(list(INIT_PRESETS), value=INIT_PRESETS[0], visible=False,
                                label="init_axes: the channels of init_file")
        mask = gr.File(visible=False, label="mask: a square PNG region mask")
        out = gr.File(visible=False, label="brush EXR")
        shape = {"init": init, "init_file": init_file, "init_axes": init_axes, "mask": mask}

        def finished(run):
            run = service.runs.wait(run.id)
            if run.state != DONE:
                raise gr.Error(f"run {run.id} {run.state}: {run.message}")
            return str(run.vdm)

        def generate_call(prompt, init="zero", init_file=None, init_axes="blender", mask=None, mask_ratio=1.0,
                          **options):
            request = MaskRequest(upload=upload_path(mask), ratio=mask_ratio)
            return finished(service.submit_generate(prompt, api_shape(init, init_file, init_axes), request, options))

        def fit_call(target, init="zero", init_file=None, init_axes="blender", mask=None, mask_ratio=1.0, **options):
            request = MaskRequest(upload=upload_path(mask), ratio=mask_ratio)
            return finished(service.submit_fit(upload_path(target), api_shape(init, init_file, init_axes), request,
                                               options))

        trigger = gr.Button(visible=False)
        trigger.click(errors_to_page(generate_call, labels=False), [generate["prompt"]], out, api_name="generate",
                      concurrency_limit=None,
                      inputs_kwargs={**shape, "mask_ratio": generate["mask_ratio"], **generate["form"]})
        trigger.click(errors_to_page(fit_call, labels=False), [fit["target"]], out, api_name="fit",
                      concurrency_limit=None,
                      inputs_kwargs={**shape, "mask_ratio": fit["mask_ratio"], **fit["form"]})

    def launch(self, host: str = "127.0.0.1", port: int = 7860) -> str:
        """Starts serving in the background; returns the page's address. Only OUT is served."""
        page = self.build()
        page.queue(default_concurrency_limit=None)
        page.launch(server_name=host, server_port=port, allowed_paths=[str(self.out)], max_file_size=MAX_UPLOAD,
                    prevent_thread_lock=True, quiet=True, ssr_mode=False, show_error=True, css=tabs.CSS)
        self.page = page
        return f"http://{host}:{page.server_port}/"

    def close(self, timeout: float = 60.0) -> None:
        """Stops the running run (checkpoint saved), then the server if it was launched."""
        self.service.close(timeout)
        if self.page is not None:
            self.page.close()
