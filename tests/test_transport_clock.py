"""The clock-offset bound: the true offset and the true local time of a stamp stay inside,
decided exactly (fractions.Fraction on the floats), whatever the delays and the drift."""

from fractions import Fraction as F

import pytest
from hypothesis import given
from hypothesis import strategies as st

from hilloc.transport.clock import ClockExchange, ClockOffset


class DriftingClock:
    """remote(L) = offset + (1 + rate) L, exactly, in rationals; rounded to a float when read."""

    def __init__(self, offset_s: float, rate: float) -> None:
        self.offset, self.rate = F(offset_s), F(rate)

    def remote(self, local: F) -> F:
        return self.offset + (1 + self.rate) * local

    def local(self, remote: F) -> F:
        return (remote - self.offset) / (1 + self.rate)


exchanges = st.lists(
    st.tuples(st.floats(0.0, 0.3), st.floats(0.0, 0.3), st.floats(0.0, 2.0)), min_size=1, max_size=12
)  # (delay out, delay back, pause before the next one), seconds


@given(
    offset=st.floats(-1e4, 1e4),
    ppm=st.floats(0, 100),
    sign=st.sampled_from([-1, 1]),
    start=st.floats(0, 1e5),
    plan=exchanges,
    later=st.floats(-5.0, 30.0),
)
def test_the_bound_holds_the_true_offset_and_local_time(offset, ppm, sign, start, plan, later):
    clock = DriftingClock(offset, sign * ppm * 1e-6)
    bound = ClockOffset(drift_ppm=100.0)
    t = F(start)
    for out, back, pause in plan:
        sent = float(t)
        answered = F(sent) + F(out)
        received = float(answered + F(back))
        remote = float(clock.remote(answered))  # the node's reading of its own clock, rounded
        # The reading is the float nearest the true remote time: the model's exact time is the
        # local time that float corresponds to, still inside [sent, received] unless rounding
        # pushes it out by an ulp; keep only exchanges where it does not (the rounding is the
        # node's, not the bound's).
        if not F(sent) <= clock.local(F(remote)) <= F(received):
            continue
        assert bound.add(ClockExchange(sent, remote, received))
        offset_at_anchor = clock.remote(F(bound.anchor_s)) - F(bound.anchor_s)
        assert F(bound.low_s) <= offset_at_anchor <= F(bound.high_s)
        t = F(received) + F(pause)
    if not bound.known:
        return
    # A sample stamped by the node ``later`` seconds after the last exchange came back.
    true_local = F(bound.anchor_s) + F(later)
    stamp = float(clock.remote(true_local))
    got = bound.to_local(stamp)
    assert abs(F(got.time_s) - clock.local(F(stamp))) <= F(got.bound_s)


def test_the_offset_at_the_anchor_is_inside_exactly():
    clock = DriftingClock(12.5, 80e-6)
    bound = ClockOffset(drift_ppm=100.0)
    for k in range(50):
        sent = 100.0 + 0.5 * k
        answered = F(sent) + F(0.0001 * (1 + k % 7))
        received = float(answered + F(0.0001 * (1 + k % 3)))
        assert bound.add(ClockExchange(sent, float(clock.remote(answered)), received))
        offset_now = clock.remote(F(bound.anchor_s)) - F(bound.anchor_s)
        assert F(bound.low_s) <= offset_now <= F(bound.high_s)
    assert bound.bound_s() < 0.0002  # the tightest exchanges won (round trips of 0.2 ms)


def test_more_exchanges_never_widen_it_and_a_fast_one_tightens_it():
    bound = ClockOffset(drift_ppm=0.0)
    bound.add(ClockExchange(10.0, 15.0, 10.2))
    wide = bound.bound_s()
    bound.add(ClockExchange(11.0, 16.0005, 11.001))
    assert bound.bound_s() < wide / 50
    bound.add(ClockExchange(12.0, 17.05, 12.1))  # slow, and no news
    assert bound.bound_s() <= 0.0005


def test_contradicting_exchanges_are_reported_not_merged():
    bound = ClockOffset(drift_ppm=10.0)
    assert bound.add(ClockExchange(10.0, 15.0, 10.001))
    before = (bound.low_s, bound.high_s, bound.anchor_s)
    # The node's clock jumped by a second: no offset fits both.
    assert not bound.add(ClockExchange(11.0, 17.0, 11.001))
    assert (bound.low_s, bound.high_s, bound.anchor_s) == before


def test_the_drift_widens_the_bound_with_time():
    bound = ClockOffset(drift_ppm=100.0)
    bound.add(ClockExchange(0.0, 5.0, 0.001))
    near = bound.to_local(5.0005).bound_s
    far = bound.to_local(5.0005 + 3600).bound_s
    assert far - near == pytest.approx(3600 * 100e-6, rel=1e-3)


def test_bad_exchanges_and_unknown_offsets_are_errors():
    with pytest.raises(ValueError, match="received after sent"):
        ClockExchange(1.0, 0.0, 0.5)
    with pytest.raises(ValueError, match="finite"):
        ClockExchange(float("nan"), 0.0, 0.5)
    with pytest.raises(ValueError, match="unknown"):
        ClockOffset().to_local(1.0)
    bound = ClockOffset()
    bound.add(ClockExchange(2.0, 0.0, 2.1))
    with pytest.raises(ValueError, match="before the last one"):
        bound.add(ClockExchange(1.0, 0.0, 1.1))
