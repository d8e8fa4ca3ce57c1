"""FormationRenderer: frame format, what is drawn where (pixels read back from the frame),
trails, input checks, headless ``show`` and the lazy matplotlib import."""

import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from formation_env.errors import ConfigError, InputError
from formation_env.render import DESIRED_FILL, ROBOT_COLOURS, FormationRenderer

#: Desired triangle R1 R2 R3 (counter-clockwise), centroid (10, -3) [m].
DESIRED = np.array([10.0, -2.0, 9.2, -3.5, 10.8, -3.5])
#: Actual poses [x, y, psi]: the same triangle 2.5 m to the left, so nothing actual covers it.
POSE = np.array([[7.5, -2.0, 0.3], [6.7, -3.5, 1.6], [8.3, -3.5, -2.5]])


def rgb(hex_colour):
    return np.array([int(hex_colour[i:i + 2], 16) for i in (1, 3, 5)])


def to_pixel(xy, desired, width, height, view):
    """(row, col) of world point xy [m], written independently of the renderer: camera centred
    on the desired centroid, half-width `view`, equal scale in x and y."""
    cx, cy = np.asarray(desired).reshape(3, 2).mean(axis=0)
    half_h = view * height / width
    col = (xy[0] - (cx - view)) / (2 * view) * width
    row = ((cy + half_h) - xy[1]) / (2 * half_h) * height
    return int(row), int(col)


def colour_pixels(frame, hex_colour, tol=40):
    """Number of pixels within `tol` (max abs per channel) of a colour."""
    return int(np.sum(np.max(np.abs(frame.astype(int) - rgb(hex_colour)), axis=-1) <= tol))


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


@pytest.mark.parametrize("width, height, view", [(480, 480, 4.0), (400, 300, 3.5)])
def test_desired_triangle_fill_at_projected_centroid(width, height, view):
    frame = FormationRenderer(width, height, view=view).draw(POSE, DESIRED, 0.0)
    xy = DESIRED.reshape(3, 2)
    centroid = xy.mean(axis=0)
    fill = rgb(DESIRED_FILL)
    row, col = to_pixel(centroid, DESIRED, width, height, view)
    assert (row, col) == (height // 2, width // 2)  # the camera follows the desired centroid
    np.testing.assert_array_equal(frame[row - 2:row + 3, col - 2:col + 3], np.broadcast_to(fill, (5, 5, 3)))
    # inside the triangle near each vertex: filled; just beyond each vertex: not
    for vertex in xy:
        inside = to_pixel(centroid + 0.8 * (vertex - centroid), DESIRED, width, height, view)
        outside = to_pixel(centroid + 1.3 * (vertex - centroid), DESIRED, width, height, view)
        np.testing.assert_array_equal(frame[inside], fill)
        assert np.any(frame[outside] != fill)
    # the actual robots (drawn in their colours) are at their projections too
    for pose, colour in zip(POSE, ROBOT_COLOURS, strict=True):
        row, col = to_pixel(pose[:2], DESIRED, width, height, view)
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
               {"view": float("nan")}, {"view": "big"}],
)
def test_bad_configuration_raises_config_error(kwargs):
    name = next(iter(kwargs))
    with pytest.raises(ConfigError, match=rf"^{name} "):
        FormationRenderer(**kwargs)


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
        from formation_env.render import FormationRenderer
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
        import formation_env.render as render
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
        import formation_env.render
        from formation_env.render import FormationRenderer
        FormationRenderer()  # constructing is lazy too
        loaded = sorted(m for m in sys.modules if m == "matplotlib" or m.startswith("matplotlib."))
        print(loaded)
    """)
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip() == "[]"
