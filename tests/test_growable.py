"""GrowableRows: a NumPy deque of rows, viewed in O(1)."""

from __future__ import annotations

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from topolog.growable import GrowableRows


@given(st.lists(st.one_of(st.integers(0, 10**12), st.integers(-3, 40).map(lambda n: -n - 1)),
                max_size=400))
def test_growable_rows_hold_what_a_list_holds(steps: list[int]) -> None:
    """Non-negative steps append a row, negative ones drop ``-step - 1`` rows from the front."""
    rows = GrowableRows((2,), np.int64)
    model: list[list[int]] = []
    for step in steps:
        if step >= 0:
            before = rows.view.copy()
            shown = rows.view
            rows.append([step, -step])
            model.append([step, -step])
            assert np.array_equal(shown, before), "appending changed a view taken before"
        else:
            rows.drop(-step - 1)
            del model[: -step - 1]
        assert len(rows) == len(model)
        assert rows.view.shape == (len(model), 2)
        assert rows.view.tolist() == model
    if model:
        assert rows[-1].tolist() == model[-1] and rows[0].tolist() == model[0]


def test_a_column_of_scalars_appends_and_drops() -> None:
    column = GrowableRows((), np.float64, np.nan)
    for i in range(100):
        column.append(i)
    assert column.view.dtype == np.float64 and column.view.tolist() == list(range(100))
    column.drop(98)
    assert column.view.tolist() == [98.0, 99.0]
