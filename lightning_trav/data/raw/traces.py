"""GPS traces of human driving, the public surface of three modules (import from here).

- ``trace_read``: GPX/KML/KMZ readers (``read_traces``, ``Trace``, ``parse_time``) and their
  one-line errors for files that hold no trace;
- ``trace_filter``: the vehicle-speed filter (``filter_traces``, ``TraceFilterConfig``): time
  gaps, GPS jumps, stops, walking and the scene footprint;
- ``trajectories``: kept traces as ``Trajectory`` targets (whole, and random start-goal
  windows), their GeoJSON and the share of driving outside OSM ways.
"""

from lightning_trav.data.raw.trace_filter import TraceFilterConfig, filter_traces, stop_mask, window_speed
from lightning_trav.data.raw.trace_read import Trace, parse_time, read_traces
from lightning_trav.data.raw.trajectories import (
    Trajectory,
    augment_trajectories,
    share_outside_osm,
    trace_xy,
    traces_to_trajectories,
    trajectories_geojson,
)

__all__ = [
    "Trace",
    "TraceFilterConfig",
    "Trajectory",
    "augment_trajectories",
    "filter_traces",
    "parse_time",
    "read_traces",
    "share_outside_osm",
    "stop_mask",
    "trace_xy",
    "traces_to_trajectories",
    "trajectories_geojson",
    "window_speed",
]
