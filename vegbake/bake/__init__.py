"""Lighting bakes: leaf translucency (multipole slab, PROSPECT-D optics, HL2 maps) and AO.

Submodules are imported where used (``vegbake.bake.leafset``, ``vegbake.bake.hl2``,
``vegbake.bake.multipole``, ``vegbake.bake.optics``, ``vegbake.bake.ao``).
"""
