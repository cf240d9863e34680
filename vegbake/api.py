"""vegbake's public Python API: load a tree, bake it, add levels of detail, save it.

(``bake_tree`` and ``make_lods``, not ``bake`` and ``lod``: those names are the subpackages
``vegbake.bake`` and ``vegbake.lod``, which an import would bind over a function.)

The option objects are the dataclasses the command line fills (``vegbake build --help``
lists the same options); every function takes an optional :class:`Context` (seed,
logging, progress; quiet by default).  ``build`` is exactly what ``vegbake build`` runs,
so it writes the same bytes (tests/test_api.py); docs/api.md has worked examples.

    >>> import vegbake
    >>> tree = vegbake.load("tree.obj")                         # doctest: +SKIP
    >>> tree = vegbake.bake_tree(tree, bake=vegbake.BakeOptions(ao=False))  # doctest: +SKIP
    >>> vegbake.save(tree, "tree.glb")                           # doctest: +SKIP
"""

from __future__ import annotations

import os
from pathlib import Path

from .bake.stages import BakeOptions
from .io.outputs import output_format
from .job import BuildJob, run_job
from .options import HierarchyOptions, LoadOptions, LodOptions, WindOptions
from .pipeline import Context
from .tree import Tree

__all__ = ["load", "bake_tree", "make_lods", "save", "build", "Tree", "Context", "BuildJob", "LoadOptions",
           "HierarchyOptions", "WindOptions", "BakeOptions", "LodOptions"]

PathLike = str | os.PathLike


def _ctx(ctx: Context | None, seed: int = 0) -> Context:
    return ctx if ctx is not None else Context(seed=seed, verbosity=0, progress=False)


def load(path: PathLike, options: LoadOptions = LoadOptions(), *,
         ctx: Context | None = None) -> Tree:
    """Read a tree model (OBJ, glTF/GLB, PLY) into a :class:`Tree`: its trunk and leaves
    meshes, in metres, Y up.

    Raises
    ------
    vegbake.errors.VegbakeError
        Bad input, with a one-line message naming the file, the problem and the fix.
    """
    from .io.load import load_tree

    return load_tree(Path(path), options, _ctx(ctx))


def bake_tree(tree: Tree, *, hierarchy: HierarchyOptions = HierarchyOptions(),
         wind: WindOptions = WindOptions(), bake: BakeOptions = BakeOptions(),
         ctx: Context | None = None) -> Tree:
    """Segment the trunk into branches and link them, compute the wind data, and bake the
    leaf set (HL2), bark textures and AO: every stage between load and LOD."""
    from .run import bake_tree as run_bakes

    return run_bakes(tree, hier=hierarchy, wind_opts=wind, bake=bake,
                     lod=LodOptions(levels=1), ctx=_ctx(ctx))


def make_lods(tree: Tree, options: LodOptions, *, ctx: Context | None = None) -> Tree:
    """Add the level-of-detail chain (``tree.lods``) to a baked tree."""
    from .lod.chain import lod_stage

    return lod_stage(tree, options, _ctx(ctx))


def save(tree: Tree, path: PathLike, *, fmt: str | None = None, compact: bool = False,
         ctx: Context | None = None) -> dict[str, int]:
    """Write ``tree`` as glTF atomically (``fmt`` "glb" or "gltf"; default: from the
    extension); returns ``{path: bytes written}``.  A tree from :func:`load`/:func:`bake_tree`
    carries no build stamp (``vegbake stale`` then calls it stale): :func:`build` adds one."""
    from .run import export_tree

    out = Path(path)
    return export_tree(tree, out, output_format(out, fmt), _ctx(ctx), compact=compact)


def build(source: PathLike, output: PathLike, job: BuildJob = BuildJob(), *,
          depfile: PathLike | None = None, force: bool = False,
          ctx: Context | None = None) -> dict:
    """Build ``source`` into ``output`` with the build stamp, exactly as ``vegbake build``
    does: same options, same bytes.

    Parameters
    ----------
    source, output : path
    job : BuildJob
        Every option that decides the bytes (the stage options, seed, format, compact).
    depfile : path, optional
        Also write a make depfile of every input read.
    force : bool
        Overwrite an existing output that vegbake did not write (never an input).
    ctx : Context, optional

    Returns
    -------
    dict
        The ``--json`` report: ``files``, ``seconds``, ``times``, ``counts``, ``warnings``...
    """
    return run_job(Path(source), Path(output), job, _ctx(ctx, job.seed),
                   depfile=None if depfile is None else Path(depfile), force=force)
