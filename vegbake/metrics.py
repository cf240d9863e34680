"""Accuracy metrics of the hierarchy and the wind: against a generator's truth, and without one.

Against the truth (:class:`GroundTruth`, the generator's own bookkeeping, never vegbake's
choices):

* :func:`hierarchy_scores`: the parent and the level of every *logical* branch (a
  continuation chain is one logical branch; a continuation that vegbake welds into its parent
  is fine);
* :func:`leaf_scores`: the logical branch each leaf is bound to;
* :func:`true_tear_gaps`: in the numpy wind oracle, how far each child's base ring leaves the
  point of its *true* parent it grows from, as a fraction of the tree height;
* :func:`true_stretch`: the animated length of each branch's ring-centre polyline against its
  rest length.

The functions live in :mod:`vegbake.metrics_truth` (against a truth),
:mod:`vegbake.metrics_check` (without one) and :mod:`vegbake.metrics_oracle` (the sampled
oracle); this module gathers them.

Without a truth (``vegbake check``): :func:`own_tear_gaps` measures each child's base ring
against the parent vegbake chose, :func:`skeleton_stretch` the animated skeleton lengths, and
:func:`edge_change` the length change of every trunk edge (the mesh itself: a torn weld, a
vertex left behind by its neighbours).

All displacements come from :func:`vegbake.wind.animate.branch_displacement` (the oracle the
shaders are tested against).
"""

from __future__ import annotations

from .metrics_check import (_chain_tables, _group_means, _surface_groups, edge_change,
                            junction_gaps_by_kind, own_tear_gaps, skeleton_stretch,
                            surface_displacement, surface_stretch, trunk_edges, weld_gaps)
from .metrics_oracle import CHECK_TIMES, _displace, _polyline_length, oracle_params
from .metrics_truth import (GroundTruth, _ring_means, _ring_table, hierarchy_scores,
                            leaf_scores, logical_branches, match_branches, true_chain_stretch,
                            true_chains, true_stretch, true_tear_gaps)

__all__ = ["GroundTruth", "logical_branches", "match_branches", "hierarchy_scores",
           "leaf_scores", "true_tear_gaps", "true_stretch", "true_chains",
           "true_chain_stretch", "own_tear_gaps", "skeleton_stretch", "surface_displacement",
           "surface_stretch", "oracle_params", "edge_change", "weld_gaps", "trunk_edges",
           "junction_gaps_by_kind", "CHECK_TIMES"]

# private helpers other modules (metrics_weld, the benches) use
_SHARED = (_displace, _polyline_length, _ring_means, _ring_table, _chain_tables, _group_means,
           _surface_groups)

