"""No POSIX-only call on a path an artist takes (Windows has none of them), unless it sits
behind an OS check: an ``if`` (or ``x if ... else y``) on ``sys.platform``, ``os.name`` or
``platform.system()``, or after such an ``if`` that returns in the same block. An AST scan of
every module of the package."""
import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "vdm_mitsuba"
# os functions Windows lacks (or, for kill, takes no POSIX signal with); signals Windows lacks
POSIX_OS = {"fork", "forkpty", "kill", "killpg", "setsid", "setpgrp", "getuid", "geteuid", "getpgid", "wait3",
            "wait4", "mkfifo"}
POSIX_SIGNALS = {"SIGKILL", "SIGHUP", "SIGQUIT", "SIGUSR1", "SIGUSR2", "SIGALRM", "SIGCHLD", "SIGSTOP", "SIGCONT",
                 "SIGPIPE"}
POSIX_MODULES = {"fcntl", "termios", "pwd", "grp", "resource", "pty"}


def is_os_check(test: ast.expr) -> bool:
    """Whether an if's test asks which system this is."""
    for node in ast.walk(test):
        if isinstance(node, ast.Attribute) and (node.attr, getattr(node.value, "id", None)) in (
                ("platform", "sys"), ("name", "os"), ("system", "platform")):
            return True
    return False


def returns(body: list) -> bool:
    return bool(body) and isinstance(body[-1], ast.Return | ast.Raise)


def posix_only(node: ast.AST) -> str | None:
    """What in ``node`` (one node, not its children) is POSIX-only, or None."""
    if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name):
        if node.value.id == "os" and node.attr in POSIX_OS:
            return f"os.{node.attr}"
        if node.value.id == "signal" and node.attr in POSIX_SIGNALS:
            return f"signal.{node.attr}"
    if isinstance(node, ast.Import | ast.ImportFrom):
        names = [node.module or ""] if isinstance(node, ast.ImportFrom) else [a.name for a in node.names]
        found = [name for name in names if name.split(".")[0] in POSIX_MODULES]
        if found and not getattr(node, "level", 0):
            return f"import {found[0]}"
    if isinstance(node, ast.Constant) and isinstance(node.value, str) and node.value.startswith("/tmp"):
        return f"hard-coded {node.value!r}"
    return None


def findings(tree: ast.AST) -> list[tuple[int, str]]:
    """Each POSIX-only use in ``tree`` not behind an OS check: (line, what)."""
    found = []

    def visit(node: ast.AST, guarded: bool):
        if not guarded and (what := posix_only(node)) is not None:
            found.append((node.lineno, what))
        if isinstance(node, ast.If | ast.IfExp) and is_os_check(node.test):
            for child in ast.iter_child_nodes(node):
                visit(child, True)
            return
        for field in ("body", "orelse", "finalbody", "handlers"):
            block = getattr(node, field, None)
            if isinstance(block, list) and block and isinstance(block[0], ast.stmt | ast.excepthandler):
                behind = guarded
                for statement in block:
                    visit(statement, behind)
                    # after `if <os check>: ... return`, the rest of the block runs on the other systems only
                    behind = behind or (isinstance(statement, ast.If) and is_os_check(statement.test)
                                        and returns(statement.body))
        for name, value in ast.iter_fields(node):
            if name in ("body", "orelse", "finalbody", "handlers") and isinstance(value, list) and value and \
                    isinstance(value[0], ast.stmt | ast.excepthandler):
                continue
            for child in value if isinstance(value, list) else [value]:
                if isinstance(child, ast.AST):
                    visit(child, guarded)

    visit(tree, False)
    return sorted(found)


def test_no_posix_only_call_outside_an_os_check():
    found = [f"{path.relative_to(PACKAGE.parent)}:{line}: {what}" for path in sorted(PACKAGE.rglob("*.py"))
             for line, what in findings(ast.parse(path.read_text()))]
    assert found == []


@pytest.mark.parametrize(("source", "expected"), [
    ("import os\nos.kill(pid, 9)\n", [(2, "os.kill")]),
    ("import os\nif os.fork() == 0:\n    pass\n", [(2, "os.fork")]),
    ("import fcntl\n", [(1, "import fcntl")]),
    ("import signal\nx = signal.SIGKILL\n", [(2, "signal.SIGKILL")]),
    ("folder = '/tmp/vdm'\n", [(1, "hard-coded '/tmp/vdm'")]),
    ("import sys, os\nif sys.platform != 'win32':\n    os.kill(pid, 0)\n", []),
    ("import os\nx = {'a': 1} if os.name == 'nt' else os.getuid()\n", []),
    ("import sys, os\ndef alive(pid):\n    if sys.platform == 'win32':\n        return False\n"
     "    os.kill(pid, 0)\n", []),
    ("import sys, os\ndef alive(pid):\n    if sys.platform == 'win32':\n        pass\n    os.kill(pid, 0)\n",
     [(5, "os.kill")]),
    ("import signal\nsignal.signal(signal.SIGTERM, handler)\n", []),  # Windows has SIGTERM and SIGINT
])
def test_the_scan_finds_what_windows_lacks(source, expected):
    """The scan itself, on small sources: each kind found, each kind of OS check honoured."""
    assert findings(ast.parse(source)) == expected
