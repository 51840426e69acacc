"""The solver's store of the regions found so far: growable flat arrays, no per-region objects.

A region costs its numbers and nothing else (about 2.5 kB on the CDC problem 35, 8 parameters,
8 variables, 17 facets on average, against 6 kB as lists of small arrays), and the finished
:class:`~mpt.partition.Partition` takes the arrays trimmed in place instead of concatenating copies,
so the peak memory of a solve is that of its partition plus the explored-set map.
"""

from __future__ import annotations

import numpy as np

GROWTH = 1.5
"""Capacity factor of a :class:`GrowableArray` when it is full (amortised O(1) appends)."""


class GrowableArray:
    """A contiguous array of fixed-shape items with amortised appends.

    Parameters
    ----------
    item_shape : tuple of int
        Shape of one item (``()`` for scalars).
    dtype : numpy dtype
    capacity : int, optional
        Initial number of items.
    """

    def __init__(self, item_shape: tuple[int, ...], dtype, capacity: int = 1024) -> None:
        self._data = np.empty((max(int(capacity), 1), *item_shape), dtype=dtype)
        self.size = 0

    def __len__(self) -> int:
        return self.size

    def _reserve(self, extra: int) -> None:
        need = self.size + extra
        if need > self._data.shape[0]:
            capacity = max(need, int(GROWTH * self._data.shape[0]) + 1)
            grown = np.empty((capacity, *self._data.shape[1:]), dtype=self._data.dtype)
            grown[: self.size] = self._data[: self.size]
            self._data = grown

    def append(self, item) -> None:
        """Append one item."""
        self._reserve(1)
        self._data[self.size] = item
        self.size += 1

    def extend(self, items: np.ndarray) -> None:
        """Append the items ``items[0], items[1], ...``."""
        k = len(items)
        self._reserve(k)
        self._data[self.size : self.size + k] = items
        self.size += k

    @property
    def view(self) -> np.ndarray:
        """The items so far (a view: valid until the next append)."""
        return self._data[: self.size]

    def finish(self) -> np.ndarray:
        """The items as an array of their own length (trimmed in place where possible); the store is spent."""
        data = self._data
        self._data = np.empty((0, *data.shape[1:]), dtype=data.dtype)
        if data.shape[0] != self.size:
            try:
                data.resize((self.size, *data.shape[1:]), refcheck=False)
            except ValueError:  # not owning its memory: copy
                data = data[: self.size].copy()
        self.size = 0
        return data


class RegionStore:
    """The full-dimensional regions of a solve, in discovery order (normalised coordinates).

    Parameters
    ----------
    n : int
        Free parameters.
    n_z : int
        Decision variables.
    """

    def __init__(self, n: int, n_z: int) -> None:
        self.n, self.n_z = n, n_z
        self.masks: list[int] = []
        self.row_offsets = GrowableArray((), np.int64)
        self.row_offsets.append(0)
        self.active_offsets = GrowableArray((), np.int64)
        self.active_offsets.append(0)
        self.A = GrowableArray((n,), np.float64, 16384)
        self.b = GrowableArray((), np.float64, 16384)
        self.facet_ids = GrowableArray((), np.int32, 16384)
        self.active = GrowableArray((), np.int32, 4096)
        self.lambdas = GrowableArray((n + 1,), np.float64, 4096)
        self.lambda_centres = GrowableArray((), np.float64, 4096)
        self.centres = GrowableArray((n,), np.float64)
        self.radii = GrowableArray((), np.float64)
        self.laws = GrowableArray((n_z, n + 1), np.float64)

    def __len__(self) -> int:
        return len(self.masks)

    def append(self, mask: int, active: tuple[int, ...], centre: np.ndarray, radius: float, rows: np.ndarray,
               row_ids: np.ndarray, lambdas: np.ndarray, lambda_centres: np.ndarray, law: np.ndarray) -> None:  # fmt: skip
        """Store one region: half-spaces ``rows`` ``(q, n + 1)`` as ``[a, b]`` with their ``row_ids``."""
        self.masks.append(mask)
        self.A.extend(rows[:, :-1])
        self.b.extend(rows[:, -1])
        self.facet_ids.extend(row_ids)
        self.row_offsets.append(len(self.b))
        self.active.extend(np.asarray(active, dtype=np.int32))
        self.lambdas.extend(lambdas)
        self.lambda_centres.extend(lambda_centres)
        self.active_offsets.append(len(self.active))
        self.centres.append(centre)
        self.radii.append(radius)
        self.laws.append(law)

    def span(self, r: int) -> tuple[int, int]:
        """Rows ``lo:hi`` of region ``r`` in :attr:`A`, :attr:`b`, :attr:`facet_ids`."""
        offsets = self.row_offsets.view
        return int(offsets[r]), int(offsets[r + 1])

    def halfspaces(self, r: int) -> tuple[np.ndarray, np.ndarray]:
        """Region ``r``'s half-spaces ``A x <= b`` (views)."""
        lo, hi = self.span(r)
        return self.A.view[lo:hi], self.b.view[lo:hi]

    def row_ids(self, r: int) -> np.ndarray:
        lo, hi = self.span(r)
        return self.facet_ids.view[lo:hi]

    def active_set(self, r: int) -> tuple[int, ...]:
        offsets = self.active_offsets.view
        return tuple(int(i) for i in self.active.view[offsets[r] : offsets[r + 1]])

    def centre(self, r: int) -> np.ndarray:
        return self.centres.view[r]

    def contains(self, r: int, point: np.ndarray, tol: float) -> bool:
        """Whether region ``r`` holds ``point`` within ``tol``."""
        A, b = self.halfspaces(r)
        return bool(np.all(A @ point <= b + tol))

    def finish(self) -> dict[str, np.ndarray]:
        """The stored arrays under the :class:`~mpt.partition.Partition` field names; the store is spent."""
        N, n, n_z = len(self), self.n, self.n_z
        self.masks = []
        return {
            "active_offsets": self.active_offsets.finish(),
            "active_indices": self.active.finish(),
            "row_offsets": self.row_offsets.finish(),
            "A_unit": self.A.finish().reshape(-1, n),
            "b_unit": self.b.finish(),
            "facet_ids": self.facet_ids.finish(),
            "centres_unit": self.centres.finish().reshape(N, n),
            "radii": self.radii.finish(),
            "laws_unit": self.laws.finish().reshape(N, n_z, n + 1),
            "lambdas_unit": self.lambdas.finish().reshape(-1, n + 1),
            "lambda_centres": self.lambda_centres.finish(),
        }
