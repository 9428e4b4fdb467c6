"""SampleClock: which communication steps start on a sample instant, which pass one."""

import pytest

from fmus.runtime.sampling import SampleClock


@pytest.mark.parametrize("step", [0.001, 0.002, 0.005, 0.01])
def test_every_divisor_of_the_period_meets_each_instant_once(step):
    clock = SampleClock(0.01, offset=step)
    n = round(0.1 / step)
    hits = [round(k * step, 9) for k in range(n) if clock.is_instant(k * step, step)]
    assert hits == [round(step + 0.01 * j, 9) for j in range(10) if step + 0.01 * j < 0.1 - 1e-12]


def test_times_from_a_nanosecond_clock_are_on_the_instants():
    clock = SampleClock(0.01)
    assert clock.is_instant(30_000_000 / 1e9, 0.001) and not clock.is_instant(31_000_000 / 1e9, 0.001)


def test_a_step_over_an_instant_is_refused():
    clock = SampleClock(0.01, offset=0.001)
    with pytest.raises(ValueError, match=r"from t = 0\.0095 s passes the sample instant 0\.011 s"):
        clock.is_instant(0.0095, 0.002)
    assert not clock.is_instant(0.0, 0.001)  # before the first instant


@pytest.mark.parametrize("t", [0.0, 0.02])
def test_a_step_longer_than_the_period_is_refused_on_an_instant_too(t):
    with pytest.raises(ValueError, match=rf"the communication step 0\.02 s from t = {t:g} s passes"):
        SampleClock(0.01).is_instant(t, 0.02)
    assert SampleClock(0.01).is_instant(t, 0.01)  # a step of exactly the period ends on the next instant


@pytest.mark.parametrize("period, offset, words", [(0.0, 0.0, "sample_period = 0.0 must be"),
                                                   (0.01, -0.001, "offset -0.001 must be")])
def test_bad_timing_is_refused(period, offset, words):
    with pytest.raises(ValueError, match=words):
        SampleClock(period, offset)
