"""Input validation shared by the core: every public function refuses bad input the same way.

Each check raises ``ValueError`` naming the bad value and what was expected, so that a node can
log the message and carry on.
"""

import numpy as np


def positive_scalar(name, value):
    """Return ``value`` as a float, or raise if it is not a finite number > 0."""
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ValueError(f'{name} must be a finite number > 0, got {value!r}') from None
    if not np.isfinite(number) or number <= 0.0:
        raise ValueError(f'{name} must be a finite number > 0, got {value!r}')
    return number


def finite_array(name, value, last_dim, *, allow_batch=True):
    """Return ``value`` as a float array whose last axis has ``last_dim`` entries.

    With ``allow_batch`` the array may carry any leading (batch) axes, shape ``(..., last_dim)``;
    otherwise it must be exactly ``(last_dim,)``. Non-finite entries are refused.
    """
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f'{name} must be numeric, got {value!r}') from None
    expected = f'(..., {last_dim})' if allow_batch else f'({last_dim},)'
    if array.ndim == 0 or array.shape[-1] != last_dim or (not allow_batch and array.ndim != 1):
        raise ValueError(f'{name} must have shape {expected}, got shape {array.shape}')
    if not np.all(np.isfinite(array)):
        raise ValueError(f'{name} must be finite, got {_show(array)}')
    return array


def _show(array):
    if array.size <= 8:
        return np.array2string(array, precision=4, separator=', ')
    bad = np.argwhere(~np.isfinite(array))[:3].tolist()
    return f'array of shape {array.shape} with non-finite entries at {bad}'
