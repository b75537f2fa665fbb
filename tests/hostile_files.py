"""Hostile files built byte by byte for the tests of untrusted input (issue 26): ``.npy`` headers,
deflate streams of GBs of zeros made in milliseconds, zips written by hand, GIFs of any declared
screen, and valid animation headers to mutate."""

from __future__ import annotations

import json
import struct
import zlib
from pathlib import Path

import numpy as np


def npy_header(shape: tuple[int, ...], dtype: str) -> bytes:
    header = {"descr": dtype, "fortran_order": False, "shape": shape}
    text = repr(header).encode("latin1")
    pad = 64 - (10 + len(text) + 1) % 64
    return b"\x93NUMPY\x01\x00" + struct.pack("<H", len(text) + pad + 1) + text + b" " * pad + b"\n"


def deflated_zeros(prefix: bytes, zero_bytes: int) -> tuple[bytes, int]:
    """A raw deflate stream of ``prefix`` then ``zero_bytes`` zeros, made in milliseconds: after a full
    flush the compressor forgets its window, so every further MB of zeros compresses to the same bytes."""
    chunk = 1 << 20
    compressor = zlib.compressobj(9, zlib.DEFLATED, -15)
    head = compressor.compress(prefix) + compressor.flush(zlib.Z_FULL_FLUSH)
    first = compressor.compress(bytes(chunk)) + compressor.flush(zlib.Z_FULL_FLUSH)
    block = compressor.compress(bytes(chunk)) + compressor.flush(zlib.Z_FULL_FLUSH)
    assert block == compressor.compress(bytes(chunk)) + compressor.flush(zlib.Z_FULL_FLUSH)
    stream = head + first + block * (zero_bytes // chunk - 3) + block + block + compressor.flush()
    return stream, len(prefix) + zero_bytes // chunk * chunk


def raw_zip(path: Path, members: dict[str, tuple]) -> None:
    """A zip of deflated members ``{name: (raw deflate stream, uncompressed size[, crc32])}``. A bomb's CRC
    is left 0: computing it over GBs would take seconds, and a reader that inflates a bomb has lost
    before it gets to check it."""
    out, directory = bytearray(), bytearray()
    for name, (data, size, *crc) in members.items():
        encoded, crc32 = name.encode(), crc[0] if crc else 0
        offset = len(out)
        out += struct.pack("<IHHHHHIIIHH", 0x04034B50, 20, 0, 8, 0, 0, crc32, len(data), size, len(encoded), 0) + encoded + data
        directory += struct.pack("<IHHHHHHIIIHHHHHII", 0x02014B50, 20, 20, 0, 8, 0, 0, crc32, len(data), size, len(encoded),
                                 0, 0, 0, 0, 0, offset) + encoded
    start = len(out)
    out += directory + struct.pack("<IHHHHIIH", 0x06054B50, 0, 0, len(members), len(members), len(directory), start, 0)
    path.write_bytes(bytes(out))


def valid_header(sketch) -> str:
    return json.dumps({"format": "sketchmotion.animation", "version": 1, "fps": 8.0, "sketch": sketch.to_dict(), "metadata": {}})


def header_member(text: str) -> tuple[bytes, int]:
    raw = npy_header((), f"<U{len(text)}") + np.array(text).tobytes()
    return zlib.compress(raw)[2:-4], len(raw), zlib.crc32(raw)


DELETE = object()
"""A value of :func:`mutated_header` that removes the key."""


def mutated_header(sketch, path: tuple, value) -> str:
    data = json.loads(valid_header(sketch))
    node = data
    for key in path[:-1]:
        node = node[key]
    if value is DELETE:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    return json.dumps(data)



def gif(screen: tuple[int, int], frame: tuple[int, int] = (1, 1), frames: int = 1) -> bytes:
    """A GIF of ``frames`` one-colour frames of ``frame`` px on a logical screen of ``screen`` px."""
    out = bytearray(b"GIF89a" + struct.pack("<HH", *screen) + bytes([0x80, 0, 0]) + b"\x00\x00\x00\xff\xff\xff")
    for _ in range(frames):
        out += b"\x21\xf9\x04\x00\x0a\x00\x00\x00"  # graphic control: 100 ms
        out += b"\x2c" + struct.pack("<HHHH", 0, 0, *frame) + b"\x00" + b"\x02\x02\x44\x01\x00"
    return bytes(out + b"\x3b")
