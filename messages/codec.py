"""Encode and decode messages; every decoding failure becomes one typed ``MessageError``.

Wire format: a msgpack map with field names, nothing else (no tags, no array form), so any
msgpack library reads it. The Zenoh encoding of a sample names the type:
``application/msgpack;<MessageName>``. One Decoder per type, built once and reused.
"""

from __future__ import annotations

import re
from functools import cache
from typing import Any, TypeVar

import msgspec

from .types import FINITE_MAX

T = TypeVar("T", bound=msgspec.Struct)

MSGPACK = "application/msgpack"
MAX_PAYLOAD = 80 << 20  # [bytes] larger payloads are rejected before parsing
_ACCEPTED_ENCODINGS = ("application/msgpack", "application/x-msgpack", "zenoh/bytes", "")

# Rejection kinds (the keys of the per-service counters, see docs/messages.md).
KINDS = (
    "malformed",
    "truncated",
    "wrong_type",
    "missing_field",
    "not_finite",
    "out_of_range",
    "too_large",
    "invalid",
    "wrong_encoding",
)

__all__ = [
    "MessageError",
    "encode",
    "decode",
    "decode_sample",
    "encoding_for",
    "schema_name",
    "MSGPACK",
    "KINDS",
    "MAX_PAYLOAD",
]


class MessageError(ValueError):
    """A payload that is not a valid message of the expected type.

    ``kind`` is one of ``KINDS`` (a counter key), ``reason`` a readable sentence naming the
    field (``$.waypoints[3]``), ``type_name`` the expected message type.
    """

    def __init__(self, kind: str, reason: str, type_name: str = "", key: str = "") -> None:
        self.kind = kind
        self.reason = reason
        self.type_name = type_name
        self.key = key
        where = f" on {key}" if key else ""
        super().__init__(f"invalid {type_name or 'message'}{where} ({kind}): {reason}")


_ENCODER = msgspec.msgpack.Encoder()
_BOUND = f"{FINITE_MAX:g}"
_SIZE_FIELDS = ("width", "height", "n_candidates", "n_points")


@cache
def _decoder(cls: type) -> msgspec.msgpack.Decoder:
    return msgspec.msgpack.Decoder(cls)


def schema_name(cls: type) -> str:
    """The name carried as Zenoh encoding schema: the class name (``Odometry``)."""
    return cls.__name__


@cache
def encoding_for(cls: type) -> Any:
    """``zenoh.Encoding("application/msgpack").with_schema("<MessageName>")``, cached."""
    import zenoh

    return zenoh.Encoding(MSGPACK).with_schema(schema_name(cls))


def encode(msg: msgspec.Struct) -> bytes:
    """Msgpack bytes of a message (a map with field names)."""
    return _ENCODER.encode(msg)


def classify(text: str) -> str:
    """Map a msgspec error text to a rejection kind."""
    if "truncated" in text:
        return "truncated"
    if "malformed" in text:
        return "malformed"
    if "missing required field" in text:
        return "missing_field"
    m = re.match(r"Expected `float` (?:>=|<=) (-?[0-9.e+]+)", text)
    if m and abs(float(m.group(1))) == FINITE_MAX:
        return "not_finite"
    if re.search(r"of length <= \d+", text) or "exceeds the limit" in text:
        return "too_large"
    if re.match(r"Expected `int` <= \d+ - at `\$\.(" + "|".join(_SIZE_FIELDS) + ")`", text):
        return "too_large"
    m = re.match(r"Expected `(\w+)`(.*)", text)
    if m:
        return "wrong_type" if m.group(2).startswith(", got") else "out_of_range"
    if text.startswith("Invalid enum value") or text.startswith("Invalid value"):
        return "out_of_range"
    return "invalid"


def _reason(kind: str, text: str) -> str:
    if kind == "not_finite":
        at = text.split(" - at ", 1)[1] if " - at " in text else "a field"
        return f"not a finite number (NaN and infinities are rejected, |value| <= {_BOUND}) - at {at}"
    return text


def _as_bytes(payload: Any) -> bytes | bytearray | memoryview:
    if isinstance(payload, (bytes, bytearray, memoryview)):
        return payload
    to_bytes = getattr(payload, "to_bytes", None)  # zenoh.ZBytes has no buffer protocol
    if to_bytes is not None:
        return to_bytes()
    raise MessageError("wrong_type", f"payload is a {type(payload).__name__}, not bytes")


def decode(payload: Any, cls: type[T], *, key: str = "") -> T:
    """Decode ``payload`` (bytes, bytearray, memoryview or ZBytes) as ``cls``.

    Raises ``MessageError`` with a kind and a readable reason for anything that is not a
    complete, valid message of that type (ranges, sizes and cross-field rules included).
    """
    data = _as_bytes(payload)
    name = schema_name(cls)
    if len(data) == 0:
        raise MessageError("truncated", "empty payload", name, key)
    if len(data) > MAX_PAYLOAD:
        raise MessageError("too_large", f"payload of {len(data)} bytes exceeds {MAX_PAYLOAD}", name, key)
    try:
        return _decoder(cls).decode(data)
    except msgspec.DecodeError as exc:  # ValidationError is a subclass
        text = str(exc)
        kind = classify(text)
        raise MessageError(kind, _reason(kind, text), name, key) from exc


def check_encoding(encoding: Any, cls: type, *, key: str = "") -> None:
    """Reject a sample whose Zenoh encoding names another type or another format.

    Accepted: ``application/msgpack`` with this type's schema or none, and the default
    ``zenoh/bytes`` (what a plain client sends when it sets nothing).
    """
    if encoding is None:
        return
    text = str(encoding)
    mime, _, schema = text.partition(";")
    if mime not in _ACCEPTED_ENCODINGS:
        raise MessageError("wrong_encoding", f"encoding {text!r} is not {MSGPACK}", schema_name(cls), key)
    if schema and mime != "zenoh/bytes" and schema != schema_name(cls):
        raise MessageError(
            "wrong_encoding",
            f"sample carries schema {schema!r}, expected {schema_name(cls)!r}",
            schema_name(cls),
            key,
        )


def decode_sample(sample: Any, cls: type[T]) -> T:
    """Decode a ``zenoh.Sample`` or ``zenoh.Query`` payload (checking its encoding) as ``cls``."""
    key = str(getattr(sample, "key_expr", "") or "")
    payload = getattr(sample, "payload", None)
    if payload is None:
        raise MessageError("truncated", "no payload", schema_name(cls), key)
    check_encoding(getattr(sample, "encoding", None), cls, key=key)
    return decode(payload, cls, key=key)
