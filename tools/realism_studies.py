"""The published driving studies `tools.realism` compares with: citations and figures."""

from __future__ import annotations

G_ACC = 9.81

REFERENCES = {
    "green": (
        'Green (2000), "How long does it take to stop? Methodological analysis of driver '
        'perception-brake times", Transportation Human Factors 2(3), 195-216',
        "https://tr.scribd.com/document/414392079/Green-2000-pdf",
    ),
    "markkula": (
        'Markkula, Engström, Lodin, Bargman, Victor (2016), "A farewell to brake reaction '
        'times? Kinematics-dependent brake response in naturalistic rear-end emergencies", '
        "Accident Analysis and Prevention 95, 209-226 (116 crashes, 241 near-crashes)",
        "http://120.26.44.124:3004/details/1/884149508",
    ),
    "hundred_car": (
        '"Naturalistic driver behaviour in response to the multi-sensory experience of '
        'rear-end collisions", Proceedings of the HFES Annual Meeting (100-Car study, the '
        "struck drivers of rear-end collisions)",
        "https://discovery.researcher.life/article/naturalistic-driver-behaviour-in-response-"
        "to-the-multi-sensory-experience-of-rear-end-collisions/e1ec9beb68163392844d6bf6c431cdd3",
    ),
    "wood_zhang": (
        'Wood, Zhang (2017), "Evaluating relationships between perception-reaction times, '
        'emergency deceleration rates, and crash outcomes using naturalistic driving data", '
        "MPC 17-338 (SHRP2); its range of deceleration rates as cited by a later study",
        "https://staging.scite.ai/reports/evaluating-relationships-between-perception-"
        "reaction-times-PQnPwXO0",
    ),
    "dinakar": (
        'Dinakar, Muttart (2019), "Driver behavior in left turn across path from opposite '
        'direction crash and near crash events from SHRP2 naturalistic driving", SAE '
        "2019-01-0414 (122 events; the shares as computed by Peck from its data)",
        "http://lightpointdata.com/20231215-naturalistic-braking-data",
    ),
    "weir": (
        'Weir, McRuer (1976), "Review and correlation of driver/vehicle data", SAE 766060: '
        "drivers at 50 mph swerving round a box dropped in the road (61 tests), as summarised "
        "by MFES",
        "https://mfes.com/avoidance.html",
    ),
    "start_up": (
        "An analytical start-up loss delay model for queues of human-driven and automated "
        "vehicles at signalised intersections, its field observations (human drivers' "
        "start-up reaction 2.05 s on average)",
        "https://synapsesocial.com/ar/papers/699a9d50482488d673cd32da",
    ),
    "lee": (
        "Lee, Olsen, Wierwille (2004), naturalistic lane changes of 16 commuters (8,667 lane "
        "changes; DOT HS 809 702)",
        "http://globalauthorid.com/WebPortal/ArticleView?wd=FA07B4B65EA61D190A75035FD1220F1AEEAD"
        "CA3C151A33023DB76DA81D2E4CF8",
    ),
}
"""Published figures the report compares with: (citation, where it was read)."""

REACTION_RANGE = (0.7, 1.5)
"""Brake reaction times (s): Green (2000), 0.70-0.75 s for a fully expected signal to 1.5 s
for a surprise; the 100-Car struck drivers' 0.90 s lies between; Markkula et al.: braking
typically starts within a second of the urgency threshold."""
DECEL_RANGE = (0.23 * G_ACC, 1.09 * G_ACC)
"""Peak emergency decelerations (m/s^2): the smallest and largest of SHRP2's 2,971 drivers
(Wood and Zhang)."""
HUNDRED_CAR_DECEL = (0.50 * G_ACC, 0.27 * G_ACC)
"""100-Car: braking intensity 0.50 g, SD 0.27."""
DINAKAR_SHARES = {0.4: 100, 0.5: 99, 0.6: 90, 0.7: 58, 0.8: 30}
"""SHRP2 LTAP/OD braking through drivers: % reaching each deceleration (g)."""
WEIR_LAT = (0.44 * G_ACC, 0.14 * G_ACC, 0.15 * G_ACC, 0.72 * G_ACC)
"""Evasive swerve lateral acceleration: mean, SD, 5th and 95th percentile (m/s^2)."""


def cite(key: str) -> str:
    """A markdown citation with its link."""
    text, url = REFERENCES[key]
    return f"{text} ([source]({url}))"
