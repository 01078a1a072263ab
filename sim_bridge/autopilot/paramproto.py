"""MAVLink parameter protocol of the emulated autopilot (PARAM_REQUEST_LIST, PARAM_REQUEST_
READ, PARAM_SET -> PARAM_VALUE), as PX4's `mavlink_parameters` / ArduPilot's GCS_Param:
the list is sent a few values per call (no burst in one loop step); PARAM_SET answers with
the value now in force (unchanged if refused); unknown names get no answer. Integers are
encoded bytewise for PX4, C-cast for ArduPilot (`params.encode_wire`)."""

from __future__ import annotations

from collections import deque

from sim_bridge.autopilot.params import decode_wire, encode_wire


def param_name(raw) -> str:
    """param_id as text (pymavlink gives str or bytes, NUL padded)."""
    return (raw.decode("ascii", "replace") if isinstance(raw, (bytes, bytearray)) else
            str(raw)).rstrip("\x00")


class ParamProtocol:
    """Parameter messages for one vehicle; `send(msg)` and `bad(key, detail)` come from the
    endpoint (wire and counters)."""

    def __init__(self, autopilot, dialect, send, bad) -> None:
        self.ap, self.d, self._send, self._bad = autopilot, dialect, send, bad
        self.queue: deque[int] = deque()

    def value_msg(self, index: int):
        ps = self.ap.params
        dfn = ps.definition(index)
        wire = encode_wire(ps.get(dfn.name), dfn.ptype, bytewise=self.ap.pers.bytewise_params)
        return self.d.MAVLink_param_value_message(dfn.name.encode(), wire, dfn.ptype, len(ps),
                                                  index)

    def on_list(self) -> None:
        """Queue the whole list; while one is being sent, a new request joins it (the rest of
        that list, then the values it had already sent): the queue never holds a value twice,
        so a flood of requests costs one list, not one per request."""
        n = len(self.ap.params)
        if not self.queue:
            self.queue.extend(range(n))
            return
        pending = set(self.queue)
        self.queue.extend(i for i in range(n) if i not in pending)
        self._bad("param_list_joined", "")

    def on_read(self, msg) -> None:
        ps = self.ap.params
        i = msg.param_index if msg.param_index >= 0 else ps.index_of(param_name(msg.param_id))
        if not 0 <= i < len(ps):
            return self._bad("param_unknown", param_name(msg.param_id))
        self._send(self.value_msg(i))

    def on_set(self, t: float, msg) -> None:
        ps, name = self.ap.params, param_name(msg.param_id)
        i = ps.index_of(name)
        if i < 0:
            return self._bad("param_unknown", name)
        dfn = ps.definition(i)
        value = decode_wire(msg.param_value, dfn.ptype, bytewise=self.ap.pers.bytewise_params)
        if ps.set(name, value):
            self.ap.event(t, "param", f"{name} = {ps.get(name)}")
        else:
            self._bad("param_rejected", f"{name} = {value!r}")
        self._send(self.value_msg(i))

    def drain(self, n: int) -> None:
        """Send up to n queued PARAM_VALUEs of a list request."""
        for _ in range(min(n, len(self.queue))):
            self._send(self.value_msg(self.queue.popleft()))
