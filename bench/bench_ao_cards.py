"""Fewer AO points on leaf cards? How much the AO varies across a card against the bake's noise.

On the tree the default `paper` build bakes (12 322 four-vertex leaf cards, 10-14 cm long), for
``--cards`` random cards, both sides of each corner: a 4096-ray reference (the product leaf
model, the lattice) and the default bake's estimate (206 rays, the roulette, as the pilot picks
for `paper`).  Printed, as RMS over corners, sides and channels:

* the bake's own noise (estimate against reference);
* the error of one estimate per card (every corner given the card's mean of the reference: the
  floor of any per-card sharing, however many rays it casts);
* the error of one estimate per pair of corners, for each of the three ways to pair a quad's
  corners (the floor of per-pair sharing), with the pairs' mean distance;
* the error at two corners guessed as the mean of the other two (exact), the best of the six
  choices (the floor of casting half the corners and interpolating the rest).

Sharing pays only where these floors are well under the noise it would save.  Run:
python bench/bench_ao_cards.py [--cards N]; writes bench/ao_cards.json.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
from pathlib import Path

import numpy as np
import scipy.sparse
from scipy.sparse.csgraph import connected_components

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from vegbake.bake import ao  # noqa: E402
from vegbake.bake.ao.points import unit  # noqa: E402

from bench_ao_bounce import paper_tree  # noqa: E402

REFERENCE_RAYS = 4096
BAKE_RAYS = 206


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cards", type=int, default=400)
    ap.add_argument("--json", default=str(Path(__file__).resolve().parent / "ao_cards.json"))
    args = ap.parse_args(argv)
    out: dict = {"load_average_before": os.getloadavg()}
    with tempfile.TemporaryDirectory() as tmp:
        tree, kw = paper_tree(Path(tmp))
    leaves = tree.leaves
    max_distance, bias = ao.ray_lengths(tree.trunk, leaves, ao.AOOptions())
    faces = np.asarray(leaves.faces).reshape(-1, 3)
    n = leaves.n_vertices
    graph = scipy.sparse.coo_matrix((np.ones(2 * len(faces)), (np.r_[faces[:, 0], faces[:, 0]],
                                                                np.r_[faces[:, 1], faces[:, 2]])), shape=(n, n))
    k, label = connected_components(graph, directed=False)
    size = np.bincount(label)
    quads = np.flatnonzero(size == 4)
    cards = np.random.default_rng(0).choice(quads, min(args.cards, len(quads)), replace=False)
    order = np.argsort(label, kind="stable")
    start = np.r_[0, np.cumsum(size)][:-1]
    verts = np.concatenate([order[start[c]:start[c] + 4] for c in cards])  # each card's corners in vertex order
    pos = np.asarray(leaves.positions, np.float64)
    nrm = unit(np.asarray(leaves.normals, np.float64)[verts])[0]
    origins = np.concatenate([pos[verts] + bias * nrm, pos[verts] - bias * nrm])
    axes = np.concatenate([nrm, -nrm])
    scene = ao.build_scene(tree.trunk, leaves)
    transmit = ao.leaf_hit_transmittance(kw.get("leaf_transmittance", ao.DEFAULT_LEAF_TRANSMITTANCE),
                                         kw.get("leaf_color", ao.DEFAULT_LEAF_COLOR))
    common = dict(sampling="lattice", max_distance=max_distance, bias=bias, transmit=transmit)
    ref = ao.accessibility(scene, origins, axes, rays=REFERENCE_RAYS, rng=np.random.default_rng(1), mode="product",
                           min_throughput=0.0, **common)[0].reshape(2, len(cards), 4, 3)
    est = ao.accessibility(scene, origins, axes, rays=BAKE_RAYS, rng=np.random.default_rng(2), mode="stochastic",
                           **common)[0].reshape(2, len(cards), 4, 3)
    rms = lambda x: float(np.sqrt(np.mean(np.square(x))))  # noqa: E731
    corners = pos[verts].reshape(len(cards), 4, 3)
    out.update({"cards": int(len(cards)), "quads": int(len(quads)), "components": int(k),
                "card_length_m_median": float(np.median(np.ptp(corners, axis=1).max(axis=1))),
                "noise_rms": rms(est - ref), "per_card_rms": rms(ref - ref.mean(axis=2, keepdims=True)),
                "card_range_median": float(np.median(ref.max(axis=2) - ref.min(axis=2))), "pairs": []})
    for pairs in (((0, 1), (2, 3)), ((0, 2), (1, 3)), ((0, 3), (1, 2))):
        dev = [ref[:, :, i] - 0.5 * (ref[:, :, i] + ref[:, :, j]) for a, b in pairs for i, j in ((a, b), (b, a))]
        dist = float(np.mean([np.linalg.norm(corners[:, a] - corners[:, b], axis=1) for a, b in pairs]))
        out["pairs"].append({"pairs": pairs, "rms": rms(dev), "distance_m": dist})
    out["interpolated"] = []
    for cast, guess in (((0, 1), (2, 3)), ((0, 2), (1, 3)), ((0, 3), (1, 2)), ((2, 3), (0, 1)), ((1, 3), (0, 2)),
                        ((1, 2), (0, 3))):
        mid = 0.5 * (ref[:, :, cast[0]] + ref[:, :, cast[1]])
        out["interpolated"].append({"cast": cast, "guessed": guess,
                                    "rms": rms([ref[:, :, g] - mid for g in guess])})
    out["load_average_after"] = os.getloadavg()
    Path(args.json).write_text(json.dumps(out, indent=1) + "\n")
    print(f"`paper`: {out['cards']} of {out['quads']} four-corner cards (median length "
          f"{100 * out['card_length_m_median']:.1f} cm), both sides; load {out['load_average_before'][0]:.1f} -> "
          f"{out['load_average_after'][0]:.1f}")
    print(f"| estimate | RMS against {REFERENCE_RAYS} rays |")
    print("|---|---|")
    print(f"| each corner, {BAKE_RAYS} rays (the bake's noise) | {100 * out['noise_rms']:.2f} % |")
    print(f"| one per card, exact (the floor of per-card sharing) | {100 * out['per_card_rms']:.2f} % |")
    for p in out["pairs"]:
        print(f"| one per pair {p['pairs']}, exact ({100 * p['distance_m']:.1f} cm apart) | {100 * p['rms']:.2f} % |")
    best = min(out["interpolated"], key=lambda r: r["rms"])
    print(f"| two corners cast, the other two their mean, exact (best pairing: cast {best['cast']}) | "
          f"{100 * best['rms']:.2f} % at the guessed corners |")
    print(f"\nMedian range of the reference AO over a card's corners: {100 * out['card_range_median']:.1f} %.")


if __name__ == "__main__":
    main()
