"""Levels of detail: a chain of coarser trees that keep LOD 0's wind (docs/lod.md)."""

from .chain import LodLevel, LodOptions, build_levels, level_tree, lod_stage

__all__ = ["LodLevel", "LodOptions", "build_levels", "level_tree", "lod_stage"]
