"""``lightning-trav export --ckpt CKPT --out model.onnx``: a checkpoint to a checked, parity-tested ONNX file.

Also ``python -m lightning_trav_export`` (the installed name of this folder) or, from the
checkout's root, ``lightning-trav export``.
"""

from __future__ import annotations

import argparse
import contextlib
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path

from lightning_trav import InputError
from lightning_trav.cli.parsers import command_parser
from lightning_trav.cli_errors import run_cli


def build_parser() -> argparse.ArgumentParser:
    """Argument parser of the export CLI."""
    ap = command_parser("export", description="Export a TravTask checkpoint to ONNX.")
    ap.add_argument("--ckpt", required=True, help="Lightning checkpoint of a TravTask")
    ap.add_argument("--out", required=True, help="output .onnx file (written atomically)")
    ap.add_argument("--opset", type=int, default=18, help="ONNX opset (default 18)")
    ap.add_argument("--tile", type=int, default=None,
                    help="tile in LiDAR cells recorded for deploy: the largest it runs a dynamic model at (default "
                         "768), or the one a fixed-tile encoder requires")
    ap.add_argument("--exporter", choices=("dynamo", "torchscript"), default="dynamo",
                    help="torch.onnx exporter (default dynamo: see export/onnx_export.py)")
    ap.add_argument(
        "--g-res",
        type=float,
        default=None,
        help='training LiDAR cell size (m) for a checkpoint that does not record it (checkpoint["grid"])',
    )
    prec = ap.add_mutually_exclusive_group()
    prec.add_argument("--fp16", action="store_true", help="also write <out>.fp16.onnx and print its error vs fp32")
    prec.add_argument("--int8", action="store_true",
                      help="also write <out>.int8.onnx (static QDQ quantisation, calibrated, per-channel weights), "
                           "only if its T error vs fp32 is within --max-variant-error")
    ap.add_argument("--max-variant-error", type=float, default=None, metavar="E",
                    help="largest max|T difference| vs fp32 for the --fp16/--int8 copy to be written "
                         "(default: 0.05 for fp16, 0.1 for int8)")
    ap.add_argument("--check-scenes", type=Path, default=None, metavar="SCENES",
                    help="prepared scenes (a scene folder or a root of them) the --fp16/--int8 copy is also run "
                         "on, by onboard's tiled inference; the gate judges its worst error there too")
    ap.add_argument("--trusted", action="store_true",
                    help="allow pickled objects in the checkpoint (trusted files only)")
    return ap


@contextlib.contextmanager
def stage_lines(stream=None, heartbeat_s: float = 15.0) -> Iterator[Callable[[str], None]]:
    """A ``stage(text)`` callback printing ``export: <stage> ... [t s]`` on stderr, and ``done`` at the end.

    ``export_network`` calls it as each step starts (graph export, onnx.checker, parity, the
    reduced-precision variant); the first line comes once the checkpoint has been read and
    checked, so a bad input still gets one line of error. A stage that runs longer than
    ``heartbeat_s`` gets a ``still ...`` line every ``heartbeat_s`` seconds.
    """
    stream = stream or sys.stderr
    t0 = time.perf_counter()
    current = {"stage": "", "said": t0}
    stop = threading.Event()

    def say(text: str, still: bool = False) -> None:
        if not still:
            current["stage"] = text.removesuffix(" ...")
        current["said"] = time.perf_counter()
        print(f"export: {text} [{current['said'] - t0:.1f} s]", file=stream, flush=True)

    def heartbeat() -> None:  # the graph export alone can take a minute on a busy CPU
        while not stop.wait(1.0):
            if current["stage"] and time.perf_counter() - current["said"] >= heartbeat_s:
                say(f"still {current['stage']} ...", still=True)

    beat = threading.Thread(target=heartbeat, name="export-heartbeat", daemon=True)
    beat.start()
    try:
        yield say
        stop.set()
        current["stage"] = ""
        say("done")
    finally:
        stop.set()
        beat.join()


def _run(args: argparse.Namespace) -> int:
    from lightning_trav_export.onnx_export import ExportError, export_checkpoint

    if not args.out.endswith(".onnx"):
        raise InputError(f"{args.out}: output must end with .onnx")
    if Path(args.out).is_dir():
        raise InputError(f"{args.out}: --out names a folder; give the .onnx file to write")
    precision = "fp16" if args.fp16 else "int8" if args.int8 else None
    try:
        with stage_lines() as stage:
            res = export_checkpoint(args.ckpt, args.out, trusted=args.trusted, opset=args.opset, tile=args.tile,
                                    exporter=args.exporter, g_res=args.g_res, precision=precision,
                                    variant_max_error=args.max_variant_error, check_scenes=args.check_scenes,
                                    stage=stage)
    except ExportError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    m = res.meta
    shape = f"fixed {m.tile} tile" if m.fixed_tile else f"dynamic H/W, tile {m.tile}"
    print(f"wrote {res.path} (opset {m.opset}, {m.exporter}, {shape}, x{m.multiple}, "
          f"config {m.training_config_hash[:12]})")
    if res.variant_path:
        print(f"wrote {res.variant_path} (max|diff| vs fp32 {res.variant_max_abs_diff:.2e})")
    return 0


def cli(argv: list[str] | None = None) -> int:
    """Export a checkpoint to ONNX, checked by onnx.checker and against torch on the CPU.

    Exit status 0 on success, 2 on bad input, 1 when the exported graph fails its checks.
    """
    args = build_parser().parse_args(argv)
    return run_cli(lambda: _run(args))


if __name__ == "__main__":
    sys.exit(cli())
