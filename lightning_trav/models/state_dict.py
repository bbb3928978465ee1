"""State-dict compatibility check shared by the DINOv3 loader and checkpoint loading."""

from __future__ import annotations

from collections.abc import Mapping


def state_dict_mismatch(own: Mapping, loaded: Mapping) -> str:
    """'' when ``loaded`` fits ``own`` key for key and shape for shape, else a one-line summary."""
    missing = sorted(set(own) - set(loaded))
    unexpected = sorted(set(loaded) - set(own))
    wrong = sorted(k for k in set(own) & set(loaded) if own[k].shape != loaded[k].shape)
    return "; ".join(
        f"{name} {len(keys)} (e.g. {keys[0]})"
        for name, keys in (("missing", missing), ("unexpected", unexpected), ("shape mismatch", wrong))
        if keys
    )
