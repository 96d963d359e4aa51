"""``pick``: a brush from a region of any sculpt, the inverse of ``stamp``; flags from pick's run
options (vdm_mitsuba.config.PickConfig), passed to ``vm.pick`` as keywords."""
import argparse
from pathlib import Path

from ..config import FOLDER_OPTIONS, run_options
from ..exchange.atomic import new_folder
from .args import given_options, made_folder, number, option_type


def add_pick_command(commands) -> None:
    pick = commands.add_parser("pick", help="pick a brush off any sculpt (PLY/OBJ): the inverse of stamp",
                               description="The brush that, stamped with the same centre, radius, view and angle "
                               "on the sculpt's host at rest (--base, or estimated from the surface around the "
                               "region), gives back the sculpt.")
    pick.add_argument("mesh", nargs="?", default=None, help="the sculpt, .ply or .obj (default: the --config's)")
    for option in run_options("pick"):
        if option.keyword == "at":
            pick.add_argument(option.flag, dest=option.keyword, nargs=3, type=number, metavar=("X", "Y", "Z"),
                              default=argparse.SUPPRESS, help=option.help)
            continue
        shown = f" (default {option.default})" if option.default not in ("", None) else ""
        metavar = None if option.choices else option.flag[2:].upper().replace("-", "_")
        pick.add_argument(option.flag, dest=option.keyword, type=option_type(option), choices=option.choices,
                          metavar=metavar, default=argparse.SUPPRESS, help=option.help + shown)
    pick.add_argument("--out", required=True, type=Path,
                      help="output VDM EXR; its settings (.toml) and a preview (.png) are written beside it")
    pick.add_argument("--config", type=Path, help="TOML file of a pick's settings, e.g. an earlier BRUSH.toml "
                      "(flags given here win)")
    half = FOLDER_OPTIONS["half"]
    pick.add_argument(half.flag, action="store_true", help=f"{half.help} (Blender's baker default)")
    pick.add_argument("--quiet", action="store_true", help="print nothing but errors")


def run_pick(args) -> int:
    from ..api import pick

    made = new_folder(args.out)
    brush = pick(args.mesh, config=args.config, out=args.out, half=args.half, **given_options(args, "pick"))
    if args.quiet:
        return 0
    info, distance = brush.info, brush.info["distance"]
    sculpt = brush.config.pick
    host = f"the base {sculpt.base}" if info["host"] == "base" else "estimated from the surface around the region"
    print(f"{sculpt.mesh or 'the sculpt'}: {info['frame']}")
    print(f"host at rest: {host}, {info['sag']:.3g} radii from the brush plane at most over the region; "
          f"the map's worst stretch {info['stretch']:.3g}x")
    out = args.out
    print(f"wrote {out}, {out.with_suffix('.toml')} and {out.with_suffix('.png')}{made_folder(made)}; distance of "
          f"the baked brush to the region: mean {distance['mean']:.4g}, max {distance['max']:.4g} brush radii")
    return 0


PICK_COMMANDS = {"pick": run_pick}
