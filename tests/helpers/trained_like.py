"""Networks with the spread of a trained model, for tests that must see imagery and T vary.

An untrained TravNet is a blind test subject: FiLM's last conv starts at zero, so imagery has
exactly no effect, and T sits in a 0.002-wide band around 0.52. Export parity, reduced
precision, goal-agnostic T and benchmark checks on such a network pass for a model that ignores
its imagery or returns a constant. ``spread_weights`` perturbs every parameter and BatchNorm
statistic with a fixed seed, then scales T's head so that logit_T has a chosen spread on
LiDAR/imagery-like inputs: T then spans most of [0, 1] and the imagery moves it.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

LOGIT_STD = 2.0  # target spread of logit_T: T covers ~0.05-0.95 on varied inputs


def probe_inputs(h: int, w: int, image_scale: int, seed: int = 0, channels: int = 8):
    """Smooth random imagery and ``channels`` LiDAR channels (torch tensors), structured like terrain."""
    import torch
    import torch.nn.functional as F

    g = torch.Generator().manual_seed(seed)

    def smooth(c: int, hh: int, ww: int) -> torch.Tensor:
        x = torch.rand(1, c, max(hh // 4, 1), max(ww // 4, 1), generator=g)
        return F.interpolate(x, size=(hh, ww), mode="bilinear", align_corners=False)

    image = smooth(3, h * image_scale, w * image_scale)
    lidar = smooth(channels, h, w)
    lidar[:, 3:7] = (lidar[:, 3:7] > 0.7).float()  # OSM masks are binary
    lidar[:, 7] = 1.0  # valid
    return image, lidar


def spread_weights(net, seed: int = 0, logit_std: float = LOGIT_STD, film_std: float = 0.3):
    """Perturb ``net`` in place (fixed seed) to look trained; returns it in eval mode.

    Every weight gets multiplicative and additive noise, FiLM's zero-initialised output conv
    gets real weights (imagery now modulates the LiDAR features), BatchNorm running statistics
    are taken from probe batches as training leaves them (off (0, 1), so an exporter that folds
    them wrongly is seen, and every layer's output varies with its input), and T's last conv is
    rescaled and re-biased so logit_T has mean 0 and std ``logit_std`` on ``probe_inputs``.
    """
    import torch

    g = torch.Generator().manual_seed(seed)

    def noise(t: torch.Tensor, std: float) -> torch.Tensor:
        return torch.randn(t.shape, generator=g, dtype=t.dtype) * std

    with torch.no_grad():
        for name, p in net.named_parameters():
            if name.startswith("image_encoder.backbone"):
                continue  # a pretrained (here: random) frozen backbone is what it is
            if p.ndim > 1:
                p.mul_(1.0 + noise(p, 0.2)).add_(noise(p, 0.02))
            else:
                p.add_(noise(p, 0.1))
        out = net.film.out
        out.weight.copy_(noise(out.weight, film_std / max(out.weight.shape[1], 1) ** 0.5))
        out.bias.copy_(noise(out.bias, 0.1))
    side = int(net.fixed_tile or 64)
    _calibrate_batchnorm(net, side, seed)
    image, lidar = probe_inputs(side, side, int(net.image_scale), seed=seed + 1, channels=len(net.lidar_channels))
    head = net.trav_head.out
    with torch.no_grad():
        for _ in range(2):  # logit_T is affine in the head's last conv: the second pass only checks
            logit = _coarse_t_logit(net, image, lidar)
            scale = logit_std / max(float(logit.std()), 1e-12)
            head.weight.mul_(scale)
            head.bias.mul_(scale)
            head.bias.sub_(float(_coarse_t_logit(net, image, lidar).mean()))
    return net


def _calibrate_batchnorm(net, side: int, seed: int) -> None:
    """BatchNorm running statistics from a few probe batches, as training leaves them (then eval)."""
    import torch

    bns = [m for m in net.modules() if isinstance(m, torch.nn.BatchNorm2d)]
    for m in bns:
        m.reset_running_stats()
        m.momentum = None  # cumulative average over the calibration batches
    net.train()
    with torch.no_grad():
        for k in range(2):
            image, lidar = probe_inputs(side, side, int(net.image_scale), seed=seed + 100 + k,
                                         channels=len(net.lidar_channels))
            net(image, lidar)
    for m in bns:
        m.momentum = 0.1
    net.eval()


def _coarse_t_logit(net, image, lidar):
    """T's logit at the fusion grid (the output of the head's last conv), before any sigmoid."""
    got = []
    hook = net.trav_head.out.register_forward_hook(lambda _m, _i, out: got.append(out))
    try:
        net(image, lidar)
    finally:
        hook.remove()
    return got[0]


def spread_stats(net, seed: int = 7) -> dict[str, float]:
    """T's spread on fresh probe inputs and how much T changes when its inputs are disturbed.

    Returns T's std and 2-98 % range, and the mean |change of T| when the imagery is fed BGR,
    zeros or flipped north-south, and when the LiDAR is flipped north-south.
    """
    import torch

    h = w = int(net.fixed_tile or 64)
    image, lidar = probe_inputs(h, w, int(net.image_scale), seed=seed, channels=len(net.lidar_channels))
    with torch.no_grad():
        t = net.eval()(image, lidar)["traversability"].numpy()
        t_bgr = net(image.flip(1), lidar)["traversability"].numpy()
        t_zero = net(torch.zeros_like(image), lidar)["traversability"].numpy()
        t_ns = net(image.flip(2), lidar)["traversability"].numpy()
        t_lidar = net(image, lidar.flip(2))["traversability"].numpy()
    lo, hi = np.percentile(t, [2, 98])
    return {
        "std": float(t.std()), "range": float(hi - lo),
        "bgr_effect": float(np.abs(t - t_bgr).mean()), "zero_image_effect": float(np.abs(t - t_zero).mean()),
        "flip_ns_effect": float(np.abs(t - t_ns).mean()), "lidar_effect": float(np.abs(t - t_lidar).mean()),
    }


def save_trained_like_checkpoint(path: Path, network: dict, seed: int = 0) -> Path:
    """A real Lightning checkpoint (Trainer.save_checkpoint, no fit) of a TravTask with spread weights."""
    import lightning as L
    import torch

    from lightning_trav.module import TravTask

    torch.manual_seed(seed)
    task = TravTask(network=network)
    spread_weights(task.net, seed=seed)
    trainer = L.Trainer(accelerator="cpu", logger=False, enable_checkpointing=False, enable_progress_bar=False,
                        enable_model_summary=False)
    trainer.strategy.connect(task)
    trainer.save_checkpoint(path)
    return Path(path)
