"""The package's modules at two commits, by line count, and each commit's biggest class:

    .venv/bin/python scripts/module_sizes.py BEFORE [AFTER]     # AFTER: HEAD

Prints a Markdown table of the modules whose size changed (— where a module is absent), the
modules of the same size, the totals and the biggest class of each commit (lines, file, name).
"""
import argparse
import ast
import subprocess
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def git(*args: str) -> str:
    return subprocess.run(["git", *args], cwd=REPO, capture_output=True, text=True, check=True).stdout


def modules(rev: str) -> tuple[dict, tuple]:
    """({module: lines}, (lines, module, name) of the biggest class) of vdm_mitsuba at ``rev``."""
    sizes, biggest = {}, (0, "", "")
    for path in git("ls-tree", "-r", "--name-only", rev, "vdm_mitsuba").split():
        if path.endswith(".py"):
            text, module = git("show", f"{rev}:{path}"), path.removeprefix("vdm_mitsuba/")
            sizes[module] = text.count("\n")
            for node in ast.walk(ast.parse(text)):
                if isinstance(node, ast.ClassDef):
                    biggest = max(biggest, (node.end_lineno - node.lineno + 1, module, node.name))
    return sizes, biggest


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("before")
    parser.add_argument("after", nargs="?", default="HEAD")
    args = parser.parse_args()
    (old, old_class), (new, new_class) = modules(args.before), modules(args.after)
    print(f"| module | {args.before} | {args.after} |\n|---|---:|---:|")
    for module in sorted(set(old) | set(new)):
        if old.get(module) != new.get(module):
            print(f"| `{module}` | {old.get(module, '—')} | {new.get(module, '—')} |")
    print(f"\nThe same: {', '.join(m for m in sorted(old) if old[m] == new.get(m))}.")
    print(f"In all: {sum(old.values())} lines in {len(old)} modules at {args.before}, "
          f"{sum(new.values())} in {len(new)} at {args.after}.")
    for rev, (lines, module, name) in ((args.before, old_class), (args.after, new_class)):
        print(f"Biggest class at {rev}: {name} ({module}), {lines} lines.")


if __name__ == "__main__":
    main()
