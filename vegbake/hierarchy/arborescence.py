"""The parent choice's solver: the minimum-cost arborescence of the contact graph.

Split out of :mod:`vegbake.hierarchy.parents` (issue #20: modules under ~500 lines), which
builds the edges and their costs and calls :func:`arborescence`.  Chu-Liu/Edmonds in numpy:
each branch takes its cheapest incoming edge; only where that closes a cycle is the cycle
contracted and the smaller graph solved the same way.
"""

from __future__ import annotations

import numpy as np

__all__ = ["arborescence", "edmonds", "cycles"]


def arborescence(n, par, child, cost, end, k, root_cost, root_end):
    """Minimum-cost arborescence over ``n`` branches hanging from a virtual root.

    Each branch first takes its cheapest incoming edge (the root edge included); when that
    makes no cycle it is the optimum, the common case; otherwise the cycles are contracted
    and the contracted graph solved the same way (Chu-Liu/Edmonds, numpy).

    Returns
    -------
    parent : (n,) int64
        -1 for a stem.
    base_end : (n,) int64
        End of the branch on the chosen edge.
    edge : (n,) int64
        Index ``k`` of the chosen edge, -1 for a stem.
    """
    all_par = np.concatenate([np.full(n, -1, np.int64), par])
    all_child = np.concatenate([np.arange(n), child])
    all_cost = np.concatenate([root_cost, cost])
    all_end = np.concatenate([root_end, end])
    all_k = np.concatenate([np.full(n, -1, np.int64), k])
    chosen = edmonds(n, all_par, all_child, all_cost)
    return all_par[chosen], all_end[chosen], all_k[chosen]


def cycles(parent):
    """Nodes on cycles of a parent-pointer graph (-1: the root): (c,) cycle id per node, -1 off."""
    n = len(parent)
    cyc = np.full(n, -1, np.int64)
    state = np.zeros(n, np.int8)  # 0 new, 1 on the current walk, 2 done
    ncyc = 0
    for start in range(n):  # every node is visited once over all walks
        if state[start]:
            continue
        walk = []
        v = start
        while v >= 0 and state[v] == 0:
            state[v] = 1
            walk.append(v)
            v = parent[v]
        if v >= 0 and state[v] == 1:  # closed a cycle on this walk
            i = walk.index(v)
            cyc[walk[i:]] = ncyc
            ncyc += 1
        state[walk] = 2
    return cyc, ncyc


def edmonds(n, par, child, cost):
    """Chu-Liu/Edmonds minimum arborescence of nodes ``0..n-1`` hanging from a root (-1).

    ``par``, ``child``, ``cost``: (e,) edges (``par`` -1 for the root).  Every node must have
    an incoming edge.  Returns (n,) the chosen edge index of each node.
    """
    order = np.lexsort((par, cost, child))
    first = np.r_[True, child[order][1:] != child[order][:-1]]
    best = np.full(n, -1, np.int64)
    best[child[order][first]] = order[first]
    cyc, ncyc = cycles(np.where(best >= 0, par[best], -1))
    if ncyc == 0:
        return best
    # contract each cycle into one node; an edge entering a cycle costs what it saves
    free = np.nonzero(cyc < 0)[0]
    new_id = np.empty(n, np.int64)
    new_id[free] = np.arange(len(free))
    new_id[cyc >= 0] = len(free) + cyc[cyc >= 0]
    m = len(free) + ncyc
    u = np.where(par >= 0, new_id[np.maximum(par, 0)], -1)
    v = new_id[child]
    keep = u != v
    adj = cost - np.where(cyc[child] >= 0, cost[best[child]], 0.0)
    idx = np.nonzero(keep)[0]
    sub = edmonds(m, u[idx], v[idx], adj[idx])
    out = best.copy()
    for e in idx[sub]:  # the chosen entering edge of every (super)node
        c = child[e]
        out[c] = e  # in a cycle: this node takes the entering edge, the rest keep theirs
    return out
