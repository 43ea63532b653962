"""seal_msgs_py.mavlink_link over its byte-stream transports: serial (a pseudo-terminal pair) and TCP (loopback only).

The link under test is opened and used exactly as the bridge and the PX4-like endpoint do
(``MavlinkLink(url, sysid, compid)``, ``open``, ``poll``, ``send(link.mav.X_encode(...))``, ``close``).
The peer is a plain pymavlink ``MAVLink`` object on the other end of the pty / socket. It is built from
``pymavlink.dialects.v20.all``: the MAVLink 2 module of the dialect ``mavutil.mavlink`` points to
(``mavutil.mavlink`` itself is the MAVLink 1 module unless the process-global ``MAVLINK20`` switch is
set, which would change every other test in the process).

Every test polls for its conditions with a short deadline (no fixed waits), sends nothing off loopback
and closes every fd and socket it made (checked by counting /proc/self/fd).
"""
from __future__ import annotations

import contextlib
import gc
import importlib.util
import os
import random
import select
import socket
import struct
import sys
import termios
import time

import pytest
from pymavlink.dialects.v20 import all as peer_dialect
from seal_msgs_py.mavlink_link import MavlinkLink

from seal_msgs_py import mavlink_link

# pyserial (requirements.txt): pymavlink needs it for serial ports; without it only the TCP tests run
needs_pyserial = pytest.mark.skipif(importlib.util.find_spec("serial") is None, reason="pyserial is not installed")

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="pty, /proc/self/fd and TCP backlog semantics of Linux")

BRIDGE_IDS = (245, 191)  # our side: an onboard computer
PX4_IDS = (1, 1)
V2_MARKER = 0xFD
DEADLINE = 3.0  # s, upper bound of every wait; the conditions are normally met within milliseconds


def _open_fds() -> int:
    gc.collect()
    return len(os.listdir("/proc/self/fd"))


@pytest.fixture(autouse=True)
def no_fd_leak():
    before = _open_fds()
    yield
    assert _open_fds() == before, "a test left a file descriptor or socket open"


class Peer:
    """The far end: writes frames with its own pymavlink MAVLink 2 encoder, parses what it reads."""

    def __init__(self, write, read, fileno: int):
        self._write, self._read, self.fileno = write, read, fileno
        self.mav = peer_dialect.MAVLink(self, srcSystem=PX4_IDS[0], srcComponent=PX4_IDS[1])
        self.mav.robust_parsing = True
        self.raw = bytearray()  # every byte read
        self.messages: list = []

    def write(self, buf) -> None:  # pymavlink calls this with each packed frame
        self._write(bytes(buf))

    def heartbeat(self, tag: int) -> None:
        """A PX4-like HEARTBEAT; ``tag`` goes into custom_mode so the receiver can tell them apart."""
        self.mav.send(self.mav.heartbeat_encode(peer_dialect.MAV_TYPE_QUADROTOR, peer_dialect.MAV_AUTOPILOT_PX4,
                                                0, tag, peer_dialect.MAV_STATE_STANDBY))

    def drain(self) -> None:
        while select.select([self.fileno], [], [], 0)[0]:
            data = self._read()
            if not data:
                break
            self.raw += data
            self.messages += self.mav.parse_buffer(bytearray(data)) or []

    def wait_for(self, pred, link: MavlinkLink | None = None) -> bool:
        """Read until ``pred(self.messages)``; ``link`` is polled meanwhile (it flushes a kept write tail)."""
        end = time.monotonic() + DEADLINE
        while time.monotonic() < end:
            self.drain()
            if pred(self.messages):
                return True
            if link is not None:
                link.poll()
            select.select([self.fileno], [], [], 0.01)
        return False


def pty_peer(master: int) -> Peer:
    return Peer(lambda b: _write_all_fd(master, b), lambda: _read_fd(master), master)


def tcp_peer(sock: socket.socket) -> Peer:
    return Peer(sock.sendall, lambda: sock.recv(65536), sock.fileno())


def _write_all_fd(fd: int, data: bytes) -> None:
    while data:
        select.select([], [fd], [], DEADLINE)
        data = data[os.write(fd, data):]


def _read_fd(fd: int) -> bytes:
    try:
        return os.read(fd, 65536)
    except BlockingIOError:
        return b""


def poll_until(link: MavlinkLink, got: list, pred) -> bool:
    """Poll ``link`` into ``got`` until ``pred(got)`` or the deadline."""
    end = time.monotonic() + DEADLINE
    while time.monotonic() < end:
        got += link.poll()
        if pred(got):
            return True
        time.sleep(0.002)
    return False


def heartbeats(msgs, autopilot=None) -> list:
    return [m for m in msgs if m.get_type() == "HEARTBEAT" and (autopilot is None or m.autopilot == autopilot)]


def garbage_burst(peer: Peer) -> bytes:
    """Text, seeded random bytes (frame-start markers included), a frame with a wrong CRC, a truncated frame."""
    rng = random.Random(20240611)
    frame = peer.mav.heartbeat_encode(peer_dialect.MAV_TYPE_QUADROTOR, peer_dialect.MAV_AUTOPILOT_PX4, 0, 999,
                                      peer_dialect.MAV_STATE_STANDBY).pack(peer.mav)
    bad_crc = bytearray(frame)
    bad_crc[-1] ^= 0x5A
    noise = bytes(rng.randrange(256) for _ in range(400)) + bytes([V2_MARKER, 0xFE, 0x00]) + bytes(rng.randrange(256) for _ in range(40))
    return b"NOT MAVLINK AT ALL\r\n" + noise + bytes(bad_crc) + bytes(frame[:7])


def exchange_with_garbage(link: MavlinkLink, peer: Peer) -> None:
    """HEARTBEAT both ways, a garbage burst into the link, then HEARTBEAT both ways again."""
    M = mavlink_link.mavlink2
    got: list = []
    # PX4 -> link
    peer.heartbeat(1)
    assert poll_until(link, got, lambda g: heartbeats(g)), "no HEARTBEAT reached the link"
    hb = heartbeats(got)[0]
    assert (hb.get_srcSystem(), hb.get_srcComponent(), hb.autopilot, hb.custom_mode) == (*PX4_IDS, M.MAV_AUTOPILOT_PX4, 1)
    assert link.rx_bad_data == 0
    # link -> PX4, as MAVLink 2 frames carrying our ids
    assert link.send(link.mav.heartbeat_encode(M.MAV_TYPE_ONBOARD_CONTROLLER, M.MAV_AUTOPILOT_INVALID, 0, 0, M.MAV_STATE_ACTIVE))
    assert peer.wait_for(lambda ms: heartbeats(ms))
    hb = heartbeats(peer.messages)[0]
    assert peer.raw[0] == V2_MARKER and hb.get_signed() is False
    assert (hb.get_srcSystem(), hb.get_srcComponent(), hb.type) == (*BRIDGE_IDS, M.MAV_TYPE_ONBOARD_CONTROLLER)

    # garbage, then tagged heartbeats 2..N: the parser resynchronises; frames overlapping a bogus header
    # inside the garbage may be lost (at most one maximum frame, 280 bytes = 14 heartbeats of 21 bytes)
    bad_before, error_before = link.rx_bad_data, link.last_error
    peer.write(garbage_burst(peer))
    n_last = 40
    for tag in range(2, n_last + 1):
        peer.heartbeat(tag)
    got.clear()
    assert poll_until(link, got, lambda g: any(h.custom_mode == n_last for h in heartbeats(g))), "the link did not resynchronise"
    tags = [h.custom_mode for h in heartbeats(got)]
    assert tags == sorted(tags) and set(tags) <= set(range(2, n_last + 1)) and 999 not in tags
    assert len(tags) >= n_last - 1 - 14
    assert link.is_open and link.last_error == error_before  # garbage is no transport error
    # a bogus header whose message id is not in the dialect has no CRC to check: it comes back as UNKNOWN_<id>
    assert link.rx_bad_data > bad_before and all(m.get_type() in ("HEARTBEAT", "BAD_DATA") or m.get_type().startswith("UNKNOWN_") for m in got)
    # and the other direction still works
    peer.messages.clear()
    assert link.send(link.mav.heartbeat_encode(M.MAV_TYPE_ONBOARD_CONTROLLER, M.MAV_AUTOPILOT_INVALID, 0, 0, M.MAV_STATE_ACTIVE))
    assert peer.wait_for(lambda ms: heartbeats(ms)) and not [m for m in peer.messages if m.get_type() == "BAD_DATA"]


def fill_until_refused(link: MavlinkLink, limit: int = 200_000) -> float:
    """Send heartbeats to a peer that does not read until one is refused; the time it took [s]."""
    M = mavlink_link.mavlink2
    t0 = time.monotonic()
    for _ in range(limit):
        if not link.send(link.mav.heartbeat_encode(M.MAV_TYPE_ONBOARD_CONTROLLER, M.MAV_AUTOPILOT_INVALID, 0, 0, M.MAV_STATE_ACTIVE)):
            return time.monotonic() - t0
    raise AssertionError(f"{limit} frames went out to a peer that reads nothing")


def check_stall_recovery(link: MavlinkLink, peer: Peer) -> None:
    """A peer that stops reading: send fails at once instead of blocking; nothing sent is truncated."""
    took = fill_until_refused(link)
    assert took < DEADLINE
    assert link.is_open and link.tx_errors == 1 and "transmit buffer full" in link.last_error
    sent = link.tx_messages
    assert sent > 10
    # the peer reads again: it gets every frame the link counted as sent, each one whole
    assert peer.wait_for(lambda ms: len(ms) >= sent, link), f"peer got {len(peer.messages)} of {sent} frames"
    assert len(peer.messages) == sent and all(m.get_type() == "HEARTBEAT" for m in peer.messages)
    assert [m.get_seq() for m in peer.messages] == [i % 256 for i in range(sent)]  # in order, none lost or cut
    M = mavlink_link.mavlink2
    assert link.send(link.mav.heartbeat_encode(M.MAV_TYPE_ONBOARD_CONTROLLER, M.MAV_AUTOPILOT_INVALID, 0, 0, M.MAV_STATE_ACTIVE))
    assert peer.wait_for(lambda ms: len(ms) == sent + 1)


# ---------------------------------------------------------------------------------------------- serial


@pytest.fixture
def pty():
    """(master fd, slave fd, slave device path); the link opens the path like a USB serial port."""
    master, slave = os.openpty()
    os.set_blocking(master, False)
    try:
        yield master, slave, os.ttyname(slave)
    finally:
        for fd in (master, slave):
            try:
                os.close(fd)
            except OSError:
                pass  # closed by the test


@needs_pyserial
def test_serial_heartbeats_both_ways_survive_a_garbage_burst(pty):
    master, slave, path = pty
    link = MavlinkLink(f"serial:{path}:921600", *BRIDGE_IDS)
    link.open()
    try:
        assert link.is_open and str(link.url) == f"serial:{path}:921600"
        attrs = termios.tcgetattr(slave)  # the baud rate and raw mode reached the device
        assert attrs[4] == attrs[5] == termios.B921600
        assert not attrs[3] & (termios.ICANON | termios.ECHO) and not attrs[1] & termios.OPOST
        exchange_with_garbage(link, pty_peer(master))
    finally:
        link.close()
    assert not link.is_open


@needs_pyserial
def test_serial_bare_device_url_is_a_serial_link(pty):
    master, _, path = pty
    link = MavlinkLink(f"{path}:921600", *BRIDGE_IDS)
    assert link.url.kind == "serial" and link.url.baud == 921600
    link.open()
    try:
        peer = pty_peer(master)
        peer.heartbeat(5)
        got: list = []
        assert poll_until(link, got, lambda g: heartbeats(g)) and heartbeats(got)[0].custom_mode == 5
    finally:
        link.close()


@needs_pyserial
def test_serial_stalled_peer_does_not_block_send(pty):
    """pymavlink's pyserial write blocked forever here (the node would hang on a stalled USB port)."""
    master, _, path = pty
    link = MavlinkLink(f"serial:{path}:921600", *BRIDGE_IDS)
    link.open()
    try:
        check_stall_recovery(link, pty_peer(master))
    finally:
        link.close()


@needs_pyserial
def test_serial_device_gone_closes_the_link_with_the_reason(pty, capsys):
    master, _, path = pty
    link = MavlinkLink(f"serial:{path}:921600", *BRIDGE_IDS)
    link.open()
    try:
        os.close(master)  # the other end disappears, like an unplugged USB serial adapter
        got: list = []
        assert poll_until(link, got, lambda g: not link.is_open)
        assert link.last_error.startswith("receive failed:") and got == []
        assert link.poll() == [] and not link.send(mavlink_link.mavlink2.MAVLink_heartbeat_message(0, 0, 0, 0, 0, 3))
    finally:
        link.close()
        link.close()  # idempotent
    assert "dead" not in capsys.readouterr().out


def test_serial_missing_device_raises_oserror():
    link = MavlinkLink("serial:/dev/seal-no-such-tty:921600", *BRIDGE_IDS)
    with pytest.raises(OSError, match="seal-no-such-tty"):
        link.open()
    assert not link.is_open


# ---------------------------------------------------------------------------------------------- TCP


@contextlib.contextmanager
def open_tcp_link(port: int):
    """The bridge's side: a link to ``tcp:127.0.0.1:port``, opened, closed on exit."""
    link = MavlinkLink(f"tcp:127.0.0.1:{port}", *BRIDGE_IDS)
    link.open()
    try:
        yield link
    finally:
        link.close()


def reset(conn: socket.socket) -> None:
    """Close ``conn`` with an RST (linger 0) instead of a FIN."""
    conn.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))
    conn.close()


@pytest.fixture
def listener():
    """A TCP server socket on 127.0.0.1 (an ephemeral port), like PX4 SITL's or a radio bridge's TCP port."""
    srv = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    srv.bind(("127.0.0.1", 0))
    srv.listen(1)
    srv.settimeout(DEADLINE)
    accepted: list[socket.socket] = []

    def accept() -> socket.socket:
        conn, addr = srv.accept()
        assert addr[0] == "127.0.0.1"
        conn.setblocking(False)
        accepted.append(conn)
        return conn

    try:
        yield srv, srv.getsockname()[1], accept
    finally:
        for c in accepted:
            c.close()
        srv.close()


def test_tcp_heartbeats_both_ways_survive_a_garbage_burst(listener):
    _, port, accept = listener
    with open_tcp_link(port) as link:
        exchange_with_garbage(link, tcp_peer(accept()))


def test_tcp_peer_close_is_a_transport_error_and_open_reconnects(listener, capsys):
    _, port, accept = listener
    with open_tcp_link(port) as link:
        conn = accept()
        peer = tcp_peer(conn)
        peer.heartbeat(7)
        conn.shutdown(socket.SHUT_WR)  # FIN right behind the frame
        got: list = []
        assert poll_until(link, got, lambda g: not link.is_open), "peer close went unnoticed"
        assert [h.custom_mode for h in heartbeats(got)] == [7]  # what arrived before the close is returned
        assert link.last_error == "receive failed: connection closed by peer"
        assert link.poll() == [] and link.mav is None
        assert capsys.readouterr().out == ""  # pymavlink printed "EOF on TCP socket" on every poll before
        # reconnecting is the owner's call: open() again
        link.open()
        exchange_with_garbage(link, tcp_peer(accept()))


def test_tcp_peer_reset_is_a_transport_error(listener):
    _, port, accept = listener
    with open_tcp_link(port) as link:
        conn = accept()
        reset(conn)
        got: list = []
        assert poll_until(link, got, lambda g: not link.is_open)
        assert link.last_error.startswith("receive failed:") and "reset" in link.last_error.lower()


def test_tcp_send_after_peer_close_fails_without_printing(listener, capsys):
    _, port, accept = listener
    with open_tcp_link(port) as link:
        conn = accept()
        reset(conn)
        end = time.monotonic() + DEADLINE
        while link.send(link.mav.heartbeat_encode(0, 0, 0, 0, 0)) and time.monotonic() < end:
            time.sleep(0.002)  # the first sends may still land in the kernel buffer
        assert link.tx_errors == 1 and link.last_error.startswith("send failed:") and link.is_open
        assert poll_until(link, [], lambda g: not link.is_open)  # poll() then closes the link
    assert capsys.readouterr().out == ""


def test_tcp_stalled_peer_does_not_block_send_and_frames_stay_whole(listener):
    srv, port, accept = listener
    srv.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)  # small buffers: the stall comes after ~1000 frames
    with open_tcp_link(port) as link:
        conn = accept()
        link.conn.port.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 4096)
        check_stall_recovery(link, tcp_peer(conn))


def test_tcp_connection_refused_raises_at_once():
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))  # bound, not listening: connections to it are refused, nobody else gets the port
        link = MavlinkLink(f"tcp:127.0.0.1:{s.getsockname()[1]}", *BRIDGE_IDS)
        t0 = time.monotonic()
        with pytest.raises(ConnectionRefusedError):
            link.open()
        assert time.monotonic() - t0 < 0.5 and not link.is_open


def test_tcp_connect_waits_at_most_the_connect_timeout(monkeypatch):
    """A peer that never answers the handshake (here: a listener with a full accept queue)."""
    monkeypatch.setattr(mavlink_link, "TCP_CONNECT_TIMEOUT_S", 0.2)
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as srv, socket.socket(socket.AF_INET, socket.SOCK_STREAM) as filler:
        srv.bind(("127.0.0.1", 0))
        srv.listen(0)
        filler.connect(srv.getsockname())  # fills the accept queue: later handshakes get no answer
        link = MavlinkLink(f"tcp:127.0.0.1:{srv.getsockname()[1]}", *BRIDGE_IDS)
        t0 = time.monotonic()
        with pytest.raises(TimeoutError):
            link.open()
        assert 0.15 < time.monotonic() - t0 < 1.5 and not link.is_open


def test_bridge_reconnects_a_tcp_link_the_peer_closed(listener):
    """The bridge core on the same link: the peer's close becomes a transport error, the link comes back."""
    from seal_controller.core.mavlink_bridge import MavlinkBridge, load_bridge_config
    from seal_msgs_py.vehicle import load_vehicle

    _, port, accept = listener
    br = MavlinkBridge(load_bridge_config(overrides={"url": f"tcp:127.0.0.1:{port}", "reconnect_period": 0.5}), load_vehicle())
    events: list[str] = []
    t = 0.0

    def step(n: int, peer: Peer | None = None, tag: int = 0) -> None:
        nonlocal t
        for _ in range(n):
            t = round(t + 0.01, 6)
            if peer is not None:
                peer.heartbeat(tag)
                peer.drain()
            events.extend(br.update(t).events)

    try:
        step(1)
        assert br.link.is_open and any(e.startswith("link open: tcp:127.0.0.1") for e in events)
        conn = accept()
        peer = tcp_peer(conn)
        step(20, peer, 1)
        assert br.link_ok and heartbeats(peer.messages)
        conn.shutdown(socket.SHUT_WR)  # the peer closes its side (FIN)
        step(5)
        assert not br.link.is_open
        err = [i for i, e in enumerate(events) if "transport error" in e and "connection closed by peer" in e]
        assert err, events
        step(60)  # reconnect_period later the bridge reopens the link
        assert br.link.is_open and any(e.startswith("link open: tcp:127.0.0.1") for e in events[err[0] + 1:])
        peer = tcp_peer(accept())
        step(20, peer, 2)
        assert br.link_ok and heartbeats(peer.messages)
    finally:
        br.close()
