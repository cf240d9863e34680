import os
import sys

import numpy as np
import pytest

sys.path.insert(0, os.path.dirname(__file__))


@pytest.fixture(scope="session", autouse=True)
def _hermetic_bake_cache(tmp_path_factory):
    """The bake cache (vegbake/cache.py) of this test session: a folder of its own, never the
    user's ~/.cache/vegbake (tests that need another set VEGBAKE_CACHE_DIR or --cache-dir)."""
    old = os.environ.get("VEGBAKE_CACHE_DIR")
    os.environ["VEGBAKE_CACHE_DIR"] = str(tmp_path_factory.mktemp("bake_cache"))
    yield
    if old is None:
        os.environ.pop("VEGBAKE_CACHE_DIR", None)
    else:
        os.environ["VEGBAKE_CACHE_DIR"] = old


@pytest.fixture(scope="session", autouse=True)
def _single_level_builds():
    """Builds without ``--lods`` write one level in this test session (``VEGBAKE_LODS=1``):
    the default chain renders its levels to place them (a measured chain costs several times
    a single-level build), and only the LOD tests, which pass ``--lods`` or unset this,
    test it (tests/test_lod_default.py)."""
    old = os.environ.get("VEGBAKE_LODS")
    os.environ["VEGBAKE_LODS"] = "1"
    yield
    if old is None:
        os.environ.pop("VEGBAKE_LODS", None)
    else:
        os.environ["VEGBAKE_LODS"] = old


@pytest.fixture(autouse=True)
def _strict_numpy():
    old = np.seterr(all="raise", under="ignore")
    yield
    np.seterr(**old)


@pytest.fixture
def rng():
    return np.random.default_rng(1234)


@pytest.fixture(scope="session")
def eztree_corpus(tmp_path_factory):
    """The ez-tree corpus (every preset, 3 seeds), generated once per session (tests/corpus.py)."""
    from corpus import generate

    return generate(tmp_path_factory.mktemp("eztree"))


@pytest.fixture(scope="session")
def eztree_built(eztree_corpus):
    """``{name: (entry, tree, truth, ctx)}``: every corpus tree through hierarchy and wind."""
    from corpus import build

    return {e.name: (e, *build(e)) for e in eztree_corpus}


#: The measured (default) LOD chain's build the LOD consumer tests share: ``small`` without AO,
#: seen from 128 px at the closest (the search's top), 512-texel leaves: 38 s cold at load 14
#: (one build a session; the rungs and the impostor land in this session's bake cache).
MEASURED_CHAIN_ARGS = ("--no-ao", "--lods", "4", "--screen-height", "128", "--leaf-size", "512")


@pytest.fixture(scope="session")
def measured_chain(tmp_path_factory):
    """``{"obj", "glb", "report"}``: ``small`` built with the default chain (``--lods 4``,
    the measured chain, :data:`MEASURED_CHAIN_ARGS`) and its ``--json`` report.  Needs wgpu
    (tests using it are ``requires_gpu``)."""
    import json

    from clirun import run_cli

    d = tmp_path_factory.mktemp("measured_chain")
    obj, glb = d / "small.obj", d / "small.glb"
    code, _, err = run_cli(["example", str(obj), "--preset", "small", "-q"])
    assert code == 0, err
    code, out, err = run_cli(["build", str(obj), "-o", str(glb), *MEASURED_CHAIN_ARGS,
                              "--json", "-q"])
    assert code == 0, err
    return {"obj": obj, "glb": glb, "report": json.loads(out)}


def _impostor_build(tmp, preset, screen_height):
    """``(tree, glb)``: ``preset`` with a halving LOD 1 and the impostor, no AO, 32-texel maps."""
    from lod_build import build_lod
    from vegbake.bake.stages import BakeOptions

    return build_lod(tmp, preset, levels=2, bake=BakeOptions(ao=False, leaf_size=32, bark_size=32),
                     impostor=True, screen_height=screen_height)


@pytest.fixture(scope="session")
def impostor_demo(tmp_path_factory):
    """The demo tree with an impostor drawn up to 30 px (test_impostor*.py): its sway there is
    under half a pixel (0.37 px; 0.62 px at 50 px since the wind turns cross-sections and
    children with their parents)."""
    return _impostor_build(tmp_path_factory.mktemp("impostor_demo"), "demo", 120.0)


@pytest.fixture(scope="session")
def impostor_small(tmp_path_factory):
    """``small`` with an impostor drawn up to 500 px (it sways there; test_impostor*.py)."""
    return _impostor_build(tmp_path_factory.mktemp("impostor_small"), "small", 2000.0)
