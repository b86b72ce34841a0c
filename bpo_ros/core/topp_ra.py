"""
Time-optimal path parameterisation by reachability analysis (TOPP-RA), compiled.

The arm's moves are timed along a joint path within box limits of each coordinate's
velocity and acceleration (Pham and Pham, "A New Approach to Time-Optimal Path
Parameterization Based on Reachability Analysis", IEEE T-RO 2018):

- :class:`CubicPath`: the path, a not-a-knot cubic spline through the knots (the
  spline scipy's ``CubicSpline`` makes by default, which toppra's
  ``SplineInterpolator`` uses).
- :func:`path_speeds`: the path speeds at the grid points. With ``x = sd^2`` and
  ``u = sdd``, a coordinate's velocity is ``q'(s) sd`` and its acceleration
  ``q'(s) u + q''(s) x``, so the limits are linear in (u, x) at each grid point. The
  acceleration limits hold at both ends of each grid interval (toppra's interpolation
  discretisation: ``x`` at the next point is ``x + 2 delta u``). A backward pass gives each
  point's controllable set (the ``x`` from which the rest can still stop at the end), a
  forward pass takes the largest ``u`` that stays in the next point's set.

Why not toppra itself (still the tests' oracle): its set-up, Python per grid point and
scipy's spline cost some 2 ms per segment, 1.3 s of the L-counter's 636 segments, where the
work is a few hundred small linear programs. Each one-step set here is a two-variable
linear program solved exactly: the feasible ``u`` at a given ``x`` is an interval whose
ends are the lowest upper and highest lower constraint line, and their difference is
concave in ``x``, so stepping to the crossing of the two active lines reaches the largest
feasible ``x`` in a few steps, each crossing a bound of it.
"""

import math

import numba
import numpy as np

_JIT = {'nogil': True, 'cache': True}

#: Largest squared path speed a coordinate at rest allows (toppra's JVEL_MAXSD squared).
_MAX_X = 1e16
#: A forward step's next ``x`` kept this far inside its controllable set (toppra's margin).
_TINY = 1e-8
_SHRINK = 0.9999

#: :func:`path_speeds`' status codes.
OK, UNCONTROLLABLE, FORWARD_FAILED, NOT_FINITE, BAD_INPUT = 0, 1, 2, 3, 4
STATUS_TEXT = {OK: 'ok', UNCONTROLLABLE: 'no controllable set: the limits cannot stop it',
               FORWARD_FAILED: 'the forward pass found no feasible acceleration',
               NOT_FINITE: "the path's derivatives or the limits are not finite",
               BAD_INPUT: 'the arrays disagree in shape, the grid does not increase or a '
                          'limit is not positive'}


@numba.njit(**_JIT)
def spline_slopes(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """
    Return the not-a-knot cubic spline's first derivatives at the knots ``x`` (n,).

    ``y`` (n, d): values. Two knots: the straight line; three: the parabola through them
    (the two not-a-knot conditions coincide); more: the tridiagonal system of the
    derivatives, its end rows the not-a-knot conditions, solved without pivoting (after
    its first elimination every pivot dominates its row).
    """
    n, d = y.shape
    out = np.empty((n, d))
    dx = x[1:] - x[:-1]
    slope = np.empty((n - 1, d))
    for i in range(n - 1):
        for j in range(d):
            slope[i, j] = (y[i + 1, j] - y[i, j]) / dx[i]
    if n == 2:
        for j in range(d):
            out[0, j] = out[1, j] = slope[0, j]
        return out
    if n == 3:
        for j in range(d):
            curvature = (slope[1, j] - slope[0, j]) / (x[2] - x[0])
            out[0, j] = slope[0, j] - curvature * dx[0]
            out[1, j] = slope[0, j] + curvature * dx[0]
            out[2, j] = slope[0, j] + curvature * (dx[0] + 2.0 * dx[1])
        return out
    upper = np.empty(n)          # the eliminated system's upper diagonal, then its rows
    rhs = np.empty((n, d))
    span = x[2] - x[0]
    diagonal = dx[1]
    upper[0] = span / diagonal
    for j in range(d):
        rhs[0, j] = ((dx[0] + 2.0 * span) * dx[1] * slope[0, j]
                     + dx[0] ** 2 * slope[1, j]) / span / diagonal
    for i in range(1, n):
        if i < n - 1:
            lower, diagonal, above = dx[i], 2.0 * (dx[i - 1] + dx[i]), dx[i - 1]
        else:
            lower, diagonal, above = x[n - 1] - x[n - 3], dx[n - 3], 0.0
        pivot = diagonal - lower * upper[i - 1]
        upper[i] = above / pivot
        for j in range(d):
            if i < n - 1:
                b = 3.0 * (dx[i] * slope[i - 1, j] + dx[i - 1] * slope[i, j])
            else:
                end_span = x[n - 1] - x[n - 3]
                b = (dx[n - 2] ** 2 * slope[n - 3, j]
                     + (2.0 * end_span + dx[n - 2]) * dx[n - 3] * slope[n - 2, j]) / end_span
            rhs[i, j] = (b - lower * rhs[i - 1, j]) / pivot
    for j in range(d):
        out[n - 1, j] = rhs[n - 1, j]
    for i in range(n - 2, -1, -1):
        for j in range(d):
            out[i, j] = rhs[i, j] - upper[i] * out[i + 1, j]
    return out


class CubicPath:
    """
    A not-a-knot cubic spline through ``values`` (n, d) at increasing ``knots`` (n,).

    ``path(s, order)``: the coordinates (order 0) or their first or second derivatives
    with respect to s at the path parameters ``s`` (m,), as (m, d); beyond the knots, the
    end pieces continued. :meth:`derivatives`: all three at once.
    """

    def __init__(self, knots: np.ndarray, values: np.ndarray):
        knots = np.ascontiguousarray(knots, dtype=float)
        values = np.ascontiguousarray(values, dtype=float)
        if knots.ndim != 1 or len(knots) < 2 or values.ndim != 2 \
                or values.shape[0] != len(knots) or not np.all(np.diff(knots) > 0) \
                or not np.all(np.isfinite(values)) or not np.all(np.isfinite(knots)):
            raise ValueError(f'a path needs 2 or more increasing finite knots, one finite '
                             f'value row each (knots {knots.shape}, values {values.shape})')
        slopes = spline_slopes(knots, values)
        width = np.diff(knots)[:, None]
        chord = np.diff(values, axis=0) / width
        self.knots = knots
        #: Per piece, the powers of (s - knot) from 0 to 3.
        self.coefficients = np.stack([
            values[:-1], slopes[:-1],
            (3.0 * chord - 2.0 * slopes[:-1] - slopes[1:]) / width,
            (slopes[:-1] + slopes[1:] - 2.0 * chord) / width ** 2])

    def __call__(self, s, order: int = 0) -> np.ndarray:
        if order not in (0, 1, 2):
            raise ValueError(f'order {order}: 0, 1 or 2')
        return self.derivatives(s)[order]

    def derivatives(self, s) -> tuple:
        """Return the coordinates and their first and second derivatives at ``s``, (m, d) each."""
        piece, t = self._locate(s)
        t = t[:, None]
        c0, c1, c2, c3 = self.coefficients[:, piece]
        return (c0 + t * (c1 + t * (c2 + t * c3)), c1 + t * (2.0 * c2 + 3.0 * t * c3),
                2.0 * c2 + 6.0 * t * c3)

    def rates(self, s, coordinates) -> np.ndarray:
        """Return coordinate ``coordinates[i]``'s first derivative at ``s[i]`` (m,)."""
        piece, t = self._locate(s)
        _, c1, c2, c3 = self.coefficients[:, piece, coordinates]
        return c1 + t * (2.0 * c2 + 3.0 * t * c3)

    def _locate(self, s) -> tuple:
        """Return each parameter's piece and its offset from the piece's knot."""
        s = np.asarray(s, dtype=float).reshape(-1)
        piece = np.clip(np.searchsorted(self.knots, s, side='right') - 1, 0,
                        len(self.knots) - 2)
        return piece, s - self.knots[piece]


@numba.njit(**_JIT)
def _stage_rows(i: int, first: np.ndarray, second: np.ndarray, delta: float,
                acceleration: np.ndarray, next_high: float, p: np.ndarray, q: np.ndarray,
                r: np.ndarray) -> int:
    """
    Write stage ``i``'s half-planes ``p u + q x <= r``; return how many.

    Each coordinate's acceleration within its limit at grid point i, and at point i + 1
    reached with ``x + 2 delta u``; the next point's ``x`` within its controllable set
    [0, ``next_high``].
    """
    rows = 0
    for j in range(first.shape[1]):
        limit = acceleration[j]
        for end in range(2):
            if end == 0:
                alpha, beta = first[i, j], second[i, j]
            else:
                alpha = first[i + 1, j] + 2.0 * delta * second[i + 1, j]
                beta = second[i + 1, j]
            p[rows], q[rows], r[rows] = alpha, beta, limit
            p[rows + 1], q[rows + 1], r[rows + 1] = -alpha, -beta, limit
            rows += 2
    p[rows], q[rows], r[rows] = 2.0 * delta, 1.0, next_high
    p[rows + 1], q[rows + 1], r[rows + 1] = -2.0 * delta, -1.0, 0.0
    return rows + 2


@numba.njit(**_JIT)
def _u_interval(x: float, p: np.ndarray, q: np.ndarray, r: np.ndarray, rows: int) -> tuple:
    """
    Return (low, high, low row, high row) of the feasible ``u`` at ``x``.

    Rows with ``p == 0`` bound ``x`` alone: a violated one gives (inf, -inf, -1, -1).
    """
    low, high, low_row, high_row = -np.inf, np.inf, -1, -1
    for k in range(rows):
        if p[k] > 0.0:
            value = (r[k] - q[k] * x) / p[k]
            if value < high:
                high, high_row = value, k
        elif p[k] < 0.0:
            value = (r[k] - q[k] * x) / p[k]
            if value > low:
                low, low_row = value, k
        elif q[k] * x > r[k] + 1e-12 * (1.0 + abs(r[k])):
            return np.inf, -np.inf, -1, -1
    return low, high, low_row, high_row


@numba.njit(**_JIT)
def _feasible(x: float, low: float, high: float, low_row: int, high_row: int, p: np.ndarray,
              q: np.ndarray, r: np.ndarray) -> bool:
    """
    Whether the interval [low, high] of ``u`` at ``x`` is not empty, to rounding.

    Its ends are ``(r - q x) / p`` of their rows: their rounding scales with the terms.
    """
    if low_row < 0 or high_row < 0:
        return low <= high
    scale = 1.0 + (abs(r[low_row]) + abs(q[low_row] * x)) / abs(p[low_row]) + \
        (abs(r[high_row]) + abs(q[high_row] * x)) / abs(p[high_row])
    return high - low >= -1e-12 * scale


@numba.njit(**_JIT)
def _largest_x(p: np.ndarray, q: np.ndarray, r: np.ndarray, rows: int,
               x_high: float) -> float:
    """
    Return the largest ``x`` in [0, x_high] with a feasible ``u``; NaN: none.

    From the top of the range down: where no ``u`` is feasible, the active upper and lower
    lines cross at an ``x`` above every feasible one (the two lines bound every feasible
    point's interval, and their gap, linear in ``x``, is negative here), so step there,
    until feasible.
    """
    x_low = 0.0
    for k in range(rows):           # rows of x alone narrow the range first
        if p[k] == 0.0:
            if q[k] > 0.0:
                x_high = min(x_high, r[k] / q[k])
            elif q[k] < 0.0:
                x_low = max(x_low, r[k] / q[k])
            elif r[k] < 0.0:
                return np.nan
    if x_low > x_high:
        return np.nan
    x = x_high
    for _ in range(4 * rows + 4):
        low, high, low_row, high_row = _u_interval(x, p, q, r, rows)
        if _feasible(x, low, high, low_row, high_row, p, q, r):
            return x
        if low_row < 0 or high_row < 0:
            return np.nan
        # The gap high - low as a line in x: its slope.
        slope = -q[high_row] / p[high_row] + q[low_row] / p[low_row]
        if slope >= 0.0:
            return np.nan            # the gap only widens downwards
        # The crossing from the two rows themselves, not as a step down from x: x starts
        # as high as 1e16 where a path nearly stops, and its rounding would swamp the step.
        crossing = (r[high_row] / p[high_row] - r[low_row] / p[low_row]) / -slope
        if crossing >= x:
            return x                 # no progress: x is the crossing, to rounding
        x = crossing
        if x < x_low:
            if x < x_low - 1e-12 * (1.0 + abs(x_low) + abs(x_high)):
                return np.nan
            x = x_low
    return x


@numba.njit(**_JIT)
def path_speeds(grid: np.ndarray, first: np.ndarray, second: np.ndarray,
                velocity: np.ndarray, acceleration: np.ndarray) -> tuple:
    """
    Return (path speeds at ``grid``, status): time-optimal, from rest to rest.

    :param first, second: the path's first and second derivatives at the grid (N+1, d).
    :param velocity, acceleration: each coordinate's limits (d,), symmetric, > 0.
    :returns: ``sd`` (N+1,) and :data:`OK`, or NaN speeds and the failure's status.
    """
    n = len(grid)
    d = first.shape[1]
    speeds = np.full(n, np.nan)
    # Checked here: numba reads past an array's end unchecked.
    if n < 2 or first.shape[0] != n or second.shape[0] != n or second.shape[1] != d \
            or len(velocity) != d or len(acceleration) != d:
        return speeds, BAD_INPUT
    if not (np.all(np.isfinite(first)) and np.all(np.isfinite(second))
            and np.all(np.isfinite(grid)) and np.all(np.isfinite(velocity))
            and np.all(np.isfinite(acceleration))):
        return speeds, NOT_FINITE
    for i in range(n - 1):
        if not grid[i + 1] > grid[i]:
            return speeds, BAD_INPUT
    for j in range(d):
        if not (velocity[j] > 0.0 and acceleration[j] > 0.0):
            return speeds, BAD_INPUT
    x_high = np.empty(n)
    for i in range(n):
        x_high[i] = _MAX_X
        for j in range(d):
            rate = abs(first[i, j])
            if rate > 0.0:
                x_high[i] = min(x_high[i], (velocity[j] / rate) ** 2)
    p, q, r = np.empty(4 * d + 2), np.empty(4 * d + 2), np.empty(4 * d + 2)
    # Controllable sets [0, high]: their low end is 0 throughout, since from rest with no
    # acceleration (x = u = 0) every limit holds and the next point is at rest too, so only
    # the high ends are solved for.
    high_x = np.zeros(n)
    for i in range(n - 2, -1, -1):
        rows = _stage_rows(i, first, second, grid[i + 1] - grid[i], acceleration,
                           high_x[i + 1], p, q, r)
        high_x[i] = _largest_x(p, q, r, rows, x_high[i])
        if math.isnan(high_x[i]):
            return speeds, UNCONTROLLABLE
    # Every x in [0, high] has a feasible u (a stage's feasible x are an interval holding
    # 0), so unlike toppra's, this pass needs no retries at a lowered x.
    xs = np.zeros(n)
    for i in range(n - 1):
        delta = grid[i + 1] - grid[i]
        rows = _stage_rows(i, first, second, delta, acceleration, high_x[i + 1], p, q, r)
        low, high, low_row, high_row = _u_interval(xs[i], p, q, r, rows)
        if not _feasible(xs[i], low, high, low_row, high_row, p, q, r):
            return speeds, FORWARD_FAILED
        following = xs[i] + 2.0 * delta * high
        following = max(following - _TINY, _SHRINK * following)
        xs[i + 1] = min(high_x[i + 1], max(0.0, following))
    for i in range(n):
        speeds[i] = math.sqrt(xs[i])
    return speeds, OK
