"""Control variates on the AO's own rays: do direction-only terms with known means lower its error?

For each point the bake's rays (the shifted lattice, cosine-weighted, the roulette's stratified first
draw) are cast through the numpy path (``cast.trace``, one value per ray), and with them terms whose
cosine-weighted mean is known exactly: the ray direction's world Y, X and Z components (mean
``2/3 n``) and its cosine to the axis (mean ``2/3``).  The control-variate estimate is
``mean(V) - beta (mean(g) - E g)``, with ``beta`` either pooled per slot class (trunk, leaf fronts,
leaf backs) from an independent replicate, or each point's own regression on its rays.  RMS over a
fixed slot subset against the 4096-ray product reference (bench_ao.Bench), two replicates.

Run: python bench/bench_ao_cv.py [--trees paper oak_medium] [--rays 200] [--ref 1000]; writes
bench/ao_cv.json and prints the table.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent))

from bench_ao import Bench  # noqa: E402

from vegbake.bake.ao.cast import _roulette_base, _weight_table, trace  # noqa: E402
from vegbake.bake.ao.sampling import hemisphere_directions  # noqa: E402

TERMS = ("Y", "axis", "X", "Z")
SETS = {"Y": [0], "Y, axis": [0, 1], "all four": [0, 1, 2, 3]}


def _rms(e) -> float:
    return float(np.sqrt(np.mean(np.square(e))))


def replicate(b: Bench, rays: int, seed: int):
    """Per point: the plain estimate (p, 3), the terms' lattice errors (p, 4), per-ray values
    (p, r, 3) and terms (p, r, 4)."""
    o, a = b.origins[b.sub].astype(np.float32), b.axes[b.sub]
    table = _weight_table(b.transmit, "stochastic", 8)
    rng = np.random.default_rng(seed)
    d = hemisphere_directions(a, rays, "lattice", rng)
    rou = _roulette_base(rays)[None, :] + rng.random((len(o), 1))
    rou = (rou - np.floor(rou)).ravel()
    layers, _ = trace(b.scene, np.repeat(o, rays, axis=0), d, b.max_distance, b.bias, transmit=b.transmit,
                      mode="stochastic", rng=rng, roulette=rou)
    v = table[layers.astype(np.intp) + 1].reshape(len(o), rays, 3)
    d = d.reshape(len(o), rays, 3).astype(np.float64)
    an = a / np.linalg.norm(a, axis=1, keepdims=True)
    g = np.stack([d[..., 1], (d * an[:, None, :]).sum(-1), d[..., 0], d[..., 2]], -1)
    mean_g = np.stack([2 / 3 * an[:, 1], np.full(len(o), 2 / 3), 2 / 3 * an[:, 0], 2 / 3 * an[:, 2]], -1)
    return v.mean(1), g.mean(1) - mean_g, v, g


def run_tree(name: str, rays: int, n_ref: int) -> dict:
    b = Bench(name, n_ref)
    reps = [replicate(b, rays, 11), replicate(b, rays, 12)]
    errs = [r[0] - b.ref for r in reps]
    n_t, n_l = b.trunk.n_vertices, b.leaves.n_vertices
    cls = np.where(b.sub < n_t, 0, np.where(b.sub < n_t + n_l, 1, 2))
    out = {"tree": name, "rays": rays, "reference_slots": n_ref, "plain": [_rms(e) for e in errs],
           "term_lattice_rms": {t: _rms(reps[0][1][:, k]) for k, t in enumerate(TERMS)}, "pooled": {}, "per_point": {}}
    for label, ks in SETS.items():
        pooled = []
        for i, j in ((0, 1), (1, 0)):  # beta from the other replicate
            e = errs[i].copy()
            for c in range(3):
                m = cls == c
                if not m.any():
                    continue
                beta, *_ = np.linalg.lstsq(reps[j][1][m][:, ks], errs[j][m], rcond=None)
                e[m] = errs[i][m] - reps[i][1][m][:, ks] @ beta
            pooled.append(_rms(e))
        own = []
        for (_, eg, rv, rg), e in zip(reps, errs):
            gc = rg[..., ks] - rg[..., ks].mean(1, keepdims=True)
            vc = rv - rv.mean(1, keepdims=True)
            beta = np.linalg.solve(np.einsum("pnk,pnl->pkl", gc, gc) + 1e-12 * np.eye(len(ks)),
                                   np.einsum("pnk,pnc->pkc", gc, vc))
            own.append(_rms(e - np.einsum("pk,pkc->pc", eg[:, ks], beta)))
        out["pooled"][label], out["per_point"][label] = pooled, own
    return out


def markdown(res: dict) -> str:
    la = res["load_average_before"][0], res["load_average_after"][0]
    rows = ["| tree | rays | plain RMS | terms' own lattice RMS (Y / axis / X / Z) | "
            + " | ".join(f"CV {k}: pooled / per point" for k in SETS) + " |",
            "|---|---|---|---|" + "---|" * len(SETS)]
    for t in res["trees"]:
        f = lambda xs: "/".join(f"{100 * x:.2f}" for x in xs)  # noqa: E731
        rows.append(f"| `{t['tree']}` | {t['rays']} | {f(t['plain'])} % | "
                    + " / ".join(f"{100 * t['term_lattice_rms'][k]:.2f}" for k in TERMS) + " % | "
                    + " | ".join(f"{f(t['pooled'][k])} / {f(t['per_point'][k])} %" for k in SETS) + " |")
    return "\n".join([
        f"`bench/bench_ao_cv.py` (`bench/ao_cv.json`; load average {la[0]:.1f} before, {la[1]:.1f} after: errors only). "
        f"{res['trees'][0]['reference_slots']} slots against the 4096-ray product reference, two replicates "
        "(each figure: replicate 1/2).", "", *rows, ""])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trees", nargs="+", default=["paper", "oak_medium"])
    ap.add_argument("--rays", type=int, nargs="+", default=[200, 48])
    ap.add_argument("--ref", type=int, default=1000)
    ap.add_argument("--json", default=str(HERE / "ao_cv.json"))
    args = ap.parse_args(argv)
    os.environ.setdefault("VEGBAKE_AO_BACKEND", "embreex")  # one value per ray: the numpy path
    res = {"load_average_before": os.getloadavg(), "trees": []}
    for name, rays in zip(args.trees, args.rays + args.rays[-1:] * len(args.trees)):
        res["trees"].append(run_tree(name, rays, args.ref))
    res["load_average_after"] = os.getloadavg()
    Path(args.json).write_text(json.dumps(res, indent=1) + "\n")
    print(markdown(res))
    return res


if __name__ == "__main__":
    main()
