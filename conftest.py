"""Loaded by pytest before tests/conftest.py, which imports mujoco: MuJoCo reads MUJOCO_GL once, when
it is imported, and the video tests render offscreen in the test process."""

from locomotion.offscreen import choose_gl

choose_gl()
