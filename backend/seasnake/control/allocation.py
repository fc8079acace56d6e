"""Thrust allocation: from a commanded BODY-frame wrench tau_c (6,) to thrusts u (r,) N.

B(q) (6, r) is the thrust configuration matrix of thesis eq. 3.17-3.22: column j is the
wrench on the BODY frame (head link) per newton of thruster j, carried through the kinematic
chain, so it changes with the joint angles and must be recomputed when the shape changes
(``thrust_configuration``).

Two allocators:
- ``allocate_pinv``: the Moore-Penrose baseline of eq. 3.23 over the live thrusters; the
  result may exceed the limits (``clip`` it to see what a naive implementation produces).
- ``allocate_bounded``: weighted least squares with box constraints (optionally
  direction-preserving, see its docstring),
      min_u |W (B u - tau)|^2 + eps |u|^2   s.t.  u_min,j <= u_j <= u_max,j,  u_j = 0 if j failed,
  solved exactly by a primal active-set method (finite termination; a few microseconds for
  12 thrusters). When tau is feasible it reproduces B u = tau (to the regularisation eps) with
  the minimum-norm thrusts; when thrusters saturate it finds the best achievable wrench
  instead of clipping, so its wrench error is never larger than the clipped pseudo-inverse's.
  The limits may be asymmetric (a propeller gives less thrust in reverse): u_min defaults to
  -u_max.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from seasnake.errors import require_finite
from seasnake.physics.kernel import cholesky_solve


def thrust_configuration(dynamics, q: np.ndarray) -> np.ndarray:
    """(6, r): B(q) in the BODY frame (eq. 3.20-3.22) from any dynamics facade that has
    ``thrust_configuration(q) -> (nv, r)`` (rows 0-5 are the BODY wrench)."""
    return dynamics.thrust_configuration(q)[:6]


def allocate_pinv(B: np.ndarray, tau: np.ndarray, alive: np.ndarray | None = None) -> np.ndarray:
    """(r,) N: u = B^+ tau (eq. 3.23) using only the live thrusters (failed columns removed)."""
    r = B.shape[1]
    alive = np.ones(r, bool) if alive is None else np.asarray(alive, bool)
    u = np.zeros(r)
    u[alive] = np.linalg.pinv(B[:, alive]) @ tau
    return u


@njit(cache=True)
def box_qp(H, g, lo, hi, fixed, max_iter):
    """Minimise 1/2 u^T H u + g^T u subject to lo <= u <= hi (H SPD), with the entries
    flagged ``fixed`` held at 0. Primal active-set method; returns (u, iterations)."""
    n = H.shape[0]
    # working set: 0 free, -1 at lower, +1 at upper, 2 fixed at zero
    ws = np.zeros(n, np.int64)
    u = np.zeros(n)
    for i in range(n):
        if fixed[i]:
            ws[i] = 2
        elif lo[i] > 0.0:  # start from the feasible point nearest to 0
            u[i] = lo[i]
            ws[i] = -1
        elif hi[i] < 0.0:
            u[i] = hi[i]
            ws[i] = 1
    it = 0
    while it < max_iter:
        it += 1
        # equality-constrained minimiser on the free set, others at their bounds
        nf = 0
        for i in range(n):
            if ws[i] == 0:
                nf += 1
        idx = np.empty(nf, np.int64)
        k = 0
        for i in range(n):
            if ws[i] == 0:
                idx[k] = i
                k += 1
        target = u.copy()
        if nf > 0:
            Hff = np.empty((nf, nf))
            rhs = np.empty(nf)
            for a in range(nf):
                ia = idx[a]
                s = -g[ia]
                for j in range(n):
                    if ws[j] != 0:
                        s -= H[ia, j] * u[j]
                rhs[a] = s
                for b in range(nf):
                    Hff[a, b] = H[ia, idx[b]]
            xf = cholesky_solve(Hff, rhs)
            for a in range(nf):
                target[idx[a]] = xf[a]
        # step toward the target, stopping at the first bound that blocks
        alpha = 1.0
        block = -1
        for a in range(nf):
            i = idx[a]
            d = target[i] - u[i]
            if d > 0 and target[i] > hi[i]:
                t = (hi[i] - u[i]) / d
                if t < alpha:
                    alpha, block = t, i
            elif d < 0 and target[i] < lo[i]:
                t = (lo[i] - u[i]) / d
                if t < alpha:
                    alpha, block = t, i
        for a in range(nf):
            i = idx[a]
            u[i] += alpha * (target[i] - u[i])
        if block >= 0:
            if target[block] > hi[block]:
                u[block] = hi[block]
                ws[block] = 1
            else:
                u[block] = lo[block]
                ws[block] = -1
            continue
        # at the minimiser of the working set: release the bound with the wrong multiplier
        worst = 0.0
        release = -1
        for i in range(n):
            if ws[i] == 1 or ws[i] == -1:
                grad = g[i]
                for j in range(n):
                    grad += H[i, j] * u[j]
                lam = -grad if ws[i] == 1 else grad  # >= 0 when the bound really holds
                if lam < worst - 1e-12:
                    worst, release = lam, i
        if release < 0:
            return u, it
        ws[release] = 0
    return u, it


@njit(cache=True)
def _allocate_wls(B, tau, u_min, u_max, fixed, w2, eps, direction_weight, max_scale):
    """Normal equations of the weighted, regularised least squares, then box_qp.

    direction_weight > 0 adds a scale variable alpha in [0, 1] and minimises
        lambda |W (B u - alpha tau)|^2 + |W tau|^2 (1 - alpha)^2 + eps' |u|^2,
    which keeps B u along tau (shortening it) when tau is not attainable."""
    m, r = B.shape
    n = r + 1 if direction_weight > 0.0 else r
    lam = direction_weight if direction_weight > 0.0 else 1.0
    H = np.zeros((n, n))
    g = np.zeros(n)
    for i in range(r):
        for j in range(i, r):
            s = 0.0
            for k in range(m):
                s += B[k, i] * w2[k] * B[k, j]
            H[i, j] = lam * s
            H[j, i] = lam * s
        s = 0.0
        for k in range(m):
            s += B[k, i] * w2[k] * tau[k]
        if direction_weight > 0.0:
            H[i, r] = -lam * s
            H[r, i] = -lam * s
        else:
            g[i] = -s
    tr = 0.0
    for i in range(r):
        tr += H[i, i]
    for i in range(r):
        H[i, i] += eps * tr / r / lam  # relative to the unscaled normal matrix
    lo = np.empty(n)
    hi = np.empty(n)
    fx = np.zeros(n, np.bool_)
    for i in range(r):
        lo[i] = u_min[i]
        hi[i] = u_max[i]
        fx[i] = fixed[i]
    if direction_weight > 0.0:
        s2 = 0.0
        for k in range(m):
            s2 += w2[k] * tau[k] * tau[k]
        if s2 <= 1e-300:
            out = np.zeros(n)
            out[r] = 1.0
            return out
        H[r, r] = lam * s2 + s2
        g[r] = -s2
        lo[r] = 0.0
        hi[r] = max_scale
    x, it = box_qp(H, g, lo, hi, fx, 4 * n + 10)
    return x


_ALL_ALIVE: dict[int, np.ndarray] = {}
_UNIT_WEIGHTS = np.ones(6)


@dataclass(frozen=True)
class AllocationResult:
    thrust: np.ndarray  # (r,) N
    wrench: np.ndarray  # (6,) B u, the wrench actually commanded
    tau: np.ndarray  # (6,) the requested wrench
    u_max: np.ndarray  # (r,) N, the upper limits used
    u_min: np.ndarray  # (r,) N, the lower limits used (negative)
    scale: float  # direction-preserving mode: fraction of tau delivered along it (1 if feasible)

    @property
    def error(self) -> np.ndarray:
        """(6,) B u - tau."""
        return self.wrench - self.tau

    @property
    def saturated(self) -> np.ndarray:
        """(r,) bool: thrusters at a limit."""
        tol = 1e-9 * np.maximum(self.u_max, -self.u_min)
        return (self.thrust >= self.u_max - tol) | (self.thrust <= self.u_min + tol)


def allocate_bounded(
    B: np.ndarray,
    tau: np.ndarray,
    u_max: np.ndarray,
    alive: np.ndarray | None = None,
    weights: np.ndarray | None = None,
    eps: float = 1e-6,
    preserve_direction: bool = False,
    direction_weight: float = 1e4,
    max_scale: float = 1.0,
    u_min: np.ndarray | None = None,
) -> AllocationResult:
    """Saturation- and failure-aware allocation (see the module docstring).

    B: (6, r) BODY-frame thrust configuration; tau: (6,) N, N m; u_max: (r,) N upper
    limits; u_min: (r,) N lower limits (negative; default -u_max);
    alive: (r,) bool; weights: (6,) per-DOF weights of the wrench error (default 1);
    eps: thrust regularisation relative to the mean squared column norm of B.
    preserve_direction: when tau is not attainable, shorten it along its own direction
    instead of minimising the plain error (which may trade, say, a yaw moment the thrusters
    cannot give for an unwanted heave force); direction_weight sets how strictly.
    max_scale: upper bound of the scale variable (keep 1 to command; see
    ``attainable_scale`` to measure how far tau could be stretched).
    """
    require_finite("commanded wrench tau_c", tau)
    if not (isinstance(B, np.ndarray) and B.dtype == np.float64 and B.flags.c_contiguous):
        B = np.ascontiguousarray(B, dtype=float)
    tau = np.asarray(tau, dtype=float)
    u_max = np.asarray(u_max, dtype=float)
    u_min = -u_max if u_min is None else np.asarray(u_min, dtype=float)
    r = B.shape[1]
    alive = _ALL_ALIVE.get(r) if alive is None else np.asarray(alive, bool)
    if alive is None:
        alive = _ALL_ALIVE.setdefault(r, np.ones(r, bool))
    w2 = _UNIT_WEIGHTS if weights is None else np.square(weights, dtype=float)
    x = _allocate_wls(B, tau, u_min, u_max, ~alive, w2, eps, direction_weight if preserve_direction else 0.0, max_scale)
    u = x[:r].copy()
    wrench = B @ u
    scale = float("nan")
    if preserve_direction:
        # the fraction of tau delivered along its own direction (weighted projection)
        w2tau = w2 * tau
        denom = float(tau @ w2tau)
        scale = float(wrench @ w2tau) / denom if denom > 0 else 1.0
    return AllocationResult(u, wrench, tau, u_max, u_min, scale)


def attainable_scale(
    B: np.ndarray,
    tau: np.ndarray,
    u_max: np.ndarray,
    alive: np.ndarray | None = None,
    weights: np.ndarray | None = None,
    s_max: float = 4.0,
    rel_tol: float = 1e-3,
    u_min: np.ndarray | None = None,
) -> float:
    """Largest s in [0, s_max] such that s * tau is attainable within the thrust limits
    (bisection on the bounded least-squares residual, to ``rel_tol`` in s)."""
    if not np.any(tau):
        return s_max

    def feasible(s: float) -> bool:
        # tiny regularisation: its own residual must stay far below the tolerance
        res = allocate_bounded(B, s * tau, u_max, alive, weights, eps=1e-10, u_min=u_min)
        return np.linalg.norm(res.error) <= 1e-5 * np.linalg.norm(s * tau)

    if feasible(s_max):
        return s_max
    lo, hi = 0.0, s_max
    while hi - lo > rel_tol * s_max:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if feasible(mid) else (lo, mid)
    return lo
