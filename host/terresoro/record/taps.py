"""Recording what other tools run: a localizer's frames (``localize --mcap``, tracked gait runs)
and a gait runner's poses at each state (``gaits euler/characterize --mcap``).

Both wrap what they are given and pass every call through unchanged; they only know the duck
interfaces (a localizer's ``update(image, t_s) -> Estimate``, a runner's
``runner(states, on_step) -> poses``), not the modules behind them.
"""
from __future__ import annotations

import math

import numpy as np

from .recorder import RunRecorder


class RecordingLocalizer:
    """``update(image, t_s)``: the wrapped localizer's Estimate; the frame, its pose and the
    markers found go to the recorder as a 'frame' record and a camera frame."""

    def __init__(self, localizer, recorder: RunRecorder):
        self._inner, self.recorder = localizer, recorder

    def __getattr__(self, name):
        return getattr(self._inner, name)

    def update(self, image, t_s):
        est = self._inner.update(image, t_s)
        self.recorder.on_record({"type": "frame", "t": float(t_s), "status": est.status,
                                 "pose": list(est.pose) if est.pose is not None else None,
                                 "markers": int(est.markers_visible)})
        self.recorder.on_frame(float(t_s), image, est.image_points if est.pose is not None else None)
        return est


class RecordingRunner:
    """A gait runner whose result, the pose at each state of a sequence, also goes to the
    recorder as 'state' records. A runner gives no clock, so the records are stamped in
    nominal time: one transition (``transition_s``) per state, sequences one after another.
    A tracked runner's own frames carry their real times (see RecordingLocalizer)."""

    def __init__(self, runner, recorder: RunRecorder, transition_s: float = 0.45):
        self._inner, self.recorder, self.transition_s = runner, recorder, float(transition_s)
        self.sequences = 0
        self._t = 0.0

    def __getattr__(self, name):
        return getattr(self._inner, name)

    def __call__(self, states, on_step=None):
        poses = self._inner(states, on_step=on_step)
        self.sequences += 1
        for i, (s, p) in enumerate(zip(states, np.asarray(poses, dtype=float))):
            self.recorder.on_record({"type": "state", "t": self._t + i * self.transition_s,
                                     "sequence": self.sequences, "index": i, "state": int(s),
                                     "pose": [float(p[0]), float(p[1]), math.degrees(float(p[2]))]})
        self._t += (len(states) + 1) * self.transition_s
        return poses
