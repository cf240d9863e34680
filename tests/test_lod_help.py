"""`vegbake build --help` on the levels of detail says what the code does (#review).

The default chain (`--lod-chain measured`) ends in the octahedral impostor of lod/impostor.py;
`--impostor` said "four crossed cards" (the impostor before it) and `--lod-ratio` named the
halving chain as the default after the measured chain became it.
"""

from __future__ import annotations

import re

from click.testing import CliRunner

from vegbake.cli import cli
from vegbake.options import LodOptions


def _option_help(name: str) -> str:
    out = CliRunner().invoke(cli, ["build", "--help"], terminal_width=200).output
    m = re.search(rf"^\s+{re.escape(name)}\b.*?(?=^\s+-)", out, re.M | re.S)
    assert m, out
    return " ".join(m.group(0).split())


def test_impostor_help_names_the_octahedral_impostor():
    text = _option_help("--impostor")
    assert "octahedral impostor" in text and "crossed cards" not in text, text


def test_lod_ratio_default_is_not_the_halving_chain():
    assert LodOptions().method == "measured"
    text = _option_help("--lod-ratio")
    assert "default: none" in text and "halving chain]" not in text, text
    assert "default: measured" in _option_help("--lod-chain")


def test_lods_help_says_the_default_what_it_saves_and_costs():
    text = _option_help("--lods")
    assert "default: 4 where a wgpu adapter exists, else 1 with a warning" in text, text
    assert "54.6 %" in text and "1.05-1.16x" in text and "build cache" in text, text
