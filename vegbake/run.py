"""Run every stage of a build on one tree, and write the finished tree: the core of
:func:`vegbake.build` (vegbake/api.py), ``vegbake build`` and every ``vegbake batch`` task.

    load -> [budget] -> hierarchy -> wind -> leaf (HL2) -> bark -> ao -> lod -> export
"""

from __future__ import annotations

import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from .aside import AsideContext, overlap_enabled, wait_for
from .bake.stages import BakeOptions, ao_stage, bark_stage, leaf_stage
from .io.files import atomic_write_files
from .io.load import LoadOptions, load_tree
from .options import HierarchyOptions, LodOptions, WindOptions
from .pipeline import Context, out_of_memory, record_peak_memory, run_stages
from .tree import Tree

__all__ = ["build_tree", "bake_tree", "export_tree"]

#: Stages that run beside the AO, imported when a build first runs them (after the AO has
#: started), not at start-up, where their modules (0.03-0.04 s) would delay it:
#: ``vegbake.run.<name>`` (as tests patch them) -> (module, attribute).
_BESIDE = {"hierarchy": ("vegbake.hierarchy.stage", "hierarchy"),
           "wind": ("vegbake.wind.stage", "wind"),
           "lod_stage": ("vegbake.lod", "lod_stage")}


def __getattr__(name: str):
    if name in _BESIDE:
        import importlib

        module, attr = _BESIDE[name]
        value = getattr(importlib.import_module(module), attr)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def _stage(name: str):
    """The stage function ``name`` of this module (imported on first use, or as patched)."""
    return globals()[name] if name in globals() else __getattr__(name)


def build_tree(path, *, load: LoadOptions = LoadOptions(), hier: HierarchyOptions = HierarchyOptions(),
               wind_opts: WindOptions = WindOptions(), bake: BakeOptions = BakeOptions(),
               lod: LodOptions = LodOptions(), ctx: Context) -> Tree:
    """Run every stage on ``path`` and return the finished tree (with ``lod.budget``, the
    screen-size budget picks texture sizes, AO rays and levels after load)."""
    t0, c0 = time.perf_counter(), time.process_time()
    try:
        tree = load_tree(path, load, ctx)
    except MemoryError as exc:
        raise out_of_memory("load", exc) from None
    ctx.times["load"] = time.perf_counter() - t0
    ctx.counts.setdefault("cpu_seconds", {})["load"] = round(time.process_time() - c0, 4)
    if lod.budget:
        from .lod.budget import apply_budget

        try:
            bake, lod, plan = apply_budget(tree, bake, lod, ctx)
        except MemoryError as exc:
            raise out_of_memory("budget", exc) from None
        ctx.counts["budget"] = plan
    ctx.log("load", f"{tree.trunk.n_faces} trunk triangles, "
                    f"{tree.leaves.n_faces if tree.leaves is not None else 0} leaf triangles")
    return bake_tree(tree, hier=hier, wind_opts=wind_opts, bake=bake, lod=lod, ctx=ctx)


def bake_tree(tree: Tree, *, hier: HierarchyOptions = HierarchyOptions(),
              wind_opts: WindOptions = WindOptions(), bake: BakeOptions = BakeOptions(),
              lod: LodOptions = LodOptions(), ctx: Context) -> Tree:
    """Every stage after load, in order: hierarchy, wind, leaf (HL2), bark, AO, LOD.

    On a serial CPU build with several cores the AO casts beside hierarchy, wind and bark
    (:mod:`vegbake.aside`): the same tree, and the same report in the same order."""
    def main():
        return [("hierarchy", _stage("hierarchy"), hier), ("wind", _stage("wind"), wind_opts)]

    if not overlap_enabled(bake.ao, bake.ao_device, ctx):
        stages = main() + [("leaf", leaf_stage, bake), ("bark", bark_stage, bake), ("ao", ao_stage, bake),
                           ("lod", _stage("lod_stage"), lod)]
        return run_stages(tree, stages, ctx)
    leaf_ctx = AsideContext(ctx, live=True)
    try:  # the leaf set first (the AO reads its transmittance and colour); reported in its place
        with_leaf = run_stages(tree, [("leaf", leaf_stage, bake)], leaf_ctx)
    except BaseException:
        tree = run_stages(tree, main(), ctx)  # the serial order's errors first
        leaf_ctx.replay()
        raise
    ao_ctx = AsideContext(ctx)
    with ThreadPoolExecutor(1, thread_name_prefix="vegbake-ao") as pool:
        side = pool.submit(run_stages, with_leaf, [("ao", ao_stage, bake)], ao_ctx)
        try:
            tree = run_stages(tree, main(), ctx)  # their modules import here, beside the AO
            leaf_ctx.replay()
            tree = run_stages(tree.replace(leaf=with_leaf.leaf, leaf_bakes=with_leaf.leaf_bakes),
                              [("bark", bark_stage, bake)], ctx)
        except BaseException:
            ao_ctx.cancel.set()
            try:
                side.result()
            except BaseException:
                pass
            raise
        try:  # every way out of here sets the cancel, a Ctrl-C in show_progress included
            ao_ctx.show_progress()
            if not side.done():  # the export's work that does not read the AO, while it casts
                ctx.__dict__["_export_memo"] = prepare_export(tree, getattr(ctx, "cache", None))
            ao = wait_for(side).ao
        except BaseException:  # Ctrl-C while waiting: stop the AO at its next chunk, not at its end
            ao_ctx.cancel.set()
            raise
    ao_ctx.replay()
    return run_stages(tree.replace(ao=ao), [("lod", _stage("lod_stage"), lod)], ctx)


def prepare_export(tree: Tree, cache=None):
    """:func:`vegbake.io.export_prep.prepare_export`, imported beside the AO (not at start-up)."""
    from .io.export_prep import prepare_export as prepare

    return prepare(tree, cache)


def export_tree(tree: Tree, out: Path, fmt: str, ctx: Context, *, compact: bool = False,
                pp2: bool = False) -> dict:
    """Write ``tree`` to ``out`` atomically; returns ``{path: bytes written}``.

    ``compact`` selects the 16-bit wind encodings (docs/format.md, "Encodings"); ``pp2``
    also writes Unreal Pivot Painter 2 textures beside ``out`` and their UVs as TEXCOORD_1
    (vegbake/io/pp2.py, docs/engines.md "Unreal")."""
    from .io.export_memo import using
    from .io.gltf_write import write_glb_bytes, write_gltf_files
    from .io.images import png_cache

    t0, c0 = time.perf_counter(), time.process_time()
    ctx.step("export", 0, 2)  # encode (PNG maps, accessors), then write
    extra: dict = {}
    if pp2:
        from .io.pp2 import pp2_files, pp2_textures

        data = pp2_textures(tree)
        tree = tree.replace(meta={**tree.meta, "pp2_uv": data["uv"]})
        extra = pp2_files(data, out)
    try:
        memo = ctx.__dict__.pop("_export_memo", None)  # made beside the AO (bake_tree)
        with png_cache(getattr(ctx, "cache", None)), using(memo):  # a forest's textures once
            files = ({out: write_glb_bytes(tree, compact=compact)} if fmt == "glb"
                     else write_gltf_files(tree, out, compact=compact))
        files = {**files, **extra}  # renamed in reverse: the textures before the model
    except MemoryError as exc:
        raise out_of_memory("export", exc) from None
    ctx.step("export", 1, 2)
    atomic_write_files(files)  # all files or none (.gltf + .bin), interrupts leave nothing
    ctx.step("export", 2, 2)
    ctx.times["export"] = time.perf_counter() - t0
    ctx.counts.setdefault("cpu_seconds", {})["export"] = round(time.process_time() - c0, 4)
    record_peak_memory(ctx, "export")
    return {str(p): len(d) for p, d in files.items()}
