"""``settle_heap``: the start-up heap is moved out of the collector's reach, once per process."""

import gc

from services.common import session


def test_settle_heap_freezes_the_heap_and_runs_once_unless_forced(monkeypatch):
    monkeypatch.setattr(session, "_HEAP_SETTLED", False)
    gc.unfreeze()
    try:
        assert gc.get_freeze_count() == 0
        session.settle_heap()
        frozen = gc.get_freeze_count()
        assert frozen > 1000  # the imported libraries' objects
        junk = [[i] for i in range(5000)]  # allocated after: not frozen by a second plain call
        session.settle_heap()
        assert gc.get_freeze_count() == frozen
        session.settle_heap(force=True)
        assert gc.get_freeze_count() >= frozen + 5000
        del junk
    finally:
        gc.unfreeze()
