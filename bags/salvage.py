"""Salvage what can be read from a truncated or partly corrupt MCAP or ROS 1 bag file.

rosbags reads a bag through its index: an MCAP file without its footer (the writer was killed), a ROS 1
bag that was never indexed (``rosbag record`` killed), or one corrupt chunk makes the whole file
unreadable. These functions scan the file record by record from the start, keep every complete,
decodable record, skip chunks that do not decompress or parse, stop at the first incomplete record,
and write the result as a new, valid file that rosbags opens. Inside a chunk they go record by record
too: a chunk cut off with the file (uncompressed, or ROS 1 bz2 / lz4 as far as it decompresses) or one
with a damaged record keeps its whole records before the damage. A ROS 1 total (chunk infos) counts only
when the index holds every chunk info the bag header announces.

* MCAP: schemas, channels and messages (sorted by log time) as top-level records, closed by a
  DataEnd and a footer without summary, which rosbags reads by scanning;
* ROS 1: rewritten with :class:`rosbags.rosbag1.Writer` (connections with their stored definitions).

No ROS tools are needed; ``mcap recover`` and ``rosbag reindex`` do the same job elsewhere.
"""

from __future__ import annotations

import bz2
import importlib
import struct
import zlib
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO

import lz4.frame
from rosbags.rosbag1 import Writer

MCAP_MAGIC = b"\x89MCAP0\r\n"
ROS1_MAGIC = b"#ROSBAG V2.0\n"


@dataclass
class SalvageResult:
    """What a salvage kept and what it lost."""

    source: Path
    output: Path
    messages: int = 0
    bytes_read: int = 0
    """Bytes of the source accepted up to the last complete record."""
    total_bytes: int = 0
    problems: list[str] = field(default_factory=list)
    """One line per thing lost: corrupt chunks, the truncated tail."""
    last_time_ns: int | None = None
    expected: int | None = None
    """Messages the file says it holds (ROS 1 chunk infos, MCAP summary statistics); None where unknown."""
    expected_source: str | None = None
    """Where :attr:`expected` comes from."""

    def counts_text(self) -> str:
        """``N of M messages read, K lost`` where the total is known, else ``N read, the total is unknown``."""
        if self.expected is None:
            return f"{self.messages} messages read, the total is unknown"
        lost = max(self.expected - self.messages, 0)
        return f"{self.messages} of {self.expected} messages read, {lost} lost"


class SalvageError(Exception):
    """Nothing could be salvaged (not an MCAP / ROS 1 file, or no complete record at all)."""


def _decompress(data: bytes, compression: str, size: int) -> bytes:
    if compression in ("", "none"):
        out = data
    elif compression == "zstd":
        try:
            zstd: Any = importlib.import_module("compression.zstd")
        except ImportError:
            zstd = importlib.import_module("backports.zstd")
        out = zstd.decompress(data)
    elif compression == "lz4":
        out = lz4.frame.decompress(data)
    elif compression == "bz2":
        out = bz2.decompress(data)
    else:
        raise ValueError(f"unsupported compression {compression!r}")
    if len(out) != size:
        raise ValueError(f"decompressed {len(out)} bytes, the chunk declares {size}")
    return bytes(out)


def _partial_decompress(data: bytes, compression: str) -> bytes:
    """As much of a cut or damaged compressed stream as decompresses, from its start (b"" if nothing)."""
    if compression in ("", "none"):
        return data
    out = bytearray()
    try:
        if compression == "bz2":
            dec: Any = bz2.BZ2Decompressor()
        elif compression == "lz4":
            dec = lz4.frame.LZ4FrameDecompressor()
        else:
            return b""
        step = 4096  # in small pieces, so the output before the damage survives the error
        for k in range(0, len(data), step):
            out += dec.decompress(data[k : k + step])
    except (ValueError, OSError, RuntimeError, EOFError):
        return bytes(out)  # the damage: what decompressed before it is the salvage
    return bytes(out)


# ---- MCAP -----------------------------------------------------------------------------------------
def _mcap_records(buf: bytes, start: int, end: int) -> Iterator[tuple[int, int, int, int]]:
    """(opcode, record start, body start, body end) of complete records in ``buf[start:end]``."""
    pos = start
    while pos + 9 <= end:
        op = buf[pos]
        (length,) = struct.unpack_from("<Q", buf, pos + 1)
        body = pos + 9
        if body + length > end:
            return
        yield op, pos, body, body + length
        pos = body + length


def salvage_mcap(src: Path, dst: Path) -> SalvageResult:
    """Write the readable part of MCAP file ``src`` to ``dst`` (see the module docstring)."""
    buf = src.read_bytes()
    result = SalvageResult(src, dst, total_bytes=len(buf))
    if not buf.startswith(MCAP_MAGIC):
        raise SalvageError(f"{src} is not an MCAP file (bad magic)")
    header: bytes | None = None
    schemas: dict[int, bytes] = {}
    channels: dict[int, bytes] = {}
    messages: list[tuple[int, int, bytes]] = []  # (log time, order, record bytes)
    pos = len(MCAP_MAGIC)
    ended = False
    for op, rec, body, end in _mcap_records(buf, pos, len(buf)):
        pos = end
        if op == 0x01:
            header = buf[rec:end]
        elif op == 0x03:
            schemas.setdefault(struct.unpack_from("<H", buf, body)[0], buf[rec:end])
        elif op == 0x04:
            channels.setdefault(struct.unpack_from("<H", buf, body)[0], buf[rec:end])
        elif op == 0x05:
            messages.append((struct.unpack_from("<Q", buf, body + 6)[0], len(messages), buf[rec:end]))
        elif op == 0x06:
            try:
                _, _, usize, crc = struct.unpack_from("<QQQI", buf, body)
                (slen,) = struct.unpack_from("<I", buf, body + 28)
                compression = buf[body + 32 : body + 32 + slen].decode()
                (csize,) = struct.unpack_from("<Q", buf, body + 32 + slen)
                data_start = body + 40 + slen
                if data_start + csize > end:
                    raise ValueError("compressed data exceeds the chunk record")
                inner = _decompress(buf[data_start : data_start + csize], compression, usize)
                if crc and zlib.crc32(inner) != crc:
                    raise ValueError("checksum mismatch")
                for iop, irec, ibody, iend in _mcap_records(inner, 0, len(inner)):
                    if iop == 0x03:
                        schemas.setdefault(struct.unpack_from("<H", inner, ibody)[0], inner[irec:iend])
                    elif iop == 0x04:
                        channels.setdefault(struct.unpack_from("<H", inner, ibody)[0], inner[irec:iend])
                    elif iop == 0x05:
                        (ts,) = struct.unpack_from("<Q", inner, ibody + 6)
                        messages.append((ts, len(messages), inner[irec:iend]))
            except (ValueError, struct.error, UnicodeDecodeError, OSError, RuntimeError) as err:
                result.problems.append(f"corrupt chunk at byte {rec} skipped ({err})")
        elif op in (0x02, 0x0F):
            ended = True
            break
    result.bytes_read = pos
    if not ended and pos + 9 + 40 <= len(buf) and buf[pos] == 0x06:  # the file ends inside a chunk
        body = pos + 9
        try:
            (slen,) = struct.unpack_from("<I", buf, body + 28)
            compression = buf[body + 32 : body + 32 + slen].decode()
        except (struct.error, UnicodeDecodeError):
            compression = "?"
        if compression == "":  # uncompressed: its whole records before the cut are good
            inner = buf[body + 40 + slen :]
            kept_before = len(messages)
            for iop, irec, ibody, iend in _mcap_records(inner, 0, len(inner)):
                if iop == 0x03:
                    schemas.setdefault(struct.unpack_from("<H", inner, ibody)[0], inner[irec:iend])
                elif iop == 0x04:
                    channels.setdefault(struct.unpack_from("<H", inner, ibody)[0], inner[irec:iend])
                elif iop == 0x05:
                    (ts,) = struct.unpack_from("<Q", inner, ibody + 6)
                    messages.append((ts, len(messages), inner[irec:iend]))
            result.problems.append(f"chunk at byte {pos} cut off with the file: "
                                   f"{len(messages) - kept_before} whole messages of it kept")
    if ended:  # the summary section (after DataEnd) may hold a Statistics record with the message count
        for op, _rec, body, _end in _mcap_records(buf, pos, len(buf)):
            if op == 0x0B:
                result.expected = struct.unpack_from("<Q", buf, body)[0]
                result.expected_source = "MCAP summary statistics"
                break
    if header is None:
        raise SalvageError(f"{src}: no complete MCAP header record")
    if not ended and pos < len(buf):
        result.problems.append(
            f"file truncated: the last {len(buf) - pos} of {len(buf)} bytes are an incomplete record (lost)"
        )
    elif not ended:
        result.problems.append("file ends without a footer (the writer did not close it)")
    messages.sort(key=lambda m: (m[0], m[1]))
    known = set(channels)
    kept = [m for m in messages if struct.unpack_from("<H", m[2], 9)[0] in known]
    if len(kept) < len(messages):
        result.problems.append(f"{len(messages) - len(kept)} messages of channels without a definition dropped")
    with dst.open("wb") as out:
        out.write(MCAP_MAGIC)
        out.write(header)
        for rec_bytes in (*schemas.values(), *channels.values()):
            out.write(rec_bytes)
        for _, _, rec_bytes in kept:
            out.write(rec_bytes)
        out.write(b"\x0f" + struct.pack("<QI", 4, 0))  # DataEnd, no CRC
        out.write(b"\x02" + struct.pack("<QQQI", 20, 0, 0, 0))  # Footer: no summary
        out.write(MCAP_MAGIC)
    result.messages = len(kept)
    result.last_time_ns = kept[-1][0] if kept else None
    return result


# ---- ROS 1 ----------------------------------------------------------------------------------------
def _ros1_header(data: bytes) -> dict[str, bytes]:
    fields: dict[str, bytes] = {}
    pos = 0
    while pos + 4 <= len(data):
        (size,) = struct.unpack_from("<I", data, pos)
        pos += 4
        if pos + size > len(data):
            raise ValueError("header field exceeds the header")
        key, sep, value = data[pos : pos + size].partition(b"=")
        if not sep:
            raise ValueError("header field without '='")
        fields[key.decode()] = value
        pos += size
    return fields


def _ros1_records(buf: bytes, start: int, end: int) -> Iterator[tuple[dict[str, bytes], int, int, int]]:
    """(header fields, record start, data start, data end) of complete records in ``buf[start:end]``."""
    pos = start
    while pos + 4 <= end:
        (hlen,) = struct.unpack_from("<I", buf, pos)
        if pos + 8 + hlen > end:
            return
        header = _ros1_header(buf[pos + 4 : pos + 4 + hlen])
        (dlen,) = struct.unpack_from("<I", buf, pos + 4 + hlen)
        data = pos + 8 + hlen
        if data + dlen > end:
            return
        yield header, pos, data, data + dlen
        pos = data + dlen


def salvage_ros1(src: Path, dst: Path) -> SalvageResult:
    """Rewrite the readable part of ROS 1 bag ``src`` as an indexed bag ``dst``."""
    buf = src.read_bytes()
    result = SalvageResult(src, dst, total_bytes=len(buf))
    if not buf.startswith(ROS1_MAGIC):
        raise SalvageError(f"{src} is not a ROS 1 bag (bad magic)")
    conns: dict[int, dict[str, bytes]] = {}
    messages: list[tuple[int, int, int, bytes]] = []  # (time, order, conn, data)
    index = {"chunk_infos": 0, "chunk_count": -1}

    def take(header: dict[str, bytes], inner: bytes, data: int, end: int) -> None:
        op = header.get("op", b"\x00")[0]
        if op == 0x07:
            cid = struct.unpack("<I", header["conn"])[0]
            fields = _ros1_header(inner[data:end])
            fields.setdefault("topic", header.get("topic", b""))
            conns.setdefault(cid, fields)
        elif op == 0x02:
            cid = struct.unpack("<I", header["conn"])[0]
            sec, nsec = struct.unpack("<II", header["time"])
            messages.append((sec * 1_000_000_000 + nsec, len(messages), cid, inner[data:end]))
        elif op == 0x06:  # chunk info: (connection, message count) pairs of one chunk
            pairs = struct.unpack_from("<I", header["count"])[0]
            counted = sum(struct.unpack_from("<II", inner, data + 8 * k)[1] for k in range(pairs))
            result.expected = (result.expected or 0) + counted
            result.expected_source = "ROS 1 chunk infos"
            index["chunk_infos"] += 1
        elif op == 0x03:  # the bag header: how many chunk infos the index holds
            index["chunk_count"] = struct.unpack("<I", header["chunk_count"])[0]

    def take_chunk(inner: bytes, rec: int, cut: str = "") -> None:
        """Every whole record of a chunk's (possibly partial) data, up to the first damaged one."""
        ipos = 0
        try:
            for iheader, _irec, idata, iend in _ros1_records(inner, 0, len(inner)):
                take(iheader, inner, idata, iend)
                ipos = iend
        except (KeyError, ValueError, struct.error, IndexError) as err:
            result.problems.append(f"chunk at byte {rec}: damaged record at chunk offset {ipos} ({err}); "
                                   "the rest of the chunk is lost")
            return
        if ipos < len(inner):
            why = cut or "an incomplete record"
            result.problems.append(f"chunk at byte {rec}: its last {len(inner) - ipos} bytes are {why} (lost)")

    pos = len(ROS1_MAGIC)
    try:
        while pos + 4 <= len(buf):
            (hlen,) = struct.unpack_from("<I", buf, pos)
            if pos + 8 + hlen > len(buf):
                break  # truncated inside a record header
            header = _ros1_header(buf[pos + 4 : pos + 4 + hlen])
            (dlen,) = struct.unpack_from("<I", buf, pos + 4 + hlen)
            rec, data, end = pos, pos + 8 + hlen, pos + 8 + hlen + dlen
            op = header.get("op", b"\x00")[0]
            if end > len(buf):
                if op == 0x05:  # the file ends inside a chunk: keep its whole records
                    inner = _partial_decompress(buf[data:], header.get("compression", b"none").decode())
                    if inner:
                        take_chunk(inner, rec, "cut off with the file")
                break
            pos = end
            if op == 0x05:
                try:
                    compression = header["compression"].decode()
                    (size,) = struct.unpack("<I", header["size"])
                    inner = _decompress(buf[data:end], compression, size)
                except (KeyError, ValueError, struct.error, OSError, RuntimeError, UnicodeDecodeError) as err:
                    inner = _partial_decompress(buf[data:end], header.get("compression", b"").decode("latin-1"))
                    result.problems.append(f"corrupt chunk at byte {rec} ({err}): "
                                           + ("its records before the damage kept" if inner else "skipped"))
                if inner:
                    take_chunk(inner, rec)
            else:
                take(header, buf, data, end)
    except (ValueError, struct.error, KeyError, IndexError) as err:
        result.problems.append(f"unreadable record at byte {pos}: {err}; the rest is lost")
    result.bytes_read = pos
    if result.expected is not None and index["chunk_infos"] != index["chunk_count"]:
        result.problems.append(f"the index is incomplete ({index['chunk_infos']} of {index['chunk_count']} chunk "
                               "infos): the total is unknown")
        result.expected = result.expected_source = None
    if pos < len(buf) and not any("the rest is lost" in p for p in result.problems):
        result.problems.append(f"file truncated: the last {len(buf) - pos} of {len(buf)} bytes are incomplete (lost)")
    if not conns:
        raise SalvageError(f"{src}: no complete connection record")
    messages.sort(key=lambda m: (m[0], m[1]))
    writer = Writer(dst)
    writer.open()
    try:
        wconns = {}
        for cid, fields in sorted(conns.items()):
            pkg, _, name = fields["type"].decode().rpartition("/")
            wconns[cid] = writer.add_connection(
                fields.get("topic", b"").decode(),
                f"{pkg.removesuffix('/msg')}/msg/{name}",
                msgdef=fields.get("message_definition", b"").decode(),
                md5sum=fields.get("md5sum", b"").decode(),
                callerid=fields["callerid"].decode() if "callerid" in fields else None,
                latching=int(fields["latching"].decode() or 0) if "latching" in fields else None,
            )
        for ts, _, cid, payload in messages:
            if cid in wconns:
                writer.write(wconns[cid], ts, payload)
                result.messages += 1
                result.last_time_ns = ts
    finally:
        writer.close()
    return result


def salvage(src: Path, dst_dir: Path) -> SalvageResult:
    """Salvage ``src`` (MCAP or ROS 1, by its magic) into folder ``dst_dir``; raises :class:`SalvageError`."""
    with src.open("rb") as fh:
        magic = _read_magic(fh)
    stem = src.stem.lstrip(".") or "bag"
    if magic.startswith(MCAP_MAGIC):
        return salvage_mcap(src, dst_dir / f"salvaged_{stem}.mcap")
    if magic.startswith(ROS1_MAGIC):
        return salvage_ros1(src, dst_dir / f"salvaged_{stem}.bag")
    raise SalvageError(f"{src} is neither an MCAP file nor a ROS 1 bag: nothing to salvage")


def _read_magic(fh: BinaryIO) -> bytes:
    return fh.read(len(ROS1_MAGIC))
