"""vegbake: bake generator trees into game-ready glTF with GPU wind and leaf translucency.

Pipeline (one direction of data)::

    load -> segment -> hierarchy -> wind -> bakes (AO, HL2) -> export

Each stage is a pure function ``stage(tree, options) -> tree`` over the
:class:`vegbake.tree.Tree` document.
"""

__version__ = "0.1.0"

__all__ = ["__version__"]
