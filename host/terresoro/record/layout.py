"""docs/foxglove-layout.json: the run laid out as the paper's Fig. 7 (foxglove.layouts).

Left, the camera with the markers found and the run's events under it; middle, the world seen
from above (obstacles, the planner's margins, the plans and the abandoned ones, the measured,
true and predicted poses); right, the tracking errors and the clearances over time.

    .venv/bin/python -m terresoro.record.layout > docs/foxglove-layout.json
"""
from __future__ import annotations

import json

import foxglove.layouts as fl

from .recorder import ROBOT, WORLD


def _pose(colour: str) -> fl.BaseRendererPoseTopicSettings:
    return fl.BaseRendererPoseTopicSettings(visible=True, type="arrow", color=colour,
                                            arrow_scale=(0.06, 0.012, 0.012))


def _plot(title: str, series: list[tuple[str, str, str]], y_label: str) -> fl.PlotPanel:
    return fl.PlotPanel(title=title, config=fl.PlotConfig(
        paths=[fl.PlotSeries(value=path, label=label, color=colour, enabled=True)
               for path, label, colour in series],
        show_legend=True, legend_display="top", y_axis_label=y_label, x_axis_val="timestamp"))


def layout() -> fl.Layout:
    camera = fl.ImagePanel(title="camera", config=fl.ImageConfig(image_mode=fl.ImageModeConfig(
        image_topic="/camera/image", annotations={"/camera/markers": fl.ImageAnnotationSettings(visible=True)})))
    events = fl.LogPanel(title="events", config=fl.LogConfig(topic_to_render="/events"))
    scene = fl.ThreeDeePanel(title="world (top view, metres)", config=fl.ThreeDeeConfig(
        follow_tf=WORLD, fixed_frame=WORLD, follow_mode="follow-none",
        camera_state=fl.ThreeDeeCameraState(perspective=False, distance=2.4, phi=0.0, theta_offset=0.0,
                                            target=(1.0, 0.57, 0.0)),
        topics={
            "/world/scene": fl.BaseRendererSceneUpdateTopicSettings(visible=True),
            "/plan/scene": fl.BaseRendererSceneUpdateTopicSettings(visible=True),
            "/robot/spread": fl.BaseRendererSceneUpdateTopicSettings(visible=True),
            "/robot/pose": _pose("#d62728"),
            "/robot/pose_true": _pose("#2ca02c"),
            "/robot/pose_predicted": _pose("#ff7f0e"),
            "/plan/poses": fl.BaseRendererPosesTopicSettings(visible=False, type="line", line_width=0.004),
        },
        transforms={ROBOT: fl.BaseRendererLayerSettingsTransform(visible=True)}))
    plots = fl.SplitContainer(direction="column", items=[
        fl.SplitItem(content=_plot("position error at each gait cycle",
                                   [("/log/cycle.pos_err_cm", "measured - expected", "#1f77b4"),
                                    ("/log/gait_switch.pos_err_cm", "at a gait switch", "#ff7f0e")], "cm")),
        fl.SplitItem(content=_plot("heading error at each gait cycle",
                                   [("/log/cycle.heading_err_deg", "measured - expected", "#1f77b4")], "deg")),
        fl.SplitItem(content=_plot("clearance to the nearest obstacle",
                                   [("/loop/state.clearance_cm", "measured pose", "#d62728"),
                                    ("/loop/state.clearance_true_cm", "true pose", "#2ca02c")], "cm")),
        fl.SplitItem(content=_plot("localization error (simulation)",
                                   [("/loop/state.localization_err_cm", "measured - true", "#9467bd")], "cm")),
    ])
    left = fl.SplitContainer(direction="column", items=[fl.SplitItem(proportion=2, content=camera),
                                                        fl.SplitItem(proportion=1, content=events)])
    return fl.Layout(content=fl.SplitContainer(direction="row", items=[
        fl.SplitItem(proportion=1, content=left),
        fl.SplitItem(proportion=1.4, content=scene),
        fl.SplitItem(proportion=1, content=plots)]))


def layout_json() -> str:
    return json.dumps(json.loads(layout().to_json()), indent=2) + "\n"


if __name__ == "__main__":
    print(layout_json(), end="")
