"""The landing phases of the flight sequence (companion.runtime.mission): the load is brought
above its take-off spot and lowered, the vehicle releases it (blending back to vehicle-only),
side-steps and descends; and after a mocap outage or a crash verdict mid-move the vehicle-only
brake and lowering.

`Landing` is a part the director owns. It reads each step's `StepInput` and the take-off `Site`;
it plans on the shared `References`, changes phase on the `PhaseClock`, asks for the disarm
through `Actions`, and ends the mission through the ``finish`` it is given; each handler returns
the Demand to fly. It keeps why the landing started (``reasons``, the land requests). Pure logic,
like the director.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from companion.control.types import VehicleModel
from companion.runtime.mission_types import (
    Action,
    Actions,
    Demand,
    Exit,
    Handler,
    MissionConfig,
    Mode,
    Phase,
    PhaseClock,
    Plan,
    References,
    Site,
    StepInput,
    as_xyz,
    heading_of,
)
from companion.trajectory.segment import Brake, Shifted, wrap_toward
from companion.trajectory.timewarp import smoothstep


class Landing:
    """goto_land → lower → release → sidestep → descend → touchdown; descend_direct → descend (a
    landing from a vehicle-only phase); brake → lower_vehicle → sidestep."""

    def __init__(self, model: VehicleModel, cfg: MissionConfig, clock: PhaseClock, refs: References,
                 actions: Actions, site: Site, finish: Callable[[float, str], None]) -> None:
        self.m, self.cfg, self.clock, self.refs, self.actions, self.site = model, cfg, clock, refs, actions, site
        self._finish = finish
        self.reasons: list[str] = []  # why the landing was requested, in order (the first is the exit's)
        self._brake_why = "mocap outage"
        self._land_move: object | None = None  # the load's move above the take-off spot, once planned

    def handlers(self) -> dict[Phase, Handler]:
        return {Phase.GOTO_LAND: self.goto_land, Phase.LOWER: self.lower, Phase.RELEASE: self.release,
                Phase.SIDESTEP: self.sidestep, Phase.DESCEND_DIRECT: self.sidestep, Phase.DESCEND: self.descend,
                Phase.TOUCHDOWN: self.touchdown, Phase.BRAKE: self.brake, Phase.LOWER_VEHICLE: self.lower_vehicle}

    @property
    def requests(self) -> int:
        """How many times a landing was requested."""
        return len(self.reasons)

    def note_request(self, reason: str) -> None:
        self.reasons.append(reason)

    # ---- the phases -------------------------------------------------------------------------
    def goto_land(self, s: StepInput) -> Demand:
        """Slung-load: the load moves above its take-off spot, then is lowered. Entered by a land
        request (Ctrl-C, a limit, an outage's deferred request) without that move planned, the
        reference in force is flown until it is at rest (at once for a hold: a ``companion goto``
        hold of unbounded length, a hand-over) and the move is planned from there."""
        t, refs = s.t, self.refs
        if refs.load_plan.traj is not self._land_move and refs.load_plan.traj is not None:
            r = refs.load_plan.traj.sample(t)
            d = r.p_ned_derivs
            if max(abs(float(x)) for x in (*d[1], *d[2])) < 1e-6:  # [m/s, m/s²] at rest
                self.plan_land(t, as_xyz(d[0]))
        if t >= refs.load_plan.t_end:
            assert refs.load_plan.traj is not None  # planned on entering goto_land
            self.clock.enter(t, Phase.LOWER)
            p = as_xyz(refs.load_plan.traj.sample(t).p_ned_derivs[0])
            refs.plan(refs.load_plan, t, p, (p[0], p[1], self.site.ground_L_z + 0.03), 0.5 * self.cfg.climb_speed)
        elif t > refs.load_plan.t_end + self.cfg.phase_timeout_s:
            self.clock.autoland(t, "landing approach timed out")
        return refs.fly_slung()

    def lower(self, s: StepInput) -> Demand:
        """Slung-load: the load is lowered until it rests (on the ground, or the cable slack)."""
        t, est, c, refs = s.t, s.state, self.cfg, self.refs
        resting = est.p_L_ned[2] > self.site.ground_L_z - 0.01
        if self.clock.held("rest", resting or not est.taut, t, 0.2):
            self.clock.enter(t, Phase.RELEASE)
            p = as_xyz(est.p_Q_ned)
            refs.plan(refs.veh_plan, t, p, (p[0], p[1], self.site.ground_L_z - self.release_height()), c.climb_speed)
            return refs.fly_blend(est, s.dt, 1.0, seed=Mode.VEHICLE)
        if t > refs.load_plan.t_end + c.phase_timeout_s:
            self.clock.autoland(t, "lowering the load timed out")
        return refs.fly_slung()

    def release(self, s: StepInput) -> Demand:
        """Blend slung-load → vehicle over ``release_s`` while the vehicle descends to the release
        height, then side-step away from the load's take-off spot."""
        t, est, c, refs = s.t, s.state, self.cfg, self.refs
        if t - self.clock.t_phase >= c.release_s and t >= refs.veh_plan.t_end:
            self.clock.enter(t, Phase.SIDESTEP)
            p = as_xyz(est.p_Q_ned)
            p_L0 = self.site.p_L0
            refs.plan(refs.veh_plan, t, p, (p_L0[0] + c.land_offset_m, p_L0[1], p[2]), c.climb_speed)
            return refs.fly_vehicle(est, s.dt)
        return refs.fly_blend(est, s.dt, 1.0 - smoothstep(min(1.0, (t - self.clock.t_phase) / c.release_s)))

    def sidestep(self, s: StepInput) -> Demand:
        """Vehicle-only: at the end of the side-step (at once from descend_direct), descend to
        ``ground_Q_z`` + 5 cm."""
        t, est, refs = s.t, s.state, self.refs
        if self.clock.phase == Phase.DESCEND_DIRECT or t >= refs.veh_plan.t_end:
            self.clock.enter(t, Phase.DESCEND)
            p = as_xyz(est.p_Q_ned)
            refs.plan(refs.veh_plan, t, p, (p[0], p[1], self.site.ground_Q_z + 0.05), self.cfg.climb_speed)
        return refs.fly_vehicle(est, s.dt)

    def descend(self, s: StepInput) -> Demand:
        """Vehicle-only; touchdown (within 3 cm of the ground, slower than 0.15 m/s, for
        ``touchdown_hold_s``) → idle and disarm."""
        t, est = s.t, s.state
        v = est.v_Q_ned.tolist()
        down = est.p_Q_ned[2] > self.site.ground_Q_z - 0.03 and math.hypot(*v) < 0.15
        if self.clock.held("touch", down, t, self.cfg.touchdown_hold_s):
            self.clock.enter(t, Phase.TOUCHDOWN)
            return Demand(Phase.TOUCHDOWN, Mode.IDLE, action=self.actions.request(Action.DISARM))
        return self.refs.fly_vehicle(est, s.dt)

    def touchdown(self, s: StepInput) -> Demand:
        """Idle until disarmed (the disarm retried after a refusal); then the mission ends:
        completed, or ``landed early: <the first land request's reason>``."""
        t = s.t
        if Action.DISARM in self.actions.done or not s.vehicle.armed:
            self._finish(t, Exit.COMPLETED if not self.reasons else f"{Exit.LANDED_EARLY}: {self.reasons[0]}")
            return Demand(Phase.DONE, Mode.IDLE)
        retry = t >= self.actions.retry_at
        return Demand(Phase.TOUCHDOWN, Mode.IDLE, action=self.actions.request(Action.DISARM) if retry else None)

    def brake(self, s: StepInput) -> Demand:
        """Vehicle-only stop (`start_brake`); 1 s after it, lower the load vehicle-only."""
        t, est, refs = s.t, s.state, self.refs
        if t >= refs.veh_plan.t_end + 1.0:
            why = self._brake_why
            self.clock.event(t, "land_request", f"after {why}: vehicle-only landing")
            self.note_request(why)
            self.clock.enter(t, Phase.LOWER_VEHICLE)
            p = as_xyz(est.p_Q_ned)
            refs.plan(refs.veh_plan, t, p, (p[0], p[1], self.site.ground_L_z - self.release_height()),
                      0.5 * self.cfg.climb_speed)
        return refs.fly_vehicle(est, s.dt)

    def lower_vehicle(self, s: StepInput) -> Demand:
        """Vehicle-only descent to the release height; the load resting (or the cable slack) for
        0.2 s → side-step from where the load is."""
        t, est, refs = s.t, s.state, self.refs
        resting = est.p_L_ned[2] > self.site.ground_L_z - 0.01 or not est.taut
        if t >= refs.veh_plan.t_end and self.clock.held("rest", resting, t, 0.2):
            self.clock.enter(t, Phase.SIDESTEP)
            p = as_xyz(est.p_Q_ned)
            refs.plan(refs.veh_plan, t, p, (est.p_L_ned[0] + self.cfg.land_offset_m, est.p_L_ned[1], p[2]),
                      self.cfg.climb_speed)
        return refs.fly_vehicle(est, s.dt)

    # ---- entering a landing -----------------------------------------------------------------
    def start_brake(self, t: float, est, why: str = "mocap outage") -> Demand:
        """After an outage mid-move (or a crash verdict of the exit rules, ``why``): the
        vehicle-only controller stops the vehicle from where it is, as it moves (`Brake`, over
        T = max(1, 1.5 |v_Q|) s), with the load's weight in the feedforward, then lowers the load
        to the ground vehicle-only (``lower_vehicle``), side-steps and lands. Handing the state
        after the level hover back to the slung-load law instead (resuming the track, braking the
        load, or a new hand-over) grew the swing until the thrust saturated (in-process and SITL,
        circle, 300 ms blackout); the vehicle-only path does not (why is an open question). After
        a geofence breach mid circle (SITL), moving the load above its take-off spot by the
        slung-load law lost it to the ground 2 flights of 3."""
        refs = self.refs
        self._brake_why = why
        self.clock.enter(t, Phase.BRAKE)
        v = est.v_Q_ned.tolist()
        T = max(1.0, 1.5 * math.sqrt(v[0] ** 2 + v[1] ** 2 + v[2] ** 2))
        refs.yaw_ref = wrap_toward(refs.yaw_ref, heading_of(est.R_ned_frd.tolist()))
        refs.veh_plan = Plan(Shifted(Brake(as_xyz(est.p_Q_ned), v, refs.yaw_ref, 0.0, T), t), t + T)
        refs.w_taut = 1.0
        return refs.fly_vehicle(est, 0.0, seed=Mode.VEHICLE)

    def plan_land(self, t: float, p_from) -> None:
        """The load's move from ``p_from`` [m, NED] to ``takeoff_lift_m`` above its take-off spot
        (to where it started, for an airborne start)."""
        p_L0 = self.site.p_L0
        above = (p_L0[0], p_L0[1], self.site.ground_L_z - self.cfg.takeoff_lift_m)
        if self.site.hover_start:
            above = (p_L0[0], p_L0[1], p_L0[2])
        self.refs.plan(self.refs.load_plan, t, p_from, above, self.cfg.move_speed)
        self._land_move = self.refs.load_plan.traj

    def release_height(self) -> float:
        """Vehicle height above the resting load [m] from which the side-step keeps the cable
        slack by 8 cm: sqrt((ℓ − 0.08)² − offset²), at most ℓ − 0.1 (at least 0.1)."""
        ell, off = self.m.cable_length, self.cfg.land_offset_m
        r = ell - 0.08
        h = math.sqrt(r * r - off * off) if r > off else 0.1
        return max(0.1, min(ell - 0.1, h))
