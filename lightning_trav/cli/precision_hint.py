"""Fit's one-line tip when this CPU would train about 2x faster under ``configs/bf16.yaml``.

bfloat16 autocast of the default network with channels-last memory took 0.44x the default's CPU
per step on a CPU with AVX512-BF16, at the same route quality on an unseen world over 3 seeds
(docs/training_speed.md). Where bf16 is emulated it is slower, and the numerics differ from fp32,
so the default stays fp32 and fit only says so where the hardware pays.
"""

from __future__ import annotations

FP32 = (None, 32, "32", "32-true")  # Lightning's spellings of full precision (None: its default)


def native_bf16_cpu() -> bool:
    """Whether this CPU computes bfloat16 natively (AVX512-BF16 or AMX), as torch's CPU probes see it."""
    import torch.cpu

    for probe in ("_is_avx512_bf16_supported", "_is_amx_tile_supported"):  # private, so looked up, not assumed
        fn = getattr(torch.cpu, probe, None)
        if fn is not None and fn():
            return True
    return False


def bf16_hint(accelerator: object, precision: object) -> str | None:
    """The tip for a fit on ``accelerator`` at ``precision``, or None where it would not pay."""
    if str(accelerator) != "cpu" or precision not in FP32 or not native_bf16_cpu():
        return None
    return ("fit: this CPU computes bfloat16 natively; --config configs/bf16.yaml trains about 2.2x faster "
            "per step at the same route quality (docs/training_speed.md)")
