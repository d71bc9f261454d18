import numpy as np
import pytest

from handfold.world import Camera, CameraConfig, cloth_mask


def test_pixel_table_round_trip():
    cam = Camera(CameraConfig(yaw=0.4, x=0.01, y=-0.02))
    pts = np.random.default_rng(0).uniform(-0.2, 0.2, (50, 2))
    for height in (0.0, 0.03):
        world = np.concatenate([pts, np.full((50, 1), height)], axis=1)
        uv = cam.project(world)[:, :2]
        back = cam.pixel_to_table(uv, height)
        assert np.allclose(back, world, atol=1e-9)


def test_depth_encoding_round_trip_and_holes():
    cam = Camera()
    depth = np.array([[0.70, 0.6923], [np.nan, 0.0]])
    units = cam.depth_to_uint16(depth)
    assert units.dtype == np.uint16 and units[1, 0] == 0 and units[1, 1] == 0
    back = cam.uint16_to_depth(units)
    assert np.allclose(back[0], depth[0], atol=cam.config.depth_scale / 2)
    assert np.isnan(back[1]).all()


def test_workspace_crop_holds_the_table():
    cam = Camera()
    u0, v0, size = cam.workspace_crop()
    corners = cam.table_to_pixel(np.array([[-0.2, -0.2], [0.2, 0.2]]))
    assert u0 <= corners[:, 0].min() and corners[:, 0].max() <= u0 + size
    with pytest.raises(ValueError, match="does not fit"):
        Camera(CameraConfig(distance=0.3)).workspace_crop()


def test_render_shows_cloth_bright_in_ir_and_raised_in_depth(world_factory):
    world = world_factory()
    frame = world.render()
    mask = cloth_mask(frame.ir)
    height = world.camera.height_from_depth(frame.depth)
    assert frame.rgb.shape == (480, 640, 3) and frame.ir.dtype == np.uint8
    assert np.median(height[mask]) == pytest.approx(world.config.cloth.thickness, abs=0.002)
    assert np.abs(np.median(height[~mask])) < 0.001
    # a flat 22 cm square seen from 0.70 m at fx 600: ~ (0.22 * 600 / 0.692) ** 2 pixels
    expected = (0.22 * 600 / (0.70 - world.config.cloth.thickness)) ** 2
    assert mask.sum() == pytest.approx(expected, rel=0.05)
    # the flat cloth lies front side up
    assert (frame.side[mask] == 1).mean() > 0.95


def test_render_noise_is_seeded(world_factory):
    a, b = world_factory(5).render(), world_factory(5).render()
    assert np.array_equal(a.ir, b.ir) and np.array_equal(a.depth, b.depth)
    assert not np.array_equal(a.ir, world_factory(6).render().ir)
