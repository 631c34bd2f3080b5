"""The plan cache shared by ILQGPolicy and MPCPolicy is least-recently-used, not first-in-first-out."""

import pytest

from wam_ofc_gym.policies.plan_cache import PlanCache


def test_reading_an_entry_keeps_it():
    c = PlanCache(2)
    c.put("a", 1)
    c.put("b", 2)
    assert c.get("a") == 1  # "a" is now the most recently used
    c.put("c", 3)
    assert "b" not in c and c.get("a") == 1 and c.get("c") == 3 and len(c) == 2
    assert [k for k, _ in c.items()] == ["a", "c"]


def test_a_miss_is_none_and_bad_sizes_are_refused():
    assert PlanCache(1).get("x") is None
    for bad in (0, -1, 1.5, True):
        with pytest.raises(ValueError, match="cache_size"):
            PlanCache(bad)
