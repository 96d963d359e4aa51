"""The commands of the Blender extension: ``blender-extension`` builds it, ``prompt-weights``
prints what the add-on's panel shows under the prompt (the add-on runs this CLI for all its work)."""
import json
from pathlib import Path


def add_extension_commands(commands) -> None:
    build = commands.add_parser("blender-extension", help="build the Blender 4.3+ extension (an add-on zip)",
                                description="Install the zip in Blender: drag it into the window, or "
                                            "Preferences > Get Extensions > Install from Disk. Its panel is in "
                                            "3D View > Sidebar > VDM.")
    build.add_argument("--out", required=True, type=Path, help="the extension, FILE.zip")
    build.add_argument("--executable", type=Path,
                       help="the vdm-mitsuba the add-on runs (default: this one; changeable in its preferences)")
    weights = commands.add_parser("prompt-weights", help="print a prompt's Compel weights as JSON, or its syntax error",
                                  description="The check generate makes of its prompt before any model is read.")
    weights.add_argument("prompt", help='e.g. "A horn++ of a deer"')
    weights.add_argument("--guidance", default="se-sds",
                         help="se-sds reads the weighting syntax; sds and csd refuse it")


def run_blender_extension(args) -> int:
    from ..blender.extension import build_extension

    out = build_extension(args.out, args.executable)
    print(f"wrote {out}: in Blender drag it into the window, or Preferences > Get Extensions > Install from Disk")
    return 0


def run_prompt_weights(args) -> int:
    from ..guidance.prompts import check_guidance_prompt, weighted_fragments

    check_guidance_prompt(args.prompt, args.guidance, "prompt")
    fragments = weighted_fragments(args.prompt) if args.guidance == "se-sds" else [(args.prompt, 1.0)]
    print(json.dumps({"prompt": args.prompt, "fragments": [{"text": t, "weight": w} for t, w in fragments]}))
    return 0


EXTENSION_COMMANDS = {"blender-extension": run_blender_extension, "prompt-weights": run_prompt_weights}
