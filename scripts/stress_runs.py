"""Runs scripts/paper_suite.py N times with the cores kept busy and counts the runs that abort.

    python scripts/stress_runs.py --model TINY [--runs 20] [--prompts 2] [--busy 2] [--parallel 1]
                                  [--iterations 3] [--resolution 32] [--out out/stress] [--perturb]
                                  [--quiet] [--gdb]

Issue 33's heap corruption (glibc ``corrupted double-linked list``, SIGABRT) came once in eleven
suite runs while other processes kept both cores busy, right after the first brush's last
iteration. Each run here makes the first ``--prompts`` brushes of the suite (the first brush and
the step into the second, where it aborted) in a fresh process, beside ``--busy`` spinning
processes, with glibc's heap checks on (``MALLOC_CHECK_=3``: a corrupted heap aborts at the
first free that sees it) and ``faulthandler`` (the Python stack of a fatal signal). With
``--perturb`` glibc fills each freed block with a byte pattern (``MALLOC_PERTURB_``), so memory
read after it was freed reads the pattern; the suite's brushes are seeded and made on one thread,
so every run's EXRs are the same bits, and a run whose brushes differ read freed memory even
where it did not abort. The suite runs as the issue ran it, with its progress bars (tqdm's monitor
thread among its threads) unless ``--quiet``; ``--gdb`` runs each under gdb, which prints every
thread's native stack when a signal stops it. Prints one line per run and a summary; a failed
run's output is kept in OUT/run_NNN.log. Exit 1 when any run aborted or made other bits.
"""
import argparse
import hashlib
import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
SPIN = "while True: pass"


def brush_hashes(folder: Path) -> dict:
    """SHA-256 of each brush EXR a run made, by name."""
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest()[:16] for p in sorted(folder.glob("*.exr"))}


def start_run(args, k: int) -> tuple[subprocess.Popen, Path]:
    out = args.out / f"run_{k:03d}"
    env = dict(os.environ, PYTHONPATH=str(REPO), PYTHONFAULTHANDLER="1", MALLOC_CHECK_="3", HF_HUB_OFFLINE="1")
    if args.perturb:
        env["MALLOC_PERTURB_"] = str(1 + k % 254)  # a different pattern each run
    command = [sys.executable, str(REPO / "scripts" / "paper_suite.py"), "--model", str(args.model),
               "--iterations", str(args.iterations), "--resolution", str(args.resolution),
               "--prompts", str(args.out / "prompts.txt"), "--out", str(out)] + (["--quiet"] if args.quiet else [])
    if args.gdb:
        command = ["gdb", "-q", "-batch", "-ex", "set pagination off", "-ex", "handle SIGCHLD SIGPIPE nostop noprint",
                   "-ex", "run", "-ex", "thread apply all bt 40", "-ex", "kill", "--args", *command]
    log = open(args.out / f"run_{k:03d}.log", "w")
    return subprocess.Popen(command, env=env, stdout=log, stderr=subprocess.STDOUT, cwd=REPO), out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", type=Path, required=True, help="a tiny model folder (scripts/make_tiny_model.py)")
    parser.add_argument("--runs", type=int, default=20)
    parser.add_argument("--prompts", type=int, default=2, help="the first K prompts of the suite each run makes")
    parser.add_argument("--busy", type=int, default=os.cpu_count(), help="spinning processes beside the runs")
    parser.add_argument("--parallel", type=int, default=1, help="runs at once")
    parser.add_argument("--iterations", type=int, default=3)
    parser.add_argument("--resolution", type=int, default=32)
    parser.add_argument("--perturb", action="store_true", help="MALLOC_PERTURB_: freed memory reads a pattern")
    parser.add_argument("--quiet", action="store_true", help="the suite without its progress bars")
    parser.add_argument("--gdb", action="store_true", help="under gdb: every thread's stack at a fatal signal")
    parser.add_argument("--out", type=Path, default=REPO / "out" / "stress")
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    lines = (REPO / "scenes" / "suite" / "prompts.txt").read_text().splitlines()
    (args.out / "prompts.txt").write_text("\n".join(lines[:args.prompts]) + "\n")

    signal.signal(signal.SIGTERM, lambda signum, frame: sys.exit(130))  # the spinners are stopped below
    spinners = [subprocess.Popen([sys.executable, "-c", SPIN]) for _ in range(args.busy)]
    results, reference, running, started = [], None, [], 0
    try:
        while started < args.runs or running:
            while started < args.runs and len(running) < args.parallel:
                running.append((started, time.monotonic(), *start_run(args, started)))
                started += 1
            time.sleep(0.5)
            for item in [r for r in running if r[2].poll() is not None]:
                running.remove(item)
                k, began, process, out = item
                rc = process.returncode
                log = (args.out / f"run_{k:03d}.log").read_text(errors="replace")
                if args.gdb:  # gdb's own status says nothing of the suite's: read what gdb said of it
                    code = re.search(r"exited with code (\d+)", log)
                    rc = (-signal.SIGABRT if "received signal SIGABRT" in log else
                          -signal.SIGSEGV if "received signal SIG" in log else int(code.group(1)) if code else
                          0 if "exited normally" in log else -signal.SIGKILL)
                hashes = brush_hashes(out / "brushes") if (out / "brushes").is_dir() else {}
                reference = hashes if reference is None and rc == 0 else reference
                differs = rc == 0 and hashes != reference
                verdict = ("abort" if rc == -signal.SIGABRT else f"signal {-rc}" if rc < 0 else
                           "other bits" if differs else "ok" if rc == 0 else f"exit {rc}")
                results.append({"run": k, "rc": rc, "seconds": round(time.monotonic() - began, 1),
                                "verdict": verdict, "hashes": hashes})
                print(f"run {k:3d}: {verdict} ({results[-1]['seconds']} s)", flush=True)
                if verdict == "ok":
                    (args.out / f"run_{k:03d}.log").unlink()
    finally:
        for spinner in spinners:
            spinner.kill()
            spinner.wait()
        for _, _, process, _ in running:
            process.kill()
    counts = {v: sum(r["verdict"] == v for r in results) for v in sorted({r["verdict"] for r in results})}
    (args.out / "results.json").write_text(json.dumps({"settings": {k: str(v) for k, v in vars(args).items()},
                                                       "counts": counts, "runs": results}, indent=1))
    print(f"{len(results)} runs: " + ", ".join(f"{n} {v}" for v, n in counts.items()))
    return 0 if counts.get("ok", 0) == len(results) else 1


if __name__ == "__main__":
    sys.exit(main())
