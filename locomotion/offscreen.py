"""Which OpenGL MuJoCo's offscreen renderer uses: `MUJOCO_GL`, read once, when mujoco is imported.

EGL on a machine with an NVIDIA driver, OSMesa (software, Debian package libosmesa6) elsewhere; a
`MUJOCO_GL` the user set is kept. This module imports nothing heavy, so that a command can choose
before anything imports mujoco.
"""

from __future__ import annotations

import ctypes
import os
import sys

# What each backend needs installed, for the error a missing renderer gives.
GL_PACKAGES = {
    "osmesa": "Debian's libosmesa6 (apt-get install libosmesa6)",
    "egl": "an NVIDIA driver, or Debian's libegl1",
}


def choose_gl() -> str:
    """Set `MUJOCO_GL` unless the user did, and return it. Call it before mujoco is imported."""
    if "MUJOCO_GL" not in os.environ:
        if "mujoco" in sys.modules:  # a bug of ours: mujoco has already picked no backend
            raise RuntimeError("choose_gl() must run before mujoco is imported")
        os.environ["MUJOCO_GL"] = "egl" if _nvidia_driver() else "osmesa"
    return os.environ["MUJOCO_GL"]


def _nvidia_driver() -> bool:
    try:
        ctypes.CDLL("libcuda.so.1")
    except OSError:
        return False
    return True
