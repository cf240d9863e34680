"""Procedural example trees with ground truth (the test and demo input).

The generator builds trees the way XFrog-style generators export them (paper §5.1.1):
one ``Trunk`` object in which every branch is a separate open tube of triangles, and one
``Leaves`` object in which every leaf is a separate quad.  Nothing in the trunk is
connected by index across branches, so segmentation by connected components recovers
the branches; the hierarchy must be recovered from where the tubes touch.  The ground
truth (which branch is whose child, which leaf sits on which twig, face ranges) is
returned beside the mesh so every later stage can be tested against it.

Geometry
--------
* Frames: glTF, right handed, +Y up, metres.
* A branch is ``rings`` rings of ``sides + 1`` vertices around a curved centre line
  (gravitropism plus a little wiggle); the radius tapers from base to tip.  The last
  vertex of a ring duplicates the first one's position with ``u = 1`` (the UV seam is
  split as exporters do), so a branch is only connected after welding by position.
  Normals are the outward radial directions.
* A side branch's base ring centre lies on its parent's surface, pushed into the parent
  by :data:`PUSH_IN` times its own base radius, at an arc length between
  :data:`ATTACH_MIN` and :data:`ATTACH_MAX` of the parent's length, leaving at 30-75
  degrees from the parent's axis, with a base radius below :data:`MAX_RADIUS_RATIO`
  times the parent's radius there.
* A continuation (chained stems) starts at its parent's tip ring centre, in its tip
  direction, with the parent's tip radius; its ring is turned by half a side against the
  parent's tip ring, so welding by position does not merge the two.
* Every branch is a chain of capsules (ring centre to ring centre, radius of the larger
  ring).  A new branch whose capsules come within ``(1 + COLLISION_MARGIN)`` times the
  radii sum of any branch other than its parent or its own children is re-drawn (up to
  :data:`RETRIES` times) or dropped, so the only tube a branch's base touches is its
  parent's: the parent is unambiguous.
* A leaf is a quad whose short bottom (petiole) edge midpoint lies on its twig's surface;
  a leaf whose nearest trunk vertex does not belong to its own twig (with a margin:
  :data:`LEAF_MARGIN`) is re-drawn or dropped.

Texture coordinates
-------------------
:class:`ExampleTree` holds UVs in the glTF convention of :class:`vegbake.tree.Mesh`
(``v`` down from the image top): a leaf has ``v = 1`` at the petiole end (the image
bottom) and ``v = 0`` at its tip, ``u`` from 0 to 1 across.  The OBJ file stores the
OBJ/OpenGL convention, ``vt u (1 - v)``, so in the file the petiole end has ``v = 0``;
a loader that flips ``v`` back (as glTF export requires) gets the arrays held here.
Bark: ``u`` goes once around the circumference, ``v`` along the length in units of the
branch's base circumference (so bark texels stay square).

Ground truth (``tree.obj`` -> ``tree.truth.json``)
--------------------------------------------------
``{"preset", "seed", "up": "Y", "branches": [...], "leaves": [...]}``; a branch is
``{"id", "parent" (-1 for stems), "level", "continuation", "face_start", "face_end",
"base", "tip", "base_radius", "length", "attach_s", "sides", "rings"}`` with half-open
face ranges into the Trunk object's faces in file order; a leaf is ``{"id", "branch",
"face_start", "face_end", "petiole"}`` (face range into the Leaves object's faces; the
petiole midpoint).  Stems are level 0, a side
branch is its parent's level + 1, a continuation keeps its parent's level.  Branch ids
are the order of writing, and a parent always precedes its children.

Modules: :mod:`.presets` (the recipes), :mod:`.growth` (the generator and its geometry
rules), :mod:`.files` (OBJ, MTL and ground-truth JSON).
"""

from __future__ import annotations

from .files import example_files, to_mtl, to_obj, to_truth_json, truth_path_for, write_example
from .branches import COLLISION_MARGIN, RETRIES
from .foliage import LEAF_MARGIN, LEAF_NEIGHBOURS
from .growth import (ANGLE_RANGE, ATTACH_MAX, ATTACH_MIN, GOLDEN_ANGLE, MAX_RADIUS_RATIO, PUSH_IN,
                     ExampleTree, generate)
from .presets import PRESETS, STAGE, LeafSpec, LevelSpec, Preset, StemSpec

__all__ = [
    "StemSpec",
    "LevelSpec",
    "LeafSpec",
    "Preset",
    "PRESETS",
    "ExampleTree",
    "generate",
    "to_obj",
    "to_mtl",
    "to_truth_json",
    "example_files",
    "truth_path_for",
    "write_example",
]
