"""The viser server: it serves the page on the asked-for port, speaks viser's subprotocol, and a port
or host it cannot have is one clear error."""

from __future__ import annotations

import socket
import urllib.request

import pytest

from locomotion.errors import UserInputError
from locomotion.viewer.server import start_server
from tests.viewer.conftest import ViserClient


def test_it_serves_the_page_and_sends_scene_messages(server):
    port = server.get_port()
    with urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=10) as response:
        assert response.status == 200 and "<title>Viser</title>" in response.read().decode()
    server.scene.add_box("/probe", dimensions=(1.0, 2.0, 3.0), color=(255, 0, 0))
    client = ViserClient(port)
    try:
        messages = client.receive_until(lambda ms: any(m.get("name") == "/probe" for m in ms))
    finally:
        client.close()
    box = next(m for m in messages if m.get("name") == "/probe")
    assert box["type"] == "BoxMessage" and list(box["props"]["dimensions"]) == [1.0, 2.0, 3.0]


def test_a_port_in_use_is_a_clear_error():
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        with pytest.raises(UserInputError) as error:
            start_server("127.0.0.1", port)
    assert str(error.value) == f"Port {port} on 127.0.0.1 is in use; pick another with --port"


def test_an_unknown_host_is_a_clear_error():
    with pytest.raises(UserInputError, match=r"Cannot listen on host 'no-such-host\.invalid'"):
        start_server("no-such-host.invalid", 0)


def test_a_host_other_than_loopback_gets_a_one_line_warning(capsys):
    for host in ("127.0.0.1", "localhost"):
        start_server(host, 0).stop()
        assert capsys.readouterr().err == ""
    server = start_server("0.0.0.0", 0)
    try:
        warning = capsys.readouterr().err.splitlines()
        assert warning == [
            f"warning: the viewer on 0.0.0.0 has no authentication: anyone who can reach port "
            f"{server.get_port()} can watch and steer it (the default, 127.0.0.1, is this machine only)"
        ]
    finally:
        server.stop()
