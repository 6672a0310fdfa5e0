"""The OpenGL->OpenCV conversion, checked on a sphere of known size at a known pose, on both renderers."""

from __future__ import annotations

import numpy as np
import pybullet as p
import pytest

from perception.camera import CameraModel, back_project, invert_pose, look_at, project, transform
from perception.capture import capture, select_renderer, tiny_renderer
from perception.errors import PerceptionInputError
from perception.fit import fit_sphere
from workcell.bench.synthetic_scenes import add_fruit

CAMERA = CameraModel(640, 480, 60.0, 0.05, 4.0)


@pytest.fixture(params=["tiny", "egl"])
def client_and_renderer(request):
    client = p.connect(p.DIRECT)
    try:
        if request.param == "egl":
            renderer = select_renderer(client, prefer="auto")
            if renderer.name != "egl":
                pytest.skip("the eglRenderer plugin does not load here")
        else:
            renderer = tiny_renderer(client)
        yield client, renderer
    finally:
        p.disconnect(physicsClientId=client)


def test_sphere_of_known_size_is_recovered_to_sub_millimetre(client_and_renderer):
    client, renderer = client_and_renderer
    centre_world = np.array([0.85, 0.12, 1.43])
    diameter_m = 0.075
    add_fruit(client, centre_world, diameter_m, (0.8, 0.1, 0.1, 1.0))
    world_from_camera = look_at([0.0, -0.1, 1.5], [1.0, 0.0, 1.4])
    frame = capture(client, CAMERA, world_from_camera, renderer)
    assert frame.renderer == renderer.name
    assert frame.rgb.shape == (480, 640, 3) and frame.rgb.dtype == np.uint8
    assert frame.depth_m.shape == (480, 640) and frame.depth_m.dtype == np.float32
    hit = np.isfinite(frame.depth_m)
    assert 1000 < hit.sum() < 5000
    rows, cols = np.nonzero(hit)
    fit = fit_sphere(back_project(frame.depth_m, frame.intrinsic_cv, rows, cols))
    centre_fit_world = transform(frame.world_from_camera, fit.centre[None])[0]
    assert abs(2 * fit.radius_m - diameter_m) < 0.5e-3
    assert np.linalg.norm(centre_fit_world - centre_world) < 0.5e-3
    # The nearest surface point is nearer than the centre by one radius (the visible cap).
    centre_cam = transform(invert_pose(world_from_camera), centre_world[None])[0]
    assert abs(float(frame.depth_m[hit].min()) - (centre_cam[2] - diameter_m / 2)) < 1e-3
    # The blob's centroid is where the pinhole model projects the centre (within a tenth of a pixel
    # after the renderer's own pixel offset, which this pins down).
    uv = project(centre_cam[None], frame.intrinsic_cv)[0]
    assert abs(cols.mean() - uv[0]) < 0.25 and abs(rows.mean() - uv[1]) < 0.25


def test_metric_depth_inverts_the_opengl_depth_buffer():
    cam = CameraModel(8, 6, 50.0, 0.1, 10.0)
    z = np.array([0.1, 0.5, 1.0, 3.3, 9.9])
    n, f = cam.near_m, cam.far_m
    buffer = ((f * (z - n)) / (z * (f - n))).astype(np.float32)  # what OpenGL stores (float32) for eye depth z
    # The float32 buffer itself holds depth to ~1e-6 relative here (its step near 1 is 6e-8, times z / near);
    # the float32 conversion adds no more than that again: 1e-5 is 10 um at 1 m.
    assert np.allclose(cam.metric_depth(buffer[None]), z, rtol=1e-5)
    assert cam.metric_depth(buffer[None]).dtype == np.float32
    assert np.isinf(cam.metric_depth(np.array([[1.0]]))).all()


def test_look_at_gives_an_opencv_optical_frame():
    pose = look_at([0, 0, 1], [2, 0, 1])
    assert np.allclose(pose[:3, 2], [1, 0, 0])  # z forward
    assert np.allclose(pose[:3, 1], [0, 0, -1])  # y down
    assert np.allclose(pose[:3, 0], [0, -1, 0])  # x right (looking along +x, right is -y)
    assert np.allclose(np.linalg.det(pose[:3, :3]), 1.0)


@pytest.mark.parametrize("field,kwargs", [
    ("width_px", dict(width_px=0)),
    ("fov_deg", dict(fov_deg=float("nan"))),
    ("near_m", dict(near_m=-0.1)),
    ("far_m", dict(far_m=0.01)),
])
def test_bad_camera_parameters_are_input_errors(field, kwargs):
    args = dict(width_px=640, height_px=480, fov_deg=60.0, near_m=0.05, far_m=4.0) | kwargs
    with pytest.raises(PerceptionInputError) as info:
        CameraModel(**args)
    assert info.value.field == field


def test_a_frame_tells_whether_a_fruit_is_still_where_it_was_seen():
    """The wrist camera's check before a grasp (perception.pipeline.sees_past): the fruit in view, the
    same place once the fruit has gone, a leaf hiding the place, and a place outside the view."""
    from perception.pipeline import sees_past
    from workcell.bench.synthetic_scenes import add_leaf

    client = p.connect(p.DIRECT)
    try:
        renderer = tiny_renderer(client)
        here, elsewhere = np.array([0.5, 0.0, 1.4]), np.array([0.5, 0.25, 1.4])
        world_from_camera = look_at([0.0, 0.0, 1.4], here)
        fruit = add_fruit(client, here, 0.075, (0.8, 0.1, 0.1, 1.0)).body_id
        assert sees_past(capture(client, CAMERA, world_from_camera, renderer), here, 0.0375) is False
        p.resetBasePositionAndOrientation(fruit, elsewhere.tolist(), (0, 0, 0, 1), physicsClientId=client)
        frame = capture(client, CAMERA, world_from_camera, renderer)
        assert sees_past(frame, here, 0.0375) is True  # moved aside: the camera sees past its place
        assert sees_past(frame, elsewhere, 0.0375) is False  # and finds it where it went
        assert sees_past(frame, np.array([-0.5, 0.0, 1.4]), 0.0375) is None  # behind the camera
        assert sees_past(frame, np.array([0.5, 2.0, 1.4]), 0.0375) is None  # outside the view
        add_leaf(client, np.array([0.3, 0.0, 1.4]), size_m=(0.002, 0.08, 0.08))
        hidden = capture(client, CAMERA, world_from_camera, renderer)
        assert sees_past(hidden, here, 0.0375) is False  # a leaf in front: it cannot tell, so not gone
    finally:
        p.disconnect(physicsClientId=client)
