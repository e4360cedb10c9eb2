"""``simvo info``: versions of simvo and the libraries it runs on, and the render backend."""

from __future__ import annotations

NAME = "info"
HELP = "print versions of simvo and its libraries"


def add_arguments(parser) -> None:
    pass


def run(args) -> int:
    import importlib.metadata as md
    import os
    import platform

    from simvo import __version__

    print(f"simvo {__version__} on Python {platform.python_version()} ({platform.machine()})")
    for dist in ("numpy", "scipy", "h5py", "mujoco", "torch", "opencv-python-headless", "gymnasium", "rerun-sdk"):
        try:
            print(f"  {dist:24s} {md.version(dist)}")
        except md.PackageNotFoundError:
            print(f"  {dist:24s} not installed")
    print(f"  MUJOCO_GL={os.environ.get('MUJOCO_GL', '(unset)')}")
    return 0
