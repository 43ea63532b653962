"""Flight logs as MCAP files with ROS 2 CDR messages and ``ros2msg`` schemas (rosbag2's layout).

A schema is the type's ``.msg`` text followed, for each nested type (depth first, each
once), by a line of 80 ``=``, ``MSG: pkg/Type`` and that type's text — what rosbag2's MCAP
storage writes, so the files open in Foxglove and ``ros2 bag info``. Messages are written
as the serialized CDR bytes rclpy hands to a raw subscription (nothing re-encoded).

Message definitions are read from ``<prefix>/share/<pkg>/msg/<Type>.msg``: the venv for the
pip wheels, the ``AMENT_PREFIX_PATH`` prefixes on a ROS install.
"""
from __future__ import annotations

import os
import re
import sys
from pathlib import Path

from mcap.writer import CompressionType, Writer

PRIMITIVES = {"bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16", "int32", "uint32",
              "int64", "uint64", "string", "wstring"}
_FIELD = re.compile(r"^\s*([A-Za-z0-9_/]+)(?:<=\d+)?(\[[^\]]*\])?\s+([A-Za-z0-9_]+)(\s*=.*|\s+.*)?$")


def _share_dirs() -> list[Path]:
    dirs = [Path(p) / "share" for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    dirs.append(Path(sys.prefix) / "share")
    return dirs


def msg_file(pkg: str, name: str) -> Path:
    for d in _share_dirs():
        p = d / pkg / "msg" / f"{name}.msg"
        if p.is_file():
            return p
    raise ValueError(f"no message definition for {pkg}/msg/{name} in {[str(d) for d in _share_dirs()]}")


def _split(type_name: str) -> tuple[str, str]:
    parts = type_name.split("/")
    if len(parts) == 3 and parts[1] == "msg":
        return parts[0], parts[2]
    if len(parts) == 2:
        return parts[0], parts[1]
    raise ValueError(f"expected pkg/msg/Type or pkg/Type, got {type_name!r}")


def _dependencies(pkg: str, text: str) -> list[str]:
    """Nested ``pkg/Type`` names used by a .msg text, in order of appearance."""
    out = []
    for line in text.splitlines():
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        m = _FIELD.match(line)
        if not m:
            continue
        base = m.group(1)
        if base in PRIMITIVES or (m.group(4) or "").lstrip().startswith("="):
            continue  # a primitive field or a constant
        if base == "Header":
            base = "std_msgs/Header"
        out.append(base if "/" in base else f"{pkg}/{base}")
    return out


def msg_definition(type_name: str) -> str:
    """The rosbag2-style ``ros2msg`` schema text of ``pkg/msg/Type``."""
    pkg, name = _split(type_name)
    top = msg_file(pkg, name).read_text()
    parts = [top.rstrip("\n")]
    seen: set[str] = set()

    def visit(p: str, text: str):
        for dep in _dependencies(p, text):
            if dep in seen:
                continue
            seen.add(dep)
            dp, dn = _split(dep)
            dtext = msg_file(dp, dn).read_text()
            parts.append("=" * 80 + f"\nMSG: {dp}/{dn}\n" + dtext.rstrip("\n"))
            visit(dp, dtext)

    visit(pkg, top)
    return "\n".join(parts) + "\n"


class McapLog:
    """Append-only MCAP writer of serialized ROS 2 messages (one channel per topic)."""

    def __init__(self, path, metadata: dict[str, str] | None = None):
        self.path = Path(path)
        self._f = open(self.path, "wb")
        self._w = Writer(self._f, compression=CompressionType.ZSTD)
        self._w.start(profile="ros2", library="seal-py")
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self.counts: dict[str, int] = {}
        if metadata:
            self._w.add_metadata("seal_run", {str(k): str(v) for k, v in metadata.items()})

    def write(self, topic: str, type_name: str, data: bytes, log_time_ns: int, publish_time_ns: int | None = None):
        """Add one CDR-serialized message of ROS type ``pkg/msg/Type`` on ``topic``."""
        ch = self._channels.get(topic)
        if ch is None:
            sid = self._schemas.get(type_name)
            if sid is None:
                sid = self._w.register_schema(name=type_name, encoding="ros2msg",
                                              data=msg_definition(type_name).encode())
                self._schemas[type_name] = sid
            ch = self._w.register_channel(topic=topic, message_encoding="cdr", schema_id=sid)
            self._channels[topic] = ch
        seq = self.counts.get(topic, 0)
        self._w.add_message(channel_id=ch, log_time=int(log_time_ns), data=bytes(data),
                            publish_time=int(publish_time_ns if publish_time_ns is not None else log_time_ns), sequence=seq)
        self.counts[topic] = seq + 1

    def close(self):
        if self._f.closed:
            return
        self._w.finish()
        self._f.close()


def read_log(path, topics: list[str] | None = None):
    """Yield ``(topic, ros_message_object, log_time_ns)`` from an MCAP file (decoded with mcap-ros2)."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _schema, channel, message, decoded in reader.iter_decoded_messages(topics=topics):
            yield channel.topic, decoded, message.log_time
