"""The landing phases of the flight sequence (companion.runtime.mission): the load is brought
above its take-off spot and lowered, the vehicle releases it (blending back to vehicle-only),
side-steps and descends; and after a mocap outage mid-move the vehicle-only brake and lowering.

A mixin of `FlightDirector`: it uses the director's state and helpers (``_plan``, ``_enter``,
``_held``, ``_vehicle``, ``_slung``, ``_blend``, ``_autoland``, ``_action``, ``finish``). Pure
logic, like the director.
"""

from __future__ import annotations

import math

from companion.runtime.mission_types import Demand, Plan, VehicleView, as_xyz, heading_of
from companion.trajectory.segment import Brake, Shifted, wrap_toward
from companion.trajectory.timewarp import smoothstep


class LandingPhases:
    """goto_land → lower → release → sidestep → descend → touchdown, and brake → lower_vehicle."""

    def _landing_step(self, ph: str, t: float, est, vehicle: VehicleView, dt: float) -> Demand | None:
        """The step of a landing phase; None if ``ph`` is not one."""
        c = self.cfg
        if ph == "goto_land":
            if t >= self._load_plan.t_end:
                self._enter(t, "lower")
                p = as_xyz(self._load_plan.traj.sample(t).p_ned_derivs[0])
                self._plan(self._load_plan, t, p, (p[0], p[1], self.ground_L_z + 0.03), 0.5 * c.climb_speed)
            elif t > self._load_plan.t_end + c.phase_timeout_s:
                self._autoland(t, "landing approach timed out")
            return self._slung(t)
        if ph == "brake":
            if t >= self._veh_plan.t_end + 1.0:
                why = getattr(self, "_brake_why", "mocap outage")
                self.event(t, "land_request", f"after {why}: vehicle-only landing")
                self._land_requests += 1
                self._land_reasons.append(why)
                self._enter(t, "lower_vehicle")
                p = as_xyz(est.p_Q_ned)
                self._plan(self._veh_plan, t, p, (p[0], p[1], self.ground_L_z - self._release_height()),
                           0.5 * c.climb_speed)
            return self._vehicle(t, est, dt)
        if ph == "lower_vehicle":
            resting = est.p_L_ned[2] > self.ground_L_z - 0.01 or not est.taut
            if t >= self._veh_plan.t_end and self._held("rest", resting, t, 0.2):
                self._enter(t, "sidestep")
                p = as_xyz(est.p_Q_ned)
                self._plan(self._veh_plan, t, p, (est.p_L_ned[0] + c.land_offset_m, est.p_L_ned[1], p[2]),
                           c.climb_speed)
            return self._vehicle(t, est, dt)
        if ph == "lower":
            resting = est.p_L_ned[2] > self.ground_L_z - 0.01
            if self._held("rest", resting or not est.taut, t, 0.2):
                self._enter(t, "release")
                p = as_xyz(est.p_Q_ned)
                self._plan(self._veh_plan, t, p, (p[0], p[1], self.ground_L_z - self._release_height()), c.climb_speed)
                return self._blend(t, est, dt, 1.0, seed="vehicle")
            if t > self._load_plan.t_end + c.phase_timeout_s:
                self._autoland(t, "lowering the load timed out")
            return self._slung(t)
        if ph == "release":
            if t - self.t_phase >= c.release_s and t >= self._veh_plan.t_end:
                self._enter(t, "sidestep")
                p = as_xyz(est.p_Q_ned)
                self._plan(self._veh_plan, t, p, (self.p_L0[0] + c.land_offset_m, self.p_L0[1], p[2]),
                           c.climb_speed)
                return self._vehicle(t, est, dt)
            return self._blend(t, est, dt, 1.0 - smoothstep(min(1.0, (t - self.t_phase) / c.release_s)))
        if ph in ("sidestep", "descend_direct"):
            if ph == "descend_direct" or t >= self._veh_plan.t_end:
                self._enter(t, "descend")
                p = as_xyz(est.p_Q_ned)
                self._plan(self._veh_plan, t, p, (p[0], p[1], self.ground_Q_z + 0.05), c.climb_speed)
            return self._vehicle(t, est, dt)
        if ph == "descend":
            v = est.v_Q_ned.tolist()
            down = est.p_Q_ned[2] > self.ground_Q_z - 0.03 and math.hypot(*v) < 0.15
            if self._held("touch", down, t, c.touchdown_hold_s):
                self._enter(t, "touchdown")
                return Demand("touchdown", "idle", action=self._action("disarm"))
            return self._vehicle(t, est, dt)
        if ph == "touchdown":
            if "disarm" in self._done_actions or not vehicle.armed:
                self.finish(t, "completed" if not self._land_reasons else f"landed early: {self._land_reasons[0]}")
                return Demand("done", "idle")
            return Demand(ph, "idle", action=self._action("disarm") if t >= self._retry_at else None)
        return None

    def _start_brake(self, t: float, est, why: str = "mocap outage") -> Demand:
        """After an outage mid-move (or a crash verdict of the exit rules, ``why``): the
        vehicle-only controller stops the vehicle from where it is, as it moves (`Brake`), with
        the load's weight in the feedforward, then lowers the load to the ground vehicle-only
        (``lower_vehicle``), side-steps and lands. Measured (in-process and SITL, circle, 300 ms
        blackout): handing the state after the level hover back to the slung-load law (resuming
        the track, braking the load, or a new hand-over) grew the swing until the thrust
        saturated; the vehicle-only path does not. Left open: why. After a geofence breach mid
        circle (SITL) the same held: the load's reference stopped along its path and then moved
        above the take-off spot by the slung-load law lost the load to the ground 2 flights of 3."""
        self._brake_why = why
        self._enter(t, "brake")
        v = est.v_Q_ned.tolist()
        T = max(1.0, 1.5 * math.sqrt(v[0] ** 2 + v[1] ** 2 + v[2] ** 2))
        self._yaw_ref = wrap_toward(self._yaw_ref, heading_of(est.R_ned_frd.tolist()))
        self._veh_plan = Plan(Shifted(Brake(as_xyz(est.p_Q_ned), v, self._yaw_ref, 0.0, T), t), t + T)
        self._w_taut = 1.0
        return self._vehicle(t, est, 0.0, seed="vehicle")

    def _release_height(self) -> float:
        """Vehicle height above the resting load [m] from which the side-step keeps the cable
        slack by 8 cm: sqrt((ℓ − 0.08)² − offset²), at most ℓ − 0.1."""
        ell, off = self.m.cable_length, self.cfg.land_offset_m
        r = ell - 0.08
        h = math.sqrt(r * r - off * off) if r > off else 0.1
        return max(0.1, min(ell - 0.1, h))

    def _plan_land(self, t: float, p_from) -> None:
        above = (self.p_L0[0], self.p_L0[1], self.ground_L_z - self.cfg.takeoff_lift_m)
        if self.hover_start:
            above = (self.p_L0[0], self.p_L0[1], self.p_L0[2])
        self._plan(self._load_plan, t, p_from, above, self.cfg.move_speed)
