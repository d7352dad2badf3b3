"""``agv-nav schema``: print the JSON Schema of every message.

The schema describes the JSON form of each message; on the msgpack wire a ``bytes`` field
(``contentEncoding: base64`` in the schema) is a msgpack ``bin``, everything else is the same.
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any


def build_schema() -> dict[str, Any]:
    """An OpenAPI-style document: ``components.schemas`` holds one schema per message."""
    import msgspec

    from messages import MESSAGE_TYPES

    refs, components = msgspec.json.schema_components(
        MESSAGE_TYPES, ref_template="#/components/schemas/{name}"
    )
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": "agv-nav messages",
        "description": "msgpack maps with field names; bytes fields are msgpack bin on the wire. "
        "Zenoh encoding: application/msgpack;<MessageName>.",
        "messages": {t.__name__: ref for t, ref in zip(MESSAGE_TYPES, refs, strict=True)},
        "components": {"schemas": components},
    }


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", "-o", metavar="FILE", help="write to FILE instead of stdout")
    parser.add_argument("--message", "-m", metavar="NAME", help="only this message's schema")


def main(args: argparse.Namespace) -> int:
    doc = build_schema()
    if args.message:
        schemas = doc["components"]["schemas"]
        if args.message not in doc["messages"]:
            print(
                f"agv-nav schema: unknown message {args.message!r}; known: {', '.join(doc['messages'])}",
                file=sys.stderr,
            )
            return 2
        doc = {"$ref": doc["messages"][args.message]["$ref"], "components": {"schemas": schemas}}
    text = json.dumps(doc, indent=2, sort_keys=False) + "\n"
    if args.out:
        with open(args.out, "w", encoding="utf-8") as f:
            f.write(text)
    else:
        sys.stdout.write(text)
    return 0
