"""Procedural synthetic worlds in the raw dataset layout: the project's embedded default.

``generate_world(SynthConfig(...), out, workers)`` (CLI: ``python -m lightning_trav synth``)
writes, per scene ``synthNNN`` (square, ``size_m`` a side, NAD83 / UTM 10N, scenes laid out on
a grid with >= ``gap_m`` between them, corners on multiples of 60 m):

- ``geotiff/<scene>.tif``: RGB orthophoto, uint8, ``img_res`` (0.3 m).
- ``pointcloud/<scene>.laz``: LAS 1.4 point format 6 (lazrs), CRS as a WKT VLR; intensity,
  classification (2 ground, 3/4/5 low/medium/high vegetation, 9 water), return numbers,
  scan angle, point source (flight line), GPS time. ``density`` pulses/m^2, ~15 % more points.
- ``OSM/<scene>.gpkg``: EPSG:4326 layers ``lines`` (``highway`` unclassified/service/track/path,
  ``tracktype`` grade1-5, ``waterway`` stream/ditch, ``surface``, ``name``) and
  ``multipolygons`` (``natural=water``, ``water=pond|lake``). Only part of the tracks, paths
  and ditches is mapped, with ~1 m positional error, as in real OSM.
- ``trajectories/<scene>.kml``: KML 2.2, one Placemark per trace with a ``gx:Track``
  (``<when>`` ISO 8601 UTC + ``<gx:coord>`` lon lat alt, 1 Hz); ``trajectories/<scene>_extra.gpx``:
  GPX 1.1 trk/trkseg/trkpt with ``<ele>`` and ``<time>`` for the other traces (each trace is in
  exactly one of the two files).
- ``truth/<scene>_cost.tif``: the hidden true cost C = 1 - T in [0, 1] (1 = lethal) on a
  ``truth_res`` (1 m) grid over the scene; ``truth/<scene>_drivers.json``: nodes, OD pairs
  (``dense_traces`` / ``alternative_traces`` ids), every trace (``file``, ``kind``
  vehicle|walking|stationary, ``route`` dense|alternative|free, driver parameters, stops,
  ``outside_m``, length), ways (with ``mapped_in_osm``), waterways, lakes, pits;
  ``truth/world.json``: config and per-scene summary. Nothing under ``truth/`` is an input.

Each scene depends only on (seed, index). Modules, one idea each: ``noise`` (fBm), ``geometry``
(polylines), ``terrain``, ``hydro`` (streams, lakes, ditches), ``tracks`` (the way network),
``vegetation``, ``cost`` (true cost), ``drivers`` (routes, on the project planner), ``motion``
(speed, stops, GPS noise), ``render`` (RGB), ``lidar_sim``, ``writers``, ``world``, ``cli``.
"""

from lightning_trav.synth.config import SynthConfig
from lightning_trav.synth.world import generate_scene, generate_world

__all__ = ["SynthConfig", "generate_scene", "generate_world"]
