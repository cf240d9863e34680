"""One builder of the LOD tests' trees (test_lod.py; conftest's impostor fixtures)."""

from __future__ import annotations

from vegbake.bake.stages import BakeOptions
from vegbake.cli.build import build_tree, export_tree
from vegbake.examples import write_example
from vegbake.lod import LodOptions
from vegbake.pipeline import Context

#: No AO, no HL2 maps, no bark texture: the LOD mechanics only.
NO_BAKES = BakeOptions(ao=False, hl2=False, bark_size=0)


def build_lod(tmp_path, preset, levels=4, bake=NO_BAKES, **lod):
    """``(tree, glb)``: ``preset`` (seed 0) written to ``tmp_path`` and built with ``levels``
    LOD levels (``lod``: further LodOptions; the halving chain unless ``method`` is given)."""
    tmp_path.mkdir(parents=True, exist_ok=True)
    obj = tmp_path / f"{preset}.obj"
    write_example(obj, preset=preset, seed=0)
    lod.setdefault("method", "halving")     # the mechanics; the default chain: test_lod_chain.py
    tree = build_tree(obj, bake=bake, lod=LodOptions(levels=levels, **lod),
                      ctx=Context(verbosity=0))
    out = tmp_path / f"{preset}.glb"
    export_tree(tree, out, "glb", Context(verbosity=0))
    return tree, out
