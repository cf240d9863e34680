"""Where the paper build's AO time goes, and whether another Embree 3 query shape casts it cheaper.

Issue #25 asked whether stream or packet queries (``rtcOccluded16`` / ``rtcOccluded1M``) would cast
the AO's rays faster than the compiled path does.  The compiled path already casts every ray in a
16-ray packet (``rtcOccluded16``) with the leaf layers passed inside the traversal by an occlusion
filter (vegbake/bake/ao/_embree3.c).  This bench:

1. records every ``_embree3.cast`` call of the default `paper` AO stage (pilot and main rounds: the
   scene, each call's arguments and the counts it returned), in this process;
2. builds variants of the extension from vegbake/bake/ao/_embree3.c, patched in a temporary folder
   (gcc, Embree 3's headers): the query of ``occ_flush`` as 16-ray packets (as shipped), one
   ``rtcOccluded1`` per ray, an ``rtcOccluded1M`` stream of the packet's rays, two 8-ray packets;
   and the scene as one geometry (as shipped) or bark and leaves as two (the bark without the
   filter function, so a bark hit ends the ray without a call);
3. replays every recorded call on one thread with each variant in turn (the order rotated call
   by call, over ``--rounds``), and reports each one's CPU seconds (the thread's: what the load barely changes),
   occlusion rays per CPU second, its ratio to the shipped path, and whether its counts are the
   recorded ones bit for bit (a variant that changes the bits changes the AO bytes);
4. with ``--perf``, the share of the replay's CPU samples in libembree3 (the traversal), the
   extension (directions, roulette, filter) and the rest (``perf record``, when installed).

Run: python bench/bench_ao_query.py [--rounds 2] [--every 1] [--perf]; writes bench/ao_query.json.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import sysconfig
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(HERE))

QUERIES = {"packet16": 0, "single": 1, "stream1M": 2, "packet8": 3}

_QUERY_C = '''    if (g_variant == 0) rtcOccluded16(b->valid, scene, &b->fc.ctx, &b->ray);
    else if (g_variant == 1) {  /* one rtcOccluded1 per ray */
        for (int z = 0; z < b->n; z++) {
            struct RTCRay r1;
            r1.org_x = b->ray.org_x[z]; r1.org_y = b->ray.org_y[z]; r1.org_z = b->ray.org_z[z];
            r1.dir_x = b->ray.dir_x[z]; r1.dir_y = b->ray.dir_y[z]; r1.dir_z = b->ray.dir_z[z];
            r1.tnear = 0.f; r1.tfar = b->ray.tfar[z]; r1.time = 0.f; r1.mask = 0xFFFFFFFFu; r1.id = z; r1.flags = 0;
            rtcOccluded1(scene, &b->fc.ctx, &r1);
            b->ray.tfar[z] = r1.tfar;
        }
    } else if (g_variant == 2) {  /* the packet's rays as one rtcOccluded1M stream */
        struct RTCRay rs[P];
        for (int z = 0; z < b->n; z++) {
            struct RTCRay *r1 = rs + z;
            r1->org_x = b->ray.org_x[z]; r1->org_y = b->ray.org_y[z]; r1->org_z = b->ray.org_z[z];
            r1->dir_x = b->ray.dir_x[z]; r1->dir_y = b->ray.dir_y[z]; r1->dir_z = b->ray.dir_z[z];
            r1->tnear = 0.f; r1->tfar = b->ray.tfar[z]; r1->time = 0.f; r1->mask = 0xFFFFFFFFu; r1->id = z; r1->flags = 0;
        }
        rtcOccluded1M(scene, &b->fc.ctx, rs, b->n, sizeof(struct RTCRay));
        for (int z = 0; z < b->n; z++) b->ray.tfar[z] = rs[z].tfar;
    } else {  /* two 8-ray packets */
        for (int h = 0; h < P; h += 8) {
            struct RTCRay8 r8 __attribute__((aligned(32)));
            int v8[8] __attribute__((aligned(32)));
            for (int z = 0; z < 8; z++) {
                int q = h + z; v8[z] = b->valid[q];
                r8.org_x[z] = b->ray.org_x[q]; r8.org_y[z] = b->ray.org_y[q]; r8.org_z[z] = b->ray.org_z[q];
                r8.dir_x[z] = b->ray.dir_x[q]; r8.dir_y[z] = b->ray.dir_y[q]; r8.dir_z[z] = b->ray.dir_z[q];
                r8.tnear[z] = 0.f; r8.tfar[z] = b->ray.tfar[q]; r8.time[z] = 0.f; r8.mask[z] = 0xFFFFFFFFu;
                r8.id[z] = q; r8.flags[z] = 0;
            }
            rtcOccluded8(v8, scene, &b->fc.ctx, &r8);
            for (int z = 0; z < 8; z++) b->ray.tfar[h + z] = r8.tfar[z];
        }
    }'''

_SPLIT_C = '''static PyObject *new_scene_split(PyObject *self, PyObject *args) {  /* bark (no filter) + leaves */
    PyObject *vo, *fo; unsigned long nb;
    if (!PyArg_ParseTuple(args, "OOk", &vo, &fo, &nb)) return NULL;
    Py_buffer vb, fb;
    if (get_buf(vo, &vb, "f", 4, -1, 0, "vertices") < 0) return NULL;
    if (get_buf(fo, &fb, "iIl", 4, -1, 0, "faces") < 0) { PyBuffer_Release(&vb); return NULL; }
    size_t nv = vb.len / 12, nf = fb.len / 12;
    if (!g_device) g_device = rtcNewDevice(NULL);
    Scene *s = (Scene *)calloc(1, sizeof(Scene));
    s->scene = rtcNewScene(g_device);
    rtcSetSceneBuildQuality(s->scene, RTC_BUILD_QUALITY_MEDIUM);
    for (int part = 0; part < 2; part++) {
        size_t f0 = part ? nb : 0, f1 = part ? nf : nb;
        RTCGeometry g = rtcNewGeometry(g_device, RTC_GEOMETRY_TYPE_TRIANGLE);
        float *v = (float *)rtcSetNewGeometryBuffer(g, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3, 12, nv);
        unsigned *f = (unsigned *)rtcSetNewGeometryBuffer(g, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3, 12, f1 - f0);
        memcpy(v, vb.buf, nv * 12);
        memcpy(f, (char *)fb.buf + f0 * 12, (f1 - f0) * 12);
        rtcSetGeometryBuildQuality(g, RTC_BUILD_QUALITY_MEDIUM);
        if (part) rtcSetGeometryOccludedFilterFunction(g, occ_filter);
        rtcCommitGeometry(g);
        rtcAttachGeometryByID(s->scene, g, part);
        rtcReleaseGeometry(g);
    }
    rtcCommitScene(s->scene);
    g_split = 1;
    PyBuffer_Release(&vb); PyBuffer_Release(&fb);
    return PyCapsule_New(s, "vegbake.ao.scene", scene_free);
}
static PyObject *set_variant(PyObject *self, PyObject *args) {
    if (!PyArg_ParseTuple(args, "i", &g_variant)) return NULL;
    Py_RETURN_NONE;
}
static PyObject *mark_split(PyObject *self, PyObject *args) {  /* the next casts use a split scene */
    if (!PyArg_ParseTuple(args, "i", &g_split)) return NULL;
    Py_RETURN_NONE;
}
static PyMethodDef methods[] = {
    {"new_scene_split", new_scene_split, METH_VARARGS, ""},
    {"set_variant", set_variant, METH_VARARGS, ""},
    {"mark_split", mark_split, METH_VARARGS, ""},'''


def _patched_source() -> str:
    s = (ROOT / "vegbake" / "bake" / "ao" / "_embree3.c").read_text()
    subs = [
        ("static RTCDevice g_device = NULL;", "static RTCDevice g_device = NULL;\nstatic int g_variant = 0, g_split = 0;"),
        ("    Scene *s = (Scene *)calloc(1, sizeof(Scene));\n    Py_BEGIN_ALLOW_THREADS",
         "    Scene *s = (Scene *)calloc(1, sizeof(Scene));\n    g_split = 0;\n    Py_BEGIN_ALLOW_THREADS"),
        ("        unsigned prim = ((unsigned *)a->hit)[5 * N + i];  /* RTCHitN_primID */\n",
         "        unsigned prim = ((unsigned *)a->hit)[5 * N + i];  /* RTCHitN_primID */\n"
         "        if (g_split) prim += c->n_bark;\n"),
        ("    rtcOccluded16(b->valid, scene, &b->fc.ctx, &b->ray);", _QUERY_C),
        ("static PyMethodDef methods[] = {", _SPLIT_C),
        ('"_embree3", "Embree', '"_embree3q", "Embree'),
        ("PyInit__embree3(", "PyInit__embree3q("),
    ]
    for old, new in subs:
        if old not in s:
            raise SystemExit(f"bench_ao_query: vegbake/bake/ao/_embree3.c changed ({old.strip()[:50]!r} not found); "
                             "update the bench's patches")
        s = s.replace(old, new, 1)
    return s


def build_variants(tmp: Path):
    """The patched extension, compiled into ``tmp`` and imported."""
    src = tmp / "_embree3q.c"
    src.write_text(_patched_source())
    out = tmp / ("_embree3q" + sysconfig.get_config_var("EXT_SUFFIX"))
    cmd = ["gcc", "-O3", "-std=c99", "-fPIC", "-shared", f"-I{sysconfig.get_paths()['include']}", str(src),
           "-lembree3", "-o", str(out)]
    p = subprocess.run(cmd, capture_output=True, text=True)
    if p.returncode:
        raise SystemExit(f"bench_ao_query: compiling the variants failed ({p.stderr.strip()[:200]}); "
                         "it needs gcc and libembree-dev")
    sys.path.insert(0, str(tmp))
    import _embree3q

    return _embree3q


def record_casts(preset: str, tmp: Path) -> dict:
    """Every ``_embree3.cast`` call of the default AO stage of ``preset``'s build, with its counts."""
    from bench_ao_speed import paper_tree
    from vegbake.bake.ao import fast
    from vegbake.bake.stages import BakeOptions, ao_stage
    from vegbake.pipeline import Context

    _, tree, _ = paper_tree(tmp, preset)
    real = fast._embree3
    log: dict = {"scenes": [], "casts": []}

    class Recorder:
        def __getattr__(self, name):
            return getattr(real, name)

        def new_scene(self, v, f, *a):
            h = real.new_scene(v, f, *a)
            log["scenes"].append((h, v.copy(), f.copy()))
            return h

        def cast(self, cap, *args):
            kept = [a.copy() if isinstance(a, np.ndarray) else a for a in args]
            q = real.cast(cap, *args)
            log["casts"].append(([s[0] for s in log["scenes"]].index(cap), kept, args[15].copy(), int(q)))
            return q

    fast._embree3 = Recorder()
    try:
        from vegbake.bake.stages import leaf_stage

        tree = leaf_stage(tree, BakeOptions(hl2=False), Context(verbosity=0))
        t0 = time.perf_counter()
        ao_stage(tree, BakeOptions(), Context(verbosity=0, progress=False))
        log["stage_seconds"] = time.perf_counter() - t0
    finally:
        fast._embree3 = real
    return log


def replay(mod, log: dict, every: int, rounds: int, shipped_only: bool = False) -> dict:
    """Each variant's thread CPU seconds over the recorded calls (every ``every``-th).

    Interleaved call by call: every recorded call is cast by each variant in turn, the order
    rotated from call to call and round to round, so the shared machine's load swings (which
    move a thread's CPU time too, through the other hyperthread and the caches) fall on all
    variants alike; whole passes one after the other differed by up to 15 % round to round."""
    casts = log["casts"][::every]
    queries = sum(c[3] for c in casts)
    variants = [("packet16", "one")] if shipped_only else [(q, "one") for q in QUERIES] + [("packet16", "split")]
    keys = [f"{q}/{g}" for q, g in variants]
    scenes = {g: [mod.new_scene_split(v, f, int(casts[0][1][14])) if g == "split" else mod.new_scene(v, f)
                  for _, v, f in log["scenes"]] for g in {g for _, g in variants}}
    res = {k: {"cpu_seconds": [0.0] * rounds, "identical": True} for k in keys}
    for r in range(rounds):
        for ci, (si, args, counts, _) in enumerate(casts):
            turn = (ci + r) % len(variants)
            for q, g in variants[turn:] + variants[:turn]:
                key = f"{q}/{g}"
                mod.set_variant(QUERIES[q])
                mod.mark_split(1 if g == "split" else 0)
                a = list(args)
                a[15] = np.zeros_like(counts)
                t0 = time.thread_time()
                mod.cast(scenes[g][si], *a)
                res[key]["cpu_seconds"][r] += time.thread_time() - t0
                res[key]["identical"] &= bool(np.array_equal(a[15], counts))
    base = float(np.median(res["packet16/one"]["cpu_seconds"]))
    for r in res.values():
        med = float(np.median(r["cpu_seconds"]))
        r.update(median_cpu_seconds=med, rays_per_cpu_second=queries / med, x_shipped=med / base)
    return {"queries": queries, "calls": len(casts), "variants": res}


def perf_shares(every: int) -> dict | None:
    """Shares of ``perf record`` samples by shared object during a shipped-path replay."""
    if subprocess.run(["which", "perf"], capture_output=True).returncode:
        return None
    with tempfile.TemporaryDirectory() as tmp:
        data = Path(tmp) / "perf.data"
        code = ("import sys; sys.argv = ['x', '--rounds', '1', '--every', '%d', '--only-shipped', '--json', '']; "
                "import runpy; runpy.run_path(%r, run_name='__main__')" % (every, __file__))
        subprocess.run(["perf", "record", "-F", "999", "-o", str(data), sys.executable, "-c", code],
                       capture_output=True, env=dict(os.environ, PYTHONPATH=str(ROOT)))
        rep = subprocess.run(["perf", "report", "-i", str(data), "--no-children", "-g", "none", "--sort", "dso",
                              "--stdio"], capture_output=True, text=True).stdout
    out = {}
    for line in rep.splitlines():
        parts = line.split()
        if len(parts) == 2 and parts[0].endswith("%"):
            out[parts[1]] = float(parts[0][:-1])
    return out


def markdown(d) -> str:
    rows = ["| query / scene | CPU s (1 thread) | M rays per CPU s | x shipped | counts bit-identical |",
            "|---|---|---|---|---|"]
    for k, r in d["variants"].items():
        rows.append(f"| {k}{' (shipped)' if k == 'packet16/one' else ''} | {r['median_cpu_seconds']:.2f} | "
                    f"{r['rays_per_cpu_second'] / 1e6:.2f} | {r['x_shipped']:.3f} | {r['identical']} |")
    head = (f"The default `{d['preset']}` AO stage's {d['calls']} recorded cast calls ({d['queries']:,} occlusion "
            f"rays: every {d['every']} of {d['calls_total']}), each cast by every variant in turn on one thread (the "
            f"order rotated call by call), medians of {d['rounds']} rounds; load average {d['load_average_before'][0]:.1f} before, "
            f"{d['load_average_after'][0]:.1f} after on {d['cpus']} vCPUs.")
    tail = []
    if d.get("perf"):
        top = sorted(d["perf"].items(), key=lambda kv: -kv[1])[:4]
        tail = ["", "CPU samples by shared object (`perf record` of a run that records the AO stage and "
                "replays the shipped path once): "
                + ", ".join(f"{k} {v:.1f} %" for k, v in top) + "."]
    return "\n".join([head, "", *rows, *tail]) + "\n"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--every", type=int, default=1, help="replay every N-th recorded call (1: all)")
    ap.add_argument("--preset", default="paper")
    ap.add_argument("--perf", action="store_true", help="also the perf sample shares of the shipped path")
    ap.add_argument("--only-shipped", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--json", default=str(HERE / "ao_query.json"))
    args = ap.parse_args(argv)
    load_before = os.getloadavg()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        mod = build_variants(tmp)
        log = record_casts(args.preset, tmp)
        d = replay(mod, log, args.every, args.rounds, shipped_only=args.only_shipped)
    d.update(preset=args.preset, every=args.every, rounds=args.rounds, calls_total=len(log["casts"]),
             load_average_before=load_before, load_average_after=os.getloadavg(), cpus=os.cpu_count())
    if args.only_shipped:
        return d
    if args.perf:
        d["perf"] = perf_shares(args.every)
    Path(args.json).write_text(json.dumps(d, indent=1) + "\n")
    print(markdown(d))
    return d


if __name__ == "__main__":
    main()
