"""FormationRenderer and the envs' render(): frame format, what is drawn where (pixels read
back from the frame), the follow and path cameras, trails, render options, input checks,
headless ``show`` and the lazy matplotlib import."""

import os
import subprocess
import sys
import textwrap

import gymnasium as gym
import numpy as np
import pytest

import formation_env
from formation_env import geometry
from formation_env.envs.render import (
    CENTROID_COLOUR,
    DESIRED_FILL,
    PATH_COLOUR,
    ROBOT_COLOURS,
    FormationRenderer,
)
from formation_env.errors import ConfigError, InputError

#: Desired triangle R1 R2 R3 (counter-clockwise), centroid (10, -3) [m].
DESIRED = np.array([10.0, -2.0, 9.2, -3.5, 10.8, -3.5])
#: Actual poses [x, y, psi]: the same triangle 2.5 m to the left, so nothing actual covers it.
POSE = np.array([[7.5, -2.0, 0.3], [6.7, -3.5, 1.6], [8.3, -3.5, -2.5]])


def rgb(hex_colour):
    return np.array([int(hex_colour[i:i + 2], 16) for i in (1, 3, 5)])


def to_pixel(xy, centre, width, height, view):
    """(row, col) of world point xy [m], written independently of the renderer: camera centred
    on `centre` (the follow view: the actual centroid), half-width `view`, equal scale in x and y."""
    cx, cy = centre
    half_h = view * height / width
    col = (xy[0] - (cx - view)) / (2 * view) * width
    row = ((cy + half_h) - xy[1]) / (2 * half_h) * height
    return int(row), int(col)


def colour_mask(frame, hex_colour, tol=40):
    """Pixels within `tol` (max abs per channel) of a colour, (H, W) bool."""
    return np.max(np.abs(frame.astype(int) - rgb(hex_colour)), axis=-1) <= tol


def colour_pixels(frame, hex_colour, tol=40):
    """Number of pixels within `tol` (max abs per channel) of a colour."""
    return int(np.sum(colour_mask(frame, hex_colour, tol)))


@pytest.mark.parametrize("width, height", [(480, 480), (301, 257)])
def test_frame_shape_and_dtype(width, height):
    r = FormationRenderer(width=width, height=height)
    frame = r.draw(POSE, DESIRED, 0.0)
    assert frame.shape == (height, width, 3)
    assert frame.dtype == np.uint8
    assert frame.flags.c_contiguous
    # a copy, not a view of the canvas that the next draw would overwrite
    again = frame.copy()
    r.draw(POSE + 0.5, DESIRED, 1.0)
    np.testing.assert_array_equal(frame, again)
    r.close()


def test_frame_is_deterministic_and_changes_with_pose():
    a = FormationRenderer(trail=0).draw(POSE, DESIRED, 1.0)
    b = FormationRenderer(trail=0).draw(POSE, DESIRED, 1.0)
    np.testing.assert_array_equal(a, b)
    moved = POSE.copy()
    moved[0, :2] += (0.0, 0.5)
    c = FormationRenderer(trail=0).draw(moved, DESIRED, 1.0)
    assert np.any(a != c)
    turned = POSE.copy()
    turned[1, 2] += np.pi / 2  # heading only: the marker turns
    d = FormationRenderer(trail=0).draw(turned, DESIRED, 1.0)
    assert np.any(a != d)


def test_time_label_changes_the_frame():
    a = FormationRenderer(trail=0).draw(POSE, DESIRED, 1.0)
    b = FormationRenderer(trail=0).draw(POSE, DESIRED, 12.3)
    diff = np.argwhere(np.any(a != b, axis=-1))
    assert diff.size
    assert diff[:, 0].max() < 60 and diff[:, 1].max() < 200  # only the top-left label


@pytest.mark.parametrize("width, height, view", [(480, 480, 4.0), (400, 300, 3.8)])
def test_desired_triangle_fill_at_projected_centroid(width, height, view):
    frame = FormationRenderer(width, height, follow_width=2 * view).draw(POSE, DESIRED, 0.0)
    xy = DESIRED.reshape(3, 2)
    centroid = xy.mean(axis=0)
    camera = POSE[:, :2].mean(axis=0)  # the follow view centres on the actual centroid
    fill = rgb(DESIRED_FILL)
    row, col = to_pixel(centroid, camera, width, height, view)
    np.testing.assert_array_equal(frame[row - 2:row + 3, col - 2:col + 3], np.broadcast_to(fill, (5, 5, 3)))
    # inside the triangle near each vertex: filled; just beyond each vertex: not
    for vertex in xy:
        inside = to_pixel(centroid + 0.8 * (vertex - centroid), camera, width, height, view)
        outside = to_pixel(centroid + 1.3 * (vertex - centroid), camera, width, height, view)
        np.testing.assert_array_equal(frame[inside], fill)
        assert np.any(frame[outside] != fill)
    # the actual robots (drawn in their colours) are at their projections too
    for pose, colour in zip(POSE, ROBOT_COLOURS, strict=True):
        row, col = to_pixel(pose[:2], camera, width, height, view)
        patch = frame[row - 3:row + 4, col - 3:col + 4]
        assert colour_pixels(patch, colour) > 0


def test_trails_grow_then_reset_clears_them():
    r = FormationRenderer(trail=50)
    first = r.draw(POSE, DESIRED, 0.0)
    counts = []
    for k in range(1, 31):
        pose = POSE.copy()
        pose[:, 1] += 0.05 * k  # robots drive up, leaving vertical trails
        frame = r.draw(pose, DESIRED, 0.0)
        counts.append(colour_pixels(frame, ROBOT_COLOURS[0]))
    assert r._trail_n == 31
    assert counts[-1] > counts[0] + 50  # the blue trail grew by ~1.5 m = 90 px
    assert all(b >= a for a, b in zip(counts[:-1], counts[1:], strict=True))
    r.reset()
    assert r._trail_n == 0
    # after reset a frame is exactly what a fresh renderer draws
    np.testing.assert_array_equal(r.draw(POSE, DESIRED, 0.0), first)


def test_trail_keeps_only_the_last_positions():
    r = FormationRenderer(trail=5)
    for k in range(12):
        r.draw(POSE + [k, 0.0, 0.0], DESIRED, 0.0)
    assert r._trail_n == 5
    np.testing.assert_allclose(r._trail_buf[:, 0, 0], POSE[0, 0] + np.arange(7, 12))
    line_x = r._trails[0].get_xdata()
    np.testing.assert_allclose(line_x, POSE[0, 0] + np.arange(7, 12))
    # trail=0: no trail at all
    r0 = FormationRenderer(trail=0)
    r0.draw(POSE, DESIRED, 0.0)
    r0.draw(POSE + 1.0, DESIRED, 0.0)
    assert len(r0._trails[0].get_xdata()) == 0


@pytest.mark.parametrize(
    "arg, pose, desired, t",
    [
        ("pose", np.where(np.eye(3, dtype=bool), np.nan, POSE), DESIRED, 0.0),
        ("pose", POSE + [[0, 0, np.inf], [0, 0, 0], [0, 0, 0]], DESIRED, 0.0),
        ("desired", POSE, np.r_[DESIRED[:5], -np.inf], 0.0),
        ("t", POSE, DESIRED, float("nan")),
        ("t", POSE, DESIRED, float("inf")),
    ],
)
def test_non_finite_input_raises_value_error_naming_the_argument(arg, pose, desired, t):
    r = FormationRenderer()
    with pytest.raises(ValueError, match=rf"^{arg} ") as info:
        r.draw(pose, desired, t)
    assert isinstance(info.value, InputError)
    assert r._trail_n == 0  # nothing appended


@pytest.mark.parametrize(
    "arg, pose, desired",
    [("pose", POSE[:2], DESIRED), ("pose", POSE.ravel(), DESIRED), ("desired", POSE, DESIRED.reshape(3, 2))],
)
def test_wrong_shape_raises_naming_the_argument(arg, pose, desired):
    with pytest.raises(InputError, match=rf"^{arg} must have shape"):
        FormationRenderer().draw(pose, desired, 0.0)


@pytest.mark.parametrize(
    "kwargs", [{"width": 0}, {"height": -3}, {"width": 480.0}, {"trail": -1}, {"view": 0.0},
               {"view": float("nan")}, {"view": "big"}, {"follow_width": 0.0}, {"follow_width": -2},
               {"follow_width": float("inf")}, {"follow_width": "wide"}, {"follow_width": True},
               {"show_path": 1}, {"show_desired": "no"}, {"show_legend": None}],
)
def test_bad_configuration_raises_config_error(kwargs):
    name = next(iter(kwargs))
    with pytest.raises(ConfigError, match=rf"^{name} "):
        FormationRenderer(**kwargs)


#: A sinusoid like the paper's: centroid path (M, 2) [m] from (0, 4) to (12, 4).
_S = np.linspace(0.0, 1.0, 301)
PATH = np.c_[12.0 * _S, 4.0 * np.cos(2 * np.pi * _S)]


def formation_at(xy):
    """Pose (3, 3) and desired (6,) of the DESIRED triangle moved to centroid xy."""
    desired = (DESIRED.reshape(3, 2) - DESIRED.reshape(3, 2).mean(axis=0) + xy).ravel()
    pose = np.c_[desired.reshape(3, 2), np.zeros(3)]
    return pose, desired


def project(xy, camera, width, height):
    """(rows, cols) int arrays of world points xy (K, 2) in a frame with window `camera` =
    (x_min, x_max, y_min, y_max) [m]."""
    x0, x1, y0, y1 = camera
    cols = ((xy[:, 0] - x0) / (x1 - x0) * width).astype(int)
    rows = ((y1 - xy[:, 1]) / (y1 - y0) * height).astype(int)
    return rows, cols


def path_colour_share(frame, xy, camera, away_from=(), radius=1.0):
    """Share of the projected points xy farther than `radius` [m] from every point of
    `away_from` (the robots) whose 3x3 neighbourhood holds the path colour."""
    far = np.ones(len(xy), bool)
    for p in away_from:
        far &= np.hypot(*(xy - p).T) > radius
    rows, cols = project(xy[far], camera, frame.shape[1], frame.shape[0])
    mask = colour_mask(frame, PATH_COLOUR, tol=10)
    inside = (rows >= 1) & (rows < frame.shape[0] - 1) & (cols >= 1) & (cols < frame.shape[1] - 1)
    assert inside.sum() > 5  # enough points to judge by
    hits = [mask[r - 1:r + 2, c - 1:c + 2].any() for r, c in zip(rows[inside], cols[inside], strict=True)]
    return float(np.mean(hits))


def test_path_view_frames_the_whole_path_and_keeps_its_camera():
    width, height = 400, 300
    r = FormationRenderer(width, height, view="path", show_legend=False)
    r.reset(path=PATH)
    pose, desired = formation_at(PATH[0])
    first = r.draw(pose, desired, 0.0)
    camera = r.camera
    x0, x1, y0, y1 = camera
    assert x0 < PATH[:, 0].min() - 0.5 and x1 > PATH[:, 0].max() + 0.5  # the path plus margins
    assert y0 < PATH[:, 1].min() - 0.5 and y1 > PATH[:, 1].max() + 0.5
    assert x0 < pose[:, 0].min() and y1 > pose[:, 1].max()  # and the robots' start
    assert (x1 - x0) / (y1 - y0) == pytest.approx(width / height)  # equal scale in x and y
    assert path_colour_share(first, PATH, camera, away_from=pose[:, :2]) > 0.95
    for k in range(1, 40):  # the formation drives along the first third of the path
        pose, desired = formation_at(PATH[2 * k])
        frame = r.draw(pose, desired, 0.1 * k)
        assert r.camera == camera
    # far from where the robots went, the pixels did not move: the camera is fixed
    rows, cols = project(PATH[200:], camera, width, height)
    np.testing.assert_array_equal(frame[rows, cols], first[rows, cols])
    assert path_colour_share(frame, PATH[120:], camera, away_from=pose[:, :2]) > 0.95
    # the centroid trail (black) lies over the path it followed
    rows, cols = project(PATH[10:70:5], camera, width, height)
    assert all(colour_mask(frame[r_ - 1:r_ + 2, c_ - 1:c_ + 2], CENTROID_COLOUR, tol=60).any()
               for r_, c_ in zip(rows, cols, strict=True))
    # a new episode re-frames on its own path
    r.reset(path=PATH + (30.0, -10.0))
    pose, desired = formation_at(PATH[0] + (30.0, -10.0))
    r.draw(pose, desired, 0.0)
    nx0, nx1, ny0, ny1 = r.camera
    assert nx0 < 30.0 < 42.0 < nx1 and ny0 < -14.0 < -6.0 < ny1
    assert (nx1 - nx0) == pytest.approx(x1 - x0)


def test_follow_view_centres_on_the_formation_centroid_and_draws_the_path():
    width, height, follow_width = 360, 240, 6.0
    r = FormationRenderer(width, height, follow_width=follow_width, show_legend=False)
    r.reset(path=PATH)
    for k in (0, 40, 80, 150):
        pose, desired = formation_at(PATH[k])
        pose[:, :2] += (0.4, -0.3)  # the robots lag their desired positions
        frame = r.draw(pose, desired, 0.1 * k)
        centroid = pose[:, :2].mean(axis=0)
        x0, x1, y0, y1 = r.camera
        np.testing.assert_allclose([(x0 + x1) / 2, (y0 + y1) / 2], centroid)
        assert (x1 - x0, y1 - y0) == pytest.approx((follow_width, follow_width * height / width))
        for p, colour in zip(pose, ROBOT_COLOURS, strict=True):  # independent projection
            row, col = to_pixel(p[:2], centroid, width, height, follow_width / 2)
            assert colour_pixels(frame[row - 3:row + 4, col - 3:col + 4], colour) > 0
        ahead = PATH[k + 10:k + 100]  # the path still to drive (partly in the window)
        assert path_colour_share(frame, ahead, r.camera, away_from=pose[:, :2]) > 0.9


def test_show_options_remove_what_they_name():
    pose, desired = formation_at(PATH[100])
    frames = {}
    for show_path in (True, False):
        for show_desired in (True, False):
            r = FormationRenderer(show_path=show_path, show_desired=show_desired)
            r.reset(path=PATH)
            frames[show_path, show_desired] = f = r.draw(pose, desired, 0.0)
            # the centre is the desired centroid (robots on it): fill, else the path below it
            centre = f[240, 240]
            if show_desired:
                np.testing.assert_array_equal(centre, rgb(DESIRED_FILL))
            elif show_path:
                np.testing.assert_array_equal(centre, rgb(PATH_COLOUR))
            else:
                assert colour_pixels(f[238:243, 238:243], "#ffffff", tol=20) == 25
            assert (colour_pixels(f, PATH_COLOUR, tol=10) > 200) == show_path


def test_legend_is_bottom_left_and_optional():
    pose, desired = formation_at(PATH[100])
    with_legend = FormationRenderer().draw(pose, desired, 0.0)
    without = FormationRenderer(show_legend=False).draw(pose, desired, 0.0)
    diff = np.argwhere(np.any(with_legend != without, axis=-1))
    assert diff.size
    assert diff[:, 0].min() > 480 - 100 and diff[:, 1].max() < 200
    # its robot entries show the robots' colours
    box = with_legend[diff[:, 0].min():, :diff[:, 1].max() + 1]
    assert all(colour_pixels(box, c) > 5 for c in ROBOT_COLOURS)


@pytest.mark.parametrize(
    "arg, kwargs",
    [("path", {"path": np.zeros((4, 3))}), ("path", {"path": np.zeros(4)}),
     ("bounds", {"bounds": [[0.0, np.nan]]}), ("path", {"path": "far"})],
)
def test_reset_checks_path_and_bounds(arg, kwargs):
    r = FormationRenderer()
    with pytest.raises(InputError, match=rf"^{arg} "):
        r.reset(**kwargs)


# ------------------------------------------------------------------ through the envs
def rollout(env, steps, seed=0, options=None):
    """Frames of a reset and `steps` baseline steps (fewer if the episode ends)."""
    from baselines.policy import BaselinePolicy

    env.reset(seed=seed, options=options)
    policy = BaselinePolicy(env.core)
    policy.reset()
    frames = [env.render()]
    for _ in range(steps):
        if not env.agents:
            break
        env.step(policy.parallel_actions())
        frames.append(env.render())
    return frames


@pytest.mark.parametrize("view", ["follow", "path"])
def test_frames_keep_one_size_over_episodes(view):
    rng = np.random.default_rng(0)
    env = formation_env.parallel_env(render_mode="rgb_array", scenario="train", max_cycles=40)
    env.set_render_options(view=view, size=(320, 240))
    shapes = set()
    for seed in (0, 1):  # two episodes with different paths
        env.reset(seed=seed)
        shapes.add((env.render().shape, env.render().dtype))
        while env.agents:  # random actions: the robots wander off the path
            env.step({a: rng.uniform(-1, 1, 2) for a in env.agents})
            frame = env.render()
            shapes.add((frame.shape, frame.dtype))
    assert shapes == {((240, 320, 3), np.dtype(np.uint8))}
    # the Gymnasium face, behind its wrappers
    genv = gym.make("formation_env/Formation-v0", render_mode="rgb_array", max_cycles=40)
    genv.unwrapped.set_render_options(view=view, size=(320, 240))
    genv.reset(seed=0)
    shapes = {genv.render().shape}
    for _ in range(40):
        genv.step(genv.action_space.sample())
        shapes.add(genv.render().shape)
    assert shapes == {(240, 320, 3)}
    genv.close()


def test_env_path_view_draws_the_episode_plan_with_a_fixed_camera():
    env = formation_env.parallel_env(render_mode="rgb_array")  # the paper's 60 s path
    env.set_render_options(view="path", show_legend=False)
    frames = rollout(env, 120)
    renderer = env._renderer
    camera = renderer.camera
    core = env.core
    # the plan at every step of the episode, one time at a time
    t = np.arange(core.max_cycles + 1) * core.dt
    path = np.array([core._plan(tk)[0][0, :2] for tk in t])
    x0, x1, y0, y1 = camera
    assert x0 < path[:, 0].min() and x1 > path[:, 0].max()
    assert y0 < path[:, 1].min() and y1 > path[:, 1].max()
    start = geometry.inverse(core._plan(0.0)[0][0]).reshape(3, 2)
    assert path_colour_share(frames[0], path[30:], camera, away_from=start) > 0.95
    assert renderer.camera == camera  # fixed over the 120 steps
    pose = core.signals["pose"][0, :, :2]
    assert path_colour_share(frames[-1], path[150:], camera, away_from=pose) > 0.95
    # the time label follows the episode
    assert np.any(frames[-1][:30, :120] != frames[0][:30, :120])


def test_env_follow_view_keeps_the_formation_centroid_at_the_centre():
    env = formation_env.parallel_env(render_mode="rgb_array", scenario="train")
    width, height, follow_width = 320, 320, 6.0
    env.set_render_options(follow_width=follow_width, size=(width, height), show_legend=False)
    env.reset(seed=3)
    from baselines.policy import BaselinePolicy

    policy = BaselinePolicy(env.core)
    policy.reset()
    centroids = []
    for k in range(120):
        if k % 30 == 0:
            frame = env.render()
            pose = env.core.signals["pose"][0]
            centroid = pose[:, :2].mean(axis=0)
            centroids.append(centroid)
            x0, x1, y0, y1 = env._renderer.camera
            np.testing.assert_allclose([(x0 + x1) / 2, (y0 + y1) / 2], centroid, atol=1e-9)
            for p, colour in zip(pose, ROBOT_COLOURS, strict=True):
                row, col = to_pixel(p[:2], centroid, width, height, follow_width / 2)
                assert colour_pixels(frame[row - 3:row + 4, col - 3:col + 4], colour) > 0
        env.step(policy.parallel_actions())
    assert np.ptp(np.array(centroids), axis=0).max() > 1.0  # the camera did move with it


@pytest.mark.parametrize(
    "name, options",
    [("unknown render option", {"colour": "red"}), ("unknown render option", {"width": 320}),
     ("view", {"view": "top"}), ("view", {"view": 4.0}), ("follow_width", {"follow_width": 0}),
     ("follow_width", {"follow_width": float("nan")}), ("size", {"size": (0, 240)}),
     ("size", {"size": (320,)}), ("size", {"size": "big"}), ("size", {"size": (320.0, 240)}),
     ("size", {"size": (True, 240)}), ("trail", {"trail": -1}), ("trail", {"trail": 2.5}),
     ("show_path", {"show_path": "yes"}), ("show_desired", {"show_desired": None}),
     ("show_legend", {"show_legend": 0})],
)
def test_bad_render_options_raise_config_error_and_change_nothing(name, options):
    env = formation_env.parallel_env(render_mode="rgb_array")
    env.set_render_options(view="path", size=(200, 100))
    before = env.render_options
    with pytest.raises(ConfigError, match=rf"^{name}") as info:
        env.set_render_options(**{"trail": 10, **options})
    assert "\n" not in str(info.value)
    assert env.render_options == before
    env.reset(seed=0)
    assert env.render().shape == (100, 200, 3)


def test_render_options_persist_over_reset_and_close():
    env = formation_env.parallel_env(render_mode="rgb_array")
    assert env.render_options["view"] == "follow" and env.render_options["size"] == (480, 480)
    env.set_render_options(size=(200, 150))
    env.set_render_options(view="path")  # keeps the size
    assert env.render_options["size"] == (200, 150) and env.render_options["view"] == "path"
    env.reset(seed=0)
    assert env.render().shape == (150, 200, 3)
    env.close()
    env.reset(seed=1)
    assert env.render().shape == (150, 200, 3)
    options = env.render_options
    options["size"] = (1, 1)  # a copy
    assert env.render_options["size"] == (200, 150)


def test_render_is_deterministic_and_options_apply_mid_episode():
    env = formation_env.parallel_env(render_mode="rgb_array")
    a = rollout(env, 20)[-1]
    b = rollout(env, 20)[-1]
    np.testing.assert_array_equal(a, b)
    env.set_render_options(size=(100, 80))  # takes effect at the next render
    assert env.render().shape == (80, 100, 3)


def test_a_plan_that_cannot_be_evaluated_ahead_warns_and_renders(monkeypatch):
    env = formation_env.parallel_env(render_mode="rgb_array")
    env.set_render_options(show_legend=False)
    env.reset(seed=0)

    class Stopping:
        def select(self, indices):
            raise ConfigError("centroid path of formation 0 stops at t = 7 s")

    monkeypatch.setattr(type(env.core), "_plan", property(lambda self: Stopping()))
    with pytest.warns(RuntimeWarning, match="no desired path drawn"):
        frame = env.render()
    assert frame.shape == (480, 480, 3)
    assert colour_pixels(frame, PATH_COLOUR, tol=10) == 0


def run_python(code):
    env = {**os.environ, "MPLBACKEND": "Agg"}
    env.pop("DISPLAY", None)
    return subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True,
                          env=env, timeout=120)


def test_show_is_a_no_op_under_agg():
    res = run_python("""
        import warnings
        warnings.simplefilter("error")
        import numpy as np
        import matplotlib
        import matplotlib.pyplot as plt
        from formation_env.envs.render import FormationRenderer
        assert matplotlib.get_backend().lower() == "agg", matplotlib.get_backend()
        r = FormationRenderer(width=200, height=160)
        pose = np.array([[0.0, 1.0, 0.0], [-1.0, -1.0, 1.0], [1.0, -1.0, 2.0]])
        for k in range(3):
            r.show(r.draw(pose + 0.1 * k, pose[:, :2].ravel(), 0.1 * k))
        assert plt.get_fignums() == [], plt.get_fignums()
        r.close()
        r.close()
        print("ok")
    """)
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip() == "ok"


def test_show_window_path_reuses_and_recreates_its_figure():
    """The interactive branch, run under Agg by pretending Agg is interactive."""
    res = run_python("""
        import numpy as np
        import matplotlib.pyplot as plt
        import formation_env.envs.render as render
        render._NON_INTERACTIVE = frozenset()
        r = render.FormationRenderer(width=200, height=160)
        pose = np.array([[0.0, 1.0, 0.0], [-1.0, -1.0, 1.0], [1.0, -1.0, 2.0]])
        frame = r.draw(pose, pose[:, :2].ravel(), 0.0)
        r.show(frame)
        r.show(np.zeros_like(frame))
        assert len(plt.get_fignums()) == 1
        assert r._window[1].get_array().shape == (160, 200, 3)
        assert not r._window[1].get_array().any()  # set_data of the second frame
        plt.close("all")  # the user closes the window: the next show opens a new one
        r.show(frame)
        assert len(plt.get_fignums()) == 1
        r.close()
        assert plt.get_fignums() == []
        print("ok")
    """)
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip() == "ok"


def test_show_rejects_a_bad_frame():
    with pytest.raises(InputError, match="frame"):
        FormationRenderer().show(np.zeros((10, 10, 4), dtype=np.uint8))


def test_draw_after_close_rebuilds():
    r = FormationRenderer(trail=0)
    a = r.draw(POSE, DESIRED, 0.0)
    r.close()
    np.testing.assert_array_equal(r.draw(POSE, DESIRED, 0.0), a)


def test_import_does_not_import_matplotlib():
    res = run_python("""
        import sys
        import formation_env
        import formation_env.envs.render
        from formation_env.envs.render import FormationRenderer
        FormationRenderer()  # constructing is lazy too
        formation_env.parallel_env(render_mode="rgb_array").set_render_options(view="path", size=(64, 48))
        loaded = sorted(m for m in sys.modules if m == "matplotlib" or m.startswith("matplotlib."))
        print(loaded)
    """)
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip() == "[]"


def test_obstacles_are_drawn_where_they_are_and_dropped_at_the_next_reset():
    from formation_env.envs.render import OBSTACLE_COLOUR, REFERENCE_COLOUR
    from formation_env.obstacles import Obstacles

    width = height = 480
    view = 4.0
    camera = POSE[:, :2].mean(axis=0)
    r = FormationRenderer(width, height, follow_width=2 * view, show_legend=False)
    circle = (camera[0] + 2.0, camera[1] + 2.0, 0.5)  # clear of the robots and the triangle
    wall_ends = [camera[0] - 3.0, camera[1] + 3.0, camera[0] - 1.0, camera[1] + 3.0]
    r.reset(obstacles=Obstacles([circle], [wall_ends]))
    frame = r.draw(POSE, DESIRED, 0.0, reference=camera + 1.0)
    row, col = to_pixel(circle[:2], camera, width, height, view)
    assert colour_mask(frame[row - 2:row + 3, col - 2:col + 3], OBSTACLE_COLOUR, tol=25).all()
    wall = to_pixel((camera[0] - 2.0, camera[1] + 3.0), camera, width, height, view)
    assert colour_pixels(frame[wall[0] - 2:wall[0] + 3, wall[1] - 2:wall[1] + 3], OBSTACLE_COLOUR, tol=25) > 0
    r.draw(POSE, DESIRED, 0.1, reference=camera + 1.5)
    assert colour_pixels(r.draw(POSE, DESIRED, 0.2, reference=camera + 2.0), REFERENCE_COLOUR) > 0
    r.reset()
    assert colour_pixels(r.draw(POSE, DESIRED, 0.0), OBSTACLE_COLOUR, tol=25) == 0
    with pytest.raises(InputError, match="obstacles must be an Obstacles"):
        r.reset(obstacles=[circle])


def test_env_draws_its_scene_obstacles():
    from formation_env.envs.render import OBSTACLE_COLOUR

    env = formation_env.parallel_env(scenario="gap", action_layer="residual", online_planner="reactive",
                                     render_mode="rgb_array")
    env.set_render_options(view="path")
    env.reset(seed=1)
    assert colour_pixels(env.render(), OBSTACLE_COLOUR, tol=25) > 100
    env.reset(seed=1, options={"scenario": "paper"})
    assert colour_pixels(env.render(), OBSTACLE_COLOUR, tol=25) == 0
