"""Issue acceptance: on 10 occluded mug scenes ATAP's views expose more of the GT affordance than
the same number of random feasible views (slow: ~3 min; run with `make test-slow`)."""

import pytest

from atap.eval.active_vs_random import compare_visibility


@pytest.mark.slow
def test_atap_views_beat_random_views_on_occluded_mugs():
    res = compare_visibility(range(0, 300), max_scenes=10, progress=None)
    assert len(res["rows"]) == 10
    assert res["atap_mean"] > res["random_mean"]
