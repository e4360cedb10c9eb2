"""Where ``simvo stream`` writes poses: JSON lines to stdout, a file or a UDP address; a rerun recording.

One JSON object per line and per emitted pose (:func:`pose_record`)::

    {"index": 17, "source_index": 17, "timestamp_s": 0.68, "final": true,
     "position_xyz": [x, y, z], "quat_wxyz": [w, x, y, z],
     "pose6": [theta_y, theta_x, theta_z, t_x, t_y, t_z], "latency_s": 0.41}

``position_xyz`` / ``quat_wxyz``: camera-to-world pose of the frame, world = the first camera's
frame in the KITTI convention (x right, y down, z forward; metres; unit quaternion, w >= 0).
``pose6``: the frame-to-frame motion ``T_{index-1,index}`` the network predicted (y-x'-z''
radians, metres, in the earlier camera's frame), ``null`` for frame 0. ``index`` counts the frames
the engine processed, ``source_index`` the source's own frame number (they differ once frames are
dropped). ``final`` is false for provisional poses (``--emit provisional``); the final line for
that index follows. ``latency_s``: from the frame being read to its line being written.

Files and stdout are flushed after every line, so a killed run keeps every pose written so far;
UDP sends one datagram per line (lines are small: about 300 bytes). Files follow the output
policy (:mod:`simvo.io.output_policy`): an existing file is replaced only when it is an earlier
``simvo stream`` output (its marker says so) or ``overwrite`` is given, never when it is an
input of the run; the marker is written when the file is opened and completed when it is closed.
"""

from __future__ import annotations

import json
import socket
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Protocol, TextIO

import numpy as np

from simvo import geometry as geo
from simvo.errors import ConfigError
from simvo.io.output_policy import check_output, os_errors, write_file_marker

#: Output-policy kinds of the pose file and the recording.
POSES_KIND = "stream-poses"
RECORDING_KIND = "stream-recording"

if TYPE_CHECKING:  # the engine imports torch; sinks do not need it
    from simvo.stream.engine import FramePose


def pose_record(pose: FramePose, **extra) -> dict:
    """The JSON-ready dict of one pose (module docstring); ``extra`` keys are added."""
    T = pose.T_world_cam
    rec = {
        "index": int(pose.index),
        **{k: v for k, v in extra.items() if k == "source_index"},
        "timestamp_s": round(float(pose.timestamp_s), 6),
        "final": bool(pose.final),
        "position_xyz": [float(v) for v in T[:3, 3]],
        "quat_wxyz": [float(v) for v in geo.rotmat_to_quat(T[:3, :3])],
        "pose6": None if pose.pose6 is None else [float(v) for v in pose.pose6],
    }
    rec.update({k: v for k, v in extra.items() if k != "source_index"})
    return rec


class PoseSink(Protocol):
    def write(self, record: dict, pose: FramePose) -> None: ...

    def close(self) -> None: ...


#: ``--format`` choices: JSON lines (every field), or a pose file evo and the KITTI tools read.
POSE_FORMATS = ("jsonl", "tum", "kitti")


class JsonLinesSink:
    """JSON lines to a text stream (stdout) or a file, flushed per line.

    ``pose_format`` (:data:`POSE_FORMATS`): ``jsonl`` writes :func:`pose_record` lines; ``tum``
    and ``kitti`` write one line per **final** pose (provisional ones are skipped), the same
    camera-to-world pose: TUM ``t tx ty tz qx qy qz qw`` (``timestamp_s``; evo's ``evo_ape tum``),
    KITTI the 12 numbers of the pose's top 3 x 4 rows (no times: a KITTI file is one line per
    processed frame, in order; with frames dropped use ``tum``, whose times say which). Both are
    written by :mod:`simvo.io.poses`, the formats ``simvo evaluate`` writes.
    """

    def __init__(self, target: str | Path | TextIO, *, inputs=(), overwrite: bool = False, log=None,
                 pose_format: str = "jsonl"):
        if pose_format not in POSE_FORMATS:
            raise ConfigError(f"--format must be one of {', '.join(POSE_FORMATS)}, not {pose_format!r}")
        self.pose_format = pose_format
        self.path: Path | None = None
        if hasattr(target, "write"):
            self._f, self._own = target, False
            self.description = getattr(target, "name", "stream")
        elif str(target) == "-":
            self._f, self._own, self.description = sys.stdout, False, "stdout"
        else:
            check = check_output(target, kind=POSES_KIND, folder=False, inputs=inputs, overwrite=overwrite)
            if check.note and log is not None:
                log(check.note)
            self.path = check.path
            with os_errors(f"--out {target}"):
                self.path.parent.mkdir(parents=True, exist_ok=True)
                self._f = open(self.path, "w", encoding="utf-8", buffering=1)
                write_file_marker(self.path, POSES_KIND, complete=False)
            self._own, self.description = True, str(target)
        self.lines = 0

    def write(self, record: dict, pose: FramePose | None = None) -> None:
        if self.pose_format == "jsonl":
            line = json.dumps(record, separators=(",", ":")) + "\n"
        elif not record.get("final", True):
            return
        elif self.pose_format == "tum":
            from simvo.io.poses import format_tum_row

            line = format_tum_row(record["timestamp_s"], record["position_xyz"], record["quat_wxyz"])
        else:
            from simvo.io.poses import format_kitti_row

            T = pose.T_world_cam if pose is not None else geo.se3_from_quat_pos(record["quat_wxyz"], record["position_xyz"])
            line = format_kitti_row(T)
        self._f.write(line)
        self._f.flush()
        self.lines += 1

    def close(self) -> None:
        if self._own and not self._f.closed:
            self._f.close()
            with os_errors(f"--out {self.description}"):
                write_file_marker(self.path, POSES_KIND)


def parse_udp_address(text: str) -> tuple[str, int]:
    """``udp://host:port`` -> (host, port)."""
    rest = text.split("://", 1)[1] if "://" in text else text
    host, sep, port = rest.rpartition(":")
    host = host.strip("[]")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise ConfigError(f"expected udp://host:port, got {text!r}")
    return host, int(port)


class UdpJsonSink:
    """One JSON line per UDP datagram to ``udp://host:port`` (send errors are counted, not fatal)."""

    def __init__(self, address: str):
        self.host, self.port = parse_udp_address(address)
        try:
            info = socket.getaddrinfo(self.host, self.port, type=socket.SOCK_DGRAM)[0]
        except socket.gaierror as exc:
            raise ConfigError(f"cannot resolve {self.host}: {exc}") from None
        self._sock = socket.socket(info[0], socket.SOCK_DGRAM)
        self._addr = info[4]
        self.description = f"udp://{self.host}:{self.port}"
        self.lines = 0
        self.send_errors = 0

    def write(self, record: dict, pose: FramePose | None = None) -> None:
        try:
            self._sock.sendto((json.dumps(record, separators=(",", ":")) + "\n").encode(), self._addr)
            self.lines += 1
        except OSError:  # nobody listening (ICMP refused) or a full buffer: poses are fire-and-forget
            self.send_errors += 1

    def close(self) -> None:
        self._sock.close()


class RerunSink:
    """A rerun recording (``.rrd``) of the streamed trajectory, world = first camera (``ViewCoordinates.RDF``).

    Entities: ``world/camera`` (``Transform3D`` per final pose), ``world/position`` (``Points3D``),
    ``world/provisional`` (provisional positions), and ``world/path`` (``LineStrips3D`` of every
    final position so far, logged once per batch of final poses). Timelines: ``frame`` (index)
    and ``time`` (timestamp_s).
    """

    def __init__(self, path: str | Path, recording_name: str = "", *, inputs=(), overwrite: bool = False, log=None):
        import rerun as rr

        self._rr = rr
        check = check_output(path, kind=RECORDING_KIND, folder=False, inputs=inputs, overwrite=overwrite,
                             what="--rerun")
        if check.note and log is not None:
            log(check.note)
        self.path = check.path
        with os_errors(f"--rerun {path}"):
            self.path.parent.mkdir(parents=True, exist_ok=True)
            with open(self.path, "ab"):  # fails here, in words, where the recording cannot be written
                pass
            write_file_marker(self.path, RECORDING_KIND, complete=False)
        self._rec = rr.RecordingStream("simvo_stream")
        self._rec.save(str(self.path))
        if recording_name:
            self._rec.send_recording_name(recording_name)
        self._rec.log("world", rr.ViewCoordinates.RDF, static=True)
        self._positions: list[np.ndarray] = []
        self._since_path = 0
        self.description = str(self.path)

    def write(self, record: dict, pose: FramePose) -> None:
        rr, rec = self._rr, self._rec
        rec.set_time("frame", sequence=int(pose.index))
        rec.set_time("time", duration=float(pose.timestamp_s))
        p = pose.T_world_cam[:3, 3]
        if not pose.final:
            rec.log("world/provisional", rr.Points3D([p], colors=[(255, 127, 14)], radii=[0.05]))
            return
        q = record["quat_wxyz"]
        rec.log("world/camera", rr.Transform3D(translation=p, quaternion=rr.Quaternion(xyzw=[q[1], q[2], q[3], q[0]])))
        rec.log("world/position", rr.Points3D([p], colors=[(31, 119, 180)], radii=[0.06]))
        self._positions.append(p.copy())
        self._since_path += 1

    def flush_path(self) -> None:
        """Log the path so far (called after each batch of poses)."""
        if self._since_path and len(self._positions) >= 2:
            self._rec.log("world/path", self._rr.LineStrips3D([np.stack(self._positions)], colors=[(31, 119, 180)],
                                                             radii=[0.02]))
            self._since_path = 0

    def close(self) -> None:
        self.flush_path()
        self._rec.flush()
        self._rec.disconnect()
        with os_errors(f"--rerun {self.path}"):
            write_file_marker(self.path, RECORDING_KIND)


def open_pose_sink(out: str | Path, *, inputs=(), overwrite: bool = False, log=None,
                   pose_format: str = "jsonl") -> JsonLinesSink | UdpJsonSink:
    """``-`` (stdout), ``udp://host:port`` or a file path (``inputs``, ``overwrite``: the output
    policy, see the module docstring); ``pose_format``: see :class:`JsonLinesSink` (UDP: jsonl only)."""
    text = str(out)
    if text.lower().startswith("udp://"):
        if pose_format != "jsonl":
            raise ConfigError(f"--format {pose_format} is a file format; UDP sends JSON lines (--format jsonl)")
        return UdpJsonSink(text)
    return JsonLinesSink(text, inputs=inputs, overwrite=overwrite, log=log, pose_format=pose_format)
