"""A growable NumPy array: rows appended at the end, dropped from the front, viewed in O(1).

For state that grows a frame at a time and is read as a whole array: a detector's recent frames
(dropped from the front as they fall out of its windows), a live run's frame times. A Python list
of numbers costs 30-40 bytes an element and ``np.asarray(list)`` costs O(N) at every read; here an
element costs its dtype's size and :attr:`GrowableRows.view` is a slice.
"""

from __future__ import annotations

from typing import Any

import numpy as np


class GrowableRows:
    """Rows of one shape and dtype, appended at the end and dropped from the front (a deque).

    Parameters
    ----------
    shape : tuple of int
        Shape of one row: ``()`` for a column of scalars, ``(D,)`` for vectors.
    dtype : type
        NumPy dtype of the values.
    fill : float, default 0
        Value of the unused capacity (NaN for columns whose absent values must stay visible).
    """

    def __init__(self, shape: tuple[int, ...], dtype: type, fill: float = 0) -> None:
        self._a: np.ndarray = np.full((64, *shape), fill, dtype=dtype)
        self._fill = fill
        self._lo = self._hi = 0

    def __len__(self) -> int:
        return self._hi - self._lo

    def __getitem__(self, i: int) -> Any:
        """Row ``i`` of :attr:`view` (negative counts from the end)."""
        return self.view[i]

    @property
    def view(self) -> np.ndarray:
        """The rows held, oldest first: ``(len(self), *shape)``, a view.

        Appending never changes the values a view shows; :meth:`drop` followed by appends may
        move the rows within the buffer, so take a new view after dropping.
        """
        return self._a[self._lo : self._hi]

    def append(self, row: object) -> None:
        """Add one row at the end (amortised O(1): the capacity doubles when full)."""
        if self._hi == self._a.shape[0]:
            held = self._hi - self._lo
            if held > self._a.shape[0] // 2:  # more than half full: grow
                grown = np.full((2 * self._a.shape[0], *self._a.shape[1:]), self._fill,
                                dtype=self._a.dtype)
                grown[:held] = self._a[self._lo : self._hi]
                self._a = grown
            else:  # mostly dropped rows: move the rest to the front
                self._a[:held] = self._a[self._lo : self._hi]
                self._a[held:] = self._fill
            self._lo, self._hi = 0, held
        self._a[self._hi] = row
        self._hi += 1

    def drop(self, n: int) -> None:
        """Forget the ``n`` oldest rows."""
        self._lo += min(max(n, 0), len(self))
