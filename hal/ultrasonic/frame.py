"""DFRobot A02YYUW (SEN0311) serial frames and an incremental parser.

A frame is four bytes: 0xFF, DATA_H, DATA_L, SUM with SUM = (0xFF + DATA_H + DATA_L) & 0xFF and
the distance DATA_H * 256 + DATA_L in millimetres (the vendor's example: FF 07 A1 A7 = 1953 mm).
There is no end marker, so a stream joined mid-frame, line noise or a bad checksum is recovered by
searching for the next 0xFF and testing the checksum of the four bytes that start there.
"""

from __future__ import annotations

from collections import Counter

HEADER = 0xFF
FRAME_LENGTH = 4
MAX_DISTANCE_MM = 0xFFFF


def checksum(high: int, low: int) -> int:
    """SUM byte of a frame with the given data bytes."""
    return (HEADER + high + low) & 0xFF


def encode_frame(distance_mm: int) -> bytes:
    """The four bytes a sensor sends for a distance in millimetres (0..65535)."""
    if not 0 <= distance_mm <= MAX_DISTANCE_MM:
        raise ValueError(f"distance {distance_mm} mm does not fit in a frame (0..{MAX_DISTANCE_MM})")
    high, low = distance_mm >> 8, distance_mm & 0xFF
    return bytes((HEADER, high, low, checksum(high, low)))


class FrameParser:
    """Turns arbitrary chunks of a byte stream into distances [mm].

    Counters (in `counters`, cumulative):
      frames         frames with a good checksum
      bad_checksum   candidate frames starting with 0xFF whose checksum failed (the 0xFF is then
                     skipped and the search resumes at the next byte, so a stream joined mid-frame
                     whose data byte happens to be 0xFF costs one count)
      skipped_bytes  bytes dropped while searching for a header (garbage, partial first frame)
    At most three bytes are held between calls, whatever the input.
    """

    def __init__(self) -> None:
        self._pending = bytearray()
        self.counters: Counter[str] = Counter()

    def feed(self, data: bytes | bytearray | memoryview) -> list[int]:
        """Parse the next chunk; return the distances [mm] of the complete good frames in it."""
        buf = self._pending
        buf += data
        out: list[int] = []
        i, n = 0, len(buf)
        while True:
            j = buf.find(HEADER, i)
            if j < 0:
                self.counters["skipped_bytes"] += n - i
                i = n
                break
            self.counters["skipped_bytes"] += j - i
            if n - j < FRAME_LENGTH:
                i = j
                break
            high, low, total = buf[j + 1], buf[j + 2], buf[j + 3]
            if checksum(high, low) == total:
                out.append((high << 8) | low)
                self.counters["frames"] += 1
                i = j + FRAME_LENGTH
            else:
                self.counters["bad_checksum"] += 1
                i = j + 1
        del buf[:i]
        return out

    def reset(self) -> None:
        """Forget a partial frame (after the port was reopened); counters are kept."""
        self._pending.clear()

    @property
    def pending(self) -> int:
        """Bytes held back waiting for the rest of a frame (0..3)."""
        return len(self._pending)
