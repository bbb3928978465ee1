"""Torch datasets over prepared scenes: trajectory-centred crops for training, whole scenes for predict.

One training sample is a ``crop`` x ``crop`` window of the LiDAR grid, the matching imagery
window (``img_factor`` pixels per cell on disk, resampled to the network's ``image_scale``),
one trajectory's piece inside the window (its cells as ``traj_mask``, its first and last cells
as start/goal Gaussian heatmaps) and every trajectory through the window (``traj_agg``, from
``traj_count``). Flips and 90 degree rotations are applied identically to every raster after
the sample is built, so masks, heatmaps, imagery and LiDAR stay aligned.

Training draws fresh random samples from an integer seed per index (see
:class:`RandomIndexSampler`); evaluation enumerates a fixed list of windows, the same on every
run and every process. Scenes are read by window (``data/training/windows.py``), so memory does not grow
with the number of scenes; ``preload=True`` keeps them whole in memory instead.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from torch.utils.data import Dataset, Sampler

from lightning_trav import InputError
from lightning_trav.data.channels import LIDAR_CHANNELS, rgb_to_float
from lightning_trav.data.training.heatmaps import DEFAULT_SIGMA, gaussian_heatmap
from lightning_trav.data.training.windows import WindowedScene, open_scene

N_TRANSFORMS = 8  # the dihedral group of the square: 4 rotations x optional flip


def apply_transform(arr: np.ndarray, t: int) -> np.ndarray:
    """Rotate the last two axes by ``t % 4`` quarter turns, then flip columns when ``t >= 4``."""
    out = np.rot90(arr, t % 4, axes=(-2, -1))
    if t >= 4:
        out = out[..., ::-1]
    return np.ascontiguousarray(out)


def resample_imagery(image: np.ndarray | torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
    """Float (3, h, w) imagery resampled to ``size``: area averaging down, bilinear up."""
    x = torch.as_tensor(image, dtype=torch.float32)
    if tuple(x.shape[-2:]) == tuple(size):
        return x
    mode = "area" if size[0] < x.shape[-2] else "bilinear"
    kw = {} if mode == "area" else {"align_corners": False}
    return F.interpolate(x[None], size=size, mode=mode, **kw)[0]


def _run_containing(inside: np.ndarray, i: int) -> tuple[int, int]:
    """[a, b] bounds of the run of True values in ``inside`` that holds index ``i``."""
    a = i
    while a > 0 and inside[a - 1]:
        a -= 1
    b = i
    while b < len(inside) - 1 and inside[b + 1]:
        b += 1
    return a, b


class TravDataset(Dataset):
    """Trajectory-centred crops over prepared scenes (``train=True``: random, augmented)."""

    def __init__(
        self,
        scene_dirs: list[str | Path],
        crop: int = 64,
        image_scale: int | None = None,
        train: bool = True,
        samples_per_epoch: int = 256,
        eval_samples_per_scene: int = 8,
        augment: bool = True,
        heatmap_sigma: float = DEFAULT_SIGMA,
        window_stride: int = 1,
        seed: int = 0,
        scenes: list[WindowedScene] | None = None,
        preload: bool = False,
        lidar_channels: tuple[str, ...] = LIDAR_CHANNELS,
    ) -> None:
        """Open the scenes (unlabeled ones are skipped; no pixel is read) and, for evaluation, fix the windows.

        ``preload``: read each labeled scene whole into memory now (faster steps for a few small
        scenes; memory grows with their number). Samples are identical either way.
        ``lidar_channels``: the model's LiDAR input channels (a scene lacking one is an InputError).
        """
        opened = scenes if scenes is not None else [open_scene(d, lidar_channels) for d in scene_dirs]
        self.scenes = [s.preload() if preload else s for s in opened if s.labeled]
        if not self.scenes:
            names = ", ".join(str(d) for d in scene_dirs) or "(none)"
            raise InputError(f"{names}: no labeled scene (with kept trajectories) to sample from")
        self.crop = int(crop)
        factors = {s.img_factor for s in self.scenes}
        self.image_scale = int(image_scale) if image_scale is not None else min(factors)
        self.train = train
        self.samples_per_epoch = int(samples_per_epoch)
        self.augment = augment and train
        self.sigma = float(heatmap_sigma)
        # Quantised window origins make crops repeat, which is what a feature cache needs.
        self.window_stride = max(1, int(window_stride))
        self.seed = int(seed)
        # (scene index, trajectory index) of every trajectory, drawn uniformly in training.
        self.trajs = [(si, ti) for si, s in enumerate(self.scenes) for ti in range(len(s.chains))]
        self.items = [] if train else self._eval_items(int(eval_samples_per_scene))

    def _eval_items(self, per_scene: int) -> list[tuple[int, int, int, int, int]]:
        """Fixed (scene, trajectory, anchor, r0, c0): anchors spaced along each trajectory."""
        items = []
        for si, s in enumerate(self.scenes):
            cand = []
            for ti, chain in enumerate(s.chains):
                n = max(1, int(np.ceil(len(chain) / self.crop)))
                for k in range(n):
                    a = int((k + 0.5) / n * (len(chain) - 1))
                    r0, c0 = self._centred_origin(s, chain[a])
                    cand.append((si, ti, a, r0, c0))
            if len(cand) > per_scene:
                pick = np.linspace(0, len(cand) - 1, per_scene).round().astype(int)
                cand = [cand[i] for i in pick]
            items.extend(cand)
        return items

    def _clamp_origin(self, s: WindowedScene, r0: int, c0: int) -> tuple[int, int]:
        """Keep the window inside the scene where it fits (a smaller scene is zero-padded)."""
        H, W = s.grid.shape
        r0 = min(max(r0, 0), max(H - self.crop, 0))
        c0 = min(max(c0, 0), max(W - self.crop, 0))
        st = self.window_stride
        return r0 // st * st, c0 // st * st

    def _centred_origin(self, s: WindowedScene, cell: np.ndarray) -> tuple[int, int]:
        return self._clamp_origin(s, int(cell[0]) - self.crop // 2, int(cell[1]) - self.crop // 2)

    def __len__(self) -> int:
        """Samples per epoch (training) or the fixed number of evaluation windows."""
        return self.samples_per_epoch if self.train else len(self.items)

    def _draw(self, index: int) -> tuple[int, int, int, int, int, int]:
        """Random (scene, trajectory, anchor, r0, c0, transform) from a per-index seed."""
        rng = np.random.default_rng([self.seed, int(index)])
        si, ti = self.trajs[int(rng.integers(len(self.trajs)))]
        s = self.scenes[si]
        chain = s.chains[ti]
        a = int(rng.integers(len(chain)))
        # The anchor lands anywhere in the window's inner part (a margin keeps some context).
        m = min(self.crop // 8, self.crop // 2 - 1)
        off_r, off_c = rng.integers(m, self.crop - m, size=2)
        r0, c0 = self._clamp_origin(s, int(chain[a, 0] - off_r), int(chain[a, 1] - off_c))
        t = int(rng.integers(N_TRANSFORMS)) if self.augment else 0
        return si, ti, a, r0, c0, t

    def __getitem__(self, index: int) -> dict:
        """One sample: image, lidar, start, goal, traj_mask, traj_agg + keys for the feature cache."""
        if self.train:
            si, ti, a, r0, c0, t = self._draw(index)
        else:
            si, ti, a, r0, c0 = self.items[index]
            t = 0
        return self.make_sample(si, ti, a, r0, c0, t)

    def make_sample(self, si: int, ti: int, anchor: int, r0: int, c0: int, t: int) -> dict:
        """Build the sample of trajectory ``ti`` of scene ``si`` in the window at (r0, c0)."""
        s = self.scenes[si]
        n, sc = self.crop, self.image_scale
        chain = s.chains[ti]
        local = chain - np.array([r0, c0])
        inside = np.all((local >= 0) & (local < n), axis=1)
        if not inside[anchor]:  # only when the scene is smaller than the crop's clamp allows
            anchor = int(np.flatnonzero(inside)[0]) if inside.any() else anchor
        a, b = _run_containing(inside, anchor) if inside.any() else (anchor, anchor)
        piece = local[a : b + 1]
        piece = piece[np.all((piece >= 0) & (piece < n), axis=1)]
        mask = np.zeros((1, n, n), np.float32)
        if len(piece):
            mask[0, piece[:, 0], piece[:, 1]] = 1.0
            start = gaussian_heatmap((n, n), piece[0], self.sigma)[None]
            goal = gaussian_heatmap((n, n), piece[-1], self.sigma)[None]
        else:
            start = goal = np.zeros((1, n, n), np.float32)
        lidar, agg, rgb = s.read(r0, c0, n, n)
        rgb = rgb_to_float(rgb)
        rasters = [apply_transform(x, t) for x in (rgb, lidar, start, goal, mask, agg)]
        image = resample_imagery(rasters[0], (n * sc, n * sc))
        return {
            "image": image,
            "lidar": torch.from_numpy(rasters[1]),
            "start": torch.from_numpy(rasters[2]),
            "goal": torch.from_numpy(rasters[3]),
            "traj_mask": torch.from_numpy(rasters[4]),
            "traj_agg": torch.from_numpy(rasters[5]),
            "scene": s.scene_id,
            "scene_key": f"{s.scene_id}@{s.fingerprint}",
            "window": torch.tensor([r0, c0, n, n], dtype=torch.int64),
            "transform": torch.tensor(t, dtype=torch.int64),
        }


class RandomIndexSampler(Sampler[int]):
    """``num_samples`` random 63-bit indices per epoch, each seeding one training sample.

    Every epoch draws new indices (the generator is re-seeded from ``seed`` and the epoch
    count), identically in every DDP process, so Lightning's distributed wrapper can shard
    them. Not a ``RandomSampler``: Lightning would replace that by a sampler over
    ``range(len(dataset))`` and the samples would repeat each epoch.
    """

    def __init__(self, num_samples: int, seed: int = 0) -> None:
        """Indices for ``num_samples`` samples per epoch."""
        self.num_samples = int(num_samples)
        self.seed = int(seed)
        self.epoch = 0

    def set_epoch(self, epoch: int) -> None:
        """Select the epoch's indices (Lightning calls this when it can)."""
        self.epoch = int(epoch)

    def __iter__(self) -> Iterator[int]:
        g = torch.Generator().manual_seed(self.seed * 1_000_003 + self.epoch)
        self.epoch += 1
        return iter(torch.randint(0, 2**62, (self.num_samples,), generator=g).tolist())

    def __len__(self) -> int:
        return self.num_samples


class SceneDataset(Dataset):
    """Whole scenes for ``predict``: imagery at ``image_scale`` and the LiDAR stack, one per item."""

    def __init__(
        self, scene_dirs: list[str | Path], image_scale: int | None = None,
        lidar_channels: tuple[str, ...] = LIDAR_CHANNELS,
    ) -> None:
        """Scenes are read when their item is asked for, one at a time, since whole scenes can be large."""
        self.scene_dirs = [Path(d) for d in scene_dirs]
        if not self.scene_dirs:
            raise InputError("predict: no scenes selected")
        self.image_scale = image_scale
        self.lidar_channels = tuple(lidar_channels)

    def __len__(self) -> int:
        return len(self.scene_dirs)

    def __getitem__(self, index: int) -> dict:
        """{'image' (3, H*s, W*s) uint8 or float, 'lidar' (C, H, W), 'scene', 'path'} of one scene."""
        s = open_scene(self.scene_dirs[index], self.lidar_channels)
        lidar, _, rgb = s.read_all()
        sc = int(self.image_scale or s.img_factor)
        H, W = s.grid.shape
        # uint8 when no resampling is needed: a quarter of the memory, and tiled inference
        # scales uint8 tiles itself.
        if sc == s.img_factor:
            image = torch.from_numpy(rgb)
        else:
            image = resample_imagery(rgb_to_float(rgb), (H * sc, W * sc))
        return {
            "image": image,
            "lidar": torch.from_numpy(lidar),
            "scene": s.scene_id,
            "path": str(s.path),
        }
