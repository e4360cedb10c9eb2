"""simvo: a testbed for deep monocular visual odometry on simulated and real drone flights."""

import os as _os

# Off-screen rendering needs MuJoCo's GL backend chosen before mujoco is first imported, which
# any simvo module may do: EGL works headless (on Mesa's llvmpipe without a GPU). A user's own
# MUJOCO_GL (e.g. osmesa, glfw) wins.
_os.environ.setdefault("MUJOCO_GL", "egl")

__version__ = "0.1.0"
