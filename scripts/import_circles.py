"""Import circles among the package's modules and its parts, and imports that run up its layers,
function-level imports included:

    .venv/bin/python scripts/import_circles.py [REV]     # REV: the working tree when absent

A part is a top-level module or a first-level subpackage. Prints each circle (a strongly
connected group of modules, or of parts, that import one another, directly or through others)
and each import from a part to one in a layer above it (LAYERS), or "no import circle"; exits 1
when there is one. tests/test_layout.py holds the working tree to none.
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


# The package's layers, lowest first; a part imports only parts of its own layer or below. Parts not
# named are the core: arrays, conventions, files (exchange), the renderer, the solver and the loop.
LAYERS = (
    ("core", set()),
    ("models", {"guidance", "clip"}),  # the diffusion and CLIP models, and the score-distillation terms
    ("brushes", {"evaluation", "brush"}),  # a finished brush and its figures
    ("runs", {"runs"}),  # the run folder and the job driver around a stage's run
    ("stages", {"fitting", "generating"}),  # fit, pick, harvest; generate (the guidance's run)
    ("jobs", {"jobs"}),  # the table of stages, the check before a run, recorded runs, batches
    ("doors", {"api", "cli", "studio", "blender", "doctor"}),
)


def module_graph(texts: dict[str, str]) -> dict[str, set[str]]:
    """{module: the package's modules it imports} of ``sources``' texts."""
    known = set(texts) - {"vdm_mitsuba"}  # the package's __init__ imports its names lazily
    packages = {name for name in texts if any(other.startswith(name + ".") for other in texts)}
    return {m: imports(m, t, known, m in packages) for m, t in texts.items() if m in known}


def part(module: str) -> str:
    """The part ``module`` lies in: 'vdm_mitsuba.fitting.pick' -> 'fitting', 'vdm_mitsuba.grid' -> 'grid'."""
    return module.split(".")[1]


def part_graph(graph: dict[str, set[str]]) -> dict[str, set[str]]:
    parts = {part(m): set() for m in graph}
    for module, imported in graph.items():
        parts[part(module)] |= {part(m) for m in imported} - {part(module)}
    return parts


def layer(name: str) -> int:
    return next((k for k, (_, parts) in enumerate(LAYERS) if name in parts), 0)


def upward_imports(graph: dict[str, set[str]]) -> list[tuple[str, str]]:
    """(module, module it imports) for each import from a part to a part of a higher layer."""
    return sorted((m, o) for m, imported in graph.items() for o in imported if layer(part(o)) > layer(part(m)))


def package_circles(rev: str | None = None, texts: dict[str, str] | None = None) -> list[list[str]]:
    """The circles among modules and among parts of the package at ``rev`` (or of ``texts``,
    {module: source})."""
    graph = module_graph(sources(rev) if texts is None else texts)
    return circles(graph) + circles(part_graph(graph))


def package_upward(rev: str | None = None, texts: dict[str, str] | None = None) -> list[tuple[str, str]]:
    """The imports up a layer of the package at ``rev`` (or of ``texts``)."""
    return upward_imports(module_graph(sources(rev) if texts is None else texts))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("rev", nargs="?", default=None)
    rev = parser.parse_args().rev
    found, upward = package_circles(rev), package_upward(rev)
    for group in found:
        print(" <-> ".join(group))
    for module, imported in upward:
        print(f"{module} -> {imported}: up from layer {LAYERS[layer(part(module))][0]} to "
              f"{LAYERS[layer(part(imported))][0]}")
    if not found and not upward:
        print("no import circle, no import up a layer")
    return 1 if found or upward else 0


if __name__ == "__main__":
    sys.exit(main())
