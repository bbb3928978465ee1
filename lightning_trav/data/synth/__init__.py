"""Procedural synthetic worlds in the raw dataset layout: the project's embedded default.

``generate_world(out, n_scenes, seed)`` writes ``geotiff/``, ``pointcloud/``, ``OSM/``,
``trajectories/`` (the inputs ``prepare`` reads) and ``truth/`` (the hidden true cost and the
drivers' ground truth, read only by tests and benchmarks). Modules, one idea each:
``noise`` (fBm), ``geometry`` (polylines), ``terrain``, ``hydro`` (streams, lakes, ditches),
``tracks`` (the way network), ``vegetation``, ``cost`` (true cost), ``drivers`` (routes),
``motion`` (speed, timing, GPS noise), ``render`` (RGB), ``lidar_sim``, ``writers``, ``world``.
"""

from lightning_trav.data.synth.config import SynthConfig
from lightning_trav.data.synth.world import generate_scene, generate_world

__all__ = ["SynthConfig", "generate_scene", "generate_world"]
