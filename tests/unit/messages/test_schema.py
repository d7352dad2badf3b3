from __future__ import annotations

import argparse
import json

import jsonschema
import msgspec
import pytest

from messages import MESSAGE_TYPES
from messages.schema import build_schema, main

from .samples import SAMPLES


def test_schema_lists_every_message():
    doc = build_schema()
    assert set(doc["messages"]) == {t.__name__ for t in MESSAGE_TYPES}
    assert doc["components"]["schemas"]["OccupancyGrid"]["properties"]["resolution"]["exclusiveMinimum"] == 0


@pytest.mark.parametrize("cls", MESSAGE_TYPES, ids=lambda c: c.__name__)
def test_json_form_of_each_sample_validates_against_its_schema(cls):
    doc = build_schema()
    schema = {"$ref": doc["messages"][cls.__name__]["$ref"], "components": doc["components"]}
    instance = json.loads(msgspec.json.encode(SAMPLES[cls]))
    jsonschema.validate(instance, schema)
    bad = dict(instance, stamp_ns="x") if "stamp_ns" in instance else dict(instance, robot_id=7)
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(bad, schema)


def test_command_prints_json(capsys, tmp_path):
    assert main(argparse.Namespace(out=None, message=None)) == 0
    assert "Odometry" in json.loads(capsys.readouterr().out)["messages"]
    out = tmp_path / "s.json"
    assert main(argparse.Namespace(out=str(out), message="Twist")) == 0
    assert json.loads(out.read_text())["$ref"] == "#/components/schemas/Twist"
    assert main(argparse.Namespace(out=None, message="Nope")) == 2
