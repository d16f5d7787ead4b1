"""The square slider's results are unchanged, bit for bit, by refactors that leave its maths
alone (the shape abstraction of SPEC §11 in particular). Regenerate the fixture with
``python -m trainer.make_golden`` only when a change is meant to alter the square's results."""

import json
from pathlib import Path

import pytest

from trainer import make_golden

FIXTURE = json.loads((Path(__file__).parent / "fixtures" / "square_golden.json").read_text())


@pytest.mark.parametrize("name", sorted(FIXTURE))
def test_square_runs_are_bit_for_bit(name: str) -> None:
    got = make_golden.digest(make_golden.cases()[name])
    diff = {k: (FIXTURE[name].get(k), v) for k, v in got.items() if FIXTURE[name].get(k) != v}
    assert set(FIXTURE[name]) <= set(got), "trace columns went missing"
    got = {k: v for k, v in got.items() if k in FIXTURE[name]}
    assert not diff, f"{name}: columns differ from the fixture: {sorted(diff)}"
