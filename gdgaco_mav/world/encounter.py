"""Encounter geometry: collision cone, collision distance index, closest point of approach.

Pure functions on positions and velocities in the local frame (metres, m/s, seconds), after the
paper's §2.3 (collision cone of Luh & Liu 2007, collision distance index eq. 12) and ArduPilot's
AP_Avoidance (closest approach time, then horizontal and vertical miss at that time).

Conventions: the *vehicle* is at ``p_v`` moving at ``v_v``, the *obstacle* at ``p_o`` moving at
``v_o``, both at the same instant. Arrays of shape ``(..., 2)`` (horizontal) or ``(..., 3)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


def collision_distance_index(distance_m: float, obstacle_speed_m_s: float, dt_s: float = 1.0) -> float:
    """C_Id = d(V_i, Ob_i) / (V_Ob · Δt), eq. 12. An obstacle at rest is no threat (→ inf).

    Low values are imminent: with Δt = 1 s, C_Id is the number of seconds the obstacle needs to
    cover the distance between it and the vehicle.
    """
    if dt_s <= 0:
        raise ValueError(f"dt_s must be > 0, got {dt_s!r}")
    if obstacle_speed_m_s <= 0.0:
        return math.inf
    return max(distance_m, 0.0) / (obstacle_speed_m_s * dt_s)


def in_collision_cone(p_v: np.ndarray, v_v: np.ndarray, p_o: np.ndarray, v_o: np.ndarray,
                      radius_m: float | np.ndarray) -> np.ndarray:
    """Is the relative velocity inside the collision cone of the obstacle's safety circle?

    The cone has its apex at the vehicle and is tangent to the circle (sphere in 3-D) of
    ``radius_m`` (the sum of the safety radii) around the obstacle. The vehicle is on a
    collision course iff ``v_v - v_o`` points into it, i.e. the relative straight-line motion
    passes within ``radius_m`` of the obstacle *ahead* (not behind). Already inside the circle
    counts as in the cone. Works on stacked inputs (``(..., d)``), returns a bool array.
    """
    rel_p = np.asarray(p_o, dtype=float) - np.asarray(p_v, dtype=float)
    rel_v = np.asarray(v_v, dtype=float) - np.asarray(v_o, dtype=float)
    r = np.asarray(radius_m, dtype=float)
    dist2 = np.sum(rel_p * rel_p, axis=-1)
    speed2 = np.sum(rel_v * rel_v, axis=-1)
    along = np.sum(rel_p * rel_v, axis=-1)
    inside = dist2 <= r * r
    # angle between rel_v and rel_p below the half-angle asin(r/|p|) ⇔ along > 0 and
    # along² > (|p|² − r²)·|v|²  (squared form: no division, no arcsin)
    with np.errstate(invalid="ignore"):
        ahead = (along > 0) & (along * along > (dist2 - r * r) * speed2)
    return inside | (ahead & (speed2 > 0))


@dataclass(frozen=True, slots=True, kw_only=True)
class Approach:
    """Closest point of approach: when, and how far apart horizontally and vertically."""

    t_s: float  #: time of closest approach (absolute, same clock as the inputs)
    horizontal_m: float  #: horizontal centre distance at t_s
    vertical_m: float  #: |vertical centre distance| at t_s
    distance_m: float  #: 3-D centre distance at t_s
    segment: int = -1  #: index of the route segment (route functions), else -1


def closest_approach(p_v, v_v, p_o, v_o, *, t0_s: float = 0.0, horizon_s: float = math.inf,
                     horizontal_only: bool = False) -> Approach:
    """Closest approach of two constant-velocity points from ``t0_s`` over ``horizon_s`` seconds.

    The time minimises the 3-D distance (or the horizontal one with ``horizontal_only``, for
    obstacles of unbounded height); horizontal and vertical misses are taken at that time.
    Diverging objects have their closest approach now (``t_s == t0_s``).
    """
    p_v, v_v, p_o, v_o = (np.asarray(a, dtype=float).reshape(3) for a in (p_v, v_v, p_o, v_o))
    dp = p_o - p_v
    dv = v_o - v_v
    k = 2 if horizontal_only else 3
    dv2 = float(dv[:k] @ dv[:k])
    tau = 0.0 if dv2 == 0.0 else -float(dp[:k] @ dv[:k]) / dv2
    tau = min(max(tau, 0.0), horizon_s)
    d = dp + dv * tau
    return Approach(t_s=t0_s + tau, horizontal_m=float(math.hypot(d[0], d[1])), vertical_m=float(abs(d[2])),
                    distance_m=float(np.linalg.norm(d)), segment=-1)


def route_approach(route_xyz_m: np.ndarray, route_t_s: np.ndarray, p_o, v_o, t_o_s: float = 0.0, *,
                   horizontal_only: bool = False) -> Approach:
    """Closest approach of a constant-velocity obstacle to a timed route (polyline).

    ``route_xyz_m`` (N, 3) are the positions the vehicle passes at times ``route_t_s`` (N,),
    strictly increasing; between them it moves in a straight line at constant speed. The obstacle
    is at ``p_o`` at time ``t_o_s`` and moves at ``v_o``. On each segment the relative motion is
    linear, so the minimum is exact (closed form per segment, then the least over segments).
    A single point (N = 1) is a vehicle at rest there at that instant.
    """
    P = np.asarray(route_xyz_m, dtype=float).reshape(-1, 3)
    T = np.asarray(route_t_s, dtype=float).reshape(-1)
    if len(P) != len(T) or len(P) == 0:
        raise ValueError("route_xyz_m and route_t_s must be non-empty and of equal length")
    p_o = np.asarray(p_o, dtype=float).reshape(3)
    v_o = np.asarray(v_o, dtype=float).reshape(3)
    k = 2 if horizontal_only else 3
    if len(P) == 1:
        o = p_o + v_o * (T[0] - t_o_s)
        d = o - P[0]
        return Approach(t_s=float(T[0]), horizontal_m=float(math.hypot(d[0], d[1])), vertical_m=float(abs(d[2])),
                        distance_m=float(np.linalg.norm(d)), segment=0)
    dt = np.diff(T)
    if np.any(dt <= 0):
        raise ValueError("route_t_s must be strictly increasing")
    vel = np.diff(P, axis=0) / dt[:, None]  # vehicle velocity per segment
    o0 = p_o + v_o * (T[:-1, None] - t_o_s)  # obstacle at each segment start
    dp = o0 - P[:-1]  # relative position at segment start
    dv = v_o - vel  # relative velocity per segment
    dv2 = np.sum(dv[:, :k] ** 2, axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        tau = np.where(dv2 > 0, -np.sum(dp[:, :k] * dv[:, :k], axis=1) / dv2, 0.0)
    tau = np.clip(tau, 0.0, dt)
    d = dp + dv * tau[:, None]
    metric = np.sum(d[:, :k] ** 2, axis=1)
    i = int(np.argmin(metric))
    return Approach(t_s=float(T[i] + tau[i]), horizontal_m=float(math.hypot(d[i, 0], d[i, 1])),
                    vertical_m=float(abs(d[i, 2])), distance_m=float(np.linalg.norm(d[i])), segment=i)


def route_from(route_xyz_m: np.ndarray, route_t_s: np.ndarray, now_s: float) -> tuple[np.ndarray, np.ndarray]:
    """The part of a timed route from ``now_s`` on (the first point interpolated at ``now_s``)."""
    P = np.asarray(route_xyz_m, dtype=float).reshape(-1, 3)
    T = np.asarray(route_t_s, dtype=float).reshape(-1)
    if now_s <= T[0]:
        return P, T
    if now_s >= T[-1]:
        return P[-1:], np.array([now_s])
    j = int(np.searchsorted(T, now_s, side="right"))  # T[j-1] <= now < T[j]
    f = (now_s - T[j - 1]) / (T[j] - T[j - 1])
    here = P[j - 1] + f * (P[j] - P[j - 1])
    if f == 0.0:
        return P[j - 1:], T[j - 1:]
    return np.vstack([here, P[j:]]), np.concatenate([[now_s], T[j:]])
