"""Checkpoint -> ONNX: the inference graph with named inputs/outputs, dynamic H/W, metadata, checks.

Exporter choice: ``dynamo=True`` (torch.export + onnxscript) by default. It is the exporter torch
maintains (the TorchScript one, ``dynamo=False``, is deprecated since torch 2.9), it expresses the
imagery/LiDAR size coupling exactly (``image H = image_scale * lidar H`` as derived dims, which
the TorchScript tracer cannot state), and its graph is verified by torch.export's guards instead
of by tracing one example. Its cost is export time (~10-20 s for the small CNN on 2 cores, once
per model). ``exporter="torchscript"`` stays available as a fallback for a graph dynamo rejects.

Shapes: H and W are dynamic (multiples of ``net.size_multiple``) unless ``net.fixed_tile`` is
set — DINOv3's rotary position embedding computes its tables from the patch grid, which exports
as shape-dependent ``If``/``Tile`` subgraphs that break with dynamic sizes (reported on TensorRT
and lightly-train issue threads), so that encoder is exported at one tile and
``lightning_trav.inference.tiled_predict`` covers any area with it.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import onnx
import torch
from lightning_trav_export.onnx_validate import (
    example_inputs,
    net_lidar_channels,
    parity_check,
    reduced_precision_error,
    reduced_precision_model,
    scene_errors,
)
from torch import nn

import lightning_trav
from lightning_trav import InputError
from lightning_trav.geo.raster_io import atomic_path
from lightning_trav.inference import round_up
from lightning_trav.runtime.calibration import CHECKPOINT_KEY as CALIBRATION_KEY
from lightning_trav.runtime.calibration import Calibration
from lightning_trav.runtime.constraints import Constraints
from lightning_trav.runtime.metadata import INPUT_NAMES, OUTPUT_NAMES, ModelMeta, config_hash

DEFAULT_OPSET = 18
# LiDAR cells: the largest tile deploy runs a dynamic model at (tiles are balanced: 748 at 4096 cells).
# Was 256: with the 64-cell overlap a 4096^2 area then computed 1.8x its cells; 768 computes 1.2x, at
# ~1.4 GB peak RSS for the default network in fp32 (benchmarks/bench_deploy.py).
DEFAULT_TILE = 768
# max |ONNX - torch| on traversability, CPU. Measured worst 2.8e-5 at the export's own check shape (80x104,
# trained-like small CNN; torch at AVX-512 / AVX2 / no vector ISA, onnxruntime on AVX-512-VNNI, qemu Haswell
# and Nehalem; benchmarks/bench_numerics_isa.py, 2026-12-20): 3.6x margin.
PARITY_ATOL = 1e-4


class ExportError(RuntimeError):
    """The exported graph failed a check (checker, parity); nothing was written."""


class InferenceGraph(nn.Module):
    """TravNet with positional inputs and a tuple output, the form the exporters take."""

    def __init__(self, net: nn.Module) -> None:
        super().__init__()
        self.net = net

    def forward(self, image: torch.Tensor, lidar: torch.Tensor, start: torch.Tensor, goal: torch.Tensor):
        out = self.net(image, lidar, start, goal)
        return out["traversability"], out["path_logits"]


@dataclass
class ExportResult:
    """What an export wrote and measured."""

    path: Path
    meta: ModelMeta
    parity_max_abs_diff: float
    parity_path_logits_max_abs_diff: float
    parity_shape: tuple[int, int]
    variant_path: Path | None = None
    variant_max_abs_diff: float | None = None


def size_multiple(net: nn.Module) -> int:
    """H, W multiple the network needs (its fusion stride and patch constraints)."""
    return int(getattr(net, "size_multiple", None) or 16)


def _dynamic_spec(m: int, s: int, max_cells: int = 16384) -> dict:
    hq = torch.export.Dim("h_blocks", min=1, max=max_cells // m)
    wq = torch.export.Dim("w_blocks", min=1, max=max_cells // m)
    grid = {2: m * hq, 3: m * wq}
    return {"image": {2: s * m * hq, 3: s * m * wq}, "lidar": grid, "start": grid, "goal": grid}


def _dynamic_axes() -> dict:
    grid = {2: "H", 3: "W"}
    return {"image": {2: "Hi", 3: "Wi"}, "lidar": grid, "start": grid, "goal": grid,
            "traversability": grid, "path_logits": grid}


def torch_to_onnx(net: nn.Module, path: Path, *, tile: int, dynamic: bool, opset: int, exporter: str) -> None:
    """Run the chosen exporter on ``net`` (eval mode) at a ``tile`` x ``tile`` example into ``path``."""
    graph = InferenceGraph(net).eval()
    s = int(net.image_scale)
    args = example_inputs(tile, tile, s, channels=len(net_lidar_channels(net)))
    kw = {"input_names": list(INPUT_NAMES), "output_names": list(OUTPUT_NAMES), "opset_version": opset}
    with torch.no_grad(), warnings.catch_warnings():
        warnings.simplefilter("ignore")  # exporter deprecation / constant-folding chatter
        if exporter == "dynamo":
            spec = _dynamic_spec(size_multiple(net), s) if dynamic else None
            prog = torch.onnx.export(graph, args, dynamo=True, dynamic_shapes=spec, verbose=False, **kw)
            prog.save(str(path), external_data=False)
        elif exporter == "torchscript":
            torch.onnx.export(graph, args, str(path), dynamo=False, dynamic_axes=_dynamic_axes() if dynamic else None,
                              do_constant_folding=True, **kw)
        else:
            raise ValueError(f"exporter must be 'dynamo' or 'torchscript', got {exporter!r}")


def find_g_res(hparams: dict) -> float | None:
    """The training LiDAR cell size when the hparams record one (any nested ``g_res`` key)."""
    stack = [hparams]
    while stack:
        d = stack.pop()
        if isinstance(d, dict):
            for k, v in d.items():
                if str(k).lower() == "g_res" and isinstance(v, (int, float)) and v > 0:
                    return float(v)
                stack.append(v)
        elif isinstance(d, (list, tuple)):
            stack.extend(d)
    return None


RES_TOLERANCE = 0.01  # relative: a flag and the checkpoint agree on a cell size within 1 %


def grid_from_checkpoint(grid: dict | None, net: nn.Module, g_res_flag: float | None, source: str) -> dict:
    """``{"g_res", "img_res"}`` to record: the checkpoint's ``grid`` (what training saw), else the flag.

    A flag that contradicts the checkpoint, or a recorded imagery scale other than the
    network's, is an InputError naming ``source``: the robot would check scenes against it.
    """
    grid = dict(grid or {})
    g_res = grid.get("g_res")
    if g_res is not None:
        if not (isinstance(g_res, (int, float)) and g_res > 0):
            raise InputError(f"{source}: checkpoint grid g_res {g_res!r} is not a positive number")
        if g_res_flag is not None and abs(g_res_flag - g_res) > RES_TOLERANCE * g_res:
            raise InputError(f"{source}: --g-res {g_res_flag:g} contradicts the checkpoint's g_res {g_res:g} m")
    scale = grid.get("image_scale")
    if scale is not None and int(scale) != int(net.image_scale):
        raise InputError(f"{source}: checkpoint grid image_scale {scale} differs from the network's {net.image_scale}")
    img_res = grid.get("img_res")
    rng = grid.get("g_res_range")
    ok_rng = isinstance(rng, (list, tuple)) and len(rng) == 2 and all(isinstance(v, (int, float)) and v > 0
                                                                     for v in rng)
    return {"g_res": float(g_res) if g_res is not None else g_res_flag,
            "img_res": float(img_res) if isinstance(img_res, (int, float)) and img_res > 0 else None,
            "g_res_range": [float(rng[0]), float(rng[1])] if ok_rng else None}


def build_meta(net: nn.Module, hparams: dict, *, tile: int, dynamic: bool, opset: int, exporter: str,
               g_res: float | None, img_res: float | None = None,
               g_res_range: list[float] | None = None, calibration: dict | None = None) -> ModelMeta:
    """The metadata of an export of ``net``.

    The hard constraints are the hparams' ``constraints`` (the defaults for a model trained
    before they were recorded); ``calibration`` is the checkpoint's T-to-cost calibration
    (``checkpoint["calibration"]``, written by ``lightning-trav calibrate``; None: none).
    """
    cfg = _jsonable(hparams)
    constraints = Constraints.from_dict(hparams.get("constraints") or None, "checkpoint hparams constraints")
    cal = Calibration.from_dict(calibration, "checkpoint calibration")
    return ModelMeta(
        lidar_channels=list(net_lidar_channels(net)),
        image_mean=[float(v) for v in net.image_mean.flatten()],
        image_std=[float(v) for v in net.image_std.flatten()],
        image_scale=int(net.image_scale), g_res=g_res if g_res is not None else find_g_res(hparams),
        tile=int(tile), fixed_tile=not dynamic, multiple=size_multiple(net), opset=int(opset), exporter=exporter,
        training_config_hash=config_hash(cfg), training_config=cfg, version=lightning_trav.__version__,
        img_res=img_res, g_res_range=g_res_range, constraints=constraints.to_dict(), calibration=cal.to_dict(),
    )


def _jsonable(d):
    if isinstance(d, dict):
        return {str(k): _jsonable(v) for k, v in d.items()}
    if isinstance(d, (list, tuple)):
        return [_jsonable(v) for v in d]
    if isinstance(d, (str, int, float, bool)) or d is None:
        return d
    return str(d)


def set_metadata(model: onnx.ModelProto, meta: ModelMeta) -> None:
    """Replace the model's metadata_props with ``meta`` and record the producer."""
    del model.metadata_props[:]
    onnx.helper.set_model_props(model, meta.to_props())
    model.producer_name = "lightning_trav"
    model.producer_version = lightning_trav.__version__
    model.doc_string = (
        "lightning_trav traversability network: image (1,3,H*s,W*s) RGB in [0,1], lidar (1,C,H,W) "
        "-> traversability, path_logits"
    )


def graph_opset(model: onnx.ModelProto) -> int | None:
    """The default-domain (``ai.onnx``) opset the model's ``opset_import`` declares."""
    return next((int(o.version) for o in model.opset_import if o.domain in ("", "ai.onnx")), None)


def check_opset(model: onnx.ModelProto, opset: int, exporter: str, out: Path) -> None:
    """InputError unless the exporter wrote the requested opset (the dynamo exporter falls back to its lowest)."""
    actual = graph_opset(model)
    if actual != int(opset):
        hint = " or --exporter torchscript" if exporter == "dynamo" else ""
        raise InputError(f"{out}: the {exporter} exporter cannot write opset {opset} for this network (it wrote "
                         f"opset {actual}); use --opset {actual}{hint}")


def export_network(
    net: nn.Module,
    out: str | Path,
    hparams: dict | None = None,
    *,
    opset: int = DEFAULT_OPSET,
    tile: int | None = None,
    exporter: str = "dynamo",
    g_res: float | None = None,
    img_res: float | None = None,
    g_res_range: list[float] | None = None,
    calibration: dict | None = None,
    precision: str | None = None,
    variant_max_error: float | None = None,
    check_scenes: str | Path | None = None,
    parity_atol: float = PARITY_ATOL,
    log=print,
    stage=lambda text: None,
) -> ExportResult:
    """Export ``net`` to ``out`` atomically: checker, metadata, CPU parity vs torch (<= parity_atol).

    ``stage(text)`` is called as each step starts (graph export, checker, parity, variant): the
    CLI's progress lines, since the whole export can take a minute.
    """
    net = net.eval()
    out = Path(out)
    m = size_multiple(net)
    fixed = getattr(net, "fixed_tile", None)
    dynamic = not fixed
    if fixed:
        if tile is not None and int(tile) != int(fixed):
            raise InputError(
                f"--tile {tile}: the encoder needs fixed {fixed}x{fixed} tiles (RoPE); omit --tile or pass {fixed}"
            )
        tile = int(fixed)
    else:
        tile = round_up(int(tile or DEFAULT_TILE), m)
    ex_tile = tile if fixed else min(tile, round_up(64, m))  # dynamic: small example, any size at runtime
    meta = build_meta(net, hparams or {}, tile=tile, dynamic=dynamic, opset=opset, exporter=exporter, g_res=g_res,
                      img_res=img_res, g_res_range=g_res_range, calibration=calibration)
    with atomic_path(out) as tmp:
        stage(f"tracing and exporting the graph ({exporter}, opset {opset}, "
              f"{'dynamic H/W' if dynamic else 'fixed tile'}) ...")
        torch_to_onnx(net, tmp, tile=ex_tile, dynamic=dynamic, opset=opset, exporter=exporter)
        stage("checking the graph (onnx.checker, full check) ...")
        model = onnx.load(str(tmp))
        check_opset(model, opset, exporter, out)
        set_metadata(model, meta)
        try:
            onnx.checker.check_model(model, full_check=True)
        except onnx.checker.ValidationError as exc:
            raise ExportError(f"{out}: onnx.checker rejected the graph: {str(exc).splitlines()[0]}") from None
        onnx.save(model, str(tmp))
        # Parity at a shape the exporter never saw (non-square, larger) when shapes are dynamic.
        ph, pw = (tile, tile) if fixed else (ex_tile + 2 * m * max(1, 8 // m), ex_tile + 5 * m * max(1, 8 // m))
        stage(f"parity vs torch on the CPU at {ph}x{pw} ...")
        d_t, d_p = parity_check(net, tmp, ph, pw)
        log(f"parity vs torch (CPU) at {ph}x{pw}: traversability max|diff| {d_t:.2e} (limit {parity_atol:.0e}), "
            f"path_logits {d_p:.2e}")
        if not d_t <= parity_atol:
            raise ExportError(f"{out}: ONNX differs from torch by {d_t:.3g} > {parity_atol:g} on traversability")
        meta.parity_max_abs_diff = float(d_t)
        set_metadata(model, meta)
        onnx.save(model, str(tmp))
    result = ExportResult(out, meta, float(d_t), float(d_p), (ph, pw))
    if precision in ("fp16", "int8"):
        limit = variant_max_error if variant_max_error is not None else VARIANT_MAX_ERROR[precision]
        stage(f"writing the {precision} variant and its error vs fp32 ...")
        result.variant_path, result.variant_max_abs_diff = write_reduced_precision(
            out, model, meta, precision, (ph, pw), log, max_error=limit, check_scenes=check_scenes
        )
    return result


# The largest max|T difference| vs fp32 a reduced-precision copy may have to be written: a robot is
# only offered a variant that plans on nearly the same map. fp16 measures 0.013 on every ISA
# (benchmarks/bench_numerics_isa.py); static int8 0.038 on a TravNet trained 30 steps, while some
# networks do not quantise (the tests' trained-like net: 0.56 on AVX-512-VNNI, 0.87 on AVX2): those
# are refused rather than written.
VARIANT_MAX_ERROR = {"fp16": 0.05, "int8": 0.1}


def write_reduced_precision(out: Path, model: onnx.ModelProto, meta: ModelMeta, precision: str,
                            shape: tuple[int, int], log=print, *, max_error: float,
                            check_scenes: str | Path | None = None) -> tuple[Path, float]:
    """``<out stem>.<precision>.onnx`` beside the fp32 model; its max error vs fp32 is measured and stored.

    The error is the worse of the two example batches (``reduced_precision_error``) and, with
    ``check_scenes``, of onboard's inference on those prepared scenes (``scene_errors``).
    ExportError (and no variant file; the fp32 model stays) when that error exceeds ``max_error``.
    """
    path = out.with_name(f"{out.stem}.{precision}{out.suffix}")
    with atomic_path(path) as tmp:
        reduced_precision_model(out, tmp, precision, meta.image_scale)
        err = reduced_precision_error(out, tmp, meta.image_scale, *shape)
        where = f"at {shape[0]}x{shape[1]}"
        red = onnx.load(str(tmp))
        vmeta = ModelMeta(**meta.__dict__)
        vmeta.precision = precision
        if check_scenes is not None:
            set_metadata(red, vmeta)  # the scenes' check opens it as a ModelSession, which needs it
            onnx.save(red, str(tmp))
            per = scene_errors(out, tmp, check_scenes)
            worst = max(e[1] for e in per)
            log(f"{precision} variant on {len(per)} scene(s) of {check_scenes}: traversability max|diff| vs fp32 "
                f"{worst:.2e}, mean {float(np.mean([e[2] for e in per])):.2e}")
            if worst > err:
                err, where = worst, f"on the scenes of {check_scenes}"
        if not err <= max_error:
            raise ExportError(f"{path}: the {precision} copy's traversability differs from fp32 by up to {err:.3f} "
                              f"> {max_error:g} {where}: this network does not quantise well enough "
                              f"to offer; not written ({out.name} is; use it, or --fp16)")
        vmeta.reduced_precision_max_abs_diff = float(err)
        set_metadata(red, vmeta)
        onnx.checker.check_model(red, full_check=True)
        onnx.save(red, str(tmp))
    log(f"{precision} variant {path.name}: traversability max|diff| vs fp32 {err:.2e} {where}")
    return path, float(err)


def export_checkpoint(ckpt: str | Path, out: str | Path, *, trusted: bool = False, g_res: float | None = None,
                      **kw) -> ExportResult:
    """Rebuild the network of a TravTask checkpoint and export it (see ``export_network``).

    The cell size and imagery resolution come from the checkpoint's ``grid`` record (what
    training saw); ``g_res`` (the ``--g-res`` flag) is for a checkpoint without one. The
    checkpoint's T-to-cost calibration, if any, goes into the metadata as it is.
    """
    from lightning_trav.models.network import _load_checkpoint, network_from_checkpoint

    raw = _load_checkpoint(Path(ckpt), trusted)  # read once: the grid and calibration are not in the hparams
    net, hparams = network_from_checkpoint(ckpt, trusted=trusted, loaded=raw)
    grid = grid_from_checkpoint(raw.get("grid") if isinstance(raw, dict) else None, net, g_res, str(ckpt))
    cal = raw.get(CALIBRATION_KEY) if isinstance(raw, dict) else None  # written by `lightning-trav calibrate`
    return export_network(net, out, hparams, g_res=grid["g_res"], img_res=grid["img_res"],
                          g_res_range=grid["g_res_range"], calibration=cal, **kw)


__all__ = ["DEFAULT_OPSET", "ExportError", "ExportResult", "export_checkpoint", "export_network"]
