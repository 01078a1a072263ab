"""Flight-log records of the real-time loop (companion.runtime.flight): one `FlightRecorder`
turns a control step's values into the /state /reference /control /timing /setpoint records,
the vehicle's status into /vehicle, and the director's events into /event, on the topics of
companion.runtime.flightlog_topics. Every call is a no-op without a log."""

from __future__ import annotations

from slungload_core.geometry.so3 import R_to_quat

_LANDED = {"undefined": 0, "on_ground": 1, "in_air": 2, "takeoff": 3, "landing": 4}  # MAV_LANDED_STATE


_Z3 = (0.0, 0.0, 0.0)


class FlightRecorder:
    __slots__ = ("flog", "curve", "frame_bytes", "_ev_logged")

    def __init__(self, flog, curve, *, frame_bytes: int = 51) -> None:
        """``flog``: a FlightLog or None; ``curve``: the ThrustCurve (for normalized thrust);
        ``frame_bytes``: SET_ATTITUDE_TARGET frame size (51 B, 64 B signed)."""
        self.flog, self.curve, self.frame_bytes = flog, curve, frame_bytes
        self._ev_logged = 0

    def events(self, events: list) -> None:
        """Write the director's events not yet written."""
        if self.flog is None:
            return
        for (t, kind, text) in events[self._ev_logged:]:
            self.flog.write("/event", t, {"t": t, "kind": kind, "text": text})
        self._ev_logged = len(events)

    def step(self, t, dem, est, out, w, thrust_n, sent, *, seq, compute_s, a2s, period_s, overrun,
             frame_age_s) -> None:
        f = self.flog
        if f is None:
            return
        u = float(self.curve.to_norm(thrust_n))
        if est is not None:
            f.write("/state", t, {
                "t": t, "phase": dem.phase, "p_L_ned": est.p_L_ned.tolist(), "v_L_ned": est.v_L_ned.tolist(),
                "p_Q_ned": est.p_Q_ned.tolist(), "v_Q_ned": est.v_Q_ned.tolist(), "q": est.q_ned.tolist(),
                "omega_L": est.omega_L_ned.tolist(), "quat_ned_frd": R_to_quat(est.R_ned_frd).tolist(),
                "omega_frd": est.omega_frd.tolist()})
        if dem.ref_load is not None:
            r = dem.ref_load.sample(t)
            f.write("/reference", t, {"t": t, "p_L_ref_ned": r.p_ned_derivs[0].tolist(), "v_L_ref_ned": r.p_ned_derivs[1].tolist(),
                                      "a_L_ref_ned": r.p_ned_derivs[2].tolist(), "yaw_ref": float(r.yaw_derivs[0])})
        if out is not None:
            x = out.extra
            f.write("/control", t, {
                "t": t, "phase": dem.phase, "controller": dem.mode, "thrust_n": thrust_n, "thrust_norm": u,
                "omega_cmd_frd": list(w), "omega_d_frd": out.omega_d_frd.tolist(), "q_d": out.q_d.tolist(),
                "R_d_quat": R_to_quat(out.R_d_ned_frd).tolist(), "delta_hat_frd": out.delta_hat_frd.tolist(),
                "f_load_ned": list(x.get("f_load_ned", _Z3)), "f_vehicle_ned": list(x.get("f_vehicle_ned", _Z3)),
                "drag_c_load": float(x.get("c_load", 0.0)), "drag_c_vehicle": float(x.get("c_vehicle", 0.0)),
                "wind_ned": list(x.get("wind_ned", _Z3)),
                "psi_att": float(out.psi_att), "e_x": out.e_x.tolist(), "e_q": out.e_q.tolist(),
                "taut": bool(est.taut) if est is not None else False})
        f.write("/timing", t, {"t": t, "compute_s": compute_s, "arrival_to_send_s": a2s, "period_s": period_s,
                               "overrun": overrun, "frame_age_s": frame_age_s})
        f.write("/setpoint", t, {"t": t, "seq": seq, "omega_frd": list(w), "thrust_norm": u, "sent": bool(sent),
                                 "bytes": self.frame_bytes if sent else 0})

    def vehicle(self, t: float, st) -> None:
        if self.flog is None:
            return
        self.flog.write("/vehicle", t, {"t": t, "armed": bool(st.armed), "mode": str(st.mode),
                                        "landed_state": _LANDED.get(str(st.landed_state), 0),
                                        "battery_v": float(st.battery_v or 0.0), "link_alive": bool(st.link_alive)})
