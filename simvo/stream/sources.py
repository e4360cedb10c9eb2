"""Frame sources for ``simvo stream``: video files, image folders, Mid-Air trajectories, cameras, network streams.

Every source yields :class:`Frame` objects (RGB uint8, a timestamp in seconds since the
source's first frame, the source's own frame number) from :meth:`FrameSource.frames`, and ends
at the end of its data; the reason is left in :attr:`FrameSource.end_reason`, and
:attr:`FrameSource.failed` says whether it ended in error (an unreadable, missing or truncated
image, a video file that ends before the frames it announced, no frame at all) rather than
cleanly (the end of the data, a stop, a live stream lost after its reconnect attempts).

* image folder: the folder's ``.jpg/.jpeg/.png/.bmp`` files in name order, at ``rate_hz``
  (default 25) - this is how a Mid-Air ``color_left/trajectory_XXXX`` folder streams;
* Mid-Air trajectory: a climate folder (holding ``sensor_records.hdf5``) and a trajectory name,
  or ``<climate>/trajectory_XXXX``; frames ``color_left`` at ``j / 25`` s (FACTS section 1);
* video file: anything FFmpeg decodes (``cv2.VideoCapture(path, cv2.CAP_FFMPEG)``), timestamps
  from the container (``CAP_PROP_POS_MSEC``) or ``index / fps``;
* camera: an integer index (``cv2.VideoCapture(index)``), timestamps from the arrival clock;
* network: ``udp:// rtp:// rtsp:// rtmp:// srt:// tcp:// http(s)://`` (HLS playlists included)
  through FFmpeg with an open and a read timeout; a stalled or dropped stream is reported and
  reopened up to ``retries`` times, then ends cleanly; an on-demand stream that announces its
  length (an HLS VOD playlist) ends when it has been read. Timestamps come from the stream's
  presentation times, continued across reconnects.

A source that cannot be opened at all raises :class:`~simvo.errors.StreamError`.
"""

from __future__ import annotations

import re
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterator, Literal, Sequence

import numpy as np

from simvo.errors import StreamError
from simvo.rates import MIDAIR_CAMERA_RATE_HZ

SourceKind = Literal["folder", "midair", "file", "camera", "network"]
#: URL schemes handed to FFmpeg as network streams.
NETWORK_SCHEMES = ("udp", "rtp", "rtsp", "rtmp", "srt", "tcp", "http", "https")
IMAGE_SUFFIXES = (".jpg", ".jpeg", ".png", ".bmp")
MIDAIR_RATE_HZ = MIDAIR_CAMERA_RATE_HZ
DEFAULT_RATE_HZ = MIDAIR_CAMERA_RATE_HZ


@dataclass(frozen=True)
class Frame:
    """One frame read from a source.

    Attributes:
        index: the source's frame number (0-based; counts every frame read, dropped ones too).
        timestamp_s: seconds since the source's first frame.
        rgb: (H, W, 3) uint8 RGB image.
        read_at_s: ``time.monotonic()`` when the frame was read (for latency figures).
    """

    index: int
    timestamp_s: float
    rgb: np.ndarray
    read_at_s: float


class FrameSource:
    """Base class: ``frames()`` iterates once; ``close()`` releases the device or stream.

    Attributes:
        kind: one of :data:`SourceKind`.
        live: True for cameras and network streams (frames arrive in real time and are lost
            when not read; the default drop policy keeps the latest).
        description: what is being read, for messages.
        rate_hz: nominal frame rate (None when unknown).
        end_reason: why the iteration stopped, once it has.
        failed: the iteration ended in error (module docstring), not cleanly.
        reconnects: successful reopenings of a network stream.
        inputs: the local files or folders read (the output policy keeps outputs away from them).
    """

    kind: SourceKind = "folder"
    live = False

    def __init__(self, description: str, rate_hz: float | None):
        self.description = description
        self.rate_hz = rate_hz
        self.end_reason: str | None = None
        self.failed = False
        self.reconnects = 0
        self.inputs: tuple[Path, ...] = ()
        self._stop = False

    def _fail(self, reason: str) -> None:
        self.end_reason, self.failed = reason, True

    def open(self) -> None:
        """Open the device or stream (idempotent; :meth:`frames` opens it too).

        Raises:
            StreamError: it cannot be opened.
        """

    def frames(self) -> Iterator[Frame]:
        raise NotImplementedError

    def stop(self) -> None:
        """Ask a running :meth:`frames` to end after the current frame (thread-safe)."""
        self._stop = True

    def close(self) -> None:
        pass


class ImageSequenceSource(FrameSource):
    """Images read from files in order, frame ``j`` at ``j / rate_hz`` seconds."""

    def __init__(self, paths: Sequence[Path], rate_hz: float, description: str, kind: SourceKind = "folder"):
        super().__init__(description, rate_hz)
        if not paths:
            raise StreamError(f"{description}: no images ({', '.join(IMAGE_SUFFIXES)})")
        if not rate_hz > 0:
            raise StreamError(f"frame rate must be positive, got {rate_hz}")
        self.kind = kind
        self.paths = [Path(p) for p in paths]

    def frames(self) -> Iterator[Frame]:
        from simvo.errors import FormatError
        from simvo.io.images import check_frame_size, read_color

        first_hw = None
        for j, path in enumerate(self.paths):
            if self._stop:
                self.end_reason = "stopped"
                return
            try:
                rgb = read_color(path)
                if first_hw is None:
                    first_hw = rgb.shape[:2]
                check_frame_size(path, rgb, first_hw, self.paths[0])
            except FormatError as exc:
                self._fail(f"{'unreadable' if first_hw is None or rgb.shape[:2] == first_hw else 'bad'} image at "
                           f"frame {j}: {exc}")
                return
            yield Frame(j, j / self.rate_hz, rgb, time.monotonic())
        self.end_reason = f"end of {self.kind} ({len(self.paths)} frames)"


def _quiet_opencv() -> None:
    import cv2

    try:  # FFmpeg's stream-timeout warnings are reported by us, once, in words
        cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_ERROR)
    except AttributeError:
        pass


class VideoCaptureSource(FrameSource):
    """A video file, camera or network stream read with OpenCV's FFmpeg (or V4L2) backend.

    Args:
        target: file path, URL or camera index.
        kind: "file", "camera" or "network".
        timeout_s: open and read timeout of network streams; a read that waits longer is a stall.
        retries: reopen attempts after a stall or a dropped connection (network and camera).
        log: where stall and reconnect messages go.
    """

    def __init__(self, target: str | int, kind: SourceKind, *, timeout_s: float = 5.0, retries: int = 3,
                 log: Callable[[str], None] | None = None):
        super().__init__(f"camera {target}" if kind == "camera" else str(target), None)
        if not timeout_s > 0:
            raise StreamError(f"timeout must be positive seconds, got {timeout_s}")
        self.kind = kind
        self.live = kind in ("camera", "network")
        self.target = target
        self.timeout_s = float(timeout_s)
        self.retries = max(0, int(retries))
        self.log = log or (lambda msg: None)
        self.frame_count: int | None = None
        self._cap = None

    def _open(self):
        import cv2

        _quiet_opencv()
        ms = int(round(self.timeout_s * 1000))
        if self.kind == "camera":
            cap = cv2.VideoCapture(int(self.target))
        else:
            cap = cv2.VideoCapture(str(self.target), cv2.CAP_FFMPEG,
                                   [cv2.CAP_PROP_OPEN_TIMEOUT_MSEC, ms, cv2.CAP_PROP_READ_TIMEOUT_MSEC, ms])
        if not cap.isOpened():
            cap.release()
            return None
        fps = cap.get(cv2.CAP_PROP_FPS)
        if fps and np.isfinite(fps) and 0 < fps < 1000:
            self.rate_hz = float(fps)
        count = cap.get(cv2.CAP_PROP_FRAME_COUNT)  # files and on-demand streams (HLS VOD); 0 or -1 when live
        if self.kind != "camera" and count and np.isfinite(count) and count > 0:
            self.frame_count = int(count)
        return cap

    def open(self) -> None:
        """Open the capture; a network stream that announces its length (on demand, e.g. HLS VOD)
        is then not treated as live (no frame dropping by default)."""
        if self._cap is not None:
            return
        cap = self._open()
        if cap is None:
            msg = {"camera": f"cannot open {self.description} (no such device, or it is busy)",
                   "file": f"cannot decode video file {self.description}",
                   "network": f"no stream at {self.description} (waited {self.timeout_s:g} s; is the sender running?)"}
            raise StreamError(msg[self.kind])
        self._cap = cap
        if self.kind == "network" and self.frame_count is not None:
            self.live = False

    def frames(self) -> Iterator[Frame]:
        import cv2

        self.open()
        cap = self._cap
        index = 0
        offset_s = 0.0     # timestamps continue across reconnects
        first_pos_s = None
        last_ts = None
        t_first = None
        try:
            while not self._stop:
                t_read = time.monotonic()
                ok, bgr = cap.read()
                now = time.monotonic()
                if ok and bgr is not None:
                    if self.kind == "camera":
                        t_first = now if t_first is None else t_first
                        ts = now - t_first
                    else:
                        pos_s = cap.get(cv2.CAP_PROP_POS_MSEC) / 1000.0
                        if first_pos_s is None:
                            first_pos_s = pos_s
                        ts = offset_s + pos_s - first_pos_s
                        period = 1.0 / (self.rate_hz or DEFAULT_RATE_HZ)
                        if not np.isfinite(ts) or (last_ts is not None and ts <= last_ts):
                            ts = (last_ts + period) if last_ts is not None else 0.0
                    last_ts = ts
                    code = cv2.COLOR_BGR2RGB if bgr.ndim == 3 else cv2.COLOR_GRAY2RGB
                    rgb = cv2.cvtColor(bgr, code)
                    yield Frame(index, float(ts), rgb, now)
                    index += 1
                    continue
                if self.kind == "file":
                    short = self.frame_count is not None and index < self.frame_count - 1
                    if short or index == 0:
                        self._fail(f"video file ended at frame {index} of {self.frame_count or 'unknown'} announced "
                                   "(truncated or undecodable)")
                    else:
                        self.end_reason = f"end of file ({index} frames)"
                    return
                if self.frame_count is not None and offset_s == 0.0 and index >= self.frame_count - 1:
                    self.end_reason = f"end of stream ({index} frames, as announced)"  # e.g. an HLS VOD playlist
                    return
                # live source: a stall (no frame within the timeout) or a dropped connection
                what = (f"no frame for {now - t_read:.1f} s" if now - t_read >= 0.5 * self.timeout_s
                        else "the connection dropped")
                if self.retries:
                    self.log(f"{self.description}: {what} after frame {index}; reconnecting (up to {self.retries} "
                             "attempts)")
                cap.release()
                cap = None
                for attempt in range(1, self.retries + 1):
                    if self._stop:
                        break
                    cap = self._open()
                    if cap is not None:
                        self.reconnects += 1
                        self.log(f"{self.description}: reconnected (attempt {attempt}/{self.retries})")
                        break
                    self.log(f"{self.description}: reconnect attempt {attempt}/{self.retries} failed")
                if cap is None:
                    tried = (f"{self.retries} reconnect attempt(s) failed" if self.retries
                             else "reconnecting is off (--retries 0)")
                    self.end_reason = f"stream lost after frame {index}: {what}, {tried}"
                    return
                self._cap = cap
                period = 1.0 / (self.rate_hz or DEFAULT_RATE_HZ)
                offset_s = (last_ts + period) if last_ts is not None else 0.0
                first_pos_s = None
            self.end_reason = "stopped"
        finally:
            if cap is not None:
                cap.release()
            self._cap = None


# ----------------------------------------------------------------------------- choosing a source

_TRAJ_RE = re.compile(r"^trajectory_\d+$")


def _image_files(folder: Path) -> list[Path]:
    """The image files of a folder source, sorted; each must lie inside the folder with symlinks
    resolved (as the dataset readers require), else one line before any frame is read."""
    from simvo.errors import FormatError
    from simvo.io.output_policy import require_inside

    files = sorted(p for p in folder.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES and (p.is_file() or p.is_symlink()))
    try:
        for p in files:
            require_inside(p, folder, "image folder")
    except FormatError as exc:
        raise StreamError(str(exc).replace("outside the dataset folder", "outside the image folder")) from None
    return [p for p in files if p.is_file()]


def _midair_source(climate_dir: Path, trajectory: str | None) -> ImageSequenceSource:
    from simvo.errors import FormatError
    from simvo.io import midair

    try:
        climate = midair.open_climate(climate_dir)
        names = list(climate.trajectory_names)
        if trajectory is None:
            if len(names) != 1:
                raise StreamError(f"{climate_dir} holds {len(names)} trajectories ({', '.join(names[:6])}"
                                  f"{', ...' if len(names) > 6 else ''}); choose one with --trajectory NAME")
            trajectory = names[0]
        if trajectory not in names:
            raise StreamError(f"{climate_dir} has no {trajectory!r}; it holds {', '.join(names[:6])}"
                              f"{', ...' if len(names) > 6 else ''}")
        paths = climate.trajectory(trajectory).image_paths("color_left")
    except FormatError as exc:
        raise StreamError(f"cannot read Mid-Air trajectory: {exc}") from None
    source = ImageSequenceSource(paths, MIDAIR_RATE_HZ, f"Mid-Air {climate_dir}/{trajectory} (color_left)", "midair")
    source.inputs = (climate_dir,)
    return source


def open_source(spec: str, *, trajectory: str | None = None, rate_hz: float | None = None, timeout_s: float = 5.0,
                retries: int = 3, log: Callable[[str], None] | None = None) -> FrameSource:
    """The :class:`FrameSource` a ``simvo stream SOURCE`` argument names.

    Args:
        spec: a camera index (``0``), a URL (``udp://127.0.0.1:5000``, ``rtsp://...``,
            ``https://.../index.m3u8``), a Mid-Air climate folder (with ``trajectory``) or
            ``<climate>/trajectory_XXXX``, an image folder, or a video file.
        trajectory: Mid-Air trajectory name (``trajectory_0000``) inside a climate folder.
        rate_hz: frame rate of image folders (default 25); ignored elsewhere.
        timeout_s, retries: network/camera stall handling (:class:`VideoCaptureSource`).
        log: receiver of stall and reconnect messages.

    Raises:
        StreamError: nothing usable at ``spec``.
    """
    text = str(spec).strip()
    if re.fullmatch(r"\d+", text):
        return VideoCaptureSource(int(text), "camera", timeout_s=timeout_s, retries=retries, log=log)
    scheme = text.split("://", 1)[0].lower() if "://" in text else ""
    if scheme in NETWORK_SCHEMES:
        return VideoCaptureSource(text, "network", timeout_s=timeout_s, retries=retries, log=log)
    if scheme == "file":
        text = text.split("://", 1)[1]
    elif scheme:
        raise StreamError(f"unsupported URL scheme {scheme!r}; use one of {', '.join(NETWORK_SCHEMES)} or a path")
    path = Path(text).expanduser()
    if path.is_dir() and (path / "sensor_records.hdf5").is_file():
        return _midair_source(path, trajectory)
    if trajectory is not None:
        raise StreamError(f"--trajectory needs a Mid-Air climate folder (one holding sensor_records.hdf5), got {path}")
    if not path.exists() and _TRAJ_RE.match(path.name) and (path.parent / "sensor_records.hdf5").is_file():
        return _midair_source(path.parent, path.name)
    if path.is_dir():
        source: FrameSource = ImageSequenceSource(_image_files(path), rate_hz or DEFAULT_RATE_HZ,
                                                  f"image folder {path}", "folder")
    elif path.is_file():
        source = VideoCaptureSource(str(path), "file", timeout_s=timeout_s, retries=0, log=log)
    else:
        source = None
    if source is not None:
        source.inputs = (path,)
        return source
    raise StreamError(f"source not found: {text} (expected a video file, an image folder, a Mid-Air climate folder "
                      "or <climate>/trajectory_XXXX, a camera index, or a udp:// rtsp:// http(s):// URL)")
