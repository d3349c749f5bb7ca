"""Whether bfloat16 autocast pays on this learner device.

On CPUs without native bfloat16 arithmetic (AVX512-BF16 or AMX) PyTorch emulates it: on an AVX2-only
machine a (4096 x 512) @ (512 x 1024) product, the learner's shapes, ran 86 times slower in bfloat16
than in float32 (the gap shrinks with the size: 6.5 x at 512 x 256 @ 256 x 512), so `--bf16` there
slows training instead of speeding it up. `bf16_slowdown` times both precisions on a small product
(~0.4 s where bfloat16 is emulated, milliseconds where it is native); the learner falls back to
float32 when bfloat16 is more than `MAX_BF16_SLOWDOWN` times slower.
"""

from __future__ import annotations

import time

import torch

MAX_BF16_SLOWDOWN = 2.0


def _seconds_per_product(a: torch.Tensor, b: torch.Tensor, repeats: int) -> float:
    a @ b  # warm-up: kernel selection, allocation
    start = time.perf_counter()
    for _ in range(repeats):
        a @ b
    return (time.perf_counter() - start) / repeats


def bf16_slowdown(device: torch.device, rows: int = 512, width: int = 256, repeats: int = 2) -> float:
    """Time of a (rows x width) @ (width x 2 width) product in bfloat16 over float32 on `device`
    (1.0 on CUDA, where bfloat16 is native on every GPU this project targets)."""
    if device.type != "cpu":
        return 1.0
    generator = torch.Generator().manual_seed(0)
    a = torch.randn(rows, width, generator=generator)
    b = torch.randn(width, 2 * width, generator=generator)
    fp32 = _seconds_per_product(a, b, repeats)
    bf16 = _seconds_per_product(a.bfloat16(), b.bfloat16(), repeats)
    return bf16 / max(fp32, 1e-9)
