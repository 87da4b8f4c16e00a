"""Camera driver: any source `cv2.VideoCapture` opens (device, file, MJPEG URL), newest frame only.

    from hal.camera import CameraConfig, CameraDriver
    cam = CameraDriver(CameraConfig(source="http://127.0.0.1:8080/stream"))
    cam.start(); frame = cam.latest(); cam.stop()
"""

from .config import CameraConfig
from .driver import CameraDriver, Frame

__all__ = ["CameraConfig", "CameraDriver", "Frame"]
