"""vegbake: bake generator trees into game-ready glTF with GPU wind and leaf translucency.

Pipeline (one direction of data)::

    load -> segment -> hierarchy -> wind -> bakes (AO, HL2) -> export

Each stage is a pure function ``stage(tree, options) -> tree`` over the
:class:`vegbake.tree.Tree` document.  The public API (:mod:`vegbake.api`, docs/api.md)::

    import vegbake
    vegbake.build("tree.obj", "tree.glb")                      # what `vegbake build` does
    tree = vegbake.bake_tree(vegbake.load("tree.obj"))          # or stage by stage
    vegbake.save(vegbake.make_lods(tree, vegbake.LodOptions(levels=3)), "tree.glb")

The API is imported on first use, so ``import vegbake`` stays light.
"""

__version__ = "0.1.0"

_API = ("load", "bake_tree", "make_lods", "save", "build", "Tree", "Context", "BuildJob", "LoadOptions",
        "HierarchyOptions", "WindOptions", "BakeOptions", "LodOptions")

__all__ = ["__version__", *_API]


def __getattr__(name):
    if name in _API:
        from . import api

        return getattr(api, name)
    raise AttributeError(f"module 'vegbake' has no attribute {name!r}")


def __dir__():
    return sorted(__all__)
