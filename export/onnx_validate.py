"""Checks of an exported model: ONNX vs torch parity on the CPU, and reduced-precision variants vs fp32.

It holds the example batch the exporter traces with too, so the exporter imports this module
and never the other way round.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import onnx
import torch
from torch import nn

from lightning_trav.data.channels import LIDAR_CHANNELS, N_LIDAR_CHANNELS
from lightning_trav.runtime.session import ModelSession

INPUT_ORDER = ("image", "lidar", "start", "goal")  # example_inputs' order


def net_lidar_channels(net: nn.Module) -> tuple[str, ...]:
    """The LiDAR channels ``net`` takes (a wrapper without the attribute: the default stack)."""
    return tuple(getattr(net, "lidar_channels", LIDAR_CHANNELS))


def example_inputs(
    h: int, w: int, s: int, seed: int = 0, heatmaps: bool = True, channels: int = N_LIDAR_CHANNELS
) -> tuple[torch.Tensor, ...]:
    """Random image/LiDAR batch of one tile (``channels`` LiDAR channels); start/goal Gaussians if ``heatmaps``."""
    g = torch.Generator().manual_seed(seed)
    image = torch.rand(1, 3, h * s, w * s, generator=g)
    lidar = torch.rand(1, channels, h, w, generator=g)
    lidar[:, LIDAR_CHANNELS.index("valid")] = 1.0  # valid channel (ground channels come after it)
    hm = []
    for frac in ((0.25, 0.3), (0.7, 0.8)):
        yy, xx = torch.meshgrid(
            torch.arange(h, dtype=torch.float32), torch.arange(w, dtype=torch.float32), indexing="ij"
        )
        d2 = (yy - frac[0] * h) ** 2 + (xx - frac[1] * w) ** 2
        hm.append((torch.exp(-d2 / 8.0) if heatmaps else torch.zeros(h, w))[None, None])
    return image, lidar, hm[0], hm[1]


def parity_check(net: nn.Module, onnx_path: str | Path, h: int, w: int, seed: int = 1) -> tuple[float, float]:
    """Max |onnxruntime - torch| on (traversability, path_logits) for one random h x w batch, on CPU."""
    image, lidar, start, goal = example_inputs(h, w, int(net.image_scale), seed=seed,
                                               channels=len(net_lidar_channels(net)))
    with torch.no_grad():
        ref = net.eval().cpu()(image, lidar, start, goal)
    sess = ModelSession(onnx_path, graph_opt="all")  # the options deploy runs with
    out = sess.run(image.numpy(), lidar.numpy(), start.numpy(), goal.numpy())
    d_t = float(np.abs(out["traversability"] - ref["traversability"].numpy()).max())
    d_p = float(np.abs(out["path_logits"] - ref["path_logits"].numpy()).max())
    return d_t, d_p


def toposort(graph: onnx.GraphProto) -> None:
    """Reorder ``graph.node`` topologically in place (Kahn; names no node produces count as given)."""
    produced = {o for n in graph.node for o in n.output}
    ready = {i.name for i in graph.input} | {t.name for t in graph.initializer}
    pending, order = list(graph.node), []
    while pending:
        rest = []
        for n in pending:
            if all((not i) or i in ready or i not in produced for i in n.input):
                order.append(n)
                ready.update(n.output)
            else:
                rest.append(n)
        if len(rest) == len(pending):
            raise ValueError("graph has a cycle; cannot sort it")
        pending = rest
    nodes = [onnx.NodeProto.FromString(n.SerializeToString()) for n in order]
    del graph.node[:]
    graph.node.extend(nodes)


# int8: static quantisation, chosen by benchmarks/bench_numerics_isa.py over the dynamic one used
# before: activation ranges calibrated once on example batches (not measured on every call), int8
# weights per output channel, a QDQ graph that onnxruntime fuses into QLinearConv. Measured
# 2026-12-20 (T error vs fp32, max / mean as fractions of T's range, 48x64 seed 2):
#   TravNet trained 30 steps:   dynamic 0.070 / 0.0099   static 0.038 / 0.0036 (1-64 threads)
#     (calibrated on mixed noise/smooth batches: 0.048 / 0.0048, the same under qemu Haswell)
#   tests' trained-like net:    dynamic 0.346 / 0.026    static 0.559 / 0.028 (AVX-512-VNNI, SSE4.2)
#                               on AVX2 without VNNI:    static 0.865 / 0.074 (dynamic unchanged)
# Activations are uint8 and weights int8 in 7 bits (reduce_range), since 2026-12-20 (was int8 x int8
# in 8 bits): onnxruntime's x86 kernels are u8 x s8, so int8 activations ran through a slower path
# (default network, 512^2 tile, T only, CPU s on this AVX-512-VNNI EPYC: fp32 1.05, s8 x s8 0.78,
# u8 x s8 0.35-0.38; max |T error| of the demo fit 0.021 s8 vs 0.0135 u8), and 7-bit weights keep
# every pair sum of the non-VNNI AVX2/SSE kernels (2 x 255 x 64 = 32640) inside int16: nothing
# saturates on any x86-64 CPU, so the integer part is exact everywhere (benchmarks/bench_deploy.py).
# Keeping FiLM, the logit convs and the sigmoid in float changed the trained net's error by < 0.001.
# Since the second session of 2026-12-20 only Conv is quantised, and the convs that read the raw
# LiDAR stack stay float: on real scenes (the route-quality world's 4 unseen scenes, the default
# network trained 3 epochs), quantising every op gave max |T error| 0.60 / mean 0.047 (random [0, 1]
# inputs, what the gate measured, showed 0.087): the prior's arithmetic (slopes, height gradients)
# and the stem conv, whose one per-tensor uint8 scale spans heights of +-25 m and 0-1 masks, lose it.
# Conv only, stem in float: max 0.042 / mean 1.1e-3, at 0.45 CPU s per 512^2 T-only tile against
# 0.34 (every op) and 1.02 (fp32).
CALIBRATION_SEEDS = tuple(range(100, 108))  # none of the seeds the checks measure with
CALIBRATION_TILE = 64


def calibration_batches(s: int, names: list[str]) -> list[dict]:
    """int8 calibration feeds (the model's input ``names`` only): example batches at CALIBRATION_SEEDS."""
    batches = []
    for seed in CALIBRATION_SEEDS:
        feeds = dict(zip(INPUT_ORDER, (t.numpy() for t in example_inputs(CALIBRATION_TILE, CALIBRATION_TILE, s,
                                                                          seed=seed))))
        batches.append({k: v for k, v in feeds.items() if k in names})
    return batches


def raw_input_convs(model: onnx.ModelProto, name: str) -> list[str]:
    """The Conv nodes that read graph input ``name`` through no other Conv (shape queries not followed)."""
    frontier, convs = {name}, []
    for node in model.graph.node:  # ONNX graphs are topologically sorted
        if node.op_type in ("Shape", "Size") or not any(i in frontier for i in node.input):
            continue
        if node.op_type == "Conv":
            convs.append(node.name)
        else:
            frontier.update(node.output)
    return convs


def int8_static_model(src: str | Path, dst: str | Path, s: int) -> None:
    """Statically quantised int8 copy of ``src``: QDQ, uint8 activations, per-channel 7-bit int8 weights.

    Only Conv is quantised, except the convs reading the raw LiDAR stack (see the note above).
    Calibrated on ``calibration_batches``.
    """
    from onnxruntime.quantization import CalibrationDataReader, QuantFormat, QuantType, quantize_static

    class Batches(CalibrationDataReader):
        def __init__(self, feeds: list[dict]) -> None:
            self.feeds = iter(feeds)

        def get_next(self) -> dict | None:
            return next(self.feeds, None)

    model = onnx.load(str(src))
    names = [i.name for i in model.graph.input]
    quantize_static(str(src), str(dst), Batches(calibration_batches(s, names)), quant_format=QuantFormat.QDQ,
                    per_channel=True, reduce_range=True, activation_type=QuantType.QUInt8,
                    weight_type=QuantType.QInt8, op_types_to_quantize=["Conv"],
                    nodes_to_exclude=raw_input_convs(model, "lidar"))


def reduced_precision_model(src: str | Path, dst: str | Path, precision: str, s: int = 2) -> None:
    """Write an fp16 (weights and activations, fp32 I/O kept) or int8 (``int8_static_model``) copy.

    ``s`` is the network's image scale: the int8 calibration batches' imagery size.
    """
    if precision == "fp16":
        from onnxruntime.transformers.float16 import convert_float_to_float16

        model = onnx.load(str(src))
        # keep_io_types: the robot still feeds float32; Resize/ scales stay fp32 (ORT needs them so)
        half = convert_float_to_float16(model, keep_io_types=True)
        toposort(half.graph)  # the converter appends its input Casts at the end of the node list
        onnx.save(half, str(dst))
    elif precision == "int8":
        int8_static_model(src, dst, s)
    else:
        raise ValueError(f"precision must be fp16 or int8, got {precision!r}")


# The value ranges of the LiDAR channels in metres or radians, for the gate's second batch: random
# [0, 1] inputs alone passed an int8 copy that erred by 0.60 on real scenes (heights of +-25 m beside
# 0-1 masks); on this batch it erred by 0.59, and the export of today by 0.016 (0.042 on the scenes).
GATE_RANGES = {"height": (-25.0, 25.0), "slope": (0.0, math.pi / 2), "dtm": (-25.0, 25.0), "chm": (0.0, 30.0),
               "ground_slope": (0.0, math.pi / 2), "ground_step": (0.0, 2.0), "ground_roughness": (0.0, 1.0)}


def gate_inputs(h: int, w: int, s: int, seed: int, names: list[str]) -> tuple[np.ndarray, ...]:
    """``example_inputs`` with the LiDAR channels ``names`` in their physical ranges (``GATE_RANGES``; others 0-1)."""
    image, lidar, start, goal = (t.numpy() for t in example_inputs(h, w, s, seed=seed, channels=len(names)))
    for j, name in enumerate(names):
        if name in GATE_RANGES:
            lo, hi = GATE_RANGES[name]
            lidar[:, j] = lo + (hi - lo) * lidar[:, j]
    return image, lidar, start, goal


def scene_errors(fp32_path: str | Path, variant_path: str | Path, scenes: str | Path) -> list[tuple[str, float, ...]]:
    """Per prepared scene, (name, max, mean, p99.9) of |T_variant - T_fp32| by onboard's tiled inference.

    ``scenes``: one prepared scene folder or a root holding them (InputError when it holds none).
    """
    from lightning_trav_deploy.onboard import predict_scene

    from lightning_trav import InputError
    from lightning_trav.data.scene import META_FILE, load_scene
    from lightning_trav.runtime.session import MAP_OUTPUTS

    root = Path(scenes)
    if (root / META_FILE).is_file():
        dirs = [root]
    else:
        dirs = sorted(p for p in root.iterdir() if (p / META_FILE).is_file()) if root.is_dir() else []
    if not dirs:
        raise InputError(f"{root}: no prepared scene here (a folder with {META_FILE}, or a root of them)")
    ref, var = ModelSession(fp32_path, outputs=MAP_OUTPUTS), ModelSession(variant_path, outputs=MAP_OUTPUTS)
    out = []
    for d in dirs:
        scene = load_scene(d)
        diff = np.abs(predict_scene(var, scene, None, None, progress=False)
                      - predict_scene(ref, scene, None, None, progress=False))
        out.append((d.name, float(diff.max()), float(diff.mean()), float(np.quantile(diff, 0.999))))
    return out


def reduced_precision_error(
    fp32_path: str | Path, variant_path: str | Path, s: int, h: int, w: int, seed: int = 2
) -> float:
    """Max |variant - fp32| on traversability under onnxruntime, over two h x w batches.

    One of random [0, 1] inputs (``example_inputs``), one with the LiDAR channels in their physical
    ranges (``gate_inputs``).
    """
    fp32 = ModelSession(fp32_path)
    channels = list(fp32.meta.lidar_channels)
    # The variant's metadata is written after this measurement: check it as a raw session.
    import onnxruntime as ort

    from lightning_trav.runtime.session import session_options

    sess = ort.InferenceSession(str(variant_path), sess_options=session_options(), providers=["CPUExecutionProvider"])
    names = [i.name for i in sess.get_inputs()]
    worst = 0.0
    for batch in ((t.numpy() for t in example_inputs(h, w, s, seed=seed, channels=len(channels))),
                  gate_inputs(h, w, s, seed, channels)):
        image, lidar, start, goal = batch
        ref = fp32.run(image, lidar, start, goal)["traversability"]
        feeds = dict(zip(INPUT_ORDER, (image, lidar, start, goal)))
        out = sess.run(["traversability"], {k: v for k, v in feeds.items() if k in names})[0]
        worst = max(worst, float(np.abs(out.astype(np.float32) - ref).max()))
    return worst
