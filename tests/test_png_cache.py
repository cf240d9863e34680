"""Encoded PNGs kept in the bake cache (vegbake.io.images.png_cache): the same bytes, read back."""

import hashlib
from pathlib import Path

import numpy as np
import pytest

from vegbake.cache import Cache
from vegbake.cli import main
from vegbake.examples import write_example
from vegbake.io import images
from vegbake.io.images import PNG_CACHE_MIN_BYTES, PNG_KIND, encode_png, png_cache


def _sha(p):
    return hashlib.sha256(Path(p).read_bytes()).hexdigest()


def test_a_cached_png_is_the_bytes_of_a_fresh_encode_and_is_read_back(tmp_path, monkeypatch):
    rng = np.random.default_rng(3)
    img = rng.random((200, 300, 3))  # 1.4 MB of float64: cached
    img[:50] = 0.25  # some structure for zlib
    assert img.nbytes >= PNG_CACHE_MIN_BYTES
    fresh = encode_png(img)
    cache = Cache(tmp_path / "c")
    with png_cache(cache):
        cold = encode_png(img)
        assert len(list((tmp_path / "c" / PNG_KIND).glob("*.npz"))) == 1
        monkeypatch.setattr(images, "_encode_png", lambda *a: pytest.fail("a hit must not encode"))
        warm = encode_png(img)
        img2 = img.copy()
        img2[0, 0, 0] = 0.75  # one value changed: another entry, never the old bytes
        with pytest.raises(pytest.fail.Exception):
            encode_png(img2)
    assert fresh == cold == warm
    # 16-bit and another level are other entries too
    monkeypatch.undo()
    with png_cache(cache):
        assert encode_png(img, 16) == encode_png(img, 16) != fresh
        assert encode_png(img, level=1) == encode_png(img, level=1)
    assert len(list((tmp_path / "c" / PNG_KIND).glob("*.npz"))) == 3


def test_small_images_and_no_cache_are_encoded_every_time(tmp_path):
    small = np.full((16, 16, 3), 0.5)
    cache = Cache(tmp_path / "c")
    with png_cache(cache):
        encode_png(small)
    with png_cache(None):
        encode_png(np.zeros((400, 400, 3)))
    assert not (tmp_path / "c" / PNG_KIND).exists()


def test_a_build_reads_its_textures_back_from_the_cache_with_the_same_bytes(tmp_path, capsys):
    src = tmp_path / "t.obj"
    write_example(src, "small", 0)

    def build(out, *extra):
        with pytest.raises(SystemExit) as exc:
            main(["build", str(src), "-o", str(out), "--no-ao", "--leaf-size", "256", "--noise-size", "16",
                  "-q", *map(str, extra)])
        assert exc.value.code == 0

    cache = tmp_path / "cache"
    build(tmp_path / "none.glb", "--no-cache")
    assert not cache.exists()
    build(tmp_path / "cold.glb", "--cache-dir", cache)
    entries = sorted((cache / PNG_KIND).glob("*.npz"))
    assert len(entries) >= 4  # the leaf set's maps
    build(tmp_path / "warm.glb", "--cache-dir", cache)
    assert sorted((cache / PNG_KIND).glob("*.npz")) == entries  # all hits, nothing new
    assert _sha(tmp_path / "none.glb") == _sha(tmp_path / "cold.glb") == _sha(tmp_path / "warm.glb")
