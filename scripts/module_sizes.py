"""The package's modules at two commits, by line count, and each commit's biggest class:

    .venv/bin/python scripts/module_sizes.py BEFORE [AFTER]     # AFTER: HEAD

Prints a Markdown table of the modules whose size changed (— where a module is absent), the
modules of the same size, a table of the folders (lines in modules), the totals and the biggest
class of each commit (lines, file, name).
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


def folders(sizes: dict) -> dict:
    """{folder: (lines, modules)} of a ``modules`` table, the package's top level as '.'."""
    totals = {}
    for module, lines in sizes.items():
        folder = module.rpartition("/")[0] or "."
        old_lines, count = totals.get(folder, (0, 0))
        totals[folder] = (old_lines + lines, count + 1)
    return totals


def _count(total) -> str:
    return "—" if total is None else f"{total[0]} in {total[1]}"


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
    old_folders, new_folders = folders(old), folders(new)
    print(f"\n| folder | {args.before} | {args.after} |\n|---|---:|---:|")
    for folder in sorted(set(old_folders) | set(new_folders)):
        print(f"| `{folder}` | {_count(old_folders.get(folder))} | {_count(new_folders.get(folder))} |")
    print(f"In all: {sum(old.values())} lines in {len(old)} modules at {args.before}, "
          f"{sum(new.values())} in {len(new)} at {args.after}.")
    for rev, (lines, module, name) in ((args.before, old_class), (args.after, new_class)):
        print(f"Biggest class at {rev}: {name} ({module}), {lines} lines.")


if __name__ == "__main__":
    main()
