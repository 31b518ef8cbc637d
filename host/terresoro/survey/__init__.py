"""A world from the camera: frames of the arena -> the obstacle map, the target, the robot's start
(``terresoro world capture``, docs/hardware.md)."""
from .survey import (DEFAULT_OBSTACLE_HSV, DEFAULT_TARGET_HSV, Colours, Survey, SurveyError,
                     load_colours, survey_frames)
from .write import write_world

__all__ = ["Colours", "DEFAULT_OBSTACLE_HSV", "DEFAULT_TARGET_HSV", "Survey", "SurveyError",
           "load_colours", "survey_frames", "write_world"]
