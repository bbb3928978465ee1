"""Parameters of a synthetic world and the placement of its scenes on the ground."""

from __future__ import annotations

from dataclasses import asdict, dataclass

from lightning_trav import InputError

TRUTH_DIR = "truth"
MODALITY_DIRS = {"imagery": "geotiff", "lidar": "pointcloud", "osm": "OSM", "traces": "trajectories"}


@dataclass(frozen=True)
class SynthConfig:
    """What ``synth`` builds; every scene's content follows from (seed, scene index) alone."""

    n_scenes: int = 4
    seed: int = 0
    size_m: float = 300.0  # side of a square scene
    density: float = 10.0  # LiDAR pulses per m^2 (points are ~10-20 % more: multiple returns)
    img_res: float = 0.3  # orthophoto ground resolution (m)
    base_res: float = 0.5  # internal world rasters (terrain, land cover)
    truth_res: float = 1.0  # hidden true cost grid, also the drivers' planning grid
    gap_m: float = 200.0  # empty ground between neighbouring scenes (scenes never overlap)
    lon0: float = -122.95  # south-west corner of the scene layout (Willamette valley, Oregon)
    lat0: float = 44.05
    unclassified: bool = False  # write every LiDAR point as class 1 (a survey without a ground classification)

    def check(self) -> SynthConfig:
        """Raise InputError on options the generator cannot honour."""
        if self.n_scenes < 1:
            raise InputError(f"--scenes: must be >= 1, got {self.n_scenes}")
        if not 60.0 <= self.size_m <= 5000.0:
            raise InputError(f"--size-m: must be in [60, 5000] m, got {self.size_m:g}")
        if not 0.5 <= self.density <= 100.0:
            raise InputError(f"--density: must be in [0.5, 100] points/m^2, got {self.density:g}")
        if not 0.05 <= self.img_res <= 2.0:
            raise InputError(f"--img-res: must be in [0.05, 2] m, got {self.img_res:g}")
        for name, res in (("--size-m / --img-res", self.img_res), ("--size-m / base_res", self.base_res),
                          ("--size-m / truth_res", self.truth_res)):
            n = self.size_m / res
            if abs(n - round(n)) > 1e-6:
                raise InputError(f"{name}: {self.size_m:g} m is not a whole number of {res:g} m pixels")
        f = self.truth_res / self.base_res
        if abs(f - round(f)) > 1e-9:
            raise InputError(f"truth_res: {self.truth_res:g} is not a multiple of base_res {self.base_res:g}")
        return self

    def to_dict(self) -> dict:
        """JSON form."""
        return asdict(self)


def scene_id(index: int) -> str:
    """File stem of scene ``index`` (the same stem in every modality folder)."""
    return f"synth{index:03d}"
