"""The fused common step (one compiled call per control step) against the general path."""

from __future__ import annotations

import sys

import numpy as np
import pytest

from oc_imitation.control import Desired
from oc_imitation.control.fused import FusedStep, fused_steps
from oc_imitation.control.reproduce import reproduce, reproduce_batch
from tests.test_batched import OFFSETS, _fondue_like, _weights

REPRODUCE = sys.modules["oc_imitation.control.reproduce"]


def _recording(monkeypatch, states: list | None = None) -> list:
    """Record every fused call's result (rows it took, and whether a bound held one).

    ``states`` receives each call's state.
    """
    seen: list = []

    def wrapped(*args, **kwargs):
        step = fused_steps(*args, **kwargs)
        if step is None:
            return None

        class Recorder(FusedStep):
            def __init__(self) -> None:
                pass

            def __call__(self, state, targets, weights):
                out = step(state, targets, weights)
                seen.append(out)
                if states is not None:
                    states.append(state)
                return out
        return Recorder()
    monkeypatch.setattr(REPRODUCE, "fused_steps", wrapped)
    return seen


def _general(monkeypatch) -> None:
    monkeypatch.setattr(REPRODUCE, "fused_steps", lambda *args, **kwargs: None)


@pytest.mark.parametrize("backend", ["closed-form", "daqp"])
@pytest.mark.parametrize("limits", [True, False])
def test_fused_single_reproduction_is_the_general_path_bit_for_bit(hoap2, backend, limits,
                                                                  monkeypatch) -> None:
    theta_d, x_d = _fondue_like(hoap2, OFFSETS)
    seen = _recording(monkeypatch)
    fused = [reproduce(hoap2, Desired(theta_d[b], x_d[b]), _weights(hoap2), backend=backend,
                       limits=limits) for b in range(len(OFFSETS))]
    if not hoap2.compiled:
        pytest.skip("no compiled kernel (Numba missing or switched off)")
    assert sum(int(s.ok.sum()) for s in seen) > 0  # the kernel took steps, and left others
    monkeypatch.undo()
    _general(monkeypatch)
    for b, rep in enumerate(fused):
        ref = reproduce(hoap2, Desired(theta_d[b], x_d[b]), _weights(hoap2), backend=backend,
                        limits=limits)
        assert np.array_equal(rep.theta, ref.theta) and np.array_equal(rep.x, ref.x)
        assert rep.H == ref.H and rep.feasible == ref.feasible


@pytest.mark.parametrize("backend", ["closed-form", "daqp"])
def test_fused_lockstep_takes_bounded_and_damped_rows_as_the_general_path(hoap2, backend,
                                                                         monkeypatch) -> None:
    from oc_imitation.control.limits import JointLimits
    theta_d, x_d = _fondue_like(hoap2, OFFSETS)
    states: list = []
    seen = _recording(monkeypatch, states)
    fused = reproduce_batch(hoap2, Desired(theta_d, x_d), _weights(hoap2), backend=backend)
    if not hoap2.compiled:
        pytest.skip("no compiled kernel (Numba missing or switched off)")
    # out-of-reach pans stretch the arm: steps the true cost rejects are damped
    # (Levenberg-Marquardt) or halved by the kernel, not taken whole
    limits = JointLimits(hoap2.lower, hoap2.upper, hoap2.velocity_limit, 1 / 15)
    assert any((s.ok & (state[3] == 0) & ~np.all(
        s.theta == limits.advance(state[0], s.theta_dot), axis=1)).any()
        for state, s in zip(states, seen, strict=True))
    if backend == "daqp":  # the kernel solved rows held by a bound (the box-QP shortcut)
        assert any((s.ok[:, None] & ((s.theta_dot == s.bounds.lower)
                                     | (s.theta_dot == s.bounds.upper))).any() for s in seen)
    monkeypatch.undo()
    _general(monkeypatch)
    general = reproduce_batch(hoap2, Desired(theta_d, x_d), _weights(hoap2), backend=backend)
    for rep, ref in zip(fused, general, strict=True):
        assert np.abs(rep.theta - ref.theta).max() <= 1e-8
        assert rep.feasible == ref.feasible


def test_fused_step_does_not_apply_to_other_backends(hoap2) -> None:
    from oc_imitation.control.backends import make_solver
    from oc_imitation.control.limits import JointLimits
    limits = JointLimits(hoap2.lower, hoap2.upper, hoap2.velocity_limit, 1 / 15)
    assert fused_steps(hoap2, make_solver("osqp", hoap2.n, hoap2.m), True, limits, True) is None
    assert fused_steps(hoap2, make_solver("daqp", hoap2.n, hoap2.m, compiled=False), True,
                       limits, True) is None

