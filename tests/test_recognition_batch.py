"""Scoring many recordings at once (TaskModel.score_many, the ``recognize`` command's path).

One pass over recordings of different lengths, with their features prepared once for every
model, must give each recording the score it gets alone; a recording whose glitch the bound
clips must get the shape score of the clipped recording (the prepared, unclipped features
are not what it is scored on).
"""

from __future__ import annotations

import numpy as np
import pytest

from oc_imitation.demonstrations.dataset import DemonstrationSet
from oc_imitation.demonstrations.lasa import load_lasa
from oc_imitation.encoding.recognition import MAX_RANGES, bounded, recordings


@pytest.fixture(scope="module")
def two_shapes(lasa_dir):
    from oc_imitation.model import TaskModel

    sets = {n: load_lasa(n, n_samples=60) for n in ("Angle", "Sine")}
    models = {n: TaskModel().fit(DemonstrationSet(s.signals, s.demos[1:], s.rate_hz, s.source))
              for n, s in sets.items()}
    return sets, models


def test_many_at_once_is_each_alone(two_shapes):
    sets, models = two_shapes
    angle = sets["Angle"].demos[0].values
    ranges = np.array([s.range for s in sets["Angle"].signals])
    glitch = angle.copy()
    glitch[17, 1] += 3 * MAX_RANGES * ranges[1]  # far past the bound: clipped
    values = [angle, sets["Sine"].demos[0].values, angle[::2], glitch, angle[:3]]
    prepared = recordings(values)
    for model in models.values():
        many = model.score_many(prepared)
        alone = [model.score_parts(v) for v in values]
        for got, want in zip(many, alone, strict=True):
            assert got == pytest.approx(want, rel=1e-12, abs=1e-12)
        clipped = model.score_parts(bounded(glitch, model.recognizer_.space.scale[:2]))
        # the shape is scored on the clipped features; the offset on the recorded mean
        assert many[3].shape == pytest.approx(clipped.shape, rel=1e-12)
        assert many[3].shape < many[0].shape  # the clipped glitch still costs
    assert models["Angle"].score_many([]) == []
