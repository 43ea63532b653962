"""One UDP port, one link: a second ``udpin`` link (or any socket) on a port already in use fails at
``open`` with a one-line reason instead of silently sharing it (pymavlink binds with SO_REUSEADDR, with
which Linux lets two UDP sockets bind the same port and delivers the datagrams to only one of them)."""
import socket

import pytest
from seal_msgs_py.mavlink_link import MavlinkLink, PortInUseError


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_second_udpin_link_on_the_same_port_fails_with_a_one_line_error():
    port = _free_port()
    first = MavlinkLink(f"udpin:127.0.0.1:{port}", 1, 1)
    second = MavlinkLink(f"udpin:127.0.0.1:{port}", 1, 1)
    first.open()
    try:
        with pytest.raises(PortInUseError) as e:
            second.open()
        msg = str(e.value)
        assert f"127.0.0.1:{port}" in msg and "already in use" in msg and "\n" not in msg
        assert not second.is_open
        assert isinstance(e.value, OSError)  # what the bridge and the endpoint catch and report
    finally:
        first.close()
    second.open()  # the port is free again once the first link closed it
    assert second.is_open
    second.close()


def test_no_socket_can_join_an_open_udpin_port_even_with_reuseaddr():
    port = _free_port()
    link = MavlinkLink(f"udpin:127.0.0.1:{port}", 1, 1)
    link.open()
    try:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # what pymavlink's mavudp does
            with pytest.raises(OSError):
                s.bind(("127.0.0.1", port))
    finally:
        link.close()


def test_a_port_held_by_a_reuseaddr_socket_is_refused_too():
    port = _free_port()
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as holder:  # e.g. MAVProxy or an older bridge
        holder.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        holder.bind(("127.0.0.1", port))
        with pytest.raises(PortInUseError):
            MavlinkLink(f"udpin:127.0.0.1:{port}", 1, 1).open()
