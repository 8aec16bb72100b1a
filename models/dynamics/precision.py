"""Which float type the planner's networks run in on this CPU.

The planner holds its models' weights in bfloat16 and runs them under bfloat16 autocast where
the CPU has native bfloat16 arithmetic (AVX-512 BF16 or AMX: on such a CPU a bfloat16 matmul
is several times a float32 one). An AVX2-only CPU has none: oneDNN refuses to build its
bfloat16 linear kernels there ("could not create a primitive descriptor for the inner
product forward propagation primitive"), and torch's own bfloat16 fallback is slower than
float32. There the planner runs in float32, the same networks with a different rounding.

``STOWING_PLANNING_DTYPE`` (``bfloat16`` or ``float32``) overrides the choice, e.g. to run
the float32 path on a bfloat16 CPU; ``bfloat16`` on a CPU without it is refused.
"""

from __future__ import annotations

import functools
import os

import torch

PLANNING_DTYPE_VARIABLE = "STOWING_PLANNING_DTYPE"


@functools.cache
def native_bfloat16() -> bool:
    """Whether oneDNN runs bfloat16 kernels natively on this CPU (AVX-512 BF16 or AMX)."""
    checker = getattr(torch.ops.mkldnn, "_is_mkldnn_bf16_supported", None)
    return bool(torch.backends.mkldnn.is_available() and checker is not None and checker())


def planning_dtype() -> torch.dtype:
    """The planner's float type on this CPU: bfloat16 where it is native, else float32
    (the module docstring; ``STOWING_PLANNING_DTYPE`` overrides).

    Raises:
        ValueError: ``STOWING_PLANNING_DTYPE`` names another type, or bfloat16 on a CPU
            without it.
    """
    wanted = os.environ.get(PLANNING_DTYPE_VARIABLE, "").strip().lower()
    if not wanted:
        return torch.bfloat16 if native_bfloat16() else torch.float32
    if wanted == "float32":
        return torch.float32
    if wanted == "bfloat16":
        if not native_bfloat16():
            raise ValueError(
                f"{PLANNING_DTYPE_VARIABLE}=bfloat16, but this CPU has no native bfloat16 (AVX-512 BF16 or AMX)"
            )
        return torch.bfloat16
    raise ValueError(f"{PLANNING_DTYPE_VARIABLE} must be bfloat16 or float32, not {wanted!r}")
