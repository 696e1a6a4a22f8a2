"""A simulated vehicle that flies what it is given, like an autopilot would (kinematic, simulated time).

The driver of :mod:`gdgaco_mav.experiments.flight` hands it what the daemon decided: a mission
(its route items as local waypoints with their mission seqs, made current from a given seq), a
flight mode (AUTO, BRAKE / LOITER / HOLD = stop, GUIDED to a point for climb/descend, RTL, LAND).
It knows nothing of the daemon. Motion:

* AUTO: straight to the current waypoint at cruise speed (3-D for a copter, on the terrain for a
  UGV), then the next; each reached waypoint is reported (``reached_seq``), as MISSION_ITEM_REACHED;
* stop modes: decelerate along the current velocity at ``decel_m_s2`` (ArduCopter BRAKE, Rover
  HOLD), then hold position;
* GUIDED target (climb/descend): vertical at the climb/descent rate, horizontal at cruise;
* RTL: back to home at cruise; LAND: down at the descent rate to the ground.

:meth:`SimVehicle.advance` returns the sampled track of the step, so the driver measures the
true separations along the way, not only at tick boundaries.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gdgaco_mav.config import VehicleProfile
from gdgaco_mav.energy.models import multirotor_edge_time_s
from gdgaco_mav.geo.terrain import Terrain

STOP_MODES = ("BRAKE", "LOITER", "HOLD")


@dataclass(frozen=True, slots=True)
class Waypoint:
    seq: int
    xyz_m: tuple[float, float, float]


class SimVehicle:
    """Kinematic vehicle (see the module docstring)."""

    def __init__(self, terrain: Terrain, profile: VehicleProfile, start_xyz_m: np.ndarray, *,
                 decel_m_s2: float | None = None) -> None:
        self.terrain = terrain
        self.profile = profile
        self.air = profile.is_air
        self.speed_m_s = float(profile.vehicle.cruise_speed_m_s)
        self.decel_m_s2 = float(decel_m_s2 if decel_m_s2 is not None else (2.5 if self.air else 1.0))
        self.pos = np.asarray(start_xyz_m, dtype=float).copy()
        if not self.air:
            self.pos[2] = float(terrain.height_at(self.pos[0], self.pos[1]))
        self.home = self.pos.copy()
        self.vel = np.zeros(3)
        self.mode = "HOLD"
        self.route: list[Waypoint] = []
        self.index = 0  #: current waypoint in ``route``
        self.reached_seq: int | None = None
        self.target: np.ndarray | None = None  #: GUIDED target
        self.done = False  #: the last waypoint reached in AUTO

    # --- what the driver commands ------------------------------------------------------------
    def load(self, route: list[Waypoint], current_seq: int) -> None:
        """A mission uploaded and ``current_seq`` made current (the first route item at or after it)."""
        self.route = list(route)
        self.index = next((i for i, w in enumerate(self.route) if w.seq >= current_seq), len(self.route) - 1)
        self.done = False

    def set_mode(self, mode: str, target_xyz_m: np.ndarray | None = None) -> None:
        self.mode = mode
        self.target = None if target_xyz_m is None else np.asarray(target_xyz_m, dtype=float).copy()

    @property
    def mission_seq(self) -> int | None:
        return self.route[self.index].seq if self.route else None

    # --- motion ------------------------------------------------------------------------------
    def advance(self, dt_s: float, substeps: int = 4) -> np.ndarray:
        """Move for ``dt_s``; the positions at ``substeps`` equal sub-steps (``(substeps, 3)``)."""
        out = np.empty((substeps, 3))
        h = dt_s / substeps
        for k in range(substeps):
            self._move(h)
            out[k] = self.pos
        return out

    def _move(self, dt: float) -> None:
        if self.mode in STOP_MODES:
            v = float(np.linalg.norm(self.vel))
            if v > 0:
                nv = max(0.0, v - self.decel_m_s2 * dt)
                step = 0.5 * (v + nv) * dt
                self.pos = self.pos + self.vel / v * step
                self.vel = self.vel / v * nv
        elif self.mode == "AUTO" and self.route and not self.done:
            self._toward(dt, np.asarray(self.route[self.index].xyz_m, dtype=float), waypoint=True)
        elif self.mode == "GUIDED" and self.target is not None:
            self._toward(dt, self.target, waypoint=False)
        elif self.mode == "RTL":
            self._toward(dt, self.home, waypoint=False)
        elif self.mode == "LAND":
            ground = float(self.terrain.height_at(self.pos[0], self.pos[1]))
            rate = self.profile.air.descent_rate_m_s if self.air else 0.0
            self.vel = np.array([0.0, 0.0, -rate])
            self.pos[2] = max(ground, self.pos[2] - rate * dt)
        else:
            self.vel = np.zeros(3)
        if not self.air:
            self.pos[2] = float(self.terrain.height_at(self.pos[0], self.pos[1]))

    def _toward(self, dt: float, goal: np.ndarray, *, waypoint: bool) -> None:
        remaining = dt
        while remaining > 1e-12:
            g = goal.copy()
            if not self.air:
                g[2] = self.pos[2]
            d = g - self.pos
            dist = float(np.linalg.norm(d))
            speed = self._segment_speed(d, dist)
            step = speed * remaining
            if dist <= step:
                self.pos = g
                remaining -= dist / speed
                self.vel = d / dist * speed if dist > 0 else np.zeros(3)
                if not waypoint:
                    self.vel = np.zeros(3)
                    return
                self.reached_seq = self.route[self.index].seq
                if self.index + 1 >= len(self.route):
                    self.done = True
                    self.vel = np.zeros(3)
                    return
                self.index += 1
                goal = np.asarray(self.route[self.index].xyz_m, dtype=float)
            else:
                self.vel = d / dist * speed
                self.pos = self.pos + self.vel * remaining
                return

    def _segment_speed(self, d: np.ndarray, dist: float) -> float:
        """Speed along ``d``: a copter's horizontal cruise and climb/descent rates (the same
        timing model as the validity checker); a UGV's cruise speed."""
        if not self.air or dist <= 0:
            return self.speed_m_s
        a = self.profile.air
        t = float(multirotor_edge_time_s(float(math.hypot(d[0], d[1])), float(d[2]), speed_m_s=self.speed_m_s,
                                         climb_rate_m_s=a.climb_rate_m_s, descent_rate_m_s=a.descent_rate_m_s))
        return dist / t if t > 0 else self.speed_m_s

    @property
    def speed_now_m_s(self) -> float:
        return float(math.sqrt(float(self.vel @ self.vel)))
