"""`locomotion replay` and `locomotion play --viewer`, run as a user runs them."""

from __future__ import annotations

import signal
import socket
import subprocess
import sys
import urllib.request

import numpy as np
import pytest

from locomotion.cli import main
from locomotion.rollout import Rollout
from tests.viewer.conftest import ViserClient, last_sent, wait_for


def _one_line_error(capsys, command: str) -> str:
    errors = [
        line for line in capsys.readouterr().err.splitlines() if line.startswith(f"locomotion {command}:")
    ]
    assert len(errors) == 1, errors
    return errors[0]


def test_a_missing_or_foreign_file_is_a_one_line_error(tmp_path, capsys):
    assert main(["replay", str(tmp_path / "gone.npz")]) == 2
    assert f"Rollout file not found: {tmp_path / 'gone.npz'}" in _one_line_error(capsys, "replay")
    foreign = tmp_path / "foreign.npz"
    np.savez(foreign, weights=np.zeros(3))
    assert main(["replay", str(foreign)]) == 2
    assert "is not a locomotion rollout" in _one_line_error(capsys, "replay")


def _edited(recording, tmp_path, **changes) -> str:
    """`recording` saved again with some of its arrays replaced."""
    with np.load(recording) as data:
        arrays = dict(data) | {name: np.asarray(value) for name, value in changes.items()}
    path = tmp_path / "edited.npz"
    np.savez(path, **arrays)
    return str(path)


def _scene_xml(recording) -> str:
    return Rollout.load(recording).scene_xml


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"scene_xml": "<mujoco><worldbody>"}, "its scene_xml is not well-formed XML"),
        ({"scene_xml": "<mujoco><worldbody><geom size='x'/></worldbody></mujoco>"}, "does not compile: "),
        ({"policy_dt": np.array([0.02, 0.02])}, "policy_dt must be one value (a number), got an array"),
        ({"policy_dt": -0.02}, "policy_dt must be a number > 0, got -0.02"),
        ({"reward_names": np.zeros(3)}, "reward_names must be a list of names, got an array of float64"),
        ({"version": "one"}, "version must be one value (a number), got an array of <U3"),
    ],
    ids=["not-xml", "not-mjcf", "dt-array", "dt-negative", "names-numbers", "version-text"],
)
def test_a_malformed_rollout_is_a_one_line_error(recording, tmp_path, capsys, changes, message):
    path = _edited(recording, tmp_path, **changes)
    assert main(["replay", path]) == 2
    assert message in _one_line_error(capsys, "replay")


def test_a_rollout_that_does_not_fit_its_scene_is_a_one_line_error(recording, tmp_path, capsys):
    rollout = Rollout.load(recording)
    fewer_bodies = rollout.body_pos[:, :, :-1]
    path = _edited(recording, tmp_path, body_pos=fewer_bodies, body_quat=rollout.body_quat[:, :, :-1])
    assert main(["replay", path]) == 2
    nbody = rollout.body_pos.shape[2]
    assert (
        f"its scene does not fit its arrays: the scene has {nbody} bodies, the file {nbody - 1}"
        in _one_line_error(capsys, "replay")
    )
    path = _edited(recording, tmp_path, body_quat=rollout.body_quat[:, :, :-1])
    assert main(["replay", path]) == 2
    assert f"body_quat has {nbody - 1} bodies where {nbody} were expected" in _one_line_error(
        capsys, "replay"
    )
    path = _edited(recording, tmp_path, foot_contact=rollout.foot_contact.astype(np.float32))
    assert main(["replay", path]) == 2
    assert "foot_contact must be [steps, robots, feet], got an array of float32" in _one_line_error(
        capsys, "replay"
    )


@pytest.mark.parametrize(
    "element",
    [
        '<include file="{secret}"/>',
        '<asset><mesh name="m" file="{secret}"/></asset>',
        '<asset><texture name="t" type="cube" fileup="{secret}"/></asset>',
        '<asset><hfield name="h" file="{secret}"/></asset>',
        '<deformable><skin name="s" file="{secret}"/></deformable>',
    ],
    ids=["include", "mesh", "texture", "hfield", "skin"],
)
def test_a_rollout_whose_scene_names_a_file_is_refused_unread(recording, tmp_path, capsys, element):
    secret = tmp_path / "secret.xml"  # were it opened, its parse error would be the message
    secret.write_text("<not mjcf")
    xml = _scene_xml(recording).replace("<worldbody>", element.format(secret=secret) + "<worldbody>", 1)
    assert main(["replay", _edited(recording, tmp_path, scene_xml=xml)]) == 2
    error = _one_line_error(capsys, "replay")
    assert "its scene_xml names a file to read, <" in error and f"={str(secret)!r}>" in error
    assert error.endswith("a rollout's scene must be self-contained, and this one is not opened")


@pytest.fixture
def busy_port():
    """A port of 127.0.0.1 that something already listens on."""
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        yield taken.getsockname()[1]


@pytest.mark.parametrize("command", ["replay", "play"])
def test_a_busy_port_is_a_one_line_error(command, busy_port, recording, capsys):
    argv = (
        ["replay", str(recording)]
        if command == "replay"
        else ["play", "go1-flat", "--viewer", "--device", "cpu"]
    )
    assert main([*argv, "--port", str(busy_port)]) == 2
    message = f"Port {busy_port} on 127.0.0.1 is in use; pick another with --port"
    assert _one_line_error(capsys, command) == f"locomotion {command}: error: {message}"


def test_replay_html_writes_one_self_contained_page(recording, tmp_path, capsys):
    out = tmp_path / "share" / "replay.html"
    assert main(["replay", str(recording), str(recording), "--html", str(out)]) == 0
    assert f"wrote {out}" in capsys.readouterr().out
    page = out.read_text()
    assert "window.__VISER_EMBED_DATA__=" in page
    assert "<script src=" not in page and '<link rel="stylesheet"' not in page  # nothing to fetch


def test_play_viewer_serves_until_ctrl_c_and_records_what_was_watched(tmp_path):
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    out = tmp_path / "watched.npz"
    argv = ["play", "go1-flat", "--viewer", "--port", str(port), "--device", "cpu", "--num-envs", "2"]
    user = subprocess.Popen(
        [sys.executable, "-m", "locomotion", *argv, "--record", str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        # As at a terminal. A suite run as a background job inherits SIGINT ignored, and so would
        # the viewer, which Ctrl-C could then not stop.
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    try:
        wait_for(lambda: user.poll() is not None or _serves(port), timeout=180)
        assert user.poll() is None, user.communicate()
        client = ViserClient(port)
        client.receive_until(lambda ms: last_sent(ms, "/robots/box", "batched_positions") is not None)
        client.close()
    finally:
        user.send_signal(signal.SIGINT)
        stdout, stderr = user.communicate(timeout=180)
    assert user.returncode == 130, stderr
    assert f"viewer at http://127.0.0.1:{port}" in stdout and f"recorded       {out}" in stdout
    rollout = Rollout.load(out)
    assert rollout.num_robots == 2 and rollout.num_steps > 0 and rollout.task == "go1-flat"


def _serves(port: int) -> bool:
    try:
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=1) as response:
            return response.status == 200
    except OSError:
        return False
