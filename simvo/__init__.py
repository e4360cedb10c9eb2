"""simvo: a testbed for deep monocular visual odometry on simulated and real drone flights."""

import os as _os

# Off-screen rendering needs MuJoCo's GL backend chosen before mujoco is first imported, which
# any simvo module may do: EGL works headless (on Mesa's llvmpipe without a GPU). A user's own
# MUJOCO_GL (e.g. osmesa, glfw) wins.
_os.environ.setdefault("MUJOCO_GL", "egl")

__version__ = "0.1.0"


def _register_envs() -> None:
    """``import simvo`` registers the Gymnasium envs (``gymnasium.make("simvo/VONav-v0")``)."""
    try:
        from simvo.envs import register_envs
    except ImportError:  # gymnasium is a dependency; a broken install still imports the rest
        return
    register_envs()


_register_envs()
