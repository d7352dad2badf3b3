from __future__ import annotations

import threading

from services.common.slots import LatestSlot


def test_keeps_only_the_latest_and_counts_versions():
    s: LatestSlot[int] = LatestSlot()
    assert s.get() is None and s.version == 0
    for i in range(5):
        s.put(i)
    assert s.get_versioned() == (4, 5)


def test_wait_for_a_predicate_across_threads():
    s: LatestSlot[int] = LatestSlot()
    t = threading.Timer(0.05, lambda: [s.put(k) for k in (1, 2, 3)])
    t.start()
    try:
        assert s.wait_for(lambda k: k == 3, timeout=5.0) == 3
    finally:
        t.join()
    assert s.wait_for(lambda k: k == 9, timeout=0.05) is None


def test_wait_newer_and_stop():
    s: LatestSlot[str] = LatestSlot()
    s.put("a")
    assert s.wait_newer(0, timeout=0.01) == ("a", 1)
    assert s.wait_newer(1, timeout=0.01) == ("a", 1)  # timed out, unchanged
    stop = threading.Event()
    stop.set()
    assert s.wait_for(lambda v: v == "z", timeout=10.0, stop=stop) is None
