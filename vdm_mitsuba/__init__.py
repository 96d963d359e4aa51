"""vdm-mitsuba: vector displacement map (VDM) sculpting brushes, after Text2VDM (ICCV 2025).

    import vdm_mitsuba as vm
    brush = vm.generate("A horn++ of a deer", out="horn.exr", device="cuda")
    brush = vm.fit("sculpt.ply", out="sculpt.exr")
    brush = vm.pick("head.obj", at=(0, 1.6, 0.1), radius=0.05, out="ear.exr")
    vm.Brush.load("horn.exr").preview("horn.png")

The public names are listed in ``__all__`` (docs/api.md). Pipeline, one module per stage: vdm
(conventions) -> initial (shapes, masks) -> grid (mesh) -> render (Mitsuba normals) -> loss
terms (step, fit, guidance) -> sobolev + adam -> loop -> runs (the run folder) -> api; fitting
(targets, routes, bakes), blender (brush assets, the extension); files, export, preview, stamp and
evaluation for finished brushes.
"""
__version__ = "0.1.0"

# Imported on first use, so ``vdm-mitsuba --help`` and light scripts need not load torch or Mitsuba.
_PUBLIC = {
    "Brush": "brush", "Guide": "api", "load_guide": "api", "generate": "api", "fit": "api", "pick": "api",
    "harvest": "api",
    "evaluate": "evaluation", "RunConfig": "config", "run_options": "config", "InputError": "errors",
    "Interrupted": "errors", "check_run": "jobs.checks", "check_target": "jobs.stages",
    "initial_shape": "initial", "region_mask": "initial",
}
# No module is named as a public name: importing a submodule sets the package's attribute of its
# name, which would hide that name's __getattr__ from then on (tests/test_layout.py).
__all__ = sorted(_PUBLIC)


def __getattr__(name):
    if name in _PUBLIC:
        import importlib

        return getattr(importlib.import_module(f".{_PUBLIC[name]}", __name__), name)
    raise AttributeError(f"module 'vdm_mitsuba' has no attribute {name!r}")


def __dir__():
    return sorted(list(globals()) + __all__)
