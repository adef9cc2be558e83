"""Input checks shared by the public functions: every error names the offending field."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
IntArray = NDArray[np.int64]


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


def broadcast(names: tuple[str, ...], *arrays: FloatArray) -> tuple[FloatArray, ...]:
    """Read-only views of `arrays` broadcast to one shape; ValueError listing the shapes if not."""
    try:
        shape = np.broadcast_shapes(*(a.shape for a in arrays))
    except ValueError:
        shapes = ", ".join(f"{n} {a.shape}" for n, a in zip(names, arrays, strict=True))
        raise ValueError(f"shapes do not broadcast: {shapes}") from None
    return tuple(np.broadcast_to(a, shape) for a in arrays)
