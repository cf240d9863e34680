"""One build as a value: the options of every stage, and the function that runs it.

``vegbake build`` and every ``vegbake batch`` task go through :func:`run_job`, so a batch
output is the bytes a serial build writes.  A :class:`BuildJob` is a frozen dataclass of
plain values: it pickles to a Dask worker unchanged.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field
from pathlib import Path

from .bake.stages import BakeOptions
from .io.inputs import build_inputs
from .options import HierarchyOptions, LoadOptions, LodOptions, WindOptions

__all__ = ["BuildJob", "run_job", "output_paths"]


@dataclass(frozen=True)
class BuildJob:
    """Everything but the input and output paths that decides a build's bytes.

    Attributes
    ----------
    load, hier, wind, bake, lod : stage options
    seed : int
    fmt : str
        ``"glb"`` or ``"gltf"``.
    compact : bool
        The 16-bit wind encodings (docs/format.md, "Encodings").
    pp2 : bool
        Also write Unreal Pivot Painter 2 textures beside the output (vegbake/io/pp2.py).
    config : str, optional
        The ``--config`` TOML the wind parameters came from (an input: hashed, in the depfile).
    """

    load: LoadOptions = field(default_factory=LoadOptions)
    hier: HierarchyOptions = field(default_factory=HierarchyOptions)
    wind: WindOptions = field(default_factory=WindOptions)
    bake: BakeOptions = field(default_factory=BakeOptions)
    lod: LodOptions = field(default_factory=LodOptions)
    seed: int = 0
    fmt: str = "glb"
    compact: bool = False
    config: str | None = None
    pp2: bool = False

    def inputs(self, source) -> list[Path]:
        """Every file a build of ``source`` with this job reads."""
        return build_inputs(source, config=self.config, leaf_dir=self.bake.leaf_dir,
                            allow_outside=self.load.allow_outside_resources)

    def options(self) -> dict:
        """The normalised options: JSON values, defaults filled in, sorted keys, and options
        that cannot change the output dropped (``leaf_size`` when a leaf set is reused or the
        HL2 bake is off, ``ao_rays`` when AO is off).  Paths are not options: the config and
        the leaf set are inputs, hashed in the stamp."""
        bake = dataclasses.asdict(self.bake)
        bake["leaf_set"] = bake.pop("leaf_dir") is not None
        if bake["leaf_set"] or not bake["hl2"]:
            bake.pop("leaf_size")
        if not bake["ao"]:
            bake.pop("ao_rays")
        if not bake["ao"] or bake.get("ao_device") == "cpu":  # the default: older stamps stay valid
            bake.pop("ao_device", None)
        load = dataclasses.asdict(self.load)
        load["up_axis"] = str(load["up_axis"]).upper()
        load["scale"] = float(load["scale"])
        load.pop("strict_textures", None)  # an error or the same bytes: not an output option
        if not load["allow_outside_resources"]:  # recorded only when given (older stamps
            load.pop("allow_outside_resources")  # stay valid, outputs unchanged)
        if not load.get("keep_leaf_normals", False):
            load.pop("keep_leaf_normals", None)
        wind = dataclasses.asdict(self.wind)
        # the LOD options matter with a chain or a --screen-height budget (which also sets
        # texture sizes and AO rays), and not otherwise
        extra = ({"lod": dataclasses.asdict(self.lod)} if self.lod.levels > 1 or self.lod.budget
                 else {})
        return _jsonable({"bake": bake, "compact": bool(self.compact), "format": self.fmt, "hierarchy": dataclasses.asdict(self.hier),
                          "load": load, "seed": int(self.seed), "wind": wind, **extra,
                          **({"pp2": True} if self.pp2 else {})})


def _jsonable(v):
    if isinstance(v, dict):
        return {str(k): _jsonable(v[k]) for k in sorted(v)}
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    if isinstance(v, float):
        return float(v)
    if hasattr(v, "item"):  # numpy scalar
        return v.item()
    return v


def output_paths(output: Path, fmt: str) -> list[Path]:
    """The files a build writes: the glb, or the .gltf and its .bin."""
    output = Path(output)
    return [output] if fmt == "glb" else [output, output.with_suffix(".bin")]


def run_job(source, output, job: BuildJob, ctx, *, depfile=None, force: bool = False) -> dict:
    """Build ``source`` into ``output`` (atomically) with the build stamp; return the report.

    Parameters
    ----------
    source, output : str or Path
    job : BuildJob
    ctx : vegbake.pipeline.Context
    depfile : str or Path, optional
        Also write a make depfile listing every input read.
    force : bool
        Overwrite existing targets vegbake did not write (:func:`vegbake.io.outputs.check_outputs`).

    Returns
    -------
    dict
        ``input``, ``output``, ``files`` ({path: bytes}), ``seconds``, ``times``, ``counts``,
        ``warnings`` ([{stage, message, count}]) and ``inputs`` (the files read).

    Raises
    ------
    vegbake.errors.VegbakeError
        Bad input or options (one line); nothing is written then.
    """
    from .run import build_tree, export_tree
    from .io.depfile import check_make_name, depfile_text
    from .io.files import atomic_write_bytes
    from .materials import material_reports
    from .stamp import make_stamp

    source, output = Path(source), Path(output)
    t0 = time.perf_counter()
    from .io.outputs import check_outputs
    from .io.source import check_regular_file

    check_regular_file(source, "load", fix="pass the .obj/.glb/.gltf/.fbx/.ply file")  # no FIFO hang
    inputs = job.inputs(source)

    from .io.pp2 import pp2_paths

    side = pp2_paths(output) if job.pp2 else []
    targets = (output_paths(output, job.fmt) + side
               + ([Path(depfile)] if depfile is not None else []))
    labels = (["-o", "the .bin of -o"][:len(output_paths(output, job.fmt))]
              + ["--pp2 textures"] * len(side) + ["--depfile"])
    check_outputs(targets, [source, *inputs], force=force, output=output, labels=labels)
    dep_text: str | None = None
    if depfile is not None:  # names make cannot read are refused now, not after the build
        try:
            dep_text = depfile_text(output_paths(output, job.fmt) + side, inputs)
        except ValueError as exc:
            from .errors import OptionsError

            outs = output_paths(output, job.fmt)
            bad = next((p for p in [*outs, *inputs]
                        if check_make_name(p, target=p in outs) is not None), "?")
            raise OptionsError(f"{exc} ({str(bad)!r})", stage="build", path=str(depfile),
                               fix="rename that file, or build without --depfile") from None
    if not source.is_file():  # let the loader give its one-line error
        stamp = None
    else:
        stamp = make_stamp(output, source, inputs, job.options(), config=job.config,
                           leaf_dir=job.bake.leaf_dir)
    ctx.seed = job.seed
    tree = build_tree(source, load=job.load, hier=job.hier, wind_opts=job.wind, bake=job.bake,
                      lod=job.lod, ctx=ctx)
    if stamp is not None and stamp["options"]["load"]["up_axis"] == "AUTO":
        # the stamp holds the axis auto resolved to (a function of the hashed input), so a
        # default build's bytes are those of the same build with that axis given
        stamp["options"]["load"]["up_axis"] = tree.meta.get("up_axis", "Y")
    tree = tree.replace(meta={**tree.meta, "build_stamp": stamp})
    written = export_tree(tree, output, job.fmt, ctx, compact=job.compact, pp2=job.pp2)
    if depfile is not None and dep_text is not None:
        atomic_write_bytes(depfile, dep_text.encode(), stage="build")
    return {"input": str(source), "output": str(output), "files": written,
            "seconds": time.perf_counter() - t0, "times": dict(ctx.times),
            "counts": dict(ctx.counts), "inputs": [str(p) for p in inputs],
            "uncertain": tree.meta.get("uncertain", {}),
            "materials": material_reports(tree),
            "warnings": [{"stage": s, "message": m, "count": n}
                         for (s, m), n in ctx.warnings.items()],
            **({"lods": _lod_reports(tree)} if tree.lods else {})}


def _lod_reports(tree) -> list:
    from .io.gltf_lod import level_report  # noqa: I001

    out = [level_report(lv) for lv in tree.lods]
    imp = tree.meta.get("impostor")
    if imp is not None:
        from .io.gltf_lod import impostor_report

        out.append(impostor_report(imp, len(out)))
    return out
