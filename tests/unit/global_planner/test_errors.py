import pytest

from services.global_planner.errors import (
    ERROR_CODES,
    BadRequest,
    GoalOccupied,
    NoPath,
    OutOfBounds,
    PlanningError,
    StartOccupied,
)


@pytest.mark.parametrize(
    ("cls", "code"),
    [
        (OutOfBounds, "out_of_bounds"),
        (StartOccupied, "start_occupied"),
        (GoalOccupied, "goal_occupied"),
        (NoPath, "no_path"),
        (BadRequest, "bad_request"),
    ],
)
def test_each_error_has_its_code_and_message(cls, code):
    exc = cls("why it failed")
    assert isinstance(exc, PlanningError)
    assert exc.code == code and str(exc) == "why it failed"
    assert exc.to_dict() == {"error": code, "message": "why it failed"}
    assert ERROR_CODES[code] is cls


def test_catching_the_base_class_and_overriding_the_code():
    with pytest.raises(PlanningError, match="nope"):
        raise NoPath("nope")
    assert PlanningError("x", code="custom").code == "custom"


def _subclasses(cls: type) -> set[type]:
    return {c for s in cls.__subclasses__() for c in {s} | _subclasses(s)}


def test_the_error_codes_have_one_source():
    from messages import navigation as wire

    # every planning error class (also one added later) reports a code of the wire's list ...
    codes = {cls.code for cls in _subclasses(PlanningError)}
    assert codes <= set(wire.ERROR_CODES), codes - set(wire.ERROR_CODES)
    assert set(ERROR_CODES) == codes
    # ... and the list holds nothing else than those and the services' own
    assert set(wire.ERROR_CODES) == codes | set(wire.SERVICE_ERROR_CODES)
    assert not codes & set(wire.SERVICE_ERROR_CODES)
    assert wire.ERROR_CODES == wire.get_args(wire.ErrorCode)  # the tuple is the Literal's
