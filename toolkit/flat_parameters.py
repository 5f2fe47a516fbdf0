"""Every parameter of some networks as a view of one contiguous tensor.

The MADDPG networks are small (a few thousand weights in 6-12 tensors), so an update round is bound by
per-operation overhead, not arithmetic. With the weights in one flat tensor, the optimizer step, the
gradient clipping and the soft target update are one kernel each instead of one per tensor, and the
gradients come from ``torch.autograd.grad`` straight into one flat vector (no ``.grad`` bookkeeping). The
arithmetic is the same element for element as ``clip_grad_norm_`` + ``Adam`` + ``_foreach_lerp_`` over the
separate tensors (``tests/test_maddpg.py`` checks that the parameters agree to float rounding; with the
shared networks of the shipped recipes 150 training steps came out bit-identical to the per-tensor code).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import torch
import torch.nn as nn


class FlatParameters:
    """The parameters of ``members`` (networks clipped separately, in order) as views of ``self.data``.

    ``data (P,)``: every weight, member after member, each member a contiguous segment; the networks keep
    their own ``nn.Parameter`` objects (state-dict keys, ``load_state_dict``, hooks are unchanged), whose
    storage is now ``data``'s.
    """

    def __init__(self, members: Sequence[nn.Module]) -> None:
        self.params = [p for member in members for p in member.parameters()]
        self.counts = [len(list(member.parameters())) for member in members]  # tensors per member
        self._sizes = torch.tensor([sum(p.numel() for p in member.parameters()) for member in members])  # weights
        self.data = torch.cat([p.detach().reshape(-1) for p in self.params])
        offset = 0
        for p in self.params:
            p.data = self.data[offset:offset + p.numel()].view_as(p)
            offset += p.numel()

    def gradient(self, loss: torch.Tensor) -> tuple[torch.Tensor, list[torch.Tensor]]:
        """``(flat (P,), per-parameter views)`` of ``d loss / d params``; a parameter the loss does not reach
        gets zeros. Only the gradients of these parameters are computed (other networks' weights on the
        path get none)."""
        grads = torch.autograd.grad(loss, self.params, allow_unused=True, materialize_grads=True)
        return torch.cat([g.reshape(-1) for g in grads]), list(grads)

    def clip_(self, flat: torch.Tensor, grads: list[torch.Tensor], max_norm: float) -> torch.Tensor:
        """Scale each member's segment of ``flat`` so that its L2 norm is at most ``max_norm`` (the arithmetic of
        ``torch.nn.utils.clip_grad_norm_`` per member); returns the members' norms before clipping ``(M,)``."""
        per_parameter = torch.stack(torch._foreach_norm(grads))
        norms = torch.stack([torch.linalg.vector_norm(part) for part in per_parameter.split(self.counts)])
        scale = torch.clamp(max_norm / (norms + 1e-6), max=1.0)
        flat.mul_(scale.repeat_interleave(self._sizes))
        return norms

    def lerp_(self, source: "FlatParameters", weight: float) -> None:
        """``data <- (1 - weight) data + weight source.data`` (the soft target update)."""
        self.data.lerp_(source.data, weight)


def adam(flat: FlatParameters, lr: float) -> torch.optim.Adam:
    """Fused Adam over ``flat.data`` (one kernel per step); give it a gradient with ``step(optimizer, grad)``."""
    return torch.optim.Adam([flat.data], lr=lr, fused=True)


def step(optimizer: torch.optim.Optimizer, gradient: torch.Tensor) -> None:
    """One optimizer step of the single flat tensor with ``gradient`` (same shape)."""
    optimizer.param_groups[0]["params"][0].grad = gradient
    optimizer.step()


def flat_adam_state(state: Mapping[str, Any]) -> dict[str, Any]:
    """An Adam ``state_dict`` over separate tensors (checkpoints saved before the weights were flat) as the
    state of one flat tensor: moments concatenated in parameter order, the shared step count kept."""
    params = state["param_groups"][0]["params"]
    if len(state["param_groups"]) == 1 and len(params) == 1:
        return dict(state)
    per = [state["state"][i] for i in params]
    merged = {"step": per[0]["step"], **{key: torch.cat([s[key].reshape(-1) for s in per])
                                         for key in ("exp_avg", "exp_avg_sq")}}
    return {"state": {0: merged}, "param_groups": [{**state["param_groups"][0], "params": [0]}]}
