"""The mode-schedule network (model §7, paper Table 1) as a Torch module.

Input ``e`` [B, 4] is normalised with the buffers ``norm_mean``/``norm_std``, then
4 -> 32 -> 50 -> 50 with ReLU, then the heads. ``forward`` returns logits [B, 8, 3]
(segment, mode in the order stick, slide_left, slide_right); training applies softmax /
cross-entropy over the last axis, inference takes the per-segment argmax.

``shared``: one trunk and a single 50 -> 24 head, reshaped segment-major
(``logits.reshape(B, 24)[:, 3 k + m]``). ``per_segment``: 8 independent trunks, each with a
50 -> 3 head. The Rust side is ``crates/pushcore/src/mlp.rs``; the file format is
``trainer.export``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import cast

import torch
from numpy.typing import ArrayLike
from torch import nn

N_INPUT = 4
#: The inputs with the turn direction (``pushcore::classifier::turn``): the network of a slider
#: that is not its own mirror image.
N_FEATURES = 5
N_SEGMENTS = 8
N_MODES = 3
HIDDEN = (32, 50, 50)
ARCHITECTURES = ("shared", "per_segment")


def _trunk(hidden: Sequence[int], n_input: int = N_INPUT) -> nn.ModuleList:
    widths = (n_input, *hidden)
    return nn.ModuleList(nn.Linear(a, b) for a, b in zip(widths[:-1], widths[1:], strict=False))


class _Net(nn.Module):
    """A trunk of ReLU layers and a linear head."""

    trunk: nn.ModuleList
    head: nn.Linear

    def __init__(self, hidden: Sequence[int], n_out: int, n_input: int = N_INPUT) -> None:
        super().__init__()
        self.trunk = _trunk(hidden, n_input)
        self.head = nn.Linear(hidden[-1], n_out)

    def forward(self, z: torch.Tensor) -> torch.Tensor:
        for layer in self.trunk:
            z = torch.relu(layer(z))
        return self.head(z)


class ModeNet(nn.Module):
    """Predicts the 8-segment contact-mode schedule from the tracking error."""

    nets: nn.ModuleList
    norm_mean: torch.Tensor
    norm_std: torch.Tensor

    def __init__(self, architecture: str = "shared", hidden: Sequence[int] = HIDDEN, n_input: int = N_INPUT) -> None:
        super().__init__()
        if n_input not in (N_INPUT, N_FEATURES):
            raise ValueError(f"n_input must be {N_INPUT} (the error) or {N_FEATURES} (and the turn), got {n_input}")
        if architecture not in ARCHITECTURES:
            raise ValueError(f"architecture must be one of {ARCHITECTURES}, got {architecture!r}")
        hidden = tuple(int(h) for h in hidden)
        if len(hidden) == 0 or any(h <= 0 for h in hidden):
            raise ValueError(f"hidden widths must be positive, got {hidden}")
        self.architecture = architecture
        self.hidden = hidden
        self.n_input = n_input
        self.register_buffer("norm_mean", torch.zeros(n_input))
        self.register_buffer("norm_std", torch.ones(n_input))
        if architecture == "shared":
            self.nets = nn.ModuleList([_Net(hidden, N_SEGMENTS * N_MODES, n_input)])
        else:
            self.nets = nn.ModuleList(_Net(hidden, N_MODES, n_input) for _ in range(N_SEGMENTS))

    @torch.no_grad()
    def set_normalisation(self, mean: Sequence[float] | ArrayLike, std: Sequence[float] | ArrayLike) -> None:
        """Sets the input normalisation ``(e - mean) / std``; every ``std`` must be > 0."""
        m = torch.as_tensor(mean, dtype=self.norm_mean.dtype).reshape(self.n_input)
        s = torch.as_tensor(std, dtype=self.norm_std.dtype).reshape(self.n_input)
        if not (torch.isfinite(m).all() and torch.isfinite(s).all() and (s > 0).all()):
            raise ValueError("normalisation must be finite with std > 0")
        self.norm_mean.copy_(m)
        self.norm_std.copy_(s)

    def forward(self, e: torch.Tensor) -> torch.Tensor:
        """Logits [B, 8, 3] for features ``e`` [B, n_input]."""
        z = (e - self.norm_mean) / self.norm_std
        if self.architecture == "shared":
            return self._net(0)(z).reshape(-1, N_SEGMENTS, N_MODES)
        return torch.stack([self._net(k)(z) for k in range(N_SEGMENTS)], dim=1)

    def _net(self, k: int) -> _Net:
        return cast(_Net, self.nets[k])

    def file_tensors(self) -> dict[str, torch.Tensor]:
        """The parameters under their weights-file names (see ``trainer.export``)."""
        out = {"norm.mean": self.norm_mean, "norm.std": self.norm_std}
        for k in range(len(self.nets)):
            net = self._net(k)
            prefix = "" if self.architecture == "shared" else f"seg{k}."
            for j, module in enumerate(net.trunk):
                layer = cast(nn.Linear, module)
                out[f"{prefix}trunk.{j}.weight"] = layer.weight
                out[f"{prefix}trunk.{j}.bias"] = layer.bias
            out[f"{prefix}head.weight"] = net.head.weight
            out[f"{prefix}head.bias"] = net.head.bias
        return out
