"""Import circles among the package's modules, function-level imports included:

    .venv/bin/python scripts/import_circles.py [REV]     # REV: the working tree when absent

Prints each circle (a strongly connected group of modules that import one another, directly or
through others) on a line, or "no import circle"; exits 1 when there is one. tests/test_layout.py
holds the working tree to none.
"""
import argparse
import ast
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def sources(rev: str | None) -> dict[str, str]:
    """{module name: source} of vdm_mitsuba at ``rev``, or in the working tree."""
    if rev is None:
        paths = {p.relative_to(REPO).as_posix(): p for p in (REPO / "vdm_mitsuba").rglob("*.py")}
        texts = {path: p.read_text() for path, p in paths.items()}
    else:
        run = lambda *a: subprocess.run(["git", *a], cwd=REPO, capture_output=True, text=True, check=True).stdout  # noqa: E731
        texts = {path: run("show", f"{rev}:{path}") for path in run("ls-tree", "-r", "--name-only", rev,
                                                                       "vdm_mitsuba").split() if path.endswith(".py")}
    return {path.removesuffix(".py").removesuffix("/__init__").replace("/", "."): text for path, text in texts.items()}


def imports(module: str, text: str, known: set[str], package: bool) -> set[str]:
    """The package's modules that ``module`` imports anywhere in its source (a function's imports
    too), without the packages it lies in."""
    base = module.split(".") if package else module.split(".")[:-1]
    found = set()
    for node in ast.walk(ast.parse(text)):
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            parent = ".".join(base[: len(base) - node.level + 1] + ([node.module] if node.module else [])) \
                if node.level else node.module
            names = [parent] + [f"{parent}.{alias.name}" for alias in node.names]
        else:
            continue
        found |= {name for name in names if name in known and name != module}
    # A package's own __init__ runs before any of its modules: not an import the module chose.
    return {name for name in found if not module.startswith(name + ".")}


def circles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected groups of more than one module (Tarjan), each sorted."""
    index, low, stack, on, groups = {}, {}, [], set(), []

    def visit(node):
        index[node] = low[node] = len(index)
        stack.append(node)
        on.add(node)
        for other in graph[node]:
            if other not in index:
                visit(other)
                low[node] = min(low[node], low[other])
            elif other in on:
                low[node] = min(low[node], index[other])
        if low[node] == index[node]:
            group = []
            while True:
                other = stack.pop()
                on.discard(other)
                group.append(other)
                if other == node:
                    break
            if len(group) > 1:
                groups.append(sorted(group))

    sys.setrecursionlimit(10_000)
    for node in sorted(graph):
        if node not in index:
            visit(node)
    return sorted(groups)


def package_circles(rev: str | None = None) -> list[list[str]]:
    texts = sources(rev)
    known = set(texts) - {"vdm_mitsuba"}  # the package's __init__ imports its names lazily
    packages = {name for name in texts if any(other.startswith(name + ".") for other in texts)}
    graph = {m: imports(m, t, known, m in packages) for m, t in texts.items() if m in known}
    return circles(graph)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("rev", nargs="?", default=None)
    found = package_circles(parser.parse_args().rev)
    for group in found:
        print(" <-> ".join(group))
    if not found:
        print("no import circle")
    return 1 if found else 0


if __name__ == "__main__":
    sys.exit(main())
