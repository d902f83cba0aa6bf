"""The contract every per-cell driver sensor model meets (used by fusion and the conformance tests)."""

from __future__ import annotations

from typing import Protocol

import numpy as np
from numpy.typing import NDArray

__all__ = ["CellSensorModel"]


class CellSensorModel(Protocol):
    """p(action | m_i) for every cell i and both cell states."""

    n_actions_: int
    n_cells_: int

    def log_likelihood(self) -> NDArray[np.float64]:
        """log p(a | m_i = s), shape (2, n_cells, n_actions): [s = free, s = occupied]."""
        ...

    def log_likelihood_ratio(self, actions: NDArray[np.int64]) -> NDArray[np.float64]:
        """log p(a_t | m_i = 1) - log p(a_t | m_i = 0), shape (len(actions), n_cells)."""
        ...
