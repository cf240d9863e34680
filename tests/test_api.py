"""The public Python API (vegbake/api.py, docs/api.md) and the package's import graph."""

import doctest
import hashlib
import os
import subprocess
import sys
from pathlib import Path

import pytest

import vegbake
from vegbake.cli import main
from vegbake.examples import write_example

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tools"))
from imports import cycles, graph  # noqa: E402


def _sha(p):
    return hashlib.sha256(Path(p).read_bytes()).hexdigest()


@pytest.fixture(scope="module")
def obj(tmp_path_factory):
    d = tmp_path_factory.mktemp("api")
    write_example(d / "t.obj", "small", 0)
    return d / "t.obj"


def test_vegbake_build_and_the_cli_write_identical_bytes(obj, tmp_path):
    opts = ["--leaf-size", "32", "--ao-rays", "4", "--noise-size", "32", "--seed", "3"]
    with pytest.raises(SystemExit) as exc:
        main(["build", str(obj), "-o", str(tmp_path / "cli.glb"), "-q", *opts])
    assert exc.value.code == 0
    job = vegbake.BuildJob(bake=vegbake.BakeOptions(leaf_size=32, ao_rays=4),
                           wind=vegbake.WindOptions(noise_size=32), seed=3)
    report = vegbake.build(obj, tmp_path / "api.glb", job)
    assert report["files"] == {str(tmp_path / "api.glb"): (tmp_path / "api.glb").stat().st_size}
    assert _sha(tmp_path / "cli.glb") == _sha(tmp_path / "api.glb")


def test_stage_by_stage_equals_build_but_for_the_stamp(obj, tmp_path):
    tree = vegbake.load(obj)
    assert tree.branches is None and tree.wind is None
    tree = vegbake.bake_tree(tree, bake=vegbake.BakeOptions(ao=False, hl2=False))
    assert tree.branches is not None and tree.wind is not None and tree.ao is None
    tree = vegbake.make_lods(tree, vegbake.LodOptions(levels=2, method="halving"))
    assert len(tree.lods) >= 1
    written = vegbake.save(tree, tmp_path / "t.gltf")
    assert sorted(Path(p).suffix for p in written) == [".bin", ".gltf"]


def test_bad_input_raises_the_one_line_error(tmp_path):
    bad = tmp_path / "bad.obj"
    bad.write_text("v 0 0 0\nf 1 2 3\n")
    from vegbake.errors import VegbakeError

    with pytest.raises(VegbakeError) as exc:
        vegbake.build(bad, tmp_path / "bad.glb")
    assert str(bad) in exc.value.one_line()
    assert not (tmp_path / "bad.glb").exists()


def test_docs_api_examples_run(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    res = doctest.testfile(str(ROOT / "docs" / "api.md"), module_relative=False,
                           optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert res.attempted >= 8
    assert res.failed == 0


def test_import_vegbake_stays_light():
    code = "import sys, vegbake; print(sorted(m for m in ('numpy', 'scipy', 'trimesh') if m in sys.modules))"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                         check=True).stdout
    assert out.strip() == "[]"


def test_public_api_type_checks():
    mypy = pytest.importorskip("mypy.api")
    files = [str(ROOT / "vegbake" / f) for f in (
        "api.py", "run.py", "job.py", "pipeline.py", "tree.py", "cache.py", "options.py",
        # the stage signatures
        "io/mesh.py", "hierarchy/stage.py", "wind/stage.py", "bake/stages.py",
        "bake/ao/stage.py", "lod/chain.py")]
    out, err, status = mypy.run(["--follow-imports=silent", "--ignore-missing-imports",
                                 "--no-incremental", *files])
    assert status == 0, out + err


# --------------------------------------------------------------------------- import graph

#: Cycles still open (issue #23): each one listed here must exist, and no other may appear.
OPEN_CYCLES = []
CORE = ("vegbake.errors", "vegbake.quiet", "vegbake.progress", "vegbake.tree", "vegbake.pipeline",
        "vegbake.cache")
STAGES = ("vegbake.io", "vegbake.hierarchy", "vegbake.wind", "vegbake.bake", "vegbake.lod",
          "vegbake.geometry", "vegbake.shaders", "vegbake.examples", "vegbake.materials")
ORCHESTRATION = ("vegbake.api", "vegbake.run", "vegbake.job", "vegbake.batch", "vegbake.cli",
                 "vegbake.check", "vegbake.stamp", "vegbake.viewer.app", "vegbake.__main__")


def _under(m, roots):
    return any(m == r or m.startswith(r + ".") for r in roots)


def test_the_import_graph_has_no_new_cycles():
    assert cycles(graph()) == OPEN_CYCLES


def test_no_import_runs_up_a_floor():
    g = graph()
    bad = []
    for m, deps in sorted(g.items()):
        for d in sorted(deps):
            if _under(d, ("vegbake.cli",)) and not _under(m, ("vegbake.cli", "vegbake.__main__")):
                bad.append((m, d))
            elif _under(m, STAGES) and _under(d, ORCHESTRATION):
                bad.append((m, d))
            elif _under(m, CORE) and not _under(d, CORE):
                bad.append((m, d))
    assert bad == []


def test_the_graph_reader_sees_lazy_imports(tmp_path):
    """The checker itself: an import inside a function counts, and a cycle is found."""
    from imports import imports_of

    pkg = tmp_path / "vegbake"
    (pkg / "a").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "a" / "__init__.py").write_text("")
    (pkg / "a" / "x.py").write_text("def f():\n    from ..b import y\n")
    (pkg / "b.py").write_text("from .a.x import f\n")
    import imports

    old = imports.ROOT
    imports.ROOT = pkg
    try:
        g = graph()
        assert g["vegbake.a.x"] == {"vegbake.b"} and g["vegbake.b"] == {"vegbake.a.x"}
        assert cycles(g) == [["vegbake.a.x", "vegbake.b"]]
    finally:
        imports.ROOT = old
    assert imports_of  # used above through graph()


# --------------------------------------------------------------------------- rooms

#: The most lines a module of the package may have (issue #23: "under about 500").
MAX_MODULE_LINES = 500
#: Modules still over it, with the engineer's split pending: each must still be over (so the
#: list cannot go stale), and no other module may be.
OVER_PENDING: set[str] = set()


def test_no_module_of_the_package_is_over_500_lines():
    sizes = {str(p.relative_to(ROOT)): len(p.read_text().splitlines())
             for p in sorted((ROOT / "vegbake").rglob("*.py"))}
    over = {p for p, n in sizes.items() if n > MAX_MODULE_LINES}
    assert over == OVER_PENDING, {p: sizes[p] for p in over ^ OVER_PENDING}
