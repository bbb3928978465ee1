"""Cache of frozen imagery-encoder features, keyed by scene, crop window, transform and encoder.

A frozen encoder (DINOv3 ViT-L) costs most of a training step and gives the same features for
the same input every time; the dataset quantises crop origins (``window_stride``) so that
windows repeat, and this cache serves them after the first visit. Entries live in memory
(LRU, bounded in bytes) and optionally on disk (one ``.pt`` file per key, loaded with
``weights_only=True``), so later runs and other processes reuse them.
"""

from __future__ import annotations

import hashlib
from collections import OrderedDict
from collections.abc import Callable, Hashable
from pathlib import Path

import torch

from lightning_trav.geo.raster_io import atomic_path


def cache_key(scene: str, window: tuple[int, ...], transform: int, encoder_id: str, image_scale: int) -> tuple:
    """The identity of one crop's features: what was cropped, how it was turned, and by whom.

    ``scene`` should carry the scene's fingerprint (the dataset's ``scene_key``, id@digest) so
    that a disk cache never serves features of an earlier preparation of the same scene id.
    """
    return (str(scene), tuple(int(v) for v in window), int(transform), str(encoder_id), int(image_scale))


class FeatureCache:
    """In-memory LRU of feature tensors, with an optional disk directory behind it."""

    def __init__(self, max_bytes: int = 2 * 1024**3, disk_dir: str | Path | None = None,
                 dtype: torch.dtype | None = None) -> None:
        """``dtype`` (e.g. ``torch.float16``) halves the memory per entry; None keeps the encoder's."""
        self.max_bytes = int(max_bytes)
        self.disk_dir = Path(disk_dir) if disk_dir else None
        self.dtype = dtype
        self._mem: OrderedDict[Hashable, torch.Tensor] = OrderedDict()
        self._bytes = 0
        self.hits = 0
        self.misses = 0

    def __len__(self) -> int:
        return len(self._mem)

    @property
    def nbytes(self) -> int:
        """Bytes held in memory."""
        return self._bytes

    def _file(self, key: Hashable) -> Path:
        digest = hashlib.sha1(repr(key).encode()).hexdigest()
        return self.disk_dir / digest[:2] / f"{digest}.pt"

    def _remember(self, key: Hashable, value: torch.Tensor) -> None:
        if key in self._mem:
            self._bytes -= self._mem.pop(key).nbytes
        size = value.nbytes
        if size > self.max_bytes:
            return
        while self._mem and self._bytes + size > self.max_bytes:
            self._bytes -= self._mem.popitem(last=False)[1].nbytes
        self._mem[key] = value
        self._bytes += size

    def get(self, key: Hashable) -> torch.Tensor | None:
        """Cached features (on CPU) or None."""
        value = self._mem.get(key)
        if value is not None:
            self._mem.move_to_end(key)
            return value
        if self.disk_dir is not None:
            f = self._file(key)
            if f.exists():
                try:
                    value = torch.load(f, map_location="cpu", weights_only=True)
                except Exception:  # noqa: BLE001 - a torn or foreign file is a miss, rewritten on put
                    return None
                self._remember(key, value)
                return value
        return None

    def put(self, key: Hashable, value: torch.Tensor) -> torch.Tensor:
        """Store one sample's features (detached, on CPU, in the cache dtype); returns what is stored."""
        value = value.detach().to("cpu")
        if self.dtype is not None:
            value = value.to(self.dtype)
        value = value.contiguous()
        self._remember(key, value)
        if self.disk_dir is not None:
            f = self._file(key)
            if not f.exists():
                with atomic_path(f) as tmp:
                    torch.save(value, tmp)
        return value

    def get_or_compute(
        self, keys: list[Hashable], images: torch.Tensor, encode: Callable[[torch.Tensor], torch.Tensor]
    ) -> torch.Tensor:
        """float32 batch features for ``keys``; only the missing samples go through ``encode``.

        Fresh features are returned as stored (after the cache's dtype cast), so the first visit
        of a window and later ones train on exactly the same values.
        """
        found = [self.get(k) for k in keys]
        missing = [i for i, v in enumerate(found) if v is None]
        self.hits += len(keys) - len(missing)
        self.misses += len(missing)
        if missing:
            with torch.no_grad():
                new = encode(images[missing])
            for j, i in enumerate(missing):
                found[i] = self.put(keys[i], new[j])
        # Cast before stacking: autocast's stack rejects a float16 list on CPU under bf16.
        return torch.stack([v.to(device=images.device, dtype=torch.float32) for v in found])
