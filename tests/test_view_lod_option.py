"""`vegbake view --lod K` out of range names the levels the file has in the fix (#review):
on a 3-level file it said "pass --lod auto or --lod 0", as if level 0 were the only one."""

from __future__ import annotations

from types import SimpleNamespace

import pytest

from vegbake.cli.view import _level
from vegbake.errors import OptionsError


@pytest.mark.parametrize("levels, text, fix", [
    (3, "7", "pass --lod auto or --lod 0 .. --lod 2"), (3, "abc", "--lod 0 .. --lod 2"),
    (0, "3", "pass --lod auto or --lod 0")])
def test_out_of_range_lod_names_the_files_levels(levels, text, fix):
    scene = SimpleNamespace(lods=[object()] * levels)
    with pytest.raises(OptionsError) as err:
        _level(text, scene, "tree.glb")
    line = str(err.value)
    assert f"levels 0..{max(levels, 1) - 1}" in line and fix in line, line
    if levels == 0:
        assert ".. --lod" not in line, line


def test_in_range_lod_is_the_level():
    assert _level("2", SimpleNamespace(lods=[object()] * 3), "tree.glb") == 2
