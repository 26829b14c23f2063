"""dime: Dexterous Imitation Made Easy.

Teleoperate a four-finger Allegro hand (simulated in MuJoCo or real over CAN) from one RGB camera,
record demonstrations as MCAP episodes, and learn in-hand skills from them.
"""

import os

__version__ = "0.1.0"

# MuJoCo picks its OpenGL back end when it is first imported. Without a display its default (GLFW) cannot render
# offscreen, so choose EGL before any dime module imports mujoco (set MUJOCO_GL yourself to override, e.g. osmesa).
if not os.environ.get("MUJOCO_GL") and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
    os.environ["MUJOCO_GL"] = "egl"
