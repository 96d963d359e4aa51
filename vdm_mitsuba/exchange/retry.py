"""A file replaced where Windows refuses at first: it will not replace a file another process has
open (a reader of a status file or a brush), and says PermissionError until that reader lets go.
Standard library only: the Blender add-on carries it too (blender/extension.py SHARED)."""
import os
import sys
import time


def replace(source, target, tries: int = 20, wait: float = 0.05) -> None:
    """``os.replace(source, target)``, tried again for about a second on Windows while it raises
    PermissionError; elsewhere that error, like any other, is raised at once."""
    for attempt in range(tries):
        try:
            return os.replace(source, target)
        except PermissionError:
            if sys.platform != "win32" or attempt == tries - 1:
                raise
            time.sleep(wait)
