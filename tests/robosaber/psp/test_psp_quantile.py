import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from robosaber.errors import InputError
from robosaber.psp.quantile import QuantileNormaliser, normal_cdf, normal_ppf, quantile_normalise


def test_normal_functions_known_values():
    assert normal_ppf(np.array([0.5]))[0] == pytest.approx(0.0, abs=1e-12)
    assert normal_ppf(np.array([0.975]))[0] == pytest.approx(1.959964, abs=1e-5)
    assert normal_cdf(np.array([1.0]))[0] == pytest.approx(0.841345, abs=1e-6)


def test_skewed_scores_become_standard_normal():
    rng = np.random.default_rng(0)
    scores = 1.0 - rng.exponential(0.05, 5000)  # heavy left skew, like real plays
    z = quantile_normalise(scores)
    assert abs(z.mean()) < 1e-9
    assert z.std() == pytest.approx(1.0, abs=0.01)
    skew = np.mean(((z - z.mean()) / z.std()) ** 3)
    assert abs(skew) < 0.01


def test_ties_share_their_average_rank():
    z = quantile_normalise(np.array([3.0, 1.0, 1.0, 2.0]))
    # ranks 4, 1.5, 1.5, 3 of n=4 -> p = 0.875, 0.25, 0.25, 0.625
    np.testing.assert_allclose(z, normal_ppf(np.array([0.875, 0.25, 0.25, 0.625])))
    assert z[1] == z[2]


@settings(max_examples=50, deadline=None)
@given(st.lists(st.floats(-1e6, 1e6, allow_nan=False), min_size=1, max_size=60))
def test_monotone_and_inverse(values):
    x = np.asarray(values)
    z = quantile_normalise(x)
    order = np.argsort(x, kind="stable")
    assert np.all(np.diff(z[order]) >= 0)  # monotone non-decreasing
    assert np.all(np.diff(z[order])[np.diff(x[order]) > 0] > 0)  # strictly where scores differ
    norm = QuantileNormaliser.fit(x)
    np.testing.assert_allclose(norm.transform(x), z)
    np.testing.assert_allclose(norm.inverse(z), x, rtol=1e-9, atol=1e-6)


def test_new_scores_interpolate_and_clip_to_reference():
    norm = QuantileNormaliser.fit(np.array([0.0, 1.0, 2.0, 3.0]))
    z = norm.transform(np.array([-5.0, 0.0, 1.5, 3.0, 9.0]))
    assert z[0] == z[1] and z[3] == z[4]  # outside the reference -> extreme quantiles
    assert z[1] < z[2] < z[3]
    assert z[2] == pytest.approx(0.0, abs=1e-12)  # midway between the 2nd and 3rd of four
    assert norm.inverse(np.array([0.0]))[0] == pytest.approx(1.5)
    # z beyond the extremes maps to the reference's range ends
    np.testing.assert_allclose(norm.inverse(np.array([-10.0, 10.0])), [0.0, 3.0])


@pytest.mark.parametrize("bad", [np.array([]), np.array([1.0, np.nan]), np.ones((2, 2))])
def test_bad_scores_raise_input_error(bad):
    with pytest.raises(InputError):
        quantile_normalise(bad)
