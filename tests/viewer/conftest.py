"""Viewer fixtures: a stand-in live source, a real recording, servers on free ports, and a minimal
websocket client that decodes what viser sends, as a browser would."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from pathlib import Path

import msgspec
import mujoco
import numpy as np
import pytest
import viser
import zstandard
from websockets.sync.client import connect

from locomotion.config import load_task
from locomotion.play import play
from locomotion.policy import bundled_policy
from locomotion.rollout import Frame
from locomotion.sim.scene import Scene
from locomotion.viewer.server import start_server


class FakeSource:
    """A `LiveSource` of go1 robots that slide along x, 1 cm per step, posed by C MuJoCo.

    It remembers each call and the thread it came from."""

    def __init__(self, scene: Scene, num_robots: int):
        self.scene_xml = scene.xml
        self.policy_dt = 0.02
        self.num_robots = num_robots
        self.reward_names = ["track_lin_vel_xy", "feet_air_time"]
        self.foot_names = list(scene.robot.feet)
        self.command_ranges = np.array([[-1.0, 1.0], [-0.5, 0.5], [-2.0, 2.0]])
        self.terrain_heights = np.zeros((0, 0), np.float32)
        self.calls: list[tuple[str, tuple, int]] = []  # (method, arguments, thread id)
        self.steps = 0
        self._model, self._data, self._home = scene.model, mujoco.MjData(scene.model), scene.home_qpos

    def frame(self) -> Frame:
        qpos = np.tile(self._home, (self.num_robots, 1))
        qpos[:, 0] += 0.01 * self.steps
        poses = []
        for q in qpos:
            self._data.qpos[:] = q
            mujoco.mj_kinematics(self._model, self._data)
            poses.append((self._data.xpos.copy(), self._data.xquat.copy()))
        r, k, f = self.num_robots, len(self.reward_names), len(self.foot_names)
        return Frame(
            qpos=qpos.astype(np.float32),
            body_pos=np.stack([p for p, _ in poses]).astype(np.float32),
            body_quat=np.stack([q for _, q in poses]).astype(np.float32),
            commands=np.zeros((r, 3), np.float32),
            base_lin_vel=np.full((r, 3), 0.5, np.float32),
            base_ang_vel=np.zeros((r, 3), np.float32),
            rewards=np.ones((r, k), np.float32),
            foot_contact=np.ones((r, f), bool),
        )

    def _called(self, name: str, *args) -> None:
        self.calls.append((name, args, threading.get_ident()))

    def step(self) -> None:
        self._called("step")
        self.steps += 1

    def reset(self) -> None:
        self._called("reset")
        self.steps = 0

    def hold_command(self, robot: int, command: np.ndarray) -> None:
        self._called("hold_command", robot, tuple(float(c) for c in command))

    def release_command(self, robot: int) -> None:
        self._called("release_command", robot)


@pytest.fixture
def server():
    """A viser server on a free port of 127.0.0.1."""
    server = start_server("127.0.0.1", 0)
    yield server
    server.stop()


@pytest.fixture(scope="session")
def recording(tmp_path_factory) -> Path:
    """40 steps of 2 go1-flat robots under the bundled policy, recorded by `play` itself."""
    path = tmp_path_factory.mktemp("rollouts") / "gait.npz"
    task = load_task("go1-flat")
    _, rollout = play(task, bundled_policy(task.name), num_envs=2, steps=40, device="cpu", record=True)
    assert rollout is not None
    rollout.save(path)
    return path


def wait_for(condition: Callable[[], bool], timeout: float = 10.0) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.02)


class ViserClient:
    """What a browser does over viser's websocket: receive and decode messages, report a camera, send
    GUI updates."""

    def __init__(self, port: int):
        self._socket = connect(f"ws://127.0.0.1:{port}", subprotocols=[f"viser-v{viser.__version__}"])
        self.messages: list[dict] = []

    def close(self) -> None:
        self._socket.close()

    def receive_until(self, condition: Callable[[list[dict]], bool], timeout: float = 10.0) -> list[dict]:
        deadline = time.monotonic() + timeout
        while not condition(self.messages):
            assert time.monotonic() < deadline, f"timed out; got {[m['type'] for m in self.messages]}"
            self.messages += decode(self._socket.recv(timeout=deadline - time.monotonic()))
        return self.messages

    def report_camera(self) -> None:
        """The message after which viser counts a browser as connected (and runs its GUI callbacks)."""
        pose = {"wxyz": (1.0, 0.0, 0.0, 0.0), "position": (3.0, 3.0, 3.0), "look_at": (0.0, 0.0, 0.0)}
        lens = {"fov": 1.3, "near": 0.01, "far": 1000.0, "image_height": 720, "image_width": 1280}
        self.send(type="ViewerCameraMessage", up_direction=(0.0, 0.0, 1.0), **pose, **lens)

    def set_gui(self, label: str, value) -> None:
        """Change the GUI input labelled `label` (a click, for a button), as a user would."""
        self.receive_until(lambda messages: any(_label(m) == label for m in messages))
        uuid = next(m["uuid"] for m in self.messages if _label(m) == label)
        self.send(type="GuiUpdateMessage", uuid=uuid, updates={"value": value})

    def send(self, **message) -> None:
        self._socket.send(msgspec.msgpack.encode(message))


def last_sent(messages: list[dict], name: str, prop: str) -> np.ndarray | None:
    """The last value sent for property `prop` of scene node `name`, if any."""
    sent = [m["updates"][prop] for m in messages if m.get("name") == name and prop in m.get("updates", {})]
    return sent[-1] if sent else None


def _label(message: dict) -> str | None:
    """The label of a GUI input (its create message carries a value; a folder's does not)."""
    return message["props"].get("label") if message["type"].startswith("Gui") and "value" in message else None


def decode(frame: bytes) -> list[dict]:
    """The messages of one websocket frame: zstd-compressed msgpack, then raw arrays 8-byte aligned."""
    inner_size, compressed_size = int.from_bytes(frame[:8], "little"), int.from_bytes(frame[8:16], "little")
    payload = msgspec.msgpack.decode(
        zstandard.ZstdDecompressor().decompress(frame[16 : 16 + compressed_size], max_output_size=inner_size)
    )
    buffers = aligned_buffers(frame, 16 + compressed_size, payload["binaryBufferLengths"])
    return [with_arrays(m, buffers) for m in payload["messages"]]


def aligned_buffers(data: bytes, offset: int, lengths: list[int]) -> list[bytes]:
    """The raw arrays that follow viser's msgpack, each starting at a multiple of 8 bytes."""
    buffers = []
    for length in lengths:
        offset += -offset % 8
        buffers.append(data[offset : offset + length])
        offset += length
    return buffers


def with_arrays(value, buffers: list[bytes]):
    """`value` with its binary placeholders replaced by flat numpy arrays."""
    if isinstance(value, dict):
        if "__binary_index" in value:
            return np.frombuffer(buffers[value["__binary_index"]], value["dtype"])
        return {k: with_arrays(v, buffers) for k, v in value.items()}
    if isinstance(value, list):
        return [with_arrays(v, buffers) for v in value]
    return value
