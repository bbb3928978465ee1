"""Peak RSS and training steps/s at 20 and 200 synthetic scenes: whole scenes in memory vs windowed reads.

Each (scene count, mode) trains in a fresh child process with the default config's model
(``configs/default.yaml``), CPU, a fixed number of steps, no validation and no checkpoints. Modes:
``preload`` (every scene read whole into memory, as training did before windowed reads:
``--data.preload_scenes true``), ``lazy`` (each crop reads its windows from disk, the default)
and, with ``--main DIR``, ``main`` (the dataset code of another checkout, via PYTHONPATH). Peak
RSS is the child's ``ru_maxrss``; with ``--workers`` > 0 the largest worker's is printed too.

Generating hundreds of synthetic scenes takes long on a small machine, so the N-scene roots
are built from a few prepared scenes: scene folder k holds symbolic links to the files of base
scene k mod B and its own meta.json (scene id ``c<k>``), so every copy is opened, read and
cached as a scene of its own. The run says how many base scenes were replicated.

    python -m lightning_trav synth --out RAW --scenes 20 --seed 0 --size-m 300
    python -m lightning_trav prepare --raw RAW --out SCENES
    nice -n 5 .venv/bin/python benchmarks/bench_scaling.py --scenes SCENES [--counts 20 200] [--steps 30]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # run as a script from a checkout: this tree's package first

from lightning_trav.data.scene import META_FILE, list_scenes, read_meta, write_index  # noqa: E402

# Runs in the child, with only the PYTHONPATH of the code under test (so `main` imports its own tree).
CHILD = r"""
import json, resource, sys, time, warnings
t_start = time.perf_counter()
import torch
from lightning.pytorch import Callback, Trainer
from lightning_trav.data.training.datamodule import TravDataModule
from lightning_trav.module import TravTask
warnings.filterwarnings("ignore")
torch.set_num_threads(int(sys.argv[6]))
root, split, mode, steps, workers = sys.argv[1], sys.argv[2], sys.argv[3], int(sys.argv[4]), int(sys.argv[5])
model, data = json.loads(sys.argv[7]), json.loads(sys.argv[8])
kw = dict(data, scenes_root=root, split_file=split, num_workers=workers, samples_per_epoch=steps * data["batch_size"])
if mode == "preload":
    kw["preload_scenes"] = True

class Clock(Callback):
    def __init__(self):
        self.t = []
    def on_train_start(self, trainer, module):
        self.t0 = time.perf_counter()
    def on_train_batch_end(self, trainer, module, outputs, batch, batch_idx):
        self.t.append(time.perf_counter())

torch.manual_seed(0)
clock = Clock()
trainer = Trainer(accelerator="cpu", devices=1, max_steps=steps, max_epochs=1, logger=False,
                  enable_checkpointing=False, limit_val_batches=0, num_sanity_val_steps=0,
                  enable_progress_bar=False, enable_model_summary=False, callbacks=[clock])
t_fit = time.perf_counter()
trainer.fit(TravTask(**model), datamodule=TravDataModule(**kw))
warm = 5  # the first steps pay for allocator and thread-pool warm-up
n = len(clock.t) - warm
print(json.dumps({
    "steps": len(clock.t),
    "steps_per_s": n / (clock.t[-1] - clock.t[warm - 1]) if n > 0 else float("nan"),
    "setup_s": clock.t0 - t_fit,
    "rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
    "worker_rss_mb": resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024,
    "wall_s": time.perf_counter() - t_start,
}))
"""


def replicate(base: list[Path], n: int, out: Path) -> tuple[Path, Path]:
    """An ``n``-scene root under ``out`` from the ``base`` scenes (links + own meta.json) and its split file."""
    root = out / f"scenes{n}"
    root.mkdir(parents=True, exist_ok=True)
    entries = []
    for k in range(n):
        src = base[k % len(base)]
        sid = f"c{k:04d}"
        d = root / sid
        d.mkdir(exist_ok=True)
        for f in src.iterdir():
            if f.name != META_FILE and not (d / f.name).exists():
                (d / f.name).symlink_to(f.resolve())
        meta = json.loads((src / META_FILE).read_text())
        meta["scene_id"] = sid
        (d / META_FILE).write_text(json.dumps(meta))
        m = read_meta(d)
        g = m.scene_grid
        entries.append({"id": sid, "path": sid, "bounds": list(g.bounds), "crs": g.crs.to_string(),
                        "labeled": m.labeled, "site": sid})
    write_index(root, entries)
    ids = [e["id"] for e in entries if e["labeled"]]
    split = out / f"split{n}.json"
    split.write_text(json.dumps({"train": ids[:-2], "val": ids[-2:], "test": []}))
    return root, split


def run_child(pythonpath: Path, root: Path, split: Path, mode: str, args: argparse.Namespace,
              model: dict, data: dict) -> dict:
    """Train in a fresh process; its figures as a dict."""
    env = {**os.environ, "PYTHONPATH": str(pythonpath)}
    cmd = [sys.executable, "-c", CHILD, str(root), str(split), mode, str(args.steps), str(args.workers),
           str(args.threads), json.dumps(model), json.dumps(data)]
    res = subprocess.run(cmd, env=env, cwd=pythonpath, capture_output=True, text=True)
    if res.returncode != 0:
        raise SystemExit(f"error: {mode} run at {root} failed:\n{res.stderr[-3000:]}")
    return json.loads(res.stdout.strip().splitlines()[-1])


def main() -> None:
    """Build the scene roots, run every (count, mode) and print one table."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenes", type=Path, required=True, help="prepared scenes to replicate (a `prepare` output)")
    p.add_argument("--counts", type=int, nargs="+", default=[20, 200])
    p.add_argument("--steps", type=int, default=30, help="training steps per run (the first 5 are not timed)")
    p.add_argument("--workers", type=int, default=0, help="DataLoader workers")
    p.add_argument("--threads", type=int, default=2, help="torch threads per run")
    p.add_argument("--modes", nargs="+", default=["preload", "lazy"], choices=["preload", "lazy"])
    p.add_argument("--main", type=Path, default=None, help="also run this checkout's code as mode 'main'")
    p.add_argument("--work", type=Path, default=None, help="where the N-scene roots go (default: a temp dir)")
    p.add_argument("--config", type=Path, default=ROOT / "configs" / "default.yaml")
    args = p.parse_args()
    cfg = yaml.safe_load(args.config.read_text())
    model = dict(cfg["model"]["init_args"])
    data = {k: cfg["data"]["init_args"][k] for k in ("crop", "batch_size")}
    base = list_scenes(args.scenes)
    m0 = read_meta(base[0])
    runs = [(m, ROOT) for m in args.modes] + ([("main", args.main.resolve())] if args.main else [])
    with tempfile.TemporaryDirectory(dir=args.work) as tmp:
        print(f"{len(base)} base scenes from {args.scenes} ({m0.grid['height']} x {m0.grid['width']} cells at "
              f"{m0.g_res:.2f} m, imagery x{m0.img_factor}), replicated to {args.counts} scenes (linked files); "
              f"model {args.config.name}, crop {data['crop']}, batch {data['batch_size']}, {args.steps} steps, "
              f"{args.workers} workers, {args.threads} threads", flush=True)
        print(f"{'scenes':>6} {'mode':>8} {'peak RSS MB':>12} {'worker RSS MB':>14} {'steps/s':>8} {'setup s':>8}",
              flush=True)
        for n in args.counts:
            root, split = replicate(base, n, Path(tmp))
            for mode, tree in runs:
                r = run_child(tree, root, split, mode, args, model, data)
                wrss = f"{r['worker_rss_mb']:.0f}" if args.workers else "-"
                print(f"{n:>6} {mode:>8} {r['rss_mb']:>12.0f} {wrss:>14} {r['steps_per_s']:>8.2f} {r['setup_s']:>8.1f}",
                      flush=True)


if __name__ == "__main__":
    main()
