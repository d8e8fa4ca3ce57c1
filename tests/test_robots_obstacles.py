"""The on-line planning layer for R > 3 robots (issue 15): the R-robot column the planners
narrow to, the reactive planner and the planning action layer moving every robot's
references (followers included), and the obstacle metrics over all R robots. R = 3 is
unchanged: tests/test_online.py, test_obstacles.py and scripts/env_fingerprint.py."""

from __future__ import annotations

import numpy as np
import pytest

from formation_env import ConfigError, geometry
from formation_env.envs.core import FormationCore
from formation_env.obstacles.constants import COLUMN_SHAPE
from formation_env.online import ReactivePlanner, column_shape

SPACING = COLUMN_SHAPE[0]  # [m] between the column's places


def _points(shape: np.ndarray) -> np.ndarray:
    """(R, 2) robot positions of a shape (2R - 3,) at centroid 0, psiF = 0 (facing +y)."""
    return geometry.inverse_n(np.concatenate([np.zeros(3), shape]), check=False).reshape(-1, 2)


def _ahead(r: int) -> np.ndarray:
    """A triangle with the followers in a file ahead of R1 (R1 is not the front robot)."""
    points = [(0.0, 0.5), (-0.5, -0.3), (0.5, -0.3)] + [(0.0, 0.5 + 0.7 * j) for j in range(1, r - 2)]
    return geometry.forward_n(np.array(points).reshape(-1))[3:]


def _families(r: int) -> dict[str, np.ndarray]:
    side = 1.0  # [m] neighbours' distance
    return {"polygon": geometry.regular_polygon(r, side / (2 * np.sin(np.pi / r)), spread=True),
            "polygon_neighbours": geometry.regular_polygon(r, side / (2 * np.sin(np.pi / r))),
            "wedge": geometry.wedge(r, 0.8, 0.6), "line": geometry.line_abreast(r, 0.8),
            "column": geometry.column(r, 0.8), "followers_ahead": _ahead(r)}


def _closest_pair_along_blend(held: np.ndarray, column: np.ndarray) -> float:
    """The smallest distance [m] between two robots along (1 - l) held + l column, l in [0, 1]."""
    best = np.inf
    for lam in np.linspace(0.0, 1.0, 201):
        x = _points((1.0 - lam) * held + lam * column)
        d = np.linalg.norm(x[:, None] - x[None], axis=-1)
        best = min(best, d[np.triu_indices(len(x), 1)].min())
    return best


def test_the_three_robot_column_is_the_scenes_column() -> None:
    np.testing.assert_array_equal(column_shape(3), COLUMN_SHAPE)
    np.testing.assert_array_equal(column_shape(3, geometry.regular_polygon(3, 1.0)), COLUMN_SHAPE)


@pytest.mark.parametrize("r", [4, 5, 7, 12])
@pytest.mark.parametrize("family", ["polygon", "wedge", "line", "column"])
def test_the_r_robot_column_is_a_file_in_the_held_order(r: int, family: str) -> None:
    held = _families(r)[family]
    x = _points(column_shape(r, held))
    lateral = x[:, 0] - x[0, 0]
    side = abs(_points(np.array(COLUMN_SHAPE))[1, 0] - _points(np.array(COLUMN_SHAPE))[0, 0])
    np.testing.assert_allclose(np.abs(lateral[1:3]), side, atol=1e-9)  # R2, R3 just off the axis
    np.testing.assert_allclose(lateral[3:], 0.0, atol=1e-9)  # the others on it
    # R1 at the head; the others SPACING apart behind it, in their order along the held shape
    behind = x[0, 1] - x[1:, 1]
    np.testing.assert_allclose(np.sort(behind), SPACING * np.arange(1, r), atol=1e-9)
    held_lon = _points(held)[1:, 1]
    assert np.all(np.diff(held_lon[np.argsort(behind)]) <= 1e-9)  # front to back in both


@pytest.mark.parametrize("r", [4, 6])
def test_followers_held_ahead_of_r1_stay_ahead_in_the_column(r: int) -> None:
    held = _ahead(r)
    x, h = _points(column_shape(r, held)), _points(held)
    order = np.argsort(-np.round(h[:, 1], 9), kind="stable")  # front to back (R2, R3 tie: index order)
    np.testing.assert_array_equal(np.argsort(-x[:, 1]), order)
    np.testing.assert_allclose(np.diff(np.sort(x[:, 1])), SPACING, atol=1e-9)


@pytest.mark.parametrize("r", range(4, 13))
def test_a_blend_to_the_column_keeps_every_pair_of_robots_apart(r: int) -> None:
    """Linear in the shape coordinates (what the planners' l does): with the held order no two
    robots come within the env's 0.3 m collision distance for any family; in index order
    they do (the polygon's followers ahead of R2, R3 cross them)."""
    for name, held in _families(r).items():
        assert _closest_pair_along_blend(held, column_shape(r, held)) > 0.45, name
    if r >= 6:
        assert _closest_pair_along_blend(_families(r)["polygon"], column_shape(r)) < 0.3


def _episodes(scenario: str, r: int, planner: str, n: int = 16) -> dict[str, np.ndarray]:
    """One episode of each of n formations at the residual layer, zero residual (the paper's
    controller); the outputs at each episode's end."""
    core = FormationCore(n, scenario=scenario, action_layer="residual", online_planner=planner, num_robots=r)
    core.reset(seed=0)
    action, done = np.zeros((n, r, 2)), np.zeros(n, dtype=bool)
    ends = {k: np.zeros(n) for k in ("collision", "hit", "min_clearance", "truncated")}
    while not done.all():
        core.advance(action)
        out = core.outputs
        new = (out.terminated | out.truncated) & ~done
        if new.any():
            ends["collision"][new] = out.collision[new]
            ends["hit"][new] = core.obstacle_metrics()["obstacle_collision"][new]
            ends["min_clearance"][new] = core.obstacle_metrics()["min_clearance"][new]
            ends["truncated"][new] = out.truncated[new]
            done |= new
    return ends


@pytest.mark.parametrize(("scenario", "r"), [("corridor", 6), ("gap", 4), ("obstacle_field", 7)])
def test_the_reactive_planner_takes_r_robots_through_the_scenes(scenario: str, r: int) -> None:
    """Without a planner every formation of the default polygon hits an obstacle; the
    reactive planner (followers checked, blended to the R-robot column) takes at least 15 of
    16 through to the time limit, none of them colliding with each other."""
    none = _episodes(scenario, r, "none")
    assert none["hit"].all()
    reactive = _episodes(scenario, r, "reactive")
    assert reactive["truncated"].sum() >= 15
    assert np.array_equal(reactive["collision"], reactive["hit"])  # no robot-robot collision
    assert np.all(reactive["min_clearance"][reactive["truncated"] == 1] > 0.0)


def test_the_planning_layer_reads_every_robots_action_and_moves_the_followers() -> None:
    """The targets are the mean over all R robots' actions (a[0] x offset_max, clip(a[1], 0, 1))
    and one step of the critically damped filter from rest moves o, l as its formula says; the
    followers' references are blended with the triangle's: (1 - l) d_held + l d_column."""
    r, settings = 5, ReactivePlanner()
    core = FormationCore(1, scenario="corridor", action_layer="planning", num_robots=r)
    core.reset(seed=0)
    held = core._shape
    core.advance(np.zeros((1, r, 2)))
    q_plan = core.signals["q_des"].copy()  # o = l = 0: the off-line plan's references
    action = np.zeros((1, r, 2))
    action[0, 3:] = [0.5, 1.0]  # only the followers act
    core.advance(action)
    dt, w = core.dt, settings.omega

    def first_step(target: float, rate_max: float, acc_max: float) -> float:
        acc = np.clip(w * w * target, -acc_max, acc_max)
        return float(np.clip(acc * dt, -rate_max, rate_max) * dt)

    o = first_step(0.5 * 2 / r * settings.offset_max, settings.offset_rate, settings.offset_acc)
    lam = first_step(1.0 * 2 / r, settings.blend_rate, settings.blend_acc)
    state = core._world.state[0]
    np.testing.assert_allclose(state[:2], (o, lam), rtol=1e-12)
    q_des = core.signals["q_des"][0]
    column = column_shape(r, held)
    np.testing.assert_allclose(q_des[3:], (1.0 - lam) * held + lam * column, atol=1e-12)
    # the centroid is o left of the off-line plan's: (-cos psiFd, sin psiFd) o
    plan = core.plan(core.sim.t)[0][0]
    np.testing.assert_allclose(q_des[:2], plan[:2] + o * np.array([-np.cos(plan[2]), np.sin(plan[2])]),
                               atol=1e-12)
    assert not np.allclose(q_plan[0, :2], q_des[:2])
    assert core.obstacle_metrics()["deviation_S"][0] == pytest.approx(
        dt * np.linalg.norm(q_des[3:] - held), rel=1e-12)  # the followers' change counts too


def test_the_scheduled_planner_is_refused_for_r_robots() -> None:
    with pytest.raises(ConfigError, match="num_robots 4 holds its own shape"):
        FormationCore(1, scenario="paper_obstacles", online_planner="scheduled", num_robots=4)


def test_deviation_s_is_the_change_from_the_plans_own_shape() -> None:
    """With a scheduled R-robot shape (formation_shape's times) deviation_S measures the
    planner's change only: 0 without a planner although the shape changes, > 0 with the
    reactive planner narrowing the formation."""
    r = 5
    polygon = geometry.regular_polygon(r, 0.5 / np.sin(np.pi / r), spread=True)
    schedule = {"times": [5.0], "shapes": [polygon, geometry.wedge(r, 1.0, 0.5)], "transition": 4.0}
    for planner, changed in (("none", False), ("reactive", True)):
        core = FormationCore(2, scenario="corridor", action_layer="residual", online_planner=planner,
                             num_robots=r, formation_shape=schedule)
        core.reset(seed=0)
        for _ in range(150):
            core.advance(np.zeros((2, r, 2)))
        dev = core.obstacle_metrics()["deviation_S"]
        assert np.all(np.isfinite(dev)) and (np.all(dev > 0.1) if changed else np.all(dev == 0.0)), planner
        if not changed:  # the schedule's wedge, not the held polygon
            np.testing.assert_allclose(core.signals["q_des"][:, 3:], np.tile(schedule["shapes"][1], (2, 1)),
                                       atol=1e-12)
