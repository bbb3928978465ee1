"""The tests' numeric comparisons under several CPU instruction sets, side by side: what the bounds rest on.

onnxruntime (MLAS) and numpy pick their kernels from cpuid, torch (ATen, oneDNN) from cpuid and
environment variables; int8 and fp16 kernels differ most between instruction sets. Each setting
runs the same measurements in a child process:

- native: this CPU as it is;
- torch-avx2 / torch-default: ``ATEN_CPU_CAPABILITY`` + ``ONEDNN_MAX_CPU_ISA`` cap torch (AVX2;
  no vector ISA / SSE4.1), ``NPY_DISABLE_CPU_FEATURES`` caps numpy;
- qemu-Haswell / qemu-Nehalem: onnxruntime and numpy under ``qemu-x86_64 -cpu MODEL`` (Debian's
  qemu-user; TCG emulates up to AVX2: Haswell = AVX2+FMA, no AVX-512/VNNI; Nehalem = SSE4.2).
  torch is not run there (its cpuinfo reads the host's /proc/cpuinfo and still picks AVX-512
  under qemu): the torch side of a parity check is every torch setting's output, saved by the
  native children, and the table keeps the worst pair.

Comparisons (what the tests assert; T = traversability, range = max-min of the fp32 T map):
torch vs ONNX on T and path_logits at the tests' shapes, the fp16 and int8 variants vs the fp32
ONNX (max and mean, as a fraction of T's range; 1 and 4 threads), int8 as exported now (static
QDQ) and before (dynamic), and the deploy test's tiled vs whole-map run.

    .venv/bin/python benchmarks/bench_numerics_isa.py [--settings native,qemu-Haswell,...]

Takes ~1 min natively and a few minutes per qemu setting on 2 cores.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

# name -> (qemu cpu model or None, environment, runs torch)
SETTINGS = {
    "native": (None, {}, True),
    "torch-avx2": (None, {"ATEN_CPU_CAPABILITY": "avx2", "ONEDNN_MAX_CPU_ISA": "AVX2",
                          "NPY_DISABLE_CPU_FEATURES": "AVX512F AVX512CD AVX512_SKX AVX512_CLX AVX512_CNL AVX512_ICL"},
                   True),
    "torch-default": (None, {"ATEN_CPU_CAPABILITY": "default", "ONEDNN_MAX_CPU_ISA": "SSE41"}, True),
    "qemu-Haswell": ("Haswell", {}, False),
    "qemu-Nehalem": ("Nehalem", {}, False),
}
PARITY_SHAPES = (((48, 112), 3), ((136, 72), 4), ((80, 104), 1))  # tests' and the export's own check
VARIANT_SHAPE, VARIANT_SEED = (48, 64), 2  # test_fp16_variant_and_int8, reduced_precision_error


def build(work: Path) -> None:
    """The models every child measures: a trained-like checkpoint's fp32/fp16/int8 exports, the tiny deploy model."""
    from lightning_trav_export.onnx_export import export_network
    from lightning_trav_export.onnx_validate import reduced_precision_model
    from onnxruntime.quantization import QuantType, quantize_dynamic

    from lightning_trav.models.network import network_from_checkpoint
    from tests.deploy.onnx_models import make_tiny_onnx
    from tests.helpers.trained_like import save_trained_like_checkpoint

    ckpt = save_trained_like_checkpoint(work / "small.ckpt", {"image_scale": 2}, 0)  # = tests/export's small_ckpt
    net, hparams = network_from_checkpoint(ckpt)
    export_network(net, work / "model.onnx", hparams, tile=64, g_res=1.0, precision="fp16", log=lambda *_: None)
    reduced_precision_model(work / "model.onnx", work / "model.int8.onnx", "int8")  # static QDQ, as exported
    # int8 as exported until 2026-12-20: dynamic quantisation, uint8 weights (the "before" row)
    quantize_dynamic(str(work / "model.onnx"), str(work / "model.int8-dynamic.onnx"), weight_type=QuantType.QUInt8,
                     op_types_to_quantize=["MatMul", "Conv", "Gemm"])
    make_tiny_onnx(work / "tiny.onnx")


def torch_outputs(work: Path) -> dict[str, np.ndarray]:
    """The torch T and path_logits at the parity shapes, this process's ISA."""
    import torch
    from lightning_trav_export.onnx_validate import example_inputs

    from lightning_trav.models.network import network_from_checkpoint

    net, _ = network_from_checkpoint(work / "small.ckpt")
    out = {}
    for (h, w), seed in PARITY_SHAPES:
        with torch.no_grad():
            ref = net(*example_inputs(h, w, 2, seed=seed))
        out[f"{h}x{w}/T"] = ref["traversability"].numpy()
        out[f"{h}x{w}/P"] = ref["path_logits"].numpy()
    return out


def onnx_measurements(work: Path) -> dict[str, list[float]]:
    """Every comparison that needs only onnxruntime and numpy: name -> [max, mean] (T range fractions for variants)."""
    from lightning_trav_export.onnx_validate import example_inputs

    from lightning_trav.inference import tiled_predict
    from lightning_trav.runtime.session import ModelSession

    res: dict[str, list[float]] = {}
    fp32 = ModelSession(work / "model.onnx", graph_opt="all")
    onnx_out = {}
    for (h, w), seed in PARITY_SHAPES:
        feeds = [t.numpy() for t in example_inputs(h, w, 2, seed=seed)]
        o = fp32.run(*feeds)
        onnx_out[f"{h}x{w}/T"], onnx_out[f"{h}x{w}/P"] = o["traversability"], o["path_logits"]
    np.savez(work / f"onnx_{os.getpid()}.npz", **onnx_out)
    image, lidar, start, goal = (t.numpy() for t in example_inputs(*VARIANT_SHAPE, 2, seed=VARIANT_SEED))
    ref = fp32.run(image, lidar, start, goal)["traversability"]
    rng = float(np.ptp(ref))
    import onnxruntime as ort

    from lightning_trav.runtime.session import session_options

    for name in ("fp16", "int8", "int8-dynamic"):
        for threads in (1, 4):  # a robot's core count differs from CI's: MLAS splits the work by it
            sess = ort.InferenceSession(str(work / f"model.{name}.onnx"), sess_options=session_options(threads),
                                        providers=["CPUExecutionProvider"])
            out = sess.run(["traversability"], {"image": image, "lidar": lidar, "start": start, "goal": goal})[0]
            err = np.abs(out.astype(np.float32) - ref)
            res[f"{name} vs fp32 T /range {threads}t"] = [float(err.max()) / rng, float(err.mean()) / rng]
    tiny = ModelSession(work / "tiny.onnx")
    g = np.random.default_rng(1)  # tests/deploy/test_tiled_inference.py::test_onnx_session_tiled_vs_whole
    im, li = g.random((3, 2 * 96, 2 * 130), dtype=np.float32), g.random((8, 96, 130), dtype=np.float32)
    whole = tiny.traversability(im[None], li[None])[0, 0]
    tiled = tiled_predict(tiny.traversability, im, li, 2, tile=32, overlap=16, multiple=1)
    d = np.abs(tiled - whole)[4:-4, 4:-4]
    res["deploy tiny tiled vs whole T"] = [float(d.max()), float(d.mean())]
    return res


def child(work: Path, torch_too: bool) -> None:
    """One setting's measurements, printed as one JSON line; torch refs saved for the other settings."""
    if torch_too:
        np.savez(work / f"torch_{os.environ.get('BENCH_SETTING', 'x')}.npz", **torch_outputs(work))
    print(json.dumps(onnx_measurements(work) | {"_onnx": f"onnx_{os.getpid()}.npz"}))


def parity(work: Path, onnx_file: str) -> dict[str, list[float]]:
    """Torch vs ONNX: the worst over every saved torch setting, per shape and output."""
    o = np.load(work / onnx_file)
    res = {}
    for tf in sorted(work.glob("torch_*.npz")):
        t = np.load(tf)
        for k in o.files:
            d = np.abs(o[k] - t[k])
            name = f"torch vs ONNX {k.split('/')[1]} {k.split('/')[0]}"
            prev = res.get(name, [0.0, 0.0])
            res[name] = [max(prev[0], float(d.max())), max(prev[1], float(d.mean()))]
    return res


def run_setting(name: str, work: Path, qemu: str | None) -> dict | None:
    """Run the child for one setting; None (with a note) where it cannot run here."""
    cpu, env, torch_too = SETTINGS[name]
    cmd = [sys.executable, __file__, "--child", str(work)] + (["--torch"] if torch_too else [])
    if cpu:
        if not qemu:
            print(f"# {name}: skipped (qemu-x86_64 not found: apt-get install qemu-user)", file=sys.stderr)
            return None
        cmd = [qemu, "-cpu", cpu, *cmd]
    full_env = os.environ | env | {"BENCH_SETTING": name, "PYTHONPATH": os.pathsep.join(
        [str(ROOT), os.environ.get("PYTHONPATH", "")])}
    p = subprocess.run(cmd, env=full_env, capture_output=True, text=True, timeout=3600)
    lines = [ln for ln in p.stdout.splitlines() if ln.startswith("{")]
    if p.returncode or not lines:
        print(f"# {name}: failed (rc {p.returncode}): {p.stderr.strip().splitlines()[-1:]}", file=sys.stderr)
        return None
    return json.loads(lines[-1])


def main(argv: list[str] | None = None) -> int:
    """Build the models once, run every setting, print the table."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--settings", default=",".join(SETTINGS), help=f"comma-separated, of {list(SETTINGS)}")
    ap.add_argument("--child", type=Path, help=argparse.SUPPRESS)
    ap.add_argument("--torch", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--keep", type=Path, help="build the models here and keep them (default: a temp dir)")
    args = ap.parse_args(argv)
    if args.child:
        child(args.child, args.torch)
        return 0
    names = [n for n in args.settings.split(",") if n]
    bad = [n for n in names if n not in SETTINGS]
    if bad:
        print(f"error: --settings: unknown {bad} (have {list(SETTINGS)})", file=sys.stderr)
        return 2
    qemu = shutil.which("qemu-x86_64")
    work = args.keep or Path(tempfile.mkdtemp(prefix="numerics_isa_"))
    work.mkdir(parents=True, exist_ok=True)
    build(work)
    # torch settings first: the qemu children's parity rows compare against every saved torch output
    order = sorted(names, key=lambda n: not SETTINGS[n][2])
    results = {n: r for n in order if (r := run_setting(n, work, qemu)) is not None}
    rows: dict[str, dict[str, list[float]]] = {}
    for n, r in results.items():
        for k, v in (r | parity(work, r.pop("_onnx"))).items():
            rows.setdefault(k, {})[n] = v
    import onnxruntime
    import torch

    print(f"# {platform.processor() or platform.machine()}, onnxruntime {onnxruntime.__version__}, "
          f"torch {torch.__version__}, numpy {np.__version__}; each cell: max / mean")
    print(f"{'comparison':34s} " + " ".join(f"{n:>21s}" for n in results) + f" {'worst max':>10s}")
    for k in sorted(rows):
        cells = [rows[k].get(n) for n in results]
        worst = max(c[0] for c in cells if c)
        print(f"{k:34s} " + " ".join(f"{c[0]:10.3g} / {c[1]:8.2g}" if c else f"{'-':>21s}" for c in cells)
              + f" {worst:10.3g}")
    if not args.keep:
        shutil.rmtree(work, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
