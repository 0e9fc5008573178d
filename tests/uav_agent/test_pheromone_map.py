"""The whole-map pheromone packet: round trip, exact size, a pinned vector, a fuzzed decoder."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from uav_agent.mesh.packet_types import WireFormatError
from uav_agent.mesh.pheromone_map import PheromoneMapShare, packed_size

# A 3 x 2 map (nx = 3, ny = 2): codes 63, 0, 1 / 2, 32, 5 sent by node 7 at t = 1.5 s.
TINY = PheromoneMapShare(7, 1.5, np.array([[63, 0, 1], [2, 32, 5]], dtype=np.uint8))
TINY_HEX = (
    "500308000d"  # header: magic, version 3, type 8 (PHEROMONE_MAP), body 13 bytes
    "0007000005dc0302"  # node 7, 1500 ms, nx 3, ny 2
    "fc00428050"  # 111111 000000 000001 000010 100000 000101, then 4 zero bits
)


def test_pinned_vector() -> None:
    assert TINY.encode().hex() == TINY_HEX
    back = PheromoneMapShare.decode(bytes.fromhex(TINY_HEX))
    assert back.node_id == 7 and back.send_time_s == 1.5
    assert np.array_equal(back.codes, TINY.codes)
    assert len(bytes.fromhex(TINY_HEX)) == 5 + 8 + packed_size(6)


def test_bits_are_packed_msb_first() -> None:
    data = TINY.encode()
    body = data[5 + 8 :]
    bits = "".join(f"{b:08b}" for b in body)
    expected = "".join(f"{c:06b}" for c in (63, 0, 1, 2, 32, 5))
    assert bits[:36] == expected and bits[36:] == "0000"
    assert data[:5].hex() == "500308000d"
    assert data[5:13].hex() == "0007000005dc0302"


def test_round_trip_of_a_full_map() -> None:
    rng = np.random.default_rng(3)
    codes = rng.integers(0, 64, size=(60, 60)).astype(np.uint8)
    share = PheromoneMapShare(12, 2999.999, codes)
    data = share.encode()
    assert len(data) == 5 + 8 + 2700
    back = PheromoneMapShare.decode(data)
    assert back.node_id == 12 and back.send_time_s == 2999.999
    assert np.array_equal(back.codes, codes)


@pytest.mark.parametrize("codes", [np.zeros((0, 3), np.uint8), np.full((2, 2), 64, np.uint8)])
def test_unencodable_maps_are_refused(codes: np.ndarray) -> None:
    with pytest.raises(WireFormatError, match=r"PheromoneMapShare\.codes"):
        PheromoneMapShare(1, 0.0, codes).encode()


def test_nonzero_padding_is_refused() -> None:
    data = bytearray(TINY.encode())
    data[-1] |= 0x01
    with pytest.raises(WireFormatError, match="padding"):
        PheromoneMapShare.decode(bytes(data))


@settings(max_examples=500, deadline=None)
@given(st.binary(max_size=64))
def test_random_bytes_only_raise_wire_format_error(data: bytes) -> None:
    for blob in (data, bytes.fromhex("500308") + data):
        try:
            share = PheromoneMapShare.decode(blob)
        except WireFormatError:
            continue
        assert share.encode() == blob  # canonical: what decodes re-encodes to itself
