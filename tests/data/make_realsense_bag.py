"""Write tests/data/realsense_sdk2.55.bag: a ROS 1 .bag as RealSense SDKs before the rosbag2 switch
recorded it, for test_realsense.py's .bag test (the pinned SDK, 2.59.1, only records .db3).

Run it with an older SDK in a separate environment (its frames are the formulas in `frames`, which
the test recomputes, so the file's content is checked without this SDK):

    python3.11 -m venv /tmp/rs255 && /tmp/rs255/bin/pip install pyrealsense2==2.55.1.6486 numpy==1.26.4
    /tmp/rs255/bin/python tests/data/make_realsense_bag.py tests/data/realsense_sdk2.55.bag
"""

from __future__ import annotations

import sys

import numpy as np

W, H, FPS, N = 64, 48, 30, 4
FX = FY = 60.0
PPX, PPY = 31.5, 23.5
DEPTH_SCALE = 0.001
TIMES_MS = (1000.0, 1033.4, 1066.6, 1100.1)


def frames(k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Frame k's depth (uint16, mm, a hole of zeros), infrared (uint8) and colour (rgb8)."""
    v, u = np.mgrid[0:H, 0:W]
    depth = (600 + (u + 2 * v + 7 * k) % 200).astype(np.uint16)
    depth[4:8, 4 + k:12 + k] = 0
    ir = ((3 * u + 20 * k) % 256).astype(np.uint8)
    rgb = np.stack([(4 * u) % 256, (5 * v + 30 * k) % 256, np.full_like(u, 60 * k)], axis=-1).astype(np.uint8)
    return depth, ir, rgb


def main(path: str) -> None:
    import pyrealsense2 as rs

    def stream(kind, index, uid, fmt, bpp):
        intrinsics = rs.intrinsics()
        intrinsics.width, intrinsics.height, intrinsics.fx, intrinsics.fy = W, H, FX, FY
        intrinsics.ppx, intrinsics.ppy, intrinsics.model, intrinsics.coeffs = PPX, PPY, rs.distortion.none, [0.0] * 5
        s = rs.video_stream()
        s.type, s.index, s.uid, s.width, s.height, s.fps, s.bpp, s.fmt = kind, index, uid, W, H, FPS, bpp, fmt
        s.intrinsics = intrinsics
        return s

    device = rs.software_device()
    device.register_info(rs.camera_info.name, "handfold test rig (SDK 2.55)")
    stereo, rgb_sensor = device.add_sensor("Stereo Module"), device.add_sensor("RGB Camera")
    stereo.add_read_only_option(rs.option.depth_units, DEPTH_SCALE)
    depth_p = stereo.add_video_stream(stream(rs.stream.depth, 0, 0, rs.format.z16, 2))
    ir_p = stereo.add_video_stream(stream(rs.stream.infrared, 1, 1, rs.format.y8, 1))
    colour_p = rgb_sensor.add_video_stream(stream(rs.stream.color, 0, 2, rs.format.rgb8, 3))
    identity = rs.extrinsics()
    identity.rotation, identity.translation = [1.0, 0, 0, 0, 1.0, 0, 0, 0, 1.0], [0.0, 0.0, 0.0]
    for a in (depth_p, ir_p, colour_p):
        for b in (depth_p, ir_p, colour_p):
            if a is not b:
                a.register_extrinsics_to(b, identity)
    recorder = rs.recorder(path, device)
    stereo.open([depth_p, ir_p])
    rgb_sensor.open(colour_p)
    stereo.start(lambda frame: None)
    rgb_sensor.start(lambda frame: None)
    keep = []
    for k, t in enumerate(TIMES_MS):
        depth, ir, rgb = frames(k)
        for profile, sensor, pixels, bpp in ((depth_p, stereo, depth, 2), (ir_p, stereo, ir, 1),
                                             (colour_p, rgb_sensor, rgb, 3)):
            frame = rs.software_video_frame()
            frame.pixels, frame.bpp, frame.stride, frame.timestamp = pixels, bpp, W * bpp, t
            frame.domain, frame.frame_number = rs.timestamp_domain.hardware_clock, k
            frame.profile = profile.as_video_stream_profile()
            if profile is depth_p:
                frame.depth_units = DEPTH_SCALE
            keep.append(pixels)
            sensor.on_video_frame(frame)
    for sensor in (stereo, rgb_sensor):
        sensor.stop()
        sensor.close()
    recorder.pause()
    del recorder


if __name__ == "__main__":
    main(sys.argv[1])
