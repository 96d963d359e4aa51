"""The ``vdm-mitsuba`` command line.

Run settings come, lowest first, from the dataclass defaults, the command's own defaults, a
``--config`` TOML file (the same fields as the OUT.toml a run writes) and the flags given.
"""
import argparse
import sys
import tomllib
from pathlib import Path

from .brush_cli import BRUSH_COMMANDS, add_brush_commands, integer
from .config import GUIDANCE_NAMES, NORMAL_SPACES, PRECISIONS
from .errors import InputError, exit_status
from .evaluate import EVAL_COMMANDS, add_eval_command

# flag destination -> (config section, field)
RUN_FIELDS = {
    "resolution": ("grid", "resolution"), "init": ("grid", "init"), "mask": ("grid", "mask"),
    "mask_ratio": ("grid", "mask_ratio"),
    "render_resolution": ("render", "resolution"), "views": ("render", "views"), "device": ("render", "device"),
    "normal_space": ("render", "normal_space"),
    "iterations": ("optim", "iterations"), "lr": ("optim", "lr"), "lam": ("optim", "lam"),
    "laplacian": ("optim", "laplacian"), "laplacian_reg": ("optim", "laplacian_reg"), "seed": ("optim", "seed"),
    "target": ("fit", "target"), "match": ("fit", "match"),
    "prompt": ("guidance", "prompt"), "guidance": ("guidance", "name"), "model": ("guidance", "model"),
    "cfg_scale": ("guidance", "cfg_scale"), "use_template": ("guidance", "use_template"),
    "negative_prompt": ("guidance", "negative_prompt"), "precision": ("guidance", "precision"),
}
# fit converges in hundreds of steps on coarser renders, and compares its renders with the
# target's, which brush-space face normals serve best; lambda 7.5 on the cot a + cot b
# Laplacian is the preconditioner it was tuned with (15 on half that scale: with 15, the
# surface test's max distance grew from under 0.07 to 0.076). generate keeps the paper's.
COMMAND_DEFAULTS = {"fit": {"optim": {"iterations": 1000, "lr": 0.03, "lam": 7.5},
                            "render": {"resolution": 256, "normal_space": "world"}},
                    "generate": {}}
SNAPSHOT_EVERY = {"fit": 0, "generate": 500}


def _default(command: str, section: str, field: str):
    """The value a run gets when neither a flag nor a config file sets it."""
    from . import config

    if field in COMMAND_DEFAULTS[command].get(section, {}):
        return COMMAND_DEFAULTS[command][section][field]
    cls = {"grid": config.GridConfig, "render": config.RenderConfig, "optim": config.OptimConfig}[section]
    return cls.__dataclass_fields__[field].default


def _add_run_options(parser, command: str):
    """Flags shared by fit and generate; unset flags stay absent so a config file can fill them."""
    add = lambda *names, **kw: parser.add_argument(*names, default=argparse.SUPPRESS, **kw)  # noqa: E731
    defaults = {"iterations": _default(command, "optim", "iterations"), "lr": _default(command, "optim", "lr"),
                "render_resolution": _default(command, "render", "resolution")}
    parser.add_argument("--out", required=True, type=Path, help="output VDM EXR; its config is written beside it (.toml)")
    parser.add_argument("--config", type=Path, help="TOML file with run settings (flags given here win)")
    add("--resolution", type=integer, help="VDM pixels per side (default 512)")
    add("--init", help="initial shape: zero (default), spike, or an EXR VDM / PNG shape map")
    add("--mask", type=str, help="grey PNG region mask, white = free to move (square)")
    add("--mask-ratio", type=float, help="fraction of the iterations during which the mask holds (default 1)")
    add("--iterations", type=integer, help=f"optimisation steps (default {defaults['iterations']})")
    add("--views", type=integer, help="cameras per iteration (default 4)")
    add("--render-res", dest="render_resolution", type=integer,
        help=f"normal-map pixels per side (default {defaults['render_resolution']})")
    add("--lr", type=float, help=f"learning rate on u (default {defaults['lr']})")
    add("--lambda", dest="lam", type=float, help="Sobolev lambda (default 15)")
    add("--laplacian", choices=["cotangent", "combinatorial"], help="of the initial mesh (default cotangent)")
    add("--laplacian-reg", dest="laplacian_reg", type=float,
        help="add W * sum |L (v - v0)|^2 to the loss: the regularised baseline, with --lambda 0 (default 0, off)")
    add("--seed", type=int, help="random seed (default 201, the authors')")
    add("--device", choices=["cpu", "cuda"], help="cpu (Mitsuba llvm, default) or cuda (Mitsuba cuda)")
    add("--normal-space", dest="normal_space", choices=NORMAL_SPACES,
        help=f"normal maps: release (the authors' first-view clip space), camera (each view's) or world "
             f"(default {_default(command, 'render', 'normal_space')})")
    parser.add_argument("--half", action="store_true", help="write a half-float EXR (Blender's baker default)")
    parser.add_argument("--snapshot-every", type=integer, default=SNAPSHOT_EVERY[command],
                        help=f"write OUT_snapshots/ and a checkpoint every K iterations, 0 for never "
                             f"(default {SNAPSHOT_EVERY[command]})")
    parser.add_argument("--resume", action="store_true", help="continue from OUT.checkpoint.npz")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="vdm-mitsuba", description="Vector displacement map (VDM) sculpting brushes.")
    commands = parser.add_subparsers(dest="command", required=True)

    generate = commands.add_parser("generate", help="make a VDM brush from a text prompt (Text2VDM)",
                                   description="Deform a planar grid under score distillation from Stable Diffusion.")
    generate.add_argument("prompt", nargs="?", default=argparse.SUPPRESS,
                          help='what to sculpt, e.g. "A horn++ of a deer" (Compel weighting: word+ = 1.1, (words)1.3)')
    _add_run_options(generate, "generate")
    add = lambda *names, **kw: generate.add_argument(*names, default=argparse.SUPPRESS, **kw)  # noqa: E731
    add("--guidance", choices=GUIDANCE_NAMES, help="se-sds (default, the paper's), sds or csd")
    add("--model", help="Stable Diffusion hub id or local diffusers folder (default stabilityai/stable-diffusion-2-1-base)")
    add("--cfg-scale", type=float, help="classifier-free guidance scale (default 100)")
    add("--no-template", dest="use_template", action="store_false",
        help="use the prompt as given, without the authors' 'a DSLR normal map of a ...' template")
    add("--negative-prompt", help="unconditional prompt (default 'worst quality, low quality, bad geometry')")
    add("--precision", choices=PRECISIONS,
        help="UNet/VAE numbers: fp32 (default, as the authors run), bf16 (about halves CPU time) or fp16 (CUDA)")

    fit = commands.add_parser("fit", help="turn a VDM or a sculpted mesh (PLY/OBJ, brush space) into a VDM brush",
                              description="Recover a VDM brush from TARGET by matching its normal maps and surface.")
    fit.add_argument("target", help="a VDM (.exr) or a mesh (.ply/.obj) with its base on z = 0, +Z up")
    _add_run_options(fit, "fit")
    fit.add_argument("--match", choices=["normals", "surface", "both"], default=argparse.SUPPRESS,
                     help="match the target's normal maps, its surface, or both (default)")
    add_brush_commands(commands)
    add_eval_command(commands)
    return parser


def resolve_config(args):
    """The RunConfig of ``args``: defaults < command defaults < --config file < flags."""
    from .config import RunConfig

    data = {section: dict(values) for section, values in COMMAND_DEFAULTS[args.command].items()}
    if args.config is not None:
        try:
            loaded = tomllib.loads(Path(args.config).read_text())
        except (OSError, tomllib.TOMLDecodeError) as err:
            raise InputError(f"--config {args.config}: expected a readable TOML file ({err})") from None
        for section, values in loaded.items():
            if not isinstance(values, dict):
                raise InputError(f"--config {args.config}: {section!r} must be a [section] of fields")
            data.setdefault(section, {}).update(values)
    for dest, (section, field) in RUN_FIELDS.items():
        if dest in vars(args):
            data.setdefault(section, {})[field] = getattr(args, dest)
    data.setdefault({"fit": "fit", "generate": "guidance"}[args.command], {})
    return RunConfig.from_dict(data, str(args.config or "flags"))


def _outputs(args):
    from .jobs import Outputs

    return Outputs(args.out, half=args.half, snapshot_every=args.snapshot_every, resume=args.resume,
                   progress=not args.quiet)


def run_fit(args) -> int:
    from .jobs import fit_brush

    outputs = _outputs(args)
    distance = fit_brush(resolve_config(args), outputs)
    print(f"wrote {outputs.vdm} and {outputs.config}; distance to the target over its displaced region: "
          f"mean {distance['mean']:.4g}, max {distance['max']:.4g} brush radii")
    return 0


def run_generate(args) -> int:
    from .jobs import generate_brush

    outputs = _outputs(args)
    generate_brush(resolve_config(args), outputs)
    print(f"wrote {outputs.vdm} and {outputs.config}")
    return 0


COMMANDS = {"fit": run_fit, "generate": run_generate, **BRUSH_COMMANDS, **EVAL_COMMANDS}


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    return exit_status(f"vdm-mitsuba {args.command}", lambda: COMMANDS[args.command](args),
                       "rerun the same command with --resume to continue", "no output was written")


if __name__ == "__main__":
    sys.exit(main())
