"""The package's layout: no module imports another that imports it back, no part (a top-level
module or a first-level subpackage) imports one that imports it back, and no part imports one of
a layer above its own; function-level imports included (scripts/import_circles.py)."""
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))

from import_circles import circles, package_circles, package_upward, sources


def test_circles_are_found_where_there_are_some():
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}, "e": set()}
    assert circles(graph) == [["a", "b", "c"]]


def test_the_package_has_no_import_circle_and_no_import_up_a_layer():
    assert package_circles() == []
    assert package_upward() == []


def test_an_import_up_a_layer_or_round_in_a_circle_is_found():
    """config (the core) importing a stage, even inside a function, runs up the layers; a core
    module importing a stage's module that imports it closes a circle of parts."""
    texts = sources(None)
    up = dict(texts, **{"vdm_mitsuba.config": texts["vdm_mitsuba.config"]
                        + "\n\ndef _late():\n    from .fitting import pick\n"})
    assert ("vdm_mitsuba.config", "vdm_mitsuba.fitting.pick") in package_upward(texts=up)
    assert any({"config", "fitting"} <= set(group) for group in package_circles(texts=up))
    assert package_upward(texts=texts) == [] and package_circles(texts=texts) == []


def test_no_module_of_the_package_is_named_as_one_of_its_public_names():
    """Importing vdm_mitsuba.X sets the package's attribute X to the module, which would hide a
    public X served by the package's __getattr__ (vm.evaluate was the module after the first import)."""
    import pkgutil

    import vdm_mitsuba as vm

    modules = {info.name for info in pkgutil.iter_modules(vm.__path__)}
    assert modules & set(vm.__all__) == set()
    import vdm_mitsuba.evaluation  # the module of vm.evaluate, imported: the function stays

    assert callable(vm.evaluate) and vm.evaluate.__module__ == "vdm_mitsuba.evaluation"
