"""The lazy-agent measure (``analysis.lazy``) on hand-worked info arrays."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from spacemarl.analysis.lazy import lazy_measure, lazy_measure_of


def info(**fields: object) -> SimpleNamespace:
    """An episode info with the EOS field names: one lazy satellite (index 2)."""
    base = {
        "captured": [6, 3, 0],
        "downlinked": [0, 8, 0],
        "transferred": [5, 0, 1],
        "relayed_downlinked": [0, 4, 0],
        "stored_sum": [50, 0, 100],
        "length": 10,
    }
    return SimpleNamespace(**{**base, **fields})


def test_shares_fill_and_useful_transfers_by_hand() -> None:
    m = lazy_measure_of(info(), memory_capacity=10)
    np.testing.assert_allclose(m.capture_share, [6 / 9, 3 / 9, 0.0])
    np.testing.assert_allclose(m.downlink_share, [0.0, 1.0, 0.0])
    # 50 units over 10 steps of 10 units: half full; 100: full all the time
    np.testing.assert_allclose(m.memory_fill, [0.5, 0.0, 1.0])
    assert float(m.transfers) == 6.0
    assert float(m.useful_transfers) == 4.0
    assert float(m.useful_fraction) == pytest.approx(4 / 6)
    assert float(m.min_capture_share) == 0.0
    assert m.lazy(0.2).tolist() == [False, False, True]


def test_leading_axes_are_kept_and_empty_teams_give_zeros() -> None:
    one = info()
    idle = info(
        captured=[0, 0, 0],
        downlinked=[0, 0, 0],
        transferred=[0, 0, 0],
        relayed_downlinked=[0, 0, 0],
        stored_sum=[0, 0, 0],
        length=0,
    )
    stacked = {
        name: np.stack([np.asarray(getattr(one, name)), np.asarray(getattr(idle, name))])
        for name in vars(one)
    }
    m = lazy_measure_of(SimpleNamespace(**stacked), memory_capacity=10)
    assert m.capture_share.shape == (2, 3)
    np.testing.assert_allclose(m.capture_share[0], lazy_measure_of(one, 10).capture_share)
    np.testing.assert_array_equal(m.capture_share[1], [0.0, 0.0, 0.0])
    np.testing.assert_array_equal(m.memory_fill[1], [0.0, 0.0, 0.0])
    assert m.useful_fraction.tolist() == pytest.approx([4 / 6, 0.0])


def test_bad_input_is_named() -> None:
    with pytest.raises(ValueError, match="lacks \\['stored_sum'\\]"):
        bad = info()
        del bad.stored_sum
        lazy_measure_of(bad, 10)
    with pytest.raises(ValueError, match="downlinked has shape"):
        lazy_measure([1, 2], [1, 2, 3], [0, 0], [0, 0], [0, 0], 1, 10)
    with pytest.raises(ValueError, match="relayed_downlinked exceeds"):
        lazy_measure([1, 2], [1, 2], [0, 5], [0, 3], [0, 0], 1, 10)
    with pytest.raises(ValueError, match="memory_capacity = 0"):
        lazy_measure([1, 2], [1, 2], [0, 0], [0, 0], [0, 0], 1, 0)
    with pytest.raises(ValueError, match="length has shape"):
        lazy_measure([1, 2], [1, 2], [0, 0], [0, 0], [0, 0], [1, 2], 10)
    with pytest.raises(ValueError, match="share_floor"):
        lazy_measure_of(info(), 10).lazy(1.5)
