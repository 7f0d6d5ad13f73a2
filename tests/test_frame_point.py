"""The frame-point kind (``<frame>_pos_<axis>``, group ``frame``): any frame's path, learnt
and reproduced.

The elbow swing (:func:`elbow_demos`): five demonstrations on the Panda in which the hand
moves a little while the elbow (``panda_link4``) swings through the arm's null space, each
a joint path with its own spread and timing. A model learnt from the hand's and the
elbow's paths reproduces both; one learnt from the hand's path alone keeps the hand and
leaves the elbow where the steps of Eq. 13 put it.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from oc_imitation.demonstrations import Demonstration, DemonstrationSet, Signal
from oc_imitation.demonstrations.kinds import KINDS, FramePosition, Recording, kind_of
from oc_imitation.demonstrations.kinds.frame_point import FramePoint
from oc_imitation.imitate.dispatch import reproduce_on_robot
from oc_imitation.imitate.reproduction import APPROACH
from oc_imitation.kinematics.robot import Robot
from oc_imitation.model import TaskModel

from .support.robots import PANDA, erd
from .support.synthetic_demos import warp

HAND, ELBOW = "panda_hand_tcp", "panda_link4"
ARM = 7  # the Panda's arm joints (the fingers follow)
RATE_HZ, DURATION = 30.0, 3.0
#: How far the elbow swings through the hand's null space [rad], and the spread of the
#: demonstrations' end postures [rad].
SWING, SPREAD = 0.6, 0.03
NOISE = 0.001  # tracker noise [m]


def test_the_frame_point_kind_parses_measures_labels_and_is_registered(hoap2) -> None:
    sig = Signal("r_forearm_pos_z", "frame", 1.0, 0.001)
    assert isinstance(sig.kind, FramePoint) and any(isinstance(k, FramePoint) for k in KINDS)
    assert (sig.end_effector, sig.axis, sig.relative_to) == ("r_forearm", "z", None)
    assert not sig.kind.hand_path  # no description Sec. 3 chooses between
    assert sig.kind.label(sig.name, sig.parts) == "R pos z"
    for name in ("_pos_x", "elbow_pos_q", "elbow_x"):  # no frame, no axis, no tag
        assert not isinstance(kind_of(name, "frame")[0], FramePoint)
    # its name is not a hand's: a hand signal of the same name stays a hand position
    assert isinstance(kind_of("r_forearm_pos_z", "hand")[0], FramePosition)
    frames = {"r_forearm": np.arange(6.0).reshape(2, 3)}
    np.testing.assert_array_equal(
        sig.kind.measure(sig.name, sig.parts, Recording({}, frames, {}, "object")), [2, 5])
    # the frame's z row, after both hands' rows, on a robot that stacks the frame
    robot = Robot(hoap2.model, ["r_hand", "l_hand", "r_forearm"])
    assert sig.kind.task_row(sig.parts, robot, {"r_forearm": "r_forearm"}) == 8
    assert sig.kind.task_row(sig.parts, robot, {"r_hand": "r_hand"}) is None


@pytest.mark.parametrize("compiled", [True, False])
def test_the_frame_points_rows_are_its_position_and_their_jacobian_matches_finite_differences(
        compiled) -> None:
    """Central differences of the rows the kind names, at 5 seeded postures: all 5 agree."""
    robot = Robot.from_urdf(erd(PANDA), [HAND, ELBOW], compiled=compiled)
    frames = {HAND: HAND, ELBOW: ELBOW}
    sigs = [Signal(f"{ELBOW}_pos_{a}", "frame") for a in "xyz"]
    rows = [s.kind.task_row(s.parts, robot, frames) for s in sigs]
    rng = np.random.default_rng(0)
    h = 1e-6
    for _ in range(5):
        q = rng.uniform(robot.lower, robot.upper)
        x, J = robot.forward_and_jacobian(q)
        fd = np.column_stack([(robot.forward(q + h * e)[rows] - robot.forward(q - h * e)[rows])
                              / (2 * h) for e in np.eye(robot.n)])
        np.testing.assert_allclose(J[rows], fd, atol=1e-7)
        # the rows are the frame's position, by Pinocchio on data of its own
        data = robot.model.createData()
        pin.framesForwardKinematics(robot.model, data, q)
        np.testing.assert_allclose(x[rows], data.oMf[robot.model.getFrameId(ELBOW)].translation,
                                   atol=1e-12)


def _swing_direction(robot: Robot, q: np.ndarray) -> np.ndarray:
    """The arm's joint direction (n,) that leaves the hand still and moves the elbow most."""
    x, J = robot.forward_and_jacobian(q)
    hand, elbow = J[robot.frame_rows(HAND), :ARM], J[robot.frame_rows(ELBOW), :ARM]
    null = np.linalg.svd(hand)[2][3:].T  # (7, 4)
    v = null @ np.linalg.svd(elbow @ null)[2][0]
    return np.r_[v / np.linalg.norm(v), np.zeros(robot.n - ARM)]


def elbow_demos(robot: Robot, n_demos: int = 5, seed: int = 0) -> list[np.ndarray]:
    """Joint paths (T, n): from the middle of the ranges, the elbow swung by :data:`SWING` and
    the hand moved 10 cm sideways, each end posture spread by :data:`SPREAD`, time-warped."""
    rng = np.random.default_rng(seed)
    qa = robot.middle()
    J = robot.forward_and_jacobian(qa)[1][robot.frame_rows(HAND)]
    sideways = np.linalg.pinv(J) @ np.array([0.0, 0.1, 0.0])
    qb = qa + SWING * _swing_direction(robot, qa) + sideways
    t = np.arange(int(DURATION * RATE_HZ) + 1) / RATE_HZ
    paths = []
    for _ in range(n_demos):
        s = warp(t / t[-1], rng.uniform(-0.1, 0.1))
        u = s * s * (3 - 2 * s)
        end = qb + np.r_[rng.normal(0.0, SPREAD, ARM), np.zeros(robot.n - ARM)]
        paths.append(qa + u[:, None] * (end - qa))
    return paths


def _demo_set(robot: Robot, paths: list[np.ndarray], elbow: bool) -> DemonstrationSet:
    """The hand's path and, with ``elbow``, the elbow's, as the tracker records them."""
    rng = np.random.default_rng(1)
    signals = [Signal(f"{HAND}_{a}", "hand", 1.0, 0.001) for a in "xyz"]
    if elbow:
        signals += [Signal(f"{ELBOW}_pos_{a}", "frame", 1.0, 0.001) for a in "xyz"]
    demos = []
    for theta in paths:
        x = np.array([robot.forward(q) for q in theta])[:, :len(signals)]
        t = np.arange(len(theta)) / RATE_HZ
        demos.append(Demonstration(t, x + rng.normal(0.0, NOISE, x.shape)))
    return DemonstrationSet(tuple(signals), demos, RATE_HZ)


@pytest.fixture(scope="module", params=[0, 1, 2])
def swing(request):
    """The demonstrations' robot and mean paths, and the two reproductions' (with, without),
    for each of three seeds of the demonstrations."""
    robot = Robot.from_urdf(erd(PANDA), [HAND, ELBOW])
    paths = elbow_demos(robot, seed=request.param)
    mean = np.mean([[robot.forward(q) for q in theta] for theta in paths], axis=0)
    start = dict(zip(robot.joint_names[:ARM], robot.middle()[:ARM].tolist(), strict=True))
    runs = {}
    for elbow in (True, False):
        model = TaskModel().fit(_demo_set(robot, paths, elbow))
        runs[elbow] = reproduce_on_robot(model, erd(PANDA), start=start)
    return robot, mean, runs


def _after_approach(x: np.ndarray, mean: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``x`` (N, m) and the demonstrations' mean (T, m) at the same phases, past the approach."""
    phase = np.linspace(0.0, 1.0, len(x))
    at = np.column_stack([np.interp(phase, np.linspace(0.0, 1.0, len(mean)), c) for c in mean.T])
    keep = phase >= APPROACH
    return x[keep], at[keep]


def test_a_learnt_elbow_path_is_reproduced_and_without_it_the_elbow_strays(swing) -> None:
    """With the frame signals the elbow keeps within 1 cm RMS of the demonstrations' mean and
    its rows within 5 mm of their targets; without them it strays at least three times as
    far. The hand keeps its path (2 cm RMS) in both. Each of the three seeds."""
    robot, mean, runs = swing
    error = {}
    for elbow, run in runs.items():
        rep, ends = run.result.reproduction, run.placement.robot.end_effectors
        assert ends[:2] == ((HAND, ELBOW) if elbow else (HAND,))
        x, m = _after_approach(rep.x, mean)
        rows = {f: slice(3 * ends.index(f), 3 * ends.index(f) + 3) for f in ends}
        hand = np.linalg.norm(x[:, rows[HAND]] - m[:, :3], axis=1)
        assert np.sqrt(np.mean(hand ** 2)) < 0.02, elbow
        q = rep.theta[-len(x):]
        elbow_x = np.array([_frame(run, ELBOW, qb) for qb in q])
        error[elbow] = float(np.sqrt(np.mean(np.sum((elbow_x - m[:, 3:]) ** 2, axis=1))))
        if elbow:  # the kind's target is tracked: its rows follow the desired path
            x_d = run.result.desired.x_d[-len(x):, rows[ELBOW]]
            assert np.abs(x[:, rows[ELBOW]] - x_d).max() < 5e-3
    assert error[True] < 0.01, error
    assert error[False] > 3 * error[True], error


def _frame(run, frame: str, q: np.ndarray) -> np.ndarray:
    """The position [m] of ``frame`` of the reproduction's robot at its posture ``q``."""
    robot = run.placement.robot
    pin.framesForwardKinematics(robot.model, robot.data, q)
    return robot.data.oMf[robot.model.getFrameId(frame)].translation.copy()
