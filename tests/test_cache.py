"""The bake cache (vegbake/cache.py): byte-identical outputs, hits, bounds, corruption, batch."""

import hashlib
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from vegbake.bake.leafcache import KIND, procedural_leaf_bake
from vegbake.cache import Cache, default_cache_dir, open_cache
from vegbake.cli import main
from vegbake.examples import write_example

ROOT = Path(__file__).resolve().parents[1]


def _sha(p):
    return hashlib.sha256(Path(p).read_bytes()).hexdigest()


def _build(src, out, *extra):
    with pytest.raises(SystemExit) as exc:
        main(["build", str(src), "-o", str(out), "--no-ao", "--leaf-size", "64", "--noise-size",
              "16", "--json", *map(str, extra)])
    assert exc.value.code == 0


@pytest.fixture(scope="module")
def tree(tmp_path_factory):
    d = tmp_path_factory.mktemp("cache_tree")
    write_example(d / "t.obj", "small", 0)
    return d / "t.obj"


def _report(capsys):
    out = capsys.readouterr().out
    return json.loads(out[out.index("{"):])


def test_outputs_are_byte_identical_cold_warm_and_without_cache(tree, tmp_path, capsys):
    cache = tmp_path / "cache"
    _build(tree, tmp_path / "nocache.glb", "--no-cache")
    assert _report(capsys)["counts"]["leaf_cache_hit"] is False
    _build(tree, tmp_path / "cold.glb", "--cache-dir", cache)
    assert _report(capsys)["counts"]["leaf_cache_hit"] is False
    entries = list((cache / KIND).glob("*.npz"))
    assert len(entries) == 1
    _build(tree, tmp_path / "warm.glb", "--cache-dir", cache)
    assert _report(capsys)["counts"]["leaf_cache_hit"] is True
    assert _sha(tmp_path / "nocache.glb") == _sha(tmp_path / "cold.glb") == _sha(tmp_path / "warm.glb")
    # another seed or size is another entry, never a wrong hit
    _build(tree, tmp_path / "seed1.glb", "--cache-dir", cache, "--seed", "1")
    assert _report(capsys)["counts"]["leaf_cache_hit"] is False
    assert len(list((cache / KIND).glob("*.npz"))) == 2


def test_a_hit_returns_the_arrays_a_fresh_bake_makes(tmp_path):
    cache = Cache(tmp_path)
    fresh, hit = procedural_leaf_bake(32, 3, cache=cache)
    assert not hit
    again, hit = procedural_leaf_bake(32, 3, cache=cache)
    assert hit
    assert again.images.keys() == fresh.images.keys()
    for k in fresh.images:
        assert again.images[k].dtype == fresh.images[k].dtype
        assert np.array_equal(again.images[k], fresh.images[k]), k
    assert np.array_equal(again.hl2_scale, fresh.hl2_scale)
    assert list(again.params) == list(fresh.params)  # key order too: it is written as is
    assert again.params == fresh.params


def test_a_corrupt_or_truncated_entry_is_a_miss_and_is_replaced(tmp_path):
    cache = Cache(tmp_path)
    ref, _ = procedural_leaf_bake(32, 0, cache=cache)
    (entry,) = (tmp_path / KIND).glob("*.npz")
    data = entry.read_bytes()
    for bad in (data[: len(data) // 2], b"not a zip at all", b""):
        entry.write_bytes(bad)
        bake, hit = procedural_leaf_bake(32, 0, cache=cache)
        assert not hit
        assert np.array_equal(bake.images["front_hl2"], ref.images["front_hl2"])
        assert procedural_leaf_bake(32, 0, cache=cache)[1]  # rewritten whole


def test_the_cache_stays_under_its_bound_least_recently_used_first(tmp_path):
    cache = Cache(tmp_path, max_bytes=1)
    arr = {"a": np.zeros(1000, np.uint8)}
    paths = []
    for i in range(3):
        paths.append(cache.put("k", {"i": i}, {}, arr))
        os.utime(paths[-1], (1000 + i, 1000 + i))
    # the bound is one byte: only the newest entry survives each store
    assert [p.exists() for p in paths] == [False, False, True]
    big = Cache(tmp_path, max_bytes=10**6)
    a = big.put("k", {"i": 10}, {}, arr)
    b = big.put("k", {"i": 11}, {}, arr)
    os.utime(a, (2000, 2000))
    os.utime(b, (3000, 3000))
    assert big.get("k", {"i": 10}) is not None  # a hit makes 10 the most recent
    small = Cache(tmp_path, max_bytes=a.stat().st_size + b.stat().st_size)
    small.put("k", {"i": 12}, {}, arr)
    assert a.exists() and not b.exists()


def test_foreign_files_in_the_cache_folder_are_never_removed(tmp_path):
    other = tmp_path / "bpy-4.2" / "data.npz"
    other.parent.mkdir()
    other.write_bytes(b"x" * 5000)
    cache = Cache(tmp_path, max_bytes=1)
    for i in range(2):
        cache.put("k", {"i": i}, {}, {"a": np.zeros(10)})
    assert other.exists()


def test_an_unwritable_cache_does_not_fail_the_build(tree, tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("a file where the cache folder should be")
    _build(tree, tmp_path / "a.glb", "--cache-dir", blocker / "sub")
    assert _report(capsys)["counts"]["leaf_cache_hit"] is False
    assert (tmp_path / "a.glb").is_file()


def test_default_dir_follows_the_environment(monkeypatch, tmp_path):
    monkeypatch.setenv("VEGBAKE_CACHE_DIR", str(tmp_path / "c"))
    assert default_cache_dir() == tmp_path / "c"
    monkeypatch.setenv("VEGBAKE_CACHE_DIR", "off")
    assert default_cache_dir() is None and open_cache() is None
    monkeypatch.delenv("VEGBAKE_CACHE_DIR")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert default_cache_dir() == tmp_path / "xdg" / "vegbake"
    assert open_cache(enabled=False) is None


def test_concurrent_writers_leave_one_whole_entry(tmp_path):
    code = ("import sys; from vegbake.bake.leafcache import procedural_leaf_bake; "
            "from vegbake.cache import Cache; procedural_leaf_bake(48, 5, cache=Cache(sys.argv[1]))")
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    procs = [subprocess.Popen([sys.executable, "-c", code, str(tmp_path)], env=env)
             for _ in range(3)]
    assert [p.wait(timeout=300) for p in procs] == [0, 0, 0]
    assert len(list((tmp_path / KIND).glob("*.npz"))) == 1
    assert not list((tmp_path / KIND).glob(".*.tmp"))
    assert procedural_leaf_bake(48, 5, cache=Cache(tmp_path))[1]


def test_batch_of_up_to_date_outputs_starts_no_cluster(tmp_path, monkeypatch, capsys):
    import vegbake.cli.batch as cli_batch

    for i in range(4):
        write_example(tmp_path / "trees" / f"t{i}.obj", "small", i)
    fast = ["--no-ao", "--no-translucency", "--noise-size", "16", "-q"]
    for i in range(4):
        with pytest.raises(SystemExit) as exc:
            main(["build", str(tmp_path / "trees" / f"t{i}.obj"), "-o",
                  str(tmp_path / "out" / f"t{i}.glb"), *fast])
        assert exc.value.code == 0

    def no_cluster(n):
        raise AssertionError("a cluster was started although every output is up to date")

    monkeypatch.setattr(cli_batch, "_local_client", no_cluster)
    with pytest.raises(SystemExit) as exc:
        main(["batch", str(tmp_path / "trees"), "-o", str(tmp_path / "out"), "--json", *fast[:-1]])
    assert exc.value.code == 0
    recs = [json.loads(line) for line in capsys.readouterr().out.splitlines()
            if line.startswith("{")]
    assert [r["status"] for r in recs if r["record"] == "tree"] == ["skipped"] * 4
    (summary,) = [r for r in recs if r["record"] == "summary"]
    assert summary["skipped"] == 4 and summary["built"] == 0 and summary["workers"] == 0
