"""Round trips and plain-msgpack interop for every message type."""

from __future__ import annotations

import math

import msgpack
import msgspec
import pytest

import messages
from messages import MESSAGE_TYPES, MessageError, decode, encode, encoding_for, schema_name
from messages.codec import check_encoding

from .samples import CONTRACT, SAMPLES


def test_every_message_type_has_a_sample_and_a_contract():
    assert set(SAMPLES) == set(MESSAGE_TYPES) == set(CONTRACT)


@pytest.mark.parametrize("cls", MESSAGE_TYPES, ids=lambda c: c.__name__)
def test_round_trip(cls):
    msg = SAMPLES[cls]
    assert decode(encode(msg), cls) == msg


@pytest.mark.parametrize("cls", MESSAGE_TYPES, ids=lambda c: c.__name__)
def test_wire_is_a_plain_msgpack_map_with_field_names(cls):
    msg = SAMPLES[cls]
    plain = msgpack.unpackb(encode(msg))
    assert isinstance(plain, dict)
    assert list(plain) == list(msg.__struct_fields__)
    for name in msg.__struct_fields__:
        value = getattr(msg, name)
        if isinstance(value, float):
            assert plain[name] == pytest.approx(value)
        elif isinstance(value, (str, bytes, bool, int)):
            assert plain[name] == value


def _plain(v):
    """A decoded list item as the plain msgpack sender wrote it (nested Structs as maps)."""
    if isinstance(v, msgspec.Struct):
        return msgspec.structs.asdict(v)
    return list(v) if isinstance(v, tuple) else v


@pytest.mark.parametrize("cls", MESSAGE_TYPES, ids=lambda c: c.__name__)
def test_plain_msgpack_with_exactly_the_contract_fields_decodes(cls):
    payload = msgpack.packb(CONTRACT[cls], use_bin_type=True)
    msg = decode(payload, cls)
    for name, value in CONTRACT[cls].items():
        got = getattr(msg, name)
        if isinstance(value, list):
            assert [_plain(v) for v in got] == value
        elif isinstance(got, tuple):
            assert list(got) == value
        else:
            assert got == value


def test_extra_unknown_fields_from_a_newer_sender_are_ignored():
    d = dict(CONTRACT[messages.Twist], future_field=[1, 2, 3])
    assert decode(msgpack.packb(d), messages.Twist).v == pytest.approx(0.1)


def test_decode_accepts_zbytes_like_and_memoryview():
    raw = encode(SAMPLES[messages.Odometry])

    class FakeZBytes:
        def to_bytes(self) -> bytes:
            return raw

    assert decode(FakeZBytes(), messages.Odometry) == SAMPLES[messages.Odometry]
    assert decode(memoryview(raw), messages.Odometry) == SAMPLES[messages.Odometry]
    assert decode(bytearray(raw), messages.Odometry) == SAMPLES[messages.Odometry]


def test_encoding_names_the_message_type():
    assert str(encoding_for(messages.Odometry)) == "application/msgpack;Odometry"
    assert schema_name(messages.PlanReply) == "PlanReply"


def test_encoding_check_rejects_another_type_or_format():
    check_encoding("application/msgpack;Odometry", messages.Odometry)
    check_encoding("application/msgpack", messages.Odometry)
    check_encoding("zenoh/bytes", messages.Odometry)
    with pytest.raises(MessageError, match="schema 'Twist', expected 'Odometry'") as e:
        check_encoding("application/msgpack;Twist", messages.Odometry)
    assert e.value.kind == "wrong_encoding"
    with pytest.raises(MessageError, match="is not application/msgpack"):
        check_encoding("application/json", messages.Odometry)


def test_debug_block_reads_back_as_an_array_and_infinities_become_finite():
    dbg = SAMPLES[messages.DWADebug]
    arr = dbg.candidates_array()
    assert arr.shape == (3, 4, 2) and arr[2, 3, 1] == 23.0
    assert all(math.isfinite(t) for t in dbg.totals) and dbg.totals[1] == -1e15
