"""Shape checks shared by the geometry modules (scipy-style messages)."""

import numpy as np
import numpy.typing as npt


def as_float_array(x: object, name: str, shape: tuple[int, ...], *, batch: bool = False
                   ) -> npt.NDArray[np.float64]:
    """x as a float64 array whose trailing dims are shape.

    batch=True also accepts leading dimensions, i.e. shape (..., *shape).
    Raises ValueError "Expected `name` to have shape (3,), got (4,)."
    """
    arr = np.asarray(x, dtype=np.float64)
    n = len(shape)
    ok = arr.shape[arr.ndim - n:] == shape and (arr.ndim >= n if batch else arr.ndim == n)
    if not ok:
        want = "(..., " + ", ".join(map(str, shape)) + ")" if batch else str(shape)
        raise ValueError(f"Expected `{name}` to have shape {want}, got {arr.shape}.")
    return arr


def unit_rows(x: object, name: str, width: int, what: str) -> npt.NDArray[np.float64]:
    """x / |x| over the last axis of shape (..., width); ValueError naming ``what`` on a zero row."""
    X = as_float_array(x, name, (width,), batch=True)
    n = np.linalg.norm(X, axis=-1, keepdims=True)
    if np.any(n == 0.0):
        raise ValueError(f"Expected `{name}` to have non-zero norm, got a zero {what}.")
    out: npt.NDArray[np.float64] = X / n
    return out
