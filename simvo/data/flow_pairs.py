"""Frame pairs with their exact optical flow, for FlowNetS pretraining (issue 23).

Every pair ``(a, b)`` of frames of one trajectory gets its target in the loader, from what
``simvo generate`` writes: frame a's **range depth** (Mid-Air's depth, converted to planar z with
:func:`simvo.sensors.optical_flow.range_to_z_depth`) and the exact 6-DoF ground-truth poses,
``T_a_b = inv(T_w_a) T_w_b`` (KITTI/OpenCV camera axes), through
:func:`simvo.sensors.optical_flow.flow_from_z_depth`. Nothing is written beside the data.

Which pixels count (``valid``): a surface (not sky, :func:`~simvo.sensors.optical_flow.surface_mask`)
that lands inside frame b (``0 <= u' < W``, ``0 <= v' < H``, pixel corners at integers) and is not
occluded there: its depth in b's camera is at most ``(1 + occlusion_tolerance)`` times frame b's own
z-depth at the nearest pixel (plus 5 cm). Everything else is masked out of the loss and the EPE.

Network size: the targets are computed at the depth image's own size and area-averaged to the
network input (the images are resized with ``cv2.INTER_AREA``, :mod:`simvo.data.transforms`):
``flow_out = area(flow * valid) / area(valid) * (W_out / W)``, valid where every native pixel under
the output pixel is valid. Flow is ``(du, dv)`` in pixels of the output image, x right, y down.

Motion augmentation (:class:`FlowAugmentConfig`): frame skipping (b = a + s, s uniform in
1..``max_stride``), time reversal (the pair played backwards, b = a - s: the backward flow, computed
just as exactly from the first frame of the pair, now the later one in time), static pairs
(a frame with itself, zero flow everywhere it sees a surface) and horizontal flips (images mirrored,
flow mirrored and ``du`` negated: exact for simvo's centred principal point). Photometric
augmentation is :func:`simvo.data.augment.augment_segment` (the same change on both frames; no holes,
whose flow would be unknowable) plus Gaussian noise per frame.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import cv2
import numpy as np
import torch

from simvo import geometry as geo
from simvo.data.augment import AugmentConfig, augment_segment
from simvo.data.cache import FrameCache
from simvo.data.normalization import Normalization
from simvo.data.sources import FrameSequence
from simvo.errors import FormatError
from simvo.sensors.optical_flow import SKY_DEPTH_M, flow_from_z_depth, range_to_z_depth, surface_mask

#: Mid-Air's (and simvo's) field of view: square views, 90 degrees.
FOV_DEG = 90.0
#: Relative depth margin of the occlusion test (a pixel is occluded when it lands behind frame b's surface).
OCCLUSION_TOLERANCE = 0.05
OCCLUSION_MARGIN_M = 0.05


@dataclass(frozen=True)
class FlowSequence:
    """A trajectory with colour frames, range depth and ground truth.

    Attributes:
        frames: the colour frames and KITTI-convention poses (:class:`~simvo.data.sources.FrameSequence`).
        depth_paths: F range-depth PNGs of the same camera (Mid-Air ``depth`` view).
    """

    frames: FrameSequence
    depth_paths: tuple[Path, ...]

    @property
    def name(self) -> str:
        return self.frames.name

    @property
    def num_frames(self) -> int:
        return self.frames.num_frames


def discover_flow_sequences(root, view: str = "color_left") -> list[FlowSequence]:
    """The trajectories under ``root`` (Mid-Air climate folders) that have a ``depth`` view, by name.

    Raises:
        FormatError: no Mid-Air folder under ``root``, or none of its trajectories has depth (one line
            saying how to render it).
    """
    from simvo.io import midair

    root = Path(root)
    if root.exists() and not root.is_dir():
        raise FormatError(f"{root} is a file, not a dataset folder")
    climates = midair.find_climates(root)
    if not climates:
        raise FormatError(f"{root}: no Mid-Air climate folders (sensor_records.hdf5); flow training needs "
                          "`simvo generate` output with colour and depth")
    out, without = [], 0
    for folder in climates:
        rel = folder.relative_to(root).as_posix() if folder != root else folder.name
        with midair.open_climate(folder) as climate:
            for traj in climate.trajectories():
                if "depth" not in traj.views or view not in traj.views:
                    without += 1
                    continue
                colour = tuple(traj.image_paths(view))
                depth = tuple(traj.image_paths("depth"))
                if len(depth) != len(colour):
                    raise FormatError(f"{rel}/{traj.name}: {len(depth)} depth images for {len(colour)} frames")
                T = traj.kitti_poses(view).as_matrices()
                out.append(FlowSequence(FrameSequence(f"{rel}/{traj.name}", colour, T, midair.CAMERA_RATE_HZ), depth))
    if not out:
        raise FormatError(f"{root}: none of its {without} trajectories has a depth view; flow training needs colour "
                          "+ depth (render with e.g. `simvo generate --views color_left,depth`)")
    return sorted(out, key=lambda s: s.name)


def _occluded(uv_b: np.ndarray, z_in_b: np.ndarray, z_b: np.ndarray, tolerance: float) -> tuple[np.ndarray, np.ndarray]:
    """(inside frame b, occluded there) for points projected to ``uv_b`` (H, W, 2) at depth ``z_in_b`` (H, W)."""
    h, w = z_b.shape
    finite = np.all(np.isfinite(uv_b), axis=-1)
    u = np.where(finite, uv_b[..., 0], -1.0)
    v = np.where(finite, uv_b[..., 1], -1.0)
    inside = finite & (u >= 0) & (u < w) & (v >= 0) & (v < h)
    col = np.clip(np.floor(u), 0, w - 1).astype(np.int64)
    row = np.clip(np.floor(v), 0, h - 1).astype(np.int64)
    seen = z_b[row, col]
    occluded = inside & (z_in_b > seen * (1.0 + tolerance) + OCCLUSION_MARGIN_M)
    return inside, occluded


def resize_flow(flow_px: np.ndarray, valid: np.ndarray, width_px: int, height_px: int) -> tuple[np.ndarray, np.ndarray]:
    """(H, W, 2) flow in native pixels + (H, W) mask -> the same at ``width_px x height_px`` (module docstring).

    Returns float32 (h, w, 2) flow in output pixels (0 where not valid) and the (h, w) bool mask.
    """
    h, w = valid.shape
    m = valid.astype(np.float32)
    f = np.where(valid[..., None], flow_px, 0.0).astype(np.float32)
    if (h, w) == (height_px, width_px):
        return f, valid.copy()
    size = (int(width_px), int(height_px))
    area_m = cv2.resize(m, size, interpolation=cv2.INTER_AREA)
    area_f = cv2.resize(f * m[..., None], size, interpolation=cv2.INTER_AREA)
    out_valid = area_m >= 0.999
    scale = np.array([width_px / w, height_px / h], dtype=np.float32)
    flow = np.where(out_valid[..., None], area_f / np.maximum(area_m, 1e-6)[..., None] * scale, 0.0)
    return flow.astype(np.float32), out_valid


def pair_flow_target(range_a_m: np.ndarray, range_b_m: np.ndarray | None, T_a_b: np.ndarray,
                     width_px: int | None = None, height_px: int | None = None,
                     occlusion_tolerance: float | None = OCCLUSION_TOLERANCE,
                     sky_depth_m: float = SKY_DEPTH_M) -> tuple[np.ndarray, np.ndarray]:
    """Exact flow of frame a's pixels into frame b, and which of them count (module docstring).

    Args:
        range_a_m, range_b_m: (H, W) Euclidean range depth of frames a and b, metres (b: only for the
            occlusion test; None skips it).
        T_a_b: (4, 4) pose of camera b in camera a's frame (OpenCV axes).
        width_px, height_px: output size (default: the depth's own).
        occlusion_tolerance: relative depth margin of the occlusion test; None: no occlusion test.

    Returns:
        ``(flow, valid)``: (h, w, 2) float32 flow in output pixels (0 where not valid), (h, w) bool.
    """
    h, w = range_a_m.shape
    K = geo.intrinsics_from_fov(w, h, FOV_DEG)
    z_a = range_to_z_depth(range_a_m, K)
    flow, _, valid = flow_from_z_depth(z_a, K, T_a_b)
    ok = surface_mask(z_a, valid, sky_depth_m)
    rays_uv = np.stack(np.meshgrid(np.arange(w) + 0.5, np.arange(h) + 0.5), -1)
    uv_b = rays_uv + flow
    if occlusion_tolerance is not None and range_b_m is not None:
        z_b = range_to_z_depth(range_b_m, K)
        # depth of frame a's point in camera b: z_a * (R_b_a[2] . ray) + t_b_a[2]
        T_b_a = geo.se3_inverse(np.asarray(T_a_b, dtype=np.float64))
        rays = np.concatenate([(rays_uv - K[:2, 2]) / np.diag(K)[:2], np.ones((h, w, 1))], -1)
        z_in_b = (rays * np.where(ok, z_a, 1.0)[..., None]) @ T_b_a[2, :3] + T_b_a[2, 3]
        inside, occluded = _occluded(uv_b, z_in_b, z_b, occlusion_tolerance)
        ok = ok & inside & ~occluded
    else:
        finite = np.all(np.isfinite(uv_b), axis=-1)
        ok = ok & finite & (uv_b[..., 0] >= 0) & (uv_b[..., 0] < w) & (uv_b[..., 1] >= 0) & (uv_b[..., 1] < h)
    return resize_flow(flow, ok, width_px or w, height_px or h)


@dataclass(frozen=True)
class FlowAugmentConfig:
    """Motion and photometric augmentation of the training pairs (module docstring).

    Attributes:
        max_stride: frame skipping, stride uniform in 1..max_stride (1 = consecutive pairs only).
        reverse_probability: chance a pair is played backwards (backward flow).
        static_probability: chance a pair is one frame twice (zero flow).
        flip_probability: chance of a horizontal mirror of both frames and the flow.
        photometric: brightness/contrast/saturation ranges (holes off), or None.
        noise_std_max: per-frame Gaussian noise, std uniform in [0, this] (intensity units).
    """

    max_stride: int = 3
    reverse_probability: float = 0.5
    static_probability: float = 0.05
    flip_probability: float = 0.5
    photometric: AugmentConfig | None = AugmentConfig(hole_probability=0.0)
    noise_std_max: float = 0.02

    def __post_init__(self) -> None:
        if int(self.max_stride) < 1:
            raise ValueError(f"max stride must be >= 1, got {self.max_stride}")
        for name in ("reverse_probability", "static_probability", "flip_probability"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"{name} must be in [0, 1], got {getattr(self, name)}")


class FlowPairDataset(torch.utils.data.Dataset):
    """Pairs of frames of ``sequences`` with exact flow targets, at the cache's input size.

    One item per frame ``a`` that has a successor (``index -> (sequence, a)``; ``pair_stride`` keeps
    every N-th). ``dataset[i]`` or ``dataset[(i, epoch)]`` returns ``(pair, flow, valid)``:
    ``pair`` (6, H, W) float32 normalised (frame a's RGB, then frame b's), ``flow`` (2, H, W) float32
    in input pixels (0 where not valid) and ``valid`` (H, W) bool. With ``augment`` the pair's partner
    ``b``, its reversal, flip and photometric change are drawn from ``(seed, epoch, i)``; without it
    ``b = a + 1`` and nothing is changed (validation, evaluation).
    """

    def __init__(self, sequences: Sequence[FlowSequence], cache: FrameCache, normalization: Normalization,
                 seed: int = 0, augment: FlowAugmentConfig | None = None, pair_stride: int = 1,
                 occlusion_tolerance: float | None = OCCLUSION_TOLERANCE):
        self.sequences = list(sequences)
        self.cache = cache
        self.normalization = normalization
        self.seed = int(seed)
        self.augment = augment
        self.occlusion_tolerance = occlusion_tolerance
        self.items = [(k, a) for k, s in enumerate(self.sequences) for a in range(0, s.num_frames - 1, int(pair_stride))]
        self._maps: dict[int, np.memmap] = {}

    def __getstate__(self):
        state = self.__dict__.copy()
        state["_maps"] = {}
        return state

    def __len__(self) -> int:
        return len(self.items)

    def frame_indices(self, index: int, epoch: int = 0) -> tuple[int, int, bool]:
        """``(a, b, flip)``: which frames item ``index`` pairs in ``epoch`` (a's depth gives the flow)."""
        k, a = self.items[int(index)]
        n = self.sequences[k].num_frames
        if self.augment is None:
            return a, a + 1, False
        cfg = self.augment
        rng = np.random.default_rng([self.seed, int(epoch), int(index), 7])
        flip = bool(rng.random() < cfg.flip_probability)
        if rng.random() < cfg.static_probability:
            return a, a, flip
        s = int(rng.integers(1, int(cfg.max_stride) + 1))
        first, second = a, min(a + s, n - 1)
        if rng.random() < cfg.reverse_probability:
            first, second = second, first
        return first, second, flip

    def _frames(self, k: int) -> np.memmap:
        m = self._maps.get(k)
        if m is None:
            m = self._maps[k] = self.cache.open(self.sequences[k].frames)
        return m

    def target(self, k: int, a: int, b: int) -> tuple[np.ndarray, np.ndarray]:
        """Exact (H, W, 2) flow and (H, W) mask of frame a -> frame b of sequence k at the input size."""
        from simvo.io.images import read_depth

        seq = self.sequences[k]
        depth_a = read_depth(seq.depth_paths[a])
        depth_b = depth_a if b == a else read_depth(seq.depth_paths[b])
        T = seq.frames.T_w_cam
        return pair_flow_target(depth_a, depth_b, geo.se3_relative(T[a], T[b]), self.cache.width_px,
                                self.cache.height_px, self.occlusion_tolerance)

    def raw_item(self, index: int, epoch: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(rgb_a, rgb_b, flow, valid)`` un-normalised and un-augmented but for the drawn frames and flip:
        (H, W, 3) uint8 twice, (H, W, 2) float32 flow, (H, W) bool."""
        k, _ = self.items[int(index)]
        a, b, flip = self.frame_indices(index, epoch)
        m = self._frames(k)
        rgb_a, rgb_b = np.array(m[a]), np.array(m[b])
        flow, valid = self.target(k, a, b)
        if flip:
            rgb_a, rgb_b, valid = rgb_a[:, ::-1].copy(), rgb_b[:, ::-1].copy(), valid[:, ::-1].copy()
            flow = flow[:, ::-1].copy()
            flow[..., 0] *= -1.0
        return rgb_a, rgb_b, flow, valid

    def __getitem__(self, key):
        index, epoch = key if isinstance(key, tuple) else (key, 0)
        rgb_a, rgb_b, flow, valid = self.raw_item(int(index), int(epoch))
        frames01 = torch.from_numpy(np.stack([rgb_a, rgb_b])).permute(0, 3, 1, 2).to(torch.float32) / 255.0
        if self.augment is not None:
            rng = np.random.default_rng([self.seed, int(epoch), int(index)])
            if self.augment.photometric is not None:
                frames01 = augment_segment(frames01, rng, self.augment.photometric, self.normalization.mean_rgb)
            if self.augment.noise_std_max > 0:
                std = rng.uniform(0.0, self.augment.noise_std_max, size=(2, 1, 1, 1))
                noise = rng.standard_normal(frames01.shape) * std
                frames01 = (frames01 + torch.from_numpy(noise.astype(np.float32))).clamp_(0.0, 1.0)
        pair = self.normalization.apply(frames01).reshape(6, *frames01.shape[-2:])
        return pair, torch.from_numpy(np.ascontiguousarray(flow.transpose(2, 0, 1))), torch.from_numpy(valid)


class EpochItems(torch.utils.data.Sampler):
    """Yields ``(index, epoch)`` in a shuffled order drawn from ``(seed, epoch)`` (``set_epoch`` before each)."""

    def __init__(self, n: int, seed: int, shuffle: bool = True):
        self.n, self.seed, self.shuffle, self.epoch = int(n), int(seed), bool(shuffle), 0

    def set_epoch(self, epoch: int) -> None:
        self.epoch = int(epoch)

    def __len__(self) -> int:
        return self.n

    def __iter__(self):
        order = (np.random.default_rng([self.seed, self.epoch, 3]).permutation(self.n) if self.shuffle
                 else np.arange(self.n))
        return iter([(int(i), self.epoch) for i in order])
