"""The fitting stage's commands run into a run folder: ``fit_from_config`` (a target baked or
optimised) and ``pick_from_config`` (a region of a sculpt picked); vm.fit, vm.pick and a recorded
run call them."""
from ..backend import check_device
from ..brush import Brush
from ..config import RunConfig
from ..errors import InputError
from ..runs.folder import Callback, RunFolder, run_job, run_threads, torch_threads
from ..wording import Words, bare


def fit_from_config(config: RunConfig, outputs: RunFolder, callback: Callback | None = None,
                    target=None, threads: int | None = None) -> Brush:
    """``fit`` for a resolved config; ``target`` (a vdm_mitsuba.fitting.targets.Target) given in memory,
    else read from config.fit.target.

    A mesh is read into brush space from its boundary ring (``fit.mesh_frame``, ``fit.up_axis``),
    then baked exactly from its UVs, or through a computed map of a sculpted plane, or else
    optimised (``fit.method``, vdm_mitsuba.fitting.routes.choose_route); the brush's config records the
    route and up axis taken and ``brush.info`` holds ``method``, ``note`` (which route and why),
    ``frame`` (how a mesh's frame was read, one line), ``stretch`` (a bake's worst stretch),
    ``distance`` (mean, max; brush radii; REPORT_SAMPLES points each way at most) and
    ``self_intersection`` (fraction of faces). ``threads`` as for ``generate_from_config``, for the
    optimisation (a bake needs no torch).
    """
    from ..grid import grid_faces, vdm_to_vertices
    from ..meshes import REPORT_SAMPLES, symmetric_surface_distance
    from ..metrics import self_intersection_ratio
    from .routes import choose_route
    from .targets import displaced_pixels, load_target

    check_device(config.render.device)
    target = load_target(config.fit.target, config.fit) if target is None else target
    config, baked, note, stretch = choose_route(config, target)
    if baked is not None:
        if outputs.resume:
            raise InputError(Words(bare("resume"), f": {config.fit.target} is baked exactly, which leaves nothing "
                                   "to resume"))
        brush = Brush(baked, config, info={"iteration": 0})
        if outputs.vdm is not None:
            brush.save(outputs.vdm, half=outputs.half)
    else:
        from .match import FitLoss

        with torch_threads(run_threads(outputs, threads)):
            loss = FitLoss((target.vertices, target.faces), config.fit, config.render, config.grid.resolution ** 2)
            brush = run_job(config, loss, outputs, callback)
    vertices, faces = vdm_to_vertices(brush.vdm), grid_faces(config.grid.resolution)
    brush.info.update(method=config.fit.method, note=note, frame=None if target.frame is None else target.frame.line,
                      stretch=stretch,
                      distance=symmetric_surface_distance((vertices, faces), (target.vertices, target.faces),
                                                          displaced_pixels(brush.vdm), target.displaced,
                                                          REPORT_SAMPLES),
                      self_intersection=self_intersection_ratio(vertices, faces))
    return brush


def pick_from_config(config: RunConfig, outputs: RunFolder, inputs=None) -> Brush:
    """``pick`` for a resolved config, its inputs as ``check_run('pick', config)`` read them (None: read
    now); writes outputs.vdm, its TOML and preview when it names one. The brush's config records
    the view and up axis used ('auto' resolved), so its TOML repeats the pick bit for bit."""
    from dataclasses import replace

    from .pick import pick_brush, read_inputs

    inputs = read_inputs(config.pick) if inputs is None else inputs
    picked = pick_brush(inputs, config.pick)
    config = replace(config, pick=replace(config.pick, view=picked.view, up_axis=picked.up_axis))
    brush = Brush(picked.vdm, config, info={"iteration": 0, "frame": picked.line, "axes": picked.frame,
                                            "view": picked.view, "host": picked.host, "sag": picked.sag,
                                            "stretch": picked.stretch, "distance": picked.distance,
                                            "rest": picked.rest})
    if outputs.vdm is not None:
        save_pick(brush, outputs)
    return brush


PICK_PREVIEW = 128  # VDM pixels the preview renders at most: 12 views of a 512 px grid take 6x as long


def save_pick(brush: Brush, outputs: RunFolder) -> None:
    """The brush, its TOML and its preview (where VTK can render it: not in the Blender extension's
    runs), then OUT.status.json ``done`` (a pick is one bake: it has no iterations to follow); the
    preview rendered first, so a failure writes nothing."""
    from ..exchange.images import write_png
    from ..preview import can_render
    from ..runs.folder import DONE
    from ..vdm import resample

    sheet = Brush(resample(brush.vdm, min(brush.resolution, PICK_PREVIEW))).preview() if can_render() else None
    brush.save(outputs.vdm, half=outputs.half)
    if sheet is not None:
        write_png(outputs.preview, sheet)
    distance = brush.info["distance"]
    outputs.write_status(DONE, 0, 0, f"distance of the baked brush to the region: mean {distance['mean']:.4g}, "
                                     f"max {distance['max']:.4g} radii")
