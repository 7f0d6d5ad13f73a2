"""Modes of the recognition HMM: a gesture demonstrated in two ways, chosen by held-out likelihood."""

from __future__ import annotations

import numpy as np
import pytest

from oc_imitation.demonstrations import Demonstration, DemonstrationSet, Signal
from oc_imitation.encoding.belongs import held_out_modes, leave_one_out_scores
from oc_imitation.encoding.offset import fit_complement
from oc_imitation.encoding.recognition import (
    RECOGNITION_PHASES,
    Recognizer,
    fit_recognizer,
    log_likelihood,
    mode_labels,
    modes,
    recognition_hmm,
)
from oc_imitation.hmm.dwell import DwellChain
from oc_imitation.model import TaskModel

RANGES = np.array([40.0, 40.0])
RES = np.array([0.05, 0.05])
#: Wide ranges: the two ways differ by a fraction of them, so the weights keep both signals.
SIGNALS = (Signal("x", "hand", 200.0, 0.05), Signal("y", "hand", 200.0, 0.05))


def _way(kind: str, n: int, rng: np.random.Generator) -> np.ndarray:
    """One noisy, time-warped demonstration made one of two ways, shape (n, 2).

    ``"arc"``: a half circle from (10, 0) over the top; ``"hook"``: from (-10, 0) down and
    round, ending where the arc does: the same task reached from two sides.
    """
    u = np.linspace(0, 1, n)
    s = np.clip(u + rng.uniform(-0.1, 0.1) * np.sin(np.pi * u), 0, 1)
    a = np.pi * s
    curve = {"arc": np.column_stack([np.cos(a), np.sin(a)]),
             "hook": np.column_stack([-np.cos(a), -np.sin(a) + 0.5 * s])}[kind]
    return curve * rng.uniform(0.95, 1.05) * 10.0 + rng.normal(0, 0.05, (n, 2))


def _demos(kinds: list[str], seed: int) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    return [_way(k, int(rng.integers(70, 90)), rng) for k in kinds]


def test_mode_labels_separate_the_two_ways():
    """Ward's clusters are the two ways, numbered by first appearance; too small a group, none."""
    kinds = ["hook", "arc", "arc", "hook", "arc", "hook"]
    labels = mode_labels(_demos(kinds, 1), RANGES, 2)
    np.testing.assert_array_equal(labels, [0, 1, 1, 0, 1, 0])
    np.testing.assert_array_equal(mode_labels(_demos(kinds, 1), RANGES, 1), np.zeros(6))
    # One hook among five arcs: a group of one is no mode.
    lone = mode_labels(_demos(["arc"] * 5 + ["hook"], 2), RANGES, 2)
    np.testing.assert_array_equal(lone, np.zeros(6))


def test_mixture_is_the_weighted_sum_of_its_modes():
    """log p(X) of a two-mode recognizer is log(pi_1 p_1(X) + pi_2 p_2(X)).

    Each mode rebuilt as a one-mode recognizer (its phases, dwell law and the shared space)
    scores X alone; the mixture must be their prior-weighted sum, in closed form.
    """
    demos = _demos(["arc", "hook"] * 3 + ["arc"], 3)
    rec = fit_recognizer(demos, RANGES, RES, 20, n_modes=2)
    parts = modes(rec)
    assert [p.phases.stop - p.phases.start for p in parts] == [RECOGNITION_PHASES // 2] * 2
    np.testing.assert_allclose(np.exp([p.log_weight for p in parts]), [4 / 7, 3 / 7])
    comp = fit_complement(demos, np.ones(2, bool), RES)
    X = _demos(["hook"], 9)[0]
    singles = []
    for p in parts:
        h = rec.hmm
        sl = p.phases
        start = np.zeros(sl.stop - sl.start)
        start[0] = 1.0
        single = Recognizer(recognition_hmm(start, h.transmat_[sl, sl], h.means_[sl],
                                            h.covars_[sl]), rec.space,
                            DwellChain(rec.dwell.stages[sl], rec.dwell.stay[sl]))
        singles.append(p.log_weight + log_likelihood(single, comp, X).total)
    assert log_likelihood(rec, comp, X).total == pytest.approx(np.logaddexp(*singles), rel=1e-12)


def test_held_out_likelihood_splits_two_ways_and_keeps_one():
    """Two ways of making the gesture get two modes; one way, made with noise, keeps one.

    The two-mode model must also explain the held-out demonstrations better, which is
    what chose it.
    """
    two = _demos(["arc", "hook"] * 4, 4)
    chosen = held_out_modes(two, np.ones(2, bool), RANGES, RES, 20)
    assert chosen.n_modes == 2 and len(modes(chosen.recognizer)) == 2
    one = leave_one_out_scores(two, np.ones(2, bool), RANGES, RES, 20)
    assert chosen.held.score.sum() > one.score.sum()
    single = held_out_modes(_demos(["arc"] * 8, 5), np.ones(2, bool), RANGES, RES, 20)
    assert single.n_modes == 1 and len(modes(single.recognizer)) == 1


def test_two_ways_recognised_against_a_rival_and_saved(tmp_path):
    """A task made two ways: its held-out demonstrations of both ways are its own.

    The rival is a task made only the hook's way reversed in time (the same places, the
    other direction). The two-mode model's file scores exactly as the model does.
    """
    def demo_set(kinds: list[str], seed: int, reverse: bool = False) -> DemonstrationSet:
        values = [d[::-1] if reverse else d for d in _demos(kinds, seed)]
        return DemonstrationSet(SIGNALS, [Demonstration(np.arange(len(v)) / 15.0, v)
                                          for v in values], 15.0)

    task = TaskModel(random_state=0).fit(demo_set(["arc", "hook"] * 4, 6))
    rival = TaskModel(random_state=0).fit(demo_set(["hook"] * 6, 7, reverse=True))
    assert len(modes(task.recognizer_)) == 2 and len(modes(rival.recognizer_)) == 1
    held = demo_set(["arc", "hook"] * 3, 8).demos
    assert all(task.belongs(d, [rival]) for d in held)
    task.save(tmp_path / "task.model")
    loaded = TaskModel.load(tmp_path / "task.model")
    assert [loaded.score(d) for d in held] == [task.score(d) for d in held]


def test_short_demonstrations_keep_one_ordered_mode():
    """Demonstrations of 7 samples get 3 phases: two modes of one phase each would ignore time.

    However distinct the two ways, the recognizer keeps one left-right mode.
    """
    demos = _demos(["arc", "hook"] * 3, 10)
    short = [d[::12][:7] for d in demos]
    rec = fit_recognizer(short, RANGES, RES, 20, n_modes=2)
    assert len(modes(rec)) == 1 and len(rec.hmm.startprob_) == 3
    assert len(modes(fit_recognizer(demos, RANGES, RES, 20, n_modes=2))) == 2
