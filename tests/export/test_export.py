"""ONNX export: checker, named I/O, dynamic shapes, metadata, CPU parity, reduced precision, bad input."""

from __future__ import annotations

from collections import Counter

import numpy as np
import onnx
import pytest
import torch
from lightning_trav_export.__main__ import cli
from lightning_trav_export.onnx_export import example_inputs, export_checkpoint
from lightning_trav_export.onnx_validate import (
    GATE_RANGES,
    gate_inputs,
    parity_check,
    raw_input_convs,
    reduced_precision_error,
    reduced_precision_model,
)

from lightning_trav import InputError
from lightning_trav.data.channels import LIDAR_CHANNELS
from lightning_trav.inference import tiled_predict
from lightning_trav.models.network import network_from_checkpoint
from lightning_trav.runtime.constraints import Constraints
from lightning_trav.runtime.metadata import INPUT_NAMES, OUTPUT_NAMES, ModelMeta, config_hash
from lightning_trav.runtime.session import ModelSession

# Bounds of the reduced-precision variants vs the fp32 ONNX, as fractions of T's range, from
# benchmarks/bench_numerics_isa.py (2026-12-20; worst of AVX-512-VNNI native, torch capped at AVX2 and
# at no vector ISA, qemu Haswell = AVX2 without VNNI, qemu Nehalem = SSE4.2; 1 and 4 threads):
#   fp16: max 0.0134, mean 0.00085 on every setting                     -> 0.02, 2e-3
#   int8 (static QDQ): max 0.559 / mean 0.028 native and Nehalem, 0.865 / 0.074 on Haswell (u8 x s8
#   int16 sums saturate without VNNI on this net's wide activations)  -> mean 0.1. The max is what
#   export's gate (VARIANT_MAX_ERROR["int8"] = 0.1, absolute) judges: this net quantises badly on every
#   ISA (>= 0.28 absolute), so `export --int8` refuses it, and the round trip below lifts the gate.
FP16_MAX, FP16_MEAN = 0.02, 2e-3
INT8_MEAN = 0.1


def _torch_vs_onnx(net, sess: ModelSession, h: int, w: int, seed: int) -> tuple[float, float]:
    image, lidar, start, goal = example_inputs(h, w, int(net.image_scale), seed=seed)
    with torch.no_grad():
        ref = net(image, lidar, start, goal)
    out = sess.run(image.numpy(), lidar.numpy(), start.numpy(), goal.numpy())
    return (float(np.abs(out["traversability"] - ref["traversability"].numpy()).max()),
            float(np.abs(out["path_logits"] - ref["path_logits"].numpy()).max()))


def _variant_errors(fp32, variant, h: int, w: int, seed: int, physical: bool = False) -> tuple[float, float, float]:
    """(max, mean) |variant - fp32| on traversability and the fp32 map's range, one example batch.

    ``physical``: the gate's second batch (LiDAR channels in metres and radians) instead.
    """
    import onnxruntime as ort

    from lightning_trav.runtime.session import session_options

    batch = gate_inputs(h, w, 2, seed, list(LIDAR_CHANNELS)) if physical else example_inputs(h, w, 2, seed=seed)
    image, lidar, start, goal = (np.asarray(t) for t in batch)
    ref = ModelSession(fp32).run(image, lidar, start, goal)["traversability"]
    sess = ort.InferenceSession(str(variant), sess_options=session_options(), providers=["CPUExecutionProvider"])
    out = sess.run(["traversability"], {"image": image, "lidar": lidar, "start": start, "goal": goal})[0]
    err = np.abs(out.astype(np.float32) - ref)
    return float(err.max()), float(err.mean()), float(np.ptp(ref))


class _ImageFedAs(torch.nn.Module):
    """The network fed transformed imagery: what an export with an imagery bug computes."""

    def __init__(self, net, how) -> None:
        super().__init__()
        self.net, self.how = net, how
        self.image_scale = net.image_scale

    def forward(self, image, lidar, start=None, goal=None):
        return self.net(self.how(image), lidar, start, goal)


def test_checker_names_and_dynamic_axes(small_onnx) -> None:
    model = onnx.load(str(small_onnx))
    onnx.checker.check_model(model, full_check=True)
    assert [i.name for i in model.graph.input] == list(INPUT_NAMES)
    assert [o.name for o in model.graph.output] == list(OUTPUT_NAMES)
    assert any(op.domain in ("", "ai.onnx") and op.version == 18 for op in model.opset_import)
    lidar = next(i for i in model.graph.input if i.name == "lidar")
    dims = lidar.type.tensor_type.shape.dim
    assert dims[1].dim_value == len(LIDAR_CHANNELS)
    assert dims[2].dim_param and dims[3].dim_param  # symbolic H, W


def test_parity_at_shapes_other_than_export(small_ckpt, small_onnx) -> None:
    net, _ = network_from_checkpoint(small_ckpt)
    sess = ModelSession(small_onnx)
    assert sess.meta.parity_max_abs_diff is not None and sess.meta.parity_max_abs_diff <= 1e-4
    # Measured (benchmarks/bench_numerics_isa.py, 2026-12-20, any torch ISA setting vs onnxruntime on
    # AVX-512-VNNI / qemu Haswell / qemu Nehalem): T max 1.9e-5, path_logits max 9.0e-5 at these shapes.
    for (h, w), seed in (((48, 112), 3), ((136, 72), 4)):  # export example was 64x64
        d_t, d_p = _torch_vs_onnx(net, sess, h, w, seed)
        assert d_t <= 1e-4, (h, w, d_t)
        assert d_p <= 1e-3, (h, w, d_p)
    # ... on a map worth comparing: T spans most of [0, 1] and the exported graph uses its imagery
    image, lidar, start, goal = (t.numpy() for t in example_inputs(48, 112, 2, seed=3))
    t = sess.run(image, lidar, start, goal)["traversability"]
    assert np.ptp(t) > 0.5 and t.std() > 0.1
    for other in (image[:, ::-1].copy(), np.zeros_like(image)):  # BGR, no imagery
        assert np.abs(sess.run(other, lidar, start, goal)["traversability"] - t).mean() > 0.02


def test_parity_check_sees_imagery_bugs(small_ckpt, small_onnx) -> None:
    # The export's own parity check must fail an ONNX that computes T from BGR or from no imagery:
    # here the (correct) ONNX against torch fed that way, which differs the same way.
    net, _ = network_from_checkpoint(small_ckpt)
    for how in (lambda im: im.flip(1), torch.zeros_like, lambda im: im.flip(2)):
        d_t, _ = parity_check(_ImageFedAs(net, how), small_onnx, 48, 64)
        assert d_t > 0.05, d_t
    assert parity_check(_ImageFedAs(net, lambda im: im), small_onnx, 48, 64)[0] <= 1e-4


def test_metadata_round_trip(small_ckpt, small_onnx) -> None:
    net, hparams = network_from_checkpoint(small_ckpt)
    m = ModelSession(small_onnx).meta
    assert m.lidar_channels == list(LIDAR_CHANNELS)
    assert np.allclose(m.image_mean, net.image_mean.flatten().numpy())
    assert np.allclose(m.image_std, net.image_std.flatten().numpy())
    assert (m.image_scale, m.tile, m.fixed_tile, m.opset, m.g_res) == (2, 64, False, 18, 1.0)
    assert m.multiple == net.size_multiple
    assert m.exporter == "dynamo" and m.precision == "fp32"
    assert m.training_config_hash == config_hash(m.training_config)
    assert m.training_config["network"] == hparams["network"]
    assert ModelMeta.from_props(m.to_props()) == m
    with pytest.raises(ValueError, match="tile"):
        props = m.to_props()
        del props["tile"]
        ModelMeta.from_props(props)


def test_fp16_variant(small_onnx) -> None:
    # Bounds relative to T's range on the batch: a flat or constant map cannot pass them.
    # Measured: see FP16_MAX (48x64 seed 2, the bench's batch).
    half = small_onnx.with_name("model.fp16.onnx")
    m = ModelSession(half).meta
    assert m.precision == "fp16" and m.reduced_precision_max_abs_diff is not None
    e_max, e_mean, rng = _variant_errors(small_onnx, half, 48, 64, seed=2)
    assert rng > 0.5
    assert 0 < m.reduced_precision_max_abs_diff < FP16_MAX * rng
    assert 0 < e_max < FP16_MAX * rng and e_mean < FP16_MEAN * rng


def test_int8_variant(small_onnx, tmp_path) -> None:
    """The int8 copy: static (calibrated) QDQ with per-channel int8 weights; its error vs fp32 is bounded."""
    q = tmp_path / "model.int8.onnx"
    reduced_precision_model(small_onnx, q, "int8")
    model = onnx.load(str(q))
    onnx.checker.check_model(model, full_check=True)
    ops = Counter(n.op_type for n in model.graph.node)
    assert ops["DynamicQuantizeLinear"] == 0 and ops["ConvInteger"] == 0  # no activation ranges measured per call
    assert ops["QuantizeLinear"] > 10 and ops["DequantizeLinear"] > ops["QuantizeLinear"]  # activations and weights
    init, dq = {t.name: t for t in model.graph.initializer}, {n.output[0]: n for n in model.graph.node
                                                             if n.op_type == "DequantizeLinear"}
    conv_w = [init[dq[n.input[1]].input[1]] for n in model.graph.node if n.op_type == "Conv" and n.input[1] in dq]
    # every Conv runs on int8 weights, one scale per output channel, but the LiDAR stem: its input mixes
    # heights in metres with 0-1 masks, which one uint8 scale cannot hold (export/onnx_validate.py)
    stem = raw_input_convs(onnx.load(str(small_onnx)), "lidar")
    assert len(stem) == 1 and len(conv_w) == ops["Conv"] - 1
    float_convs = [n for n in model.graph.node if n.op_type == "Conv" and n.input[1] not in dq]
    assert [n.input[0] for n in float_convs] == [n.input[0] for n in onnx.load(str(small_onnx)).graph.node
                                                 if n.name in stem]
    # only Conv is quantised: no other op reads an int8 tensor of the graph's weights (the prior's arithmetic
    # on slopes and heights stays float; Q/DQ pairs elsewhere only round a Conv's own input or output)
    weight_dq = {n.output[0] for n in model.graph.node if n.op_type == "DequantizeLinear" and n.input[0] in init}
    assert {n.op_type for n in model.graph.node if weight_dq & set(n.input)} == {"Conv"}
    assert all(len(t.dims) == 1 for t in conv_w) and sum(t.dims[0] > 1 for t in conv_w) >= len(conv_w) - 2
    # uint8 activations (onnxruntime's fast x86 kernels are u8 x s8) and 7-bit weights, so that the int16
    # pair sums of non-VNNI kernels cannot saturate (2 x 255 x 64 < 32767): the same integers on any x86-64
    zp = {t.name: t for t in model.graph.initializer}
    act_zp = [zp[n.input[2]] for n in model.graph.node if n.op_type == "QuantizeLinear" and len(n.input) > 2]
    assert act_zp and all(t.data_type == onnx.TensorProto.UINT8 for t in act_zp)
    weights = [onnx.numpy_helper.to_array(init[dq[n.input[1]].input[0]]) for n in model.graph.node
               if n.op_type == "Conv" and n.input[1] in dq]
    assert all(w.dtype == np.int8 and int(np.abs(w.astype(np.int16)).max()) <= 64 for w in weights)
    err = reduced_precision_error(small_onnx, q, 2, 48, 64)
    e_max, e_mean, rng = _variant_errors(small_onnx, q, 48, 64, seed=2)
    p_max = _variant_errors(small_onnx, q, 48, 64, seed=2, physical=True)[0]
    assert err == pytest.approx(max(e_max, p_max))  # the gate judges the worse of the two batches
    # Measured: see INT8_MEAN (48x64 seed 2, the bench's batch). This trained-like net is int8's worst case (a
    # TravNet trained 30 steps: 0.038 / 0.0036 on AVX-512 and Haswell alike); a broken export's mean is ~0.25.
    assert rng > 0.5
    assert 0 < e_max and e_mean < INT8_MEAN * rng


def test_the_gate_batch_holds_lidar_channels_in_their_units() -> None:
    # heights in metres and slopes in radians beside 0-1 masks: what the stem's input scale must hold
    names = list(LIDAR_CHANNELS)
    _, lidar, _, _ = gate_inputs(48, 64, 2, 2, names)
    _, unit, _, _ = (t.numpy() for t in example_inputs(48, 64, 2, seed=2))
    for j, name in enumerate(names):
        lo, hi = GATE_RANGES.get(name, (0.0, 1.0))
        assert lo <= lidar[0, j].min() and lidar[0, j].max() <= hi
        assert np.allclose(lidar[0, j], lo + (hi - lo) * unit[0, j], atol=1e-5)
    assert lidar[0, names.index("height")].min() < -20 and lidar[0, names.index("height")].max() > 20


def test_int8_export_loads_with_the_fp32_metadata(small_ckpt, tmp_path) -> None:
    out = tmp_path / "m.onnx"
    assert cli(["--ckpt", str(small_ckpt), "--out", str(out), "--tile", "64", "--g-res", "1.0", "--int8",
                "--max-variant-error", "1"]) == 0
    fp32, q = ModelSession(out).meta, ModelSession(out.with_name("m.int8.onnx")).meta
    assert q.precision == "int8" and 0 < q.reduced_precision_max_abs_diff <= 1
    same = {k: v for k, v in fp32.__dict__.items() if k not in ("precision", "reduced_precision_max_abs_diff")}
    assert {k: q.__dict__[k] for k in same} == same
    image, lidar, _, _ = (t.numpy() for t in example_inputs(48, 64, 2, seed=2))
    assert ModelSession(out.with_name("m.int8.onnx")).traversability(image, lidar).shape == (1, 1, 48, 64)


def test_an_int8_copy_worse_than_the_gate_is_refused(small_ckpt, tmp_path, capsys) -> None:
    """A network that does not quantise is not offered as int8: one line, no int8 file, the fp32 model kept."""
    out = tmp_path / "m.onnx"
    assert cli(["--ckpt", str(small_ckpt), "--out", str(out), "--tile", "64", "--g-res", "1.0", "--int8"]) != 0
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.startswith("error:")]
    assert len(err) == 1 and "m.int8.onnx" in err[0] and "> 0.1" in err[0] and "not written" in err[0]
    assert out.is_file() and not out.with_name("m.int8.onnx").exists()
    assert not [p for p in tmp_path.iterdir() if p.name not in ("m.onnx",)]  # no temporary left


def test_dinov3_fixed_tile_export(dino_ckpt, tmp_path) -> None:
    out = tmp_path / "dino.onnx"
    res = export_checkpoint(dino_ckpt, out, log=lambda *_: None)
    assert res.meta.fixed_tile and res.meta.tile == 32 and res.parity_max_abs_diff <= 1e-4
    model = onnx.load(str(out))
    onnx.checker.check_model(model, full_check=True)
    dims = next(i for i in model.graph.input if i.name == "lidar").type.tensor_type.shape.dim
    assert [d.dim_value for d in dims] == [1, len(LIDAR_CHANNELS), 32, 32]
    net, _ = network_from_checkpoint(dino_ckpt)
    sess = ModelSession(out)
    assert _torch_vs_onnx(net, sess, 32, 32, seed=5)[0] <= 1e-4
    image, lidar, _, _ = (t.numpy() for t in example_inputs(32, 32, 2, seed=5))
    t = sess.traversability(image, lidar)
    assert np.ptp(t) > 0.5 and np.abs(sess.traversability(image[:, ::-1].copy(), lidar) - t).mean() > 0.02
    with pytest.raises(InputError, match="32x32"):
        sess.run(np.zeros((1, 3, 128, 128), np.float32), np.zeros((1, 8, 64, 64), np.float32))
    # Tiling does the rest: any area through the fixed tile, same stitched map as with torch.
    rng = np.random.default_rng(0)
    image, lidar = rng.random((3, 2 * 70, 2 * 45), dtype=np.float32), rng.random((8, 70, 45), dtype=np.float32)

    def torch_run(i, lid):
        with torch.no_grad():
            return net(torch.from_numpy(i), torch.from_numpy(lid))["traversability"].numpy()

    kw = {"image_scale": 2, "tile": 32, "overlap": 8, "fixed_tile": True, "multiple": res.meta.multiple}
    a = tiled_predict(sess.traversability, image, lidar, **kw)
    b = tiled_predict(torch_run, image, lidar, **kw)
    assert a.shape == (70, 45) and np.abs(a - b).max() <= 1e-4 and np.ptp(a) > 0.3
    assert cli(["--ckpt", str(dino_ckpt), "--out", str(tmp_path / "bad.onnx"), "--tile", "64"]) == 2
    assert not (tmp_path / "bad.onnx").exists()


def _file_opset(path) -> int:
    return next(o.version for o in onnx.load(str(path)).opset_import if o.domain in ("", "ai.onnx"))


def test_recorded_opset_is_the_files(small_ckpt, small_onnx, tmp_path, capsys) -> None:
    assert ModelSession(small_onnx).meta.opset == _file_opset(small_onnx) == 18
    # the dynamo exporter cannot go below 18 here: refused (before: opset 18 written, 13 recorded)
    out = tmp_path / "m13.onnx"
    capsys.readouterr()
    assert cli(["--ckpt", str(small_ckpt), "--out", str(out), "--tile", "64", "--g-res", "1", "--opset", "13"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1] == (f"error: {out}: the dynamo exporter cannot write opset 13 for this network (it wrote opset "
                       f"18); use --opset 18 or --exporter torchscript"), err
    assert not out.exists() and not list(tmp_path.glob(".m13.onnx*"))
    # the TorchScript exporter writes opset 13 itself
    assert cli(["--ckpt", str(small_ckpt), "--out", str(out), "--tile", "64", "--g-res", "1", "--opset", "13",
                "--exporter", "torchscript"]) == 0
    assert ModelSession(out).meta.opset == _file_opset(out) == 13


def test_bad_checkpoints_exit_2_without_output(tmp_path, capsys) -> None:
    out = tmp_path / "m.onnx"
    assert cli(["--ckpt", str(tmp_path / "missing.ckpt"), "--out", str(out)]) == 2
    assert "not found" in capsys.readouterr().err
    bad = tmp_path / "corrupt.ckpt"
    bad.write_bytes(b"\x80\x04not a checkpoint" * 10)
    assert cli(["--ckpt", str(bad), "--out", str(out)]) == 2
    assert capsys.readouterr().err.startswith("error: ")
    assert not out.exists() and not list(tmp_path.glob(".m.onnx*"))


def test_grid_and_constraints_round_trip_from_the_checkpoint(small_ckpt, tmp_path, capsys) -> None:
    """``checkpoint["grid"]`` and the hparams' ``constraints`` (training's records) reach the metadata.

    A ``--g-res`` that contradicts the checkpoint fails before anything is written.
    """
    ckpt = torch.load(small_ckpt, map_location="cpu", weights_only=True)
    ckpt["grid"] = {"g_res": 1.25, "img_res": 0.625, "image_scale": 2}
    ckpt["hyper_parameters"]["constraints"] = {"max_step_m": 0.8, "no_lidar": "unknown"}
    path = tmp_path / "grid.ckpt"
    torch.save(ckpt, path)
    out = tmp_path / "grid.onnx"
    assert (
        cli(["--ckpt", str(path), "--out", str(out), "--tile", "64", "--g-res", "1.25", "--exporter", "torchscript"])
        == 0
    )
    m = ModelSession(out).meta
    assert (m.g_res, m.img_res, m.image_scale) == (1.25, 0.625, 2)
    assert m.constraints == Constraints(max_step_m=0.8, no_lidar="unknown").to_dict()
    capsys.readouterr()
    bad = tmp_path / "bad.onnx"
    assert cli(["--ckpt", str(path), "--out", str(bad), "--g-res", "1.0"]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"error: {path}: --g-res 1 contradicts") and err.count("\n") == 1 and not bad.exists()
    ckpt["grid"]["image_scale"] = 4
    torch.save(ckpt, path)
    assert cli(["--ckpt", str(path), "--out", str(bad)]) == 2 and "image_scale 4" in capsys.readouterr().err


def test_a_checkpoint_without_records_gets_the_flag_and_default_constraints(small_ckpt, small_onnx) -> None:
    m = ModelSession(small_onnx).meta  # exported with --g-res 1.0 from a checkpoint with no grid
    assert m.g_res == 1.0 and m.img_res is None and m.constraints == Constraints().to_dict()
    props = m.to_props()
    del props["constraints"], props["img_res"]  # a model exported before these keys existed
    old = ModelMeta.from_props(props)
    assert old.constraints == {} and old.img_res is None


def test_export_reports_its_stages_on_stderr(small_ckpt, tmp_path, capsys) -> None:
    """The CLI names each stage as it starts (export, checker, parity, variant): no silent 40 s."""
    from lightning_trav_export import onnx_export

    real = onnx_export.torch_to_onnx
    out = tmp_path / "m.onnx"
    assert cli(["--ckpt", str(small_ckpt), "--out", str(out), "--tile", "64", "--g-res", "1.0", "--fp16"]) == 0
    lines = [ln for ln in capsys.readouterr().err.splitlines()
             if ln.startswith("export: ") and not ln.startswith("export: still ")]  # heartbeats on a slow CPU
    stages = ["tracing and exporting the graph (dynamo, opset 18, dynamic H/W)", "checking the graph (onnx.checker",
              "parity vs torch on the CPU at", "writing the fp16 variant", "done"]
    assert len(lines) == len(stages) and all(ln.startswith(f"export: {s}") for ln, s in zip(lines, stages)), lines
    times = [float(ln.rsplit("[", 1)[1].split()[0]) for ln in lines]
    assert times == sorted(times)
    assert onnx_export.torch_to_onnx is real  # the stage marks are gone after the run


def test_a_long_stage_gets_heartbeat_lines() -> None:
    import io
    import threading

    from lightning_trav_export.__main__ import stage_lines

    release = threading.Event()
    err = io.StringIO()
    with stage_lines(err, heartbeat_s=0.0) as stage:
        stage("tracing and exporting the graph (dynamo, opset 18, dynamic H/W) ...")
        while "still tracing" not in err.getvalue():  # ends once a heartbeat is printed
            release.wait(0.05)
    lines = err.getvalue().splitlines()
    assert lines[0].startswith("export: tracing and exporting the graph (dynamo, opset 18")
    assert any(ln.startswith("export: still tracing and exporting the graph") for ln in lines)
    assert lines[-1].startswith("export: done")


def test_traversability_only_session_of_the_network(small_onnx) -> None:
    """The exported network reduced to T: no goal encoder or path head left, T bit-identical to the full graph's."""
    full, t_only = ModelSession(small_onnx), ModelSession(small_onnx, outputs=("traversability",))
    n_full = len(onnx.load(str(small_onnx)).graph.node)
    from lightning_trav.runtime.subgraph import keep_outputs

    n_t = len(keep_outputs(onnx.load(str(small_onnx)), ["traversability"]).graph.node)
    assert t_only.input_names == ["image", "lidar"] and n_t < n_full - 10  # goal encoder + path head
    image, lidar, start, goal = (t.numpy() for t in example_inputs(48, 112, 2, seed=3))
    np.testing.assert_array_equal(t_only.traversability(image, lidar), full.run(image, lidar, start, goal)[
        "traversability"])


def test_check_scenes_gates_the_variant_on_prepared_scenes(small_ckpt, prepared_scenes, tmp_path, capsys) -> None:
    # export --check-scenes runs the copy and fp32 on real scene inputs by onboard's tiled inference; the
    # error recorded (and gated) is the worse of the example batches and the scenes.
    from lightning_trav_export.onnx_validate import scene_errors

    out = tmp_path / "m.onnx"
    scene = prepared_scenes / "s03"
    assert cli(["--ckpt", str(small_ckpt), "--out", str(out), "--tile", "64", "--g-res", "1.0", "--fp16",
                "--check-scenes", str(scene)]) == 0
    half = out.with_name("m.fp16.onnx")
    per = scene_errors(out, half, scene)
    assert [p[0] for p in per] == ["s03"] and 0 < per[0][1] < 0.05 and 0 < per[0][2] <= per[0][1]
    recorded = ModelSession(half).meta.reduced_precision_max_abs_diff
    printed = capsys.readouterr()
    assert recorded >= per[0][1] and "fp16 variant on 1 scene(s) of" in printed.out + printed.err
    assert len(scene_errors(out, half, prepared_scenes)) == 4  # a root: every scene under it
    # a limit below the scenes' error refuses the copy and names where it was measured
    limit = per[0][1] * 0.5
    out2 = tmp_path / "n.onnx"
    rc = cli(["--ckpt", str(small_ckpt), "--out", str(out2), "--tile", "64", "--g-res", "1.0", "--fp16",
              "--check-scenes", str(scene), "--max-variant-error", f"{limit:.3g}"])
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.startswith("error:")]
    assert rc != 0 and len(err) == 1 and "n.fp16.onnx" in err[0] and "not written" in err[0]
    assert not out2.with_name("n.fp16.onnx").exists()
    with pytest.raises(InputError, match="no prepared scene"):
        scene_errors(out, half, tmp_path)
