"""``least_squares`` with SciPy's calling convention, solved by nlls."""

from __future__ import annotations

from typing import Callable, Optional

import numpy as np

from . import _nlls
from .fits import _loss_word

#: SciPy's loss names nlls has (and Tukey's biweight, which SciPy has not).
_LOSSES = ("linear", "huber", "soft_l1", "cauchy", "tukey")


class OptimizeResult(dict):
    """SciPy's result type: a dict whose keys are also attributes.

    The keys of ``scipy.optimize.least_squares``: ``x``, ``cost`` (½ Σ ρ(f²)), ``fun``,
    ``jac``, ``grad``, ``optimality``, ``active_mask``, ``nfev``, ``njev``, ``status``,
    ``message``, ``success`` (as in SciPy, ``nfev`` leaves out the calls of the forward
    differences and those at the solution after the solve); and nlls' statistics: ``std_errors`` and ``covariance``
    (σ̂² (JᵀJ)⁻¹, σ̂² = 2·cost/(m − n); ``None`` where the Jacobian is rank-deficient),
    ``warnings`` (rank deficiency or weak directions, named by ``x[k]``), ``termination``,
    ``iterations`` and ``report`` (the solver summary).
    """

    def __getattr__(self, name):
        try:
            return self[name]
        except KeyError as e:
            raise AttributeError(name) from e

    def __repr__(self) -> str:
        keys = ("message", "success", "status", "x", "cost", "nfev", "njev", "std_errors")
        return "\n".join(f"{k:>12}: {self[k]!r}" for k in keys if k in self)


def least_squares(
    fun: Callable,
    x0,
    jac: Optional[Callable] = None,
    bounds=(-np.inf, np.inf),
    method: str = "lm",
    ftol: float = 1e-8,
    xtol: float = 1e-8,
    gtol: Optional[float] = None,
    loss: str = "linear",
    f_scale: float = 1.0,
    max_nfev: Optional[int] = None,
    args=(),
    kwargs=None,
    max_iterations: Optional[int] = None,
    damping: str = "running-max",
    x_scale="jac",
    diff_step: Optional[float] = None,
) -> OptimizeResult:
    """Minimizes ``½ Σ ρ(f_i(x)²)``, as ``scipy.optimize.least_squares`` does.

    ``fun(x, *args, **kwargs)`` returns the m residuals; ``jac`` (same arguments) the m × n
    Jacobian, or ``None`` for forward differences (as SciPy's "lm"). ``method``:

    - ``"lm"``: Moré's trust-region Levenberg–Marquardt, the algorithm of MINPACK's ``lmder``
      that SciPy's ``method="lm"`` calls: the same steps, evaluations and minima (to rounding),
      and the tolerances mean the same (``gtol``, default 1e-8, bounds the largest cosine
      between ``f`` and a column of the Jacobian);
    - ``"lm-damped"``: nlls' Levenberg–Marquardt, which adapts the damping directly (Nielsen's
      rule, as Ceres) with the scaling ``damping``: "running-max" (MINPACK's; the default),
      "jacobian" (Ceres') or "auto" (Ceres' until progress is slow, then MINPACK's: the Rust
      default); ``gtol`` (default 1e-12) bounds ``max |Jᵀ f|``;
    - ``"gn"``: Gauss–Newton with step halving; ``gtol`` as for "lm-damped".

    ``x_scale`` ("lm" only): "jac" (the default: the running maximum of the Jacobian's column
    norms, as SciPy) or the characteristic size of each unknown (a number or an array of n).
    ``diff_step``: the relative step of the forward differences (SciPy's meaning; default
    √ε·max(1, |x|)).

    ``loss``: "linear", "huber", "soft_l1", "cauchy" or "tukey", with ``f_scale``. ``ftol`` and
    ``xtol`` mean what they mean in SciPy. ``max_nfev`` defaults as in SciPy. Bounds are not
    supported (SciPy's "lm" has none either).

    A callback that raises stops the solve; its exception propagates. Non-finite residuals at
    ``x0`` raise ``ValueError``; a solve that cannot proceed raises ``nlls.SolveError``.

    >>> import numpy as np
    >>> t = np.linspace(0, 1, 20)
    >>> res = least_squares(lambda x: x[0] * np.exp(x[1] * t) - 2 * np.exp(-t), [1.0, 0.0])
    >>> [round(v, 6) for v in res.x]
    [2.0, -1.0]
    """
    kwargs = {} if kwargs is None else dict(kwargs)
    lb, ub = bounds
    if np.any(np.asarray(lb) != -np.inf) or np.any(np.asarray(ub) != np.inf):
        raise ValueError("bounds are not supported by least_squares (method 'lm' or 'gn')")
    if loss not in _LOSSES:
        raise ValueError(f"loss must be one of {sorted(_LOSSES)}, got {loss!r}")
    if not (np.isfinite(f_scale) and f_scale > 0):
        raise ValueError(f"f_scale must be positive, got {f_scale}")
    x0 = np.array(x0, dtype=float).reshape(-1)
    if x0.size == 0 or not np.all(np.isfinite(x0)):
        raise ValueError("x0 must be a non-empty vector of finite numbers")

    def f(x):
        return np.ascontiguousarray(np.asarray(fun(x, *args, **kwargs), dtype=float).reshape(-1))

    def j(x):
        return np.ascontiguousarray(np.atleast_2d(np.asarray(jac(x, *args, **kwargs), dtype=float)))

    f0 = f(x0.copy())
    if not np.all(np.isfinite(f0)):
        raise ValueError("Residuals are not finite in the initial point.")
    if f0.size < x0.size:
        raise ValueError(
            f"Method 'lm' doesn't work when the number of residuals ({f0.size}) is less than "
            f"the number of variables ({x0.size})."
        )
    if isinstance(x_scale, str):
        if x_scale != "jac":
            raise ValueError(f"x_scale must be 'jac' or array_like with positive numbers, got {x_scale!r}")
        scale = None
    else:
        scale = np.asarray(x_scale, dtype=float)
        if scale.ndim == 0:
            scale = np.full(x0.shape, float(scale))
        if scale.shape != x0.shape:
            raise ValueError("Inconsistent shapes between `x_scale` and `x0`.")
        if not (np.all(np.isfinite(scale)) and np.all(scale > 0)):
            raise ValueError("x_scale must be 'jac' or array_like with positive numbers")
        scale = scale.tolist()
    if method not in ("lm", "lm-damped", "gn"):
        raise ValueError(
            f"method must be 'lm', 'lm-damped' or 'gn', got {method!r} "
            "(SciPy's 'trf' and 'dogbox' are not available; 'lm' is SciPy's 'lm')"
        )
    loss_word = _loss_word(None, None) if loss == "linear" else _loss_word(loss, f_scale)
    d = _nlls.least_squares(
        f,
        x0.tolist(),
        f0,
        None if jac is None else j,
        method=method,
        loss=loss_word,
        ftol=ftol,
        xtol=xtol,
        gtol=gtol,
        max_nfev=max_nfev,
        max_iterations=max_iterations,
        damping=damping,
        x_scale=scale,
        diff_step=diff_step,
    )
    return OptimizeResult(d)
