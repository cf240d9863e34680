"""Reading and writing tree files.

``load``: OBJ, glTF/GLB and PLY -> :class:`~vegbake.tree.Tree` (:func:`load_tree`), with the
readers ``obj``, ``gltf_read`` and ``ply``, and ``mesh`` (object selection, vertex building).
``gltf_data``: the glTF 2.0 decoder (buffers, accessors, sparse, normalized, meshopt, scene
graph) shared with the viewer.  ``source``: safe file reading.  ``files``: atomic writes.
"""

from .load import LoadOptions, load_tree

__all__ = ["LoadOptions", "load_tree"]
