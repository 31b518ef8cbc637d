"""Writing a small video file for the tests that read one back (MJPG in AVI: lossy, as a real
camera's recording, and written by every OpenCV build)."""
import cv2


def write_mjpg(path, frames, fps: float):
    """frames (BGR uint8 arrays of one size) into an MJPG .avi at path."""
    frames = list(frames)
    h, w = frames[0].shape[:2]
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), float(fps), (w, h))
    assert writer.isOpened(), f"OpenCV could not open an MJPG writer for {path}"
    for f in frames:
        writer.write(f)
    writer.release()
