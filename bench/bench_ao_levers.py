"""Fewer AO rays at equal error? Each lever of issue #25 measured against the 4096-ray reference.

On the `paper` build's tree (its own leaf transmittance and colour) and ez-tree's Oak Medium
(the default leaf transmittance), a random subset of the bake's points, one run:

* **uniform**: the default estimator (lattice, roulette) at 32-512 rays, several seeds: the
  RMS error against a 4096-ray product reference, and the rays a uniform bake needs for a
  given RMS (log-log interpolation);
* **adaptive, oracle**: per-point ray counts ``n_i ~ c_i ** (1 / (1 + 2 alpha))`` from each
  point's *measured* error constant ``c_i`` (half the seeds), evaluated on the other seeds:
  the most any reallocation can gain, before paying for a pilot;
* **adaptive, pilot**: what a bake can do: a 16-ray pilot per point sets its count from the
  sample variance (one pseudo-sample of variance 1/4), an independent batch is the estimate
  (no stopping-rule bias); its rays include the pilot's;
* **near-coincident points**: how many points remain if slots within r (same axis to 0.99)
  shared a point, r = 1e-4 ... 3e-3 of the diagonal;
* **leaf model**: the product (every layer) against the roulette at equal rays: RMS and CPU
  seconds per ray (one thread);
* **ray sharing between neighbours**: each of 600 points and its nearest same-side neighbour
  (axes within cos 0.95) cast the same 256 lattice directions (common random numbers,
  opaque leaves); the per-ray correlation ``rho`` of their visibility bounds what a control
  variate from the neighbour's rays can give, even with the neighbour's AO known exactly:
  ``1 / (1 - rho^2)`` (variance-weighted mean of ``rho^2``).

Gains are ``uniform rays for the same RMS / the lever's rays``: above 1 the lever saves rays.
Run: python bench/bench_ao_levers.py [--points N] [--trees paper,oak_medium]; writes
bench/ao_levers.json and prints the table.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

from vegbake.bake import ao  # noqa: E402

REFERENCE_RAYS = 4096
LEVELS = (32, 64, 128, 256, 512)
PILOT = 16


def log(msg):
    print(msg, file=sys.stderr, flush=True)


def load_tree(name: str, tmp: Path):
    """(trunk, leaves, transmit) of a lever tree."""
    if name == "paper":
        from bench_ao_speed import paper_tree

        _, tree, kw = paper_tree(tmp)
        return tree.trunk, tree.leaves, ao.leaf_hit_transmittance(
            kw.get("leaf_transmittance", ao.DEFAULT_LEAF_TRANSMITTANCE), kw.get("leaf_color", ao.DEFAULT_LEAF_COLOR))
    from bench_ao import eztree

    got = eztree("Oak Medium")
    if got is None:
        raise RuntimeError("ez-tree needs node and npm ci (package.json)")
    tree, _ = got
    return tree.trunk, tree.leaves, ao.leaf_hit_transmittance(ao.DEFAULT_LEAF_TRANSMITTANCE)


class Lab:
    """A tree's bake points, a subset of them and its reference."""

    def __init__(self, trunk, leaves, transmit, n_points: int, seed: int = 1):
        self.md, self.bias = ao.ray_lengths(trunk, leaves, ao.AOOptions())
        self.pts = ao.bake_points(trunk, leaves, self.bias, max_distance=self.md)
        self.transmit = transmit
        self.scene = ao.build_scene(trunk, leaves)
        rng = np.random.default_rng(seed)
        self.sub = np.sort(rng.choice(len(self.pts.origins), min(n_points, len(self.pts.origins)), replace=False))
        self.o, self.a = self.pts.origins[self.sub], self.pts.axes[self.sub]
        t0 = time.perf_counter()
        self.ref = self.cast(REFERENCE_RAYS, rng, mode="product")[0]
        log(f"reference: {len(self.sub)} points x {REFERENCE_RAYS} rays in {time.perf_counter() - t0:.1f} s")

    def cast(self, rays, rng, *, idx=None, mode="stochastic", threads=0):
        o, a = (self.o, self.a) if idx is None else (self.o[idx], self.a[idx])
        return ao.accessibility(self.scene, o, a, rays=int(rays), rng=rng, sampling="lattice",
                                max_distance=self.md, bias=self.bias, transmit=self.transmit, mode=mode,
                                threads=threads)

    def cast_counts(self, counts, rng):
        """Each point at its own ray count (grouped by count): values (P, 3)."""
        out = np.zeros((len(self.o), 3))
        for n in np.unique(counts):
            idx = np.flatnonzero(counts == n)
            out[idx] = self.cast(int(n), rng, idx=idx)[0]
        return out

    def sq_err(self, values):
        return ((values - self.ref) ** 2).mean(axis=1)


def uniform_rays_for(levels, rms, target):
    """Rays a uniform bake needs for ``target`` RMS (log-log interpolation of the measured curve)."""
    return float(np.exp(np.interp(-np.log(target), -np.log(np.asarray(rms)), np.log(np.asarray(levels)))))


def quantise(n, lo=8, hi=1024):
    """Ray counts on a half-octave ladder (few distinct lattices)."""
    k = np.round(2.0 * np.log2(np.clip(n, lo, hi)))
    return np.clip(np.round(2.0 ** (k / 2.0)), lo, hi).astype(np.int64)


def run_tree(name: str, lab: Lab, seeds: int) -> dict:
    L = np.array(LEVELS)
    err = np.zeros((seeds, len(L), len(lab.o)))
    for j, n in enumerate(L):
        for s in range(seeds):
            err[s, j] = lab.sq_err(lab.cast(n, np.random.default_rng(100 + s))[0])
    rms = np.sqrt(err.mean(axis=(0, 2)))
    alpha = float(-np.polyfit(np.log(L), np.log(rms), 1)[0])
    log(f"{name} uniform: " + ", ".join(f"{n}: {100 * r:.2f} %" for n, r in zip(L, rms)) + f" (alpha {alpha:.2f})")
    out = {"points": int(len(lab.pts.origins)), "subset": int(len(lab.o)), "alpha": alpha,
           "uniform": [{"rays": int(n), "rms": float(r)} for n, r in zip(L, rms)]}
    # each point's squared error at any n: log-log interpolation of its own measured curve
    half = seeds // 2
    test = err[half:].mean(axis=0).T  # (P, L)
    lm, ln = np.log(np.maximum(test, 1e-14)), np.log(L)

    def mse_at(n):
        x = np.log(np.clip(n, L[0], L[-1]))
        i = np.clip(np.searchsorted(ln, x) - 1, 0, len(L) - 2)
        f = (x - ln[i]) / (ln[i + 1] - ln[i])
        return np.exp(lm[np.arange(len(n)), i] * (1 - f) + lm[np.arange(len(n)), i + 1] * f)

    test_rms = np.sqrt(test.mean(axis=0))
    c = (err[:half] * (L[None, :, None] ** (2 * alpha))).mean(axis=(0, 1))  # per point, from the other seeds
    w = np.maximum(c, 1e-12) ** (1.0 / (1.0 + 2.0 * alpha))
    out["oracle"] = []
    for budget in (64, 128, 256):
        n = np.clip(budget * w / w.mean(), L[0], L[-1])
        r = float(np.sqrt(mse_at(n).mean()))
        u = uniform_rays_for(L, test_rms, r)
        out["oracle"].append({"mean_rays": float(n.mean()), "rms": r, "uniform_rays": u, "gain": u / float(n.mean())})
        log(f"{name} oracle: {n.mean():.0f} rays, {100 * r:.2f} %, uniform needs {u:.0f}: {u / n.mean():.2f}x")
    # the pilot a bake could run: PILOT rays, the sample variance, an independent estimate
    _, se, _, _ = lab.cast(PILOT, np.random.default_rng(7))
    var = np.maximum(se ** 2 * (PILOT + 1) * PILOT - 0.25, 0.0) / PILOT  # invert cast._stderr
    var = (PILOT * var + 0.25) / (PILOT + 1)
    w = var ** (1.0 / (1.0 + 2.0 * alpha))
    out["pilot"] = []
    for budget in (64, 128, 256):
        n = quantise(budget * w / w.mean())
        r = float(np.sqrt(np.mean([lab.sq_err(lab.cast_counts(n, np.random.default_rng(200 + s))).mean()
                                   for s in range(2)])))
        spent = float(n.mean()) + PILOT
        u = uniform_rays_for(L, rms, r)
        out["pilot"].append({"mean_rays": spent, "rms": r, "uniform_rays": u, "gain": u / spent})
        log(f"{name} pilot: {spent:.0f} rays (incl. {PILOT}), {100 * r:.2f} %, uniform needs {u:.0f}: {u / spent:.2f}x")
    # near-coincident slots
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    surf = lab.pts.origins - lab.bias * lab.pts.axes
    diag = lab.bias / ao.BIAS_FRACTION
    tree = cKDTree(surf)
    out["merge"] = []
    for f in (1e-4, 1e-3, 3e-3):
        pr = tree.query_pairs(r=f * diag, output_type="ndarray").reshape(-1, 2)
        pr = pr[(lab.pts.axes[pr[:, 0]] * lab.pts.axes[pr[:, 1]]).sum(axis=1) >= 0.99]
        k = connected_components(coo_matrix((np.ones(len(pr)), (pr[:, 0], pr[:, 1])), shape=(len(surf),) * 2),
                                 directed=False)[0]
        out["merge"].append({"radius_fraction": f, "radius_m": f * diag, "points_left": int(k),
                             "fraction_left": k / len(surf)})
    log(f"{name} merge: " + ", ".join(f"{m['radius_m'] * 1000:.1f} mm -> {100 * m['fraction_left']:.1f} %"
                                       for m in out["merge"]))
    # the leaf model at equal rays: RMS on the subset, CPU per ray on more points, one thread
    rng = np.random.default_rng(3)
    many = rng.choice(len(lab.pts.origins), min(20000, len(lab.pts.origins)), replace=False)
    out["leaf_model"] = []
    for mode in ("stochastic", "product"):
        r = float(np.sqrt(np.mean([lab.sq_err(lab.cast(128, np.random.default_rng(300 + s), mode=mode)[0]).mean()
                                   for s in range(2)])))
        c0 = time.process_time()
        ao.accessibility(lab.scene, lab.pts.origins[many], lab.pts.axes[many], rays=128, rng=rng, sampling="lattice",
                         max_distance=lab.md, bias=lab.bias, transmit=lab.transmit, mode=mode, threads=1)
        cpu = time.process_time() - c0
        out["leaf_model"].append({"mode": mode, "rays": 128, "rms": r, "cpu_us_per_ray": 1e6 * cpu / (128 * len(many))})
    out["sharing"] = neighbour_correlation(lab)
    log(f"{name} sharing: neighbours {1000 * out['sharing']['distance_m_median']:.0f} mm apart, rho median "
        f"{out['sharing']['rho_median']:.2f}, bound {out['sharing']['bound']:.2f}x")
    s, p = out["leaf_model"]
    # rays for the roulette's error with the product: (rms ratio) ** (1 / alpha); cost per ray ratio
    out["product_cost_at_equal_error"] = ((p["rms"] / s["rms"]) ** (1.0 / alpha)) * p["cpu_us_per_ray"] / s["cpu_us_per_ray"]
    log(f"{name} product / roulette at equal error: {out['product_cost_at_equal_error']:.2f}x the CPU")
    return out


def neighbour_correlation(lab: Lab, pairs: int = 600, rays: int = 256) -> dict:
    """Per-ray correlation of neighbouring points' visibility under common random numbers."""
    from scipy.spatial import cKDTree

    from vegbake.bake.ao.cast import trace
    from vegbake.bake.ao.sampling import cosine_hemisphere, fibonacci_lattice

    rng = np.random.default_rng(2)
    surf = lab.pts.origins - lab.bias * lab.pts.axes
    cand = rng.choice(len(surf), min(4 * pairs, len(surf)), replace=False)
    dist, nb = cKDTree(surf).query(surf[cand], k=12)
    found = []
    for c, row, dr in zip(cand, nb, dist):
        for j, dd in zip(row[1:], dr[1:]):
            if (lab.pts.axes[c] * lab.pts.axes[j]).sum() > 0.95 and dd > 2 * lab.bias:
                found.append((c, j, dd))
                break
        if len(found) == pairs:
            break
    i, j = (np.array([f[k] for f in found], int) for k in (0, 1))
    u = np.mod(fibonacci_lattice(rays)[None] + rng.random((len(i), 1, 2)), 1.0)

    def visible(idx):
        dirs = cosine_hemisphere(u, lab.pts.axes[idx]).reshape(-1, 3).astype(np.float32)
        o = np.repeat(lab.pts.origins[idx].astype(np.float32), rays, axis=0)
        layers, _ = trace(lab.scene, o, dirs, lab.md, lab.bias, transmit=np.zeros(3))
        return (layers >= 0).reshape(len(idx), rays).astype(float)

    a, b = visible(i), visible(j)
    cov = ((a - a.mean(1, keepdims=True)) * (b - b.mean(1, keepdims=True))).mean(1)
    ok = (a.var(1) > 0) & (b.var(1) > 0)
    rho = cov[ok] / np.sqrt(a.var(1)[ok] * b.var(1)[ok])
    w = a.var(1)[ok]
    r2 = float(np.sum(w * rho ** 2) / np.sum(w))
    return {"pairs": int(len(i)), "distance_m_median": float(np.median([f[2] for f in found])),
            "rho_median": float(np.median(rho)), "rho2_weighted": r2, "bound": 1.0 / (1.0 - r2)}


def markdown(d) -> str:
    lines = [f"`bench/bench_ao_levers.py` (`bench/ao_levers.json`), one run, load average "
             f"{d['load_average_before'][0]:.1f} before, {d['load_average_after'][0]:.1f} after. RMS over RGB and "
             f"a random subset of the bake's points against a {REFERENCE_RAYS}-ray product reference; "
             "gain = rays a uniform bake needs for the same RMS / the lever's rays (above 1 saves rays).", "",
             "| tree | points | uniform RMS at 64 / 128 / 256 rays | adaptive, oracle: gain at 64 / 128 / 256 | "
             f"adaptive, {PILOT}-ray pilot: gain (incl. pilot) | points left merging slots within 1e-4 / 1e-3 / "
             "3e-3 of the diagonal | product vs roulette: CPU at equal error | ray sharing: neighbours apart, rho, "
             "bound |",
             "|---|---|---|---|---|---|---|---|"]
    for name, t in d["trees"].items():
        u = {r["rays"]: r["rms"] for r in t["uniform"]}
        gains = lambda rows: " / ".join("%.2fx" % r["gain"] for r in rows)  # noqa: E731
        left = " / ".join("%.1f %%" % (100 * m["fraction_left"]) for m in t["merge"])
        lines.append(f"| `{name}` | {t['points']:,} | " + " / ".join("%.2f %%" % (100 * u[n]) for n in (64, 128, 256))
                     + f" | {gains(t['oracle'])} | {gains(t['pilot'])} | {left} | "
                     f"{t['product_cost_at_equal_error']:.2f}x | " + (
                         f"{1000 * t['sharing']['distance_m_median']:.0f} mm, {t['sharing']['rho_median']:.2f}, "
                         f"{t['sharing']['bound']:.2f}x |" if "sharing" in t else "- |"))
    return "\n".join(lines) + "\n"


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--points", type=int, default=1500)
    parser.add_argument("--seeds", type=int, default=4)
    parser.add_argument("--trees", default="paper,oak_medium")
    parser.add_argument("--json", default=str(ROOT / "bench" / "ao_levers.json"))
    args = parser.parse_args(argv)
    out = {"load_average_before": os.getloadavg(), "trees": {}}
    with tempfile.TemporaryDirectory() as tmp:
        for name in args.trees.split(","):
            trunk, leaves, transmit = load_tree(name, Path(tmp))
            out["trees"][name] = run_tree(name, Lab(trunk, leaves, transmit, args.points), args.seeds)
    out["load_average_after"] = os.getloadavg()
    Path(args.json).write_text(json.dumps(out, indent=1) + "\n")
    print(markdown(out))


if __name__ == "__main__":
    main()
