"""The mesh envelope: pinned vectors (also the ones in docs/mesh.md), round trips, errors, fuzz."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from uav_agent.adapters.mesh_envelope import (
    HEADER_SIZE,
    MIN_SIZE,
    Envelope,
    EnvelopeError,
    authentic,
    decode,
)
from uav_agent.security import Mac, RunKey

TEST_KEY = RunKey(bytes(range(32)))
MAC = Mac(TEST_KEY.mac_key)
OTHER = Mac(RunKey(bytes(32)).mac_key)

DOC = Path(__file__).parents[2] / "docs" / "mesh.md"

UNICAST = Envelope(
    sender=3,
    dest=7,
    east_cm=123456,
    north_cm=-98765,
    send_time_us=12_345_678,
    seq=42,
    payload=bytes.fromhex("deadbeef"),
)
UNICAST_HEX = (
    "5a4d02 0003 0007 0001e240 fffe7e33 0000000000bc614e 0000002a 0004 deadbeef"
    " ca8ff33fcd0c766e1903a916aa838915"
).replace(" ", "")

BROADCAST = Envelope(
    sender=0x0102,
    dest=None,
    east_cm=-50,
    north_cm=250_000,
    send_time_us=3_600_000_000,
    seq=0xFFFFFFFF,
    payload=b"",
)
BROADCAST_HEX = (
    "5a4d02 0102 ffff ffffffce 0003d090 00000000d693a400 ffffffff 0000"
    " 0575094c371a019e067b1aa1f4f89f75"
).replace(" ", "")


def doc_vectors() -> list[bytes]:
    """Every fenced block of hex in docs/mesh.md."""
    text = DOC.read_text(encoding="utf-8")
    blocks = re.findall(r"^```\n([0-9a-f][0-9a-f ]*)\n```$", text, flags=re.MULTILINE)
    return [bytes.fromhex(block.replace(" ", "")) for block in blocks]


def test_header_is_29_bytes_and_the_tag_16() -> None:
    assert HEADER_SIZE == 29
    assert MIN_SIZE == 45
    assert len(UNICAST.encode(MAC)) == 29 + 4 + 16


@pytest.mark.parametrize(("envelope", "hex_"), [(UNICAST, UNICAST_HEX), (BROADCAST, BROADCAST_HEX)])
def test_pinned_vectors(envelope: Envelope, hex_: str) -> None:
    assert envelope.encode(MAC).hex() == hex_
    assert decode(bytes.fromhex(hex_)) == envelope
    assert authentic(bytes.fromhex(hex_), MAC)
    assert not authentic(bytes.fromhex(hex_), OTHER)


def test_the_doc_states_the_test_mac_key() -> None:
    assert TEST_KEY.mac_key.hex() in DOC.read_text(encoding="utf-8")


@pytest.mark.parametrize("index", [0, 3, 23, 29, 33, 48])
def test_any_flipped_bit_fails_the_tag(index: int) -> None:
    raw = bytearray.fromhex(UNICAST_HEX)
    raw[index] ^= 0x01
    assert not authentic(bytes(raw), MAC)


def test_a_short_buffer_is_not_authentic() -> None:
    assert not authentic(bytes.fromhex(UNICAST_HEX)[:44], MAC)


def test_docs_quote_the_pinned_vectors() -> None:
    vectors = doc_vectors()
    assert bytes.fromhex(UNICAST_HEX) in vectors
    assert bytes.fromhex(BROADCAST_HEX) in vectors
    for vector in vectors:
        assert decode(vector).encode(MAC) == vector


def test_make_rounds_si_values_to_wire_steps() -> None:
    envelope = Envelope.make(3, 7, (1234.56, -987.65), 12.345678, 42, bytes.fromhex("deadbeef"))
    assert envelope == UNICAST
    assert envelope.position == (1234.56, -987.65)
    assert envelope.send_time_s == pytest.approx(12.345678)
    assert Envelope.make(1, None, (0.004, -0.006), 1e-7, 0, b"").east_cm == 0


def test_decode_accepts_memoryview_and_bytearray() -> None:
    data = UNICAST.encode(MAC)
    assert decode(memoryview(data)) == UNICAST
    assert decode(bytearray(data)) == UNICAST


@pytest.mark.parametrize(
    ("data", "field"),
    [
        (b"", "magic"),
        (b"Z", "magic"),
        (bytes.fromhex(UNICAST_HEX)[:44], "header"),
        (b"XM" + bytes.fromhex(UNICAST_HEX)[2:], "magic"),
        (bytes.fromhex(UNICAST_HEX)[:2] + b"\x01" + bytes.fromhex(UNICAST_HEX)[3:], "version"),
        (bytes.fromhex(UNICAST_HEX)[:3] + b"\xff\xff" + bytes.fromhex(UNICAST_HEX)[5:], "sender"),
        (bytes.fromhex(UNICAST_HEX)[:-1], "length"),
        (bytes.fromhex(UNICAST_HEX) + b"\x00", "length"),
    ],
)
def test_decode_errors_name_the_field(data: bytes, field: str) -> None:
    with pytest.raises(EnvelopeError, match=rf"^Envelope\.{field}: ") as info:
        decode(data)
    assert "\n" not in str(info.value)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"sender": 0xFFFF}, "sender"),
        ({"sender": -1}, "sender"),
        ({"dest": 0xFFFF}, "dest"),
        ({"east_cm": 2**31}, "east"),
        ({"north_cm": -(2**31) - 1}, "north"),
        ({"send_time_us": -1}, "send_time"),
        ({"send_time_us": 2**64}, "send_time"),
        ({"seq": 2**32}, "seq"),
        ({"payload": bytes(0x10000)}, "length"),
    ],
)
def test_encode_errors_name_the_field(kwargs: dict[str, object], field: str) -> None:
    fields: dict[str, object] = {
        "sender": 1,
        "dest": None,
        "east_cm": 0,
        "north_cm": 0,
        "send_time_us": 0,
        "seq": 0,
        "payload": b"",
    }
    fields.update(kwargs)
    envelope = Envelope(**fields)  # type: ignore[arg-type]
    with pytest.raises(EnvelopeError, match=rf"^Envelope\.{field}: "):
        envelope.encode(MAC)


@pytest.mark.parametrize(
    ("position", "time_s", "field"),
    [
        ((float("nan"), 0.0), 0.0, "east"),
        ((0.0, float("inf")), 0.0, "north"),
        ((3e7, 0.0), 0.0, "east"),
        ((0.0, 0.0), -1.0, "send_time"),
    ],
)
def test_make_rejects_values_that_do_not_fit(
    position: tuple[float, float], time_s: float, field: str
) -> None:
    with pytest.raises(EnvelopeError, match=rf"^Envelope\.{field}: "):
        Envelope.make(1, None, position, time_s, 0, b"")


# --- fuzz ------------------------------------------------------------------------------------

envelopes = st.builds(
    Envelope,
    sender=st.integers(0, 0xFFFE),
    dest=st.none() | st.integers(0, 0xFFFE),
    east_cm=st.integers(-(2**31), 2**31 - 1),
    north_cm=st.integers(-(2**31), 2**31 - 1),
    send_time_us=st.integers(0, 2**64 - 1),
    seq=st.integers(0, 2**32 - 1),
    payload=st.binary(max_size=300),
)


def _decode_or_error(data: bytes) -> None:
    """Either EnvelopeError with a one-line message, or a canonical envelope."""
    try:
        envelope = decode(data)
    except EnvelopeError as err:
        assert "\n" not in str(err)
        assert str(err).startswith("Envelope.")
        return
    # Canonical but for the tag, which only the right bytes under the key reproduce.
    assert envelope.encode(MAC)[:-16] == data[:-16]
    assert authentic(data, MAC) == (envelope.encode(MAC) == data)


@settings(max_examples=500, deadline=None)
@given(envelopes)
def test_round_trip(envelope: Envelope) -> None:
    data = envelope.encode(MAC)
    assert len(data) == MIN_SIZE + len(envelope.payload)
    assert decode(data) == envelope
    assert authentic(data, MAC)


@settings(max_examples=1000, deadline=None)
@given(st.binary(max_size=80))
def test_random_bytes_raise_only_envelope_error(data: bytes) -> None:
    _decode_or_error(data)


@settings(max_examples=1000, deadline=None)
@given(envelopes, st.data())
def test_mutated_envelopes_raise_only_envelope_error(
    envelope: Envelope, data: st.DataObject
) -> None:
    raw = bytearray(envelope.encode(MAC))
    mutation = data.draw(st.sampled_from(["flip", "truncate", "extend"]))
    if mutation == "flip":
        index = data.draw(st.integers(0, len(raw) - 1))
        raw[index] ^= data.draw(st.integers(1, 255))
    elif mutation == "truncate":
        del raw[data.draw(st.integers(0, len(raw) - 1)) :]
    else:
        raw += data.draw(st.binary(min_size=1, max_size=8))
    _decode_or_error(bytes(raw))
