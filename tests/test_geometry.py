"""The geometry layer: one camera model, one observation geometry, one grasp-width rule."""

import numpy as np
import pytest

from handfold.geometry import NARROW_GRASP, WIDE_GRASP, ObservationGeometry, PinholeCamera, paper_grasp_width
from handfold.io import shipped_data
from handfold.recording import CameraInfo, read_metadata
from handfold.world import Camera, CameraConfig, TableConfig


def test_a_recording_camera_maps_pixels_as_the_world_camera_it_was_made_from():
    """camera.json's model and the renderer's must be the same pinhole: a turned, shifted camera
    with a bigger table maps every pixel to the same table point, and back."""
    world = Camera(CameraConfig(yaw=0.3, x=0.02, y=-0.01, distance=0.9), TableConfig(size=0.5))
    info = CameraInfo.from_dict(CameraInfo.from_camera(world).to_dict())
    uv = np.random.default_rng(0).uniform([100, 80], [540, 400], (40, 2))
    for height in (0.0, 0.02):
        np.testing.assert_allclose(info.pixel_to_table(uv, height), world.pixel_to_table(uv, height), atol=1e-12)
    points = world.pixel_to_table(uv, 0.02)
    np.testing.assert_allclose(info.table_to_pixel(points), uv, atol=1e-9)
    assert info.crop() == world.workspace_crop()
    assert ObservationGeometry.of(info) == ObservationGeometry.of(world)


def test_the_pinhole_looks_straight_down_from_its_pose():
    """Independent of the code under test: the principal point sees the table point under the
    camera, and a pixel to its right lies along the camera's x axis, turned by `yaw`, at distance
    (pixels / fx) * (distance - height)."""
    yaw, x, y, distance = 0.5, 0.03, -0.02, 0.8
    camera = PinholeCamera(width=640, height=480, fx=500.0, fy=520.0, cx=320.0, cy=240.0, distance=distance,
                           x=x, y=y, yaw=yaw)
    np.testing.assert_allclose(camera.pixel_to_table(np.array([320.0, 240.0]))[:2], [x, y], atol=1e-12)
    right = camera.pixel_to_table(np.array([420.0, 240.0]), 0.1)
    np.testing.assert_allclose(right, [x + 100 / 500 * 0.7 * np.cos(yaw), y + 100 / 500 * 0.7 * np.sin(yaw), 0.1],
                               atol=1e-12)
    # image rows run the other way round the table's y axis (the camera looks down)
    below = camera.pixel_to_table(np.array([320.0, 340.0]))
    np.testing.assert_allclose(below[:2], [x + 100 / 520 * distance * np.sin(yaw), y - 100 / 520 * distance * np.cos(yaw)],
                               atol=1e-12)


def test_camera_json_writes_every_field_of_the_camera():
    """A field added to CameraInfo but not to the file's key list would be lost on writing."""
    from dataclasses import fields

    from handfold.recording import CAMERA_KEYS

    assert sorted(CAMERA_KEYS) == sorted(f.name for f in fields(CameraInfo))


def test_a_stored_workspace_square_wins_over_the_tables():
    """A recording may crop another square than the table's (a real camera, a moved table): the
    observation must use the stored one."""
    shipped = read_metadata(sorted(shipped_data().glob("recordings/*"))[0])[0]
    moved = CameraInfo.from_dict({**shipped.to_dict(), "workspace_crop": [10, 5, 200]})
    assert ObservationGeometry.of(moved).crop == (10, 5, 200)
    assert ObservationGeometry.of(moved).crop != tuple(moved.table_square())


def test_metres_per_observation_pixel_follow_the_crop_and_the_focal_length():
    camera = PinholeCamera(width=640, height=480, fx=600.0, fy=600.0, cx=319.5, cy=239.5, distance=0.7)
    geometry = ObservationGeometry((148, 68, 343), 0.7, fx=600.0)
    # 343 camera pixels over 64 observation pixels, each camera pixel 0.7 / 600 m on the table
    assert geometry.pixel_size == pytest.approx(343 / 64 * 0.7 / 600)
    # and that is the table distance between neighbouring observation pixels
    a, b = geometry.to_table(np.array([[20.0, 30.0], [21.0, 30.0]]), camera)
    assert np.linalg.norm(a - b) == pytest.approx(geometry.pixel_size)
    with pytest.raises(ValueError, match="focal length"):
        ObservationGeometry((0, 0, 64), 0.7).pixel_size


def test_the_grasp_is_wide_near_the_edge_or_onto_cloth_and_narrow_inside():
    mask = np.zeros((64, 64), bool)
    mask[10:50, 10:50] = True
    pixel = 0.005  # 5 mm per pixel: the paper's edge distance (13.3 mm) reaches 2.7 pixels in
    geometry = ObservationGeometry((0, 0, 64), 0.7, fx=0.7 / pixel)
    assert geometry.pixel_size == pytest.approx(pixel)
    inside, edge, off = (30, 30), (30, 11), (60, 60)  # (x, y)
    assert geometry.grasp_width(mask, inside, off) == NARROW_GRASP
    assert geometry.grasp_width(mask, edge, off) == WIDE_GRASP
    assert geometry.grasp_width(mask, inside, (20, 20)) == WIDE_GRASP  # placing onto the cloth
    # (row, column): 2 pixels from the table (10 mm) is near the edge, 3 (15 mm) is not
    assert paper_grasp_width(mask, (30, 11), (60, 60), pixel) == WIDE_GRASP
    assert paper_grasp_width(mask, (30, 12), (60, 60), pixel) == NARROW_GRASP
    # the same cloth seen at 10 mm per pixel: 2 pixels in are 20 mm, no longer near
    assert paper_grasp_width(mask, (30, 11), (60, 60), 2 * pixel) == NARROW_GRASP
    with pytest.raises(ValueError, match="outside"):
        geometry.grasp_width(mask, (70, 3), off)


def test_a_camera_that_cannot_see_the_table_is_refused():
    with pytest.raises(ValueError, match="does not fit"):
        PinholeCamera(width=640, height=480, fx=600.0, fy=600.0, cx=319.5, cy=239.5, distance=0.3).table_square()
    with pytest.raises(ValueError, match="fx"):
        PinholeCamera(width=640, height=480, fx=float("nan"), fy=600.0, cx=319.5, cy=239.5, distance=0.7)
