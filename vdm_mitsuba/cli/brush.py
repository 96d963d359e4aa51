"""The brush tools' commands: export, preview, stamp, blender-brush, blender-library.

Each is argparse, one call of ``vm.Brush`` and a line printed; on an error nothing is written.
"""
from pathlib import Path

from .. import axes
from ..axes import UP_AXES
from ..brush import Brush
from ..exchange.atomic import check_output_path, new_folder
from ..preview import SHEET
from ..stamp import VIEWS
from .args import integer, made_folder, number


def _in_axes(parser):
    parser.add_argument("--in-axes", default="blender", help=f"the input file's channels: {', '.join(axes.PRESETS)} "
                        "(default blender; text2vdm for the authors' released EXRs, normal in G)")


def add_brush_commands(commands):
    """Adds the export, preview, stamp, blender-brush and blender-library subparsers to ``commands``."""
    export = commands.add_parser("export", help="write a brush EXR the way Blender (or 3D-Coat) reads it, and meshes",
                                 description="Resample, fade to zero at the inscribed circle, remap axes, write EXR "
                                             "and optionally the displaced plane as PLY/OBJ.")
    export.add_argument("brush", type=Path, help="brush EXR")
    export.add_argument("--out", required=True, type=Path, help="output EXR")
    export.add_argument("--resolution", type=integer,
                        help="pixels per side: 128, 256, 512, 1024 or 2048 (default: as input)")
    export.add_argument("--half", action="store_true", help="half float (Blender's baker default); float32 otherwise")
    _in_axes(export)
    export.add_argument("--axes", default="blender",
                        help=f"the output's channels: {', '.join(axes.PRESETS)} (default blender)")
    export.add_argument("--flip-x", action="store_true", help="negate the written R (X) component")
    export.add_argument("--flip-y", action="store_true", help="negate the written G (Y) component")
    export.add_argument("--fade-width", type=number, default=0.1,
                        help="fade to exactly zero over this many brush radii inside the inscribed circle "
                             "(default 0.1)")
    export.add_argument("--no-fade", dest="fade_width", action="store_const", const=0.0,
                        help="keep the brush as it is (its border must then be zero for Blender)")
    export.add_argument("--ply", type=Path, help="also write the displaced plane (brush radii, +Z normal) as PLY")
    export.add_argument("--obj", type=Path, help="also write it as OBJ with UVs (for ZBrush)")

    preview = commands.add_parser("preview", help="render shaded views of a brush to a PNG contact sheet",
                                  description="Uniform-albedo shaded renders of the brush's displaced plane, "
                                              "off-screen.")
    preview.add_argument("brush", type=Path, help="brush EXR")
    preview.add_argument("--out", required=True, type=Path, help="output PNG")
    _in_axes(preview)
    preview.add_argument("--views", type=integer, default=SHEET.views,
                         help=f"views around the brush (default {SHEET.views}, as the paper scores)")
    preview.add_argument("--columns", type=integer, default=SHEET.columns,
                         help=f"contact sheet columns (default {SHEET.columns})")
    preview.add_argument("--size", type=integer, default=SHEET.size, help=f"pixels per view (default {SHEET.size})")
    preview.add_argument("--turntable", type=Path, help="also write a turntable GIF")
    preview.add_argument("--frames", type=integer, default=SHEET.frames,
                         help=f"turntable frames (default {SHEET.frames})")

    stamp = commands.add_parser("stamp", help="apply the brush to a mesh as one Blender VDM dab per --at",
                                description="Blender 5.0's VDM draw brush (area plane, constant falloff), dab by dab.")
    stamp.add_argument("brush", type=Path, help="brush EXR")
    stamp.add_argument("--on", required=True,
                       help="plane (256x256 over [-1.5, 1.5]^2), sphere (unit icosphere) or a PLY/OBJ")
    stamp.add_argument("--at", required=True, action="append", nargs=3, type=number, metavar=("X", "Y", "Z"),
                       help="dab centre on the surface, mesh units; repeat for more dabs, applied in order")
    stamp.add_argument("--radius", required=True, type=number, help="brush radius, mesh units")
    stamp.add_argument("--strength", type=number, default=1.0,
                       help="Blender's strength slider (squared, as Blender does; default 1)")
    stamp.add_argument("--angle", type=number, default=0.0,
                       help="brush rotation in degrees, counter-clockwise on screen (default 0)")
    stamp.add_argument("--view", default="top", help="Blender view the dabs are made in: "
                       f"{', '.join(VIEWS)} (default top: brush X = +X on a +Z surface), or RX,RY,RZ,UX,UY,UZ "
                       "(screen right and up in the mesh's coordinates), as pick takes it")
    stamp.add_argument("--up-axis", default="Z", choices=UP_AXES, help="the mesh's up axis, which turns the named "
                       "views as pick's does (default Z: the mesh's axes are Blender's; Y for Blender's OBJ export)")
    _in_axes(stamp)
    stamp.add_argument("--out", required=True, type=Path, help="output mesh, .ply or .obj")
    stamp.add_argument("--png", type=Path, help="also render 4 shaded views around the first dab")

    script = commands.add_parser("blender-brush", help="write a script that makes this VDM brush inside Blender",
                                 description="Run the script in Blender 4.3+ (Text Editor > Run Script) with a "
                                             "mesh active.")
    script.add_argument("brush", type=Path, help="brush EXR (the script refers to it by absolute path)")
    script.add_argument("--out", required=True, type=Path, help="output .py script")
    script.add_argument("--name", help="brush name in Blender (default: the EXR's file name)")

    library = commands.add_parser("blender-library", help="write the brushes as a Blender asset library (.blend)",
                                  description="Real Blender (.venv-blender) makes one brush asset per EXR, its image "
                                              "packed; register the .blend's folder in Preferences > File Paths > "
                                              "Asset Libraries.")
    library.add_argument("brushes", nargs="+", type=Path, metavar="BRUSH.exr",
                         help="brush EXRs (BRUSH.toml's prompt names each)")
    library.add_argument("--out", required=True, type=Path, help="library file DIR/NAME.blend; added to if it exists")
    library.add_argument("--catalog", help="asset catalog for all the brushes, e.g. Text2VDM/horns "
                         "(default: 'geometric structures' or 'surface details' by height)")
    library.add_argument("--resolution", type=integer, help="pixels per side as for export (default: as input)")
    _in_axes(library)


def _read_brush(args) -> Brush:
    axes.check_preset(args.in_axes, "in_axes")
    return Brush.load(args.brush, args.in_axes)


def run_export(args) -> int:
    made = new_folder(args.out)
    result = _read_brush(args).export(args.out, args.resolution, args.half, args.axes, args.flip_x, args.flip_y,
                                      args.fade_width, args.ply, args.obj)
    written = [str(result["vdm"])] + [str(p) for p in result["meshes"]]
    print(f"wrote {', '.join(written)} ({result['resolution']}x{result['resolution']}, "
          f"{'half' if args.half else 'float32'}, axes {args.axes}){made_folder(made)}")
    return 0


def run_preview(args) -> int:
    _read_brush(args).preview(args.out, args.views, args.columns, args.size, args.turntable, args.frames)
    print(f"wrote {args.out}" + (f" and {args.turntable}" if args.turntable else ""))
    return 0


def run_stamp(args) -> int:
    on = args.on if args.on in ("plane", "sphere") else Path(args.on)
    _read_brush(args).stamp(on, args.at, args.radius, args.strength, args.angle, args.view, args.out, args.png,
                            args.up_axis)
    dabs = len(args.at)
    print(f"wrote {args.out}" + (f" and {args.png}" if args.png else "") + f" ({dabs} dab{'s' * (dabs > 1)})")
    return 0


def run_blender_brush(args) -> int:
    from ..assets.library import write_brush_script

    write_brush_script(args.brush, check_output_path(args.out), args.name)
    print(f"wrote {args.out}: in Blender, select a mesh, open it in the Text Editor and Run Script")
    return 0


def run_blender_library(args) -> int:
    from ..assets.library import write_library

    made = new_folder(args.out)
    library = write_library(args.brushes, args.out, args.catalog, args.resolution, args.in_axes)
    done = [f"{what} {', '.join(map(repr, names))}" for what, names in (
        ("added", library.added), ("updated (from the same EXR)", library.updated)) if names]
    print(f"wrote {library.path}{made_folder(made)}: {'; '.join(done)}; {len(library.brushes)} in all; "
          f"in Blender add {library.path.parent.resolve()} in Preferences > File Paths > Asset Libraries")
    return 0


BRUSH_COMMANDS = {"export": run_export, "preview": run_preview, "stamp": run_stamp, "blender-brush": run_blender_brush,
                  "blender-library": run_blender_library}
