"""Image codecs: float16-in-PNG depth is bit exact, JPEG colour keeps RGB order."""

import numpy as np
import pytest

from simvo.errors import FormatError
from simvo.io import images


def test_depth_png_roundtrip_is_float16_exact(tmp_path, rng):
    depth = rng.uniform(0.1, 800.0, size=(17, 23)).astype(np.float32)
    images.write_depth_png(tmp_path / "d.PNG", depth)
    back = images.read_depth(tmp_path / "d.PNG")
    np.testing.assert_array_equal(back, depth.astype(np.float16).astype(np.float32))
    import cv2

    raw = cv2.imread(str(tmp_path / "d.PNG"), cv2.IMREAD_UNCHANGED)
    assert raw.dtype == np.uint16  # the raw bits are float16, as in Mid-Air
    np.testing.assert_array_equal(raw.view(np.float16), depth.astype(np.float16))


def test_color_jpeg_keeps_channel_order(tmp_path):
    rgb = np.zeros((32, 32, 3), np.uint8)
    rgb[..., 0] = 250  # pure red
    images.write_color_jpeg(tmp_path / "c.JPEG", rgb)
    back = images.read_color(tmp_path / "c.JPEG")
    assert back.shape == (32, 32, 3) and back[..., 0].mean() > 240 and back[..., 2].mean() < 10


def test_labels_normals_disparity(tmp_path, rng):
    lab = rng.integers(0, 12, (9, 9), dtype=np.uint8)
    images.write_label_png(tmp_path / "s.PNG", lab)
    np.testing.assert_array_equal(images.read_label_png(tmp_path / "s.PNG"), lab)
    n = rng.normal(size=(9, 9, 3))
    n /= np.linalg.norm(n, axis=2, keepdims=True)
    images.write_normals_png(tmp_path / "n.PNG", n)
    assert np.abs(images.read_normals(tmp_path / "n.PNG") - n).max() < 1.0 / 127.5 + 1e-6
    disp = rng.uniform(0, 100, (5, 7))
    images.write_disparity_png(tmp_path / "x.PNG", disp)
    np.testing.assert_array_equal(images.read_disparity(tmp_path / "x.PNG"), disp.astype(np.float16).astype(np.float32))


def test_bad_images(tmp_path):
    (tmp_path / "bad.JPEG").write_bytes(b"garbage")
    with pytest.raises(FormatError, match="cannot decode"):
        images.read_color(tmp_path / "bad.JPEG")
    with pytest.raises(FormatError, match="not found"):
        images.read_depth(tmp_path / "none.PNG")
    images.write_color_jpeg(tmp_path / "c.JPEG", np.zeros((4, 4, 3), np.uint8))
    with pytest.raises(FormatError, match="16-bit"):
        images.read_depth(tmp_path / "c.JPEG")
