"""Image reading through OpenImageIO and the deterministic PNG encoder."""

import numpy as np
import pytest

from vegbake.errors import ExportError, InputError
from vegbake.io.images import encode_png, image_is_float, quantize, read_image


@pytest.mark.parametrize("bits", [8, 16])
@pytest.mark.parametrize("channels", [1, 2, 3, 4])
def test_png_round_trip(tmp_path, rng, bits, channels):
    a = rng.random((23, 41, channels)).astype(np.float32)
    data = encode_png(a, bits)
    assert data == encode_png(a.copy(), bits)                 # deterministic
    p = tmp_path / "x.png"
    p.write_bytes(data)
    back = read_image(p)
    assert back.shape == a.shape and back.dtype == np.float32
    np.testing.assert_allclose(back, quantize(a, bits) / ((1 << bits) - 1), atol=1e-6)
    assert not image_is_float(p)


def test_png_grey_2d_and_channels(tmp_path):
    a = np.linspace(0, 1, 12, dtype=np.float32).reshape(3, 4)
    p = tmp_path / "g.png"
    p.write_bytes(encode_png(a, 16))
    assert read_image(p).shape == (3, 4, 1)
    rgba = read_image(p, channels=4)
    assert rgba.shape == (3, 4, 4) and np.all(rgba[..., 3] == 1)
    np.testing.assert_allclose(rgba[..., 0], rgba[..., 2])


def test_float_exr_and_tiff_raw(tmp_path):
    import OpenImageIO as oiio

    a = np.array([[0.0, 0.25], [1.5, 3.0]], np.float32)[..., None]
    for name in ("t.exr", "t.tif"):
        p = tmp_path / name
        out = oiio.ImageOutput.create(str(p))
        out.open(str(p), oiio.ImageSpec(2, 2, 1, oiio.FLOAT))
        out.write_image(a)
        out.close()
        assert image_is_float(p)
        np.testing.assert_allclose(read_image(p)[..., 0], a[..., 0])    # raw, not clipped


def test_16bit_tiff(tmp_path):
    import OpenImageIO as oiio

    a = (np.arange(6, dtype=np.uint16).reshape(2, 3, 1) * 10000)
    p = tmp_path / "t16.tif"
    out = oiio.ImageOutput.create(str(p))
    out.open(str(p), oiio.ImageSpec(3, 2, 1, oiio.UINT16))
    out.write_image(a)
    out.close()
    np.testing.assert_allclose(read_image(p)[..., 0], a[..., 0] / 65535.0, atol=1e-6)


def test_read_errors_are_one_line(tmp_path):
    with pytest.raises(InputError) as exc:
        read_image(tmp_path / "missing.png")
    assert exc.value.stage == "leaf" and "missing.png" in exc.value.path
    assert "\n" not in str(exc.value) and exc.value.fix
    bad = tmp_path / "bad.png"
    bad.write_bytes(b"not an image at all")
    with pytest.raises(InputError) as exc:
        read_image(bad)
    assert "\n" not in str(exc.value)
    p = tmp_path / "rgb.png"
    p.write_bytes(encode_png(np.zeros((2, 2, 2)), 8))
    with pytest.raises(InputError):
        read_image(p, channels=5)


def test_encode_errors():
    with pytest.raises(ExportError):
        encode_png(np.zeros((2, 2, 5)))
    with pytest.raises(ExportError):
        encode_png(np.zeros((2, 2)), bits=12)
    with pytest.raises(ExportError):
        encode_png(np.full((2, 2), np.nan))
