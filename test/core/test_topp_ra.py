"""
TOPP-RA (bpo_ros.core.topp_ra) against code it shares nothing with.

The spline against scipy's ``CubicSpline`` (not-a-knot), the path speeds against the
toppra library's TOPP-RA (seidel solver, interpolation discretisation), and both against
the limits themselves: the speeds keep every coordinate's velocity and acceleration
limits at the grid points and at both ends of each interval, and start and end at rest.
"""

from bpo_ros.core.topp_ra import BAD_INPUT, CubicPath, NOT_FINITE, OK, path_speeds
from bpo_ros.core.topp_ra import spline_slopes
import numpy as np
import pytest
from scipy.interpolate import CubicSpline
import toppra
import toppra.algorithm
import toppra.constraint


def _knots(rng, count: int, spread: float) -> np.ndarray:
    """Increasing knots whose gaps differ by up to ``spread`` times."""
    gaps = np.exp(rng.uniform(0.0, np.log(spread), count - 1)) * rng.uniform(0.01, 0.2)
    return rng.uniform(-1.0, 1.0) + np.concatenate([[0.0], np.cumsum(gaps)])


@pytest.mark.parametrize('count', [2, 3, 4, 5, 6, 11, 40, 89])
@pytest.mark.parametrize('spread', [1.0, 30.0, 1000.0])
def test_the_spline_is_scipys_not_a_knot_spline(count, spread):
    rng = np.random.default_rng(count * 1000 + int(spread))
    for dof in (1, 3, 7):
        x = _knots(rng, count, spread)
        y = rng.normal(size=(count, dof)) * rng.uniform(0.1, 10.0, dof)
        reference = CubicSpline(x, y)
        path = CubicPath(x, y)
        # At the knots, between them, and beyond both ends (the end pieces continued).
        s = np.concatenate([x, np.sort(rng.uniform(x[0], x[-1], 200)),
                            [x[0] - 0.3, x[-1] + 0.3]])
        for order in (0, 1, 2):
            expected = reference(s, order)
            scale = 1.0 + np.max(np.abs(expected))
            assert np.max(np.abs(path(s, order) - expected)) <= 1e-9 * scale, (order, dof)
        pick = rng.integers(0, dof, len(s))
        assert np.array_equal(path.rates(s, pick), path(s, 1)[np.arange(len(s)), pick])
        slopes = spline_slopes(x, y)
        assert np.allclose(slopes, reference(x, 1), rtol=1e-10, atol=1e-10 * np.abs(y).max())


def test_a_path_takes_integers_and_a_scalar_and_defaults_to_positions():
    path = CubicPath(np.array([0, 1, 3, 4]), np.array([[0, 2], [1, 0], [5, 1], [2, 2]]))
    reference = CubicSpline([0.0, 1.0, 3.0, 4.0], [[0.0, 2.0], [1.0, 0.0], [5.0, 1.0],
                                                   [2.0, 2.0]])
    assert path(2).shape == (1, 2)
    assert np.allclose(path(2), reference([2.0]), rtol=0, atol=1e-12)
    assert np.allclose(path(np.array([1, 2])), reference([1.0, 2.0]), rtol=0, atol=1e-12)
    assert np.allclose(path(2.5, 2), reference([2.5], 2), rtol=0, atol=1e-12)


def test_a_path_refuses_knots_it_cannot_interpolate():
    with pytest.raises(ValueError, match='increasing finite knots'):
        CubicPath(np.array([0.0]), np.zeros((1, 2)))
    with pytest.raises(ValueError, match='increasing finite knots'):
        CubicPath(np.array([0.0, 1.0, 1.0]), np.zeros((3, 2)))
    with pytest.raises(ValueError, match='increasing finite knots'):
        CubicPath(np.array([0.0, 1.0, 2.0]), np.zeros((2, 2)))
    with pytest.raises(ValueError, match='increasing finite knots'):
        CubicPath(np.array([0.0, 1.0, 2.0]), np.array([[0.0], [np.nan], [1.0]]))
    with pytest.raises(ValueError, match='order 3'):
        CubicPath(np.array([0.0, 1.0]), np.zeros((2, 2)))(np.array([0.5]), 3)


def _random_problem(rng, knots: int):
    """Return a joint path like the arm's (6 joints, wavy), its grid, limits as a robot's."""
    ss = np.concatenate([[0.0], np.cumsum(rng.uniform(0.02, 0.3, knots - 1))])
    q = np.cumsum(rng.normal(scale=0.15, size=(knots, 6)), axis=0)
    tool = np.concatenate([[0.0], np.cumsum(rng.uniform(0.005, 0.08, knots - 1))])
    values = np.column_stack([q, tool])
    grid = np.sort(np.concatenate([ss, 0.5 * (ss[1:] + ss[:-1])]))
    velocity = np.append(rng.uniform(0.5, 2.5, 6), rng.uniform(0.05, 0.3))
    acceleration = np.append(rng.uniform(1.0, 8.0, 6), rng.uniform(0.2, 1.0))
    return ss, values, grid, velocity, acceleration


def _toppra_speeds(ss, values, grid, velocity, acceleration) -> np.ndarray:
    path = toppra.SplineInterpolator(ss, values)
    constraints = [
        toppra.constraint.JointVelocityConstraint(np.column_stack([-velocity, velocity])),
        toppra.constraint.JointAccelerationConstraint(
            np.column_stack([-acceleration, acceleration]),
            discretization_scheme=toppra.constraint.DiscretizationType.Interpolation)]
    solver = toppra.algorithm.TOPPRA(constraints, path, gridpoints=grid,
                                     solver_wrapper='seidel')
    return np.asarray(solver.compute_parameterization(0.0, 0.0)[1], dtype=float)


def _duration(grid, sd) -> float:
    return float(np.sum(2.0 * np.diff(grid) / np.maximum(sd[1:] + sd[:-1], 1e-300)))


@pytest.mark.parametrize('knots', [2, 3, 4, 6, 9, 20, 60])
def test_path_speeds_are_toppras_and_keep_the_limits(knots):
    rng = np.random.default_rng(knots)
    for _ in range(8):
        ss, values, grid, velocity, acceleration = _random_problem(rng, knots)
        path = CubicPath(ss, values)
        first, second = path(grid, 1), path(grid, 2)
        sd, status = path_speeds(grid, first, second, velocity, acceleration)
        assert status == OK
        expected = _toppra_speeds(ss, values, grid, velocity, acceleration)
        assert np.max(np.abs(sd - expected)) <= 1e-6 * (1.0 + expected.max())
        assert _duration(grid, sd) == pytest.approx(_duration(grid, expected), rel=1e-6)
        # The limits, checked from the speeds alone.
        assert sd[0] == 0.0 and sd[-1] == 0.0 and np.all(sd[1:-1] > 0.0)
        assert np.all(np.abs(first) * sd[:, None] <= velocity * (1 + 1e-9))
        x = sd ** 2
        u = np.diff(x) / (2.0 * np.diff(grid))
        for end in (0, 1):
            rows = slice(0, -1) if end == 0 else slice(1, None)
            q_ddot = first[rows] * u[:, None] + second[rows] * x[rows, None]
            assert np.all(np.abs(q_ddot) <= acceleration * (1 + 1e-6) + 1e-9), end


def test_a_straight_line_is_the_trapezoid():
    """One coordinate along a straight line: bang-coast-bang, its time known in closed form."""
    ss = np.linspace(0.0, 2.0, 21)
    values = np.column_stack([ss, 0.5 * ss])
    grid = np.sort(np.concatenate([ss, 0.5 * (ss[1:] + ss[:-1])]))
    path = CubicPath(ss, values)
    velocity, acceleration = np.array([1.0, 10.0]), np.array([2.0, 10.0])
    sd, status = path_speeds(grid, path(grid, 1), path(grid, 2), velocity, acceleration)
    assert status == OK
    # 0.5 s up to 1 m/s over 0.25 m, 1.5 m at 1 m/s, 0.5 s down: 2.5 s; the grid's x is
    # exact for constant acceleration, so only the forward pass's margins remain.
    assert _duration(grid, sd) == pytest.approx(2.5, rel=1e-3)
    assert np.max(sd) == pytest.approx(1.0, rel=1e-3)


def test_a_path_with_nan_derivatives_or_limits_fails_with_a_status():
    rng = np.random.default_rng(3)
    ss, values, grid, velocity, acceleration = _random_problem(rng, 6)
    path = CubicPath(ss, values)
    arguments = [grid, path(grid, 1), path(grid, 2), velocity, acceleration]
    for which in range(len(arguments)):
        broken = [a.copy() for a in arguments]
        broken[which].reshape(-1)[3] = np.nan
        sd, status = path_speeds(*broken)
        assert status == NOT_FINITE, which
        assert np.all(np.isnan(sd))


def test_a_path_nearly_at_rest_at_a_grid_point_is_timed_as_toppra_times_it():
    # Every coordinate's rate ~1e-9 at the first midpoint: its velocity bound on x is
    # ~1e16, where a step down from it by the crossing's offset lost all precision (the
    # set collapsed to 0 and the segment took 1e11 s).
    ss = np.array([0.0, 0.2, 0.4])
    values = np.array([[0.0, 0.0], [1e-9, 1e-9], [0.3, 0.3]])
    grid = np.sort(np.concatenate([ss, 0.5 * (ss[1:] + ss[:-1])]))
    velocity, acceleration = np.array([1.0, 1.0]), np.array([2.0, 2.0])
    path = CubicPath(ss, values)
    _, first, second = path.derivatives(grid)
    sd, status = path_speeds(grid, first, second, velocity, acceleration)
    assert status == OK
    expected = _toppra_speeds(ss, values, grid, velocity, acceleration)
    assert np.max(np.abs(sd - expected)) <= 1e-6
    assert _duration(grid, sd) == pytest.approx(1.2685, abs=1e-4)


def test_arrays_that_disagree_and_limits_not_positive_fail_with_a_status():
    rng = np.random.default_rng(4)
    ss, values, grid, velocity, acceleration = _random_problem(rng, 5)
    _, first, second = CubicPath(ss, values).derivatives(grid)
    cases = [(grid[:-1], first, second, velocity, acceleration),
             (grid, first[:, :-1], second, velocity, acceleration),
             (grid, first, second, velocity[:-1], acceleration),
             (grid, first, second, velocity, acceleration[:3]),
             (grid[::-1].copy(), first, second, velocity, acceleration),
             (grid, first, second, np.where(np.arange(7) == 2, 0.0, velocity), acceleration),
             (grid, first, second, velocity, -acceleration)]
    for number, arguments in enumerate(cases):
        sd, status = path_speeds(*arguments)
        assert status == BAD_INPUT, number
        assert np.all(np.isnan(sd))


def test_a_segment_that_cannot_be_timed_is_an_input_error():
    from bpo_ros.core.errors import InputError
    from bpo_ros.core.trajectory_timing import toppra_segment
    knots = np.array([[0.0, 0.0], [0.1, 0.0], [0.1, 0.0], [0.2, 0.1]])
    limits = np.ones(2)
    with pytest.raises(InputError, match='cannot be timed.*0.1, 0.1'):
        toppra_segment(knots, np.array([0.0, 0.1, 0.1, 0.2]), np.array([0.0, 0.1, 0.1, 0.2]),
                       limits, limits, 0.2, 0.5)
    with pytest.raises(InputError, match='limit is not positive'):
        toppra_segment(knots[[0, 1, 3]], np.array([0.0, 0.1, 0.2]), np.array([0.0, 0.1, 0.2]),
                       limits, limits, 0.0, 0.5)
