"""Staged scenarios on the bundled `highway_merge`: a target and one hazard vehicle, no traffic.

`highway_merge` edges: `main_up` (3 lanes, x 0..1500 m), `main_acc` (4 lanes: lane 0 is the
acceleration lane, x 1500..1800 m), `main_down`. Both vehicles depart at 4 s at 25 m/s with no
driver imperfection, so the hazard search (from 5 s on) finds exactly one candidate.
"""

from __future__ import annotations

from pathlib import Path

from cosim import nets
from cosim.nets import NetSpec

VTYPE = (
    '<vType id="staged" vClass="passenger" length="4.5" width="1.8" maxSpeed="40" accel="2.6" '
    'decel="4.5" emergencyDecel="9" sigma="0" tau="1.0" speedFactor="1"/>'
)

LAYOUTS = {
    # conflict: (route edges, target lane, target pos, hazard lane, hazard pos)
    "rear_end": ("main_up main_acc main_down", 1, 200.0, 1, 230.0),
    "cut_in": ("main_up main_acc main_down", 1, 200.0, 2, 215.0),
    "merge": ("main_acc main_down", 1, 5.0, 0, 20.0),
}


def staged_net(conflict: str, folder: Path) -> NetSpec:
    """`highway_merge` with only the target `ego` and the hazard `intruder` of `conflict`."""
    edges, t_lane, t_pos, h_lane, h_pos = LAYOUTS[conflict]
    routes = folder / f"staged_{conflict}.rou.xml"
    routes.write_text(
        f"""<routes>
    {VTYPE}
    <route id="r" edges="{edges}"/>
    <vehicle id="ego" type="staged" route="r" depart="4" departLane="{t_lane}" departPos="{t_pos}" departSpeed="25"/>
    <vehicle id="intruder" type="staged" route="r" depart="4" departLane="{h_lane}" departPos="{h_pos}" departSpeed="25"/>
</routes>
"""
    )
    return nets.with_routes(nets.bundled("highway_merge"), routes)
