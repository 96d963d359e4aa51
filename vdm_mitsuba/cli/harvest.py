"""``harvest``: every detail of a sculpt picked as a brush, written as a brush library; flags from
harvest's run options (vdm_mitsuba.config.HarvestConfig), passed to ``vm.harvest`` as keywords."""
import argparse
from pathlib import Path

from ..config import run_options
from .args import given_options, option_type


def add_harvest_command(commands) -> None:
    harvest = commands.add_parser("harvest", help="find every detail of a sculpt and pick each as a brush",
                                  description="Each detail (a piece of surface standing off the host at rest) "
                                  "becomes one pick, written as NAME.exr, NAME.toml (pick --config NAME.toml "
                                  "remakes it) and NAME.png, with a Blender asset library, a contact sheet and an "
                                  "index for the folder.")
    harvest.add_argument("mesh", nargs="?", default=None, help="the sculpt, .ply or .obj (default: the --config's)")
    for option in run_options("harvest"):
        shown = f" (default {option.default})" if option.default not in ("", None) else ""
        metavar = None if option.choices else option.flag[2:].upper().replace("-", "_")
        harvest.add_argument(option.flag, dest=option.keyword, type=option_type(option), choices=option.choices,
                             metavar=metavar, default=argparse.SUPPRESS, help=option.help + shown)
    harvest.add_argument("--out", required=True, type=Path, help="a new (or empty) folder for the brushes")
    harvest.add_argument("--config", type=Path, help="TOML file with a [harvest] table (flags given here win)")


def run_harvest(args) -> int:
    from ..api import harvest

    harvest(args.mesh, config=args.config, out=args.out, say=print, **given_options(args, "harvest"))
    return 0


HARVEST_COMMANDS = {"harvest": run_harvest}
