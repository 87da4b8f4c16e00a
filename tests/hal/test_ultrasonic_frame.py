"""A02YYUW frame encoding and the incremental parser, byte-exact."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hal.ultrasonic.frame import FrameParser, checksum, encode_frame

# Distances whose DATA_H, DATA_L and SUM bytes are all different from 0xFF: in a stream of these,
# the only 0xFF bytes are headers, so recovery can be checked exactly.
CLEAN_MM = [mm for mm in range(0, 5000) if 0xFF not in encode_frame(mm)[1:]]


def test_vendor_example_frame() -> None:
    # DFRobot's documented frame: FF 07 A1 A7 is 0x07A1 = 1953 mm.
    assert encode_frame(1953) == bytes.fromhex("ff07a1a7")
    assert checksum(0x07, 0xA1) == 0xA7
    assert FrameParser().feed(bytes.fromhex("ff07a1a7")) == [1953]


def test_every_distance_round_trips() -> None:
    parser = FrameParser()
    stream = b"".join(encode_frame(mm) for mm in range(0, 0x10000))
    assert parser.feed(stream) == list(range(0, 0x10000))
    assert parser.counters["bad_checksum"] == 0
    assert parser.counters["skipped_bytes"] == 0


def test_encode_rejects_values_that_do_not_fit() -> None:
    with pytest.raises(ValueError):
        encode_frame(-1)
    with pytest.raises(ValueError):
        encode_frame(0x10000)


@pytest.mark.parametrize("dropped", [1, 2, 3])
def test_stream_joined_mid_frame_resynchronises(dropped: int) -> None:
    values = [1953, 1000, 250, 3999]
    stream = b"".join(encode_frame(mm) for mm in values)[dropped:]
    parser = FrameParser()
    assert parser.feed(stream) == values[1:]
    assert parser.counters["skipped_bytes"] == 4 - dropped
    assert parser.counters["bad_checksum"] == 0


def test_bad_checksum_is_counted_and_dropped() -> None:
    bad = bytearray(encode_frame(1234))
    bad[3] ^= 0x01
    stream = encode_frame(1000) + bytes(bad) + encode_frame(2000)
    parser = FrameParser()
    assert parser.feed(stream) == [1000, 2000]
    assert parser.counters["bad_checksum"] == 1
    # the three bytes after the bad header hold no 0xFF and are skipped while searching
    assert parser.counters["skipped_bytes"] == 3


def test_garbage_between_frames_is_skipped() -> None:
    garbage = bytes([0x00, 0x13, 0x7E, 0xFE, 0x42])
    parser = FrameParser()
    assert parser.feed(garbage + encode_frame(800) + garbage + encode_frame(900)) == [800, 900]
    assert parser.counters["skipped_bytes"] == 2 * len(garbage)


def test_garbage_header_byte_before_a_frame_costs_one_bad_checksum() -> None:
    # FF FF 07 A1 A7: the first candidate (FF FF 07 A1) fails, the next one is the real frame.
    parser = FrameParser()
    assert parser.feed(b"\xff" + encode_frame(1953)) == [1953]
    assert parser.counters["bad_checksum"] == 1


def test_partial_frame_waits_for_the_rest() -> None:
    parser = FrameParser()
    frame = encode_frame(3210)
    assert parser.feed(frame[:1]) == []
    assert parser.feed(frame[1:3]) == []
    assert parser.pending == 3
    assert parser.feed(frame[3:]) == [3210]
    assert parser.pending == 0


def test_reset_forgets_a_partial_frame() -> None:
    parser = FrameParser()
    parser.feed(encode_frame(3210)[:2])
    parser.reset()
    assert parser.feed(encode_frame(3210)[2:] + encode_frame(500)) == [500]


@settings(max_examples=150, deadline=None)
@given(
    values=st.lists(st.sampled_from(CLEAN_MM), min_size=1, max_size=30),
    cuts=st.lists(st.integers(min_value=0, max_value=200), max_size=20),
)
def test_any_chunking_gives_the_same_frames(values: list[int], cuts: list[int]) -> None:
    stream = b"".join(encode_frame(mm) for mm in values)
    points = sorted({min(c, len(stream)) for c in cuts})
    chunks = [stream[a:b] for a, b in zip([0, *points], [*points, len(stream)], strict=False)]
    parser = FrameParser()
    out: list[int] = []
    for chunk in chunks:
        out += parser.feed(chunk)
    assert out == values


@settings(max_examples=150, deadline=None)
@given(
    values=st.lists(st.sampled_from(CLEAN_MM), min_size=1, max_size=20),
    garbage=st.lists(st.binary(max_size=12).map(lambda b: b.replace(b"\xff", b"\x00")), min_size=1, max_size=20),
)
def test_frames_survive_garbage_without_headers(values: list[int], garbage: list[bytes]) -> None:
    stream = b"".join(g + encode_frame(mm) for g, mm in zip(garbage * len(values), values, strict=False))
    parser = FrameParser()
    assert parser.feed(stream) == values
    assert parser.counters["bad_checksum"] == 0


@settings(max_examples=200, deadline=None)
@given(data=st.lists(st.binary(max_size=64), max_size=20))
def test_arbitrary_bytes_never_raise_and_every_byte_is_accounted_for(data: list[bytes]) -> None:
    parser = FrameParser()
    decoded = 0
    for chunk in data:
        out = parser.feed(chunk)
        decoded += len(out)
        assert all(0 <= mm <= 0xFFFF for mm in out)
        assert parser.pending <= 3
    c = parser.counters
    assert decoded == c["frames"]
    # every byte is in a good frame, skipped, the header of a failed candidate, or still pending
    assert 4 * c["frames"] + c["skipped_bytes"] + c["bad_checksum"] + parser.pending == sum(map(len, data))
