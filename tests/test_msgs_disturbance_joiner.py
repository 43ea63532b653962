"""DisturbanceJoiner: force and rate/bound of one stamp, in every order and interleaving.

The invariant checked after every message: the joiner's estimate is the newest stamp whose
two halves have both arrived (None before the first), its force, rate and bound all belong
to that stamp, and so its bound is never the zero stand-in of a missing companion.
"""
import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from seal_msgs_py.convert import DisturbanceJoiner, disturbance_to_msgs, time_to_msg
from seal_msgs_py.types import Disturbance

FUZZ = settings(max_examples=300, deadline=None, derandomize=True, database=None)
DT = 0.01  # observer period [s]


def halves(k: int, t0: float = 5.0):
    """(force msg, rate/bound msg) of stamp k: every value encodes k, bound > 0."""
    d = Disturbance(force=[k + 1.0, -k, 0.5], force_rate=[0.1 * k, 0.0, 1.0], bound=[0.2 + k, 0.3, 0.4], t=t0 + k * DT)
    return disturbance_to_msgs(d)


def feed(j: DisturbanceJoiner, kind: str, msg):
    return j.force(msg) if kind == "f" else j.rate_bound(msg)


def check_invariant(j: DisturbanceJoiner, seen: dict, t0: float = 5.0):
    complete = [k for k, kinds in seen.items() if kinds >= {"f", "rb"}]
    d = j.latest()
    if not complete:
        assert d is None and not j.complete
        return
    k = max(complete)
    assert j.complete and d is not None
    assert d.t == pytest.approx(t0 + k * DT, abs=1e-9)
    assert np.allclose(d.force, [k + 1.0, -k, 0.5])
    assert np.allclose(d.force_rate, [0.1 * k, 0.0, 1.0])
    assert np.allclose(d.bound, [0.2 + k, 0.3, 0.4])
    assert np.all(d.bound > 0)


def test_every_order_of_three_stamps():
    """All 720 arrival orders of the six halves of three stamps."""
    msgs = [(k, kind) for k in range(3) for kind in ("f", "rb")]
    for order in itertools.permutations(msgs):
        j = DisturbanceJoiner()
        seen: dict = {}
        newest_t = -1.0
        for k, kind in order:
            out = feed(j, kind, halves(k)[0 if kind == "f" else 1])
            seen.setdefault(k, set()).add(kind)
            check_invariant(j, seen)
            if out is not None:  # a returned estimate is the new latest, and newer than any before
                assert out is j.latest() and out.t > newest_t
                newest_t = out.t


@FUZZ
@given(st.lists(st.tuples(st.integers(0, 15), st.sampled_from(["f", "rb", "nan_f", "nan_rb", "neg_rb", "frame"])),
                max_size=60))
def test_any_interleaving_with_duplicates_losses_and_bad_halves(events):
    """Random interleavings (halves lost, repeated, late, bad): the invariant holds after every message."""
    j = DisturbanceJoiner(pending=64)  # no eviction here; the buffer bound has its own test
    seen: dict = {}
    for k, kind in events:
        f, rb = halves(k)
        if kind in ("f", "rb"):
            feed(j, kind, f if kind == "f" else rb)
            seen.setdefault(k, set()).add(kind)
        else:
            if kind == "nan_f":
                f.wrench.force.y = float("nan")
                bad = ("f", f)
            elif kind == "nan_rb":
                rb.wrench.torque.x = float("nan")  # a NaN bound must be refused on arrival, not stored and raised later
                bad = ("rb", rb)
            elif kind == "neg_rb":
                rb.wrench.torque.z = -1.0
                bad = ("rb", rb)
            else:
                f.header.frame_id = "base_link"
                bad = ("f", f)
            with pytest.raises(ValueError):
                feed(j, *bad)
        check_invariant(j, seen)
        j.latest()  # never raises


def test_nan_rate_bound_is_not_stored():
    j = DisturbanceJoiner()
    f, rb = halves(0)
    bad = halves(0)[1]
    bad.wrench.torque.y = float("nan")
    j.force(f)
    with pytest.raises(ValueError, match="NaN"):
        j.rate_bound(bad)
    assert j.latest() is None and not j.complete
    d = j.rate_bound(rb)
    assert d is not None and np.all(np.isfinite(d.bound))


def test_pending_buffer_is_bounded_and_keeps_the_newest():
    j = DisturbanceJoiner(pending=4)
    for k in range(50):  # forces only: companions lost
        assert j.force(halves(k)[0]) is None
    assert len(j._forces) == 4
    assert j.rate_bound(halves(2)[1]) is None  # its force was evicted
    d = j.rate_bound(halves(48)[1])
    assert d is not None and d.bound[0] == pytest.approx(48.2)


def test_clock_going_back_restarts_the_joiner():
    """A simulator episode restart: stamps jump back; the new episode's estimates are used."""
    j = DisturbanceJoiner()
    for k in range(300, 303):
        f, rb = halves(k)
        j.force(f)
        j.rate_bound(rb)
    assert j.latest().t == pytest.approx(5.0 + 3.02)
    f, rb = halves(0, t0=0.01)
    assert j.force(f) is None and j.latest() is None  # the old episode's estimate is gone
    d = j.rate_bound(rb)
    assert d is not None and d.t == pytest.approx(0.01)


def test_late_complete_pair_of_an_older_stamp_is_ignored():
    j = DisturbanceJoiner()
    f1, rb1 = halves(1)
    f2, rb2 = halves(2)
    j.force(f1)
    j.force(f2)
    assert j.rate_bound(rb2).t == pytest.approx(5.02)
    assert j.rate_bound(rb1) is None
    assert j.latest().t == pytest.approx(5.02)
    assert time_to_msg(5.02) == rb2.header.stamp
