"""Array-namespace helpers so every model runs unchanged on numpy arrays and torch tensors."""

from __future__ import annotations

from types import ModuleType
from typing import Any

import numpy as np


def namespace(*arrays: Any) -> ModuleType:
    """Return ``torch`` if any argument is a torch tensor, else ``numpy``.

    torch is imported lazily so the SITL never pays for it unless a tensor is passed in.
    """
    for a in arrays:
        if isinstance(a, np.ndarray | float | int):
            continue
        if type(a).__module__.startswith("torch"):
            import torch

            return torch
    return np


def asarray(x: Any, like: Any) -> Any:
    """Convert ``x`` to the array type (and float dtype/device for torch) of ``like``."""
    xp = namespace(like)
    if xp is np:
        return np.asarray(x, dtype=np.result_type(like, np.float64) if np.ndim(like) else np.float64)
    return xp.as_tensor(x, dtype=like.dtype, device=like.device)


def clip(x: Any, lo: Any, hi: Any) -> Any:
    xp = namespace(x)
    if xp is np:
        return np.clip(x, lo, hi)
    return xp.clamp(x, lo, hi)
