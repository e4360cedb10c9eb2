"""The ``simvo stream`` loop: a reader thread, a bounded frame queue with a drop policy, the engine, the sinks.

A reader thread pulls frames from the source, preprocesses them (resize + normalise, OpenCV and
torch release the GIL) and puts them on a bounded queue; the inference loop takes them off,
pushes them to the engine and writes every pose that becomes ready. When inference falls behind
and the queue is full, the drop policy decides:

* ``none``: the reader waits (nothing is lost; a live source then buffers or loses data on
  its own side). The default for files, image folders, Mid-Air trajectories and on-demand
  streams (HLS VOD), so their poses are those of ``simvo evaluate``.
* ``oldest`` (keep-latest): the oldest queued frame is discarded for the new one. The default
  for cameras and network streams: poses stay close to real time.
* ``newest``: the incoming frame is discarded (keeps a contiguous backlog).

A dropped frame is not seen by the engine: the next motion spans the gap (``index`` stays
dense, ``source_index`` shows the gap). Drops are counted and reported.

Live figures go to stderr at most every ``stats_interval_s``: frames read and poses written per
second over the interval, the latency of the final poses (frame read -> line written), drops
and the queue fill.
"""

from __future__ import annotations

import collections
import threading
import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Callable, Literal, Sequence

import numpy as np

from simvo.errors import ConfigError, SimvoError
from simvo.stream.sinks import RerunSink, pose_record
from simvo.stream.sources import Frame, FrameSource

if TYPE_CHECKING:  # the engine imports torch; the CLI parser imports this module
    from simvo.stream.engine import FramePose, WindowedStream

DropPolicy = Literal["auto", "none", "oldest", "newest"]
DROP_POLICIES: tuple[str, ...] = ("auto", "none", "oldest", "newest")
_END = object()


class FrameQueue:
    """A bounded FIFO between the reader thread and the inference loop, with a drop policy."""

    def __init__(self, maxsize: int, policy: str):
        if maxsize < 1:
            raise ConfigError(f"queue size must be at least 1, got {maxsize}")
        if policy not in ("none", "oldest", "newest"):
            raise ConfigError(f"drop policy must be none, oldest or newest, got {policy!r}")
        self.maxsize, self.policy = int(maxsize), policy
        self._items: collections.deque = collections.deque()
        self._cond = threading.Condition()
        self.dropped = 0
        self._closed = False

    def put(self, item, cancelled: Callable[[], bool] = lambda: False) -> None:
        """Add an item, dropping one or waiting as the policy says (``none`` waits while not ``cancelled``)."""
        with self._cond:
            while len(self._items) >= self.maxsize and item is not _END:
                if self.policy == "oldest":
                    self._items.popleft()
                    self.dropped += 1
                elif self.policy == "newest":
                    self.dropped += 1
                    return
                else:
                    if cancelled() or self._closed:
                        return
                    self._cond.wait(0.1)
            self._items.append(item)
            self._cond.notify_all()

    def get(self):
        with self._cond:
            while not self._items:
                self._cond.wait(0.5)  # a timed wait keeps Ctrl-C responsive
            item = self._items.popleft()
            self._cond.notify_all()
            return item

    def close(self) -> None:
        """Release a reader waiting in ``put`` (the consumer has stopped)."""
        with self._cond:
            self._closed = True
            self._cond.notify_all()

    def __len__(self) -> int:
        with self._cond:
            return len(self._items)


class FrameReader(threading.Thread):
    """Reads and preprocesses frames on a daemon thread; ends the queue with a sentinel (and any error)."""

    def __init__(self, source: FrameSource, preprocess: Callable, queue: FrameQueue):
        super().__init__(name="simvo-stream-reader", daemon=True)
        self.source, self.preprocess, self.queue = source, preprocess, queue
        self.error: BaseException | None = None
        self.frames_read = 0
        self._cancel = threading.Event()

    def run(self) -> None:
        try:
            for frame in self.source.frames():
                if self._cancel.is_set():
                    break
                self.frames_read += 1
                self.queue.put((frame, self.preprocess(frame.rgb)), cancelled=self._cancel.is_set)
        except BaseException as exc:  # handed to the main thread, which reports it
            self.error = exc
        finally:
            self.queue.put(_END)

    def cancel(self) -> None:
        self._cancel.set()
        self.source.stop()
        self.queue.close()


@dataclass
class StreamSummary:
    """What a run did: counts, rates, latency and why it ended."""

    frames_read: int = 0
    frames_processed: int = 0
    poses_written: int = 0
    provisional_written: int = 0
    dropped: int = 0
    windows: int = 0
    wall_s: float = 0.0
    latencies_s: list[float] = field(default_factory=list)
    end_reason: str = ""
    failed: bool = False
    interrupted: bool = False
    reconnects: int = 0

    @property
    def fps(self) -> float:
        return self.frames_processed / self.wall_s if self.wall_s > 0 else 0.0

    def line(self) -> str:
        lat = np.asarray(self.latencies_s)
        lat_text = (f", latency p50 {np.median(lat):.2f} s, max {lat.max():.2f} s" if lat.size else "")
        return (f"stream ended ({self.end_reason}): {self.frames_read} frames read, {self.frames_processed} processed, "
                f"{self.poses_written} final poses written"
                f"{f' (+{self.provisional_written} provisional)' if self.provisional_written else ''}, "
                f"{self.dropped} dropped, {self.windows} windows, {self.fps:.1f} fps{lat_text}"
                f"{f', {self.reconnects} reconnects' if self.reconnects else ''}")


class _LiveStats:
    """Rate-limited stderr lines of live figures."""

    def __init__(self, interval_s: float, log: Callable[[str], None]):
        self.interval_s, self.log = interval_s, log
        self.t_last = time.monotonic()
        self.n_in = self.n_out = 0
        self.lat: list[float] = []

    def tick(self, queue: FrameQueue, dropped: int, processed: int) -> None:
        now = time.monotonic()
        dt = now - self.t_last
        if self.interval_s <= 0 or dt < self.interval_s:
            return
        lat = (f"latency p50 {np.median(self.lat):.2f} s max {max(self.lat):.2f} s" if self.lat
               else "latency -")
        self.log(f"stream: {processed} frames, {self.n_in / dt:.1f} fps in, {self.n_out / dt:.1f} poses/s out, {lat}, "
                 f"dropped {dropped}, queue {len(queue)}/{queue.maxsize}")
        self.t_last, self.n_in, self.n_out, self.lat = now, 0, 0, []


def run_stream(source: FrameSource, engine: WindowedStream, sinks: Sequence, *, preprocess: Callable,
               drop_policy: str = "auto", queue_size: int = 16, max_frames: int | None = None,
               stats_interval_s: float = 2.0, log: Callable[[str], None] = print) -> StreamSummary:
    """Stream ``source`` through ``engine`` into ``sinks`` until the source ends (module docstring).

    Every pose is written (and flushed) as soon as it is ready; at the end - end of data, a lost
    stream, ``max_frames`` or Ctrl-C - the engine's last window is run and its poses written too.

    Args:
        source: a :class:`~simvo.stream.sources.FrameSource`.
        engine: a :class:`~simvo.stream.engine.StreamingEngine` (or the recompute baseline).
        sinks: objects with ``write(record, pose)`` / ``close()`` (not closed here).
        preprocess: ``rgb (H, W, 3) uint8 -> (3, h, w) float32`` network input.
        drop_policy: "auto" (``none`` for files, ``oldest`` for live sources), "none", "oldest", "newest".
        queue_size: frames the queue holds.
        max_frames: stop after this many processed frames.
        stats_interval_s: seconds between live stderr lines (0: none).
        log: stderr printer.

    Returns:
        A :class:`StreamSummary`.

    Raises:
        StreamError: the source could not be opened (nothing was read); a source that fails
            later ends the run with every pose so far written, the reason in the summary and
            ``summary.failed`` set (as when the source itself reports an error end or reads
            no frame at all).
    """
    if drop_policy not in DROP_POLICIES:
        raise ConfigError(f"drop policy must be one of {', '.join(DROP_POLICIES)}, got {drop_policy!r}")
    source.open()  # a source that cannot be opened raises StreamError here, before anything runs
    policy = ("oldest" if source.live else "none") if drop_policy == "auto" else drop_policy
    queue = FrameQueue(queue_size, policy)
    reader = FrameReader(source, preprocess, queue)
    summary = StreamSummary()
    live = _LiveStats(stats_interval_s, log)
    t0 = time.monotonic()

    def write(poses: list[FramePose]) -> None:
        now = time.monotonic()
        for pose in poses:
            frame: Frame = pose.tag
            extra = {"source_index": frame.index}
            if pose.final:
                latency = now - frame.read_at_s
                extra["latency_s"] = round(latency, 4)
                summary.latencies_s.append(latency)
                live.lat.append(latency)
                summary.poses_written += 1
                live.n_out += 1
            else:
                summary.provisional_written += 1
            record = pose_record(pose, **extra)
            for sink in sinks:
                sink.write(record, pose)
        if poses:
            for sink in sinks:
                if isinstance(sink, RerunSink):
                    sink.flush_path()

    reader.start()
    error: BaseException | None = None
    try:
        while True:
            item = queue.get()
            if item is _END:
                break
            frame, tensor = item
            live.n_in += 1
            # frames already waiting: the engine may encode several pairs in one batch
            write(engine.push(tensor, frame.timestamp_s, tag=frame, more_queued=len(queue) > 0))
            summary.frames_processed += 1
            live.tick(queue, queue.dropped, summary.frames_processed)
            if max_frames is not None and summary.frames_processed >= max_frames:
                summary.end_reason = f"--max-frames {max_frames} reached"
                break
    except KeyboardInterrupt:
        summary.interrupted = True
        summary.end_reason = "interrupted"
    finally:
        reader.cancel()
        try:
            write(engine.finish())
        except KeyboardInterrupt:
            summary.interrupted = True
        reader.join(timeout=max(2.0, getattr(source, "timeout_s", 0.0) + 1.0))
        error = reader.error
        summary.frames_read = reader.frames_read
        summary.dropped = queue.dropped
        summary.windows = engine.windows_run
        summary.reconnects = source.reconnects
        summary.wall_s = time.monotonic() - t0
        source.close()
    if error is not None:
        if not isinstance(error, SimvoError) or summary.frames_processed == 0:
            raise error  # nothing read (a clear StreamError), or a bug (keeps its traceback)
        summary.end_reason = f"source failed: {error}"
        summary.failed = True
    if not summary.end_reason:
        summary.end_reason = source.end_reason or "end of stream"
        summary.failed = bool(getattr(source, "failed", False))
    if summary.frames_read == 0 and not summary.interrupted and not summary.failed:
        summary.end_reason = f"no frame read ({summary.end_reason})"
        summary.failed = True
    return summary
