"""Lazy truncated Taylor series ("jets") of 3-vectors and scalars, in plain Python floats.

Why: the controller's feedforward needs time derivatives of the desired force, cable direction
and attitude (DESIGN.md §5: ``q̇^d, q̈^d, ω_b^d, ω̇_b^d``) computed analytically from the
reference's derivatives and the closed-loop model, never by differencing measured signals.
Writing each law once on jets gives every derivative order by the Leibniz rule automatically.

Representation: a node holds the *normalised* Taylor coefficients ``c[k] = x^(k)(t0) / k!`` of a
quantity about the current time ``t0``. Products are then Cauchy products (no binomials),
``(ab)_k = Σ_i a_i b_{k-i}``. A node computes coefficient ``k`` on demand from its inputs'
coefficients ``0..k`` and memoises it, so asking for ``F.get(1)`` pulls exactly the orders the
dependency graph needs — including state nodes whose derivative depends on the state itself
(``Integral``: ``c[k] = d.c[k-1] / k``), which resolves the closed-loop model order by order
with no algebraic loop as long as each derivative depends on strictly lower orders.

Vectors are 3-tuples of floats; scalars are floats. No numpy: these are many tiny operations
on 3-vectors, where numpy's per-call overhead (worst for ``np.cross``) would dominate.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, TypeAlias

Vec = tuple[float, float, float]
ZERO: Vec = (0.0, 0.0, 0.0)
# A coefficient: a float (scalar jets) or a Vec (vector jets); in the graphs that
# companion.control.jetcode walks, the leaves hold names (str) instead of floats. Any, since
# which of these a node holds is known to its caller, not to the node.
Coef: TypeAlias = Any
Names = tuple[str, str, str]  # a 3-vector leaf of names (jetcode)


class Node:
    """Base: memoised coefficients, computed on demand by ``_coef(k)``."""

    __slots__ = ("c",)

    def __init__(self) -> None:
        self.c: list[Coef] = []

    def get(self, k: int) -> Coef:
        """Coefficient ``k`` (ensuring ``0..k`` are computed)."""
        c = self.c
        n = len(c)
        while n <= k:
            c.append(self._coef(n))
            n += 1
        return c[k]

    def derivative(self, k: int) -> Coef:
        """The k-th time derivative at t0: ``k! c[k]``."""
        v = self.get(k)
        f = float(math.factorial(k))
        if isinstance(v, tuple):
            return (v[0] * f, v[1] * f, v[2] * f)
        return v * f

    def _coef(self, k: int) -> Coef:  # pragma: no cover - abstract
        raise NotImplementedError


# ----------------------------------------------------------------------------- leaves


class VConst(Node):
    """Given coefficients; zero beyond the given ones (a polynomial in t)."""

    __slots__ = ()

    def __init__(self, coeffs: Sequence[Vec | Names]) -> None:
        super().__init__()
        self.c = [tuple(v) for v in coeffs]  # floats, or names for companion.control.jetcode

    def _coef(self, k: int) -> Vec:
        return ZERO


class SConst(Node):
    __slots__ = ()

    def __init__(self, coeffs: Sequence[float | str]) -> None:
        super().__init__()
        self.c = list(coeffs)  # floats, or names for companion.control.jetcode

    def _coef(self, k: int) -> float:
        return 0.0


def vconst_from_derivatives(derivs: Sequence[Sequence[float]]) -> VConst:
    """A vector jet from raw derivatives ``x^(k)`` (k = 0..K): divides by k!."""
    out = []
    f = 1.0
    for k, d in enumerate(derivs):
        if k > 0:
            f *= k
        out.append((d[0] / f, d[1] / f, d[2] / f))
    return VConst(out)


def sconst_from_derivatives(derivs: Sequence[float]) -> SConst:
    out = []
    f = 1.0
    for k, d in enumerate(derivs):
        if k > 0:
            f *= k
        out.append(d / f)
    return SConst(out)


# ----------------------------------------------------------------------------- linear


class VSum(Node):
    """``Σ w_i x_i + const`` (const enters order 0 only)."""

    __slots__ = ("_terms", "_const")

    def __init__(self, terms: Sequence[tuple[float, Node]], const: Vec | Names = ZERO) -> None:
        super().__init__()
        self._terms = tuple(terms)
        self._const: Coef = const  # a Vec when evaluated; names for jetcode

    def _coef(self, k: int) -> Vec:
        if k == 0:
            sx, sy, sz = self._const
        else:
            sx = sy = sz = 0.0
        for w, n in self._terms:
            c = n.c
            x, y, z = c[k] if len(c) > k else n.get(k)
            sx += w * x
            sy += w * y
            sz += w * z
        return (sx, sy, sz)


class Deriv(Node):
    """The m-th time derivative as a jet: ``c[k] = (k+1)…(k+m) · x.c[k+m]``."""

    __slots__ = ("_x", "_m")

    def __init__(self, x: Node, m: int = 1) -> None:
        super().__init__()
        self._x = x
        self._m = m

    def _coef(self, k: int) -> Coef:
        m = self._m
        f = 1.0
        for j in range(k + 1, k + m + 1):
            f *= j
        v = self._x.get(k + m)
        if isinstance(v, tuple):
            return (v[0] * f, v[1] * f, v[2] * f)
        return v * f


class Integral(Node):
    """State whose derivative is the jet ``d``: ``c[0] = x0``, ``c[k] = d.c[k-1] / k``.

    ``d`` may depend on this node itself (closed-loop model), as long as its coefficient
    ``k-1`` only needs this node's coefficients up to ``k-1``.
    """

    __slots__ = ("d",)

    def __init__(self, x0: Coef) -> None:
        super().__init__()
        self.c = [x0]
        self.d: Node | None = None

    def _coef(self, k: int) -> Coef:
        d = self.d
        if d is None:
            raise ValueError("Integral: expected its derivative jet `d` to be set before coefficient 1")
        v = d.get(k - 1)
        if isinstance(v, tuple):
            return (v[0] / k, v[1] / k, v[2] / k)
        return v / k


# ----------------------------------------------------------------------------- products


class Cross(Node):
    __slots__ = ("_a", "_b")

    def __init__(self, a: Node, b: Node) -> None:
        super().__init__()
        self._a = a
        self._b = b

    def _coef(self, k: int) -> Vec:
        A = self._a.c
        if len(A) <= k:
            self._a.get(k)
        B = self._b.c
        if len(B) <= k:
            self._b.get(k)
        sx = sy = sz = 0.0
        for i in range(k + 1):
            ax, ay, az = A[i]
            bx, by, bz = B[k - i]
            sx += ay * bz - az * by
            sy += az * bx - ax * bz
            sz += ax * by - ay * bx
        return (sx, sy, sz)


class Dot(Node):
    """Scalar jet of ``a · b``."""

    __slots__ = ("_a", "_b")

    def __init__(self, a: Node, b: Node) -> None:
        super().__init__()
        self._a = a
        self._b = b

    def _coef(self, k: int) -> float:
        A = self._a.c
        if len(A) <= k:
            self._a.get(k)
        B = self._b.c
        if len(B) <= k:
            self._b.get(k)
        s = 0.0
        for i in range(k + 1):
            ax, ay, az = A[i]
            bx, by, bz = B[k - i]
            s += ax * bx + ay * by + az * bz
        return s


class Scale(Node):
    """Vector jet ``s · v`` with ``s`` a scalar jet, times a constant weight ``w``."""

    __slots__ = ("_s", "_v", "_w")

    def __init__(self, s: Node, v: Node, w: float = 1.0) -> None:
        super().__init__()
        self._s = s
        self._v = v
        self._w = w

    def _coef(self, k: int) -> Vec:
        S = self._s.c
        if len(S) <= k:
            self._s.get(k)
        V = self._v.c
        if len(V) <= k:
            self._v.get(k)
        sx = sy = sz = 0.0
        for i in range(k + 1):
            s = S[i]
            x, y, z = V[k - i]
            sx += s * x
            sy += s * y
            sz += s * z
        w = self._w
        return (w * sx, w * sy, w * sz)


class Power(Node):
    """Scalar jet ``s^alpha`` (needs ``s_0 > 0``).

    From ``y' s = alpha s' y``: ``y_k = (1/(k s_0)) Σ_{j=1..k} (alpha j - (k - j)) s_j y_{k-j}``.
    """

    __slots__ = ("_s", "_alpha")

    def __init__(self, s: Node, alpha: float) -> None:
        super().__init__()
        self._s = s
        self._alpha = alpha

    def _coef(self, k: int) -> float:
        s = self._s
        S: list[float] = s.c
        if len(S) <= k:
            s.get(k)
        if k == 0:
            y0: float = S[0] ** self._alpha  # float ** float is typed Any (a complex for s_0 < 0)
            return y0
        Y = self.c
        a = self._alpha
        acc = 0.0
        for j in range(1, k + 1):
            acc += (a * j - (k - j)) * S[j] * Y[k - j]
        return acc / (k * S[0])


class SShift(Node):
    """Scalar jet ``s + const`` (const enters order 0 only)."""

    __slots__ = ("_s", "_const")

    def __init__(self, s: Node, const: float) -> None:
        super().__init__()
        self._s = s
        self._const = const

    def _coef(self, k: int) -> float:
        v: float = self._s.get(k)
        return v + self._const if k == 0 else v


def drag(u: Node, c: Node, eps: float = 1e-3) -> Node:
    """Jet of the quadratic drag ``c · √(‖u‖² + ε²) · u`` [N] for an air-relative velocity jet
    ``u`` [m/s] and a scalar coefficient jet ``c`` (−c_drag for a force opposing u). ε [m/s]
    keeps the square root smooth at u = 0 (its derivative ‖u‖ is not)."""
    return Scale(c, Scale(Power(SShift(Dot(u, u), eps * eps), 0.5), u))


def normalize(v: Node, w: float = 1.0) -> Node:
    """Jet of ``w · v / ‖v‖`` (needs ‖v(t0)‖ > 0; callers guard that)."""
    return Scale(Power(Dot(v, v), -0.5), v, w)


class Heading(Node):
    """Heading direction ``r1 = (cos ψ, sin ψ, 0)`` from a scalar jet ψ.

    sin/cos recurrences: ``s_k = (1/k) Σ j ψ_j c_{k-j}``, ``c_k = -(1/k) Σ j ψ_j s_{k-j}``.
    """

    __slots__ = ("_psi", "_s", "_co")

    def __init__(self, psi: Node) -> None:
        super().__init__()
        self._psi = psi
        self._s: list[float] = []
        self._co: list[float] = []

    def _coef(self, k: int) -> Vec:
        P = self._psi
        P.get(k)
        p = P.c
        S = self._s
        C = self._co
        if k == 0:
            S.append(math.sin(p[0]))
            C.append(math.cos(p[0]))
        else:
            s = c = 0.0
            for j in range(1, k + 1):
                s += j * p[j] * C[k - j]
                c -= j * p[j] * S[k - j]
            S.append(s / k)
            C.append(c / k)
        return (C[k], S[k], 0.0)


class Rotating(Node):
    """Jet of a body-fixed vector seen in the world while the body spins at constant rate.

    With ``Ṙ = R [ω]^`` and ω held constant, ``u(t) = R(t) u_b`` obeys ``u̇ = w × u`` with
    ``w = R ω`` (world frame), so ``u_k = w × u_{k-1} / k``. Used for ``R Δ̄`` (DESIGN.md §5:
    only ω_b in ``Ṙ = R[ω_b]^`` comes from measurement or the last command).
    """

    __slots__ = ("_w",)

    def __init__(self, u0: Vec | Names, w: Vec | Names) -> None:
        super().__init__()
        self.c = [u0]
        self._w: Coef = w  # a Vec when evaluated; names for jetcode

    def _coef(self, k: int) -> Vec:
        wx, wy, wz = self._w
        u: Vec = self.c[k - 1]
        ux, uy, uz = u
        return ((wy * uz - wz * uy) / k, (wz * ux - wx * uz) / k, (wx * uy - wy * ux) / k)


class Guard(Node):
    """Assumption 2 guard: ``v`` with its value pushed out to norm ≥ ``floor``.

    If ‖v(t0)‖ < floor the order-0 coefficient is moved to ``floor`` along its own direction
    (or along ``fallback`` when it has none); higher orders are ``v``'s. ``engaged`` tells
    whether it acted (known once coefficient 0 is computed).
    """

    __slots__ = ("_v", "floor", "fallback", "engaged")

    def __init__(self, v: Node, floor: float, fallback: Vec) -> None:
        super().__init__()
        self._v = v
        self.floor = floor
        self.fallback = fallback
        self.engaged = False

    def _coef(self, k: int) -> Vec:
        v: Vec = self._v.get(k)
        if k > 0:
            return v
        x, y, z = v
        n = math.sqrt(x * x + y * y + z * z)
        if n >= self.floor:
            return v
        self.engaged = True
        f = self.floor
        if n > 1e-12:
            return (x / n * f, y / n * f, z / n * f)
        d = self.fallback
        return (d[0] * f, d[1] * f, d[2] * f)


class HeadingFallback(Node):
    """The heading direction ``r1``, or a fixed valid one when ``r3 × r1`` vanishes.

    When the thrust direction r3 lies along the heading (‖r3 × r1‖² < 1e-12 at t0) the frame of
    (15) is undefined; any direction not along r3 keeps it valid: e3 if r3 is far from
    vertical, else e1, held constant (higher orders zero). ``engaged`` tells.
    """

    __slots__ = ("_r3", "_r1", "engaged")

    def __init__(self, r3: Node, r1: Node) -> None:
        super().__init__()
        self._r3 = r3
        self._r1 = r1
        self.engaged = False

    def _coef(self, k: int) -> Vec:
        if k == 0:
            a: Vec = self._r3.get(0)
            b: Vec = self._r1.get(0)
            cx = a[1] * b[2] - a[2] * b[1]
            cy = a[2] * b[0] - a[0] * b[2]
            cz = a[0] * b[1] - a[1] * b[0]
            if cx * cx + cy * cy + cz * cz < 1e-12:
                self.engaged = True
                return (0.0, 0.0, 1.0) if abs(a[2]) < 0.9 else (1.0, 0.0, 0.0)
            return b
        if self.engaged:
            return ZERO
        r1_k: Vec = self._r1.get(k)
        return r1_k
