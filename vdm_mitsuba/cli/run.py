"""``generate`` and ``fit``: flags derived from the run options (vdm_mitsuba.config.run_options),
passed to the Python API as keywords; the progress bar and the messages are the CLI's."""
import argparse
from pathlib import Path

from ..config import FOLDER_OPTIONS, SNAPSHOT_EVERY, run_options
from ..errors import spoken
from ..exchange.atomic import new_folder
from ..progress import ProgressBar
from .args import given_options, integer, made_folder, option_type


def add_run_settings(parser, command: str):
    """--config, the run options of ``command`` as flags (unset flags stay absent so a config file
    can fill them), --half, --snapshot-every and --quiet."""
    parser.add_argument("--config", type=Path, help="TOML file with run settings (flags given here win)")
    for option in run_options(command):
        if option.invert:
            parser.add_argument(option.flag, dest=option.keyword, action="store_true", default=argparse.SUPPRESS,
                                help=option.help)
            continue
        shown = option.default if option.default != "" else "none"
        metavar = None if option.choices else option.flag[2:].upper().replace("-", "_")
        parser.add_argument(option.flag, dest=option.keyword, type=option_type(option), choices=option.choices,
                            metavar=metavar, default=argparse.SUPPRESS, help=f"{option.help} (default {shown})")
    half, snapshots = FOLDER_OPTIONS["half"], FOLDER_OPTIONS["snapshot_every"]
    parser.add_argument(half.flag, action="store_true", help=f"{half.help} (Blender's baker default)")
    parser.add_argument(snapshots.flag, type=integer, default=SNAPSHOT_EVERY[command],
                        help=f"{snapshots.help}, in OUT_snapshots/ (default {SNAPSHOT_EVERY[command]})")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def _add_run_options(parser, command: str):
    parser.add_argument("--out", required=True, type=Path,
                        help="output VDM EXR; its config is written beside it (.toml)")
    add_run_settings(parser, command)
    parser.add_argument("--resume", action="store_true", help="continue from OUT.checkpoint.npz")


def add_run_commands(commands) -> None:
    generate = commands.add_parser("generate", help="make a VDM brush from a text prompt (Text2VDM)",
                                   description="Deform a planar grid under score distillation from Stable Diffusion.")
    generate.add_argument("prompt", nargs="?", default=None,
                          help='what to sculpt, e.g. "A horn++ of a deer" (Compel weighting: word+ = 1.1, (words)1.3)')
    _add_run_options(generate, "generate")
    fit = commands.add_parser("fit", help="turn a VDM or a sculpted mesh (PLY/OBJ) into a VDM brush",
                              description="Recover a VDM brush from TARGET: baked exactly from a mesh's UVs or a "
                              "computed map of it, else optimised to match its normal maps and surface.")
    fit.add_argument("target",
                     help="a VDM (.exr) or a sculpted plane (.ply/.obj), its frame read from its boundary ring")
    _add_run_options(fit, "fit")


def run_settings(args, command: str) -> dict:
    """The API keywords of what ``add_run_settings`` read: config, half, snapshot_every and the
    run options given."""
    return {"config": args.config, "half": args.half, "snapshot_every": args.snapshot_every,
            **given_options(args, command)}


def _api_arguments(args, command: str) -> dict:
    return {"out": args.out, "resume": args.resume, **run_settings(args, command)}


def run_generate(args) -> int:
    from ..api import generate

    made, progress = new_folder(args.out), ProgressBar(not args.quiet)
    try:
        generate(args.prompt, callback=progress, **_api_arguments(args, "generate"))
    finally:
        progress.close()
    print(f"wrote {args.out} and {args.out.with_suffix('.toml')}{made_folder(made)}")
    return 0


def run_fit(args) -> int:
    from ..api import fit

    made, progress = new_folder(args.out), ProgressBar(not args.quiet)
    try:
        brush = fit(args.target, callback=progress, **_api_arguments(args, "fit"))
    finally:
        progress.close()
    info, distance = brush.info, brush.info["distance"]
    if info["frame"]:
        print(f"{args.target}: {spoken(info['frame'])}")
    stretch = "" if info["stretch"] is None else f"; the map's worst stretch {info['stretch']:.3g}x"
    print(f"{spoken(info['note'])}{stretch}; wrote {args.out} and {args.out.with_suffix('.toml')}"
          f"{made_folder(made)}; "
          f"distance to the target over its displaced region: mean {distance['mean']:.4g}, "
          f"max {distance['max']:.4g} brush radii; "
          f"self-intersecting faces {100 * info['self_intersection']:.2f} %")
    return 0


RUN_COMMANDS = {"generate": run_generate, "fit": run_fit}
