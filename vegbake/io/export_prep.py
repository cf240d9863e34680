"""The export's work that does not read the AO, made while the AO casts (vegbake/run.py);
kept in an :class:`~vegbake.io.export_memo.ExportMemo` for the export to reuse."""

from __future__ import annotations

from .export_memo import ExportMemo, memoized, png, using
from .gltf_accessors import _mesh_tangents, branch_texture
from .gltf_builder import _Builder
from .gltf_write import _max_displacement, _needs_tangents
from .images import png_cache
from .materials import bark_material, leaf_material

__all__ = ["prepare_export"]


def prepare_export(tree, cache=None) -> ExportMemo:
    """The export's work that does not depend on the AO, for ``tree`` after bark: the
    tangents, the procedural bark and leaf materials' PNGs, the branch table's and noise's PNGs and
    the wind's displacement bound, made by the export's own functions.

    Any failure is left to the export, which raises it in its own place (the memo then
    simply holds less)."""
    memo = ExportMemo()
    try:
        with using(memo), png_cache(cache):
            kept = tuple(tree.materials)
            bark_mats = [i for i, m in enumerate(kept) if m.kind == "bark"]
            if _needs_tangents(tree, kept, bark_mats):
                _mesh_tangents(tree.trunk)
            if not bark_mats:  # the procedural bark material
                bark_material(tree, _Builder())
            leaves = tree.leaves
            has_leaves = bool(leaves is not None and leaves.n_faces)
            if has_leaves:
                _mesh_tangents(leaves)
                if not any(m.kind == "leaves" for m in kept):  # the procedural leaf material
                    leaf_material(tree, _Builder())
            wd = tree.wind
            if wd is not None:
                png(memoized(branch_texture, wd.table)[0])
                png(wd.noise)
                _max_displacement(tree, has_leaves)
    except Exception:  # noqa: BLE001 - the export raises it where it belongs
        pass
    return memo
