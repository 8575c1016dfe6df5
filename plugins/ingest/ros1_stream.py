"""Stream the messages of a ROS 1 bag from its start, without its index: for unindexed or cut bags.

rosbags' ROS 1 reader needs the index a recorder writes when it stops; a bag
whose recorder was killed (``.bag.active``) has none, and a bag cut short has
lost it. Their records are still there: this module reads them in file order
(connection records, message records, and chunks holding both, stored plain,
bz2 or lz4), up to the first record that is cut off or malformed.

Format (ROS bag 2.0): after the ``#ROSBAG V2.0`` line, records of
``header_len (uint32) header data_len (uint32) data``; a header is fields of
``len (uint32) name=value``, with ``op`` the record type: 0x02 message data
(``conn``, ``time``), 0x05 chunk (``compression``, ``size``), 0x07 connection
(``conn``, ``topic``; its data is a header with ``type`` and
``message_definition``); bag header, index and chunk info records are skipped.
"""

from __future__ import annotations

import bz2
import mmap
import struct
from collections.abc import Iterator
from dataclasses import dataclass

import lz4.frame

MAGIC = b"#ROSBAG V2.0\n"
OP_MSG, OP_CHUNK, OP_CONN = 0x02, 0x05, 0x07
_U32 = struct.Struct("<I")


class Cut(Exception):
    """The bag ends (or turns unreadable) inside a record; ``offset`` is where that record starts."""

    def __init__(self, message: str, offset: int):
        super().__init__(message)
        self.offset = offset


@dataclass(frozen=True)
class Ros1Connection:
    id: int
    topic: str
    msgtype: str  # as recorded: pkg/Type
    msgdef: str


def _fields(header: bytes) -> dict[str, bytes]:
    out, off = {}, 0
    while off < len(header):
        (n,) = _U32.unpack_from(header, off)
        name, eq, value = header[off + 4 : off + 4 + n].partition(b"=")
        if not eq or off + 4 + n > len(header):
            raise ValueError("malformed record header field")
        out[name.decode()] = value
        off += 4 + n
    return out


def _records(buf: bytes, start: int, base: int) -> Iterator[tuple[dict[str, bytes], bytes, int]]:
    """(header fields, data, offset) of the records in ``buf[start:]``; ``Cut`` at a cut one."""
    off = start
    while off < len(buf):
        try:
            (hlen,) = _U32.unpack_from(buf, off)
            header = _fields(buf[off + 4 : off + 4 + hlen])
            (dlen,) = _U32.unpack_from(buf, off + 4 + hlen)
        except (struct.error, ValueError, UnicodeDecodeError) as exc:
            raise Cut(f"record header cut or malformed ({exc})", base + off) from None
        end = off + 8 + hlen + dlen
        if end > len(buf) or "op" not in header:
            raise Cut("record cut off" if end > len(buf) else "record without op", base + off)
        yield header, buf[off + 8 + hlen : end], base + off
        off = end


def _chunk(header: dict[str, bytes], data: bytes) -> bytes:
    kind = header.get("compression", b"none").decode()
    if kind == "none":
        return data
    if kind == "bz2":
        return bz2.decompress(data)
    if kind == "lz4":
        return lz4.frame.decompress(data)
    raise ValueError(f"chunk compression {kind!r} is not supported (none, bz2, lz4)")


def stream_messages(data: bytes | mmap.mmap) -> Iterator[tuple[Ros1Connection, int, bytes]]:
    """(connection, log time ns, payload) of every message record, in file order.

    Raises ``Cut`` where the bag stops being readable (after yielding what came
    before), ``ValueError`` when it is not a ROS 1 bag at all.
    """
    if data[: len(MAGIC)] != MAGIC:
        raise ValueError("not a ROS 1 bag (no #ROSBAG V2.0 line)")
    conns: dict[int, Ros1Connection] = {}
    for header, body, offset in _records(data, len(MAGIC), 0):
        op = header["op"][0]
        if op == OP_CHUNK:
            try:
                inner = _chunk(header, body)
            except (OSError, ValueError, RuntimeError) as exc:
                raise Cut(f"chunk does not decompress ({exc})", offset) from None
            items = _records(inner, 0, offset)
        else:
            items = iter([(header, body, offset)])
        for h, b, _ in items:
            kind = h["op"][0]
            if kind == OP_CONN:
                c = _fields(b)
                cid = _U32.unpack(h["conn"])[0]
                topic = h["topic"].decode()
                conns[cid] = Ros1Connection(
                    cid, topic if topic.startswith("/") else "/" + topic,
                    c["type"].decode(), c.get("message_definition", b"").decode(),
                )
            elif kind == OP_MSG:
                cid = _U32.unpack(h["conn"])[0]
                sec, nsec = struct.unpack("<II", h["time"])
                if cid in conns:
                    yield conns[cid], sec * 10**9 + nsec, b
