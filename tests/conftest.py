import os
import sys

import numpy as np
import pytest

sys.path.insert(0, os.path.dirname(__file__))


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
