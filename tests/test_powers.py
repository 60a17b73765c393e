import math

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from nftsm.dynamics.powers import sig_power

odd_ratios = st.tuples(st.sampled_from([1, 3, 5, 7, 9, 11]), st.sampled_from([1, 3, 5, 7, 9, 11]))


@given(x=st.floats(min_value=-1e6, max_value=1e6, allow_nan=False), ratio=odd_ratios)
def test_odd_power_is_odd_and_finite(x, ratio):
    a = ratio[0] / ratio[1]
    y = sig_power(x, a)
    assert math.isfinite(y)
    assert sig_power(-x, a) == -y
    assert math.copysign(1.0, y) == math.copysign(1.0, x) or y == 0.0


@given(x=st.floats(min_value=1e-6, max_value=1e6), ratio=odd_ratios)
def test_odd_power_matches_real_root(x, ratio):
    # the real odd root: (-x)^(g/h) = -(x^g)^(1/h); for h = 3 numpy's cbrt is an independent reference
    g, h = ratio
    assert math.isclose(sig_power(-x, g / h), -((x**g) ** (1.0 / h)), rel_tol=1e-12)
    if h == 3:
        assert math.isclose(sig_power(-x, g / 3), float(np.cbrt(-x)) ** g, rel_tol=1e-12)


def test_plain_power_would_be_nan_but_sig_power_is_not():
    with np.errstate(invalid="ignore"):
        assert math.isnan(float(np.float64(-0.5) ** (1 / 3)))
    assert sig_power(-0.5, 1 / 3) < 0


def test_zero_and_nan():
    assert sig_power(0.0, 5 / 7) == 0.0
    assert math.isnan(sig_power(math.nan, 5 / 7))
