"""Reading a network on many states: the batch size, and the logits as float64 numpy."""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

#: Rows per forward pass when a network is read on many states. A 256-wide layer's activations of
#: 8192 rows take 8 MB, under glibc's largest mmap threshold (32 MB): larger batches get fresh
#: pages from the kernel at every layer, and reading 2 M states took 1.9x (float32) to 3.3x
#: (bfloat16) as long at 65536 rows as at 8192. The outputs do not depend on the batch.
EVAL_BATCH = 8192


def batched_logits(net: nn.Module, x: torch.Tensor, batch: int = EVAL_BATCH) -> np.ndarray:
    """``net``'s outputs on ``x`` as float64 numpy, ``batch`` rows at a time, without gradients."""
    with torch.no_grad():
        return torch.cat([net(x[s : s + batch]) for s in range(0, max(len(x), 1), batch)]).double().numpy()
