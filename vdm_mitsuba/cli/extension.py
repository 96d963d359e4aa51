"""The commands of the Blender extension: ``blender-extension`` builds its zips, ``prompt-weights``
prints what the add-on's panel shows under the prompt (run in the text guidance's environment)."""
import json
from pathlib import Path


def add_extension_commands(commands) -> None:
    from ..blender.extension import PLATFORMS

    build = commands.add_parser("blender-extension", help="build the Blender 4.3+ extension: a zip per platform, "
                                "carrying its own wheels",
                                description="Install a zip in Blender: drag it into the window, or "
                                            "Preferences > Get Extensions > Install from Disk. Its panel is in "
                                            "3D View > Sidebar > VDM. The wheels are fetched once with pip "
                                            "download (the package index must be reachable).")
    build.add_argument("--out", required=True, type=Path, help="the folder the zips go into")
    build.add_argument("--platform", choices=[*PLATFORMS, "all"],
                       help="the platform of the zip, or all (default: this machine's)")
    build.add_argument("--wheels", type=Path, metavar="DIR",
                       help="where the fetched wheels are kept between builds (default: the user's cache folder)")
    weights = commands.add_parser("prompt-weights", help="print a prompt's Compel weights as JSON, or its syntax error",
                                  description="The check generate makes of its prompt before any model is read.")
    weights.add_argument("prompt", help='e.g. "A horn++ of a deer"')
    weights.add_argument("--guidance", default="se-sds",
                         help="se-sds reads the weighting syntax; sds and csd refuse it")


def command_flags() -> dict:
    """The flags of the commands the Blender add-on runs (blender.extension.ADDON_COMMANDS; "" the
    CLI's own, --error-json) by keyword, as this CLI's parser has them: built.json carries them,
    and the add-on writes its command lines from them."""
    from ..blender.extension import ADDON_COMMANDS
    from . import build_parser, command_parsers

    def flags(parser) -> dict:
        found = {}
        for action in parser._actions:
            if action.option_strings and action.dest != "help":
                found.setdefault(action.dest, action.option_strings[0])
        return found

    parser = build_parser()
    return {"": flags(parser), **{name: flags(command_parsers(parser)[name]) for name in ADDON_COMMANDS}}


def run_blender_extension(args) -> int:
    from ..blender.extension import build_extension

    for path in build_extension(args.out, command_flags(), args.platform, args.wheels):
        print(f"wrote {path} ({path.stat().st_size / 2 ** 20:.0f} MB)")
    print("in Blender: drag the zip for your platform into the window, or Preferences > Get Extensions > "
          "Install from Disk")
    return 0


def run_prompt_weights(args) -> int:
    from ..guidance.prompts import check_guidance_prompt, weighted_fragments

    check_guidance_prompt(args.prompt, args.guidance, "prompt")
    fragments = weighted_fragments(args.prompt) if args.guidance == "se-sds" else [(args.prompt, 1.0)]
    print(json.dumps({"prompt": args.prompt, "fragments": [{"text": t, "weight": w} for t, w in fragments]}))
    return 0


EXTENSION_COMMANDS = {"blender-extension": run_blender_extension, "prompt-weights": run_prompt_weights}
