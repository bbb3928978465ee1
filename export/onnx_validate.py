"""Checks of an exported model: ONNX vs torch parity on the CPU, and reduced-precision variants vs fp32.

It holds the example batch the exporter traces with too, so the exporter imports this module
and never the other way round.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import onnx
import torch
from torch import nn

from lightning_trav.data.channels import N_LIDAR_CHANNELS
from lightning_trav.runtime.session import ModelSession


def example_inputs(h: int, w: int, s: int, seed: int = 0, heatmaps: bool = True) -> tuple[torch.Tensor, ...]:
    """Random image/LiDAR batch of one tile; Gaussian start/goal heatmaps when ``heatmaps``."""
    g = torch.Generator().manual_seed(seed)
    image = torch.rand(1, 3, h * s, w * s, generator=g)
    lidar = torch.rand(1, N_LIDAR_CHANNELS, h, w, generator=g)
    lidar[:, -1] = 1.0  # valid channel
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
    image, lidar, start, goal = example_inputs(h, w, int(net.image_scale), seed=seed)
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


# int8: static quantisation, chosen by benchmarks/bench_numerics_isa.py (numbers in the README's export
# section): activations calibrated on example batches instead of measured per call (dynamic
# quantisation's DynamicQuantizeLinear), per-channel int8 weights, QDQ graph (onnxruntime fuses it
# into QLinearConv). Signed activations (S8S8): x86 CPUs without VNNI multiply u8 x s8 with
# pmaddubsw, whose int16 sums saturate; onnxruntime runs S8S8 on a path without that overflow.
INT8_FLOAT_MODULES = ("net.film", "net.trav_head.out", "net.path_head.out")  # imagery modulation, logits
INT8_FLOAT_OPS = ("Sigmoid", "Tanh", "Resize")  # squashing and the final upsampling stay float
CALIBRATION_SEEDS = tuple(range(100, 108))  # never the seeds the checks below measure with


def module_path(node: onnx.NodeProto) -> str:
    """The torch module a node came from (``net.film.out``), from the exporter's records; '' if none.

    The dynamo exporter stores the module chain in the node's ``namespace`` metadata; the
    TorchScript one names nodes after it (``/net/film/out/Conv``).
    """
    md = {p.key: p.value for p in node.metadata_props}
    found = re.findall(r"net\.[\w.]+", md.get("namespace", ""))
    if found:
        return found[-1]
    parts = [p for p in node.name.split("/") if p][:-1]
    return ".".join(parts) if parts and parts[0] == "net" else ""


def int8_float_nodes(model: onnx.ModelProto, modules: tuple[str, ...] = INT8_FLOAT_MODULES,
                     ops: tuple[str, ...] = INT8_FLOAT_OPS) -> list[str]:
    """Names of the nodes an int8 copy keeps in float: ``ops``, ``modules``, and the first Conv."""
    convs = [n for n in model.graph.node if n.op_type == "Conv"]
    keep = {n.name for n in model.graph.node
            if n.op_type in ops or any(module_path(n) == m or module_path(n).startswith(m + ".") for m in modules)}
    if convs:
        keep.add(convs[0].name)  # raw imagery and LiDAR in: their ranges differ per channel
    return sorted(keep)


def calibration_batches(s: int, tile: int = 64, seeds: tuple[int, ...] = CALIBRATION_SEEDS) -> list[dict]:
    """Feeds for int8 calibration: random example batches, every second one smoothed like terrain."""
    batches = []
    for k, seed in enumerate(seeds):
        image, lidar, start, goal = example_inputs(tile, tile, s, seed=seed)
        if k % 2:  # smooth fields as well as noise: a scene's imagery and LiDAR are mostly smooth
            image = torch.nn.functional.interpolate(torch.nn.functional.avg_pool2d(image, 8), size=image.shape[2:],
                                                    mode="bilinear", align_corners=False)
            valid = lidar[:, -1:].clone()
            lidar = torch.nn.functional.interpolate(torch.nn.functional.avg_pool2d(lidar, 4), size=lidar.shape[2:],
                                                    mode="bilinear", align_corners=False)
            lidar[:, -1:] = valid
        batches.append({"image": image.numpy(), "lidar": lidar.numpy(), "start": start.numpy(), "goal": goal.numpy()})
    return batches


def int8_static_model(src: str | Path, dst: str | Path, s: int, *, activation: str = "int8",
                      float_modules: tuple[str, ...] = INT8_FLOAT_MODULES) -> None:
    """Statically quantised int8 copy of ``src`` (QDQ, per-channel weights) calibrated on ``calibration_batches``."""
    from onnxruntime.quantization import (
        CalibrationDataReader,
        CalibrationMethod,
        QuantFormat,
        QuantType,
        quantize_static,
    )

    class Batches(CalibrationDataReader):
        def __init__(self, feeds: list[dict]) -> None:
            self.feeds = iter(feeds)

        def get_next(self) -> dict | None:
            return next(self.feeds, None)

    model = onnx.load(str(src))
    names = {i.name for i in model.graph.input}
    feeds = [{k: v for k, v in b.items() if k in names} for b in calibration_batches(s)]
    act = {"int8": QuantType.QInt8, "uint8": QuantType.QUInt8}[activation]
    quantize_static(
        str(src), str(dst), Batches(feeds), quant_format=QuantFormat.QDQ, per_channel=True,
        activation_type=act, weight_type=QuantType.QInt8, calibrate_method=CalibrationMethod.MinMax,
        nodes_to_exclude=int8_float_nodes(model, float_modules),
    )


def reduced_precision_model(src: str | Path, dst: str | Path, precision: str, s: int = 2) -> None:
    """Write an fp16 (weights and activations, fp32 I/O kept) or int8 (static, ``int8_static_model``) copy.

    ``s`` is the network's image scale (the int8 calibration batches' imagery size).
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


def reduced_precision_error(
    fp32_path: str | Path, variant_path: str | Path, s: int, h: int, w: int, seed: int = 2
) -> float:
    """Max |variant - fp32| on traversability for one random h x w batch under onnxruntime."""
    image, lidar, start, goal = (t.numpy() for t in example_inputs(h, w, s, seed=seed))
    ref = ModelSession(fp32_path).run(image, lidar, start, goal)["traversability"]
    # The variant's metadata is written after this measurement: check it as a raw session.
    import onnxruntime as ort

    from lightning_trav.runtime.session import session_options

    sess = ort.InferenceSession(str(variant_path), sess_options=session_options(), providers=["CPUExecutionProvider"])
    names = [i.name for i in sess.get_inputs()]
    feeds = dict(zip(("image", "lidar", "start", "goal"), (image, lidar, start, goal)))
    out = sess.run(["traversability"], {k: v for k, v in feeds.items() if k in names})[0]
    return float(np.abs(out.astype(np.float32) - ref).max())
