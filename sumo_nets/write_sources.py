"""Write the plain-XML sources, netconvert configurations, demand and meta.json of every net.

The files under `sumo_nets/<name>/` are what netconvert and sumo read; this script is how they
were written (arcs sampled every few metres cannot be typed by hand). Edit the geometry or the
demand here, rerun it, then rebuild the networks:

    python sumo_nets/write_sources.py        # rewrites sumo_nets/<name>/*
    python -m tools.build_nets                # rebuilds sumo_nets/<name>/<name>.net.xml

`tests/test_nets.py` checks that the committed files are what this script writes.
Coordinates are metres; netconvert keeps them as written (`offset.disable-normalization`).
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

NETS_DIR = Path(__file__).resolve().parent

ARC_STEP = 5.0
"""Largest distance (m) between consecutive shape points along an arc."""

MOTORWAY_LANE_WIDTH = 3.5
"""Lane width (m) on motorways, ramps and the rural road."""

URBAN_LANE_WIDTH = 3.2
"""Lane width (m) in the city (SUMO's default)."""

Point = tuple[float, float]


# --------------------------------------------------------------------------------------------
# Vehicle types: one definition, mixed per net by probability.
# --------------------------------------------------------------------------------------------

# minGapLat (the lateral gap the sublane model keeps) is set so that no two vehicles fit side by
# side in one lane: a car next to a motorcycle needs 1.8 + 0.9 + 1.0 > 3.5 m, two motorcycles
# 0.9 + 0.9 + 1.8 > 3.5 m. With SUMO's default of 0.6 m motorcycles shared 3.5 m lanes, and in
# a trial run two riding side by side in a lane collided as they left a junction.
VTYPES: dict[str, dict[str, str]] = {
    # A compact/mid-size passenger car.
    "car": {
        "vClass": "passenger",
        "length": "4.5",
        "width": "1.8",
        "height": "1.5",
        "minGap": "2.5",
        "minGapLat": "1.0",
        "maxSpeed": "50",
        "accel": "2.6",
        "decel": "4.5",
        "emergencyDecel": "9",
        "sigma": "0.5",
        "tau": "1.0",
        "speedFactor": "normc(1.0,0.1,0.7,1.3)",
        "color": "0.8,0.8,0.8",
    },
    # An articulated lorry (EU maximum 16.5 m x 2.55 m), speed limiter at 90 km/h.
    "truck": {
        "vClass": "truck",
        "length": "16.5",
        "width": "2.55",
        "height": "4.0",
        "minGap": "3.0",
        "maxSpeed": "25",
        "accel": "1.0",
        "decel": "4.0",
        "emergencyDecel": "7",
        "sigma": "0.4",
        "tau": "1.2",
        "speedFactor": "normc(1.0,0.05,0.9,1.1)",
        "color": "0.2,0.3,0.6",
    },
    # A 12 m solo bus / coach, limited to 100 km/h.
    "bus": {
        "vClass": "bus",
        "length": "12.0",
        "width": "2.55",
        "height": "3.4",
        "minGap": "3.0",
        "maxSpeed": "27.78",
        "accel": "1.2",
        "decel": "4.0",
        "emergencyDecel": "7",
        "sigma": "0.4",
        "tau": "1.2",
        "speedFactor": "normc(1.0,0.05,0.9,1.1)",
        "color": "0.9,0.6,0.1",
    },
    # A touring motorcycle.
    "motorcycle": {
        "vClass": "motorcycle",
        "length": "2.2",
        "width": "0.9",
        "height": "1.4",
        "minGap": "2.0",
        "minGapLat": "1.8",
        "maxSpeed": "50",
        "accel": "4.5",
        "decel": "7.0",
        "emergencyDecel": "10",
        "sigma": "0.5",
        "tau": "1.0",
        "speedFactor": "normc(1.05,0.1,0.8,1.4)",
        "color": "0.7,0.1,0.1",
    },
}

MOTORWAY_MIX = {"car": 0.80, "truck": 0.12, "bus": 0.03, "motorcycle": 0.05}
"""Vehicle mix on motorways and the rural road (share of vehicles)."""

URBAN_MIX = {"car": 0.84, "truck": 0.04, "bus": 0.06, "motorcycle": 0.06}
"""Vehicle mix in the city."""

VTYPE_DISTRIBUTION = "background"
"""Id of the vTypeDistribution every flow draws its vehicles from."""

FLOW_END = 86400
"""End (s) of every open-ended flow: demand never runs out within a simulated day."""


COMMON_NETCONVERT_OPTIONS = {
    # Keep the coordinates as written here (the ring's centre stays at the origin).
    "processing": {"offset.disable-normalization": "true"},
    # No U-turn connections: none of the demand uses them and they add junction conflicts.
    "junctions": {"no-turnarounds": "true"},
}
"""netconvert options shared by every net, by configuration section."""


# --------------------------------------------------------------------------------------------
# A small in-memory description of one network, turned into files by `render`.
# --------------------------------------------------------------------------------------------


@dataclass
class Edge:
    """One plain-XML edge."""

    id: str
    src: str
    dst: str
    type: str
    shape: list[Point]
    num_lanes: int | None = None


@dataclass
class Net:
    """Everything written into one `sumo_nets/<name>/` folder."""

    name: str
    description: str
    types: list[dict[str, str]]
    nodes: dict[str, tuple[Point, str]] = field(default_factory=dict)
    node_attrs: dict[str, dict[str, str]] = field(default_factory=dict)
    edges: list[Edge] = field(default_factory=list)
    connections: list[tuple[str, str, int, int]] = field(default_factory=list)
    netconvert_options: dict[str, dict[str, str]] = field(default_factory=dict)
    demand: str = ""
    on_ramp_edges: list[str] = field(default_factory=list)
    off_ramp_edges: list[str] = field(default_factory=list)
    main_edges: list[str] = field(default_factory=list)


def fmt(v: float) -> str:
    """Format a coordinate with centimetre precision (no `-0.00`)."""
    s = f"{v:.2f}"
    return "0.00" if s == "-0.00" else s


def shape_attr(points: Sequence[Point]) -> str:
    """Return SUMO's `x,y x,y ...` shape string."""
    return " ".join(f"{fmt(x)},{fmt(y)}" for x, y in points)


def arc(center: Point, radius: float, a0: float, a1: float, step: float = ARC_STEP) -> list[Point]:
    """Sample a circular arc.

    Args:
        center: arc centre (m).
        radius: radius (m).
        a0: start angle (rad, mathematical: 0 = +x, counter-clockwise).
        a1: end angle (rad); `a1 < a0` runs clockwise.
        step: largest chord between samples (m).

    Returns:
        Points from `a0` to `a1`, both included, equally spaced.
    """
    n = max(1, math.ceil(abs(a1 - a0) * radius / step))
    cx, cy = center
    return [
        (
            cx + radius * math.cos(a0 + (a1 - a0) * i / n),
            cy + radius * math.sin(a0 + (a1 - a0) * i / n),
        )
        for i in range(n + 1)
    ]


# --------------------------------------------------------------------------------------------
# Demand helpers.
# --------------------------------------------------------------------------------------------


def vtype_distribution(mix: dict[str, float]) -> str:
    """Return the `<vTypeDistribution>` element for a vehicle mix."""
    lines = [f'    <vTypeDistribution id="{VTYPE_DISTRIBUTION}">']
    for vid, prob in mix.items():
        attrs = " ".join(f'{k}="{v}"' for k, v in VTYPES[vid].items())
        lines.append(f'        <vType id="{vid}" probability="{prob:.2f}" {attrs}/>')
    lines.append("    </vTypeDistribution>")
    return "\n".join(lines)


def poisson_flow(fid: str, route: str, veh_per_hour: float, depart_lane: str) -> str:
    """Return an open-ended flow with exponentially distributed headways (Poisson arrivals).

    Args:
        fid: flow id.
        route: id of the route the vehicles follow.
        veh_per_hour: mean demand at scale 1 (veh/h); SUMO's `--scale` multiplies it.
        depart_lane: SUMO `departLane` value.
    """
    rate = veh_per_hour / 3600.0
    return (
        f'    <flow id="{fid}" type="{VTYPE_DISTRIBUTION}" route="{route}" begin="0" '
        f'end="{FLOW_END}" period="exp({rate:.6f})" departLane="{depart_lane}" '
        f'departSpeed="max"/>'
    )


def routes_file(mix: dict[str, float], comment: str, body: Sequence[str]) -> str:
    """Assemble a `.rou.xml` document."""
    return "\n".join(
        [
            '<?xml version="1.0" encoding="UTF-8"?>',
            f"<!-- {comment} -->",
            '<routes xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" '
            'xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/routes_file.xsd">',
            vtype_distribution(mix),
            *body,
            "</routes>",
            "",
        ]
    )


# --------------------------------------------------------------------------------------------
# ring_merge
# --------------------------------------------------------------------------------------------

RING_RADIUS = 350.0
"""Radius (m) of the ring's reference line, the inner (left) border of its lanes."""

RING_LANES = 3
RING_SPEED = 27.78
"""Speed limit on the ring (m/s, 100 km/h)."""

RING_ACC_LENGTH = 250.0
"""Length (m) of the acceleration lane after the on-ramp."""

RING_DEC_LENGTH = 200.0
"""Length (m) of the deceleration lane before the off-ramp."""

RAMP_LENGTH = 350.0
"""Length (m) of the straight on- and off-ramps."""

RAMP_SPEED = 22.22
"""Ramp speed limit (m/s, 80 km/h)."""


def ramp_type(width: float) -> dict[str, str]:
    """The edge type of a one-lane ramp (on or off), lane width `width` (m), on every net."""
    return {
        "id": "ramp",
        "priority": "10",
        "numLanes": "1",
        "speed": f"{RAMP_SPEED}",
        "width": f"{width}",
        "oneway": "true",
    }


RING_CIRCULATING = 50
"""Vehicles that circulate on the ring for the whole run (at scale 1)."""

RING_CIRCULATING_LAPS = 120
"""Laps each circulating vehicle drives: over 2 h even at a speed factor of 1.3 (61 s a lap)."""

RING_RAMP_DEMAND = {1: 170.0, 2: 170.0, 3: 160.0}
"""On-ramp demand (veh/h at scale 1) by the number of full laps driven before leaving."""


def ring_merge() -> Net:
    """A three-lane ring road, counter-clockwise, with an on-ramp and an off-ramp.

    The on-ramp joins at the east point through an acceleration lane; the off-ramp leaves at the
    west point after a deceleration lane. Both ramps are straight and tangent to the ring.
    """
    r = RING_RADIUS
    w = MOTORWAY_LANE_WIDTH
    outer = r + RING_LANES * w  # left border of the extra (acceleration / deceleration) lane
    circ = 2 * math.pi * r
    s_merge, s_acc_end = 0.0, RING_ACC_LENGTH
    s_diverge = circ / 2
    s_dec_start = s_diverge - RING_DEC_LENGTH

    def at(s: float) -> Point:
        a = s / r
        return (r * math.cos(a), r * math.sin(a))

    def ring_arc(s0: float, s1: float) -> list[Point]:
        return arc((0.0, 0.0), r, s0 / r, s1 / r)

    net = Net(
        name="ring_merge",
        description=(
            f"Three-lane ring road ({circ / 1000:.2f} km, radius {r:.0f} m, 100 km/h, "
            "counter-clockwise) with an on-ramp merging through a "
            f"{RING_ACC_LENGTH:.0f} m acceleration lane and an off-ramp opposite it."
        ),
        types=[
            {
                "id": "ring",
                "priority": "13",
                "numLanes": str(RING_LANES),
                "speed": f"{RING_SPEED}",
                "width": f"{w}",
                "oneway": "true",
            },
            ramp_type(w),
        ],
        netconvert_options=COMMON_NETCONVERT_OPTIONS,
    )
    net.nodes = {
        "merge": (at(s_merge), "priority"),
        "acc_end": (at(s_acc_end), "priority"),
        "dec_start": (at(s_dec_start), "priority"),
        "diverge": (at(s_diverge), "priority"),
        "on_ramp_start": ((outer, -RAMP_LENGTH), "dead_end"),
        "off_ramp_end": ((-outer, -RAMP_LENGTH), "dead_end"),
    }
    lanes_plus = RING_LANES + 1
    net.edges = [
        Edge("ring_acc", "merge", "acc_end", "ring", ring_arc(s_merge, s_acc_end), lanes_plus),
        Edge("ring_1", "acc_end", "dec_start", "ring", ring_arc(s_acc_end, s_dec_start)),
        Edge(
            "ring_dec", "dec_start", "diverge", "ring", ring_arc(s_dec_start, s_diverge), lanes_plus
        ),
        Edge("ring_2", "diverge", "merge", "ring", ring_arc(s_diverge, circ)),
        # Tangent at the east point, the ramp's lane lines up with the acceleration lane; its
        # last point stops short of the node so that the junction cuts away the step to it.
        Edge("on_ramp", "on_ramp_start", "merge", "ramp", [(outer, -RAMP_LENGTH), (outer, -1.0)]),
        Edge(
            "off_ramp", "diverge", "off_ramp_end", "ramp", [(-outer, -1.0), (-outer, -RAMP_LENGTH)]
        ),
    ]
    through = range(RING_LANES)
    net.connections = [
        *[("ring_2", "ring_acc", i, i + 1) for i in through],
        ("on_ramp", "ring_acc", 0, 0),
        # No connection from lane 0 of ring_acc: the acceleration lane ends, forcing the merge.
        *[("ring_acc", "ring_1", i + 1, i) for i in through],
        # The deceleration lane opens on the right of lane 0 without a connection of its own:
        # exiting vehicles reach it by a lane change, not by a sideways step in the junction.
        *[("ring_1", "ring_dec", i, i + 1) for i in through],
        ("ring_dec", "off_ramp", 0, 0),
        *[("ring_dec", "ring_2", i + 1, i) for i in through],
    ]
    net.main_edges = ["ring_acc", "ring_1", "ring_dec", "ring_2"]
    net.on_ramp_edges = ["on_ramp", "ring_acc"]
    net.off_ramp_edges = ["ring_dec", "off_ramp"]

    body = [
        "    <!-- Circulating vehicles: inserted during the first minute on two opposite edges,",
        f"         they drive {RING_CIRCULATING_LAPS} laps and never take the off-ramp. -->",
        f'    <route id="loop_north" edges="ring_1 ring_dec ring_2 ring_acc" '
        f'repeat="{RING_CIRCULATING_LAPS - 1}"/>',
        f'    <route id="loop_south" edges="ring_2 ring_acc ring_1 ring_dec" '
        f'repeat="{RING_CIRCULATING_LAPS - 1}"/>',
    ]
    for route in ("loop_north", "loop_south"):
        body.append(
            f'    <flow id="circ_{route.split("_")[1]}" type="{VTYPE_DISTRIBUTION}" '
            f'route="{route}" begin="0" end="60" number="{RING_CIRCULATING // 2}" '
            'departLane="random" departPos="random_free" departSpeed="max"/>'
        )
    body.append(
        "    <!-- Ramp traffic: joins at the on-ramp, drives N full laps past the off-ramp, "
        "then leaves by it. -->"
    )
    to_diverge = ["ring_acc", "ring_1", "ring_dec"]
    for laps in RING_RAMP_DEMAND:
        edges = ["on_ramp", *to_diverge, *(["ring_2", *to_diverge] * laps), "off_ramp"]
        body.append(f'    <route id="ramp_{laps}lap" edges="{" ".join(edges)}"/>')
    for laps, vph in RING_RAMP_DEMAND.items():
        body.append(poisson_flow(f"ramp_{laps}lap", f"ramp_{laps}lap", vph, "0"))
    total_ramp = sum(RING_RAMP_DEMAND.values())
    net.demand = routes_file(
        MOTORWAY_MIX,
        f"ring_merge demand at scale 1: {RING_CIRCULATING} circulating vehicles and "
        f"{total_ramp:.0f} veh/h through the ramps; the scale option of sumo multiplies both.",
        body,
    )
    return net


# --------------------------------------------------------------------------------------------
# highway_merge
# --------------------------------------------------------------------------------------------

HW_LANES = 3
HW_SPEED = 33.33
"""Motorway speed limit (m/s, 120 km/h)."""

HW_UP_LENGTH = 1500.0
"""Mainline length (m) before the on-ramp joins."""

HW_ACC_LENGTH = 300.0
"""Acceleration lane length (m)."""

HW_DOWN_LENGTH = 1700.0
"""Mainline length (m) after the acceleration lane."""

HW_RAMP_OFFSET = 70.0
"""Lateral distance (m) of the ramp's start from the acceleration lane's line."""

HW_RAMP_LENGTH = 450.0
"""Length (m, along x) of the on-ramp; its first 300 m bend in with a cosine profile."""

HW_MAIN_DEMAND = 2700.0
"""Mainline demand (veh/h at scale 1)."""

HW_RAMP_DEMAND = 600.0
"""On-ramp demand (veh/h at scale 1)."""


def highway_merge() -> Net:
    """A straight three-lane motorway running east with an on-ramp from the south."""
    w = MOTORWAY_LANE_WIDTH
    y_acc = -HW_LANES * w  # left border of the acceleration lane
    x_merge = HW_UP_LENGTH
    x_acc_end = x_merge + HW_ACC_LENGTH
    x_end = x_acc_end + HW_DOWN_LENGTH
    x_ramp0 = x_merge - HW_RAMP_LENGTH
    bend = 300.0
    ramp_shape: list[Point] = []
    n = math.ceil(bend / ARC_STEP)
    for i in range(n + 1):
        x = x_ramp0 + bend * i / n
        y = y_acc - HW_RAMP_OFFSET * (1 + math.cos(math.pi * i / n)) / 2
        ramp_shape.append((x, y))
    ramp_shape.append((x_merge - 1.0, y_acc))

    net = Net(
        name="highway_merge",
        description=(
            f"Straight three-lane motorway ({x_end / 1000:.1f} km, 120 km/h) with an on-ramp "
            f"merging through a {HW_ACC_LENGTH:.0f} m acceleration lane."
        ),
        types=[
            {
                "id": "motorway",
                "priority": "13",
                "numLanes": str(HW_LANES),
                "speed": f"{HW_SPEED}",
                "width": f"{w}",
                "oneway": "true",
            },
            ramp_type(w),
        ],
        netconvert_options=COMMON_NETCONVERT_OPTIONS,
    )
    net.nodes = {
        "start": ((0.0, 0.0), "dead_end"),
        "merge": ((x_merge, 0.0), "priority"),
        "acc_end": ((x_acc_end, 0.0), "priority"),
        "end": ((x_end, 0.0), "dead_end"),
        "on_ramp_start": (ramp_shape[0], "dead_end"),
    }
    net.edges = [
        Edge("main_up", "start", "merge", "motorway", [(0.0, 0.0), (x_merge, 0.0)]),
        Edge(
            "main_acc",
            "merge",
            "acc_end",
            "motorway",
            [(x_merge, 0.0), (x_acc_end, 0.0)],
            HW_LANES + 1,
        ),
        Edge("main_down", "acc_end", "end", "motorway", [(x_acc_end, 0.0), (x_end, 0.0)]),
        Edge("on_ramp", "on_ramp_start", "merge", "ramp", ramp_shape),
    ]
    through = range(HW_LANES)
    net.connections = [
        *[("main_up", "main_acc", i, i + 1) for i in through],
        ("on_ramp", "main_acc", 0, 0),
        *[("main_acc", "main_down", i + 1, i) for i in through],
    ]
    net.main_edges = ["main_up", "main_acc", "main_down"]
    net.on_ramp_edges = ["on_ramp", "main_acc"]
    net.demand = routes_file(
        MOTORWAY_MIX,
        f"highway_merge demand at scale 1: {HW_MAIN_DEMAND:.0f} veh/h on the mainline, "
        f"{HW_RAMP_DEMAND:.0f} veh/h from the on-ramp; the scale option of sumo multiplies both.",
        [
            '    <route id="mainline" edges="main_up main_acc main_down"/>',
            '    <route id="from_ramp" edges="on_ramp main_acc main_down"/>',
            poisson_flow("mainline", "mainline", HW_MAIN_DEMAND, "random"),
            poisson_flow("from_ramp", "from_ramp", HW_RAMP_DEMAND, "0"),
        ],
    )
    return net


# --------------------------------------------------------------------------------------------
# curved_road
# --------------------------------------------------------------------------------------------

CURVED_LANES = 2
CURVED_SPEED = 22.22
"""Speed limit (m/s, 80 km/h) on the curved road."""

CURVED_ALIGNMENT: list[tuple[str, float, float]] = [
    # (kind, length m or radius m, turn in degrees: + left, - right)
    ("straight", 300.0, 0.0),
    ("arc", 250.0, 90.0),
    ("straight", 200.0, 0.0),
    ("arc", 180.0, -90.0),
    ("straight", 250.0, 0.0),
    ("arc", 350.0, 60.0),
    ("straight", 200.0, 0.0),
    ("arc", 200.0, -75.0),
    ("straight", 300.0, 0.0),
]
"""Horizontal alignment of the road's centre line, starting at (0, 0) heading east."""

CURVED_NODE_ELEMENTS = (2, 4, 6)
"""Indices of the straights in whose middle a node splits the road into edges."""

CURVED_DEMAND = 1000.0
"""Demand per direction (veh/h at scale 1)."""


def arc_centre(x: float, y: float, heading: float, radius: float, side: float) -> Point:
    """Centre of the arc of `radius` (m) leaving (x, y) at `heading` (rad) to `side` (+1 left)."""
    return x - side * radius * math.sin(heading), y + side * radius * math.cos(heading)


def alignment_points(
    alignment: Sequence[tuple[str, float, float]], split_at: Sequence[int]
) -> list[list[Point]]:
    """Sample an alignment of straights and arcs and cut it into pieces.

    Args:
        alignment: `(kind, value, turn_deg)` elements: `("straight", length, 0)` or
            `("arc", radius, turn_deg)` with positive turns to the left.
        split_at: indices of straight elements cut in their middle.

    Returns:
        One polyline per piece (consecutive pieces share their end point).
    """
    x, y, heading = 0.0, 0.0, 0.0
    pieces: list[list[Point]] = [[(x, y)]]
    for idx, (kind, value, turn) in enumerate(alignment):
        if kind == "straight":
            dx, dy = math.cos(heading), math.sin(heading)
            if idx in split_at:
                mid = (x + dx * value / 2, y + dy * value / 2)
                pieces[-1].append(mid)
                pieces.append([mid])
            x, y = x + dx * value, y + dy * value
            pieces[-1].append((x, y))
        else:
            side = 1.0 if turn > 0 else -1.0
            cx, cy = arc_centre(x, y, heading, value, side)
            a0 = math.atan2(y - cy, x - cx)
            a1 = a0 + math.radians(turn)
            pts = arc((cx, cy), value, a0, a1)
            pieces[-1].extend(pts[1:])
            x, y = pts[-1]
            heading += math.radians(turn)
    return pieces


def curved_road() -> Net:
    """A two-way rural road, two lanes each way, with four curves of 180 to 350 m radius."""
    w = MOTORWAY_LANE_WIDTH
    pieces = alignment_points(CURVED_ALIGNMENT, CURVED_NODE_ELEMENTS)
    length = sum(math.dist(a, b) for piece in pieces for a, b in itertools.pairwise(piece))
    radii = sorted({int(v) for k, v, _ in CURVED_ALIGNMENT if k == "arc"})
    net = Net(
        name="curved_road",
        description=(
            f"Two-way rural road ({length / 1000:.2f} km, two lanes each way, 80 km/h) with "
            f"alternating curves of radius {', '.join(str(r) for r in radii)} m."
        ),
        types=[
            {
                "id": "rural",
                "priority": "10",
                "numLanes": str(CURVED_LANES),
                "speed": f"{CURVED_SPEED}",
                "width": f"{w}",
            },
        ],
        netconvert_options=COMMON_NETCONVERT_OPTIONS,
    )
    node_ids = [f"n{i}" for i in range(len(pieces) + 1)]
    for i, nid in enumerate(node_ids):
        pos = pieces[0][0] if i == 0 else pieces[i - 1][-1]
        kind = "dead_end" if i in (0, len(pieces)) else "priority"
        net.nodes[nid] = (pos, kind)
    for i, piece in enumerate(pieces):
        # Both directions share the centre line; each one's lanes lie to its right.
        net.edges.append(Edge(f"fwd_{i}", node_ids[i], node_ids[i + 1], "rural", piece))
        net.edges.append(
            Edge(f"rev_{i}", node_ids[i + 1], node_ids[i], "rural", list(reversed(piece)))
        )
    n = len(pieces)
    for i in range(n - 1):
        for lane in range(CURVED_LANES):
            net.connections.append((f"fwd_{i}", f"fwd_{i + 1}", lane, lane))
            net.connections.append((f"rev_{i + 1}", f"rev_{i}", lane, lane))
    fwd = [f"fwd_{i}" for i in range(n)]
    rev = [f"rev_{i}" for i in reversed(range(n))]
    net.main_edges = fwd + rev
    net.demand = routes_file(
        MOTORWAY_MIX,
        f"curved_road demand at scale 1: {CURVED_DEMAND:.0f} veh/h each way; "
        "the scale option of sumo multiplies it.",
        [
            f'    <route id="forward" edges="{" ".join(fwd)}"/>',
            f'    <route id="reverse" edges="{" ".join(rev)}"/>',
            poisson_flow("forward", "forward", CURVED_DEMAND, "random"),
            poisson_flow("reverse", "reverse", CURVED_DEMAND, "random"),
        ],
    )
    return net


# --------------------------------------------------------------------------------------------
# rural_merge
# --------------------------------------------------------------------------------------------

RURAL_LANES = 2
RURAL_SPEED = 25.0
"""Speed limit (m/s, 90 km/h) on the rural expressway."""

RURAL_ALIGNMENT: list[tuple[str, float, float]] = [
    # (kind, length m or radius m, turn in degrees: + left, - right), as CURVED_ALIGNMENT
    ("straight", 400.0, 0.0),
    ("arc", 300.0, 45.0),
    ("arc", 300.0, -45.0),
    ("straight", 500.0, 0.0),
    ("arc", 600.0, 35.0),
    ("straight", 300.0, 0.0),
    ("arc", 250.0, -60.0),
    ("straight", 400.0, 0.0),
]
"""Reference line (the left border of the lanes), from (0, 0) heading east: an S-curve of two
reverse curves with no straight between them, then the curve the on-ramp joins on, then a
tighter curve the other way."""

RURAL_MERGE_CURVE = 4
"""Index in RURAL_ALIGNMENT of the curve the on-ramp joins on."""

RURAL_MERGE_INTO_CURVE = 60.0
"""Distance (m) into that curve where the acceleration lane starts."""

RURAL_ACC_LENGTH = 250.0
"""Acceleration lane length (m), all of it on the 600 m curve."""

RURAL_RAMP_LENGTH = 400.0
"""Length (m, along the road) of the on-ramp; its first 250 m bend in with a cosine profile."""

RURAL_RAMP_BEND = 250.0
"""Length (m, along the road) of the ramp's bend; the rest runs beside the main lanes."""

RURAL_RAMP_OFFSET = 50.0
"""Lateral distance (m) of the ramp's start from the acceleration lane's line."""

RURAL_MAIN_DEMAND = 1500.0
"""Demand (veh/h at scale 1) entering at the start of the expressway."""

RURAL_RAMP_DEMAND = 450.0
"""On-ramp demand (veh/h at scale 1)."""


def element_length(kind: str, value: float, turn: float) -> float:
    """Length (m) of one alignment element (see `alignment_points`)."""
    return value if kind == "straight" else value * math.radians(abs(turn))


def alignment_pose(alignment: Sequence[tuple[str, float, float]], s: float) -> tuple[float, ...]:
    """Point and heading of an alignment at a distance along it.

    Args:
        alignment: elements as in `alignment_points`, starting at (0, 0) heading east.
        s: distance (m) from the start, at most the alignment's length.

    Returns:
        `(x, y, heading)`: metres, and radians counter-clockwise from +x.
    """
    x, y, heading = 0.0, 0.0, 0.0
    for kind, value, turn in alignment:
        d = min(s, element_length(kind, value, turn))
        if kind == "straight":
            x, y = x + d * math.cos(heading), y + d * math.sin(heading)
        else:
            side = 1.0 if turn > 0 else -1.0
            cx, cy = arc_centre(x, y, heading, value, side)
            a = math.atan2(y - cy, x - cx) + side * d / value
            x, y = cx + value * math.cos(a), cy + value * math.sin(a)
            heading += side * d / value
        s -= d
        if s <= 0:
            break
    return x, y, heading


def alignment_range(
    alignment: Sequence[tuple[str, float, float]], s0: float, s1: float
) -> list[Point]:
    """Polyline of an alignment from `s0` to `s1` (m along it).

    Its ends, every element boundary between them, and points at most `ARC_STEP` apart on arcs.
    """
    stations = [s0]
    start = 0.0
    for kind, value, turn in alignment:
        end = start + element_length(kind, value, turn)
        lo, hi = max(start, s0), min(end, s1)
        if hi > lo:
            n = 1 if kind == "straight" else max(1, math.ceil((hi - lo) / ARC_STEP))
            stations += [lo + (hi - lo) * i / n for i in range(1, n + 1)]
        start = end
    return [alignment_pose(alignment, s)[:2] for s in stations]


def rural_merge() -> Net:
    """A two-lane one-way rural expressway with an S-curve and an on-ramp joining on a curve."""
    w = MOTORWAY_LANE_WIDTH
    starts = [0.0, *itertools.accumulate(element_length(*e) for e in RURAL_ALIGNMENT)]
    total = starts[-1]
    # The node between main_s and main_up: the middle of the straight before the merge curve.
    s_split = (starts[RURAL_MERGE_CURVE - 1] + starts[RURAL_MERGE_CURVE]) / 2
    s_merge = starts[RURAL_MERGE_CURVE] + RURAL_MERGE_INTO_CURVE
    s_acc_end = s_merge + RURAL_ACC_LENGTH
    s_ramp0 = s_merge - RURAL_RAMP_LENGTH

    def pose(s: float) -> tuple[float, ...]:
        return alignment_pose(RURAL_ALIGNMENT, s)

    def ramp_point(s: float) -> Point:
        # The ramp's reference line is the left border of its lane: it closes in on the line
        # of the acceleration lane's left border, RURAL_LANES lanes right of the road's.
        bend = min(1.0, (s - s_ramp0) / RURAL_RAMP_BEND)
        offset = RURAL_LANES * w + RURAL_RAMP_OFFSET * (1 + math.cos(math.pi * bend)) / 2
        x, y, heading = pose(s)
        return (x + offset * math.sin(heading), y - offset * math.cos(heading))

    n = math.ceil((RURAL_RAMP_LENGTH - 1.0) / ARC_STEP)
    # Its last point stops 1 m short of the node, as on highway_merge.
    ramp_shape = [ramp_point(s_ramp0 + (RURAL_RAMP_LENGTH - 1.0) * i / n) for i in range(n + 1)]

    def main(a: float, b: float) -> list[Point]:
        return alignment_range(RURAL_ALIGNMENT, a, b)

    net = Net(
        name="rural_merge",
        description=(
            f"Two-lane one-way rural expressway ({total / 1000:.2f} km, 90 km/h) with an "
            "S-curve of two reverse 300 m curves and an on-ramp merging through a "
            f"{RURAL_ACC_LENGTH:.0f} m acceleration lane on a 600 m curve."
        ),
        types=[
            {
                "id": "expressway",
                "priority": "12",
                "numLanes": str(RURAL_LANES),
                "speed": f"{RURAL_SPEED}",
                "width": f"{w}",
                "oneway": "true",
            },
            ramp_type(w),
        ],
        netconvert_options=COMMON_NETCONVERT_OPTIONS,
    )
    net.nodes = {
        "start": (pose(0.0)[:2], "dead_end"),
        "split": (pose(s_split)[:2], "priority"),
        "merge": (pose(s_merge)[:2], "priority"),
        "acc_end": (pose(s_acc_end)[:2], "priority"),
        "end": (pose(total)[:2], "dead_end"),
        "on_ramp_start": (ramp_shape[0], "dead_end"),
    }
    net.edges = [
        Edge("main_s", "start", "split", "expressway", main(0.0, s_split)),
        Edge("main_up", "split", "merge", "expressway", main(s_split, s_merge)),
        Edge(
            "main_acc",
            "merge",
            "acc_end",
            "expressway",
            main(s_merge, s_acc_end),
            RURAL_LANES + 1,
        ),
        Edge("main_down", "acc_end", "end", "expressway", main(s_acc_end, total)),
        Edge("on_ramp", "on_ramp_start", "merge", "ramp", ramp_shape),
    ]
    through = range(RURAL_LANES)
    net.connections = [
        *[("main_s", "main_up", i, i) for i in through],
        *[("main_up", "main_acc", i, i + 1) for i in through],
        ("on_ramp", "main_acc", 0, 0),
        # No connection from lane 0 of main_acc: the acceleration lane ends, forcing the merge.
        *[("main_acc", "main_down", i + 1, i) for i in through],
    ]
    net.main_edges = ["main_s", "main_up", "main_acc", "main_down"]
    net.on_ramp_edges = ["on_ramp", "main_acc"]
    net.demand = routes_file(
        MOTORWAY_MIX,
        f"rural_merge demand at scale 1: {RURAL_MAIN_DEMAND:.0f} veh/h on the expressway, "
        f"{RURAL_RAMP_DEMAND:.0f} veh/h from the on-ramp; the scale option of sumo multiplies "
        "both.",
        [
            '    <route id="mainline" edges="main_s main_up main_acc main_down"/>',
            '    <route id="from_ramp" edges="on_ramp main_acc main_down"/>',
            poisson_flow("mainline", "mainline", RURAL_MAIN_DEMAND, "random"),
            poisson_flow("from_ramp", "from_ramp", RURAL_RAMP_DEMAND, "0"),
        ],
    )
    return net


# --------------------------------------------------------------------------------------------
# urban_intersection
# --------------------------------------------------------------------------------------------

URBAN_ARM = 250.0
"""Length (m) of each arm, from the dead end to the centre node."""

URBAN_SPEED = 13.89
"""Urban speed limit (m/s, 50 km/h)."""

URBAN_APPROACH_DEMAND = 400.0
"""Demand per approach (veh/h at scale 1)."""

URBAN_TURN_SHARES = {"right": 0.2, "straight": 0.6, "left": 0.2}
"""Share of each approach's demand by movement."""

URBAN_CORNER_RADIUS = 10.0
"""Kerb radius (m) of the junction's corners; netconvert's default of 4 m is too tight for
buses and lorries turning off a four-lane street."""

URBAN_SIGNAL_OPTIONS = {
    # Each approach in turn gets a protected green for all its movements (split phasing): no
    # left-turner waits inside the junction for a gap in oncoming traffic. 120 s cycle: 25 s
    # green, 3 s yellow and 2 s all-red per approach, so a lorry still turning clears the
    # junction before the next approach starts.
    "tls_building": {"tls.layout": "incoming", "tls.cycle.time": "120", "tls.allred.time": "2"},
    "junctions": {
        **COMMON_NETCONVERT_OPTIONS["junctions"],
        # Waiting positions inside the junction sized for the widest vehicle (a 2.55 m lorry).
        "internal-junctions.vehicle-width": "2.55",
    },
}
"""netconvert options of the urban intersection on top of COMMON_NETCONVERT_OPTIONS."""

URBAN_ARMS: dict[str, Point] = {
    "north": (0.0, URBAN_ARM),
    "east": (URBAN_ARM, 0.0),
    "south": (0.0, -URBAN_ARM),
    "west": (-URBAN_ARM, 0.0),
}
"""Outer end of each arm; the signalised junction is at (0, 0)."""


def urban_intersection() -> Net:
    """A signalised four-way junction of two-lane, two-way streets (all turns allowed)."""
    net = Net(
        name="urban_intersection",
        description=(
            "Signalised four-way intersection of two-way streets, two lanes each way, "
            f"{URBAN_ARM:.0f} m arms, 50 km/h; right turns from the right lane, left turns from "
            "the left lane; each approach in turn has a protected green (120 s cycle)."
        ),
        types=[
            {
                "id": "urban",
                "priority": "7",
                "numLanes": "2",
                "speed": f"{URBAN_SPEED}",
                "width": f"{URBAN_LANE_WIDTH}",
            },
        ],
        netconvert_options={**COMMON_NETCONVERT_OPTIONS, **URBAN_SIGNAL_OPTIONS},
    )
    net.nodes["centre"] = ((0.0, 0.0), "traffic_light")
    net.node_attrs["centre"] = {"radius": f"{URBAN_CORNER_RADIUS}"}
    order = list(URBAN_ARMS)  # clockwise from north
    for arm, pos in URBAN_ARMS.items():
        net.nodes[arm] = (pos, "dead_end")
        net.edges.append(Edge(f"{arm}_in", arm, "centre", "urban", [pos, (0.0, 0.0)]))
        net.edges.append(Edge(f"{arm}_out", "centre", arm, "urban", [(0.0, 0.0), pos]))

    # Coming in from an arm, a right turn leaves by the previous arm in clockwise order (from
    # the north, right is west), straight on by the opposite one, a left turn by the next one.
    def exit_arm(arm: str, move: str) -> str:
        i = order.index(arm)
        return order[{"right": i - 1, "straight": i - 2, "left": i - 3}[move] % 4]

    routes = []
    flows = []
    for arm in order:
        for move, share in URBAN_TURN_SHARES.items():
            out = exit_arm(arm, move)
            from_lane = 0 if move == "right" else 1 if move == "left" else None
            if from_lane is None:
                net.connections += [
                    (f"{arm}_in", f"{out}_out", 0, 0),
                    (f"{arm}_in", f"{out}_out", 1, 1),
                ]
            else:
                net.connections.append((f"{arm}_in", f"{out}_out", from_lane, from_lane))
            rid = f"{arm}_{move}"
            routes.append(f'    <route id="{rid}" edges="{arm}_in {out}_out"/>')
            lane = "best" if move == "straight" else str(from_lane)
            flows.append(poisson_flow(rid, rid, URBAN_APPROACH_DEMAND * share, lane))
    net.main_edges = [e.id for e in net.edges]
    net.demand = routes_file(
        URBAN_MIX,
        f"urban_intersection demand at scale 1: {URBAN_APPROACH_DEMAND:.0f} veh/h per approach "
        "(20 % right, 60 % straight, 20 % left); the scale option of sumo multiplies it.",
        routes + flows,
    )
    return net


# --------------------------------------------------------------------------------------------
# Writing
# --------------------------------------------------------------------------------------------

NETS = (ring_merge, highway_merge, curved_road, urban_intersection, rural_merge)


def _xml(root: str, xsd: str, lines: Sequence[str]) -> str:
    return "\n".join(
        [
            '<?xml version="1.0" encoding="UTF-8"?>',
            f'<{root} xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" '
            f'xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/{xsd}">',
            *lines,
            f"</{root}>",
            "",
        ]
    )


def render(net: Net) -> dict[str, str]:
    """Return the text of every file of `net`, keyed by file name."""
    n = net.name
    nodes = []
    for nid, ((x, y), kind) in net.nodes.items():
        extra = "".join(f' {k}="{v}"' for k, v in net.node_attrs.get(nid, {}).items())
        nodes.append(f'    <node id="{nid}" x="{fmt(x)}" y="{fmt(y)}" type="{kind}"{extra}/>')
    edges = []
    for e in net.edges:
        attrs = f'id="{e.id}" from="{e.src}" to="{e.dst}" type="{e.type}"'
        if e.num_lanes is not None:
            attrs += f' numLanes="{e.num_lanes}"'
        edges.append(f'    <edge {attrs} shape="{shape_attr(e.shape)}"/>')
    cons = [
        f'    <connection from="{a}" to="{b}" fromLane="{fl}" toLane="{tl}"/>'
        for a, b, fl, tl in net.connections
    ]
    types = ["    <type " + " ".join(f'{k}="{v}"' for k, v in t.items()) + "/>" for t in net.types]
    options = []
    for section, values in net.netconvert_options.items():
        options.append(f"    <{section}>")
        options += [f'        <{k} value="{v}"/>' for k, v in values.items()]
        options.append(f"    </{section}>")
    netccfg = _xml(
        "netconvertConfiguration",
        "netconvertConfiguration.xsd",
        [
            "    <input>",
            f'        <node-files value="{n}.nod.xml"/>',
            f'        <edge-files value="{n}.edg.xml"/>',
            f'        <connection-files value="{n}.con.xml"/>',
            f'        <type-files value="{n}.typ.xml"/>',
            "    </input>",
            "    <output>",
            f'        <output-file value="{n}.net.xml"/>',
            "    </output>",
            *options,
        ],
    )
    meta = {
        "description": net.description,
        "on_ramp_edges": net.on_ramp_edges,
        "off_ramp_edges": net.off_ramp_edges,
        "main_edges": net.main_edges,
    }
    return {
        f"{n}.nod.xml": _xml("nodes", "nodes_file.xsd", nodes),
        f"{n}.edg.xml": _xml("edges", "edges_file.xsd", edges),
        f"{n}.con.xml": _xml("connections", "connections_file.xsd", cons),
        f"{n}.typ.xml": _xml("types", "types_file.xsd", types),
        f"{n}.netccfg": netccfg,
        f"{n}.rou.xml": net.demand,
        "meta.json": json.dumps(meta, indent=2) + "\n",
    }


def write_all(out_dir: Path) -> list[Path]:
    """Write every net's sources under `out_dir/<name>/`; return the files written."""
    written = []
    for make in NETS:
        net = make()
        folder = out_dir / net.name
        folder.mkdir(parents=True, exist_ok=True)
        for fname, text in render(net).items():
            path = folder / fname
            path.write_text(text)
            written.append(path)
    return written


def main() -> None:
    """Command line: `python sumo_nets/write_sources.py [--out DIR]`."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=NETS_DIR, help="root folder (default: here)")
    args = parser.parse_args()
    for path in write_all(args.out):
        print(path)


if __name__ == "__main__":
    main()
