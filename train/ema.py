"""An exponential moving average of the weights, evaluated and exported instead of the raw ones.

``ema = d * ema + (1 - d) * w`` after every optimiser step, with ``d = decay * (1 -
exp(-updates / tau))`` so that early on (when the weights move fast) the average follows them.
Buffers (batch-norm running statistics) are copied, not averaged, as they are already averages.
"""

from __future__ import annotations

import copy
import math

import torch
from torch import nn


class ModelEMA:
    """The moving average of ``model``'s parameters; ``module`` is the averaged copy."""

    def __init__(self, model: nn.Module, decay: float = 0.9999, tau: float = 2000.0) -> None:
        if not 0.0 <= decay < 1.0:
            raise ValueError(f"ModelEMA: decay = {decay!r} must be in [0, 1)")
        self.module = copy.deepcopy(model).eval()
        for p in self.module.parameters():
            p.requires_grad_(False)
        self.decay = decay
        self.tau = tau
        self.updates = 0
        self._averaged = {name for name, _ in self.module.named_parameters()}

    def current_decay(self) -> float:
        return self.decay * (1 - math.exp(-self.updates / self.tau))

    @torch.no_grad()
    def update(self, model: nn.Module) -> None:
        """Fold the current weights of ``model`` (same architecture) into the average."""
        self.updates += 1
        d = self.current_decay()
        source = model.state_dict()
        for name, value in self.module.state_dict().items():
            new = source[name].detach()
            if value.dtype.is_floating_point and name in self._averaged:
                value.mul_(d).add_(new.to(value.dtype), alpha=1 - d)
            else:
                value.copy_(new)

    def state_dict(self) -> dict:
        return {"module": self.module.state_dict(), "updates": self.updates, "decay": self.decay}

    def load_state_dict(self, state: dict) -> None:
        self.module.load_state_dict(state["module"])
        self.updates = int(state["updates"])
        self.decay = float(state["decay"])
