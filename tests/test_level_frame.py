"""The level frame's helpers by hand: depression, horizontal range, projection, and their shape errors."""

import numpy as np
import pytest

from calib.camera import CameraModel
from calib.level import depression_tan, horizontal_range, project_level_points, rays_level
from calib.shapes import ShapeError

CAM = CameraModel((1280, 720), 2950.0, 2962.0, 652.0, 348.5, (-0.08, 0.25, 1.2e-3, -9e-4, 0.0))


def test_depression_and_horizontal_range_by_hand():
    v = np.array([[3.0, 1.0, 4.0], [0.0, -2.0, 1.0]])
    np.testing.assert_allclose(depression_tan(v), [1.0 / 5.0, -2.0])
    np.testing.assert_allclose(horizontal_range(v), [5.0, 1.0])
    assert depression_tan(np.array([[3, 1, 4]])).dtype == np.float64


@pytest.mark.parametrize("call, name", [
    (lambda: depression_tan(np.zeros((2, 2))), "v_level"),
    (lambda: horizontal_range(np.zeros((2, 2))), "p_level"),
    (lambda: project_level_points(CAM, np.zeros((2, 2)), 0.1, 0.0), "p_level"),
    (lambda: rays_level(CAM, np.zeros((2, 3)), 0.1, 0.0), "q_px"),
])
def test_shape_errors_name_the_argument(call, name):
    with pytest.raises(ShapeError) as exc:
        call()
    assert exc.value.name == name and str(exc.value).startswith(f"{name}: ")


def test_a_point_straight_ahead_and_level_projects_on_the_horizon_row_at_the_pitch():
    pitch = np.radians(8.0)
    ideal = CameraModel((1280, 720), 2950.0, 2962.0, 652.0, 348.5)
    q = project_level_points(ideal, [0.0, 0.0, 1000.0], pitch, 0.0)
    np.testing.assert_allclose(q, [652.0, 348.5 - 2962.0 * np.tan(pitch)], atol=1e-9)
    # and with roll, a point to the right of the axis sits lower in the image for positive roll
    q_r = project_level_points(ideal, [[100.0, 0.0, 1000.0]], pitch, np.radians(1.0))
    q_0 = project_level_points(ideal, [[100.0, 0.0, 1000.0]], pitch, 0.0)
    assert q_r[0, 1] < q_0[0, 1]
