"""Training learns: a short seeded fit on the tiny world ranks mapped tracks above dense vegetation."""

from __future__ import annotations

from pathlib import Path

import lightning as L
import numpy as np
import torch

from lightning_trav.data.channels import build_lidar_stack, rgb_to_float
from lightning_trav.data.scene import list_scenes, load_scene
from lightning_trav.data.training.datamodule import TravDataModule
from lightning_trav.module import TravTask

STEPS = 150


def track_and_vegetation_t(net, root: Path) -> np.ndarray:
    """Per scene: mean T on OSM-track cells and on dense vegetation (1 - intensity > 0.65, off-track)."""
    rows = []
    net.eval()
    for d in list_scenes(root):
        sc = load_scene(d)
        lidar = np.nan_to_num(build_lidar_stack(sc.rasters, sc.meta.height_offset))
        with torch.no_grad():
            t = net(torch.from_numpy(rgb_to_float(sc.rgb))[None], torch.from_numpy(lidar)[None])
        t = t["traversability"][0, 0].numpy()
        track = sc.rasters["osm_track"] > 0
        veg = (np.nan_to_num(sc.rasters["inv_intensity"]) > 0.65) & ~track
        assert track.sum() > 30 and veg.sum() > 30
        rows.append((t[track].mean(), t[veg].mean()))
    return np.array(rows)


def test_short_fit_ranks_tracks_above_vegetation(prepared_scenes: Path) -> None:
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # tiny convolutions: one thread is faster, and far faster on a busy machine
    try:
        L.seed_everything(0, verbose=False)
        # thresholds below were set on the bilinear network; the U-Net (gap 0.12 here) is scored by bench_decoder
        task = TravTask(network={"image_encoder": "small_cnn", "image_scale": 2, "feat_channels": 16,
                                 "goal_channels": 8, "n_refine": 1, "decoder": "bilinear"},
                        loss={"variant": "D", "warmup_epochs": 0}, lr=3e-3, warmup_steps=10)
        before = track_and_vegetation_t(task.net, prepared_scenes)
        dm = TravDataModule(str(prepared_scenes), crop=32, batch_size=4, samples_per_epoch=4 * STEPS,
                            eval_samples_per_scene=1, prior_samples=8)
        trainer = L.Trainer(accelerator="cpu", devices=1, max_steps=STEPS, logger=False, enable_checkpointing=False,
                            enable_progress_bar=False, enable_model_summary=False, limit_val_batches=0,
                            num_sanity_val_steps=0)
        trainer.fit(task, dm)
        after = track_and_vegetation_t(task.net, prepared_scenes)
    finally:
        torch.set_num_threads(threads)
    # untrained: no preference at all; trained: tracks clearly above vegetation on every scene
    assert np.abs(before[:, 0] - before[:, 1]).max() < 0.02
    gap = after[:, 0] - after[:, 1]
    assert gap.min() > 0.1 and gap.mean() > 0.15, after
    assert after[:, 0].mean() > 0.7  # tracks are pulled towards their anchor, T = 1
