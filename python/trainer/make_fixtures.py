"""Regenerates the Torch-vs-Rust parity fixtures in ``crates/pushcore/tests/fixtures``.

Run from the repository root:

    PYTHONPATH=python .venv/bin/python -m trainer.make_fixtures

For (point, shared) and (line, per_segment) it writes a seeded, randomly initialised
:class:`~trainer.model.ModeNet` as ``{name}.safetensors`` (the weights format) and
``{name}_io.safetensors`` holding ``inputs`` [N, 4] and Torch's float32 ``logits`` [N, 24]
(segment-major), both F32: the inputs are drawn in float32 so that both sides see the same
numbers, and float32 is Torch's own output precision, so F64 would add bytes, not
information. ``crates/pushcore/tests/mlp.rs`` checks that Rust reproduces the logits to 1e-5.
The weights record the ``paper`` label settings of their pusher (``trainer.settings``), as
if their random labels had been made with them.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from trainer import settings as label_settings
from trainer.export import export, serialize
from trainer.model import ModeNet

N_INPUTS = 1000
# The data distribution of model §7: e ~ N(0, diag(0.03, 0.03, 0.4, 0.025)^2).
SIGMA = np.array([0.03, 0.03, 0.4, 0.025])
CASES = (("point_shared", "point", "shared", 1), ("line_per_segment", "line", "per_segment", 2))
OUT = Path(__file__).resolve().parents[2] / "crates" / "pushcore" / "tests" / "fixtures"


def make(name: str, pusher: str, architecture: str, seed: int, out: Path = OUT) -> None:
    """Writes one weights fixture and its input/logit pairs."""
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    net = ModeNet(architecture)
    # A non-trivial normalisation, near the data's, so that it is exercised.
    net.set_normalisation(rng.normal(0.0, 0.1, 4) * SIGMA, SIGMA * rng.uniform(0.8, 1.25, 4))
    # Spread the biases so that logits are not all near zero and argmaxes differ.
    with torch.no_grad():
        for p in net.parameters():
            p.mul_(1.5)
    export(
        net,
        out / f"{name}.safetensors",
        pusher=pusher,
        symmetry=pusher == "point",
        dataset_digest=f"{seed:064x}",
        labelled_with=label_settings.preset(pusher, "paper"),
        report={"fixture": True, "seed": seed},
    )
    # 2 sigma on average: also covers points outside the bulk of the training data.
    inputs = (rng.standard_normal((N_INPUTS, 4)) * SIGMA * 2.0).astype(np.float32)
    with torch.no_grad():
        logits = net(torch.from_numpy(inputs)).reshape(N_INPUTS, -1).numpy()
    io = serialize(
        {"inputs": inputs, "logits": logits.astype(np.float32)},
        {"weights": f"{name}.safetensors", "made_by": "python/trainer/make_fixtures.py"},
    )
    (out / f"{name}_io.safetensors").write_bytes(io)


def main() -> None:
    OUT.mkdir(parents=True, exist_ok=True)
    for case in CASES:
        make(*case)
    for f in sorted(OUT.glob("*.safetensors")):
        print(f"{f.relative_to(OUT.parents[3])}: {f.stat().st_size} bytes")


if __name__ == "__main__":
    main()
