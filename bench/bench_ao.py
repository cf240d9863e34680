"""Benchmark of the AO bake beside its peers: RMS error against a 4096-ray reference vs time.

Run from the repository root::

    python bench/bench_ao.py [--quick] [--peers-only] [--repeats N]

Trees: ``paper`` (the example preset; translucent leaves, both sides baked) and
``large`` (the paper preset with 1.5x the main branches, ~150k triangles, opaque
leaves).  On each, every estimator bakes every slot (trunk vertices, both sides of
leaf vertices) and its error is the RMS over RGB and over a fixed random subset of
slots against a 4096-ray Fibonacci-lattice reference (deterministic leaf product)
at the same points, normals, distance and leaf model.

Peers, in the same run: a plain 2-thread embreex Fibonacci-lattice loop
(``bench/peers.py``) and, if ``blender`` is installed, Blender Cycles' AO bake to a
POINT colour attribute (on ``large``, whose leaves are opaque as Cycles sees them;
it bakes trunk vertices and leaf fronts, so its RMS is over those slots).

Writes ``bench/ao.json`` (or ``bench/peers.json`` with ``--peers-only``) and
``docs/ao_accuracy.png``.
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
    if name == "oak_medium":
        got = eztree("Oak Medium")
        if got is None:
            raise RuntimeError("ez-tree needs node and npm ci (package.json)")
        tree, _ = got
        return tree.trunk, tree.leaves, 0.0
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
    def ours(self, **options):
        opt = dataclasses.replace(ao.AOOptions(), **options)
        c0 = time.process_time()
        r = ao.bake_ao(self.trunk, self.leaves, opt, Context(seed=0, progress=False),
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


def chart(results, path: Path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker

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
        if r.get("blender"):
            series += [("blender", "rms_trunk_and_fronts", "Blender Cycles AO bake, trunk + leaf fronts", "^:"),
                       ("blender", "rms_open", "Blender, slots not enclosed in wood", "v:"),
                       ("ours_sweep", "rms_open", "vegbake, slots not enclosed in wood", "o:")]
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
        ax.set_xscale("log")
        ax.set_yscale("log")
        for axis in (ax.xaxis, ax.yaxis):
            axis.set_major_formatter(matplotlib.ticker.FormatStrFormatter("%g"))
            axis.set_minor_formatter(matplotlib.ticker.NullFormatter())
        ax.set_yticks([0.5, 1, 1.5, 2, 3, 5, 7, 10, 15, 20])
        ax.set_xticks([0.1, 0.2, 0.5, 1, 2, 5, 10, 20, 50, 100, 200, 500])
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
    args = parser.parse_args(argv)
    out_json = Path(args.json or ROOT / "bench" / ("peers.json" if args.peers_only else "ao.json"))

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
            extra = (256,) if (blender and name in ("oak_medium", "demo:opaque")) else ()
            r["ours_sweep"] = [b.ours(rays=n) for n in sweep_ours + extra] + [dict(r["default"][0])]
            for x in r["ours_sweep"]:
                log(f"{name} ours {x['rays']}: {x['seconds']:.2f} s cpu {x['cpu_seconds']:.2f} s {100 * x['rms']:.2f}%")
        r["plain_sweep"] = [b.plain(n) for n in sweep_plain] + [dict(r["plain_at_target"][0])]
        for x in r["plain_sweep"]:
            log(f"{name} plain {x['rays']}: {x['seconds']:.2f} s cpu {x['cpu_seconds']:.2f} s {100 * x['rms']:.2f}%")
        if blender and name in ("oak_medium", "demo:opaque"):
            r["blender"] = []
            for s in (16, 64, 256):
                res = peers.blender_bake(b.trunk, b.leaves, s, b.max_distance, threads=PLAIN_THREADS)
                n_front = b.trunk.n_vertices + b.leaves.n_vertices
                vals = np.zeros((len(b.origins), 3))
                vals[:n_front] = res["values"]
                row = {"estimator": "blender cycles", "samples": s, "seconds": res["bake_seconds"],
                       "cpu_seconds": res["bake_cpu_seconds"], "wall_seconds": res["wall_seconds"],
                       "rms_trunk_and_fronts": b.rms(vals, b.front_only), "rms_open": b.rms(vals, b.open_fronts),
                       "version": res["version"]}
                out["blender"] = res["version"]
                if not args.peers_only:
                    for metric in ("rms_trunk_and_fronts", "rms_open"):
                        for key in ("seconds", "cpu_seconds"):
                            ours_rows = [{"seconds": x[key], "rms": x[metric]} for x in r["ours_sweep"]]
                            t, how = time_at(ours_rows, row[metric])
                            row[f"vegbake_{key}_at_equal_{metric}"] = t
                            row[f"how_{metric}"] = how
                            row[f"speedup_{key}_{metric}"] = row[key] / t if t else None
                r["blender"].append(row)
                log(f"{name} blender {s} samples: {row['seconds']:.2f} s cpu {row['cpu_seconds']:.2f} s "
                    f"(process wall {row['wall_seconds']:.1f} s) {100 * row['rms_trunk_and_fronts']:.2f}% "
                    f"(open {100 * row['rms_open']:.2f}%) speedup wall/cpu all "
                    f"{row.get('speedup_seconds_rms_trunk_and_fronts')}/{row.get('speedup_cpu_seconds_rms_trunk_and_fronts')}"
                    f" open {row.get('speedup_seconds_rms_open')}/{row.get('speedup_cpu_seconds_rms_open')}")
        Path(out_json).write_text(json.dumps(out, indent=1, default=float))
    out["machine"]["load_average_end"] = os.getloadavg()
    Path(out_json).write_text(json.dumps(out, indent=1, default=float))
    if not args.peers_only:
        chart(out, Path(args.png))
    log(f"wrote {out_json}")


if __name__ == "__main__":
    main()
