"""The fit stage: a brush from a target, a VDM or a sculpted mesh (``vm.fit``), and from a region
of any sculpt (``vm.pick``).

    targets   the target read into brush space (a mesh through the frame its border shows: frame)
    routes    which way a fit goes: bake through the mesh's UVs (bake), through a computed map
              (mapping), or the optimisation of the grid against the target (match)
    pick      the inverse of stamp: the region, the host at rest (given, or estimated: host, the
              map onto it, and heights, the fill under the region), the frame, the bake
"""
