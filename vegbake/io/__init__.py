"""Reading and writing tree files.

``load``: OBJ, glTF/GLB and PLY -> :class:`~vegbake.tree.Tree` (:func:`load_tree`).
"""

from .load import LoadOptions, load_tree

__all__ = ["LoadOptions", "load_tree"]
