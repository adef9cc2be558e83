"""Input checks shared by the public functions: every error names the offending field."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
IntArray = NDArray[np.int64]

# The domain of the inputs: far beyond anything physical, and small enough that squared
# distances, energies (m v^2) and field reaches (D v^E) stay finite in float64. Beyond them
# the formulas overflow to inf and then to NaN; a ValueError says so instead.
MAX_COORDINATE = 1.0e7
"""Largest |x| or |y| (m): 10,000 km, beyond any road network."""
MAX_SPEED = 1.0e4
"""Largest speed (m/s), about 30 times the speed of sound."""
MAX_SIZE = 1.0e4
"""Largest footprint length or width (m)."""
MAX_MASS = 1.0e8
"""Largest mass (kg), a hundred thousand tonnes."""


def finite_array(name: str, value: ArrayLike, copy: bool = False) -> FloatArray:
    """`value` as a float64 array (a copy if `copy`); raises ValueError naming `name` if NaN/inf."""
    try:
        array = np.array(value, dtype=np.float64) if copy else np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as error:
        raise ValueError(f"{name} must be numeric: {error}") from None
    if not np.isfinite(array).all():
        bad = np.flatnonzero(~np.isfinite(array))
        raise ValueError(
            f"{name} must be finite; {bad.size} NaN or infinite entries, first at flat index "
            f"{bad[0]} ({array.flat[bad[0]]})"
        )
    return array


def require(name: str, array: FloatArray, ok: BoolArray, what: str) -> None:
    """Raise ValueError naming `name` where `ok` is False: `what` says what was required."""
    if not ok.all():
        first = int(np.flatnonzero(~ok)[0])
        raise ValueError(f"{name} must be {what}; got {array.flat[first]} at flat index {first}")


def at_most(name: str, array: FloatArray, limit: float, unit: str) -> None:
    """Raise ValueError naming `name` where |array| exceeds `limit` (see the MAX_ constants)."""
    require(name, array, np.abs(array) <= limit, f"at most {limit:g} {unit} in magnitude")


def broadcast(names: tuple[str, ...], *arrays: FloatArray) -> tuple[FloatArray, ...]:
    """Read-only views of `arrays` broadcast to one shape; ValueError listing the shapes if not."""
    try:
        shape = np.broadcast_shapes(*(a.shape for a in arrays))
    except ValueError:
        shapes = ", ".join(f"{n} {a.shape}" for n, a in zip(names, arrays, strict=True))
        raise ValueError(f"shapes do not broadcast: {shapes}") from None
    return tuple(np.broadcast_to(a, shape) for a in arrays)
