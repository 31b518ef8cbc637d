"""MCAP files and the live Foxglove view of a run (foxglove-sdk).

Takes plain records (the dicts ``loop.runlog.RunLog`` writes), camera frames and a plain
description of the world (``Scene``); knows nothing of the loop's internals. See
docs/visualization.md for the channels.
"""
from .recorder import RunRecorder, Scene
from .sink import Sink, SinkError

__all__ = ["RunRecorder", "Scene", "Sink", "SinkError"]
