"""Benchmark of the AO bake beside its peers: RMS error against a 4096-ray reference vs time.

Run from the repository root::

    python bench/bench_ao.py [--quick] [--peers-only | --cycles-only] [--repeats N]

Trees: ``paper`` (the example preset; translucent leaves, both sides baked) and
``large`` (the paper preset with 1.5x the main branches, ~150k triangles, opaque
leaves).  On each, every estimator bakes every slot (trunk vertices, both sides of
leaf vertices) and its error is the RMS over RGB and over a fixed random subset of
slots against a 4096-ray Fibonacci-lattice reference (deterministic leaf product)
at the same points, normals, distance and leaf model.

Peers, in the same run: a plain 2-thread embreex Fibonacci-lattice loop
(``bench/peers.py``) and, if ``blender`` is installed, Blender Cycles' AO bake to a
POINT colour attribute beside vegbake's AO stage at several ray counts
(:func:`cycles_peer`: ez-tree's Oak Medium, opaque leaves, each leaf vertex with its
card's normal; Cycles bakes trunk vertices and leaf fronts, so its RMS is over those
slots).

Writes ``bench/ao.json`` (or ``bench/peers.json`` with ``--peers-only``) and
``docs/ao_accuracy.png``; the Cycles comparison ``bench/cycles.json`` and
``docs/ao_cycles.png``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import multiprocessing
import os
import platform
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

import peers  # noqa: E402

from vegbake import examples  # noqa: E402
from vegbake.bake import ao  # noqa: E402
from vegbake.pipeline import Context  # noqa: E402

REFERENCE_RAYS = 4096
TARGET = 0.02
PLAIN_THREADS = 2


def eztree(preset: str):
    """An ez-tree (third-party generator, npm) tree at the preset's own seed, or None without Node."""
    import shutil
    import subprocess
    import tempfile

    from vegbake.io.load import load_tree

    node = shutil.which("node")
    if node is None or not (ROOT / "node_modules" / "@dgreenheck" / "ez-tree").exists():
        return None
    with tempfile.TemporaryDirectory() as tmp:
        subprocess.run([node, str(ROOT / "tools" / "eztree" / "generate.mjs"), tmp, "--preset", preset],
                       check=True, cwd=ROOT, capture_output=True)
        index = json.loads((Path(tmp) / "index.json").read_text())
        return load_tree(Path(tmp) / index[0]["obj"], ctx=Context(verbosity=0)), index[0]["name"]


def make_tree(name: str):
    """(trunk, leaves, leaf transmittance) of a benchmark tree.

    ``paper``: the example preset, translucent leaves; ``large``: paper with 1.5x the
    main branches, opaque leaves; ``oak_medium``: ez-tree's Oak Medium, opaque leaves;
    ``PRESET:opaque``: an example preset with opaque leaves.
    """
    if name in ("oak_medium", "oak_medium:cards"):
        got = eztree("Oak Medium")
        if got is None:
            raise RuntimeError("ez-tree needs node and npm ci (package.json)")
        tree, _ = got
        # ":cards": each leaf vertex's normal is its card's own (the peer comparison, see cycles_peer)
        return tree.trunk, peers.card_normals(tree.leaves) if name.endswith(":cards") else tree.leaves, 0.0
    if name == "large":
        paper = examples.PRESETS["paper"]
        lv0 = dataclasses.replace(paper.levels[0], per_parent=(54, 54))
        examples.PRESETS.setdefault("large", dataclasses.replace(
            paper, name="large", description="bench only: paper with 1.5x the main branches",
            levels=(lv0,) + paper.levels[1:]))
        ex = examples.generate("large", seed=0)
        return ex.trunk, ex.leaves, 0.0
    preset, _, leaf_model = name.partition(":")
    ex = examples.generate(preset, seed=0)
    return ex.trunk, ex.leaves, 0.0 if leaf_model == "opaque" else ao.DEFAULT_LEAF_TRANSMITTANCE


class Bench:
    """One tree: its slots, reference subset and the estimators run on it."""

    def __init__(self, name: str, n_ref: int, seed: int = 1):
        self.name = name
        self.trunk, self.leaves, self.tau = make_tree(name)
        self.transmit = ao.leaf_hit_transmittance(self.tau)
        self.max_distance, self.bias = ao.ray_lengths(self.trunk, self.leaves, ao.AOOptions())
        self.origins, self.axes = ao.sample_points(self.trunk, self.leaves, self.bias)
        rng = np.random.default_rng(seed)
        self.sub = np.sort(rng.choice(len(self.origins), n_ref, replace=False))
        self.scene = ao.build_scene(self.trunk, self.leaves)
        t0 = time.perf_counter()
        self.ref, _, _, _ = ao.accessibility(self.scene, self.origins[self.sub], self.axes[self.sub],
                                             rays=REFERENCE_RAYS, sampling="lattice", rng=rng,
                                             max_distance=self.max_distance, bias=self.bias,
                                             transmit=self.transmit, mode="product")
        self.ref_seconds = time.perf_counter() - t0
        n_t, n_l = self.trunk.n_vertices, self.leaves.n_vertices
        self.front_only = self.sub < n_t + n_l  # slots Blender bakes: trunk and leaf fronts
        # ... less those enclosed in wood (reference 0: a child branch's base ring inside its parent),
        # where Cycles' corner samples reach outside the enclosure and report ~0.6
        self.open_fronts = self.front_only & (self.ref.max(axis=1) > 1e-3)

    def stats(self):
        t, lv = self.trunk, self.leaves
        return {"trunk_vertices": t.n_vertices, "trunk_triangles": t.n_faces, "leaf_vertices": lv.n_vertices,
                "leaf_triangles": lv.n_faces, "triangles": t.n_faces + lv.n_faces, "slots": len(self.origins),
                "leaf_transmittance": self.tau, "max_distance": self.max_distance,
                "reference_points": len(self.sub), "reference_seconds": self.ref_seconds}

    def rms(self, values, mask=None):
        d = values[self.sub] - self.ref
        if mask is not None:
            d = d[mask]
        return float(np.sqrt(np.mean(d ** 2)))

    # --- estimators on every slot, timed ---------------------------------------------------
    def ours(self, seed: int = 0, **options):
        opt = dataclasses.replace(ao.AOOptions(), **options)
        c0 = time.process_time()
        r = ao.bake_ao(self.trunk, self.leaves, opt, Context(seed=seed, progress=False),
                       leaf_transmittance=self.tau)
        cpu = time.process_time() - c0
        v = np.concatenate([r.trunk, r.leaves_front, r.leaves_back]).astype(np.float64)
        return {"estimator": "vegbake", "rays": r.rays, "pilot": r.pilot, "seconds": r.seconds, "cpu_seconds": cpu, "rms": self.rms(v),
                "rms_trunk_and_fronts": self.rms(v, self.front_only), "rms_open": self.rms(v, self.open_fronts),
                "queries": r.rays_cast,
                "queries_per_s": r.rays_cast / r.seconds, "queries_per_cpu_s": r.rays_cast / cpu, "points": r.points, "primary_rays": r.primary_rays,
                "options": {k: getattr(opt, k) for k in ("sampling", "transmission", "threads", "target_error",
                                                           "share_cards")}}

    def plain(self, rays, threads=PLAIN_THREADS, transmit=None, subset=False):
        o, a = (self.origins[self.sub], self.axes[self.sub]) if subset else (self.origins, self.axes)
        transmit = self.transmit if transmit is None else transmit
        v, sec, q, cpu = peers.plain_lattice_loop(self.trunk, self.leaves, o, a, rays, self.max_distance,
                                                  self.bias, transmit, threads=threads)
        row = {"estimator": "plain embreex lattice loop", "rays": rays, "threads": threads, "seconds": sec,
               "cpu_seconds": cpu, "queries": q, "queries_per_s": q / sec, "queries_per_cpu_s": q / cpu}
        if subset:
            row["rms"] = float(np.sqrt(np.mean((v - self.ref) ** 2)))
        else:
            row["rms"] = self.rms(v)
            row["rms_trunk_and_fronts"] = self.rms(v, self.front_only)
        return row

    # --- estimators on the reference subset only (error per ray, not time) -------------------
    def subset_rms(self, rays, seeds=(100, 101), **kw):
        errs, queries, n = [], 0, 0
        for s in seeds:
            v, _, q, cnt = ao.accessibility(self.scene, self.origins[self.sub], self.axes[self.sub], rays=rays,
                                            rng=np.random.default_rng(s), max_distance=self.max_distance,
                                            bias=self.bias, transmit=self.transmit, **kw)
            errs.append(float(np.sqrt(np.mean((v - self.ref) ** 2))))
            queries += q
            n += cnt.sum()
        return {"rays": rays, "rms": float(np.mean(errs)), "queries_per_ray": queries / n,
                "rays_per_point": n / (len(seeds) * len(self.sub))}


def rays_for(rows, target=TARGET):
    """Smallest ray count reaching ``target`` RMS, log-log interpolated from (rays, rms) rows."""
    rows = sorted(rows, key=lambda r: r["rays"])
    for a, b in zip(rows, rows[1:]):
        if a["rms"] > target >= b["rms"]:
            s = np.log(a["rms"] / b["rms"]) / np.log(b["rays"] / a["rays"])
            return int(np.ceil(a["rays"] * (a["rms"] / target) ** (1 / s)))
    if rows[0]["rms"] <= target:
        return rows[0]["rays"]
    a, b = rows[-2], rows[-1]
    s = np.log(a["rms"] / b["rms"]) / np.log(b["rays"] / a["rays"])
    return int(np.ceil(b["rays"] * (b["rms"] / target) ** (1 / max(s, 0.1))))


def time_at(rows, rms):
    """Seconds an estimator needs for ``rms``, log-log interpolated over its timed (seconds, rms) rows.

    Beyond the cheapest row's error: that row's time (an upper bound)."""
    rows = sorted(rows, key=lambda r: r["seconds"])
    if rms >= rows[0]["rms"]:
        return rows[0]["seconds"], "upper bound (cheapest run is already this accurate)"
    for a, b in zip(rows, rows[1:]):
        if a["rms"] >= rms >= b["rms"]:
            f = np.log(a["rms"] / rms) / np.log(a["rms"] / b["rms"])
            return float(np.exp(np.log(a["seconds"]) + f * np.log(b["seconds"] / a["seconds"]))), "interpolated"
    return None, "beyond the sweep"


def _process_worker(args):
    trunk, leaves, origins, axes, rays, md, bias, transmit, seed = args
    scene = ao.build_scene(trunk, leaves)
    t0 = time.perf_counter()
    ao.accessibility(scene, origins, axes, rays=rays, sampling="lattice", rng=np.random.default_rng(seed),
                     max_distance=md, bias=bias, transmit=transmit, mode="stochastic", threads=1)
    return time.perf_counter() - t0


def threads_vs_processes(b: Bench, n_points=20000, rays=64):
    """The same casting work in 1 thread, 2 threads and 2 spawned processes."""
    n_points = min(n_points, len(b.origins))
    idx = np.random.default_rng(7).choice(len(b.origins), n_points, replace=False)
    o, a = b.origins[idx], b.axes[idx]
    out = {"points": n_points, "rays": rays}
    for t in (1, 2):
        t0, c0 = time.perf_counter(), time.process_time()
        ao.accessibility(b.scene, o, a, rays=rays, sampling="lattice", rng=np.random.default_rng(0),
                         max_distance=b.max_distance, bias=b.bias, transmit=b.transmit, mode="stochastic",
                         threads=t)
        out[f"threads_{t}_s"] = time.perf_counter() - t0
        out[f"threads_{t}_cpu_s"] = time.process_time() - c0
    half = n_points // 2
    jobs = [(b.trunk, b.leaves, o[s], a[s], rays, b.max_distance, b.bias, b.transmit, i)
            for i, s in enumerate((slice(0, half), slice(half, None)))]
    t0 = time.perf_counter()
    with ProcessPoolExecutor(2, mp_context=multiprocessing.get_context("spawn")) as pool:
        cast = list(pool.map(_process_worker, jobs))
    out["processes_2_s"] = time.perf_counter() - t0
    out["processes_2_cast_only_s"] = max(cast)
    return out


def _log_axes(ax, yticks, xticks):
    """Log-log axes with plain-number ticks."""
    import matplotlib.ticker

    ax.set_xscale("log")
    ax.set_yscale("log")
    for axis in (ax.xaxis, ax.yaxis):
        axis.set_major_formatter(matplotlib.ticker.FormatStrFormatter("%g"))
        axis.set_minor_formatter(matplotlib.ticker.NullFormatter())
    ax.set_yticks(yticks)
    ax.set_xticks(xticks)


def chart(results, path: Path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = [n for n, r in results.items() if isinstance(r, dict) and r.get("default")]
    cols = min(2, len(names))
    rows_n = (len(names) + cols - 1) // cols
    fig, axes = plt.subplots(rows_n, cols, figsize=(6.2 * cols, 4.8 * rows_n), squeeze=False)
    for ax in axes.ravel()[len(names):]:
        ax.set_visible(False)
    for ax, name in zip(axes.ravel(), names):
        r = results[name]
        series = [("ours_sweep", "rms", "vegbake (lattice, roulette, threads)", "o-"),
                  ("plain_sweep", "rms", f"plain embreex lattice loop, {PLAIN_THREADS} threads", "s--")]
        for key, err, label, style in series:
            rows = sorted(r.get(key, []), key=lambda x: x["seconds"])
            if not rows:
                continue
            line, = ax.plot([x["seconds"] for x in rows], [100 * x[err] for x in rows], style, ms=4, label=label)
            for x in rows:
                ax.annotate(str(x.get("rays", x.get("samples"))), (x["seconds"], 100 * x[err]),
                            textcoords="offset points", xytext=(4, 3), fontsize=7, color=line.get_color())
        d = r["default"][0]
        ax.plot([d["seconds"]], [100 * d["rms"]], "k*", ms=14, ls="none",
                label=f"default (target_rms, pilot chose {d['rays']} rays)")
        ax.axhline(100 * TARGET, color="grey", lw=0.8, ls=":")
        _log_axes(ax, [0.5, 1, 1.5, 2, 3, 5, 7, 10, 15, 20], [0.1, 0.2, 0.5, 1, 2, 5, 10, 20, 50, 100, 200, 500])
        t = r["tree"]
        ax.set_title(f"{name}: {t['triangles']:,} triangles, {t['slots']:,} slots, "
                     f"leaves {'opaque' if t['leaf_transmittance'] == 0 else 'translucent'}", fontsize=9)
        ax.set_xlabel("bake time, s (labels: rays or samples per point)")
        ax.set_ylabel("RMS error vs 4096-ray reference, %")
        ax.grid(True, which="both", lw=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


#: Blender Cycles comparison (cycles_peer): Cycles samples, vegbake rays and plain-loop rays per point.
CYCLES_SAMPLES = (4, 8, 16, 32, 64, 128, 256)
CYCLES_VEGBAKE_RAYS = (2, 4, 8, 16, 32, 64, 128, 256)
CYCLES_PLAIN_RAYS = (8, 16, 32, 64, 128)
CYCLES_TARGETS = (0.02, 0.01)


def _bend_split(b: Bench, values, bend):
    """RMS of ``values`` over trunk slots, leaf fronts within 45 deg of their card, and the rest."""
    n_t = b.trunk.n_vertices
    front = b.front_only
    leaf = front & (b.sub >= n_t)
    in_plane = np.zeros(len(b.sub), bool)
    in_plane[leaf] = bend[b.sub[leaf] - n_t] >= 45.0
    return {"trunk": b.rms(values, front & (b.sub < n_t)), "leaves_flat": b.rms(values, leaf & ~in_plane),
            "leaves_normal_in_card_plane": b.rms(values, in_plane), "leaf_fronts_in_card_plane": int(in_plane.sum()),
            "leaf_fronts": int(leaf.sum())}


def cycles_peer(name: str = "oak_medium:cards", quick: bool = False) -> dict:
    """Blender Cycles' AO bake beside vegbake's AO stage on the same points, normals and distance.

    The tree is ez-tree's Oak Medium with each leaf vertex's normal set to its card's own
    (:func:`peers.card_normals`): as generated, a leaf is two crossed quads sharing one
    normal, which lies in the second quad's plane, and there the AO depends on how a
    renderer treats rays that leave below the card (Cycles passes its own triangle,
    vegbake's reference is blocked by it) -- the 7.6-8.3 % floor of the first harness.
    That floor is measured here too (``as_generated``).  Errors: RMS over the trunk
    vertices and leaf fronts (what Cycles bakes) of the reference subset; vegbake's
    times include the leaf backs (a second Cycles bake, ``cycles_leaf_backs``).  Both
    sweeps run twice, interleaved; each setting keeps its fastest run.
    Speed-ups at equal RMS interpolate vegbake's error-vs-time curve log-log.
    """
    samples = (4, 16, 64) if quick else CYCLES_SAMPLES
    rays = (2, 8, 32, 128) if quick else CYCLES_VEGBAKE_RAYS
    b = Bench(name, n_ref=300 if quick else 2000)
    mask = b.front_only
    out = {"tree": b.stats(), "name": name, "threads": PLAIN_THREADS, "slots_compared": int(mask.sum()),
           "load_average": os.getloadavg(), "reference_rays": REFERENCE_RAYS}
    log(f"--- cycles peer on {name}: {out['tree']}")

    n_front = b.trunk.n_vertices + b.leaves.n_vertices

    def sweep():
        rows = []
        for n in rays:
            x = b.ours(rays=n)
            rows.append({"rays": n, "seconds": x["seconds"], "cpu_seconds": x["cpu_seconds"],
                         "rms": x["rms_trunk_and_fronts"], "rms_open": x["rms_open"], "rms_all_slots": x["rms"]})
        return rows

    def cycles_sweep():
        rows = []
        for s in samples:
            res = peers.blender_bake(b.trunk, b.leaves, s, b.max_distance, threads=PLAIN_THREADS)
            vals = np.zeros((len(b.origins), 3))
            vals[:n_front] = res["values"]
            rows.append({"samples": s, "seconds": res["bake_seconds"], "cpu_seconds": res["bake_cpu_seconds"],
                         "process_seconds": res["wall_seconds"], "rms": b.rms(vals, mask),
                         "rms_open": b.rms(vals, b.open_fronts), "version": res["version"]})
            log(f"cycles {s} samples: bake {res['bake_seconds']:.2f} s (cpu {res['bake_cpu_seconds']:.2f} s, "
                f"process {res['wall_seconds']:.1f} s) RMS {100 * rows[-1]['rms']:.2f} %")
        return rows

    # interleaved repeats; each setting keeps its fastest run (the same rule for both)
    runs = [(sweep(), cycles_sweep()) for _ in range(1 if quick else 2)]

    def best(rows_per_run):
        keys = ("seconds", "cpu_seconds", "process_seconds")
        return [dict(rows[0], **{k: min(r[k] for r in rows) for k in keys if k in rows[0]},
                     **{f"{k}_runs": [r[k] for r in rows] for k in keys if k in rows[0]})
                for rows in zip(*rows_per_run)]

    ours, cyc = best([r[0] for r in runs]), best([r[1] for r in runs])
    for x in ours:
        log(f"vegbake {x['rays']} rays: {x['seconds']:.2f} s (runs {x['seconds_runs']}) RMS {100 * x['rms']:.2f} %")
    # metrics: "rms" over every compared slot; "rms_open" less the slots whose reference is 0
    # (fully enclosed: e.g. twig vertices in pockets of leaf cards, where Cycles sees some sky at a few)
    out["targets"] = []
    for metric, tag in (("rms", ""), ("rms_open", "_open")):
        for row in cyc:
            for key in ("seconds", "cpu_seconds"):
                t, how = time_at([{"seconds": x[key], "rms": x[metric]} for x in ours], row[metric])
                row[f"vegbake_{key}_at_equal_rms{tag}"], row[f"how{tag}"] = t, how
                row[f"speedup_{key}{tag}"] = row[key] / t if t else None
            log(f"cycles {row['samples']}: {metric} {100 * row[metric]:.2f} % in {row['seconds']:.2f} s; vegbake "
                f"{row[f'vegbake_seconds_at_equal_rms{tag}']} s ({row[f'how{tag}']}): {row[f'speedup_seconds{tag}']}x "
                f"wall, {row[f'speedup_cpu_seconds{tag}']}x CPU")
        for target in CYCLES_TARGETS:
            row = {"rms": target, "metric": metric}
            for key in ("seconds", "cpu_seconds"):
                tc, hc = time_at([{"seconds": x[key], "rms": x[metric]} for x in cyc], target)
                tv, hv = time_at([{"seconds": x[key], "rms": x[metric]} for x in ours], target)
                row.update({f"cycles_{key}": tc, f"vegbake_{key}": tv,
                            f"speedup_{key}": tc / tv if tc and tv else None, "how_cycles": hc, "how_vegbake": hv})
            out["targets"].append(row)
            log(f"{metric} at {100 * target:.0f} %: cycles {row['cycles_seconds']} s ({row['how_cycles']}), vegbake "
                f"{row['vegbake_seconds']} s ({row['how_vegbake']}): {row['speedup_seconds']}x wall, "
                f"{row['speedup_cpu_seconds']}x CPU")
    out["enclosed_slots_compared"] = int((mask & ~b.open_fronts).sum())
    # Cycles bakes one side; the leaf backs that vegbake's times include take it a second bake
    s = 64
    back = peers.blender_bake(b.trunk, dataclasses.replace(b.leaves, normals=-np.asarray(b.leaves.normals)), s,
                              b.max_distance, threads=PLAIN_THREADS)
    vals = np.zeros((len(b.origins), 3))
    vals[n_front:] = back["values"][b.trunk.n_vertices:]
    fronts = next(x for x in cyc if x["samples"] == s)
    n_b, n_f = int((b.sub >= n_front).sum()), int(mask.sum())
    rms_b = b.rms(vals, b.sub >= n_front)
    both = {"samples": s, "seconds": back["bake_seconds"], "cpu_seconds": back["bake_cpu_seconds"], "rms": rms_b,
            "slots": n_b, "both_sides_seconds": fronts["seconds"] + back["bake_seconds"],
            "both_sides_cpu_seconds": fronts["cpu_seconds"] + back["bake_cpu_seconds"],
            "both_sides_rms": float(np.sqrt((n_f * fronts["rms"] ** 2 + n_b * rms_b ** 2) / (n_f + n_b)))}
    for key in ("seconds", "cpu_seconds"):  # the same output as vegbake's: every slot
        t, how = time_at([{"seconds": x[key], "rms": x["rms_all_slots"]} for x in ours], both["both_sides_rms"])
        both[f"vegbake_{key}_at_equal_rms"], both["how"] = t, how
        both[f"speedup_{key}"] = both[f"both_sides_{key}"] / t if t else None
    out["cycles_leaf_backs"] = both
    log(f"cycles leaf backs, {s} samples: {back['bake_seconds']:.2f} s, RMS {100 * rms_b:.2f} %; both sides "
        f"{both['both_sides_seconds']:.2f} s {100 * both['both_sides_rms']:.2f} %, vegbake (all slots) "
        f"{both['vegbake_seconds_at_equal_rms']} s: {both['speedup_seconds']}x wall, {both['speedup_cpu_seconds']}x CPU")
    out["plain"] = [b.plain(n) for n in CYCLES_PLAIN_RAYS[: 3 if quick else None]]
    for x in out["plain"]:
        x["rms_all_slots"], x["rms"] = x["rms"], x["rms_trunk_and_fronts"]
    out["vegbake"], out["cycles"] = ours, cyc
    out["vegbake_default"] = {k: v for k, v in b.ours().items() if k in ("rays", "seconds", "cpu_seconds", "rms",
                                                                         "rms_trunk_and_fronts")}
    if not quick and name.endswith(":cards"):
        # the first harness's setting: the tree as generated, normals in the crossed quads' planes
        g = Bench(name.split(":")[0], n_ref=2000)
        bend = peers.card_bend(g.leaves)
        out["as_generated"] = {"leaf_vertices_bent_45_deg_or_more": int((bend >= 45).sum()),
                               "leaf_vertices": int(len(bend)), "median_bend_deg": float(np.median(bend)), "rows": []}
        n_front = g.trunk.n_vertices + g.leaves.n_vertices
        for s in (64, 256):
            res = peers.blender_bake(g.trunk, g.leaves, s, g.max_distance, threads=PLAIN_THREADS)
            vals = np.zeros((len(g.origins), 3))
            vals[:n_front] = res["values"]
            row = {"samples": s, "seconds": res["bake_seconds"], "cpu_seconds": res["bake_cpu_seconds"],
                   "rms": g.rms(vals, g.front_only), **_bend_split(g, vals, bend)}
            out["as_generated"]["rows"].append(row)
            log(f"as generated, cycles {s}: {100 * row['rms']:.2f} % (trunk {100 * row['trunk']:.2f} %, flat leaves "
                f"{100 * row['leaves_flat']:.2f} %, normals in the card plane {100 * row['leaves_normal_in_card_plane']:.2f} %)")
    out["load_average_end"] = os.getloadavg()
    return out


def cycles_chart(c: dict, path: Path):
    """Error against time: vegbake's AO stage, the plain loop and Blender Cycles on one tree."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.0, 6.0))
    series = [(c["vegbake"], "rays", "vegbake AO stage (lattice, threads)", "o-"),
              (c["plain"], "rays", f"plain embreex lattice loop, {PLAIN_THREADS} threads", "s--"),
              (c["cycles"], "samples", f"Blender {c['cycles'][0]['version']} Cycles AO bake, {c['threads']} threads", "^-")]
    if c["cycles"][0].get("rms_open") is not None:
        series.append(([dict(x, rms=x["rms_open"]) for x in c["cycles"]], "samples",
                       "Cycles, less the fully enclosed slots (reference 0)", "^:"))
        series.append(([dict(x, rms=x["rms_open"]) for x in c["vegbake"]], "rays",
                       "vegbake, less the fully enclosed slots", "o:"))
    if c.get("as_generated"):
        series.append((c["as_generated"]["rows"], "samples", "Cycles on the tree as generated (normals in the card "
                       "plane): the old plateau", "v:"))
    for rows, label_key, label, style in series:
        rows = sorted(rows, key=lambda x: x["seconds"])
        line, = ax.plot([x["seconds"] for x in rows], [100 * x["rms"] for x in rows], style, ms=4, label=label)
        for x in rows:
            ax.annotate(str(x[label_key]), (x["seconds"], 100 * x["rms"]), textcoords="offset points",
                        xytext=(4, 3), fontsize=7, color=line.get_color())
    for t in CYCLES_TARGETS:
        ax.axhline(100 * t, color="grey", lw=0.8, ls=":")
    _log_axes(ax, [0.5, 1, 2, 3, 5, 10, 20], [0.05, 0.1, 0.2, 0.5, 1, 2, 5, 10, 20, 50])
    t = c["tree"]
    ax.set_title(f"{c['name']}: {t['triangles']:,} triangles, {c['slots_compared']} trunk + leaf-front slots "
                 f"compared", fontsize=9)
    ax.set_xlabel("bake time, s (labels: rays or samples per point)")
    ax.set_ylabel(f"RMS error vs {c['reference_rays']}-ray reference, %")
    ax.grid(True, which="both", lw=0.3)
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.13), ncol=2)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def log(msg):
    print(msg, flush=True)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="small trees, fewer settings (a smoke run)")
    parser.add_argument("--peers-only", action="store_true", help="plain loop and Blender only (make bench-peers)")
    parser.add_argument("--repeats", type=int, default=2, help="interleaved timed runs of default vs plain")
    parser.add_argument("--json", default=None)
    parser.add_argument("--trees", nargs="+", default=None,
                        help="run only these trees and replace their entries in an existing JSON")
    parser.add_argument("--png", default=str(ROOT / "docs" / "ao_accuracy.png"))
    parser.add_argument("--no-cycles", action="store_true", help="skip the Blender Cycles comparison")
    parser.add_argument("--cycles-only", action="store_true", help="only the Blender Cycles comparison")
    parser.add_argument("--cycles-json", default=None, help="default bench/cycles.json (--quick: in the temp dir)")
    parser.add_argument("--cycles-png", default=None, help="default docs/ao_cycles.png (--quick: in the temp dir)")
    args = parser.parse_args(argv)
    out_json = Path(args.json or ROOT / "bench" / ("peers.json" if args.peers_only else "ao.json"))
    import tempfile

    quick_dir = Path(tempfile.gettempdir())
    args.cycles_json = args.cycles_json or (quick_dir / "vegbake_cycles_quick.json" if args.quick
                                            else ROOT / "bench" / "cycles.json")
    args.cycles_png = args.cycles_png or (quick_dir / "vegbake_cycles_quick.png" if args.quick
                                          else ROOT / "docs" / "ao_cycles.png")

    defaults = ao.AOOptions()
    out = {"machine": {"platform": platform.platform(), "cpus": os.cpu_count(), "load_average": os.getloadavg()},
           "defaults": dataclasses.asdict(defaults), "reference_rays": REFERENCE_RAYS, "target_rms": TARGET,
           "blender": None}
    if args.trees and out_json.exists():
        out = {**json.loads(out_json.read_text()), "defaults": out["defaults"]}
        out.setdefault("machine", {})["load_average_rerun"] = os.getloadavg()
    blender = peers.blender_available()
    if blender is None:
        out["blender_note"] = "blender is not installed: Cycles comparison skipped (apt-get install blender)"
        log(out["blender_note"])
    trees = ("small", "demo:opaque") if args.quick else ("paper", "large", "oak_medium")
    if not args.quick and not (ROOT / "node_modules" / "@dgreenheck" / "ez-tree").exists():
        trees = ("paper", "large")
        out["eztree_note"] = "ez-tree not installed (npm ci): oak_medium skipped"
        log(out["eztree_note"])
    if args.trees:
        trees = tuple(args.trees)
    if args.cycles_only:
        trees = ()
    sweep_ours = (4, 16, 64) if not args.quick else (16, 64)
    sweep_plain = (16, 64) if not args.quick else (16,)
    subset_rays = (32, 64, 128, 256) if not args.quick else (32, 128)
    for name in trees:
        log(f"--- {name}")
        b = Bench(name, n_ref=300 if args.quick else 1000)
        r = out[name] = {"tree": b.stats()}
        log(f"{name}: {r['tree']}")
        # plain loop: error per ray on the subset, then the ray count it needs for 2 %
        r["plain_subset"] = [b.plain(n, subset=True) for n in (16, 32, 64, 128, 192, 256)]
        n_plain = rays_for(r["plain_subset"])
        r["plain_rays_for_target"] = n_plain
        log(f"{name}: plain loop needs {n_plain} rays for {100 * TARGET:.0f} % "
            f"({[(x['rays'], round(100 * x['rms'], 2)) for x in r['plain_subset']]})")
        if not args.peers_only:
            # estimator studies on the subset: sample sets, leaf models, adaptive rounds, card sharing
            studies = r["subset_studies"] = {}
            modes = ao.TRANSMISSION_MODES if b.tau > 0 else ("product",)
            for sampling in ("lattice", "sobol-owen", "blue-noise", "sobol", "random"):
                for mode in modes:
                    studies[f"{sampling}/{mode}"] = [b.subset_rms(n, sampling=sampling, mode=mode)
                                                     for n in subset_rays]
                    log(f"{name} {sampling:10s} {mode:10s} "
                        + " ".join(f"{x['rays']}:{100 * x['rms']:.2f}% ({x['queries_per_ray']:.2f} q/ray)"
                                   for x in studies[f"{sampling}/{mode}"]))
            studies["adaptive"] = [dict(b.subset_rms(512, sampling="lattice", mode=defaults.transmission,
                                                     min_rays=32, target_error=t), target_error=t)
                                   for t in (0.02, 0.03, 0.04)]
            log(f"{name} adaptive: " + " ".join(f"target {x['target_error']}: {100 * x['rms']:.2f}% at "
                                                f"{x['rays_per_point']:.0f} rays/pt" for x in studies["adaptive"]))
            if name in ("paper", "oak_medium", "small"):
                # card sharing: bias of one point per card side, at the default rays
                full = b.ours(share_cards=True)
                r["share_cards"] = full
                log(f"{name} share_cards: {100 * full['rms']:.2f}% in {full['seconds']:.2f} s "
                    f"({full['points']} points)")
            if name in ("paper", "small"):
                r["threads_vs_processes"] = threads_vs_processes(b, n_points=4000 if args.quick else 20000)
                log(f"{name} threads vs processes: {r['threads_vs_processes']}")
            # opaque-occlusion throughput of the plain loop on this scene (the rays/s yardstick)
            occ = b.plain(16, transmit=np.zeros(3))
            r["plain_occlusion_queries_per_s"] = occ["queries_per_s"]
            r["plain_occlusion_queries_per_cpu_s"] = occ["queries_per_cpu_s"]
        # timed, interleaved: default bake vs plain loop at its 2 % ray count
        r["default"], r["plain_at_target"] = [], []
        for rep in range(args.repeats if not args.peers_only else 1):
            r["plain_at_target"].append(b.plain(n_plain))
            if not args.peers_only:
                r["default"].append(b.ours())
                d, p = r["default"][-1], r["plain_at_target"][-1]
                log(f"{name} rep {rep}: default {d['seconds']:.2f} s {100 * d['rms']:.2f}% "
                    f"cpu {d['cpu_seconds']:.2f} s ({d['queries_per_cpu_s'] / 1e6:.2f} M q/cpu-s) | plain {n_plain} rays "
                    f"{p['seconds']:.2f} s cpu {p['cpu_seconds']:.2f} s {100 * p['rms']:.2f}% "
                    f"({p['queries_per_cpu_s'] / 1e6:.2f} M q/cpu-s) | ratio wall {d['seconds'] / p['seconds']:.2f} "
                    f"cpu {d['cpu_seconds'] / p['cpu_seconds']:.2f} | load {os.getloadavg()[0]:.1f}")
        if not args.peers_only:
            for key in ("seconds", "cpu_seconds"):
                ratios = [d[key] / p[key] for d, p in zip(r["default"], r["plain_at_target"])]
                r[f"ratio_default_to_plain_{key}"] = {"median": float(np.median(ratios)), "min": min(ratios),
                                                      "max": max(ratios), "all": ratios}
            for key in ("queries_per_s", "queries_per_cpu_s"):
                rate = [d[key] / r[f"plain_occlusion_{key}"] for d in r["default"]]
                r[f"rays_per_s_vs_plain_occlusion_{key}"] = {"median": float(np.median(rate)), "all": rate}
            r["ours_sweep"] = [b.ours(rays=n) for n in sweep_ours] + [dict(r["default"][0])]
            for x in r["ours_sweep"]:
                log(f"{name} ours {x['rays']}: {x['seconds']:.2f} s cpu {x['cpu_seconds']:.2f} s {100 * x['rms']:.2f}%")
        r["plain_sweep"] = [b.plain(n) for n in sweep_plain] + [dict(r["plain_at_target"][0])]
        for x in r["plain_sweep"]:
            log(f"{name} plain {x['rays']}: {x['seconds']:.2f} s cpu {x['cpu_seconds']:.2f} s {100 * x['rms']:.2f}%")
        Path(out_json).write_text(json.dumps(out, indent=1, default=float))
    if not args.cycles_only:
        out["machine"]["load_average_end"] = os.getloadavg()
        Path(out_json).write_text(json.dumps(out, indent=1, default=float))
        if not args.peers_only:
            chart(out, Path(args.png))
        log(f"wrote {out_json}")
    if blender and not args.no_cycles and (args.cycles_only or not args.trees):
        cyc = cycles_peer("small:opaque" if args.quick else "oak_medium:cards", quick=args.quick)
        Path(args.cycles_json).write_text(json.dumps(cyc, indent=1, default=float))
        cycles_chart(cyc, Path(args.cycles_png))
        log(f"wrote {args.cycles_json} and {args.cycles_png}")


if __name__ == "__main__":
    main()
