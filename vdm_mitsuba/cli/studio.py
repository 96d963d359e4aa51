"""``vdm-mitsuba studio``: serves the web page (vdm_mitsuba.studio) until Ctrl-C or SIGTERM, which
stop the running run through its callback (checkpoint saved) before the studio exits."""
import signal
import sys
import threading
from pathlib import Path

from ..backend import DEVICES
from ..errors import InputError
from ..wording import Words, named
from .args import integer

LOOPBACK = ("127.0.0.1", "localhost", "::1")


def add_studio_command(commands) -> None:
    from ..clip import DEFAULT_CLIP

    studio = commands.add_parser("studio", help="the web studio: paint a shape and mask, run, watch, keep brushes",
                                 description="A local web page (Gradio) over the same runs the CLI makes.")
    studio.add_argument("--host", default="127.0.0.1",
                        help="address to listen on (default 127.0.0.1, this machine only)")
    studio.add_argument("--port", type=integer, default=7860, help="port (default 7860)")
    studio.add_argument("--out", type=Path, default=Path("studio"),
                        help="folder of runs and brushes (default ./studio)")
    studio.add_argument("--model", help="the forms' default model (default the CLI's)")
    studio.add_argument("--device", choices=DEVICES, help="the forms' default device (default the CLI's)")
    studio.add_argument("--clip", default=DEFAULT_CLIP, help="CLIP hub id or local folder for the library's "
                        f"geometry CLIP score, loaded at the first Evaluate, on --device (default {DEFAULT_CLIP})")
    studio.add_argument("--no-clip", dest="clip", action="store_const", const=None,
                        help="the library's Evaluate leaves the CLIP score out")


def run_studio(args) -> int:
    if not 0 <= args.port < 65536:
        raise InputError(Words(named("port", args.port), ": expected a port number in 0..65535"))
    if args.out.exists() and not args.out.is_dir():
        raise InputError(Words(named("out", args.out), ": expected a folder"))
    from ..studio import Studio

    studio = Studio(args.out, args.model, args.device, args.clip)
    address = studio.launch(args.host, args.port)
    print(f"vdm-mitsuba studio: {address} (runs in {studio.out}); Ctrl-C to stop", flush=True)
    if args.host not in LOOPBACK:
        print(f"vdm-mitsuba studio: warning: listening on {args.host}: anyone who can reach this machine on that "
              "network can use the studio and read its brushes", file=sys.stderr, flush=True)
    done = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):  # signals reach the main thread only: it asks the run to stop
        signal.signal(sig, lambda signum, frame: done.set())
    while not done.wait(0.5):
        pass
    print("vdm-mitsuba studio: stopping (a running run keeps its checkpoint)", file=sys.stderr, flush=True)
    studio.close()
    return 0


STUDIO_COMMANDS = {"studio": run_studio}
