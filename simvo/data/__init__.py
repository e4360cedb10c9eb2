"""Training data: sequences (Mid-Air or KITTI), segments and targets, normalisation, frame cache, augmentation.

Typical use::

    seqs = discover_sequences("data")
    cache = FrameCache("runs/x/cache", 128, 128); [cache.ensure(s) for s in seqs]
    ds = SegmentDataset(seqs, cache, load_stats("data"), seed=0, augment=AugmentConfig())
    loader = DataLoader(ds, batch_sampler=LengthGroupedBatchSampler(ds.lengths, 15, seed=0))

Layer 2 of the package (README "Layout"): imports only its own layer and layers 0-1 (io, sim,
sensors, models, metrics, nav) and the foundation; `tests/test_layers.py` checks it.
"""

from simvo.data.augment import AugmentConfig, augment_segment
from simvo.data.cache import FrameCache
from simvo.data.dataset import SegmentDataset
from simvo.data.normalization import Normalization, compute_stats, load_stats, save_stats, stats_path
from simvo.data.segments import LengthGroupedBatchSampler, Segment, draw_segments, rebase, segment_targets
from simvo.data.sources import FrameSequence, discover_sequences, split_validation

__all__ = ["AugmentConfig", "FrameCache", "FrameSequence", "LengthGroupedBatchSampler", "Normalization", "Segment",
           "SegmentDataset", "augment_segment", "compute_stats", "discover_sequences", "draw_segments", "load_stats",
           "rebase", "save_stats", "segment_targets", "split_validation", "stats_path"]
