"""How a fit goes: a mesh whose UVs cover [0, 1]^2 without folding is baked exactly
(vdm_mitsuba.fitting.bake); a sculpted plane without such UVs is baked as exactly through a computed
map (vdm_mitsuba.fitting.mapping); anything else is optimised (vdm_mitsuba.fitting.match)."""
import dataclasses
from typing import NamedTuple

import numpy as np

from ..config import RunConfig
from ..meshes import weld
from ..vdm import zero_border
from ..wording import Words, hint, named
from .bake import UVError, bake
from .frame import border_vertices
from .mapping import disk_problem, harmonic_uvs, worst_stretch
from .targets import DISPLACED, Target


class Route(NamedTuple):
    """How a fit goes: its config with fit.method (and a mesh's up axis) resolved, the baked VDM
    (None for the optimisation), a line saying which route and why, and the worst stretch of the
    map a bake sampled the mesh through (vdm_mitsuba.fitting.mapping.worst_stretch; None when optimised)."""

    config: RunConfig
    vdm: np.ndarray | None
    note: Words
    stretch: float | None


def choose_route(config: RunConfig, target: Target) -> Route:
    """The route of a fit of ``target``, the first that applies: the mesh's own UVs when they allow
    an exact bake ('bake'); a computed map of a sculpted plane, baked as exactly ('parameterise',
    vdm_mitsuba.fitting.mapping); the optimisation. ``fit.method`` other than 'auto' forces its
    route; a bake route forced on a mesh that does not allow it raises UVError with the reason."""
    fit = config.fit
    if target.frame is not None and fit.mesh_frame == "auto":  # recorded, so --config reads it alike
        config = dataclasses.replace(config, fit=dataclasses.replace(fit, up_axis=target.frame.up))
    if fit.method == "optimise":
        return Route(with_method(config, "optimise"), None, Words("optimised (", hint("method", "optimise"), ")"),
                     None)
    reasons = []
    for method, mapped in (("bake", own_map), ("parameterise", computed_map)):
        if fit.method not in ("auto", method):
            continue
        try:
            vertices, faces, uvs = mapped(target)
            vdm = zero_border(bake(vertices, faces, uvs, config.grid.resolution, cover=method == "bake"))
            if method == "bake":
                check_uv_border(target)
            why = reasons[0] if reasons else Words(hint("method", "parameterise"))
            note = (Words("baked from the mesh's UVs (exact)") if method == "bake" else
                    Words("baked through a computed parameterisation (exact; ", why, ")"))
            return Route(with_method(config, method), vdm, note, worst_stretch(vertices, faces, uvs))
        except UVError as err:
            if fit.method == method:
                raise UVError(Words(named("method", method), f": {fit.target or 'the target'}: {err}")) from None
            reasons.append(str(err))
    why = "; ".join(dict.fromkeys(reasons))
    return Route(with_method(config, "optimise"), None, Words(f"optimised: no exact bake, {why}"), None)


NOT_A_MESH = "the target is a VDM image, not a mesh with UVs"


def own_map(target: Target) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The mesh and its own UVs; raises UVError when it has none."""
    if target.frame is None:
        raise UVError(NOT_A_MESH)
    if target.uvs is None:
        raise UVError("the mesh has no UVs")
    return target.vertices, target.faces, target.uvs


def check_uv_border(target: Target) -> None:
    """Raises UVError when the UVs put the mesh's border elsewhere than where it lies: UVs of
    another plane, or flipped, would bake a brush displaced by the difference."""
    _, faces, welded = weld(target.vertices, target.faces)
    border = np.isin(welded, border_vertices(faces))  # the mesh's own border, not a seam VTK opened
    if border.any():
        off = float(np.abs(target.vertices[border, :2] - (2 * target.uvs[border] - 1)).max())
        if off > DISPLACED:
            raise UVError(f"the UVs put the mesh's border up to {off:.3g} radii from where it lies")


def computed_map(target: Target) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The welded mesh and its computed UVs (vdm_mitsuba.fitting.mapping); raises UVError with the
    reason when the mesh is not a sculpted plane."""
    if target.frame is None:
        raise UVError(NOT_A_MESH)
    vertices, faces, welded = weld(target.vertices, target.faces)
    problem = disk_problem(vertices, faces)
    if problem is not None:
        raise UVError(problem)
    return vertices, faces, harmonic_uvs(vertices, faces, welded[target.edges])


def with_method(config: RunConfig, method: str) -> RunConfig:
    """``config`` with its fit's route set to ``method``."""
    return dataclasses.replace(config, fit=dataclasses.replace(config.fit, method=method))
