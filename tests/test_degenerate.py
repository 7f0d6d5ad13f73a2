"""Degenerate but legitimate data learns with no NaN anywhere (issue 6); the same data and seed
give the same model file and ``inspect --json``, byte for byte, through the command line.

Complements ``test_model.py::test_degenerate_data_learns_without_nan`` (short demos, 34
signals, scales 1e-3 .. 1e3 in one set), which is not repeated here.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from oc_imitation import TaskModel, learn, reproduce
from oc_imitation.control import Desired, TaskWeights
from oc_imitation.demonstrations import Demonstration, DemonstrationSet, Signal, save_demo_folder
from oc_imitation.hmm.full import max_supported_states
from tests.support.cli import console, in_process


def _demo(n: int, rng: np.random.Generator, *columns) -> Demonstration:
    s = np.linspace(0.0, 1.0, n)
    values = np.column_stack([c(s, rng) for c in columns])
    return Demonstration(s * n / 15.0, values)


def curve(s, rng):
    return np.sin(2 * np.pi * s) + rng.normal(0, 0.01, s.shape)


def constant(s, rng):
    return np.full(s.shape, 7.0)


def noise(s, rng):
    return rng.uniform(-1, 1, s.shape)


def _all_finite(m: TaskModel) -> bool:
    arrays = [m.variability_, m.weights_, m.controller_weights_, m.hmm_.means_, m.hmm_.covars_,
              m.hmm_.transmat_, m.hmm_.startprob_, m.retrieve(25), m.mean_curve_,
              m.space_.projection, m.state_means_]
    text = json.dumps(m.summary())
    return all(np.all(np.isfinite(a)) for a in arrays) and "NaN" not in text and "Infinity" not in text


def _covariances_positive_definite(m: TaskModel) -> bool:
    return bool(np.all(np.linalg.eigvalsh(m.hmm_.covars_) > 0))


def test_a_constant_signal_is_perfectly_invariant():
    rng = np.random.default_rng(0)
    demos = [_demo(int(n), rng, curve, constant, noise) for n in rng.integers(60, 90, 4)]
    signals = (Signal("c", range=2.5, resolution=0.02), Signal("k", range=10.0, resolution=0.1),
               Signal("r", range=2.0, resolution=0.02))
    m = learn(DemonstrationSet(signals, demos), random_state=0)
    assert m.weights_[1] == 1.0 and m.kept_[1]
    assert m.variability_[1] == pytest.approx(0.1)  # floored at its resolution, not 0
    assert m.weights_[1] > m.weights_[0] > m.weights_[2]
    assert _all_finite(m) and _covariances_positive_definite(m)
    np.testing.assert_allclose(m.retrieve(40)[:, 1], 7.0, atol=1e-6)


def test_every_signal_constant_still_learns():
    demos = [Demonstration(np.arange(12) / 15.0, np.tile([1.0, -3.0], (12, 1))) for _ in range(3)]
    m = learn(DemonstrationSet((Signal("a"), Signal("b")), demos))
    np.testing.assert_array_equal(m.weights_, [1.0, 1.0])
    assert _all_finite(m) and _covariances_positive_definite(m)
    assert np.isfinite(m.score(demos[0])) and m.belongs(demos[0])


@pytest.mark.parametrize("lengths", [[10, 10, 10], [10, 400], [3, 3], [11, 60, 250]])
def test_states_are_capped_by_the_shortest_demonstration(lengths):
    rng = np.random.default_rng(len(lengths))
    demos = [_demo(n, rng, curve, curve) for n in lengths]
    m = learn(DemonstrationSet((Signal("a", range=2.5, resolution=0.02),
                                Signal("b", range=2.5, resolution=0.02)), demos))
    cap = max_supported_states(lengths, int(m.kept_.sum()))
    assert 1 <= m.n_states_ <= cap <= max(1, min(lengths) // 2)
    assert max(m.bic_) <= cap
    assert _all_finite(m) and all(np.isfinite(m.score(d)) for d in demos)


def test_weights_do_not_depend_on_units():
    """40 signals over scales 1e-4 .. 1e4: the same signal in m or in mm gets the same weight."""
    rng = np.random.default_rng(3)
    scales = 10.0 ** np.arange(-4, 5, dtype=float)
    n_signals = 40
    base = []
    for _ in range(4):
        n = int(rng.integers(50, 80))
        s = np.linspace(0, 1, n)
        base.append(np.column_stack([np.sin(2 * np.pi * s + j) * (1 + 0.1 * j * rng.normal())
                                     for j in range(n_signals)]))
    unit = np.array([scales[j % len(scales)] for j in range(n_signals)])

    def fitted(factor: np.ndarray) -> TaskModel:
        signals = tuple(Signal(f"s{j}", range=3.0 * f, resolution=0.02 * f)
                        for j, f in enumerate(factor))
        demos = [Demonstration(np.arange(len(v)) / 15.0, v * factor) for v in base]
        return learn(DemonstrationSet(signals, demos), random_state=0, max_states=4)

    plain, scaled = fitted(np.ones(n_signals)), fitted(unit)
    assert np.all((scaled.weights_ >= 0) & (scaled.weights_ <= 1)) and _all_finite(scaled)
    np.testing.assert_allclose(scaled.weights_, plain.weights_, atol=1e-6)
    np.testing.assert_allclose(scaled.variability_ / unit, plain.variability_, rtol=1e-6)


@pytest.mark.parametrize("factor", [1e-300, 1e-160, 1e90])
def test_weights_survive_extreme_scales(factor):
    """Squares of such values under- or overflow; d_i is computed in standardised units."""
    rng = np.random.default_rng(9)
    demos = [_demo(40, rng, curve, noise, constant) for _ in range(3)]
    signals = (Signal("c", range=2.5, resolution=0.02), Signal("r", range=2.0, resolution=0.02),
               Signal("k", range=1.0, resolution=0.01))
    plain = learn(DemonstrationSet(signals, demos))
    scaled = learn(DemonstrationSet(
        tuple(Signal(s.name, s.group, s.range * factor, s.resolution * factor) for s in signals),
        [Demonstration(d.t, d.values * factor) for d in demos]))
    assert _all_finite(scaled)
    np.testing.assert_allclose(scaled.weights_, plain.weights_, atol=1e-6)
    assert scaled.weights_[1] == 0.0 and scaled.weights_[2] == 1.0


def test_repeated_samples_and_identical_demonstrations():
    """A demonstrator who pauses (runs of identical rows) and demonstrates twice alike."""
    s = np.repeat(np.linspace(0, 1, 15), 3)  # every sample three times
    values = np.column_stack([np.sin(2 * np.pi * s), np.cos(np.pi * s)])
    demos = [Demonstration(np.arange(len(s)) / 15.0, values.copy()) for _ in range(3)]
    m = learn(DemonstrationSet((Signal("a", range=2.5, resolution=0.02),
                                Signal("b", range=2.5, resolution=0.02)), demos))
    assert _all_finite(m) and _covariances_positive_definite(m)
    assert np.all(m.weights_ > 0.5)


@pytest.mark.parametrize("backend", ["closed-form", "daqp"])
def test_a_stretched_arm_reaching_beyond_its_length(hoap2, backend):
    """Arms straight ahead (a singular configuration: J has no row along the arm), hand targets
    far beyond reach along the arm: finite, within the limits, reported infeasible."""
    N = 30
    start = np.zeros(hoap2.n)
    x0 = hoap2.forward(start)
    assert np.linalg.matrix_rank(hoap2.jacobian(start)[:3], tol=1e-9) < 3
    x_d = np.tile(x0 + np.tile([0.3, 0.0, 0.0], 2), (N, 1))  # 0.3 m further out along x
    weights = TaskWeights(np.full(hoap2.n, 1e-3), np.ones(hoap2.m), np.full(hoap2.n, 3.0),
                          np.full(hoap2.m, 0.4))
    rep = reproduce(hoap2, Desired(np.tile(start, (N, 1)), x_d), weights, backend=backend,
                    start=start)
    assert np.all(np.isfinite(rep.theta)) and np.all(np.isfinite(rep.x))
    assert not rep.feasible and 0 <= rep.H <= 1
    assert rep.joint_limit_violation <= 1e-9
    # the straight arm is already as close as it can get: it must not flail
    assert np.abs(np.diff(rep.theta, axis=0)).max() < 0.05


def test_same_data_and_seed_same_bytes_through_the_command_line(tmp_path, capfd):
    """A degenerate folder (a constant column, 10 to 40 samples) learnt twice with --seed: once
    by the console script in a new process, once in this one (and each model inspected by the
    other way), so that no state of one process can make the two agree."""
    rng = np.random.default_rng(5)
    demos = [_demo(int(n), rng, curve, constant, noise) for n in (10, 25, 40)]
    save_demo_folder(DemonstrationSet((Signal("c", range=2.5, resolution=0.02), Signal("k"),
                                       Signal("r", range=2.0, resolution=0.02)), demos),
                     tmp_path / "demos")
    outputs = []
    for k, (learn_by, inspect_by) in enumerate([(console, in_process), (in_process, console)]):
        model = tmp_path / f"m{k}.model"
        learned = _by(learn_by, capfd, "learn", str(tmp_path / "demos"), "--out", str(model),
                      "--seed", "11")
        assert learned.returncode == 0, learned.stderr
        inspected = _by(inspect_by, capfd, "inspect", str(model), "--json")
        assert inspected.returncode == 0, inspected.stderr
        outputs.append((model.read_bytes(), inspected.stdout))
    assert outputs[0] == outputs[1]
    summary = json.loads(outputs[0][1])
    assert "NaN" not in outputs[0][1] and "Infinity" not in outputs[0][1]
    assert next(s for s in summary["signals"] if s["name"] == "k")["weight"] == 1.0


def _by(way, capfd, *argv: str):
    """``argv`` run by ``way`` (:func:`console` or :func:`in_process`)."""
    return way(*argv) if way is console else way(capfd, *argv)
