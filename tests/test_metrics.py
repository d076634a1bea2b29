"""locojump.metrics' paired comparison: the bootstrap interval of a relative change in mean, checked against
cases with a known answer and for its coverage on samples with a known population ratio."""

import numpy as np
import pytest

from locojump.metrics import paired_change


def test_identical_and_proportional_values_have_exact_changes_and_zero_width_intervals():
    base = np.random.default_rng(1).uniform(1e-4, 2e-3, 60)
    same = paired_change(base, base)
    assert same["change"] == 0.0 and same["ci95_low"] == same["ci95_high"] == 0.0 and same["better"] == 0.0
    scaled = paired_change(base, 0.8 * base)                 # every resample has the same ratio
    for key in ("change", "ci95_low", "ci95_high"):
        assert scaled[key] == pytest.approx(-0.2, abs=1e-12)
    assert scaled["better"] == 1.0 and scaled["references"] == 60


def test_the_interval_covers_the_population_change_about_95_percent_of_the_time():
    """Candidate = baseline x lognormal noise of mean 0.75: the population change of the means is -25 %.
    Over 200 evaluations of 100 references the 95 % interval must contain it 88-99 % of the time."""
    rng = np.random.default_rng(7)
    sigma = 0.5
    truth = 0.75 - 1.0                                       # E[b] / E[a] - 1, a and noise independent
    covered = 0
    for k in range(200):
        base = rng.lognormal(np.log(7e-4), 0.8, 100)
        noise = 0.75 * rng.lognormal(-sigma ** 2 / 2, sigma, 100)    # mean exactly 0.75
        r = paired_change(base, base * noise, resamples=1000, seed=k)
        assert r["ci95_low"] <= r["change"] <= r["ci95_high"]
        covered += r["ci95_low"] <= truth <= r["ci95_high"]
    assert 0.88 <= covered / 200 <= 0.99


def test_unpaired_or_empty_values_are_refused():
    with pytest.raises(ValueError, match="equal, non-empty"):
        paired_change([1.0, 2.0], [1.0])
    with pytest.raises(ValueError, match="equal, non-empty"):
        paired_change([], [])
