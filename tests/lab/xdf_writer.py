"""A small XDF writer (https://github.com/sccn/xdf/wiki/Specifications, XDF 1.0), standing in for
LabRecorder in the tests: pyxdf only reads. Chunks: FileHeader (1), StreamHeader (2), Samples (3),
ClockOffset (4), StreamFooter (6); each is [length: varlen][tag: uint16][content], the length
counting the tag; numbers little-endian; a sample is [8][timestamp: double][values], a string
value [length: varlen][UTF-8 bytes].
"""

from __future__ import annotations

import struct
import threading
import time
from pathlib import Path
from typing import Any

_FORMATS = {"float32": "<f", "double64": "<d", "int32": "<i", "int16": "<h", "int8": "<b", "int64": "<q"}


def varlen(n: int) -> bytes:
    if n < 1 << 8:
        return b"\x01" + struct.pack("<B", n)
    if n < 1 << 32:
        return b"\x04" + struct.pack("<I", n)
    return b"\x08" + struct.pack("<Q", n)


class XdfWriter:
    def __init__(self, path: Path):
        self.f = open(path, "wb")
        self.f.write(b"XDF:")
        self._chunk(1, b'<?xml version="1.0"?><info><version>1.0</version></info>')
        self.formats: dict[int, str] = {}

    def _chunk(self, tag: int, content: bytes) -> None:
        self.f.write(varlen(len(content) + 2) + struct.pack("<H", tag) + content)

    def stream(self, sid: int, info_xml: str, channel_format: str) -> None:
        self.formats[sid] = channel_format
        self._chunk(2, struct.pack("<I", sid) + info_xml.encode())

    def samples(self, sid: int, stamps: list[float], rows: list[list[Any]]) -> None:
        if not stamps:
            return
        fmt = self.formats[sid]
        out = [struct.pack("<I", sid), varlen(len(stamps))]
        for ts, row in zip(stamps, rows):
            out.append(b"\x08" + struct.pack("<d", ts))
            for v in row:
                if fmt == "string":
                    b = str(v).encode()
                    out.append(varlen(len(b)) + b)
                else:
                    out.append(struct.pack(_FORMATS[fmt], v))
        self._chunk(3, b"".join(out))

    def clock_offset(self, sid: int, collection_time: float, offset: float) -> None:
        self._chunk(4, struct.pack("<Idd", sid, collection_time, offset))

    def footer(self, sid: int, first: float, last: float, count: int) -> None:
        xml = (
            f'<?xml version="1.0"?><info><first_timestamp>{first}</first_timestamp>'
            f"<last_timestamp>{last}</last_timestamp><sample_count>{count}</sample_count></info>"
        )
        self._chunk(6, struct.pack("<I", sid) + xml.encode())

    def close(self) -> None:
        self.f.close()


class Recorder:
    """LabRecorder's part: inlets on the given streams, their samples and clock offsets into one XDF file."""

    def __init__(self, path: Path, infos: list[Any]):
        import pylsl

        self.writer = XdfWriter(path)
        self.inlets = []
        for sid, info in enumerate(infos, 1):
            inlet = pylsl.StreamInlet(info, max_buflen=60)
            full = inlet.info(timeout=5.0)
            fmt = {1: "float32", 2: "double64", 3: "string", 4: "int32", 5: "int16", 6: "int8", 7: "int64"}
            self.writer.stream(sid, full.as_xml(), fmt[full.channel_format()])
            inlet.open_stream(timeout=5.0)
            self.inlets.append((sid, inlet))
        self.stats: dict[int, list[float]] = {sid: [] for sid, _ in self.inlets}
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self) -> None:
        import pylsl

        next_offset = 0.0
        while not self.stop.is_set():
            for sid, inlet in self.inlets:
                rows, stamps = inlet.pull_chunk(timeout=0.0)
                if stamps:
                    self.writer.samples(sid, stamps, rows)
                    self.stats[sid] += stamps
            if time.monotonic() >= next_offset:
                next_offset = time.monotonic() + 0.5
                for sid, inlet in self.inlets:
                    self.writer.clock_offset(sid, pylsl.local_clock(), inlet.time_correction(timeout=2.0))
            time.sleep(0.005)

    def close(self) -> None:
        self.stop.set()
        self.thread.join(5.0)
        for sid, _ in self.inlets:
            s = self.stats[sid]
            self.writer.footer(sid, s[0] if s else 0.0, s[-1] if s else 0.0, len(s))
        self.writer.close()
