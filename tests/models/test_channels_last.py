"""TravTask(channels_last=True): the NHWC layout (a training-speed lever) changes the speed, not the outputs."""

from __future__ import annotations

import pytest
import torch

pytest.importorskip("lightning")

from lightning_trav import InputError  # noqa: E402
from lightning_trav.module import TravTask  # noqa: E402

NET = {"image_scale": 2, "t_param": "residual_prior", "lidar_full_width": 32, "decoder_width": 16}
# Float32 convolutions in another layout take other oneDNN kernels, summing in another order:
# differences are rounding, ~1e-6 here; 1e-4 on logits of magnitude ~1-10 holds on any x86-64 ISA.
TOL = 1e-4


def _batch(seed: int = 0) -> dict:
    g = torch.Generator().manual_seed(seed)
    lidar = torch.rand(2, 8, 32, 32, generator=g)
    lidar[:, 7] = 1.0
    heat = torch.rand(2, 1, 32, 32, generator=g)
    mask = torch.zeros(2, 1, 32, 32)
    mask[:, 0, 16, 4:28] = 1.0
    return {"image": torch.rand(2, 3, 64, 64, generator=g), "lidar": lidar, "start": heat, "goal": heat.flip(-1),
            "traj_mask": mask, "traj_agg": mask}


def _pair():
    torch.manual_seed(0)
    ref = TravTask(network=NET, loss={"prior": 0.1})
    nhwc = TravTask(network=NET, loss={"prior": 0.1}, channels_last=True)
    nhwc.load_state_dict(ref.state_dict())
    return ref, nhwc


def test_weights_are_channels_last_only_when_asked():
    ref, nhwc = _pair()
    w_ref, w_nhwc = ref.net.lidar.stage3[0][0].weight, nhwc.net.lidar.stage3[0][0].weight
    assert not w_ref.is_contiguous(memory_format=torch.channels_last)
    assert w_nhwc.is_contiguous(memory_format=torch.channels_last)
    assert nhwc.hparams["channels_last"] is True and ref.hparams["channels_last"] is False


def test_same_outputs_loss_and_gradients():
    ref, nhwc = _pair()
    b = _batch()
    grads = []
    for task in (ref, nhwc):
        task.train()
        out = task(b["image"], b["lidar"], b["start"], b["goal"])
        total = task.loss(out, b, epoch=1.0)["total"]
        total.backward()
        grads.append((out, float(total.detach()), {k: p.grad.clone() for k, p in task.net.named_parameters()}))
    (o1, l1, g1), (o2, l2, g2) = grads
    for k in ("traversability", "path_logits"):
        assert float((o1[k] - o2[k]).abs().max()) < TOL
    assert abs(l1 - l2) < TOL
    for k in g1:  # every gradient, relative to its own scale
        assert float((g1[k] - g2[k]).abs().max()) <= TOL * (1.0 + float(g1[k].abs().max())), k


def test_channels_last_checkpoint_weights_load_into_the_default_layout():
    ref, nhwc = _pair()
    plain = TravTask(network=NET, loss={"prior": 0.1})
    plain.load_state_dict(nhwc.state_dict())
    b = _batch(1)
    with torch.no_grad():
        a = ref.eval()(b["image"], b["lidar"])["traversability"]
        c = plain.eval()(b["image"], b["lidar"])["traversability"]
    assert torch.equal(a, c)  # the same weights, bit for bit, in the default layout


def test_channels_last_must_be_a_bool():
    with pytest.raises(InputError, match="model.channels_last: 'false' is not true or false"):
        TravTask(network=NET, loss={"prior": 0.1}, channels_last="false")
