"""Reading learning curves: the points before a seed's first finished episode."""

from __future__ import annotations

import numpy as np
import pytest

from spacemarl.pipeline.curves import backfill_unfinished


def test_points_before_the_first_finished_episode_take_its_value() -> None:
    # seed 0: nothing finished in blocks 0-1 (the curve's 0 there measured nothing), 7 from
    # block 2 on; a later empty block (4) keeps what learning_curves gave it (the last value).
    # seed 1: measured from the start, unchanged. seed 2: never finished, its zeros stay.
    values = [[0.0, 0.0, 7.0, 9.0, 9.0], [3.0, 4.0, 5.0, 6.0, 7.0], [0.0] * 5]
    finished = [[0, 0, 2, 1, 0], [1, 1, 1, 1, 1], [0] * 5]
    out = backfill_unfinished(values, finished)
    np.testing.assert_array_equal(
        out, [[7.0, 7.0, 7.0, 9.0, 9.0], [3.0, 4.0, 5.0, 6.0, 7.0], [0.0] * 5]
    )
    assert out.dtype == np.float64
    assert values[0][0] == 0.0  # the input is not changed


def test_shapes_must_agree() -> None:
    with pytest.raises(ValueError, match="same"):
        backfill_unfinished([[1.0, 2.0]], [[1, 1, 1]])
