"""Issue 33's heap corruption, made likely: Mitsuba renderers freed by Python's cyclic GC on another thread
while this thread renders and back-propagates through Dr.Jit.

    PYTHONPATH=TREE python scripts/free_race.py [--seconds 60] [--collect thread|main]

Each step makes a NormalRenderer (vdm_mitsuba.render) of a 24 px grid, renders two views with
its gradient and drops it. With ``--collect thread`` automatic collection is off and a second
thread runs ``gc.collect()`` over and over, as tqdm's monitor thread or a server's worker may
collect at any allocation: whatever cyclic garbage the renderers leave is freed there, while
this thread is inside Dr.Jit with the GIL released. Run it with ``MALLOC_CHECK_=3`` and
``MALLOC_PERTURB_=N``: memory freed is then filled with N's byte, so reading it after its free
shows as that pattern.

Before commit d7101a9 the wrapped render closed over the renderer, a cycle; on this 2-core
machine 5 of 9 runs of 60 s aborted (Dr.Jit's ``jit_var(r33686018): unknown variable!``, the
index read being 0x02020202, MALLOC_PERTURB_=1's pattern: read from freed memory; ``Endpoint::
sample_ray(): not implemented!``, a call through a freed sensor) and none of 30 after it (docs/
fidelity.md, "Freed where it was made"). Prints the renderers made, the objects the collector
freed and the renderers still alive; exit 0 when it ran to the end.
"""
import argparse
import faulthandler
import gc
import threading
import time


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=60.0)
    parser.add_argument("--collect", choices=("thread", "main"), default="thread",
                        help="where cyclic garbage is freed: a second thread collecting all the time, or as usual")
    args = parser.parse_args(argv)
    faulthandler.enable()
    import torch

    from vdm_mitsuba.grid import grid_faces, rest_positions
    from vdm_mitsuba.render import Camera, NormalRenderer

    faces = grid_faces(24)
    rest = torch.tensor(rest_positions(24), dtype=torch.float32)
    stop, freed = threading.Event(), [0]

    def collector():
        while not stop.is_set():
            freed[0] += gc.collect()
            time.sleep(0.002)

    if args.collect == "thread":
        gc.disable()
        threading.Thread(target=collector, daemon=True).start()
    start, made = time.time(), 0
    while time.time() - start < args.seconds:
        renderer = NormalRenderer(faces, len(rest), resolution=32, views=2)
        vertices = (rest + 0.01 * torch.randn_like(rest)).requires_grad_(True)
        image = renderer.render(vertices, [Camera(0.5, 0.1 * made), Camera(0.7, 1 + 0.1 * made)], seed=made)
        image.square().sum().backward()
        assert torch.isfinite(vertices.grad).all()
        del renderer, image, vertices
        made += 1
    stop.set()
    alive = sum(isinstance(o, NormalRenderer) for o in gc.get_objects())
    print(f"collected on the {args.collect} thread: {made} renderers in {args.seconds:.0f} s, the collector freed "
          f"{freed[0]} objects, {alive} renderers alive", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
