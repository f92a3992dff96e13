"""The camera model handed to descriptors: panoramas are recognised from CameraInfo."""

from __future__ import annotations

from tests.paths import FIXTURES
from topolog.recording import open_recording


def test_equirectangular_camera_info_marks_frames_panoramic() -> None:
    with open_recording(FIXTURES / "office_pano.mcap") as recording:
        frame = next(recording.frames("/camera/image/compressed"))
    assert frame.camera is not None and frame.camera.panoramic
    assert frame.camera.distortion_model == "equirectangular"


def test_perspective_camera_info_is_not_panoramic() -> None:
    with open_recording(FIXTURES / "office_rgbd.mcap") as recording:
        frame = next(recording.frames("/camera/image/compressed"))
    assert frame.camera is not None and not frame.camera.panoramic
    assert frame.camera.K is not None and frame.camera.K[0, 0] > 0
