"""What `companion status|arm|disarm|kill` report, gathered once into one dict (the ``--json``
object) and printed from it as a short aligned table for a person (`status_table`), so the
two never disagree.

    report = vehicle_report(link, info, cfg, t_connect)      # vehicle, mode, battery, link
    watch = MocapWatch(cfg); ...; report["mocap"] = watch.result(1.0)
    print(status_table(report))

Units: times [s], rates [Hz], battery [V] and percent in the table (the JSON keeps the
link's fraction ``battery_remaining`` in [0, 1]); bytes [B/s]. The fixes named come from
`companion.hints`.
"""

from __future__ import annotations

import threading
import time
from typing import Any

from companion.hints import PX4_OBL_ACTIONS, fix_text, hint_text

MOCAP_WAIT_S = 1.0  # [s] how long `companion status` listens to the mocap input
LINK_WAIT_S = 1.0  # [s] and measures the link (heartbeats, bytes in) after it connected


def _num(x: Any, fmt: str, unit: str = "", none: str = "?") -> str:
    return none if x is None else f"{x:{fmt}}{unit}"


# ---------------------------------------------------------------------------- gathering


def vehicle_report(link: Any, info: Any, cfg: Any, t_connect: float, *, preflight: list[str] | None = None,
                   base: Any = None, clock=time.monotonic) -> dict:
    """The status dict of a connected link: today's keys of `companion status` (armed, mode,
    landed_state, battery_v, battery_remaining [0, 1], heartbeat_age_s, failsafe, altitude_m,
    preflight, statustexts) and ``vehicle``, ``link``, ``params``. ``t_connect`` [s, clock]
    and ``base`` (the link's `LinkStats` then, or None): the measured rates are over the time
    since (heartbeats and bytes received since ``base``)."""
    st = link.status()
    stats = link.stats()
    lc = cfg.link
    span = max(clock() - t_connect, 1e-3)
    hb0, in0 = (base.heartbeats_received, base.bytes_in) if base is not None else (0, 0)
    from companion.link.accounting import SETPOINT_BYTES

    out: dict[str, Any] = {
        "armed": st.armed, "mode": st.mode, "landed_state": st.landed_state, "battery_v": st.battery_v,
        "battery_remaining": st.battery_remaining, "heartbeat_age_s": round(st.heartbeat_age_s, 3),
        "failsafe": st.failsafe, "altitude_m": st.altitude_m, "preflight": preflight,
        "statustexts": [s.text for s in st.statustexts][-5:],
        "vehicle": {"autopilot": info.autopilot, "sysid": info.sysid, "compid": info.compid,
                    "firmware": info.firmware},
        "link": {"url": getattr(link, "cfg", None) and link.cfg.url, "backend": lc.backend,
                 "rate_hz": lc.rate_hz, "budget_bytes_s": lc.budget_bytes_s,
                 "stream_bytes_s": round(lc.rate_hz * SETPOINT_BYTES, 1),
                 "measured": {"over_s": round(span, 3),
                              "heartbeats_per_s": round((stats.heartbeats_received - hb0) / span, 2),
                              "bytes_in_per_s": round((stats.bytes_in - in0) / span, 1),
                              "bytes_out_per_s": stats.bytes_per_s_out,
                              "setpoints_sent": stats.sent, "over_budget_s": stats.over_budget_s,
                              "estimated": stats.estimated_bytes}},
        "params": dict(getattr(link, "vehicle_params", {}) or {}),
    }
    return out


def read_failsafe_params(link: Any, autopilot: str) -> None:
    """Read the offboard-loss parameters the status shows into ``link.vehicle_params`` (PX4
    COM_OF_LOSS_T / COM_OBL_RC_ACT are read by preflight already; ArduPilot GUID_TIMEOUT);
    silently skipped where the backend cannot read parameters (MAVSDK)."""
    read = getattr(link, "read_param", None)
    if read is None:
        return
    names = ("GUID_TIMEOUT",) if autopilot == "ardupilot" else ("COM_OF_LOSS_T", "COM_OBL_RC_ACT")
    for name in names:
        if name not in link.vehicle_params:
            try:
                read(name)
            except Exception:  # noqa: BLE001 - LinkError; the row says "not read"
                pass


class MocapWatch:
    """Listens to the companion's mocap input (`companion.mocap.input.MocapInput`, as a flight
    does) and, beside it, to every key on the same zenoh session, so that a body that never
    arrives can be answered with the names that did. Start it, do other work, then `result`."""

    def __init__(self, cfg: Any, *, clock=time.monotonic) -> None:
        from companion.mocap.input import MocapInput
        from companion.mocap.zenoh_source import open_mocap_session
        from companion.runtime.app import mocap_config

        self.cfg = cfg
        self.mc = mocap_config(cfg)
        self._clock = clock
        self._lock = threading.Lock()
        self.keys: dict[str, list[float]] = {}  # key -> [n, t_first, t_last] [s, clock]
        self.t0 = clock()
        self.session = open_mocap_session(connect=self.mc.connect, mode=self.mc.mode,
                                          allow_remote=self.mc.allow_remote)
        self._sub = self.session.declare_subscriber("**", self._on_sample)
        self.input = MocapInput(self.mc, clock=clock, session=self.session)

    def _on_sample(self, sample: Any) -> None:
        t, key = self._clock(), str(sample.key_expr)
        with self._lock:
            k = self.keys.get(key)
            if k is None:
                self.keys[key] = [1, t, t]
            else:
                k[0] += 1
                k[2] = t

    def key_layout(self) -> str:
        """The key expression the input subscribes (companion.mocap.zenoh_source.key_expr)."""
        from companion.mocap.zenoh_source import key_expr

        return key_expr(self.mc.key_style, self.mc.namespace, self.mc.domain_id)

    def result(self, wait_s: float = MOCAP_WAIT_S) -> dict:
        """Per body: ``rate_hz`` (arrivals of its key, (n - 1) / span; for the named-pose styles
        its samples over the time since the first), ``received`` / ``accepted`` (by the input's
        checks), ``age_s`` since its last accepted sample; ``keys_seen`` {key: rate};
        ``problems``: sentences with their fix (`companion.hints`). Listens ``wait_s`` [s] from
        the first sample (the session takes a moment to connect), at most ``2 wait_s`` from the
        start when nothing arrives."""
        from companion.mocap.zenoh_source import body_of

        while True:
            with self._lock:
                first = min((v[1] for v in self.keys.values()), default=None)
            end = self.t0 + 2.0 * wait_s if first is None else min(first + wait_s, self.t0 + 2.0 * wait_s)
            rest = end - self._clock()
            if rest <= 0:
                break
            time.sleep(min(rest, 0.02))
        now = self._clock()
        st = self.input.stats()
        with self._lock:
            keys = {k: list(v) for k, v in self.keys.items()}
        posey = {k: v for k, v in keys.items() if {"pose", "poses"} & set(k.split("/"))}

        def rate(v: list[float]) -> float:
            return round((v[0] - 1) / (v[2] - v[1]), 1) if v[0] >= 2 and v[2] > v[1] else 0.0

        mc = self.mc
        connect, listen = ",".join(mc.connect), self.key_layout()
        t_first = min((v[1] for v in posey.values()), default=now)
        bodies: dict[str, dict] = {}
        problems: list[str] = []
        for role, name, which in (("quad", mc.quad_body, "quad_body"), ("load", mc.load_body, "load_body")):
            mine = [v for k, v in keys.items() if body_of(k, mc.key_style, mc.namespace, mc.domain_id) == name]
            last = self.input.last_seen(name)
            got, acc = st["received"].get(name, 0), st["accepted"].get(name, 0)
            span = now - t_first
            hz = rate(mine[0]) if mine else (round(got / span, 1) if got and span > 0 else 0.0)
            bodies[name] = {"role": role, "rate_hz": hz, "received": got, "accepted": acc,
                            "age_s": None if last is None else round(now - last, 4)}
            if not posey:
                continue
            if got == 0:
                elsewhere = sorted(k for k in posey if name in k.split("/"))
                if elsewhere:
                    problems.append(hint_text("wrong_key", body=name, keys=", ".join(elsewhere), listen=listen,
                                              namespace=mc.namespace, key_style=mc.key_style))
                else:
                    names = sorted({b for k in posey if (b := body_of(k, mc.key_style, mc.namespace,
                                                                        mc.domain_id))})
                    problems.append(hint_text("wrong_body", body=name, which=which, seen=", ".join(sorted(posey)),
                                              bodies=", ".join(names) or "see the mocap software's body list"))
            elif acc == 0:
                reasons = ", ".join(f"{r} {n}" for r, n in st["rejected"].items() if n) or "none counted"
                problems.append(hint_text("mocap_stale", body=name, reasons=reasons, max_age=mc.max_age_s,
                                          frame=mc.frame))
        if not posey:
            problems.append(hint_text("no_mocap", connect=connect, key=listen, wait=round(now - self.t0, 1),
                                      namespace=mc.namespace, key_style=mc.key_style))
        return {"connect": connect, "key": listen, "listened_s": round(now - self.t0, 3),
                "bodies": bodies, "frames": st["frames"],
                "keys_seen": {k: rate(v) for k, v in sorted(keys.items())},
                "rejected": {r: n for r, n in st["rejected"].items() if n}, "problems": problems}

    def close(self) -> None:
        self.input.close()
        try:
            self._sub.undeclare()
        finally:
            self.session.close()


# ---------------------------------------------------------------------------- words


def _yes(b: Any) -> str:
    return "?" if b is None else "yes" if b else "no"


def battery_text(r: dict) -> str:
    rem = r.get("battery_remaining")
    return f"{_num(r.get('battery_v'), '.2f', ' V')}, {_num(None if rem is None else rem * 100, '.0f', ' %')}"


def failsafe_text(r: dict) -> str | None:
    """The offboard-loss behaviour from the parameters read (None if none were)."""
    p, ap = r.get("params", {}), r.get("vehicle", {}).get("autopilot")
    if ap == "px4" and "COM_OF_LOSS_T" in p:
        act = p.get("COM_OBL_RC_ACT")
        name = PX4_OBL_ACTIONS.get(int(act), "?") if act is not None else "not read"
        text = (f"offboard loss after COM_OF_LOSS_T = {p['COM_OF_LOSS_T']:g} s -> COM_OBL_RC_ACT = "
                f"{_num(act, 'g')} ({name})")
        if act is None or int(act) not in (4, 5):  # the RC fallbacks, Return, Terminate, Disarm: not in a lab
            text += "; " + fix_text("px4_offboard_loss")
        return text
    if ap == "ardupilot" and "GUID_TIMEOUT" in p:
        g = p.get("GUID_OPTIONS")
        return (f"setpoint loss after GUID_TIMEOUT = {p['GUID_TIMEOUT']:g} s -> level and hold; "
                f"GUID_OPTIONS = {_num(g, 'g')}")
    return None


def link_text(r: dict) -> str:
    lk = r["link"]
    m = lk.get("measured") or {}
    text = (f"heartbeat {r['heartbeat_age_s']:.2f} s ago on {lk.get('url')}; setpoints {lk['rate_hz']:g} Hz "
            f"({lk['stream_bytes_s']:.0f} B/s), budget {lk['budget_bytes_s']:.0f} B/s")
    if m:
        text += (f"; measured over {m['over_s']:.1f} s: {m['heartbeats_per_s']:.1f} heartbeats/s, "
                 f"{m['bytes_in_per_s']:.0f} B/s in")
        if m.get("setpoints_sent"):
            text += f", {m['bytes_out_per_s']:.0f} B/s out"
    return text


def mocap_rows(mocap: dict) -> list[tuple[str, str]]:
    rows = []
    for name, b in mocap["bodies"].items():
        age = "never" if b["age_s"] is None else f"{b['age_s'] * 1e3:.0f} ms ago"
        rows.append((f"mocap {b['role']}", f"\"{name}\" {b['rate_hz']:.1f} Hz, last {age} "
                                           f"({b['accepted']} accepted of {b['received']})"))
    if not any(b["received"] for b in mocap["bodies"].values()) and not mocap["keys_seen"]:
        rows = [("mocap", f"no mocap: nothing on {mocap['connect']} (key {mocap['key']}) "
                          f"in {mocap['listened_s']:.1f} s")]
    return rows


def status_rows(r: dict) -> list[tuple[str, str]]:
    """(label, value) rows of a report (`vehicle_report`, plus ``mocap`` if read)."""
    v = r["vehicle"]
    rows = [("vehicle", f"{v['autopilot']}, sysid {v['sysid']} compid {v['compid']}, firmware {v['firmware'] or '?'}"),
            ("mode", str(r["mode"])), ("armed", _yes(r["armed"])), ("landed", str(r["landed_state"])),
            ("battery", battery_text(r))]
    if r.get("failsafe"):
        rows.append(("failsafe", "ACTIVE (the vehicle reports CRITICAL/EMERGENCY)"))
    fs = failsafe_text(r)
    if fs:
        rows.append(("on loss", fs))
    if "link" in r:
        rows.append(("link", link_text(r)))
    if r.get("mocap") is not None:
        rows.extend(mocap_rows(r["mocap"]))
    problems = list(r.get("preflight") or []) + list((r.get("mocap") or {}).get("problems") or [])
    if r.get("preflight") is not None or r.get("mocap") is not None:
        if problems:
            rows.extend(("problem" if i == 0 else "", p) for i, p in enumerate(problems))
        else:
            rows.append(("preflight", "ok: no problems found"))
    if r.get("statustexts"):
        rows.append(("vehicle said", " | ".join(r["statustexts"][-3:])))
    return rows


def table(rows: list[tuple[str, str]]) -> str:
    """Rows aligned on the widest label."""
    w = max((len(k) for k, _ in rows), default=0)
    return "\n".join(f"{k:<{w}}  {v}" for k, v in rows)


def status_table(r: dict) -> str:
    return table(status_rows(r))


def short_status(r: dict) -> str:
    """One line: mode, armed, landed state, battery."""
    return (f"mode {r['mode']}, armed {_yes(r['armed'])}, landed {r['landed_state']}, battery {battery_text(r)}")


# ---------------------------------------------------------------------------- answers

DONE = {"arm": "armed", "disarm": "disarmed", "kill": "killed (motors stopped)"}


def ack_name(result: str) -> str:
    """"DENIED" from "MAV_RESULT_DENIED"; MAVSDK result names as they are."""
    return result.removeprefix("MAV_RESULT_")


def accepted_text(cmd: str, seconds: float) -> str:
    """"armed: vehicle accepted (COMMAND_ACK ACCEPTED) in 0.12 s"."""
    return f"{DONE.get(cmd, cmd)}: vehicle accepted (COMMAND_ACK ACCEPTED) in {seconds:.3f} s"


def refusal(cmd: str, exc: Any, before: dict | None, autopilot: str | None) -> tuple[str, str]:
    """(what happened, the fix) of a refused or unconfirmed command: ``exc`` a LinkError
    (``result``, ``statustext``), ``before`` the report taken before the command (or None)."""
    result = ack_name(getattr(exc, "result", "") or "")
    said = getattr(exc, "statustext", "") or ""
    msg = str(exc)
    ack = f"ACK {result}" if result else ""
    in_air = before is not None and before.get("landed_state") not in (None, "on_ground", "undefined")
    if not result and "accepted, but" in msg:
        return f"{cmd}: vehicle accepted, but {msg.partition('accepted, but ')[2]}", fix_text("not_confirmed")
    if not result and "no COMMAND_ACK" in msg:
        return f"{cmd} unanswered: {msg}", fix_text("no_ack")
    if cmd == "disarm" and (in_air or "not landed" in said.lower()):
        what, key = "vehicle is in the air", "disarm_in_air"
    elif cmd == "arm" and before is not None and before.get("armed"):
        what, key = "vehicle is already armed", "already_armed"
    elif result == "UNSUPPORTED":
        what, key = "the vehicle does not support it", "unsupported"
    elif cmd == "arm":
        what, key = "the vehicle refused to arm", "arm_denied"
    else:
        what, key = "the vehicle refused", "refused"
    text = f"{cmd} refused: {what} ({ack or msg})"
    if said:
        text += f"; it says: {said}"
    return text, fix_text(key, autopilot)
