"""The studio's forms, built from the run options' one table (vdm_mitsuba.config): the settings of
a command, the initial shape's controls and the mask ratio with the paper's presets."""
import gradio as gr

from ..axes import INIT_PRESETS
from ..config import FOLDER_OPTIONS, MASK_RATIOS, SNAPSHOT_EVERY, GridConfig, option_of, run_options
from ..initial import load_initial_vdm, region_mask
from .service import LABELS, StudioService

PREVIEW_RESOLUTION = 128  # VDM pixels per side of the 3D view that follows the strokes
SHAPE_FIELDS = ("init", "init_axes", "mask", "mask_ratio")  # grid options the shape and mask panels set


def field_limits(command: str) -> dict:
    """(label, lowest, highest) of each field of ``command``'s form, by API keyword: the run
    options' own (vdm_mitsuba.config) and the output options'; None for no limit."""
    return {**{option.keyword: (option.label, *option.limits) for option in run_options(command)},
            **{keyword: (option.label, *option.limits) for keyword, option in FOLDER_OPTIONS.items()}}


def check_mask(path: str) -> None:
    region_mask(path, PREVIEW_RESOLUTION)


def check_shape_map(path: str) -> None:
    load_initial_vdm(path, PREVIEW_RESOLUTION)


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
