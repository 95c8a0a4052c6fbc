"""References: the protocol a path follows, expression paths and the inner-loop setpoint.

:mod:`.base` defines the reference protocol (``derivatives(t)``; optional ``evaluate``,
``heading`` and ``end_time``) and :class:`Setpoint`; :mod:`.trajectories` the paper's
references (Eq 53-55) and any pair of expressions in ``t``, parsed by the whitelist parser
of :mod:`.expressions`; :mod:`.waypoints` routes through waypoints (CSV files, built-in
routes), from rest to rest, with stops, dwells, reverse segments and turns on the spot.
"""

from .base import (
    HEADING_COLUMN,
    NO_HEADING,
    ORDER,
    REF_WIDTH,
    REST_SPEED,
    SINGULAR_HEADING_RATE,
    Reference,
    Setpoint,
    check_reference,
    describe_reference,
    is_setpoint,
    path_end_time,
    reference_at,
    reference_name,
    reference_row,
    sample_reference,
    singular_times,
)
from .expressions import ExpressionError, parse_expression
from .trajectories import TRAJECTORIES, Trajectory, make_trajectory
from .waypoints import (
    ROUTES,
    WaypointError,
    WaypointPath,
    from_waypoints,
    make_route,
    read_waypoints,
    route_from_csv,
)

__all__ = [
    "ORDER",
    "Reference",
    "Setpoint",
    "check_reference",
    "describe_reference",
    "is_setpoint",
    "reference_at",
    "reference_name",
    "reference_row",
    "sample_reference",
    "singular_times",
    "SINGULAR_HEADING_RATE",
    "REST_SPEED",
    "NO_HEADING",
    "REF_WIDTH",
    "HEADING_COLUMN",
    "path_end_time",
    "ExpressionError",
    "parse_expression",
    "TRAJECTORIES",
    "Trajectory",
    "make_trajectory",
    "ROUTES",
    "WaypointError",
    "WaypointPath",
    "from_waypoints",
    "make_route",
    "read_waypoints",
    "route_from_csv",
]
