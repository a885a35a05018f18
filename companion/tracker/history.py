"""The bounded history of (x, y) samples the monitor relearns from (the paper's X_*, Y_*)."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

Array = npt.NDArray[np.float64]


class History:
    """A ring of the last `window` samples; `arrays()` gives them oldest first."""

    def __init__(self, window: int, n_in: int, n_out: int) -> None:
        self.window = window
        self._x = np.empty((window, n_in))
        self._y = np.empty((window, n_out))
        self._step = np.empty(window, dtype=np.intp)  # the step k each sample was taken at
        self._next = 0  # slot the next sample goes to
        self.count = 0  # samples ever appended

    def __len__(self) -> int:
        return min(self.count, self.window)

    def append(self, x: Array, y: Array, step: int) -> None:
        self._x[self._next] = x
        self._y[self._next] = y
        self._step[self._next] = step
        self._next = (self._next + 1) % self.window
        self.count += 1

    def arrays(self) -> tuple[Array, Array, npt.NDArray[np.intp]]:
        """x, y and the steps, copied (safe to hand to the relearn process: the executor pickles the job
        later, from its own thread, while the history goes on filling), oldest first."""
        if self.count <= self.window:
            n = self.count
            return self._x[:n].copy(), self._y[:n].copy(), self._step[:n].copy()
        order = np.r_[self._next:self.window, 0:self._next]
        return self._x[order], self._y[order], self._step[order]

    def first(self, k: int) -> tuple[Array, Array, npt.NDArray[np.intp]]:
        """The first k samples of the flight (the in-flight adaptation set); needs count <= window."""
        return self._x[:k].copy(), self._y[:k].copy(), self._step[:k].copy()
