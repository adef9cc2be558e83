"""The 20 Hz stepping loop over SUMO, with one code path for libsumo and TraCI.

libsumo runs in-process (fast) by default; TraCI drives `sumo` or `sumo-gui` over a socket.

Vehicle states are read once per step, for all vehicles: over TraCI from subscriptions (one
socket round trip), with libsumo by direct calls (in-process they cost less than the per-vehicle
result maps SUMO builds for subscriptions every step). They are converted once, here, to the
project's frame: footprint centre instead of SUMO's front bumper, heading in radians (0 = +x,
counter-clockwise) instead of navigational degrees.
"""

from __future__ import annotations

import contextlib
import itertools
import math
import re
import shutil
import subprocess
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import libsumo
import numpy as np
import traci
import traci.constants as tc

from cosim.nets import NetSpec
from cosim.signals import SignalLinks, read_states
from cosim.sumo_options import sumo_args
from predictor.contract.window import STEP_LENGTH

Backend = Literal["libsumo", "traci"]

INVALID_COORDINATE = -1e9
"""Below this a coordinate is SUMO's invalid value (-2^30), not a position."""
TRACI_ERRORS = (libsumo.TraCIException, traci.TraCIException)
"""What libsumo and TraCI raise when SUMO refuses a command."""


class SimulationError(RuntimeError):
    """SUMO would not start: a network or route file it cannot load; the message says why."""


def sumo_error(command: Sequence[str]) -> str:
    """SUMO's own first error line for `command` (run once more, loading only), or ''.

    libsumo reports a failed start as "Process Error"; the reason is what SUMO prints.
    """
    try:
        proc = subprocess.run(
            [*command, "--end", "0"], capture_output=True, text=True, timeout=120, check=False
        )
    except (OSError, subprocess.TimeoutExpired):
        return ""
    lines = (proc.stderr + proc.stdout).splitlines()
    return next((ln.strip() for ln in lines if ln.startswith("Error")), "")


_VEHICLE_VARS = (
    tc.VAR_POSITION,
    tc.VAR_ANGLE,
    tc.VAR_SPEED,
    tc.VAR_ACCELERATION,
    tc.VAR_LANE_ID,
)
_SIM_VARS = (
    tc.VAR_TIME,
    tc.VAR_DEPARTED_VEHICLES_IDS,
    tc.VAR_ARRIVED_VEHICLES_IDS,
    tc.VAR_COLLIDING_VEHICLES_NUMBER,
    tc.VAR_TELEPORT_STARTING_VEHICLES_NUMBER,
)


def sumo_binary(name: str) -> str:
    """Path of a SUMO binary (`sumo`, `sumo-gui`, `netconvert`) from the eclipse-sumo wheel."""
    import sumo  # the eclipse-sumo wheel; imported lazily, it sets SUMO_HOME

    path = Path(sumo.SUMO_HOME) / "bin" / name
    if path.exists():
        return str(path)
    found = shutil.which(name)
    if found is None:
        raise FileNotFoundError(f"SUMO binary {name!r} not found (is eclipse-sumo installed?)")
    return found


def navigational_to_heading(angle_deg: np.ndarray) -> np.ndarray:
    """SUMO angle (degrees, 0 = north, clockwise) to heading (rad, 0 = +x, CCW) in (-pi, pi]."""
    h = np.radians(90.0 - np.asarray(angle_deg, dtype=np.float64))
    return np.pi - np.mod(np.pi - h, 2.0 * np.pi)


def front_to_centre(
    x: np.ndarray, y: np.ndarray, heading: np.ndarray, length: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Front-bumper position (m) to footprint centre (m), given heading (rad) and length (m)."""
    half = 0.5 * length
    return x - half * np.cos(heading), y - half * np.sin(heading)


def wrap_angle(a: np.ndarray) -> np.ndarray:
    """Wrap angles (rad) to (-pi, pi]."""
    return np.pi - np.mod(np.pi - a, 2.0 * np.pi)


@dataclass(frozen=True)
class Frame:
    """Every vehicle on the network after one step; arrays of shape (N,), SI units.

    Attributes:
        step: index of the executed step, 0 for the first (so time = step * 0.05 s).
        time: simulation time (s) of the state, as SUMO's own outputs label it (step 1 is 0.0).
        vehicle_id: SUMO ids, in SUMO's order.
        x, y: footprint centre (m); heading (rad, 0 = +x, CCW); speed (m/s);
        accel: longitudinal acceleration (m/s^2) as SUMO reports it;
        yaw_rate: backward difference of heading over one step (rad/s), 0 at a vehicle's
            first frame; length, width (m); lane_id ("" off-road); vclass (SUMO vehicle class).
        signals: every traffic light's state after the step, one letter per link index,
            joined in `Simulation.signal_links`' order (`cosim.signals`); "" on a network
            without traffic lights.
    """

    step: int
    time: float
    vehicle_id: list[str]
    x: np.ndarray
    y: np.ndarray
    heading: np.ndarray
    speed: np.ndarray
    accel: np.ndarray
    yaw_rate: np.ndarray
    length: np.ndarray
    width: np.ndarray
    lane_id: list[str]
    vclass: list[str]
    signals: str = ""

    def __len__(self) -> int:
        return len(self.vehicle_id)


@dataclass(frozen=True)
class Collision:
    """One collision SUMO reported during the last step (ids and speeds as SUMO gives them)."""

    collider: str
    victim: str
    collider_speed: float
    victim_speed: float
    kind: str
    lane: str


def load_api(backend: Backend) -> Any:
    """Return the `libsumo` or `traci` module; both expose the same TraCI API."""
    if backend == "libsumo":
        import libsumo

        return libsumo
    if backend == "traci":
        import traci

        return traci
    raise ValueError(f"unknown backend {backend!r}: use 'libsumo' or 'traci'")


class Simulation:
    """One SUMO simulation stepped at 20 Hz (context manager; closes SUMO on exit).

    Args:
        net: the network and its background traffic.
        seed: SUMO's seed: the same net, options and seed give the same trajectories.
        scale: background demand multiplier (SUMO's `--scale`).
        backend: `libsumo` (in-process, fast, one simulation per process) or `traci` (socket).
        gui: run `sumo-gui` (TraCI backend only).
        extra_args: further SUMO options.
    """

    def __init__(
        self,
        net: NetSpec,
        seed: int,
        scale: float = 1.0,
        backend: Backend = "libsumo",
        gui: bool = False,
        extra_args: Sequence[str] = (),
    ) -> None:
        if gui and backend != "traci":
            raise ValueError("--gui needs the traci backend (libsumo has no GUI)")
        self.net = net
        self.seed = seed
        self.backend: Backend = backend
        self.api: Any = load_api(backend)
        binary = sumo_binary("sumo-gui" if gui else "sumo")
        self.command = [binary, *sumo_args(net.net_file, net.route_files, seed, scale, extra_args)]
        if gui:
            self.command += ["--start", "--quit-on-end"]
        self.dt = STEP_LENGTH
        self.step_index = 0
        self.collisions: list[Collision] = []
        self.teleports = 0
        self._static: dict[str, tuple[float, float, str]] = {}
        # Per-vehicle caches aligned with `_ids`, the vehicles of the last frame.
        self._ids: list[str] = []
        self._heading = np.zeros(0)
        self._length = np.zeros(0)
        self._width = np.zeros(0)
        self._vclass: list[str] = []
        self._open = False
        # libsumo: the states are read with direct calls (see the module docstring); TraCI:
        # every vehicle is subscribed to `_VEHICLE_VARS` when it departs.
        self._subscribe = backend != "libsumo"
        self._time = 0.0
        self.lost_vehicles = 0
        self.signal_links = SignalLinks.none()
        """The connections traffic lights control (`cosim.signals`), read at `start`."""
        self.removed: set[str] = set()
        """Vehicles `remove_vehicle` took off since the last `step` (still in its frame)."""
        """Vehicles dropped because SUMO no longer had them on the road (see `step`)."""
        self.kinematics: dict[str, tuple[float, float, float]] = {}
        """(speed, accel, yaw_rate) of vehicles the project drives itself with `moveToXY`, for
        the next frame: SUMO infers their speed from the displacement and reports no
        acceleration, so the driver model's own values are recorded instead."""

    # -- lifecycle ---------------------------------------------------------------------------
    def start(self) -> None:
        """Start SUMO and subscribe to the simulation-wide variables.

        Raises:
            SimulationError: SUMO would not start (its error names the file and the problem).
        """
        try:
            self.api.start(self.command)
        except (*TRACI_ERRORS, traci.FatalTraCIError) as err:
            reason = sumo_error(self.command) or f"{type(err).__name__}: {err}"
            raise SimulationError(
                f"{self._blamed(reason)}: SUMO would not start ({reason})"
            ) from err
        self._open = True
        self.api.simulation.subscribe(_SIM_VARS)
        self.signal_links = SignalLinks.read(self.api)

    def _blamed(self, reason: str) -> str:
        """The file SUMO's error is about: the network, or the route files.

        The route files for an error about a route, vehicle, flow or trip (one over an edge the
        network does not have); the network for everything else.
        """
        if self.net.route_files and re.search(r"\b(route|vehicle|flow|trip)", reason, re.I):
            return ", ".join(str(p) for p in self.net.route_files)
        return str(self.net.net_file)

    def close(self) -> None:
        """Close SUMO (idempotent)."""
        if self._open:
            self._open = False
            self.api.close()

    def __enter__(self) -> Simulation:
        self.start()
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()  # however the block ended: SUMO is not left running

    @property
    def time(self) -> float:
        """Current simulation time (s)."""
        return self._time

    def remove_vehicle(self, vehicle_id: str) -> None:
        """Take a vehicle off the network (e.g. after a collision).

        Its subscription (TraCI) goes first: SUMO fails the next step on a subscription to a
        vehicle removed by TraCI.
        """
        if self._subscribe:
            self.api.vehicle.unsubscribe(vehicle_id)
        self.api.vehicle.remove(vehicle_id)
        self.removed.add(vehicle_id)
        self._static.pop(vehicle_id, None)  # no longer followed (and not lost)

    # -- stepping ----------------------------------------------------------------------------
    def step(self) -> Frame:
        """Advance one step (0.05 s) and return every vehicle's state after it."""
        api = self.api
        api.simulationStep()
        self.removed = set()
        self.step_index += 1
        sim = api.simulation.getSubscriptionResults()
        for vid in sim[tc.VAR_DEPARTED_VEHICLES_IDS]:
            if self._subscribe:
                api.vehicle.subscribe(vid, _VEHICLE_VARS)
            self._static[vid] = (
                float(api.vehicle.getLength(vid)),
                float(api.vehicle.getWidth(vid)),
                str(api.vehicle.getVehicleClass(vid)),
            )
        arrived = sim[tc.VAR_ARRIVED_VEHICLES_IDS]
        for vid in arrived:
            self._static.pop(vid, None)
        # SUMO's clock already points at the next step; its outputs (FCD, collisions) label the
        # state we read with the step just executed.
        self._time = float(sim[tc.VAR_TIME]) - self.dt
        self.teleports += int(sim[tc.VAR_TELEPORT_STARTING_VEHICLES_NUMBER])
        self.collisions = (
            [
                Collision(c.collider, c.victim, c.colliderSpeed, c.victimSpeed, c.type, c.lane)
                for c in api.simulation.getCollisions()
            ]
            if sim[tc.VAR_COLLIDING_VEHICLES_NUMBER]
            else []
        )
        ids, rows, lanes, gone = self._read_states(arrived)
        # A vehicle that is no longer on the road (moved off it, or gone without an arrival)
        # reports SUMO's invalid value (-2^30) for its position, step after step (and is off
        # libsumo's vehicle list, `gone`): drop it for good.
        lost = [i for i, r in enumerate(rows) if r[0] < INVALID_COORDINATE]
        for i in reversed(lost):
            vid = ids.pop(i)
            del rows[i], lanes[i]
            self._static.pop(vid, None)
            if self._subscribe:
                with contextlib.suppress(*TRACI_ERRORS):
                    api.vehicle.unsubscribe(vid)
        for vid in gone:
            del self._static[vid]
        self.lost_vehicles += len(lost) + len(gone)
        return self._frame(ids, rows, lanes)

    def _read_states(
        self, arrived: Sequence[str]
    ) -> tuple[list[str], list[tuple[float, ...]], list[str], list[str]]:
        """The vehicles followed, sorted by id: (x, y, angle, speed, accel), lane id, and gone.

        Positions are SUMO's front bumper (m), angles navigational degrees. Vehicles off the
        road (SUMO's invalid position) are still in; `step` drops them. `gone`: followed
        vehicles libsumo no longer lists (off the road, gone without an arrival), which a
        subscription reports with the invalid position instead. Sorted by id: libsumo reports
        its vehicles sorted, TraCI in subscription order, and whatever iterates over a frame
        (the hazard search) must not depend on the backend.
        """
        vehicle = self.api.vehicle
        if self._subscribe:
            results = vehicle.getAllSubscriptionResults()
            for vid in arrived:  # SUMO may still hold the last values of a vehicle that left
                results.pop(vid, None)
            ids = sorted(results)
            values = [results[vid] for vid in ids]
            rows = [
                (*v[tc.VAR_POSITION], v[tc.VAR_ANGLE], v[tc.VAR_SPEED], v[tc.VAR_ACCELERATION])
                for v in values
            ]
            return ids, rows, [v[tc.VAR_LANE_ID] for v in values], []
        # `_static` holds the vehicles followed (departed, not arrived, removed or lost): the
        # subscribed ones of the TraCI path. libsumo lists only the vehicles on the road.
        static = self._static
        listed = vehicle.getIDList()
        ids = sorted(vid for vid in listed if vid in static)
        gone = sorted(static.keys() - set(listed)) if len(ids) < len(static) else []
        position, angle, speed = vehicle.getPosition, vehicle.getAngle, vehicle.getSpeed
        accel, lane = vehicle.getAcceleration, vehicle.getLaneID
        rows = [(*position(v), angle(v), speed(v), accel(v)) for v in ids]
        return ids, rows, [lane(v) for v in ids], gone

    def _frame(self, ids: list[str], rows: list[tuple[float, ...]], lanes: list[str]) -> Frame:
        n = len(ids)
        # (5, N), each row contiguous: front x, front y, angle, speed, accel (fromiter over the
        # flattened rows costs half of np.array on the list of tuples).
        flat = np.fromiter(itertools.chain.from_iterable(rows), np.float64, 5 * n)
        columns = flat.reshape(n, 5).T.copy()
        front_x, front_y, angle, speed, accel = columns
        if ids != self._ids:
            # The set of vehicles changed (departures, arrivals): realign the per-vehicle
            # caches. Most steps keep the same ids in the same order and skip this.
            last = dict(zip(self._ids, self._heading.tolist(), strict=True))
            static = [self._static[vid] for vid in ids]
            self._length = np.fromiter((s[0] for s in static), np.float64, n)
            self._width = np.fromiter((s[1] for s in static), np.float64, n)
            self._vclass = [s[2] for s in static]
            self._heading = np.fromiter((last.get(vid, math.nan) for vid in ids), np.float64, n)
            self._ids = ids
        heading = navigational_to_heading(angle)
        x, y = front_to_centre(front_x, front_y, heading, self._length)
        yaw_rate = wrap_angle(heading - self._heading) / self.dt
        yaw_rate[np.isnan(yaw_rate)] = 0.0  # a vehicle's first frame has no previous heading
        self._heading = heading
        if self.kinematics:
            index = {vid: i for i, vid in enumerate(ids)}
            speed, accel = speed.copy(), accel.copy()
            for vid, (v, a, w) in self.kinematics.items():
                i = index.get(vid)
                if i is not None:
                    speed[i], accel[i], yaw_rate[i] = v, a, w
            self.kinematics = {}
        return Frame(
            step=self.step_index - 1,
            time=self._time,
            vehicle_id=ids,
            x=x,
            y=y,
            heading=heading,
            speed=speed,
            accel=accel,
            yaw_rate=yaw_rate,
            length=self._length,
            width=self._width,
            lane_id=lanes,
            vclass=self._vclass,
            signals=read_states(self.api, self.signal_links.tls_ids),
        )
