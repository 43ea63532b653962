"""MAVLink 2 transport shared by the bridge (seal_controller) and the PX4-like endpoint (seal_sim):
connection URLs, byte I/O, parsing, signing (no ROS; needs pymavlink).

URLs
----
* ``udpin:HOST:PORT``   listen on HOST:PORT (PX4 SITL's offboard link sends to 14540). The link locks
  onto one peer, as PX4 does: the source address of the first datagram that holds a valid MAVLink
  frame (CRC, and signature when signing is on). Replies go to that peer only; datagrams from any
  other address are dropped unparsed (``rx_foreign``) while the peer is alive. A peer silent for
  :data:`PEER_TIMEOUT_S` may be replaced by the next address that sends a valid frame
  (``peer_changes``; a restarted vehicle comes back from a new port). One address is kept, never a
  table: pymavlink's UDP server keeps every source address forever and sends each frame to all of
  them, so 1-byte datagrams from thousands of ports multiplied the bridge's sends and starved the
  setpoint stream. The port is the link's alone: a port another socket holds (a second bridge, a
  ground station) makes :meth:`MavlinkLink.open` raise :class:`PortInUseError` with a one-line reason,
  and once open no later socket can share it (pymavlink binds with ``SO_REUSEADDR``, with which Linux
  lets two UDP sockets bind one port and hands the vehicle's datagrams to the newer one).
* ``udpout:HOST:PORT``  send to HOST:PORT from an ephemeral local port.
* ``tcp:HOST:PORT``     TCP client (e.g. PX4 SITL's TCP port, a telemetry radio bridge).
* ``serial:/dev/ttyACM0:921600`` or ``/dev/ttyACM0:921600``  serial port at a baud rate (hardware;
  needs ``pyserial``). A bare ``DEVICE:BAUD`` is recognised when DEVICE starts with ``/dev/`` or
  ``COM`` (pymavlink alone would read ``/dev/ttyACM0:921600`` as a UDP address).

Security: a UDP/TCP host that is not a loopback address is refused unless ``allow_remote`` is
set (binding ``0.0.0.0`` exposes the vehicle link to the network).

Stream links (TCP, serial)
--------------------------
* :meth:`MavlinkLink.open` on ``tcp`` makes one connection attempt that waits at most
  :data:`TCP_CONNECT_TIMEOUT_S` seconds (refused or timed out: OSError); on ``serial`` a missing or
  inaccessible device raises OSError (pyserial's ``SerialException``).
* The peer closing the TCP connection (EOF or reset) or the serial device going away (USB unplugged)
  is a transport error: the next :meth:`MavlinkLink.poll` returns what arrived before it, closes the
  link and sets ``last_error`` (e.g. ``receive failed: connection closed by peer``). The link does not
  reconnect by itself; the owner calls :meth:`MavlinkLink.open` again (the bridge every
  ``reconnect_period``). A :meth:`MavlinkLink.send` just before that may still return True (the
  bytes went into the OS buffer) or False (``send failed: ...``).
* Writes never block (on POSIX; elsewhere serial writes are pyserial's blocking ones) and a frame is
  written whole or not at all. When the OS buffer is full (the peer stopped reading)
  :meth:`MavlinkLink.send` returns False and counts ``tx_errors``; the tail of a short write is sent
  before the next frame, so the byte stream never carries a truncated frame.
* Garbage bytes and corrupted frames come back as ``BAD_DATA`` and parsing resynchronises on the next
  frame start; a bogus header in the garbage may swallow up to one maximum frame (280 bytes) after it,
  and one with a message id the dialect lacks comes back as ``UNKNOWN_<id>`` (its CRC cannot be checked;
  counted in ``rx_messages``, ignored by the bridge and the endpoint).

Parsing uses a private ``pymavlink.dialects.v20.common.MAVLink`` object per link (MAVLink 2
only, robust parsing): a datagram holding several messages yields them all; bytes that are not
MAVLink, frames with a wrong CRC and frames with a bad or missing signature (when signing is on)
come back as ``BAD_DATA`` messages whose ``reason`` says why. On UDP every datagram is parsed on its
own (an unfinished frame at its end is dropped and counted), as a MAVLink frame never spans datagrams. pymavlink's process-global dialect
switching (``MAVLINK20``, ``mavutil.set_dialect``) is not used.

Signing (MAVLink 2, 32-byte secret key): :func:`load_signing_key` reads it from a file or an
environment variable, as 64 hex digits, 32 raw bytes, or a passphrase (then ``sha256(passphrase)``,
the MAVProxy ``signing setup`` convention). The key is never logged or put in status output.
"""
from __future__ import annotations

import errno
import hashlib
import ipaddress
import os
import socket
import time
from dataclasses import dataclass
from pathlib import Path

from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink2

__all__ = ["LinkUrl", "parse_url", "load_signing_key", "MavlinkLink", "PortInUseError", "mavlink2",
           "TCP_CONNECT_TIMEOUT_S"]


@dataclass(frozen=True)
class LinkUrl:
    """A parsed connection URL: kind in {"udpin", "udpout", "tcp", "serial"}; host/port or device/baud."""

    kind: str
    host: str = ""
    port: int = 0
    device: str = ""
    baud: int = 0

    def __str__(self) -> str:
        if self.kind == "serial":
            return f"serial:{self.device}:{self.baud}"
        return f"{self.kind}:{self.host}:{self.port}"


def _is_loopback(host: str) -> bool:
    if host in ("localhost",):
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def parse_url(url: str, allow_remote: bool = False) -> LinkUrl:
    """Parse a connection URL (see the module doc); ValueError with the reason on a bad one."""
    if not isinstance(url, str) or not url.strip():
        raise ValueError("connection URL is empty")
    url = url.strip()
    if url.startswith("serial:") or url.startswith("/dev/") or url.upper().startswith("COM"):
        rest = url[len("serial:"):] if url.startswith("serial:") else url
        dev, sep, baud = rest.rpartition(":")
        if not sep or not dev or not baud.isdigit() or int(baud) <= 0:
            raise ValueError(f"serial URL '{url}' must be 'serial:DEVICE:BAUD', e.g. serial:/dev/ttyACM0:921600")
        return LinkUrl("serial", device=dev, baud=int(baud))
    kind, sep, rest = url.partition(":")
    if not sep or kind not in ("udpin", "udpout", "tcp"):
        raise ValueError(f"connection URL '{url}': scheme must be udpin, udpout, tcp or serial")
    host, sep, port = rest.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise ValueError(f"connection URL '{url}' must be '{kind}:HOST:PORT' with 0 < PORT < 65536")
    if not allow_remote and not _is_loopback(host):
        raise ValueError(f"connection URL '{url}': host '{host}' is not a loopback address; "
                         "set allow_remote to expose the link beyond this machine")
    return LinkUrl(kind, host=host, port=int(port))


def load_signing_key(key_file: str = "", key_env: str = "") -> bytes | None:
    """The 32-byte MAVLink 2 signing key from ``key_file`` or the environment variable ``key_env``.

    Returns None when both are empty (signing off). The content may be 64 hex digits, exactly 32
    raw bytes, or a passphrase (hashed with sha256). Raises ValueError naming the *source* (never
    the key) when the file is unreadable, the variable unset or the content empty.
    """
    if key_file and key_env:
        raise ValueError("give the signing key by file or by environment variable, not both")
    if key_file:
        try:
            raw = Path(key_file).expanduser().read_bytes()
        except OSError as e:
            raise ValueError(f"signing key file '{key_file}' cannot be read: {e.strerror or e}") from None
        source = f"signing key file '{key_file}'"
    elif key_env:
        val = os.environ.get(key_env)
        if val is None:
            raise ValueError(f"signing key environment variable '{key_env}' is not set")
        raw = val.encode()
        source = f"signing key variable '{key_env}'"
    else:
        return None
    if len(raw) == 32 and not raw.isascii() or (len(raw) == 32 and any(b < 32 for b in raw)):
        return bytes(raw)  # a binary key file (32 raw bytes)
    text = raw.strip()
    if not text:
        raise ValueError(f"{source} is empty")
    if len(text) == 64:
        try:
            return bytes.fromhex(text.decode("ascii"))
        except (UnicodeDecodeError, ValueError):
            pass
    return hashlib.sha256(text).digest()  # a passphrase


_EPOCH_2015 = 1420070400

TCP_CONNECT_TIMEOUT_S = 1.0
PEER_TIMEOUT_S = 5.0
"""udpin: a locked peer silent for this long [s] may be replaced by another address sending valid MAVLink."""
"""Longest wait [s] of one TCP connect in :meth:`MavlinkLink.open` (the caller's loop waits with it)."""


def _tx_full() -> BlockingIOError:
    return BlockingIOError(errno.EAGAIN, "transmit buffer full (peer not reading): frame dropped")


class _StreamWrite:
    """Non-blocking, frame-preserving writes for the byte-stream transports (serial, TCP).

    pymavlink's own writes block forever in pyserial when the peer stops reading (a stalled USB port
    hangs the node), and on TCP ignore short writes and EAGAIN (a truncated frame then corrupts the
    next one). Here a frame goes out whole or not at all: :meth:`write` raises BlockingIOError when the
    OS buffer is full; the tail of a short write (of one frame) is kept and sent before anything else.
    """

    _tx_tail = b""

    def _write_some(self, data: bytes) -> int:  # bytes written (>= 1); BlockingIOError when none fit
        raise NotImplementedError

    def flush_tx(self) -> bool:
        """Send the kept tail of a short write; True when nothing is left to send."""
        if self._tx_tail:
            try:
                n = self._write_some(self._tx_tail)
            except BlockingIOError:
                return False
            self._tx_tail = self._tx_tail[n:]
        return not self._tx_tail

    def write(self, buf) -> int:
        if not self.flush_tx():
            raise _tx_full()
        data = bytes(buf)
        try:
            n = self._write_some(data)
        except BlockingIOError:
            raise _tx_full() from None
        self._tx_tail = data[n:]
        return len(data)


class _SerialPort(_StreamWrite, mavutil.mavserial):
    """pymavlink's serial port with non-blocking writes that raise on errors (pymavlink prints and hides them)."""

    def _write_some(self, data: bytes) -> int:
        if self.fd is None:  # no file descriptor (not POSIX): pyserial's own write
            return self.port.write(data)
        return os.write(self.fd, data)  # pyserial opened the device with O_NONBLOCK


class _TcpClient(_StreamWrite, mavutil.mavtcp):
    """pymavlink's TCP client: bounded connect, peer close/reset raised (pymavlink prints and ignores them)."""

    def do_connect(self) -> None:
        sock = socket.create_connection(self.destination_addr, timeout=TCP_CONNECT_TIMEOUT_S)
        sock.setblocking(False)
        mavutil.set_close_on_exec(sock.fileno())
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self.port = sock

    def handle_eof(self) -> None:  # recv() read 0 bytes: the peer closed the connection
        raise ConnectionError("connection closed by peer")

    def handle_disconnect(self) -> None:  # recv() re-raises the ECONNRESET itself
        pass

    def reconnect(self) -> None:  # reconnecting is MavlinkLink.open()'s job
        pass

    def _write_some(self, data: bytes) -> int:
        return self.port.send(data, getattr(socket, "MSG_NOSIGNAL", 0))


class PortInUseError(OSError):
    """``udpin``: the UDP port is already bound by another socket (errno ``EADDRINUSE``)."""


def _check_udp_port_free(host: str, port: int) -> None:
    """Raise :class:`PortInUseError` if ``host:port`` is bound by any other UDP socket.

    The probe binds without ``SO_REUSEADDR``, so Linux refuses it whether the holder set that option
    or not; it is closed again at once (the link then binds and clears the option, see ``open``)."""
    probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        probe.bind((host, int(port)))
    except OSError as e:
        if e.errno == errno.EADDRINUSE:
            raise PortInUseError(errno.EADDRINUSE, f"UDP port {host}:{port} is already in use by another process "
                                 "(a second bridge or a ground station on the vehicle's port)") from None
        raise
    finally:
        probe.close()


class _UdpServer(mavutil.mavudp):
    """pymavlink's UDP server socket with one peer instead of an address table (module doc, ``udpin``).

    :meth:`recv` only reads (``last_addr`` = the datagram's source); :meth:`write` sends to ``peer``
    (None: nothing is sent); :class:`MavlinkLink` decides the peer."""

    peer = None
    last_addr = None

    def recv(self, n=None):
        try:
            data, self.last_addr = self.port.recvfrom(mavutil.UDP_MAX_PACKET_LEN)
        except OSError as e:
            if e.errno in (errno.EAGAIN, errno.EWOULDBLOCK, errno.ECONNREFUSED):
                return b""
            raise
        return data

    def write(self, buf):
        if self.peer is not None:
            try:
                self.port.sendto(buf, self.peer)
            except OSError:
                pass


class MavlinkLink:
    """One MAVLink 2 connection: open/close, non-blocking :meth:`poll`, :meth:`send`.

    source_system/source_component: our ids in every frame we send. signing_key: 32 bytes or None;
    with a key every outgoing frame is signed and incoming frames must carry a valid signature
    (unsigned ones are rejected unless ``allow_unsigned``). Counters (``rx_bytes``, ``rx_messages``,
    ``rx_bad_data``, ``rx_bad_signature``, ``tx_messages``, ``tx_errors``) are plain ints.
    """

    def __init__(self, url: str, source_system: int, source_component: int, *, allow_remote: bool = False,
                 signing_key: bytes | None = None, allow_unsigned: bool = False, link_id: int = 0):
        self.url = parse_url(url, allow_remote)
        if not (1 <= source_system <= 255 and 0 <= source_component <= 255):
            raise ValueError(f"MAVLink ids out of range: system {source_system}, component {source_component}")
        if signing_key is not None and len(signing_key) != 32:
            raise ValueError("a MAVLink 2 signing key has 32 bytes")
        self.source_system, self.source_component = int(source_system), int(source_component)
        self._key, self._allow_unsigned, self._link_id = signing_key, allow_unsigned, int(link_id)
        self.conn = None
        self.mav: mavlink2.MAVLink | None = None
        self.rx_bytes = self.rx_messages = self.rx_bad_data = self.rx_bad_signature = 0
        self.tx_messages = self.tx_errors = 0
        self.rx_foreign = self.peer_changes = 0  # udpin: datagrams from other addresses dropped; peer replacements
        self.peer: tuple | None = None
        self._peer_rx = -1e18
        self.last_error = ""

    @property
    def signing(self) -> bool:
        return self._key is not None

    @property
    def is_open(self) -> bool:
        return self.conn is not None

    def open(self) -> None:
        """Open the transport (idempotent). Raises OSError/ValueError with the reason.

        TCP: one connect attempt of at most :data:`TCP_CONNECT_TIMEOUT_S` s. Serial: needs ``pyserial``.
        """
        if self.conn is not None:
            return
        u = self.url
        if u.kind == "serial":
            try:
                import serial  # noqa: F401 - pymavlink needs it for serial ports
            except ImportError:
                raise ValueError("serial links need the 'pyserial' package (pip install pyserial)") from None
            conn = _SerialPort(u.device, baud=u.baud, source_system=self.source_system,
                               source_component=self.source_component)
        elif u.kind == "tcp":
            conn = _TcpClient(f"{u.host}:{u.port}", source_system=self.source_system,
                              source_component=self.source_component, retries=0)
        elif u.kind == "udpin":
            _check_udp_port_free(u.host, u.port)
            conn = _UdpServer(f"{u.host}:{u.port}", input=True, source_system=self.source_system,
                              source_component=self.source_component)
            conn.port.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 0)  # bound: no later socket may share the port
            self.peer = None
        else:
            conn = mavutil.mavudp(f"{u.host}:{u.port}", input=False,
                                  source_system=self.source_system, source_component=self.source_component)
        mav = mavlink2.MAVLink(conn, srcSystem=self.source_system, srcComponent=self.source_component)
        mav.robust_parsing = True
        if self._key is not None:
            mav.signing.secret_key = self._key
            mav.signing.sign_outgoing = True
            mav.signing.link_id = self._link_id
            mav.signing.timestamp = int(max(time.time() - _EPOCH_2015, 0) * 100_000)
            mav.signing.allow_unsigned_callback = (lambda _mav, _msgid: True) if self._allow_unsigned else None
        conn.mav = mav
        self.conn, self.mav = conn, mav

    def close(self) -> None:
        if self.conn is not None:
            try:
                self.conn.close()
            except OSError:
                pass
        self.conn = self.mav = None

    def poll(self, max_reads: int = 400) -> list:
        """All messages that arrived since the last call (BAD_DATA entries included; never blocks).

        A transport error (TCP peer closed or reset the connection, serial device gone) closes the
        link (``last_error`` says why) and returns what was parsed; call :meth:`open` again to reconnect.
        """
        if self.conn is None:
            return []
        if isinstance(self.conn, _StreamWrite):
            try:
                self.conn.flush_tx()  # the tail of a short write, if any
            except OSError:
                pass  # a broken connection is reported by the receive below
        out = []
        for _ in range(max_reads):
            try:
                data = self.conn.recv(4096)
            except OSError as e:
                self.last_error = f"receive failed: {e}"
                self.close()
                break
            except Exception as e:  # noqa: BLE001 - pyserial raises its own SerialException
                self.last_error = f"receive failed: {e}"
                self.close()
                break
            if not data:
                break
            self.rx_bytes += len(data)
            server = isinstance(self.conn, _UdpServer)
            if server:
                addr, now = self.conn.last_addr, time.monotonic()
                if self.peer is not None and addr != self.peer and now - self._peer_rx <= PEER_TIMEOUT_S:
                    self.rx_foreign += 1  # not our peer: dropped unparsed
                    continue
            msgs = self.mav.parse_buffer(bytearray(data) if not isinstance(data, bytearray) else data)
            if server:
                valid = any(m.get_type() != "BAD_DATA" and not m.get_type().startswith("UNKNOWN") for m in msgs or ())
                if addr != self.peer:
                    if not valid:  # garbage from a stranger before any peer (or a silent peer's replacement candidate)
                        self.rx_foreign += 1
                        for m in msgs or ():
                            self._count(m)  # bad CRC / bad signature are still counted
                        self._reset_parser()
                        continue
                    if self.peer is not None:
                        self.peer_changes += 1
                    self.peer = self.conn.peer = addr
                if valid:
                    self._peer_rx = now
            for m in msgs or ():
                self._count(m)
                out.append(m)
            if self.url.kind in ("udpin", "udpout") and self.mav.buf_len() > 0:
                # a MAVLink frame never spans UDP datagrams: drop the unfinished tail so a garbage
                # datagram cannot swallow the next (valid) one
                self.rx_bad_data += 1
                self._reset_parser()
        return out

    def _reset_parser(self) -> None:
        self.mav.buf = bytearray()
        self.mav.buf_index = 0
        self.mav.expected_length = mavlink2.HEADER_LEN_V1 + 2
        self.mav.have_prefix_error = False

    def _count(self, m) -> None:
        if m.get_type() == "BAD_DATA":
            if "signature" in str(getattr(m, "reason", "")).lower():
                self.rx_bad_signature += 1
            else:
                self.rx_bad_data += 1
        else:
            self.rx_messages += 1

    def send(self, msg) -> bool:
        """Send one pymavlink message object (e.g. ``link.mav.heartbeat_encode(...)``); False if not sent.

        False when the link is closed, or (``tx_errors`` counted, ``last_error`` set) when the transport
        failed or, on TCP/serial, the OS transmit buffer is full (it never blocks there). Does not
        close the link: a broken connection is detected and closed by :meth:`poll`.
        """
        if self.conn is None:
            return False
        try:
            self.mav.send(msg)
            self.tx_messages += 1
            return True
        except Exception as e:  # noqa: BLE001 - a transport error must never escape into the node
            self.tx_errors += 1
            self.last_error = f"send failed: {e}"
            return False

    def send_raw(self, data: bytes) -> None:
        """Write raw bytes on the transport (tests inject garbage and corrupted frames with it); may raise OSError."""
        if self.conn is not None:
            self.conn.write(bytes(data))
