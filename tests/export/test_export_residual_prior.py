"""ONNX export of a ``t_param: residual_prior`` network: the in-network LiDAR priors export with parity."""

from __future__ import annotations

import numpy as np
from lightning_trav_export.__main__ import cli

from lightning_trav.models.network import network_from_checkpoint
from lightning_trav.models.prior_logit import PriorLogit
from lightning_trav.runtime.session import ModelSession
from tests.export.conftest import save_task_checkpoint
from tests.export.test_export import _torch_vs_onnx
from tests.helpers.trained_like import probe_inputs

RESID_NET = {"image_scale": 2, "t_param": "residual_prior"}


def test_residual_prior_exports_with_parity(tmp_path) -> None:
    ckpt = save_task_checkpoint(tmp_path / "resid.ckpt", RESID_NET)
    out = tmp_path / "resid.onnx"
    assert cli(["--ckpt", str(ckpt), "--out", str(out), "--tile", "64", "--g-res", "1.0"]) == 0
    net, _ = network_from_checkpoint(ckpt)
    assert net.t_param == "residual_prior"
    sess = ModelSession(out)
    assert sess.meta.parity_max_abs_diff is not None and sess.meta.parity_max_abs_diff <= 1e-4
    d_t, d_p = _torch_vs_onnx(net, sess, 48, 112, seed=3)  # not the export's 64 x 64
    assert d_t <= 1e-4 and d_p <= 1e-3, (d_t, d_p)
    # The exported graph computes the priors itself: on LiDAR with relief T follows the priors'
    # logit (the trained-like correction is added to it), so flattening the terrain changes T.
    image, lidar = (t.numpy() for t in probe_inputs(64, 64, 2, seed=5))
    lidar[:, 0] *= 150.0
    zeros = np.zeros((1, 1, 64, 64), np.float32)
    t = sess.run(image, lidar, zeros, zeros)["traversability"]
    flat = lidar.copy()
    flat[:, 0] = 0.0
    flat[:, 1] = 0.0
    assert np.abs(sess.run(image, flat, zeros, zeros)["traversability"] - t).mean() > 0.01


def test_an_untrained_residual_export_returns_the_priors_map(tmp_path) -> None:
    import lightning as L
    import torch

    from lightning_trav.module import TravTask

    torch.manual_seed(0)
    trainer = L.Trainer(logger=False, enable_checkpointing=False, enable_progress_bar=False, accelerator="cpu")
    trainer.strategy.connect(TravTask(network=RESID_NET))
    ckpt = tmp_path / "untrained.ckpt"
    trainer.save_checkpoint(ckpt)
    out = tmp_path / "untrained.onnx"
    assert cli(["--ckpt", str(ckpt), "--out", str(out), "--tile", "64", "--g-res", "1.0"]) == 0
    image, lidar = (t.numpy() for t in probe_inputs(48, 80, 2, seed=6))
    lidar[:, 0] *= 150.0  # surface-model relief: the height term varies
    zeros = np.zeros((1, 1, 48, 80), np.float32)
    t = ModelSession(out).run(image, lidar, zeros, zeros)["traversability"]
    p = PriorLogit().prior(torch.from_numpy(lidar)).numpy()
    assert p.std() > 0.05
    assert np.abs(t - p).max() <= 1e-5, float(np.abs(t - p).max())
