"""Compare the pipeline's segmentation, hierarchy and leaf binding with an example's truth."""

from __future__ import annotations

import numpy as np


def compare(tree, truth) -> dict:
    """Map segmented branches to true ones by their faces and count disagreements.

    Returns
    -------
    dict
        ``impure`` (branches whose faces come from several true branches), ``unmatched``
        (true branches with no or several segmented ones), ``parent``, ``level`` and
        ``continuation`` mismatch counts, ``leaf`` (leaves bound to the wrong branch),
        ``n_true``/``n_found``.
    """
    tb = truth["branches"]
    starts = np.array([b["face_start"] for b in tb])
    face_truth = np.searchsorted(starts, np.arange(tree.trunk.n_faces), side="right") - 1
    br = tree.branches
    face_found = br.vertex_branch[tree.trunk.faces[:, 0]]
    n = br.n_branches
    found_to_true = np.full(n, -1)
    impure = 0
    for c in range(n):
        t = np.unique(face_truth[face_found == c])
        impure += len(t) != 1
        found_to_true[c] = t[0]
    counts = np.bincount(found_to_true, minlength=len(tb))
    unmatched = int((counts != 1).sum())
    true_parent = np.array([b["parent"] for b in tb])
    true_level = np.array([b["level"] for b in tb])
    true_cont = np.array([b["continuation"] for b in tb])
    mapped_parent = np.where(br.parent >= 0, found_to_true[np.maximum(br.parent, 0)], -1)
    res = {
        "n_true": len(tb), "n_found": n, "impure": int(impure), "unmatched": unmatched,
        "parent": int((mapped_parent != true_parent[found_to_true]).sum()),
        "level": int((br.level != true_level[found_to_true]).sum()),
        "continuation": int((br.continuation != true_cont[found_to_true]).sum()),
    }
    if tree.leaves is not None and tree.wind is not None and truth.get("leaves"):
        tl = truth["leaves"]
        lstarts = np.array([lf["face_start"] for lf in tl])
        lface_truth = np.searchsorted(lstarts, np.arange(tree.leaves.n_faces), side="right") - 1
        leaf_of_face = tree.wind.leaf_of_vertex[tree.leaves.faces[:, 0]]
        true_leaf_branch = np.array([lf["branch"] for lf in tl])
        found_leaf_branch = found_to_true[tree.wind.leaf_branch[leaf_of_face]]
        res["leaf"] = int((found_leaf_branch != true_leaf_branch[lface_truth]).sum())
        res["n_leaves"] = len(tl)
    return res
