"""A command that needs an extra says which in one line (exit 2) where its modules are not
installed. The interpreter here has every extra, so the subprocess hides the text guidance's
modules from the import system (a path finder that does not see them); scripts/core_install.sh
checks the same in a real `pip install .` venv."""
import subprocess
import sys

import pytest

from vdm_mitsuba.cli import NEEDS, build_parser, command_parsers
from vdm_mitsuba.extras import EXTRAS

HIDE = '''
import sys
from importlib.machinery import PathFinder

HIDDEN = set(sys.argv.pop(1).split(","))

class NotInstalled(PathFinder):
    @classmethod
    def find_spec(cls, name, path=None, target=None):
        return None if name.split(".")[0] in HIDDEN else PathFinder.find_spec(name, path, target)

sys.meta_path[sys.meta_path.index(PathFinder)] = NotInstalled
from vdm_mitsuba.cli import main
sys.exit(main(sys.argv[1:]))
'''


@pytest.mark.parametrize(("argv", "extra"), [(["generate", "A horn", "--out", "horn.exr"], "text"),
                                             (["prompt-weights", "A horn++"], "text"),
                                             (["eval", "brush.exr"], "text"),
                                             (["studio"], "studio"),
                                             (["batch", "prompts.txt", "--out", "b", "--ray", "auto"], "ray")])
def test_a_command_without_its_extra_names_it_in_one_line(tmp_path, argv, extra):
    hidden = ",".join(EXTRAS[extra][1])
    done = subprocess.run([sys.executable, "-c", HIDE, hidden, *argv], capture_output=True, text=True, cwd=tmp_path,
                          timeout=120)
    command = argv[0]
    assert done.returncode == 2, done.stderr
    assert done.stderr.count("\n") == 1 and done.stdout == "", done.stderr
    assert done.stderr.startswith(f"vdm-mitsuba {command}: error: {command} needs "), done.stderr
    assert done.stderr.rstrip().endswith(f'pip install "vdm-mitsuba[{extra}]"'), done.stderr
    assert list(tmp_path.iterdir()) == []


def test_the_core_commands_need_no_extra(tmp_path):
    """fit, pick, stamp, export, preview, eval --no-clip and the Blender commands run without the
    text guidance, the studio or Ray: here fit with all three hidden."""
    hidden = ",".join(name for _, modules in EXTRAS.values() for name in modules)
    from pathlib import Path

    ear = Path(__file__).resolve().parents[1] / "scenes" / "ear.ply"
    done = subprocess.run([sys.executable, "-c", HIDE, hidden, "fit", str(ear), "--out", "ear.exr", "--resolution",
                           "32", "--quiet"], capture_output=True, text=True, cwd=tmp_path, timeout=300)
    assert done.returncode == 0, done.stderr
    assert (tmp_path / "ear.exr").is_file()
    assert set(NEEDS) < set(command_parsers(build_parser()))  # each names a real command
