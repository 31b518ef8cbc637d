"""terresoro.localize: the robot's pose from an overhead camera (Sec. III-A of the paper).

Ground floor: imports nothing of plan, link or anything above. See docs/localization.md.
"""
from .localizer import LOST, REACQUIRED, TRACKING, Estimate, Localizer
from .plane import (Calibration, CalibrationError, CameraModel, HomographyMapping, ScaleMapping,
                    load_calibration, make_mapping)
from .robot import DEFAULT_ROBOT, Robot, RobotFileError, load_robot

__all__ = ["Localizer", "Estimate", "TRACKING", "REACQUIRED", "LOST", "Robot", "RobotFileError",
           "load_robot", "DEFAULT_ROBOT", "Calibration", "CalibrationError", "CameraModel",
           "HomographyMapping", "ScaleMapping", "load_calibration", "make_mapping"]
