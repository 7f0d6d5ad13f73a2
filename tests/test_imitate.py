"""The model as a scikit-learn estimator, the model file's reproduction fields, and the
reduced robot (issue 10)."""

from __future__ import annotations

import numpy as np
import pytest
from sklearn.base import clone
from sklearn.exceptions import NotFittedError

from oc_imitation.demonstrations import Demonstration, DemonstrationSet, Signal
from oc_imitation.imitate import desired_at, imitate
from oc_imitation.kinematics.robot import Robot
from oc_imitation.model import TaskModel
from oc_imitation.resources import robot_path


def test_taskmodel_is_a_scikit_learn_estimator() -> None:
    m = TaskModel(max_states=7, random_state=3)
    assert clone(m).get_params() == m.get_params()
    assert m.set_params(n_restarts=4).n_restarts == 4
    assert repr(m) == "TaskModel(max_states=7, n_restarts=4, random_state=3)"
    for call in (lambda: m.score(np.zeros((5, 2))), lambda: m.retrieve(10),
                 lambda: m.save("never.npz"), m.summary):
        with pytest.raises(NotFittedError, match="not fitted"):
            call()


def _pan_set(pans: np.ndarray, seed: int = 0) -> DemonstrationSet:
    """A hand circling an object (a 2 cm circle 3 cm above it) whose place changes between
    demonstrations; the hand's absolute and relative paths are recorded, and the object's
    name is given as the task's object."""
    rng = np.random.default_rng(seed)
    names = [f"r_hand_{a}" for a in "xyz"] + [f"r_hand_rel_{a}" for a in "xyz"]
    signals = tuple(Signal(n, "hand" if "_rel_" not in n else "relative", 0.2, 0.01)
                    for n in names)
    demos = []
    for pan in pans:
        n = int(rng.integers(90, 110))
        phi = np.linspace(0, 6 * np.pi, n)
        rel = np.c_[0.02 * np.cos(phi), 0.02 * np.sin(phi), np.full(n, 0.03)]
        hand = rel + pan
        demos.append(Demonstration(np.arange(n) / 15.0, np.c_[hand, rel]))
    return DemonstrationSet(signals, demos, 15.0, task_object="pan")


def test_model_file_carries_what_a_reproduction_needs(tmp_path) -> None:
    pans = np.array([[0.05, -0.1, 0.0], [0.1, -0.12, 0.0], [0.08, -0.14, 0.0]])
    m = TaskModel(max_states=6).fit(_pan_set(pans))
    np.testing.assert_allclose(m.objects_["pan"], pans.mean(axis=0), atol=1e-12)
    assert m.end_effectors_ == ("r_hand",) and m.rate_hz_ == 15.0
    m.save(tmp_path / "m.npz")
    back = TaskModel.load(tmp_path / "m.npz")
    assert back.end_effectors_ == m.end_effectors_ and list(back.objects_) == ["pan"]
    np.testing.assert_array_equal(back.objects_["pan"], m.objects_["pan"])
    assert (back.rate_hz_, back.duration_) == (m.rate_hz_, m.duration_)
    # the relative description is the invariant one: moving the pan moves the desired hand
    robot = Robot.from_urdf(robot_path("hoap2"), ["r_hand"])
    im = imitate(back, robot, 50, 1 / 15)
    here, there = desired_at(im)[0].x_d, desired_at(im, {"pan": [0.1, -0.1, 0.05]})[0].x_d
    np.testing.assert_allclose(there - here, np.tile([0.1, -0.1, 0.05] - back.objects_["pan"],
                                                     (50, 1)), atol=1e-12)


def test_reduced_robot_locks_the_other_joints() -> None:
    """Locked joints are no variables, and forward kinematics is the full robot's at the
    locked values (a second, independent evaluation)."""
    full = Robot.from_urdf(robot_path("hoap2"), ["r_hand", "l_hand"])
    q = np.linspace(-0.3, 0.3, full.n)
    keep = full.chain_joints("r_hand")
    assert keep == ["r_sfe", "r_saa", "r_shr", "r_eb"]
    small = full.reduced(keep, q)
    assert small.joint_names == keep and small.n == 4
    qr = np.array([0.2, -0.4, 0.1, -0.5])
    q_full = q.copy()
    q_full[[full.joint_index(j) for j in keep]] = qr
    np.testing.assert_allclose(small.forward(qr), full.forward(q_full), atol=1e-12)


def test_time_varying_weights_reach_the_controller_row_by_row() -> None:
    """Room for W(t) (issue 15): per-sample signal weights become per-step controller weights
    of the rows those signals drive, sample for sample."""
    m = TaskModel(max_states=6).fit(_pan_set(np.array([[0.05, -0.1, 0.0], [0.1, -0.12, 0.0]])))
    robot = Robot.from_urdf(robot_path("hoap2"), ["r_hand"])
    im = imitate(m, robot, 40, 1 / 15)
    ramp = np.linspace(0.0, 1.0, 40)[:, None] * im.control_weight[None, :]
    _, constant = desired_at(im)
    _, varying = desired_at(im._replace(control_weight=ramp))
    assert varying.w_x.shape == (40, 3)
    np.testing.assert_allclose(varying.w_x, np.linspace(0, 1, 40)[:, None] * constant.w_x)
