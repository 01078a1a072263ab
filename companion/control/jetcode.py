"""Straight-line Python generated from a jet graph: the controller's fast path.

Why: evaluating the jets node by node (companion.control.jet) costs a Python call, a list
append and a tuple per coefficient; the graph's *shape* is the same at every control step,
only its leaf values change. So the graph is built once with *named* leaves, and this module
walks it like ``Node.get`` does, emitting one assignment per scalar instead of computing it.
The generated function is the same arithmetic in the same order (tests compare it with the
interpreted graph to 1e-12), without the interpretive overhead.

Leaves: ``VConst``/``SConst`` whose coefficients are names, ``Integral`` whose order-0 value is
a tuple of names, ``Rotating`` whose ``u0`` and ``w`` are tuples of names. Guards
(``Guard``, ``HeadingFallback``) become runtime ``if`` blocks that also set a flag variable.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from typing import Any

from companion.control import jet

ZERO = "0.0"


def _is0(x: str) -> bool:
    return x == ZERO


def _mul(a: str, b: str) -> str | None:
    if _is0(a) or _is0(b):
        return None
    return f"{a}*{b}"


def _sum(terms: Sequence[str | None]) -> str:
    t = [x for x in terms if x is not None]
    return " + ".join(t) if t else ZERO


class Emitter:
    """Accumulates code lines; ``coef(node, k)`` returns the name(s) of a coefficient."""

    def __init__(self) -> None:
        self.lines: list[str] = []
        self._n = 0
        self._memo: dict[tuple[int, int], Any] = {}
        self._aux: dict[int, dict[str, Any]] = {}
        self._keep: list[jet.Node] = []  # nodes referenced by id in the memo stay alive

    def new(self, expr: str) -> str:
        if _is0(expr):
            return ZERO
        name = f"t{self._n}"
        self._n += 1
        self.lines.append(f"{name} = {expr}")
        return name

    def fresh(self, expr: str) -> str:
        """A new variable even for a literal (targets of a runtime guard)."""
        name = f"t{self._n}"
        self._n += 1
        self.lines.append(f"{name} = {expr}")
        return name

    def vec(self, exprs: Iterable[str]) -> jet.Names:
        x, y, z = (self.new(e) for e in exprs)
        return (x, y, z)

    def coef(self, node: jet.Node, k: int) -> Any:
        """The name of coefficient ``k`` of a scalar node, a 3-tuple of names for a vector node
        (a literal such as ``"0.0"`` where the coefficient is known)."""
        key = (id(node), k)
        got = self._memo.get(key)
        if got is None:
            self._keep.append(node)
            method = getattr(self, "_" + type(node).__name__)
            got = method(node, k)
            self._memo[key] = got
        return got

    # ----------------------------------------------------------------- node types

    def _VConst(self, n: jet.VConst, k: int) -> Any:
        return n.c[k] if k < len(n.c) else (ZERO, ZERO, ZERO)

    def _SConst(self, n: jet.SConst, k: int) -> Any:
        return n.c[k] if k < len(n.c) else ZERO

    def _VSum(self, n: jet.VSum, k: int) -> jet.Names:
        cols: list[list[str | None]] = [[], [], []]
        if k == 0:
            for i in range(3):
                c = n._const[i]
                if isinstance(c, str) or c != 0.0:
                    cols[i].append(repr(c) if not isinstance(c, str) else c)
        for w, m in n._terms:
            v = self.coef(m, k)
            for i in range(3):
                cols[i].append(_mul(repr(float(w)), v[i]))
        return self.vec(_sum(c) for c in cols)

    def _Deriv(self, n: jet.Deriv, k: int) -> str | jet.Names:
        f = 1.0
        for j in range(k + 1, k + n._m + 1):
            f *= j
        v = self.coef(n._x, k + n._m)
        if isinstance(v, tuple):
            return self.vec(_mul(repr(f), x) or ZERO for x in v)
        return self.new(_mul(repr(f), v) or ZERO)

    def _Integral(self, n: jet.Integral, k: int) -> Any:
        if k == 0:
            return n.c[0]
        if n.d is None:
            raise ValueError("Integral: expected its derivative jet `d` to be set before coefficient 1")
        v = self.coef(n.d, k - 1)
        r = repr(1.0 / k)
        if isinstance(v, tuple):
            return self.vec(_mul(r, x) or ZERO for x in v)
        return self.new(_mul(r, v) or ZERO)

    def _Cross(self, n: jet.Cross, k: int) -> jet.Names:
        cols: list[list[str | None]] = [[], [], []]
        for i in range(k + 1):
            a = self.coef(n._a, i)
            b = self.coef(n._b, k - i)
            for c, (p, q, r, s) in enumerate(((1, 2, 2, 1), (2, 0, 0, 2), (0, 1, 1, 0))):
                cols[c].append(_mul(a[p], b[q]))
                t = _mul(a[r], b[s])
                cols[c].append(None if t is None else "-" + t)
        return self.vec(_sum(c).replace("+ -", "- ") for c in cols)

    def _Dot(self, n: jet.Dot, k: int) -> str:
        terms = []
        for i in range(k + 1):
            a = self.coef(n._a, i)
            b = self.coef(n._b, k - i)
            terms += [_mul(a[j], b[j]) for j in range(3)]
        return self.new(_sum(terms))

    def _Scale(self, n: jet.Scale, k: int) -> jet.Names:
        cols: list[list[str | None]] = [[], [], []]
        for i in range(k + 1):
            s = self.coef(n._s, i)
            v = self.coef(n._v, k - i)
            for j in range(3):
                cols[j].append(_mul(s, v[j]))
        w = float(n._w)
        out = []
        for c in cols:
            e = _sum(c)
            out.append(e if w == 1.0 or _is0(e) else f"{w!r}*({e})")
        return self.vec(out)

    def _SShift(self, n: jet.SShift, k: int) -> Any:
        v = self.coef(n._s, k)
        return self.new(_sum([v if not _is0(v) else None, repr(float(n._const))])) if k == 0 else v

    def _Power(self, n: jet.Power, k: int) -> str:
        a = n._alpha
        s0 = self.coef(n._s, 0)
        if k == 0:
            return self.new(f"{s0}**{a!r}")
        terms = []
        for j in range(1, k + 1):
            c = a * j - (k - j)
            if c == 0.0:
                continue
            t = _mul(self.coef(n._s, j), self.coef(n, k - j))
            if t is not None:
                terms.append(f"{c!r}*{t}")
        if not terms:
            return ZERO
        return self.new(f"({_sum(terms)})/({float(k)!r}*{s0})")

    def _Heading(self, n: jet.Heading, k: int) -> jet.Names:
        aux = self._aux.setdefault(id(n), {"S": [], "C": []})
        S, C = aux["S"], aux["C"]
        p = [self.coef(n._psi, j) for j in range(k + 1)]
        if k == 0:
            S.append(self.new(f"_sin({p[0]})"))
            C.append(self.new(f"_cos({p[0]})"))
        else:
            st, ct = [], []
            for j in range(1, k + 1):
                if _is0(p[j]):
                    continue
                st.append(f"{float(j)!r}*{p[j]}*{C[k - j]}")
                ct.append(f"{float(j)!r}*{p[j]}*{S[k - j]}")
            S.append(self.new(f"({_sum(st)})*{1.0 / k!r}") if st else ZERO)
            C.append(self.new(f"-({_sum(ct)})*{1.0 / k!r}") if ct else ZERO)
        return (C[k], S[k], ZERO)

    def _Rotating(self, n: jet.Rotating, k: int) -> Any:
        if k == 0:
            return n.c[0]
        wx, wy, wz = n._w
        ux, uy, uz = self.coef(n, k - 1)
        r = repr(1.0 / k)
        return self.vec((f"({wy}*{uz} - {wz}*{uy})*{r}", f"({wz}*{ux} - {wx}*{uz})*{r}",
                         f"({wx}*{uy} - {wy}*{ux})*{r}"))

    def _Guard(self, n: jet.Guard, k: int) -> Any:
        v = self.coef(n._v, k)
        if k > 0:
            return v
        x, y, z = v
        f = n.floor
        flag = self.flag(n)
        o = (self.fresh(x), self.fresh(y), self.fresh(z))
        L = self.lines
        L.append(f"_n = _sqrt({x}*{x} + {y}*{y} + {z}*{z})")
        L.append(f"if _n < {f!r}:")
        L.append(f"    {flag} = True")
        L.append("    if _n > 1e-12:")
        L.append(f"        {o[0]}, {o[1]}, {o[2]} = {x}/_n*{f!r}, {y}/_n*{f!r}, {z}/_n*{f!r}")
        L.append("    else:")
        d = n.fallback
        L.append(f"        {o[0]}, {o[1]}, {o[2]} = {d[0] * f!r}, {d[1] * f!r}, {d[2] * f!r}")
        return o

    def _HeadingFallback(self, n: jet.HeadingFallback, k: int) -> jet.Names:
        flag = self.flag(n)
        if k == 0:
            a = self.coef(n._r3, 0)
            b = self.coef(n._r1, 0)
            o = (self.fresh(b[0]), self.fresh(b[1]), self.fresh(b[2]))
            L = self.lines
            L.append(f"_c1 = {a[1]}*{b[2]} - {a[2]}*{b[1]}")
            L.append(f"_c2 = {a[2]}*{b[0]} - {a[0]}*{b[2]}")
            L.append(f"_c3 = {a[0]}*{b[1]} - {a[1]}*{b[0]}")
            L.append("if _c1*_c1 + _c2*_c2 + _c3*_c3 < 1e-12:")
            L.append(f"    {flag} = True")
            L.append(f"    {o[0]}, {o[1]}, {o[2]} = (0.0, 0.0, 1.0) if abs({a[2]}) < 0.9 else (1.0, 0.0, 0.0)")
            return o
        b = self.coef(n._r1, k)
        return self.vec(f"(0.0 if {flag} else {x})" if not _is0(x) else ZERO for x in b)

    def flag(self, n: jet.Node) -> str:
        aux = self._aux.setdefault(id(n), {})
        if "flag" not in aux:
            aux["flag"] = f"f{len(self._aux)}"
            self.lines.insert(0, f"{aux['flag']} = False")
        flag: str = aux["flag"]
        return flag


def vec_names(prefix: str) -> tuple[str, str, str]:
    """Names of a 3-vector leaf: ``prefix0, prefix1, prefix2``."""
    return (f"{prefix}0", f"{prefix}1", f"{prefix}2")


def unpack(prefix: str, arg: str) -> str:
    """The prologue line that binds the names of ``vec_names(prefix)`` to argument ``arg``."""
    return f"{prefix}0, {prefix}1, {prefix}2 = {arg}"


def reference_leaves(order: int = 6) -> tuple[jet.VConst, jet.SConst, list[str]]:
    """Named leaves of a reference: the position jet (NED) and the heading jet, and the prologue
    lines that fill them from the generated function's arguments ``P`` (raw derivatives, rows
    0..order) and ``Y`` (heading derivatives): Taylor coefficients are derivatives over k!."""
    fact = [float(math.factorial(i)) for i in range(order + 1)]
    X = jet.VConst([(f"X{i}_0", f"X{i}_1", f"X{i}_2") for i in range(order + 1)])
    psi = jet.SConst([f"Y{i}" for i in range(order + 1)])
    lines = [f"X{i}_0, X{i}_1, X{i}_2 = P[{i}][0] / {fact[i]!r}, P[{i}][1] / {fact[i]!r}, P[{i}][2] / {fact[i]!r}"
             for i in range(order + 1)]
    lines += [f"Y{i} = Y[{i}] / {fact[i]!r}" for i in range(order + 1)]
    return X, psi, lines


def tuple_expr(vectors: Iterable[Sequence[str]], flags: str) -> str:
    """The return expression: one tuple per vector of names, then the flags expression."""
    return "(" + ", ".join("(" + ", ".join(v) + ")" for v in vectors) + ", " + flags + ")"


def compile_function(name: str, args: list[str], prologue: list[str], em: Emitter, returns: str) -> Callable[..., Any]:
    """exec() the emitted lines as ``def name(*args)`` and return the function."""
    body = ["    " + line for line in prologue + em.lines]
    src = f"def {name}({', '.join(args)}):\n" + "\n".join(body) + f"\n    return {returns}\n"
    ns: dict[str, Any] = {"_sqrt": math.sqrt, "_sin": math.sin, "_cos": math.cos}
    exec(compile(src, f"<jetcode {name}>", "exec"), ns)  # noqa: S102 - our own generated code
    fn = ns[name]
    fn.source = src
    law: Callable[..., Any] = fn
    return law
