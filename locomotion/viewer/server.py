"""Starting the viser server: on the asked-for host and port only, or one clear error.

The viewer has no authentication: whoever reaches its port watches the robots and steers them. It
listens on 127.0.0.1 unless told otherwise; any other address gets a one-line warning.
"""

from __future__ import annotations

import errno
import ipaddress
import socket
import sys

import viser

from locomotion.errors import UserInputError


def check_bindable(host: str, port: int) -> None:
    """Raise `UserInputError` unless a server could listen on `host`:`port` now.

    viser would silently move to the next free port, and hang on a host it cannot bind."""
    try:
        family, kind, proto, _, address = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)[0]
    except socket.gaierror:
        raise UserInputError(
            f"Cannot listen on host {host!r}: no such address; pick another with --host"
        ) from None
    with socket.socket(family, kind, proto) as probe:
        # As the server's own socket does: a port left in TIME_WAIT by an earlier run is free.
        probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            probe.bind(address)
        except OSError as e:
            if e.errno == errno.EADDRINUSE:
                raise UserInputError(f"Port {port} on {host} is in use; pick another with --port") from None
            raise UserInputError(f"Cannot listen on {host} port {port}: {e.strerror}") from None


def is_loopback(host: str) -> bool:
    """Whether every address `host` names is this machine's own (127.0.0.0/8, ::1)."""
    try:
        addresses = {str(info[4][0]) for info in socket.getaddrinfo(host, None)}
        return bool(addresses) and all(ipaddress.ip_address(a.split("%")[0]).is_loopback for a in addresses)
    except (socket.gaierror, ValueError):
        return False


def start_server(host: str, port: int) -> viser.ViserServer:
    """A running viser server (z up, as MuJoCo) on `host`:`port`; port 0 takes any free one."""
    check_bindable(host, port)
    server = viser.ViserServer(host=host, port=port, verbose=False)
    if not is_loopback(host):
        print(
            f"warning: the viewer on {host} has no authentication: anyone who can reach port "
            f"{server.get_port()} can watch and steer it (the default, 127.0.0.1, is this machine only)",
            file=sys.stderr,
        )
    return server
