"""Run VO models on motion-diagnostic clips (static, reversed, stride 2) cut from flights.

The clip kinds, their true motions and the figures are defined in
:mod:`simvo.metrics.motion_diagnostics` (numpy only); this module cuts the clips from
trajectories, runs each model over every clip with the evaluation's sliding window
(:func:`simvo.inference.predict_pose6`: each clip is its own short trajectory, so the recurrent
state starts from zero at the clip's first frame) and scores them beside the zero-motion and
mean-motion predictors: :func:`motion_diagnostics`.

Every frame a clip needs is read and preprocessed once per model (the static clip repeats one
preprocessed tensor, so the network sees bit-identical frames).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

from simvo.inference.sliding_window import DEFAULT_OVERLAP_FRAMES, DEFAULT_WINDOW_FRAMES, TensorFrames, predict_pose6
from simvo.metrics import motion_diagnostics as md


@dataclass(frozen=True)
class ClipSource:
    """One flight to cut clips from.

    Attributes:
        name: the trajectory's id (for the report).
        image_paths: its F colour images.
        T_w_cam: (F, 4, 4) camera poses, KITTI convention (camera-to-world of the first camera).
        heights_m: (F,) each camera's height above the ground (:mod:`simvo.data.ground_heights`), which a
            ground-height model's translations are scaled by; None where no such model runs.
    """

    name: str
    image_paths: Sequence
    T_w_cam: np.ndarray
    heights_m: np.ndarray | None = None


@dataclass(frozen=True)
class DiagnosticsOptions:
    """Where the clips are cut (see :func:`simvo.metrics.motion_diagnostics.clip_starts`) and how they run.

    Attributes:
        clip_frames: frames per clip (issue 14 measured with 60).
        clips_per_trajectory: clips spread over each flight.
        edge_frames: frames kept clear at both ends of each flight.
        window_frames, overlap_frames: the sliding window each clip runs through.
        batch_windows: windows per forward pass.
    """

    clip_frames: int = md.DEFAULT_CLIP_FRAMES
    clips_per_trajectory: int = md.DEFAULT_CLIPS_PER_TRAJECTORY
    edge_frames: int = md.DEFAULT_EDGE_FRAMES
    window_frames: int = DEFAULT_WINDOW_FRAMES
    overlap_frames: int = DEFAULT_OVERLAP_FRAMES
    batch_windows: int = 8

    def describe(self) -> dict:
        return {"clip_frames": self.clip_frames, "clips_per_trajectory": self.clips_per_trajectory,
                "edge_frames": self.edge_frames, "window_frames": self.window_frames,
                "overlap_frames": self.overlap_frames}


def plan_clips(sources: Sequence[ClipSource], opts: DiagnosticsOptions) -> list[tuple[int, int]]:
    """``(source index, start frame)`` of every clip, in source order."""
    return [(i, s) for i, src in enumerate(sources)
            for s in md.clip_starts(len(src.image_paths), clip_frames=opts.clip_frames,
                                    clips_per_trajectory=opts.clips_per_trajectory, edge_frames=opts.edge_frames)]


def true_clip_motions(sources: Sequence[ClipSource], clips: Sequence[tuple[int, int]], clip_frames: int) -> md.MotionClips:
    """The true motions of every clip of every kind."""
    return md.MotionClips({kind: [md.clip_true_pose6(sources[i].T_w_cam, md.clip_frame_indices(s, clip_frames, kind))
                                  for i, s in clips] for kind in md.CLIP_KINDS})


def predict_clip_motions(model, preprocess: Callable, sources: Sequence[ClipSource],
                         clips: Sequence[tuple[int, int]], opts: DiagnosticsOptions, *, device=None,
                         read_image: Callable | None = None, over_height: bool = False) -> md.MotionClips:
    """A model's motions on every clip of every kind.

    Args:
        model: maps (B, n, 3, H, W) normalised frames to (B, n-1, 6) pose6 (as :func:`predict_pose6`).
        preprocess: ``rgb (H0, W0, 3) uint8 -> (3, H, W) float32 tensor`` (the checkpoint's resize + normalise).
        sources, clips: from :func:`plan_clips`.
        opts: clip length and sliding window.
        device: where to run (default: the model's).
        read_image: image reader, default :func:`simvo.io.images.read_color`.
        over_height: the model predicts translation over height (``--translation-target ground-height``): each
            pair's translation is made metric with the source's ``heights_m`` at the pair's first clip frame.
    """
    import torch

    from simvo.data.ground_heights import metric_pose6

    if read_image is None:
        from simvo.io.images import read_color as read_image
    out: dict[str, list[np.ndarray]] = {kind: [] for kind in md.CLIP_KINDS}
    loaded_source, frames = None, {}
    for i, s in clips:
        if i != loaded_source:  # every frame the clips of this flight need, preprocessed once
            wanted = {int(f) for si, ss in clips if si == i for kind in md.CLIP_KINDS
                      for f in md.clip_frame_indices(ss, opts.clip_frames, kind)}
            frames = {f: preprocess(read_image(sources[i].image_paths[f])) for f in sorted(wanted)}
            loaded_source = i
        for kind in md.CLIP_KINDS:
            idx = md.clip_frame_indices(s, opts.clip_frames, kind)
            stack = TensorFrames(torch.stack([frames[int(f)] for f in idx]))
            pose6 = predict_pose6(model, stack, window=opts.window_frames, overlap=opts.overlap_frames,
                                  batch_windows=opts.batch_windows, device=device)
            if over_height:
                if sources[i].heights_m is None:
                    raise ValueError(f"{sources[i].name}: a ground-height model needs the flight's heights")
                pose6 = metric_pose6(pose6, sources[i].heights_m, idx[:-1])
            out[kind].append(pose6)
    return md.MotionClips(out)


def motion_diagnostics(models: Sequence, sources: Sequence[ClipSource], opts: DiagnosticsOptions | None = None, *,
                       device=None, read_image: Callable | None = None,
                       log: Callable[[str], None] = lambda s: None) -> dict:
    """Diagnostics figures of every model and of the zero-motion and mean-motion predictors.

    Args:
        models: :class:`simvo.training.checkpoints.LoadedModel` objects (``name``, ``model``, ``preprocess``).
        sources: the flights to cut clips from (e.g. the evaluated test flights).
        opts: :class:`DiagnosticsOptions`.
        device: torch device.
        read_image: image reader, default :func:`simvo.io.images.read_color`.
        log: progress printer.

    Returns:
        ``{"settings": {...}, "clips": [{"trajectory", "start_frame"}], "estimators": {name: figures}}`` with
        the figures of :func:`simvo.metrics.motion_diagnostics.score_motion_clips`, models first, then
        ``zero motion`` and ``mean motion``; ``estimators`` is empty (and ``note`` says why) when no flight
        is long enough for one clip.
    """
    opts = opts or DiagnosticsOptions()
    clips = plan_clips(sources, opts)
    doc = {"settings": opts.describe(), "clips": [{"trajectory": sources[i].name, "start_frame": s} for i, s in clips],
           "estimators": {}}
    if not clips:
        doc["note"] = (f"no flight has the {md.clip_span_frames(opts.clip_frames)} frames a {opts.clip_frames}-frame "
                       "stride-2 clip needs: no motion diagnostics")
        return doc
    truth = true_clip_motions(sources, clips, opts.clip_frames)
    for lm in models:
        log(f"  motion diagnostics: {lm.name} on {len(clips)} clips x {len(md.CLIP_KINDS)} kinds")
        pred = predict_clip_motions(lm.model, lm.preprocess, sources, clips, opts, device=device,
                                    read_image=read_image,
                                    over_height=getattr(lm.meta, "translation_target", "metric") == "ground-height")
        doc["estimators"][lm.name] = md.score_motion_clips(pred, truth)
    for name, pred in md.reference_predictions(truth).items():
        doc["estimators"][name] = md.score_motion_clips(pred, truth)
    return doc
