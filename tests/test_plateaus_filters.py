"""The plateau detector's vectorised running filters equal scipy.ndimage's, value for value.

rptcal.plateaus computes the running median of 5 (Hampel filter) and the running range (max − min)
by min/max passes over shifted views instead of ndimage's per-sample loops (issue 4); both are
order statistics of the same windows, so the results must be identical, not just close.
"""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from numpy.testing import assert_array_equal
from scipy import ndimage

from rptcal.plateaus import _running_median5, _running_range, despike

# small integers give many ties (quantised signals); any finite float otherwise
_values = st.one_of(st.integers(-3, 3).map(float),
                    st.floats(allow_nan=False, allow_infinity=False, width=64))
_arrays = hnp.arrays(np.float64, st.integers(1, 40), elements=_values)


@settings(max_examples=300, deadline=None)
@given(x=_arrays)
def test_running_median5_is_ndimage_median_filter(x):
    assert_array_equal(_running_median5(x), ndimage.median_filter(x, size=5, mode="nearest"))


@settings(max_examples=300, deadline=None)
@given(x=_arrays, w=st.integers(1, 12))
def test_running_range_is_ndimage_max_minus_min(x, w):
    with np.errstate(over="ignore", invalid="ignore"):  # huge floats: inf − inf, as ndimage's
        ref = (ndimage.maximum_filter1d(x, size=w, mode="nearest")
               - ndimage.minimum_filter1d(x, size=w, mode="nearest"))
        got = _running_range(x, w)
    assert_array_equal(got, ref)


def test_non_finite_input_goes_to_ndimage():
    x = np.array([1.0, np.nan, 3.0, np.inf, 2.0, 2.0, 1.0])
    assert_array_equal(_running_median5(x), ndimage.median_filter(x, size=5, mode="nearest"))
    ref = (ndimage.maximum_filter1d(x, size=3, mode="nearest")
           - ndimage.minimum_filter1d(x, size=3, mode="nearest"))
    with np.errstate(invalid="ignore"):
        assert_array_equal(_running_range(x, 3), ref)


def test_despike_replaces_only_the_spike():
    x = np.r_[np.full(20, 2.0), 50.0, np.full(20, 2.0)]  # one outlier among constant samples
    clean = despike(x, floor=0.1)
    assert clean[20] == 2.0 and np.count_nonzero(clean != x) == 1
