"""Training throughput of one step (forward + loss + backward + AdamW), the default recipe beside each lever.

Each variant is the default config's TravTask (configs/default.yaml: network, loss, batch, crop)
with one change; all variants run in interleaved rounds in ONE process (round r times variant
A, then B, ...), so a load change on the shared CPU hits every variant alike. Printed per
variant: median steps/s over rounds, its ratio to the default measured in the same rounds, and
CPU seconds per step (all threads). Inputs are random tensors of the training shapes; the loss
is the real TravLoss (pi fixed), so every term's cost is in the step.

``--profile`` also prints where the default step's time goes: each network part timed alone,
forward + backward, on the input it gets inside the step (captured by forward hooks), the loss,
the optimiser step, and (``--scenes DIR``) the data loading of one batch (TravDataset +
collate, as the DataLoader with num_workers 0 does it in the training loop).

    nice -n 5 .venv/bin/python benchmarks/bench_train_step.py [--rounds 5] [--steps 4] [--profile]
        [--scenes demo_out/scenes] [--variants default,lidar32,...]
"""

from __future__ import annotations

import argparse
import copy
import os
import sys
import time
from collections.abc import Callable
from contextlib import nullcontext
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # this checkout first, before an installed copy (hence the E402 below)

from lightning_trav.module import TravTask  # noqa: E402

CONFIG = ROOT / "configs" / "default.yaml"


@dataclass
class Variant:
    """One lever: network option overrides and how the step runs."""

    name: str
    network: dict = field(default_factory=dict)
    channels_last: bool = False
    bf16: bool = False
    threads: int | None = None  # None: torch's default (one per core)
    compile: bool = False
    note: str = ""


VARIANTS = {
    v.name: v
    for v in (
        Variant("default", note="configs/default.yaml"),
        Variant("channels_last", channels_last=True, note="NHWC weights and inputs"),
        Variant("bf16", bf16=True, note="torch.autocast(cpu, bfloat16)"),
        Variant("threads1", threads=1, note="torch.set_num_threads(1)"),
        Variant("image_scale1", network={"image_scale": 1}, note="imagery at 1 px per cell"),
        Variant("lidar32", network={"lidar_full_width": 32}, note="LiDAR stream 32 ch at full resolution"),
        Variant("lidar16", network={"lidar_full_width": 16}, note="LiDAR stream 16 ch at full resolution"),
        Variant("decoder16", network={"decoder_width": 16}, note="U-Net decoder and heads 16 ch"),
        Variant("lidar32_dec16", network={"lidar_full_width": 32, "decoder_width": 16}, note="both"),
        Variant("lidar16_dec16", network={"lidar_full_width": 16, "decoder_width": 16}, note="both, narrower"),
        Variant("fast", network={"lidar_full_width": 32, "decoder_width": 16}, note="configs/fast.yaml"),
        Variant("fast_scale1", network={"lidar_full_width": 32, "decoder_width": 16, "image_scale": 1},
                note="configs/fast_scale1.yaml"),
        Variant("fast_channels_last", network={"lidar_full_width": 32, "decoder_width": 16}, channels_last=True,
                note="fast + NHWC"),
        Variant("fast_bf16", network={"lidar_full_width": 32, "decoder_width": 16}, bf16=True, note="fast + bf16"),
        Variant("lidar32_channels_last", network={"lidar_full_width": 32}, channels_last=True,
                note="configs/fast_lidar32.yaml"),
        Variant("bilinear", network={"decoder": "bilinear"}, note="no full-resolution decoder"),
        Variant("bf16_channels_last", channels_last=True, bf16=True, note="bf16 + NHWC"),
        Variant("compile", compile=True, note="torch.compile (inductor), compile time excluded"),
        Variant("compile_bf16", compile=True, bf16=True, note="torch.compile + bf16"),
    )
}
DEFAULT_SET = "default,channels_last,bf16,threads1,image_scale1,lidar32,lidar16,decoder16,lidar32_dec16,bilinear"


def default_config() -> dict:
    """The default config's model and data init_args."""
    doc = yaml.safe_load(CONFIG.read_text())
    return {"model": doc["model"]["init_args"], "data": doc["data"]["init_args"]}


def make_task(network: dict, seed: int = 0) -> TravTask:
    """The default TravTask with ``network`` overrides and a fixed corridor prior (no datamodule)."""
    cfg = default_config()["model"]
    torch.manual_seed(seed)
    task = TravTask(network=dict(cfg["network"], **network), loss=dict(cfg["loss"], prior=0.1))
    task.loss.set_prior(0.1)
    return task


def random_batch(n_lidar: int, batch: int, crop: int, scale: int, seed: int = 0) -> dict:
    """Random inputs of the training shapes: a straight trajectory per crop, valid cells everywhere."""
    g = torch.Generator().manual_seed(seed)
    lidar = torch.rand(batch, n_lidar, crop, crop, generator=g)
    lidar[:, 7] = 1.0  # valid
    mask = torch.zeros(batch, 1, crop, crop)
    mask[:, 0, crop // 2, crop // 8 : crop - crop // 8] = 1.0
    heat = torch.rand(batch, 1, crop, crop, generator=g)
    return {"image": torch.rand(batch, 3, crop * scale, crop * scale, generator=g), "lidar": lidar,
            "start": heat, "goal": heat.flip(-1), "traj_mask": mask, "traj_agg": mask.clone()}


class Stepper:
    """One variant's task, optimiser and inputs; ``step()`` runs one training step."""

    def __init__(self, v: Variant, batch: int, crop: int) -> None:
        self.v = v
        self.task = make_task(v.network).train()
        net = self.task.net
        self.batch = random_batch(len(net.lidar_channels), batch, crop, net.image_scale)
        fmt = torch.channels_last if v.channels_last else torch.contiguous_format
        if v.channels_last:
            net.to(memory_format=fmt)
            self.batch = {k: x.contiguous(memory_format=fmt) for k, x in self.batch.items()}
        self.opt = torch.optim.AdamW(net.parameters(), lr=1e-3, weight_decay=1e-4)
        self.forward: Callable = torch.compile(net) if v.compile else net

    def step(self) -> None:
        """Forward (autocast when bf16), loss, backward, optimiser step."""
        b = self.batch
        ctx = torch.autocast("cpu", dtype=torch.bfloat16) if self.v.bf16 else nullcontext()
        with ctx:
            out = self.forward(b["image"], b["lidar"], b["start"], b["goal"])
        self.task.loss(out, b, epoch=1.0)["total"].backward()
        self.opt.step()
        self.opt.zero_grad(set_to_none=True)


def timed(v: Variant, fn: Callable[[], None], steps: int) -> tuple[float, float]:
    """(steps/s wall, CPU s per step) of ``steps`` calls under the variant's thread count."""
    before = torch.get_num_threads()
    if v.threads:
        torch.set_num_threads(v.threads)
    try:
        t, c = time.perf_counter(), time.process_time()
        for _ in range(steps):
            fn()
        return steps / (time.perf_counter() - t), (time.process_time() - c) / steps
    finally:
        torch.set_num_threads(before)


def compare(names: list[str], rounds: int, steps: int, batch: int, crop: int) -> None:
    """Interleaved rounds of every variant; the table with each ratio to the default of the same round."""
    steppers = {}
    for n in names:
        s = Stepper(VARIANTS[n], batch, crop)
        t = time.perf_counter()
        s.step()  # warm-up (and compilation)
        s.step()
        print(f"  {n}: warm-up {time.perf_counter() - t:.1f} s", flush=True)
        steppers[n] = s
    sps = {n: [] for n in names}
    cpu = {n: [] for n in names}
    for _ in range(rounds):
        for n in names:
            a, c = timed(steppers[n].v, steppers[n].step, steps)
            sps[n].append(a)
            cpu[n].append(c)
    ref = np.array(sps["default"]) if "default" in sps else None
    print(f"\n| variant | what | steps/s (median of {rounds} rounds x {steps} steps) | x default (same rounds, "
          "median, min-max) | CPU s / step |\n|---|---|---|---|---|")
    for n in names:
        a = np.array(sps[n])
        if ref is not None:
            r = a / ref
            ratio = f"{np.median(r):.2f} ({r.min():.2f}-{r.max():.2f})"
        else:
            ratio = "-"
        print(f"| {n} | {VARIANTS[n].note} | {np.median(a):.2f} | {ratio} | {np.median(cpu[n]):.3f} |")


def _clone(x):
    if isinstance(x, torch.Tensor):
        y = x.detach().clone()
        return y.requires_grad_(y.is_floating_point())
    if isinstance(x, (list, tuple)):
        return type(x)(_clone(e) for e in x)
    return x


def _grad_seed(out):
    """A fixed gradient for every tensor output (the backward of a part does not depend on its values)."""
    outs = [out] if isinstance(out, torch.Tensor) else [o for o in out if isinstance(o, torch.Tensor)]
    return outs, [torch.ones_like(o) / o.numel() for o in outs]


def profile(batch: int, crop: int, reps: int, scenes: Path | None) -> None:
    """Where the default step's time goes: each part alone (forward + backward), loss, optimiser, data."""
    st = Stepper(VARIANTS["default"], batch, crop)
    net = st.task.net
    parts = ["image_encoder.stem", "image_encoder.s4", "image_encoder.s8", "image_encoder.s16",
             "image_encoder.fpn", "image_encoder.proj", "lidar.stage1", "lidar.stage2", "lidar.stage3",
             "film", "refine", "decoder", "trav_head", "prior_logit", "goal_encoder", "path_head"]
    captured: dict[str, tuple] = {}
    hooks = []
    mods = dict(net.named_modules())
    for p in parts:
        if p in mods:
            hooks.append(mods[p].register_forward_pre_hook(
                lambda m, args, p=p: captured.setdefault(p, _clone(copy.copy(args)))))
    for name in ("trav_head", "path_head"):  # the heads are called by .logits, not forward
        head = mods.get(name)
        if head is not None:
            orig = head.logits
            head.logits = lambda x, name=name, orig=orig: (captured.setdefault(name, (_clone(x),)), orig(x))[1]
    st.step()
    for h in hooks:
        h.remove()
    for name in ("trav_head", "path_head"):
        if name in mods:
            del mods[name].logits
    rows = []

    def run_part(name: str, fn: Callable[[], object]) -> None:
        def once():
            out = fn()
            outs, grads = _grad_seed(out)
            if any(o.requires_grad for o in outs):
                torch.autograd.backward([o for o in outs if o.requires_grad],
                                        [g for o, g in zip(outs, grads) if o.requires_grad])
        once()
        t = time.process_time()
        for _ in range(reps):
            once()
        rows.append((name, (time.process_time() - t) / reps))

    for p in parts:
        if p not in captured:
            continue
        m = mods[p]
        fwd = m.logits if p.endswith("head") else m
        run_part(p, lambda fwd=fwd, a=captured[p]: fwd(*a))
    with torch.no_grad():
        out = {k: v.detach() for k, v in net(*(st.batch[k] for k in ("image", "lidar", "start", "goal"))).items()}

    def loss_only():
        o = {k: v.clone().requires_grad_(True) for k, v in out.items()}
        return st.task.loss(o, st.batch, epoch=1.0)["total"]

    run_part("loss (TravLoss)", loss_only)
    total = sum(t for _, t in rows)
    t = time.process_time()
    for _ in range(reps):
        st.step()
    step_s = (time.process_time() - t) / reps
    st.task.loss(net(*(st.batch[k] for k in ("image", "lidar", "start", "goal"))), st.batch)["total"].backward()
    t = time.process_time()
    for _ in range(reps):
        st.opt.step()
    opt_s = (time.process_time() - t) / reps
    st.opt.zero_grad()
    rows.append(("optimizer (AdamW step)", opt_s))
    if scenes is not None:
        rows.append(("data: one batch (TravDataset + collate)", data_time(scenes, batch, crop, net.image_scale, reps)))
    print(f"\nOne default training step: {step_s:.3f} CPU s on {torch.get_num_threads()} thread(s) (batch {batch}, "
          f"crop {crop}); parts alone, forward + backward, CPU s (a loaded machine inflates wall time, not CPU time):")
    print("\n| part | CPU s per step | share of the step |\n|---|---|---|")
    for name, t in rows:
        print(f"| {name} | {t:.4f} | {t / step_s:.0%} |")
    print(f"| sum of the network parts and loss | {total:.4f} | {total / step_s:.0%} |")


def data_time(scenes: Path, batch: int, crop: int, scale: int, reps: int) -> float:
    """Seconds to build one training batch as the DataLoader (num_workers 0) does."""
    from torch.utils.data import default_collate

    from lightning_trav.data.scene import list_scenes
    from lightning_trav.data.training.dataset import TravDataset

    ds = TravDataset(sorted(list_scenes(scenes)), crop=crop, image_scale=scale, train=True, samples_per_epoch=10**6)
    idx = iter(np.random.default_rng(0).integers(0, 2**62, size=batch * (reps + 1)).tolist())
    default_collate([ds[next(idx)] for _ in range(batch)])
    t = time.process_time()
    for _ in range(reps):
        default_collate([ds[next(idx)] for _ in range(batch)])
    return (time.process_time() - t) / reps


def main(argv: list[str] | None = None) -> int:
    """Profile (optional) and the side-by-side table."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--variants", default=DEFAULT_SET, help=f"comma-separated, from {sorted(VARIANTS)}")
    p.add_argument("--rounds", type=int, default=5)
    p.add_argument("--steps", type=int, default=4, help="timed steps per variant per round")
    p.add_argument("--profile", action="store_true", help="also print where the default step's time goes")
    p.add_argument("--profile-reps", type=int, default=5)
    p.add_argument("--profile-threads", type=int, default=1)
    p.add_argument("--scenes", type=Path, default=None, help="prepared scenes: also time the data loading")
    p.add_argument("--skip-compare", action="store_true")
    p.add_argument("--threads", type=int, default=None,
                   help="torch threads for the comparison (1 on a loaded machine: CPU s/step is then the work)")
    args = p.parse_args(argv)
    names = [n.strip() for n in args.variants.split(",") if n.strip()]
    unknown = [n for n in names if n not in VARIANTS]
    if unknown:
        p.error(f"unknown variant(s) {unknown}; known: {sorted(VARIANTS)}")
    data = default_config()["data"]
    crop, batch = int(data["crop"]), int(data["batch_size"])
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads, {os.cpu_count()} CPUs, "
          f"load average {os.getloadavg()[0]:.2f} at start; batch {batch}, crop {crop}")
    if args.profile:
        before = torch.get_num_threads()
        torch.set_num_threads(args.profile_threads)  # one thread: CPU time is the work, no spin-waiting
        profile(batch, crop, args.profile_reps, args.scenes)
        torch.set_num_threads(before)
    if args.threads:
        torch.set_num_threads(args.threads)
    if not args.skip_compare:
        compare(names, args.rounds, args.steps, batch, crop)
    print(f"load average {os.getloadavg()[0]:.2f} at the end")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
