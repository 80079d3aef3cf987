"""The Foxglove layout shipped as docs/foxglove_layout.json, built with the Foxglove SDK's
layout API (``python -m swarm_async.export.layout > docs/foxglove_layout.json``).

3D scene (path, obstacles, UAVs, target, edges; fixed frame ``world``; transforms from ``/tf``) beside plots of the
formation errors and of separation / clearance, and the solve and handover events.
"""

from __future__ import annotations

from swarm_async.export import require_foxglove
from swarm_async.export.foxglove_channels import (
    FORMATION_TOPIC,
    HANDOVER_TOPIC,
    SOLVE_TOPIC,
    STATIC_TOPIC,
    SWARM_TOPIC,
)


def layout_json() -> str:
    require_foxglove()
    import foxglove.layouts as fl

    scene = fl.ThreeDeePanel(
        title="swarm",
        config=fl.ThreeDeeConfig(
            fixed_frame="world", follow_tf="world",
            topics={
                STATIC_TOPIC: fl.BaseRendererSceneUpdateTopicSettings(visible=True),
                SWARM_TOPIC: fl.BaseRendererSceneUpdateTopicSettings(visible=True),
            },
        ),
    )
    errors = fl.PlotPanel(title="formation errors (m)", config=fl.PlotConfig(paths=[
        fl.PlotSeries(value=f"{FORMATION_TOPIC}.max_abs_distance_error_m", label="worst |distance error|"),
        fl.PlotSeries(value=f"{FORMATION_TOPIC}.max_shape_error_m", label="worst shape error"),
    ]))
    safety = fl.PlotPanel(title="separation and clearance (m)", config=fl.PlotConfig(paths=[
        fl.PlotSeries(value=f"{FORMATION_TOPIC}.min_separation_m", label="min separation"),
        fl.PlotSeries(value=f"{FORMATION_TOPIC}.min_clearance_m", label="min obstacle clearance"),
    ]))
    solves = fl.RawMessagesPanel(title="solves", config=fl.RawMessagesConfig(topic_path=SOLVE_TOPIC))
    handovers = fl.RawMessagesPanel(title="handovers", config=fl.RawMessagesConfig(topic_path=HANDOVER_TOPIC))
    right = fl.SplitContainer(direction="column", items=[
        fl.SplitItem(proportion=1, content=errors),
        fl.SplitItem(proportion=1, content=safety),
        fl.SplitItem(proportion=1, content=fl.SplitContainer(direction="row", items=[
            fl.SplitItem(proportion=1, content=solves),
            fl.SplitItem(proportion=1, content=handovers),
        ])),
    ])
    layout = fl.Layout(content=fl.SplitContainer(direction="row", items=[
        fl.SplitItem(proportion=3, content=scene),
        fl.SplitItem(proportion=2, content=right),
    ]))
    return layout.to_json()


if __name__ == "__main__":
    print(layout_json())
