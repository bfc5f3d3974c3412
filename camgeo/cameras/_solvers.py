"""Batched inverse solvers shared by the camera models.

Both solvers iterate without autograd and finish with one differentiable Newton
step from the converged point.  At a converged root that last step has exactly
the implicit-function derivative ``dx/dtarget = J^-1``, so Torch gradients are
correct without back-propagating through the iterations.

Convergence is per element and reported; elements that do not converge must be
marked invalid by the caller.
"""

from __future__ import annotations

import math
from typing import Any, Callable, Dict, Tuple

import numpy as np

from ..backend import all_true, detach, is_torch, no_grad


def residual_tol(x: Any, scale: float = 1.0) -> float:
    """Residual tolerance for the dtype of ``x``: a few ulps of ``scale``."""
    itemsize = x.element_size() if is_torch(x) else x.dtype.itemsize
    eps = {2: 9.8e-4, 4: 1.2e-7, 8: 2.3e-16}[itemsize]
    return 16.0 * eps * max(1.0, scale)


def safe_div(xp: Any, a: Any, b: Any) -> Any:
    """``a / b`` with ``b == 0`` replaced by 1 (the caller masks those entries)."""
    return a / xp.where(b == 0, xp.ones_like(b), b)


def safe_div_inf(xp: Any, a: Any, b: Any) -> Any:
    """:func:`safe_div` where a quotient may overflow to ``inf`` by design: a denominator
    that underflowed (e.g. ``z`` of a point within 1e-308 rad of 90 degrees) gives an
    infinite result, which the caller -- or the camera base class's finiteness test --
    marks invalid.  NumPy does not warn about that overflow; any other is still reported."""
    with np.errstate(over="ignore"):
        return safe_div(xp, a, b)


def safe_sqrt(xp: Any, a: Any) -> Any:
    """``sqrt(max(a, 0))`` whose gradient stays finite at and below zero."""
    pos = a > 0
    return xp.where(pos, xp.sqrt(xp.where(pos, a, xp.ones_like(a))), xp.zeros_like(a))


def solve_monotonic(
    xp: Any,
    f: Callable[[Any], Tuple[Any, Any]],
    target: Any,
    upper: float,
    x0: Any = None,
    max_iter: int = 60,
) -> Tuple[Any, Any]:
    """Solve ``f(x) = target`` for ``x`` in ``[0, upper]``, ``f`` increasing there.

    ``f(x)`` returns ``(value, derivative)``.  Safeguarded Newton: a step that
    leaves the current bracket is replaced by bisection, so the iteration always
    converges for targets inside ``[f(0), f(upper)]``.  Returns ``(x, converged)``.
    """
    t = detach(target)
    tol = residual_tol(t, float(upper))
    with no_grad(target):
        lo = xp.zeros_like(t)
        hi = xp.full_like(t, upper)
        x = xp.clip(detach(x0) if x0 is not None else t, 0.0, upper)
        for _ in range(max_iter):
            fx, dfx = f(x)
            r = fx - t
            lo = xp.where(r < 0, x, lo)
            hi = xp.where(r > 0, x, hi)
            good = dfx > 0
            xn = x - r / xp.where(good, dfx, xp.ones_like(dfx))
            outside = (~good) | (xn < lo) | (xn > hi)
            xn = xp.where(outside, 0.5 * (lo + hi), xn)
            done = xp.abs(r) <= tol
            x = xp.where(done, x, xn)
            if all_true(xp, done | (hi - lo <= tol * 1e-3)):
                break
    # one differentiable step (the only place gradients enter); the same
    # evaluation gives the convergence test
    fx, dfx = f(x)
    converged = xp.abs(detach(fx) - t) <= 4 * tol
    x = x - (fx - target) / xp.where(dfx > 0, dfx, xp.ones_like(dfx))
    return x, converged


class MonotoneInverse:
    """Fast exact inverse of a function ``f`` increasing on ``[0, upper]``.

    At construction the inverse is tabulated once (float64) on ``nodes + 1``
    values ``y_j`` of ``f``, equally spaced in ``y`` -- or, when ``f'`` vanishes
    at ``upper`` (a fold, where ``f^-1`` has a square-root singularity), in
    ``q = 1 - sqrt((y_max - y) / (y_max - y_0))``, in which the inverse is
    smooth: ``x_j = f^-1(y_j)`` by :func:`solve_monotonic`, with the slopes
    ``dx/dq``.  A query is one cubic Hermite interpolation in that table (its
    error is below the solver tolerance almost everywhere) followed by the same
    final differentiable Newton step and convergence test as
    :func:`solve_monotonic`.  Entries whose interpolated start does not pass the
    test (the last table interval at a fold, or outside the table) are solved
    by :func:`solve_monotonic` from there, so results, convergence flags and
    gradients are those of the plain solver -- only faster.

    ``f(x)`` returns ``(value, derivative)`` and must accept NumPy float64 arrays
    (for the table) as well as whatever the callers pass.
    """

    def __init__(self, f: Callable[[Any], Tuple[Any, Any]], upper: float, nodes: int = 4096) -> None:
        self.f = f
        self.upper = float(upper)
        self._cache: Dict[Any, Any] = {}
        # refine until the interpolation error at the interval midpoints is below
        # the tolerance (a strongly distorted lens needs more nodes)
        tol = residual_tol(np.zeros(1), self.upper)
        for n in (nodes, 4 * nodes, 16 * nodes):
            self._build(n)
            q = np.arange(n - 1 if self._sqrt_map else n) + 0.5  # (the fold's own interval is linear)
            mid = self.start(np, self._value_at(q))
            with np.errstate(over="ignore", invalid="ignore"):  # (ranges up to 1e72: an overflow refines)
                err = np.abs(f(mid)[0] - self._value_at(q))
            if float(np.max(err)) <= tol:
                break

    def _value_at(self, q: Any) -> Any:
        """The target value at table coordinate ``q`` (inverse of the map in :meth:`start`)."""
        j = q / self.nodes
        if self._sqrt_map:
            return self.y_max - (self.y_max - self.y0) * (1.0 - j) ** 2
        return self.y0 + (self.y_max - self.y0) * j

    def _build(self, nodes: int) -> None:
        f = self.f
        y0 = float(f(np.zeros(1))[0][0])
        y1, d_end = (float(a[0]) for a in f(np.full(1, self.upper)))  # f and f' at `upper`
        if not (math.isfinite(y0) and math.isfinite(y1) and y1 > y0):
            raise ValueError(f"MonotoneInverse needs f increasing and finite on [0, {self.upper}]")
        # Where f' vanishes at `upper` (a fold) the inverse has a square-root
        # singularity there; tabulating it in q = 1 - sqrt((y1 - y) / (y1 - y0))
        # instead of y makes it smooth (x is analytic in sqrt(y1 - y) at a simple fold).
        self._sqrt_map = not d_end > 0.05 * (y1 - y0) / self.upper
        self.y0, self.y_max, self.nodes, self.inv_h = y0, y1, nodes, nodes / (y1 - y0)
        j = np.arange(nodes + 1, dtype=np.float64)
        ys = self._value_at(j)
        if self._sqrt_map:
            dy_dq = 2.0 * (y1 - y0) * (1.0 - j / nodes) / nodes
        else:
            dy_dq = np.full_like(j, (y1 - y0) / nodes)
        xs, ok = solve_monotonic(np, f, ys, self.upper)
        xs = np.clip(np.where(ok, xs, 0.0), 0.0, self.upper)
        _, der = f(xs)
        good = ok & (der > 0) & np.isfinite(der) & (dy_dq > 0)
        slope = dy_dq / np.where(good, der, 1.0)  # dx per table step
        x0, x1 = xs[:-1], xs[1:]
        s0, s1 = slope[:-1], slope[1:]
        # cubic Hermite in the local coordinate tau in [0, 1]
        c2 = 3.0 * (x1 - x0) - 2.0 * s0 - s1
        c3 = 2.0 * (x0 - x1) + s0 + s1
        cubic = good[:-1] & good[1:] & np.isfinite(c2) & np.isfinite(c3)
        # where a slope is not usable (a fold) the interval is linear; the
        # convergence test then sends those entries to the safeguarded solver
        coef = np.stack([
            x0,
            np.where(cubic, s0, x1 - x0),
            np.where(cubic, c2, 0.0),
            np.where(cubic, c3, 0.0),
        ], axis=-1)
        # one more row, the end point itself, so that q = nodes needs no special case
        coef = np.concatenate([coef, [[xs[-1], 0.0, 0.0, 0.0]]])
        self._coef = np.ascontiguousarray(coef)
        self._cache.clear()

    def _table(self, t: Any) -> Any:
        """The four coefficient columns, each contiguous, in the dtype / device of ``t``."""
        key = (t.dtype, str(t.device)) if is_torch(t) else t.dtype
        if key not in self._cache:
            cols = [np.ascontiguousarray(self._coef[:, k]) for k in range(4)]
            if is_torch(t):
                import torch

                self._cache[key] = [torch.as_tensor(c, dtype=t.dtype, device=t.device) for c in cols]
            else:
                self._cache[key] = [c.astype(t.dtype, copy=False) for c in cols]
        return self._cache[key]

    def start(self, xp: Any, t: Any) -> Any:
        """Interpolated inverse of the (detached) targets ``t`` (clipped to the table)."""
        if self._sqrt_map:
            u = xp.clip((self.y_max - t) * (1.0 / (self.y_max - self.y0)), 0.0, 1.0)
            q = (1.0 - xp.sqrt(u)) * float(self.nodes)
        else:
            q = xp.clip((t - self.y0) * self.inv_h, 0.0, float(self.nodes))
        jf = xp.floor(q)  # row `nodes` of the table is the end point itself
        tau = xp.reshape(q - jf, (-1,))
        j = xp.reshape(xp.astype(jf, xp.int64), (-1,))
        c0, c1, c2, c3 = (xp.take(c, j, axis=0) for c in self._table(t))
        x = ((c3 * tau + c2) * tau + c1) * tau + c0
        return xp.reshape(x, tuple(t.shape))

    def __call__(self, xp: Any, target: Any) -> Tuple[Any, Any]:
        """Solve ``f(x) = target`` for ``x`` in ``[0, upper]``; returns ``(x, converged)``."""
        t = detach(target)
        tol = residual_tol(t, self.upper)
        with no_grad(target):
            x0 = self.start(xp, t)
        fx, dfx = self.f(x0)
        converged = xp.abs(detach(fx) - t) <= 4 * tol
        pos = dfx > 0
        x = x0 - (fx - target) / (dfx if all_true(xp, pos) else xp.where(pos, dfx, xp.ones_like(dfx)))
        if all_true(xp, converged):
            return x, converged
        # the few entries the table does not resolve: the safeguarded solver
        idx = xp.nonzero(xp.reshape(~converged, (-1,)))[0]
        xsub, oksub = solve_monotonic(xp, self.f, take_flat(xp, target, idx), self.upper, x0=take_flat(xp, x0, idx))
        return put_flat(xp, x, idx, xsub), put_flat(xp, converged, idx, oksub)


def take_flat(xp: Any, a: Any, idx: Any) -> Any:
    """``a.ravel()[idx]`` (``idx`` from ``xp.nonzero`` of a flattened mask)."""
    return xp.take(xp.reshape(a, (-1,)), idx, axis=0)


def put_flat(xp: Any, a: Any, idx: Any, values: Any) -> Any:
    """A copy of ``a`` with ``a.ravel()[idx] = values`` (differentiable for Torch)."""
    flat = _flat_copy(xp, a)
    flat[idx] = values
    return xp.reshape(flat, tuple(a.shape))


def _norm(xp: Any, x: Any, y: Any) -> Any:
    """``|(x, y)|`` as ``sqrt(x^2 + y^2)``: NumPy's ``hypot`` is ~10x slower, and the
    solver's coordinates and residuals are far from over- and underflow."""
    return xp.sqrt(x * x + y * y)


def _worse(xp: Any, f: Any, inside: Any, nx: Any, ny: Any, ax: Any, ay: Any, res: Any) -> Any:
    """Whether the trial point ``(nx, ny)`` has a larger residual than ``res`` (or leaves ``inside``)."""
    gx, gy, *_ = f(nx, ny)
    worse = _norm(xp, gx - ax, gy - ay) > res
    if inside is not None:
        worse = worse | ~inside(nx, ny)
    return worse


def _flat_copy(xp: Any, a: Any) -> Any:
    flat = xp.reshape(a, (-1,))
    return flat.clone() if is_torch(flat) else flat.copy()


def solve_2d(
    xp: Any,
    f: Callable[[Any, Any], Tuple[Any, Any, Any, Any, Any, Any]],
    tx: Any,
    ty: Any,
    x0: Any = None,
    y0: Any = None,
    max_iter: int = 100,
    inside: Callable[[Any, Any], Any] | None = None,
    patience: int | None = None,
) -> Tuple[Any, Any, Any]:
    """Solve ``f(x, y) = (tx, ty)`` with a damped 2-D Newton iteration.

    ``f`` returns ``(fx, fy, dfx/dx, dfx/dy, dfy/dx, dfy/dy)``.  A step is limited
    to ``max(0.25 |p|, 0.05)`` (a trust region that keeps the iteration from
    jumping to a far root) and halved while it increases the residual.
    ``inside(x, y)`` (optional) is a boolean domain mask: steps that would leave
    it are halved like steps that increase the residual, and dropped when eight
    halvings do not help, so an iteration started inside stays inside.
    ``patience`` (optional): an entry whose residual has not halved within that
    many iterations is given up (left unconverged), so a few hopeless entries do
    not keep a large batch iterating to ``max_iter``.  Entries leave the working
    set as they converge, and backtracking re-evaluates only the entries whose
    full step failed, so the cost follows the entries that still need work.
    Returns ``(x, y, converged)``.
    """
    sx, sy = detach(tx), detach(ty)
    shape = tuple(sx.shape)
    tol = residual_tol(sx, 1.0)
    with no_grad(tx):
        x, y = _iterate_2d(xp, f, sx, sy, x0, y0, tol, max_iter, inside, patience)
        x, y = xp.reshape(x, shape), xp.reshape(y, shape)
    # one differentiable step from the converged point (the only place gradients
    # enter); the same evaluation gives the convergence test
    fx, fy, a, b, c, d = f(x, y)
    res = _norm(xp, detach(fx) - sx, detach(fy) - sy)
    converged = res <= 4 * tol * xp.maximum(xp.ones_like(res), _norm(xp, sx, sy))
    dx, dy, _ = _newton_delta(xp, a, b, c, d, fx - tx, fy - ty)
    return x - dx, y - dy, converged


def _iterate_2d(xp: Any, f: Any, sx: Any, sy: Any, x0: Any, y0: Any, tol: float, max_iter: int,
                inside: Any, patience: int | None) -> Tuple[Any, Any]:
    """The no-grad iteration of :func:`solve_2d` on flat copies: ``(x, y)``, flat.

    Entries that converge (or are given up) are dropped from the working set, so a
    few slow entries do not make the whole batch pay for every iteration (``f`` and
    ``inside`` are element-wise); ``idx`` maps the working set into the full arrays.
    """
    full_x = _flat_copy(xp, detach(x0) if x0 is not None else sx)
    full_y = _flat_copy(xp, detach(y0) if y0 is not None else sy)
    idx = None  # None: the working set is everything
    x, y, ax, ay = full_x, full_y, xp.reshape(sx, (-1,)), xp.reshape(sy, (-1,))
    F = f(x, y)  # (fx, fy, Jacobian) at the current points
    scale = xp.maximum(xp.ones_like(ax), _norm(xp, ax, ay))
    ref_res = None
    since = xp.zeros_like(x)
    for _ in range(max_iter):
        rx, ry = F[0] - ax, F[1] - ay
        res = _norm(xp, rx, ry)
        done, frozen, since, ref_res = _progress(xp, res, tol * scale, since, ref_res, patience)
        keep = ~(done | frozen)
        n_keep = int(xp.sum(keep))
        if n_keep == 0 or 10 * n_keep <= 9 * int(x.shape[0]):
            # write the working set back and shrink it to the entries still iterating
            full_x, full_y = _write_back(full_x, full_y, idx, x, y)
            if n_keep == 0:
                return full_x, full_y
            sel = xp.nonzero(keep)[0]
            idx = sel if idx is None else idx[sel]
            x, y, ax, ay, scale, rx, ry, res, since, ref_res, done, frozen, keep = (
                None if v is None else v[sel]
                for v in (x, y, ax, ay, scale, rx, ry, res, since, ref_res, done, frozen, keep)
            )
            F = tuple(v[sel] for v in F)
        _, _, a, b, c, d = F
        dx, dy, ok = _newton_delta(xp, a, b, c, d, rx, ry)
        dx, dy = _trust_region(xp, x, y, dx, dy)
        nx, ny = x - dx, y - dy
        trial = f(nx, ny)
        worse = _norm(xp, trial[0] - ax, trial[1] - ay) > res
        step_inside = None if inside is None else inside(nx, ny)
        if step_inside is not None:
            worse = worse | ~step_inside
        worse = worse & keep
        if n_keep == int(x.shape[0]) and not bool(xp.any(worse)) and all_true(xp, ok):
            # the common case: every entry iterates and takes its full step
            if step_inside is None or all_true(xp, step_inside):
                x, y, F = nx, ny, trial
                continue
        step = _backtrack(xp, f, inside, worse, step_inside, x, y, dx, dy, ax, ay, res)
        move = (~done) & ok & ~frozen
        # entries that cannot move (singular Jacobian, or every step leaves
        # `inside`) would stay where they are forever: give them up
        gave_up = (~done) & ((~ok) | (step == 0))
        since = xp.where(gave_up, xp.full_like(since, math.inf), since)
        x, y, F = _advance(xp, f, move, step, x, y, dx, dy, F, trial)
    return _write_back(full_x, full_y, idx, x, y)


def _progress(xp: Any, res: Any, tol: Any, since: Any, ref_res: Any,
              patience: int | None) -> Tuple[Any, Any, Any, Any]:
    """``(done, frozen, since, ref_res)``: the entries within ``tol``, those to give up (could
    not move last time, or -- with ``patience`` -- no halving of the residual for that many
    iterations), and the updated iteration count since the residual last halved to ``ref_res``."""
    done = res <= tol
    frozen = (since == math.inf) & ~done  # could not move last time
    if patience is not None:
        ref_res = res if ref_res is None else ref_res
        better = res <= 0.5 * ref_res
        ref_res = xp.where(better, res, ref_res)
        since = xp.where(better, xp.zeros_like(since), since + 1.0)
        frozen = frozen | ((since >= patience) & ~done)
    return done, frozen, since, ref_res


def _write_back(full_x: Any, full_y: Any, idx: Any, x: Any, y: Any) -> Tuple[Any, Any]:
    """The full flat arrays with the working set ``(x, y)`` written at ``idx`` (in place)."""
    if idx is None:
        return x, y
    full_x[idx] = x
    full_y[idx] = y
    return full_x, full_y


def _newton_delta(xp: Any, a: Any, b: Any, c: Any, d: Any, rx: Any, ry: Any) -> Tuple[Any, Any, Any]:
    """``(dx, dy, ok)``: the Newton step ``J^-1 (rx, ry)`` for ``J = [[a, b], [c, d]]`` and where
    ``J`` is regular (``|det J| > 1e-300``; elsewhere ``det J`` is replaced by 1)."""
    det = a * d - b * c
    ok = xp.abs(det) > 1e-300
    det = xp.where(ok, det, xp.ones_like(det))
    return (d * rx - b * ry) / det, (a * ry - c * rx) / det, ok


def _trust_region(xp: Any, x: Any, y: Any, dx: Any, dy: Any) -> Tuple[Any, Any]:
    """The step ``(dx, dy)`` shortened to at most ``max(0.25 |(x, y)|, 0.05)``."""
    norm = _norm(xp, dx, dy)
    if bool(xp.any(norm > 0.05)):  # (the trust region never binds below 0.05)
        limit = xp.maximum(0.25 * _norm(xp, x, y), xp.full_like(x, 0.05))
        shrink = xp.where(norm > limit, limit / xp.where(norm > 0, norm, xp.ones_like(norm)),
                          xp.ones_like(norm))
        dx, dy = dx * shrink, dy * shrink
    return dx, dy


def _backtrack(xp: Any, f: Any, inside: Any, worse: Any, step_inside: Any, x: Any, y: Any,
               dx: Any, dy: Any, ax: Any, ay: Any, res: Any) -> Any:
    """Step fractions: 1 where the full step is better, halved (up to 8 trials) where it is
    ``worse``, 0 where the step leaves ``inside`` (``step_inside``, updated in place).

    Only the entries whose full step got worse are evaluated again.
    """
    step = xp.ones_like(x)
    if bool(xp.any(worse)):
        wi = xp.nonzero(worse)[0]
        wx, wy, wdx, wdy = x[wi], y[wi], dx[wi], dy[wi]
        wax, way, wres = ax[wi], ay[wi], res[wi]
        wstep = xp.full_like(wx, 0.5)
        for _bt in range(7):
            w = _worse(xp, f, inside, wx - wstep * wdx, wy - wstep * wdy, wax, way, wres)
            if not bool(xp.any(w)):
                break
            wstep = xp.where(w, 0.5 * wstep, wstep)
        step[wi] = wstep
        if inside is not None and step_inside is not None:
            step_inside[wi] = inside(wx - wstep * wdx, wy - wstep * wdy)
    if step_inside is not None:
        step = xp.where(step_inside, step, xp.zeros_like(step))
    return step


def _advance(xp: Any, f: Any, move: Any, step: Any, x: Any, y: Any, dx: Any, dy: Any,
             F: Any, trial: Any) -> Tuple[Any, Any, Any]:
    """``(x, y, F)`` after the entries in ``move`` take ``step`` of ``(dx, dy)``: ``f`` at the new
    points is the ``trial`` where the full step was taken, a fresh evaluation only where the
    step was shortened."""
    x = xp.where(move, x - step * dx, x)
    y = xp.where(move, y - step * dy, y)
    full = move & (step == 1)
    F = tuple(xp.where(full, t, o) for t, o in zip(trial, F))
    short = move & (step != 1) & (step != 0)
    if bool(xp.any(short)):
        si = xp.nonzero(short)[0]
        Fs = f(x[si], y[si])
        for k in range(6):
            F[k][si] = Fs[k]
    return x, y, F


def refine_rays(xp: Any, project: Callable[[Any], Tuple[Any, Any]], uv: Any, rays: Any, valid: Any) -> Any:
    """One differentiable Newton step of ``project(ray) = uv`` from converged unit ``rays`` (Torch).

    The inverse of a camera whose parameters are tensors is solved without autograd
    (``rays``, ``valid``); this step, taken with ``project`` evaluated on the parameter
    tensors, is where gradients enter.  The ray moves in its tangent plane,
    ``ray(a, b) = ray0 + a e1 + b e2``; with ``J = d project / d(a, b)`` at ``(0, 0)``
    the step is ``(a, b) = J^-1 (uv - project(ray0))`` -- zero in value at a converged
    ray, and with the implicit-function derivatives ``J^-1`` with respect to ``uv``
    and ``-J^-1 d project / d params`` with respect to the parameters.
    Returns unit rays, zero where ``valid`` is False.
    """
    import torch

    r0 = detach(rays)
    okv = valid[..., None]
    axis = torch.zeros_like(r0)
    axis[..., 2] = 1.0
    r0 = torch.where(okv, r0, axis)
    # a helper axis far from the ray gives a well-conditioned tangent basis
    helper = torch.zeros_like(r0)
    use_z = r0[..., 2].abs() < 0.9
    helper[..., 2] = use_z.to(r0.dtype)
    helper[..., 0] = (~use_z).to(r0.dtype)
    e1 = torch.linalg.cross(helper, r0)
    e1 = e1 / torch.linalg.vector_norm(e1, dim=-1, keepdim=True)
    e2 = torch.linalg.cross(r0, e1)
    shape = tuple(r0.shape[:-1])
    with torch.enable_grad():
        a = torch.zeros(shape, dtype=r0.dtype, device=r0.device, requires_grad=True)
        b = torch.zeros(shape, dtype=r0.dtype, device=r0.device, requires_grad=True)
        f, _ = project(r0 + a[..., None] * e1 + b[..., None] * e2)
        jac = []
        for k in range(2):
            g = torch.autograd.grad(f[..., k].sum(), (a, b), retain_graph=True, allow_unused=True)
            jac.append([torch.zeros_like(a) if gi is None else gi.detach() for gi in g])
    (j00, j01), (j10, j11) = jac
    finite = torch.isfinite(uv).all(dim=-1)
    safe_uv = torch.where(finite[..., None], uv, f.detach())
    ru, rv = safe_uv[..., 0] - f[..., 0], safe_uv[..., 1] - f[..., 1]
    det = j00 * j11 - j01 * j10
    good = valid & (det.abs() > 1e-300) & torch.isfinite(det)
    det = torch.where(good, det, torch.ones_like(det))
    da = torch.where(good, (j11 * ru - j01 * rv) / det, torch.zeros_like(det))
    db = torch.where(good, (j00 * rv - j10 * ru) / det, torch.zeros_like(det))
    r = r0 + da[..., None] * e1 + db[..., None] * e2
    r = r / torch.linalg.vector_norm(r, dim=-1, keepdim=True)
    return torch.where(okv, r, torch.zeros_like(r))
