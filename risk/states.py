"""The vehicle state container that the pairwise risk and the geometry helpers take."""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np
from numpy.typing import ArrayLike

from risk._checks import (
    MAX_COORDINATE,
    MAX_MASS,
    MAX_SIZE,
    MAX_SPEED,
    FloatArray,
    at_most,
    broadcast,
    finite_array,
    require,
)


@dataclass(frozen=True, init=False)
class VehicleStates:
    """Footprint and motion of vehicles, as float64 arrays of one common shape.

    All fields broadcast against each other on construction (e.g. `length` of shape `(N, 1)`
    against `x` of shape `(N, T)`) and are stored broadcast, read-only. World frame: metres,
    heading in radians (0 = +x, counter-clockwise), yaw rate positive counter-clockwise.

    Attributes:
        x: footprint centre x (m).
        y: footprint centre y (m).
        heading: heading (rad), 0 = +x, counter-clockwise.
        speed: absolute speed (m/s), >= 0.
        yaw_rate: yaw rate (rad/s), positive = turning left.
        length: footprint length along the heading (m), > 0.
        width: footprint width across the heading (m), > 0.
        mass: mass (kg), > 0; see `risk.mass_of_vclass`.

    Raises:
        ValueError: a field is NaN or infinite, out of range (the `MAX_` limits of
            `risk._checks` included: beyond them the risk overflows), or the shapes do not
            broadcast; the message names the field.
    """

    x: FloatArray
    y: FloatArray
    heading: FloatArray
    speed: FloatArray
    yaw_rate: FloatArray
    length: FloatArray
    width: FloatArray
    mass: FloatArray

    def __init__(
        self,
        x: ArrayLike,
        y: ArrayLike,
        heading: ArrayLike,
        speed: ArrayLike,
        yaw_rate: ArrayLike,
        length: ArrayLike,
        width: ArrayLike,
        mass: ArrayLike,
    ) -> None:
        names = tuple(f.name for f in fields(VehicleStates))
        values = (x, y, heading, speed, yaw_rate, length, width, mass)
        arrays = [finite_array(n, v, copy=True) for n, v in zip(names, values, strict=True)]
        checked = dict(zip(names, broadcast(names, *arrays), strict=True))
        require("speed", checked["speed"], checked["speed"] >= 0.0, ">= 0 m/s")
        for name in ("length", "width", "mass"):
            require(name, checked[name], checked[name] > 0.0, "> 0")
        for name, limit, unit in (
            ("x", MAX_COORDINATE, "m"),
            ("y", MAX_COORDINATE, "m"),
            ("speed", MAX_SPEED, "m/s"),
            ("length", MAX_SIZE, "m"),
            ("width", MAX_SIZE, "m"),
            ("mass", MAX_MASS, "kg"),
        ):
            at_most(name, checked[name], limit, unit)
        for name, array in checked.items():
            object.__setattr__(self, name, array)

    @property
    def shape(self) -> tuple[int, ...]:
        """The common shape of every field."""
        return tuple(self.x.shape)

    def boxes(self) -> FloatArray:
        """Footprints as `(..., 5)`: centre x (m), centre y (m), heading (rad), length, width."""
        return np.stack(
            [self.x, self.y, self.heading, self.length, self.width], axis=-1, dtype=np.float64
        )

    def velocity(self) -> FloatArray:
        """World-frame velocity vectors `(..., 2)` in m/s, from speed and heading."""
        return np.stack(
            [self.speed * np.cos(self.heading), self.speed * np.sin(self.heading)], axis=-1
        )
