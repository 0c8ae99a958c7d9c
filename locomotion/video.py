"""Videos of rollouts (`replay --video`, `play --video`): MP4 or GIF, one panel per rollout file.

Each panel is MuJoCo's offscreen render of one robot of a file, posed from its recorded `qpos`,
seen by a camera that tracks the robot's base, with a label naming the file and its checkpoint.
Panels stand side by side and share one clock, as `locomotion replay` plays them. The renderer's
OpenGL is `MUJOCO_GL` (`locomotion/offscreen.py`: choose it before mujoco is imported). Files are
written by imageio: MP4 (H.264) through imageio-ffmpeg's bundled ffmpeg, GIF through Pillow.
"""

from __future__ import annotations

import importlib.util
import os
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from locomotion.errors import DeviceError, UserInputError
from locomotion.offscreen import GL_PACKAGES
from locomotion.rollout import Rollout
from locomotion.sim.scene import GROUND, scene_spec

SUFFIXES = (".mp4", ".gif")
FLOOR_RGB = ((0.42, 0.46, 0.52), (0.28, 0.31, 0.36))  # the checkers that show a plane floor moving by


@dataclass(frozen=True)
class VideoSettings:
    width: int = 640  # px per panel
    height: int = 360
    fps: float | None = None  # None: the rollouts' policy rate
    robot: int = 0  # which robot of each file the camera follows


def check_video_path(path: Path) -> None:
    """Before any work: a file name imageio can write, and the packages to write it."""
    if path.suffix not in SUFFIXES:
        raise UserInputError(f"--video {path}: the file name must end in {' or '.join(SUFFIXES)}")
    needed = ["imageio", "imageio_ffmpeg"] if path.suffix == ".mp4" else ["imageio"]
    missing = [name for name in needed if importlib.util.find_spec(name) is None]
    if missing:
        raise UserInputError(f"--video {path} needs {' and '.join(missing)}: pip install 'locomotion[video]'")


def check_renderer() -> None:
    """Fail now, in one line, when this machine cannot render offscreen with its `MUJOCO_GL`."""
    backend = os.environ.get("MUJOCO_GL", "")
    try:
        context = mujoco.GLContext(8, 8)
        context.make_current()
        context.free()
    except Exception as e:  # whatever the backend raises (ImportError, EGL or OSMesa errors)
        first_line = (str(e).strip().splitlines() or [type(e).__name__])[0]
        needs = GL_PACKAGES.get(backend, "a working OpenGL")
        raise DeviceError(
            f"cannot render offscreen with MUJOCO_GL={backend!r} ({first_line}); it needs {needs}, "
            "or set MUJOCO_GL to another backend (osmesa, egl)"
        ) from None


def write_video(rollouts: list[Rollout], labels: list[str], path: Path, settings: VideoSettings) -> int:
    """Render `rollouts` side by side into `path` (.mp4 or .gif); returns the number of frames."""
    import imageio.v2 as imageio

    for rollout, label in zip(rollouts, labels, strict=True):
        if settings.robot >= rollout.num_robots:
            raise UserInputError(
                f"--robot {settings.robot}: {label} holds robots 0..{rollout.num_robots - 1}"
            )
    fps = settings.fps or 1 / min(r.policy_dt for r in rollouts)
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.suffix == ".gif":
        writer = imageio.get_writer(path, mode="I", duration=1000 / fps, loop=0)  # Pillow; ms per frame
    else:
        writer = imageio.get_writer(path, fps=fps, codec="libx264", macro_block_size=2)
    panels = [Panel(r, label, settings) for r, label in zip(rollouts, labels, strict=True)]
    count = 0
    try:
        for time_s in frame_times(rollouts, fps):
            writer.append_data(np.concatenate([p.render(time_s) for p in panels], axis=1))
            count += 1
    finally:
        writer.close()
        for panel in panels:
            panel.close()
    return count


def frame_times(rollouts: list[Rollout], fps: float) -> Iterator[float]:
    """The times of the frames, from 0 until the longest rollout ends."""
    duration = max(r.num_steps * r.policy_dt for r in rollouts)
    for k in range(max(1, round(duration * fps))):
        yield k / fps


class Panel:
    """One rollout's robot, rendered at any time of the rollout by a camera that tracks its base."""

    def __init__(self, rollout: Rollout, label: str, settings: VideoSettings):
        self.rollout, self.robot = rollout, settings.robot
        self.model = video_model(rollout)
        self.data = mujoco.MjData(self.model)
        self.renderer = mujoco.Renderer(self.model, settings.height, settings.width)
        self.camera = tracking_camera(self.model, rollout.qpos[0, self.robot])
        self.label = f"{label}  ({Path(rollout.checkpoint).name})"

    def render(self, time_s: float) -> np.ndarray:
        """[height, width, 3] uint8 of the step shown at `time_s` (the last one once it has ended)."""
        step = min(round(time_s / self.rollout.policy_dt), self.rollout.num_steps - 1)
        self.data.qpos[:] = self.rollout.qpos[step, self.robot]
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_comPos(self.model, self.data)  # the tracking camera follows the base's subtree COM
        self.renderer.update_scene(self.data, self.camera)
        return draw_label(self.renderer.render(), self.label)

    def close(self) -> None:
        self.renderer.close()


def video_model(rollout: Rollout) -> mujoco.MjModel:
    """The rollout's scene, with a checkered plane floor (so that walking shows against it), a sky,
    and light that follows the robot."""
    spec = scene_spec(rollout.scene_xml, rollout.terrain_heights if rollout.terrain_heights.size else None)
    floor = spec.geom(GROUND)
    if floor.type == mujoco.mjtGeom.mjGEOM_PLANE:
        spec.add_texture(
            name="video_checker",
            type=mujoco.mjtTexture.mjTEXTURE_2D,
            builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER,
            rgb1=FLOOR_RGB[0],
            rgb2=FLOOR_RGB[1],
            width=64,
            height=64,
        )
        material = spec.add_material(name="video_floor", texrepeat=[2, 2], texuniform=True)
        material.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "video_checker"
        floor.material = "video_floor"
        floor.size = [0, 0, 0.05]
    spec.add_texture(
        type=mujoco.mjtTexture.mjTEXTURE_SKYBOX,
        builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT,
        rgb1=(0.55, 0.65, 0.78),
        rgb2=(0.1, 0.1, 0.14),
        width=64,
        height=64,
    )
    spec.visual.headlight.ambient = (0.35, 0.35, 0.35)
    spec.visual.headlight.diffuse = (0.5, 0.5, 0.5)
    base = spec.bodies[1]  # the first body under the world: the robot's base (free joint)
    base.add_light(pos=[0, 0, 3], dir=[0, 0, -1], mode=mujoco.mjtCamLight.mjCAMLIGHT_TRACK, castshadow=False)
    return spec.compile()


def tracking_camera(model: mujoco.MjModel, qpos: np.ndarray) -> mujoco.MjvCamera:
    """Beside and above the base, at a distance that fits the robot standing at `qpos`."""
    data = mujoco.MjData(model)
    data.qpos[:] = qpos
    mujoco.mj_kinematics(model, data)
    base = model.jnt_bodyid[list(model.jnt_type).index(mujoco.mjtJoint.mjJNT_FREE)]
    bodies = data.xpos[1:]
    size = float(np.ptp(bodies, axis=0).max())  # the robot's largest extent, m
    camera = mujoco.MjvCamera()
    camera.type = mujoco.mjtCamera.mjCAMERA_TRACKING
    camera.trackbodyid = base
    camera.distance = 3.0 * size + 0.3
    camera.azimuth, camera.elevation = 135.0, -20.0
    return camera


def draw_label(pixels: np.ndarray, text: str) -> np.ndarray:
    """`text` in the top-left corner, white on a dark band."""
    from PIL import Image, ImageDraw, ImageFont

    image = Image.fromarray(pixels)
    draw = ImageDraw.Draw(image)
    font = ImageFont.load_default(size=max(8, pixels.shape[0] // 22))
    *_, right, bottom = draw.textbbox((6, 4), text, font=font)
    draw.rectangle((0, 0, right + 6, bottom + 4), fill=(20, 20, 24))
    draw.text((6, 4), text, fill=(235, 235, 235), font=font)
    return np.asarray(image)
