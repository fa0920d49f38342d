"""The layout a recording opens with: per stream, the 2D world beside its time series.

:meth:`flock.viz.recorder.Recorder.close` stores it in the file; training curves, when
there are any, get a tab of their own first.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import rerun as rr
import rerun.blueprint as rrb
from rerun.blueprint.encodings import VisualizerComponentMapping

from flock.viz.style import SERIES, SERIES_COLORS, STEP


def recording_blueprint(
    size: float,
    streams: Sequence[str],
    learner_streams: Sequence[str],
    curves: Sequence[str],
    curve_timelines: Sequence[str],
) -> rrb.Blueprint:
    """The whole layout of a world of ``size``: the curves' tab, then one tab a stream root.

    With training curves (entity paths ``curves``), their tab comes first and the time panel
    opens on their first timeline; the episodes' tabs follow (timeline ``step``). Roots in
    ``learner_streams`` hold rollouts of several learners. No stream at all still gets the
    layout of the root stream.
    """
    views: list[Any] = []
    if curves:
        views.append(
            rrb.Vertical(
                *[rrb.TimeSeriesView(origin=c, contents=[c], name=c.strip("/")) for c in curves],
                name="training",
            )
        )
    views += [stream_layout(root, size, root in learner_streams) for root in streams]
    if not views:
        views.append(stream_layout("", size, "" in learner_streams))
    layout = views[0] if len(views) == 1 else rrb.Tabs(*views)
    timeline = curve_timelines[0] if curve_timelines else STEP
    return rrb.Blueprint(
        layout,
        rrb.TimePanel(timeline=timeline),
        rrb.SelectionPanel(state="collapsed"),
        rrb.BlueprintPanel(state="collapsed"),
    )


def _world_view(root: str, size: float, learners: bool) -> rrb.Spatial2DView:
    """The world of stream ``root``: the boids' arrows start at their points; learners' radii hidden."""
    from_positions = VisualizerComponentMapping(
        target=rr.Arrows2D.descriptor_origins().component,
        source_kind="SourceComponent",
        source_component=rr.Points2D.descriptor_positions().component,
    )
    return rrb.Spatial2DView(
        origin=f"{root}/world",
        name=f"{root.strip('/') or 'flock'}",
        background=[255, 255, 255],
        visual_bounds=rrb.VisualBounds2D(x_range=[0, size], y_range=[0, size]),
        overrides={
            f"{root}/world/boids": [
                rr.Points2D.from_fields().visualizer(),
                rr.Arrows2D.from_fields().visualizer(mappings=[from_positions]),
            ],
            **({f"{root}/world/learners/radii": rrb.EntityBehavior(visible=False)} if learners else {}),
        },
    )


def stream_layout(root: str, size: float, learners: bool) -> rrb.Horizontal:
    """One stream's tab: its world beside its plots and episode log (``learners``: a rollout of several)."""
    world = _world_view(root, size, learners)
    m = f"{root}/metrics"
    plots: list[Any] = []
    for title, shown in (
        ("reward, eps_f, eps_g", ("reward", "eps_f", "eps_g")),
        ("neighbours", ("neighbours",)),
    ):
        plots.append(
            rrb.TimeSeriesView(
                origin=m,
                contents=[m],
                name=title,
                overrides={
                    m: rr.SeriesLines(
                        names=list(SERIES),
                        colors=list(SERIES_COLORS),
                        visible_series=[name in shown for name in SERIES],
                    )
                },
                plot_legend=rrb.PlotLegend(visible=len(shown) > 1),
            )
        )
    plots.append(
        rrb.TimeSeriesView(
            origin=f"{m}/alignment",
            contents=[f"{m}/alignment"],
            name="alignment",
            plot_legend=rrb.PlotLegend(visible=False),
            axis_y=rrb.ScalarAxis(range=(-1.0, 1.0)),
        )
    )
    if learners:
        plots.append(rrb.TimeSeriesView(origin=f"{m}/learners", name="reward of each learner"))
    series = rrb.Vertical(*plots, rrb.TextLogView(origin=f"{root}/episodes", name="episodes"))
    return rrb.Horizontal(world, series, column_shares=[3, 2], name=root.strip("/") or "episodes")
