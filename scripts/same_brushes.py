"""Are the brushes of the README's and docs' commands what an earlier commit made, bit for bit?

    .venv/bin/python scripts/same_brushes.py REV [--keep DIR]

Each job below runs twice in a plain shell (one torch thread, offline, the tiny model of
scripts/make_tiny_model.py in place of Stable Diffusion): with the package as it is in this
checkout, and with the package of commit REV (``git archive``, on PYTHONPATH). Prints each
job's EXRs as the same bytes or not, and exits 1 if any differ: a refactor's check that it
changed no brush.
"""
import argparse
import filecmp
import os
import subprocess
import sys
import tarfile
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
SMALL = ["--resolution", "32", "--render-res", "64", "--views", "2"]
# (name, command line; TINY stands for the tiny model's folder, SCENES for scenes/)
JOBS = [
    ("README main job", ["fit", "SCENES/leaning_bump.exr", "--out", "out.exr", "--resolution", "128"]),
    ("generate, spike start (README)", ["generate", "A horn++ of a deer", "--out", "out.exr", "--init", "spike",
                                        "--model", "TINY", "--iterations", "30", *SMALL]),
    ("generate, plain SDS, coarse to fine", ["generate", "a dragon scale", "--out", "out.exr", "--guidance", "sds",
                                             "--coarse-res", "16", "--model", "TINY", "--iterations", "20", *SMALL]),
    ("fit of a mesh in brush space, optimised", ["fit", "SCENES/hook.ply", "--out", "out.exr", "--mesh-frame",
                                                 "brush", "--method", "optimise", "--iterations", "40", *SMALL]),
    ("fit of the ear (README)", ["fit", "SCENES/ear.ply", "--out", "out.exr", "--resolution", "128"]),
    ("pick of a dab off a plane, the host estimated", [
        ["stamp", "SCENES/leaning_bump.exr", "--on", "plane", "--at", "0", "0", "0", "--radius", "0.6", "--out",
         "dab.ply"],
        ["pick", "dab.ply", "--at", "0", "0", "0", "--radius", "0.6", "--resolution", "64", "--out", "out.exr"]]),
]


def package_at(rev: str, into: Path) -> Path:
    """The vdm_mitsuba package of commit ``rev``, unpacked under ``into``."""
    into.mkdir(parents=True)
    archive = into / "package.tar"
    subprocess.run(["git", "archive", "-o", str(archive), rev, "vdm_mitsuba"], cwd=REPO, check=True)
    with tarfile.open(archive) as tar:
        tar.extractall(into, filter="data")
    return into


def known(job: list[str], package: Path) -> list[str]:
    """``job`` without the flags (and their values) that ``package`` never names: an older one
    did as they ask without them (e.g. read a mesh as brush space before --mesh-frame)."""
    source = "".join(p.read_text() for p in (package / "vdm_mitsuba").rglob("*.py"))
    kept, skip = [], False
    for k, arg in enumerate(job):
        if skip:
            skip = False
        elif arg.startswith("--") and f'"{arg}"' not in source:
            skip = k + 1 < len(job) and not job[k + 1].startswith("--")
        else:
            kept.append(arg)
    return kept


def run(job: list, package: Path, folder: Path, tiny: Path) -> list[Path]:
    """The EXRs ``job`` (a command line, or several run in turn) writes in ``folder`` with the
    package found in ``package``."""
    folder.mkdir(parents=True)
    env = {**os.environ, "PYTHONPATH": str(package), "OMP_NUM_THREADS": "1", "HF_HUB_OFFLINE": "1"}
    for command in job if isinstance(job[0], list) else [job]:
        argv = [str(tiny) if a == "TINY" else a.replace("SCENES", str(REPO / "scenes"))
                for a in known(command, package)]
        quiet = [] if command[0] == "stamp" else ["--quiet"]
        done = subprocess.run([sys.executable, "-m", "vdm_mitsuba.cli", *argv, *quiet], cwd=folder, env=env,
                              capture_output=True, text=True)
        if done.returncode != 0:
            raise SystemExit(f"{' '.join(command)} failed with {package}:\n{done.stderr}")
    return sorted(folder.glob("*.exr"))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("rev", help="the earlier commit (e.g. a tag, main~3 or a hash)")
    parser.add_argument("--keep", type=Path, help="keep the runs' folders here (default: a temporary folder)")
    args = parser.parse_args()
    work = args.keep or Path(tempfile.mkdtemp(prefix="same-brushes-"))
    before = package_at(args.rev, work / "before-package")
    tiny = work / "tiny"
    if not tiny.exists():
        subprocess.run([sys.executable, str(REPO / "scripts" / "make_tiny_model.py"), str(tiny)], check=True,
                       capture_output=True)
    differ = 0
    for k, (name, job) in enumerate(JOBS):
        old = run(job, before, work / f"{k}-before", tiny)
        new = run(job, REPO, work / f"{k}-now", tiny)
        same = [a.name for a in old] == [b.name for b in new] and all(
            filecmp.cmp(a, b, shallow=False) for a, b in zip(old, new, strict=True))
        differ += not same
        print(f"{'same' if same else 'DIFFERENT'}: {name} ({', '.join(p.name for p in new)})")
    print(f"{len(JOBS) - differ} of {len(JOBS)} jobs write the same EXR bytes as {args.rev}; runs in {work}")
    return 1 if differ else 0


if __name__ == "__main__":
    sys.exit(main())
