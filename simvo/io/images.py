"""Image files as Mid-Air stores them: colour JPEG, float16-in-PNG depth/disparity, class-id PNGs.

Mid-Air depth and stereo disparity are 16-bit PNGs whose raw bits are IEEE float16 values
(depth: Euclidean range from the focal point in metres, not planar z-depth; disparity: pixels
of 1024 px images, see :mod:`simvo.io.midair`); this is decoded by viewing the uint16 pixels
as float16, never by scaling. :func:`simvo.sensors.camera.zdepth_from_range` gives z-depth. OpenCV reads and writes the files (it is already a dependency and
is faster than Pillow for JPEG); colour arrays are RGB in and out of this module.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from simvo.errors import FormatError
from simvo.io.atomic import atomic_write_bytes

JPEG_QUALITY = 95
#: Fast PNG settings: float16 depth does not compress much further at higher levels (measured:
#: 13 KiB at level 1 vs 12 KiB at level 3 for a 512 px depth map) but costs more time.
_PNG_PARAMS = [cv2.IMWRITE_PNG_COMPRESSION, 1, cv2.IMWRITE_PNG_STRATEGY, cv2.IMWRITE_PNG_STRATEGY_FILTERED]


def _imread(path, flags) -> np.ndarray:
    path = Path(path)
    if not path.is_file():
        raise FormatError(f"image not found: {path}")
    data = np.fromfile(str(path), dtype=np.uint8)
    if _truncated(data):  # OpenCV decodes a cut JPEG into grey rows without complaint
        raise FormatError(f"truncated image (no end marker): {path}")
    img = cv2.imdecode(data, flags) if data.size else None
    if img is None:
        raise FormatError(f"cannot decode image: {path}")
    return img


def _truncated(data: np.ndarray) -> bool:
    """A JPEG without its end-of-image marker (FF D9) or a PNG without its IEND chunk in the last bytes."""
    head, tail = data[:8].tobytes(), data[-64:].tobytes()
    if head[:2] == b"\xff\xd8":
        return b"\xff\xd9" not in tail
    if head == b"\x89PNG\r\n\x1a\n":
        return b"IEND" not in tail
    return False


def decode_color(data: bytes | np.ndarray) -> np.ndarray:
    """Decode JPEG/PNG bytes to an (H, W, 3) uint8 RGB array."""
    buf = np.frombuffer(data, dtype=np.uint8) if isinstance(data, (bytes, bytearray)) else data
    img = cv2.imdecode(buf, cv2.IMREAD_COLOR)
    if img is None:
        raise FormatError("cannot decode colour image bytes")
    return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)


def read_color(path) -> np.ndarray:
    """Read a colour image as (H, W, 3) uint8 RGB."""
    img = _imread(path, cv2.IMREAD_COLOR)
    return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)


def encode_color_jpeg(rgb: np.ndarray, quality: int = JPEG_QUALITY) -> bytes:
    """Encode an (H, W, 3) uint8 RGB array as JPEG bytes."""
    rgb = np.asarray(rgb)
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
        raise FormatError(f"colour image must be (H, W, 3) uint8, got {rgb.shape} {rgb.dtype}")
    ok, buf = cv2.imencode(".jpg", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    if not ok:
        raise FormatError("JPEG encoding failed")
    return buf.tobytes()


def write_color_jpeg(path, rgb: np.ndarray, quality: int = JPEG_QUALITY) -> Path:
    """Write an RGB image as JPEG (atomically)."""
    return atomic_write_bytes(Path(path), encode_color_jpeg(rgb, quality))


def _read_float16_png(path, what: str) -> np.ndarray:
    img = _imread(path, cv2.IMREAD_UNCHANGED)
    if img.dtype != np.uint16 or img.ndim != 2:
        raise FormatError(f"{path}: {what} PNG must be single-channel 16-bit, got {img.shape} {img.dtype}")
    return img.view(np.float16).astype(np.float32)


def _encode_float16_png(values: np.ndarray, what: str) -> bytes:
    v = np.asarray(values)
    if v.dtype.kind not in "fiu":
        raise FormatError(f"{what} must be numbers, got {v.dtype}")
    if v.ndim != 2:
        raise FormatError(f"{what} must be (H, W), got {v.shape}")
    bits = np.ascontiguousarray(v.astype(np.float16)).view(np.uint16)  # one rounding, from float64 too
    ok, buf = cv2.imencode(".png", bits, _PNG_PARAMS)
    if not ok:
        raise FormatError(f"PNG encoding of {what} failed")
    return buf.tobytes()


def read_depth(path) -> np.ndarray:
    """Read a Mid-Air depth PNG as (H, W) float32 Euclidean range in metres (float16 precision)."""
    return _read_float16_png(path, "depth")


def write_depth_png(path, range_m: np.ndarray) -> Path:
    """Write (H, W) Euclidean range in metres as a float16-in-PNG file (atomically).

    Far values saturate at 65504 (float16's largest); float64 input is rounded once, to float16.
    """
    return atomic_write_bytes(Path(path), _encode_float16_png(np.minimum(range_m, 65504.0), "depth"))


def depth_as_stored(range_m: np.ndarray) -> np.ndarray:
    """The (H, W) float32 range a depth PNG holds for ``range_m``: what :func:`write_depth_png` then
    :func:`read_depth` give (one rounding to float16, far values saturated at 65504), without a file."""
    return np.minimum(range_m, 65504.0).astype(np.float16).astype(np.float32)


def read_disparity(path) -> np.ndarray:
    """Read a stereo disparity PNG (float16 bits, pixels at Mid-Air's 1024 px scale) as (H, W) float32."""
    return _read_float16_png(path, "disparity")


def write_disparity_png(path, disparity_px: np.ndarray) -> Path:
    """Write (H, W) disparity in pixels (simvo writes Mid-Air's 1024 px scale) as a float16-in-PNG file."""
    return atomic_write_bytes(Path(path), _encode_float16_png(disparity_px, "disparity"))


def read_label_png(path) -> np.ndarray:
    """Read a single-channel 8-bit label PNG (segmentation class ids, occlusion mask) as (H, W) uint8."""
    img = _imread(path, cv2.IMREAD_UNCHANGED)
    if img.ndim != 2 or img.dtype != np.uint8:
        raise FormatError(f"{path}: label PNG must be single-channel 8-bit, got {img.shape} {img.dtype}")
    return img


def write_label_png(path, labels: np.ndarray) -> Path:
    """Write an (H, W) uint8 label image as PNG (atomically)."""
    lab = np.asarray(labels)
    if lab.ndim != 2 or lab.dtype != np.uint8:
        raise FormatError(f"labels must be (H, W) uint8, got {lab.shape} {lab.dtype}")
    ok, buf = cv2.imencode(".png", lab, _PNG_PARAMS)
    if not ok:
        raise FormatError("PNG encoding of labels failed")
    return atomic_write_bytes(Path(path), buf.tobytes())


def read_normals(path) -> np.ndarray:
    """Read a normals PNG (RGB, n = rgb/127.5 - 1, camera frame) as (H, W, 3) float32 unit vectors."""
    rgb = read_color(path).astype(np.float32)
    return rgb / 127.5 - 1.0


def write_normals_png(path, normals_cam: np.ndarray) -> Path:
    """Write (H, W, 3) camera-frame unit normals as an RGB PNG with rgb = (n + 1) * 127.5 (atomically)."""
    n = np.asarray(normals_cam, dtype=np.float32)
    if n.ndim != 3 or n.shape[2] != 3:
        raise FormatError(f"normals must be (H, W, 3), got {n.shape}")
    rgb = np.clip(np.rint((n + 1.0) * 127.5), 0, 255).astype(np.uint8)
    ok, buf = cv2.imencode(".png", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    if not ok:
        raise FormatError("PNG encoding of normals failed")
    return atomic_write_bytes(Path(path), buf.tobytes())


def check_frame_size(path, image: np.ndarray, expected_hw: tuple[int, int], reference) -> None:
    """Every frame of a trajectory has one size: ``image`` (read from ``path``) must be ``expected_hw``
    (height, width: the size of ``reference``, the trajectory's first frame).

    Raises:
        FormatError: another size (the message names both frames and sizes).
    """
    h, w = image.shape[:2]
    if (h, w) != tuple(expected_hw):
        raise FormatError(f"{path}: {w}x{h} px, but the first frame {Path(reference).name} is "
                          f"{expected_hw[1]}x{expected_hw[0]} px; every frame of a trajectory must have one size")


class SameSizeReader:
    """:func:`read_color` that also checks every frame against the first frame of its folder (a
    trajectory's frames share a folder in Mid-Air and KITTI): the first path listed per folder is the
    reference, read once (thread-safe: decoding threads share one reader).

    Args:
        paths: every frame that will be read, in frame order.
    """

    def __init__(self, paths):
        import threading

        self._first: dict[Path, Path] = {}
        for p in paths:
            self._first.setdefault(Path(p).parent, Path(p))
        self._size: dict[Path, tuple[int, int]] = {}
        self._lock = threading.Lock()

    def expected_hw(self, path) -> tuple[Path, tuple[int, int]] | None:
        """(reference frame, its (height, width)) of ``path``'s folder, or None for a path not listed."""
        ref = self._first.get(Path(path).parent)
        if ref is None:
            return None
        with self._lock:
            if ref not in self._size:
                self._size[ref] = tuple(read_color(ref).shape[:2])
            return ref, self._size[ref]

    def __call__(self, path) -> np.ndarray:
        rgb = read_color(path)
        got = self.expected_hw(path)
        if got is not None:
            check_frame_size(path, rgb, got[1], got[0])
        return rgb
