"""The package's layout: no module imports another that imports it back, function-level imports
included (scripts/import_circles.py)."""
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))

from import_circles import circles, package_circles


def test_circles_are_found_where_there_are_some():
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}, "e": set()}
    assert circles(graph) == [["a", "b", "c"]]


def test_the_package_has_no_import_circle():
    assert package_circles() == []


def test_no_module_of_the_package_is_named_as_one_of_its_public_names():
    """Importing vdm_mitsuba.X sets the package's attribute X to the module, which would hide a
    public X served by the package's __getattr__ (vm.evaluate was the module after the first import)."""
    import pkgutil

    import vdm_mitsuba as vm

    modules = {info.name for info in pkgutil.iter_modules(vm.__path__)}
    assert modules & set(vm.__all__) == set()
    import vdm_mitsuba.evaluation  # the module of vm.evaluate, imported: the function stays

    assert callable(vm.evaluate) and vm.evaluate.__module__ == "vdm_mitsuba.evaluation"
