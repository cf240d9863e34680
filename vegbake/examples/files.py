"""Example trees as files: OBJ (with its MTL) and the ground-truth JSON."""

from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np

from ..io.files import atomic_write_bytes
from .growth import ExampleTree, generate
from .presets import STAGE

# --------------------------------------------------------------------------- files


def _block(fmt: str, values: np.ndarray) -> str:
    """``fmt`` repeated for each row of ``values`` in one % operation."""
    if len(values) == 0:
        return ""
    return (fmt * len(values)) % tuple(values.ravel().tolist())


def to_obj(example: ExampleTree, mtl_name: str = "tree.mtl") -> str:
    """The example as Wavefront OBJ text: objects ``Trunk`` (bark) and ``Leaves`` (leaf).

    Vertex, texture and normal indices coincide (one ``vt`` and ``vn`` per ``v``); UVs
    are written in the OBJ convention ``(u, 1 - v)``.  Six decimals.
    """
    c = example.counts()
    out = io.StringIO()
    out.write(f"# vegbake example tree: preset {example.preset}, seed {example.seed}\n"
              f"# {c['branches']} branches, {c['levels']} levels, {c['trunk_triangles']} trunk "
              f"triangles, {c['leaves']} leaves; ground truth in the .truth.json beside this file\n"
              f"mtllib {mtl_name}\n")
    base = 1
    for mesh in (example.trunk, example.leaves):
        # Blender's layout: o, v, vt, vn, usemtl, f.
        out.write(f"o {mesh.name}\n")
        pos = np.round(mesh.positions, 6) + 0.0   # + 0.0 turns -0.0 into 0.0
        out.write(_block("v %.6f %.6f %.6f\n", pos))
        uv = np.stack([mesh.uvs[:, 0], 1.0 - mesh.uvs[:, 1]], axis=-1)
        out.write(_block("vt %.6f %.6f\n", np.round(uv, 6) + 0.0))
        out.write(_block("vn %.6f %.6f %.6f\n", np.round(mesh.normals, 6) + 0.0))
        out.write(f"usemtl {mesh.material}\ns off\n")
        f = np.repeat(mesh.faces + base, 3, axis=1)
        out.write(_block("f %d/%d/%d %d/%d/%d %d/%d/%d\n", f))
        base += mesh.n_vertices
    return out.getvalue()


def to_mtl() -> str:
    """The tiny material library: ``bark`` and ``leaf`` (leaf alpha-tested in use)."""
    return ("# vegbake example materials\n"
            "newmtl bark\nKd 0.360 0.270 0.190\nKs 0.000 0.000 0.000\nillum 1\n\n"
            "newmtl leaf\nKd 0.220 0.450 0.120\nKs 0.000 0.000 0.000\nillum 1\n")


def to_truth_json(example: ExampleTree) -> str:
    """The ground truth as JSON, one branch or leaf per line."""
    t = example.truth
    head = ",\n".join(f"{json.dumps(k)}: {json.dumps(t[k])}" for k in ("preset", "seed", "up"))
    branches = ",\n".join(json.dumps(b) for b in t["branches"])
    leaves = ",\n".join(json.dumps(leaf) for leaf in t["leaves"])
    return f"{{\n{head},\n\"branches\": [\n{branches}\n],\n\"leaves\": [\n{leaves}\n]\n}}\n"


def truth_path_for(obj_path) -> Path:
    """``tree.obj`` -> ``tree.truth.json``."""
    p = Path(obj_path)
    return p.with_name(p.stem + ".truth.json")


def example_files(example: ExampleTree, obj_path) -> dict:
    """``{path: bytes}`` for the OBJ, its .mtl and the truth JSON."""
    obj_path = Path(obj_path)
    mtl_path = obj_path.with_suffix(".mtl")
    return {
        obj_path: to_obj(example, mtl_path.name).encode("ascii"),
        mtl_path: to_mtl().encode("ascii"),
        truth_path_for(obj_path): to_truth_json(example).encode("ascii"),
    }


def write_example(path, preset: str = "small", seed: int = 0) -> tuple[Path, Path]:
    """Generate ``preset`` and write ``path`` (OBJ), its .mtl and ``*.truth.json``.

    Each file is written through a temporary file and a rename.

    Returns
    -------
    (obj_path, truth_path) : (Path, Path)
    """
    example = generate(preset, seed)
    files = example_files(example, path)
    for p, data in files.items():
        atomic_write_bytes(p, data, stage=STAGE)
    return Path(path), truth_path_for(path)
