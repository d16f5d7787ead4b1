"""The square slider's results are unchanged, bit for bit, by refactors that leave its maths
alone (the shape abstraction of model §11 in particular). Regenerate the fixture with
``python -m trainer.make_golden`` only when a change is meant to alter the square's results."""

import json
from pathlib import Path

import pytest

from trainer import make_golden

FIXTURE = json.loads((Path(__file__).parent / "fixtures" / "square_golden.json").read_text())


@pytest.mark.parametrize("name", sorted(FIXTURE))
def test_square_runs_are_bit_for_bit(name: str) -> None:
    got = make_golden.digest(make_golden.cases()[name])
    assert set(FIXTURE[name]) <= set(got), "trace columns went missing"
    # Columns added since the fixture was made are not compared; every one it holds is.
    diff = {k: (want, got[k]) for k, want in FIXTURE[name].items() if got[k] != want}
    assert not diff, f"{name}: columns differ from the fixture: {sorted(diff)}"
