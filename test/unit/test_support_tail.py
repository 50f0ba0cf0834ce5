"""The binomial tail of the a-contrario support test against scipy.stats."""
import math

import numpy as np
import pytest
import scipy.stats

from relpose_ros.robust.support import log_binomial_tail


@pytest.mark.parametrize("n", [1, 3, 10, 95, 500, 2000, 10000])
@pytest.mark.parametrize("p", [0.0, 1e-9, 1e-3, 0.05, 0.5, 0.999, 1.0])
def test_tail_matches_scipy(n, p):
    for k in sorted({0, 1, 2, n // 10, n // 3, n // 2, n - 1, n, n + 1}):
        ref = scipy.stats.binom.logsf(k - 1, n, p)
        got = log_binomial_tail(k, n, p)
        if np.isfinite(ref):
            assert got == pytest.approx(ref, rel=1e-6, abs=1e-9), (k, n, p)
        else:  # scipy underflows to -inf where the log-sum-exp still resolves the tail
            assert got == ref or got < -700.0, (k, n, p)


def test_tail_far_below_double_range():
    # P[Bin(2000, 0.01) >= 1900] ~ 10^-3600: finite in log space and decreasing in k
    a, b = log_binomial_tail(1900, 2000, 0.01), log_binomial_tail(1950, 2000, 0.01)
    assert -1e4 < b < a < -7000.0
    assert math.isfinite(a)
