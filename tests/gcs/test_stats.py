"""summarise: mean and Student-t 95 % half-width, worked by hand."""

from __future__ import annotations

import math

import pytest

from gcs.results import summarise, t_quantile_975


def test_four_seeds_hand_worked() -> None:
    # mean 2.5; s^2 = (2.25 + 0.25 + 0.25 + 2.25) / 3 = 5/3; t(0.975, 3) = 3.182;
    # ci95 = 3.182 * sqrt(5/3) / sqrt(4) = 3.182 * 1.2909944 / 2 = 2.0539721
    s = summarise([1.0, 2.0, 3.0, 4.0])
    assert s["mean"] == pytest.approx(2.5)
    assert s["ci95"] == pytest.approx(2.0539721, abs=1e-6)
    assert s["per_seed"] == [1.0, 2.0, 3.0, 4.0]


def test_two_seeds_use_the_df1_quantile() -> None:
    # s = sqrt(2) for (0, 2); ci95 = 12.706 * sqrt(2) / sqrt(2) = 12.706.
    assert summarise([0.0, 2.0])["ci95"] == pytest.approx(12.706)


def test_one_seed_has_zero_interval() -> None:
    s = summarise([42.0])
    assert s == {"mean": 42.0, "ci95": 0.0, "per_seed": [42.0]}


def test_nan_kept_per_seed_but_left_out_of_mean_and_interval() -> None:
    s = summarise([1.0, math.nan, 3.0])
    assert s["mean"] == pytest.approx(2.0)
    assert s["ci95"] == pytest.approx(12.706 * math.sqrt(2.0) / math.sqrt(2.0))
    assert math.isnan(s["per_seed"][1])
    empty = summarise([])
    assert math.isnan(empty["mean"]) and math.isnan(empty["ci95"]) and empty["per_seed"] == []


def test_t_table_then_normal() -> None:
    assert t_quantile_975(1) == 12.706
    assert t_quantile_975(10) == 2.228
    assert t_quantile_975(30) == 2.042
    assert t_quantile_975(31) == 1.96
    assert t_quantile_975(1000) == 1.96
    with pytest.raises(ValueError):
        t_quantile_975(0)


def test_many_seeds_use_1_96() -> None:
    values = [float(k % 2) for k in range(40)]  # 20 zeros, 20 ones: s^2 = 10 / 39
    expected = 1.96 * math.sqrt(10.0 / 39.0) / math.sqrt(40.0)
    assert summarise(values)["ci95"] == pytest.approx(expected)
