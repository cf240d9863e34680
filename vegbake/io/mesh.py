"""From a reader's :class:`~vegbake.io.source.Source` to the trunk and leaves meshes.

Objects are chosen by override name or keyword (:data:`TRUNK_KEYWORDS`,
:data:`LEAF_KEYWORDS`); degenerate and duplicate triangles are dropped (counted warnings);
glTF-style vertices are made from the unique (position, uv, normal) corners in
first-occurrence order; missing UVs are zeros and missing normals area weighted.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np

from ..errors import InvalidMeshError, OptionsError
from ..options import LoadOptions
from ..pipeline import Context
from ..tree import Mesh, Tree
from .axes import ROTATIONS, apply_frame, detect_up
from .frame import MIN_DETECT_VERTICES, check_units, turn, warn_axis
from .source import STAGE, Part, Source

__all__ = ["assemble", "TRUNK_KEYWORDS", "LEAF_KEYWORDS", "DEGENERATE_RTOL", "MAX_COORDINATE",
           "MIN_TREE_SIZE", "MAX_TREE_SIZE", "FLOAT32_STEPS"]

#: Object or material names containing one of these (case-insensitive) are the trunk.
TRUNK_KEYWORDS = ("trunk", "bark", "branch", "stem", "wood")
#: Object or material names containing one of these (case-insensitive) are the leaves.
LEAF_KEYWORDS = ("leaf", "leaves", "foliage", "needle")
#: A triangle is degenerate when |cross| <= this * (longest edge)^2 (collinear corners).
DEGENERATE_RTOL = 1e-12
#: Largest coordinate (metres, after --scale) accepted: float32 holds 3.4e38, and the
#: pipeline's derived lengths need headroom.  Measured: the `small` example builds
#: validator-clean at --scale 1e35 (coordinates ~6e35).
MAX_COORDINATE = 1e36
#: Smallest trunk (bounding-box diagonal, metres, after --scale) that segments.  Measured:
#: the `small` example (~7 m) builds at --scale 1e-8 and fails at 1e-9 (weld and skeleton
#: tolerances reach float64 rounding); 1e-6 m leaves a margin of ~15x.
MIN_TREE_SIZE = 1e-6
#: Largest trunk (bounding-box diagonal, metres, after --scale): the wind parameters bound
#: lengths to 1000 m (vegbake.wind.params.RANGES); the tallest trees are ~120 m.
MAX_TREE_SIZE = 1000.0
#: A trunk must span at least this many float32 steps at its distance from the origin
#: (exported positions are float32): 4096 steps is 1 mm on a 4 m tree.  A tree placed at
#: map coordinates (5e5 m: 3 cm steps) is refused, one 1 km from the origin is fine.
FLOAT32_STEPS = 2 ** 12

# --------------------------------------------------------------------------- selection


def _has_word(text: str, words) -> bool:
    low = text.lower()
    return any(w in low for w in words)


def _classify_part(part: Part) -> str | None:
    """'leaves', 'trunk' or None; the object name decides before the material."""
    for label in (part.name, *part.aliases, part.material):
        if _has_word(label, LEAF_KEYWORDS):
            return "leaves"
        if _has_word(label, TRUNK_KEYWORDS):
            return "trunk"
    return None


#: How error messages list an object without a name; ``--trunk "(unnamed)"`` selects it.
UNNAMED = "(unnamed)"


def _by_name(parts, wanted: str):
    low = wanted.strip().lower()
    if low == UNNAMED:  # the name the "found:" list offers for faces before any `o`/`g`
        return [p for p in parts if not p.name and not p.aliases]
    hit = [p for p in parts if p.name.lower() == low or any(a.lower() == low for a in p.aliases)]
    return hit or [p for p in parts if p.material.lower() == low]


def _found(src: Source, limit: int = 12) -> str:
    """The object (and extra material) names for an error message, at most ``limit``."""
    names = [o or UNNAMED for o in src.objects]
    mats = sorted({p.material for p in src.parts if p.material and p.material not in names})

    def cut(items):
        more = len(items) - limit
        return ", ".join(items[:limit]) + (f" and {more} more" if more > 0 else "")

    text = cut(names) or "no named objects"
    if mats:
        text += "; materials: " + cut(mats)
    return text


def _select(src: Source, options: LoadOptions, name: str):
    """(trunk parts, leaf parts, ignored parts) by override name or keyword."""
    parts = src.parts
    if src.single_mesh:
        return list(parts), [], []
    with_faces = {p.name for p in parts}
    faceless = [o for o in src.objects if o not in with_faces]

    def override(label, wanted):
        hit = _by_name(parts, wanted)
        if not hit:
            if any(o.lower() == wanted.strip().lower() for o in faceless):
                raise InvalidMeshError(f"{label} object {wanted!r} has no faces",
                                       stage=STAGE, path=name,
                                       fix=f"pass --{label} with an object that has faces "
                                       f"(found: {_found(src)})")
            raise InvalidMeshError(f"has no object named {wanted!r} (found: {_found(src)})",
                                   stage=STAGE, path=name,
                                   fix=f"pass --{label} with one of those names")
        return hit

    def ids(chosen):
        return {id(p) for p in chosen} if chosen else set()

    kinds = [_classify_part(p) for p in parts]
    leaves = override("leaves", options.leaves) if options.leaves is not None else None
    trunk = override("trunk", options.trunk) if options.trunk is not None else None
    if trunk is not None and leaves is not None and ids(trunk) & ids(leaves):
        raise OptionsError(f"--trunk {options.trunk!r} and --leaves {options.leaves!r} name the "
                           "same object", stage=STAGE, path=name,
                           fix="pass two different objects")
    if trunk is None:
        taken = ids(leaves)
        rest = [(p, k) for p, k in zip(parts, kinds) if id(p) not in taken]
        trunk = [p for p, k in rest if k == "trunk"]
        if leaves is None:  # the keyword leaves will be taken: not left for the trunk
            rest = [(p, k) for p, k in rest if k != "leaves"] or rest
        one_left = (bool(rest) and len({p.name for p, _ in rest}) == 1
                    and not any(k for _, k in rest))
        unnamed = bool(rest) and all(not p.name and not p.aliases for p, _ in rest)
        if not trunk and one_left and (options.leaves is not None or not any(kinds) or unnamed):
            # one object left and no names to go by (or an `o` with no name): it is the trunk
            trunk = [p for p, _ in rest]
        if not trunk:
            empty = [o for o in faceless if _has_word(o, TRUNK_KEYWORDS)]
            if empty:
                raise InvalidMeshError(f"trunk object {empty[0]!r} has no faces",
                                       stage=STAGE, path=name,
                                       fix="pass --trunk NAME with an object that has faces")
            raise InvalidMeshError(f"has no trunk object (found: {_found(src)})",
                                   stage=STAGE, path=name, fix="pass --trunk NAME")
    if leaves is None:
        taken = ids(trunk)
        leaves = [p for p, k in zip(parts, kinds) if k == "leaves" and id(p) not in taken]
        if not leaves:
            empty = [o for o in faceless if _has_word(o, LEAF_KEYWORDS)]
            if empty:
                raise InvalidMeshError(f"leaves object {empty[0]!r} has no faces",
                                       stage=STAGE, path=name,
                                       fix="pass --leaves NAME with the leaf object, or "
                                       "remove the empty object")
    taken = ids(trunk) | ids(leaves)
    ignored = [p for p in parts if id(p) not in taken]
    return trunk, leaves, ignored


# --------------------------------------------------------------------------- building


def assemble(src: Source, path: Path, fmt: str, up: str, options: LoadOptions,
              ctx: Context) -> Tree:
    name = str(path)
    n_faces = sum(len(p.corners) for p in src.parts)
    if n_faces == 0:
        skipped = src.counts.get("skipped_geometry", 0)
        found = f"{len(src.positions)} vertices" + (
            f", {skipped} point/line geometries skipped" if skipped else "")
        raise InvalidMeshError(f"has no faces ({found})", stage=STAGE, path=name,
                               fix="export the tree as a triangle mesh")
    for arr, what in ((src.positions, "vertex positions"), (src.uvs, "texture coordinates"),
                      (src.normals, "normals")):
        bad = int(np.count_nonzero(~np.isfinite(arr).all(axis=1))) if arr.size else 0
        if bad:
            raise InvalidMeshError(f"{bad} {what} are not finite (nan or inf)", stage=STAGE,
                                   path=name, fix="fix or re-export the model")

    unit = float(src.unit_m)
    with np.errstate(over="ignore", invalid="ignore"):
        positions = src.positions * (unit * float(options.scale))
    _check_magnitudes(positions, float(options.scale), name)
    normals = src.normals
    # the frame: a given --up-axis, else the file's declared axes, else (after the meshes are
    # built) the axis the geometry shows
    if up != "AUTO":
        frame, how = ROTATIONS[up], "given"
    elif src.frame is not None:
        frame, how = src.frame, "declared"
    else:
        frame, how = None, "detected"
    if frame is not None and not np.array_equal(frame, np.eye(3)):
        positions = apply_frame(positions, frame)
        normals = apply_frame(normals, frame)
        if np.linalg.det(frame) < 0:  # a left-handed file: mirrored, so faces flip
            for p in src.parts:
                p.corners = p.corners[:, ::-1]

    trunk_parts, leaf_parts, ignored = _select(src, options, name)
    if src.single_mesh and options.leaves is not None:
        ctx.warn(STAGE, f"--leaves ignored: a {fmt.upper()} file holds one mesh (the trunk)")
    if ignored:
        names = ", ".join(dict.fromkeys(p.name or p.material or "(unnamed)" for p in ignored))
        ctx.warn(STAGE, f"ignored objects that are neither trunk nor leaves ({names}); "
                 "name them with --trunk/--leaves", len(ignored))
    if src.counts.get("triangulated"):
        ctx.warn(STAGE, "triangulated polygons with more than 3 corners",
                 src.counts["triangulated"])
    if src.counts.get("short_faces"):
        ctx.warn(STAGE, "dropped faces with fewer than 3 corners", src.counts["short_faces"])
    if src.counts.get("unused_vertices"):
        ctx.warn(STAGE, "vertices that no face uses (check the exporter's element counts)",
                 src.counts["unused_vertices"])
    if src.counts.get("skipped_geometry"):
        ctx.warn(STAGE, "skipped geometry without faces (points, lines)",
                 src.counts["skipped_geometry"])

    from .materials_select import select_materials

    materials, part_mats = select_materials(src, trunk_parts, leaf_parts, options, ctx, name)
    stats: dict = {}
    trunk = _build_mesh(positions, src.uvs, normals, trunk_parts, "trunk", ctx, stats, name,
                        part_mats.get("trunk"))
    _check_trunk_size(trunk.positions, float(options.scale), name)
    leaves = None
    if leaf_parts:
        leaves = _build_mesh(positions, src.uvs, normals, leaf_parts, "leaves", ctx, stats, name,
                             part_mats.get("leaves"))
        if not options.keep_leaf_normals:
            leaves = _own_card_normals(leaves, ctx, stats)
    guess = detect_up(trunk.positions, trunk.faces, None if leaves is None else leaves.positions)
    if how == "detected" and not (guess.evident and trunk.n_vertices >= MIN_DETECT_VERTICES):
        how = "default"  # nothing tree-like to go by (a test mesh, a flat card): +Y
    if how in ("detected", "default"):
        axis = guess.axis if how == "detected" else "Y"
        if axis != "Y":
            trunk, leaves = turn(trunk, axis), (None if leaves is None else turn(leaves, axis))
    else:
        axis = up if how == "given" else (src.declared_up or "Y")
        if guess.evident and guess.axis != "Y":
            warn_axis(ctx, guess, frame, how, axis, fmt)
    height = check_units(ctx, trunk, leaves, unit, float(options.scale))

    meta = {
        "format": fmt,
        "up_axis": axis,
        "up_axis_from": how,
        "declared_up_axis": src.declared_up,
        "evident_up_axis": guess.axis,
        "evident_up_cosine": round(guess.cosine, 6),
        "unit_m": unit,
        "height_m": height,
        "scale": float(options.scale),
        "objects": [o or "(unnamed)" for o in src.objects],
        "materials": list(dict.fromkeys(p.material for p in src.parts if p.material)),
        "trunk_objects": _labels(trunk_parts),
        "leaf_objects": _labels(leaf_parts),
        "ignored_objects": _labels(ignored),
        "source_vertices": int(len(src.positions)),
        "source_faces": int(n_faces),
        "triangulated_polygons": int(src.counts.get("triangulated", 0)),
        "dropped_short_faces": int(src.counts.get("short_faces", 0)),
        "trunk_vertices": trunk.n_vertices,
        "trunk_triangles": trunk.n_faces,
        "leaf_vertices": leaves.n_vertices if leaves is not None else 0,
        "leaf_triangles": leaves.n_faces if leaves is not None else 0,
    }
    for key in ("dropped_degenerate", "dropped_duplicate", "filled_uvs", "computed_normals",
                "leaf_normals_replaced"):
        meta[key] = int(stats.get(key, 0))
    return Tree(source=name, trunk=trunk, leaves=leaves, meta=meta, materials=materials)


def _own_card_normals(leaves: Mesh, ctx: Context, stats: dict) -> Mesh:
    """Leaf vertex normals more than 45 degrees off their card's plane (ez-tree's crossed
    quads share one normal) become the card's own (vegbake/geometry/cards.py)."""
    from ..geometry.cards import MAX_BEND_DEG, card_normals

    fixed, bent = card_normals(leaves.positions, leaves.normals, leaves.faces)
    stats["leaf_normals_replaced"] = bent
    if not bent:
        return leaves
    ctx.log(STAGE, f"{bent} of {len(leaves.positions)} leaf vertex normals lay more than "
                   f"{MAX_BEND_DEG:g} degrees off their card's plane: they are now the card's "
                   "own normal")
    return dataclasses.replace(leaves, normals=fixed, tangents=None)


def _check_magnitudes(positions: np.ndarray, scale: float, name: str) -> None:
    """Refuse coordinates float32 cannot hold (after ``--scale``)."""
    if positions.size == 0:
        return
    big = float(np.max(np.abs(positions))) if np.isfinite(positions).all() else math.inf
    if big > MAX_COORDINATE:
        fix = ("pass a smaller --scale" if scale > 1 else
               "re-export the model in metres (or pass --scale 0.01 for centimetres)")
        raise InvalidMeshError(f"coordinates reach {big:.3g} m after --scale {scale:g}; "
                               f"vegbake writes float32 and accepts up to {MAX_COORDINATE:.0e} m",
                               stage=STAGE, path=name, fix=fix)


def _check_trunk_size(positions: np.ndarray, scale: float, name: str) -> None:
    """Refuse a trunk too small to segment, too large for the wind's length bounds, or too
    far from the origin for float32 to resolve; suggest the --scale (or the move) that fixes it."""
    lo, hi = positions.min(axis=0), positions.max(axis=0)
    size = float(np.linalg.norm(hi - lo))
    raw = size / scale  # in file units

    def scale_hint():
        if raw > 0 and math.isfinite(raw):
            k = round(math.log10(5.0 / raw))  # the power of ten that makes it ~0.5-50 m
            return f"pass --scale {10.0 ** k:g} (the file's trunk is {raw:.3g} units across)"
        return "the trunk has no extent; check the model"

    if size < MIN_TREE_SIZE:
        raise InvalidMeshError(f"the trunk is {size:.3g} m across after --scale {scale:g}, too "
                               f"small to segment (the smallest is {MIN_TREE_SIZE:g} m)",
                               stage=STAGE, path=name, fix=scale_hint())
    if size > MAX_TREE_SIZE:
        raise InvalidMeshError(f"the trunk is {size:.3g} m across after --scale {scale:g}; vegbake "
                               f"models trees up to {MAX_TREE_SIZE:g} m (the wind's length "
                               "bounds)", stage=STAGE, path=name, fix=scale_hint())
    far = float(np.max(np.abs(positions)))
    if size < FLOAT32_STEPS * np.spacing(np.float32(far)):
        raise InvalidMeshError(f"the trunk is {size:.3g} m across but sits {far:.3g} m from the "
                               f"origin, where float32 resolves only "
                               f"{float(np.spacing(np.float32(far))):.3g} m", stage=STAGE,
                               path=name, fix="move the model to the origin before export")


def _labels(parts) -> list:
    return list(dict.fromkeys(p.name or p.material or "(unnamed)" for p in parts))


def _corner_keys(c: np.ndarray, n_v: int, n_t: int, n_n: int) -> np.ndarray:
    """One int64 per (v, vt, vn) corner triple (absent uv/normal = -1)."""
    c = c.reshape(-1, 3)
    if (n_v + 1) * (n_t + 1) * (n_n + 1) < 2 ** 62:
        return (c[:, 0] * (n_t + 1) + (c[:, 1] + 1)) * (n_n + 1) + (c[:, 2] + 1)
    # too many for one integer: rank the rows instead
    _, inv = np.unique(c, axis=0, return_inverse=True)
    return inv.reshape(-1).astype(np.int64)


def _first_of_each_set(faces: np.ndarray, n_vertices: int) -> np.ndarray:
    """(m,) bool: the triangle is the first with its (unordered) vertex set."""
    if len(faces) == 0:
        return np.zeros(0, bool)
    srt = np.sort(faces, axis=1)
    if n_vertices < 2 ** 21:
        key = (srt[:, 0] * n_vertices + srt[:, 1]) * n_vertices + srt[:, 2]
        _, first = np.unique(key, return_index=True)
    else:
        _, first = np.unique(srt, axis=0, return_index=True)
    keep = np.zeros(len(faces), bool)
    keep[first] = True
    return keep


def _first_order_unique(keys: np.ndarray):
    """np.unique in first-occurrence order: (first index per unique, inverse)."""
    uniq, first, inv = np.unique(keys, return_index=True, return_inverse=True)
    order = np.argsort(first, kind="stable")
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    return first[order], rank[inv.reshape(-1)]


def _build_mesh(positions, uvs, normals, parts, label, ctx, stats, name, part_mats=None) -> Mesh:
    """Merge parts, drop bad triangles, and make glTF vertices.

    ``part_mats`` (one index into ``Tree.materials`` per part, or None) gives the mesh's
    ``face_material``.
    """
    corners = np.concatenate([p.corners for p in parts])
    face_mat = None
    if part_mats is not None:
        face_mat = np.repeat(np.asarray(part_mats, np.int64), [len(p.corners) for p in parts])
    names = list(dict.fromkeys(p.name or p.material or "(unnamed)" for p in parts))
    obj = "+".join(names) if len(names) <= 4 else f"{names[0]}+... ({len(names)} objects)"
    material = "+".join(dict.fromkeys(p.material for p in parts if p.material))
    n_in = len(corners)

    # degenerate: a repeated position index, or (near) collinear corners
    v = corners[..., 0]
    repeated = (v[:, 0] == v[:, 1]) | (v[:, 1] == v[:, 2]) | (v[:, 0] == v[:, 2])
    p = positions[v]
    e1, e2, e3 = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0], p[:, 2] - p[:, 1]
    cross = np.linalg.norm(np.cross(e1, e2), axis=1)
    longest = np.max(np.stack([np.einsum("ij,ij->i", e, e) for e in (e1, e2, e3)]), axis=0)
    degenerate = repeated | (cross <= DEGENERATE_RTOL * longest)
    n_degen = int(degenerate.sum())
    corners = corners[~degenerate]
    if face_mat is not None:
        face_mat = face_mat[~degenerate]

    # glTF vertices: unique (v, vt, vn) corners, first-occurrence order
    keys = _corner_keys(corners, len(positions), len(uvs), len(normals))
    first, inverse = _first_order_unique(keys)
    flat = corners.reshape(-1, 3)[first]  # (v, vt, vn) of each output vertex
    faces = inverse.reshape(-1, 3).astype(np.int64)

    # duplicate: the same set of glTF vertices as an earlier triangle (any winding).  Its
    # vertices all belong to the kept one, so no vertex becomes unused.
    keep = _first_of_each_set(faces, len(first))
    n_dup = int(len(faces) - keep.sum())
    corners, faces = corners[keep], faces[keep]
    if face_mat is not None:
        face_mat = face_mat[keep]
    if len(faces) == 0:
        raise InvalidMeshError(f"the {label} ({obj}) has no usable triangles ({n_in} faces, "
                               f"{n_degen} degenerate, {n_dup} duplicate)", stage=STAGE,
                               path=name, fix="re-export the model")
    if n_degen:
        ctx.warn(STAGE, "dropped degenerate triangles (repeated vertex or zero area)", n_degen)
    if n_dup:
        ctx.warn(STAGE, "dropped duplicate triangles (same vertices as an earlier one)", n_dup)
    stats["dropped_degenerate"] = stats.get("dropped_degenerate", 0) + n_degen
    stats["dropped_duplicate"] = stats.get("dropped_duplicate", 0) + n_dup

    out_pos = positions[flat[:, 0]]

    out_uv = np.zeros((len(flat), 2))
    has_uv = flat[:, 1] >= 0
    out_uv[has_uv] = uvs[flat[has_uv, 1]]
    n_fill = int(np.count_nonzero(~has_uv))
    if n_fill:
        ctx.warn(STAGE, f"{label} vertices without UVs: set to (0, 0)", n_fill)
    stats["filled_uvs"] = stats.get("filled_uvs", 0) + n_fill

    out_n = np.zeros((len(flat), 3))
    has_n = flat[:, 2] >= 0
    out_n[has_n] = normals[flat[has_n, 2]]
    length = np.linalg.norm(out_n, axis=1)
    need = ~has_n | (length <= 1e-12)
    ok = ~need
    out_n[ok] /= length[ok, None]
    n_comp = int(np.count_nonzero(need))
    if n_comp:
        smooth = _area_weighted_normals(positions, corners[..., 0])
        out_n[need] = smooth[flat[need, 0]]
        ctx.warn(STAGE, f"{label} vertices without normals: computed area-weighted normals", n_comp)
    stats["computed_normals"] = stats.get("computed_normals", 0) + n_comp
    return Mesh(positions=out_pos, normals=out_n, uvs=out_uv, faces=faces, name=obj,
                material=material, face_material=face_mat)


def _area_weighted_normals(positions: np.ndarray, tri: np.ndarray) -> np.ndarray:
    """(n, 3) unit normals per source position, area weighted over ``tri`` (t, 3).

    Positions no triangle touches (or whose faces cancel) get +Y.
    """
    p = positions[tri]
    fn = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])  # length = 2 * area
    acc = np.zeros((len(positions), 3))
    for j in range(3):
        np.add.at(acc, tri[:, j], fn) if len(tri) < 4096 else _scatter_add(acc, tri[:, j], fn)
    length = np.linalg.norm(acc, axis=1)
    out = np.zeros_like(acc)
    out[:, 1] = 1.0
    ok = length > 1e-300
    out[ok] = acc[ok] / length[ok, None]
    return out


def _scatter_add(acc: np.ndarray, index: np.ndarray, values: np.ndarray) -> None:
    """acc[index] += values with repeats, via bincount (faster than np.add.at)."""
    for k in range(acc.shape[1]):
        acc[:, k] += np.bincount(index, weights=values[:, k], minlength=len(acc))
