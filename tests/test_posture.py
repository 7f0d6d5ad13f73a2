"""W(t)'s posture conditioned on the hand target (issue 15): a 3-link planar arm reaches an
object moved between the demonstrations; its joints follow the object, one joint never moves.
"""

from __future__ import annotations

import numpy as np
import pytest

from oc_imitation.demonstrations import Demonstration, DemonstrationSet, Signal
from oc_imitation.imitate import imitate, reproduce_at
from oc_imitation.imitate.imitation import desired_at
from oc_imitation.kinematics.robot import Robot
from oc_imitation.metric.timevarying import correlation_shrinkage, phase_covariance
from oc_imitation.model import TaskModel
from tests.support.planar import planar_chain

LINK = 0.1  # m, each of the three links
STILL = 0.3  # rad, the first joint in every demonstration


@pytest.fixture(scope="module")
def arm(tmp_path_factory) -> Robot:
    return planar_chain(tmp_path_factory.mktemp("planar3"), 3, LINK)


def ik(hand: np.ndarray) -> np.ndarray:
    """Joints (STILL, q2, q3) putting the 3-link arm's hand at ``hand`` (n, 2), elbow down."""
    tip = LINK * np.array([np.cos(STILL), np.sin(STILL)])
    r = hand - tip
    c3 = np.clip((np.sum(r**2, axis=1) - 2 * LINK**2) / (2 * LINK**2), -1.0, 1.0)
    q3 = np.arccos(c3)
    q2 = np.arctan2(r[:, 1], r[:, 0]) - np.arctan2(LINK * np.sin(q3), LINK * (1 + c3)) - STILL
    return np.column_stack([np.full(len(hand), STILL), q2, q3])


CENTRE = np.array([0.17, 0.12])
SPREAD = 0.03


def reach_set(seed: int = 0, n_demos: int = 5) -> DemonstrationSet:
    """The hand goes from a fixed start to the object, rests on it, and comes back; the object
    is somewhere else in each demonstration; the joints follow it, the first one stays."""
    rng = np.random.default_rng(seed)
    start = np.array([0.2, 0.0])
    demos = []
    for _ in range(n_demos):
        obj = CENTRE + rng.uniform(-SPREAD, SPREAD, 2)
        n = int(rng.integers(80, 100))
        s = np.linspace(0.0, 1.0, n)
        go = np.clip(s / 0.4, 0.0, 1.0) - np.clip((s - 0.7) / 0.3, 0.0, 1.0)
        smooth = 3 * go**2 - 2 * go**3
        hand = start + smooth[:, None] * (obj - start)
        q = ik(hand) + rng.normal(0.0, 0.001, (n, 3))
        hand3 = np.column_stack([hand, np.zeros(n)]) + rng.normal(0.0, 0.001, (n, 3))
        rel = hand3 - np.r_[obj, 0.0]
        demos.append(Demonstration(t=s * n / 15.0, values=np.column_stack([q, hand3, rel])))
    signals = (*(Signal(f"j{i}", "joint", 6.2, 0.005) for i in (1, 2, 3)),
               *(Signal(f"hand_{a}", "hand", 0.2, 0.005) for a in "xyz"),
               *(Signal(f"hand_rel_{a}", "relative", 0.2, 0.005) for a in "xyz"))
    return DemonstrationSet(signals=signals, demos=demos, rate_hz=15.0)


@pytest.fixture(scope="module")
def reaching(arm):
    model = TaskModel(max_states=8, random_state=0, weights="time-varying").fit(reach_set(seed=1))
    imitation = imitate(model, arm, 90, 1 / 15, "daqp")
    new = np.r_[CENTRE + [SPREAD, -SPREAD], 0.0]  # a corner of the demonstrated spread
    rel = [imitation.names.index(f"hand_rel_{a}") for a in "xyz"]
    grasp = int(np.argmin(np.linalg.norm(imitation.retrieved[:, rel], axis=1)))
    return imitation, new, grasp


def test_the_conditioned_posture_puts_the_hand_on_the_moved_object(arm, reaching):
    imitation, new, grasp = reaching
    desired, _ = desired_at(imitation, new)
    unconditioned, _ = desired_at(imitation._replace(covariance=None), new)
    hand = arm.forward(desired.theta_d[grasp])
    before = arm.forward(unconditioned.theta_d[grasp])
    target = desired.x_d[grasp]
    # the retrieved posture alone puts the hand where the demonstrations' objects were on average
    assert np.linalg.norm(before - target) > 0.03
    # conditioned on the hand at the new object, it puts the hand (nearly) there: the part left
    # is in the direction the five demonstrations varied the posture least (R of the docstring)
    assert np.linalg.norm(hand - target) < 0.2 * np.linalg.norm(before - target)
    # the joint the demonstrations never moved keeps its angle; the others take the displacement
    change = desired.theta_d[grasp] - unconditioned.theta_d[grasp]
    assert abs(change[arm.joint_index("j1")]) < 0.01
    assert np.abs(change[[arm.joint_index("j2"), arm.joint_index("j3")]]).max() > 0.1
    # with the object where it was, the posture only loses the retrieval's own mismatch
    home, _ = desired_at(imitation, None)
    same, _ = desired_at(imitation._replace(covariance=None), None)
    gap = [np.linalg.norm([arm.forward(q) for q in d.theta_d] - home.x_d, axis=1)
           for d in (home, same)]
    assert gap[0].max() <= gap[1].max() + 1e-6


def test_the_reproduction_reaches_the_moved_object_where_eq6_stopped_short(reaching):
    imitation, new, grasp = reaching
    reached = reproduce_at(imitation, new).reproduction.x[grasp]
    short = reproduce_at(imitation._replace(covariance=None), new).reproduction.x[grasp]
    target = desired_at(imitation, new)[0].x_d[grasp]
    error, before = np.linalg.norm(reached - target), np.linalg.norm(short - target)
    assert error < 0.5 * before


def test_constant_weights_do_not_condition_the_posture(arm, reaching):
    imitation, new, grasp = reaching
    model_free = imitate(TaskModel(max_states=8, random_state=0).fit(reach_set(seed=1)), arm,
                         90, 1 / 15, "daqp")
    assert model_free.covariance is None and imitation.covariance is not None
    # zero covariance (nothing varied): the posture stays the retrieved one, no NaN
    still = imitation._replace(covariance=np.zeros_like(imitation.covariance))
    desired, _ = desired_at(still, new)
    unconditioned, _ = desired_at(imitation._replace(covariance=None), new)
    np.testing.assert_allclose(desired.theta_d, unconditioned.theta_d, atol=1e-12)


def test_phase_covariance_is_the_pooled_covariance_with_the_shared_motion_removed():
    rng = np.random.default_rng(3)
    offsets = rng.normal(0.0, 1.0, (4, 2))
    demos, labels = [], []
    for j, off in enumerate(offsets):
        n = 10 + 3 * j
        tau = (np.arange(n) + 0.5) / n
        shared = np.column_stack([2.0 * tau, -tau])  # every demonstration moves alike
        demos.append(np.vstack([np.zeros((5, 2)), off + shared]))
        labels.append(np.r_[np.zeros(5, int), np.ones(n, int)])
    cov = phase_covariance(demos, labels, 3)
    sample = np.cov(offsets.T, bias=True)
    # each demonstration's residual is its offset from the others' mean, constant in the phase
    centred = offsets - offsets.mean(axis=0)
    lam = correlation_shrinkage(np.einsum("ja,jb->jab", centred, centred))
    assert 0.0 < lam < 1.0
    assert np.allclose(np.diag(cov[1]), np.diag(sample), atol=1e-12)  # the variances stay
    assert np.isclose(cov[1][0, 1], (1.0 - lam) * sample[0, 1], atol=1e-12)
    assert np.allclose(cov[0], 0.0) and np.allclose(cov[2], 0.0)  # no spread; no one there


def _shrinkage_draws(truth: np.ndarray, J: int, n_draws: int, seed: int):
    """Intensities of ``n_draws`` sets of J Gaussian samples of correlation ``truth``, the best
    intensity in hindsight (the Monte Carlo minimiser of the shrunk correlations' squared
    error), and the mean squared errors of the shrunk and the sample correlations."""
    rng = np.random.default_rng(seed)
    off = ~np.eye(len(truth), dtype=bool)
    X = rng.normal(size=(n_draws, J, len(truth))) @ np.linalg.cholesky(truth).T
    lams, rs = [], []
    for x in X:
        C = np.einsum("ja,jb->jab", x, x)
        lams.append(correlation_shrinkage(C))
        S = C.mean(axis=0)
        rs.append((S / np.sqrt(np.outer(np.diag(S), np.diag(S))))[off])
    lam, r = np.array(lams), np.array(rs)
    best = np.sum((r - truth[off]) * r) / np.sum(r**2)
    shrunk = np.mean(np.sum(((1 - lam)[:, None] * r - truth[off]) ** 2, axis=1))
    sample = np.mean(np.sum((r - truth[off]) ** 2, axis=1))
    return lam, best, shrunk, sample


TRUTH = np.array([[1.0, 0.6, 0.3, 0.0], [0.6, 1.0, 0.5, -0.2],
                  [0.3, 0.5, 1.0, 0.1], [0.0, -0.2, 0.1, 1.0]])


def test_correlation_shrinkage_estimates_the_best_intensity_and_lowers_the_error():
    # five demonstrations of four joints: a sample correlation is mostly noise
    lam, best, shrunk, sample = _shrinkage_draws(TRUTH, 5, 600, seed=0)
    assert abs(lam.mean() - best) < 0.15
    assert shrunk < 0.75 * sample
    # many demonstrations: the sample correlations are right, nothing left to shrink
    lam, best, shrunk, sample = _shrinkage_draws(TRUTH, 300, 100, seed=1)
    assert lam.mean() < 0.05 and shrunk <= 1.05 * sample
    # no correlation at all: (nearly) all of it is noise
    lam, *_ = _shrinkage_draws(np.eye(4), 5, 300, seed=2)
    assert lam.mean() > 0.7
    # two demonstrations: their residuals about their mean are opposite, correlation +-1
    x = np.random.default_rng(3).normal(size=(1, 4))
    assert correlation_shrinkage(np.einsum("ja,jb->jab", np.r_[x, -x], np.r_[x, -x])) == 1.0


def test_the_conditioned_posture_reaches_corners_five_postures_did_not_span(arm):
    """Five demonstrated postures of a reach, conditioned on the hand at the spread's corners:
    the sample covariance of five postures is too tight where they happened to line up (the
    hand stopped up to 6 mm short of corners the arm reaches, on these seeds); with its
    correlations shrunk, the posture puts the hand there to the target's own uncertainty
    (resolution / sqrt(5) = 2.2 mm)."""
    gaps = []
    for seed in range(4):
        model = TaskModel(max_states=8, random_state=0, weights="time-varying").fit(
            reach_set(seed=seed))
        imitation = imitate(model, arm, 90, 1 / 15, "daqp")
        rel = [imitation.names.index(f"hand_rel_{a}") for a in "xyz"]
        grasp = int(np.argmin(np.linalg.norm(imitation.retrieved[:, rel], axis=1)))
        for corner in ([1, -1], [-1, 1], [1, 1], [-1, -1]):
            desired, _ = desired_at(imitation, np.r_[CENTRE + SPREAD * np.array(corner), 0.0])
            gaps.append(np.linalg.norm(arm.forward(desired.theta_d[grasp]) - desired.x_d[grasp]))
    assert max(gaps) < 0.003


def test_a_coordinate_two_objects_tie_on_follows_the_object_the_others_single_out(arm):
    """Two objects whose y offset was the same in every demonstration: y relative to either is
    invariant (weight 1 both) while x tells them apart (relative to ``a`` first, to ``b`` after).
    Chosen coordinate by coordinate, y would stay with ``a`` (ties: the first) and miss ``b``
    moved on its own; chosen by the object's mean weight (Sec. 3), y follows ``b`` late."""
    from oc_imitation.imitate import Imitation
    from oc_imitation.metric.timevarying import object_over_time

    N = 120
    signals = tuple(Signal(f"hand{rel}_{a}", "relative" if rel else "hand", 0.2, 0.005)
                    for rel in ("", "_rel_a", "_rel_b") for a in "xyz")
    late = np.arange(N) >= N // 2
    W = np.zeros((N, 9))
    W[:, 3:6] = 1.0  # relative to a: invariant early; late only y, z (their offset did not vary)
    W[late, 3] = 0.0
    W[:, 6:9] = 1.0  # relative to b: invariant late; early only y, z
    W[~late, 6] = 0.0
    np.testing.assert_array_equal(object_over_time([W[:, 3:6], W[:, 6:9]]), late.astype(int))
    objects = {"a": np.array([0.15, 0.10, 0.0]), "b": np.array([0.20, 0.05, 0.0])}
    imitation = Imitation(arm, signals, {"hand": "hand"}, np.zeros(9), np.zeros(9),
                          np.zeros((N, 9)), [], np.zeros((N, 9)), objects, 1 / 15, "daqp",
                          weights_over_time=W)
    moved = {"a": objects["a"] + [0.0, 0.03, 0.0], "b": objects["b"] - [0.0, 0.03, 0.0]}
    desired, _ = desired_at(imitation, moved)
    y = arm.end_effectors.index("hand") * 3 + 1
    # away from the switch (smoothed over one phase), each coordinate is its object's
    np.testing.assert_allclose(desired.x_d[:N // 4, y], moved["a"][1], atol=1e-9)
    np.testing.assert_allclose(desired.x_d[-N // 4:, y], moved["b"][1], atol=1e-9)
    np.testing.assert_allclose(desired.x_d[-N // 4:, y - 1], moved["b"][0], atol=1e-9)


def test_object_over_time_takes_the_mean_over_coordinates_ties_to_the_first():
    from oc_imitation.metric.timevarying import object_over_time

    a = np.array([[1.0, 0.0], [0.5, 0.5], [0.2, 0.2]])
    b = np.array([[0.6, 0.6], [0.5, 0.5], [1.0, 0.9]])
    np.testing.assert_array_equal(object_over_time([a, b]), [1, 0, 1])
    assert object_over_time([]).shape == (0,)


def test_the_conditioning_trusts_the_target_to_the_resolution_over_sqrt_demos(arm, reaching):
    """The posterior's mode is stationary: theta - theta_d = Sigma J^T R^-1 (x_d - FK(theta)),
    with R = (resolution / sqrt(n_demos))^2 (the target is a median over the demonstrations),
    not the resolution of one sample; checked at the grasp from the returned posture."""
    imitation, new, grasp = reaching
    assert imitation.n_demos == 5
    desired, _ = desired_at(imitation, new)
    prior, _ = desired_at(imitation._replace(covariance=None), new)
    theta, target = desired.theta_d[grasp], desired.x_d[grasp]
    x, J = arm.forward_and_jacobian(theta)
    cols = [imitation.names.index(f"j{i}") for i in (1, 2, 3)]
    S = imitation.covariance[grasp][np.ix_(cols, cols)]
    gap = target - x
    for n_demos, same in ((5, True), (1, False)):
        R_inv = n_demos / 0.005 ** 2
        predicted = S @ J.T @ gap * R_inv
        assert np.allclose(theta - prior.theta_d[grasp], predicted, rtol=1e-4, atol=1e-9) is same


def test_object_over_time_breaks_a_tie_of_saturated_weights_by_the_spread():
    """Both objects' descriptions at weight 1 (f saturated): the one that varied less across
    the demonstrations is the hand's; without the spreads the tie goes to the first; a clear
    difference in weight is never overruled by the spread."""
    from oc_imitation.metric.timevarying import WEIGHT_TIE, object_over_time

    a = np.array([[1.0, 1.0], [1.0, 1.0], [1.0, 1.0]])
    b = np.array([[1.0, 1.0], [1.0, 1.0 - WEIGHT_TIE], [0.5, 0.5]])
    var_a = np.full((3, 2), 0.04 ** 2)  # 3 of 5 demos alike by chance: large spread of all 5
    var_b = np.full((3, 2), 0.01 ** 2)
    np.testing.assert_array_equal(object_over_time([a, b]), [0, 0, 0])
    np.testing.assert_array_equal(object_over_time([a, b], [var_a, var_b]), [1, 1, 0])
    np.testing.assert_array_equal(object_over_time([a, b], [var_b, var_a]), [0, 0, 0])


def _swept(arm: Robot, upper_j3: float | None = None):
    """A hand-made W(t) imitation of the 3-link arm whose posture the demonstrations varied
    widely (0.6 rad in j2 and j3, j1 never), its hand target swept 20 cm sideways while the
    retrieved posture stays put: the conditioned posture must follow the target."""
    import copy

    from oc_imitation.imitate import Imitation

    if upper_j3 is not None:
        arm = copy.copy(arm)
        arm.upper = arm.upper.copy()
        arm.upper[arm.joint_index("j3")] = upper_j3
    N = 60
    signals = tuple(Signal(f"j{i}", "joint", 6.2, 0.005) for i in (1, 2, 3))
    cov = np.tile(np.diag([0.0, 0.6**2, 0.6**2]), (N, 1, 1))
    prior = np.tile([STILL, 0.0, 0.05], (N, 1))  # nearly straight
    x_d = np.tile(arm.forward(prior[0]), (N, 1))
    x_d[:, 0] -= 0.08
    x_d[:, 1] += np.linspace(-0.1, 0.1, N)
    imitation = Imitation(arm, signals, {"hand": "hand"}, np.zeros(3), np.zeros(3),
                          np.zeros((N, 3)), [], np.zeros((N, 3)), {"o": np.zeros(3)}, 1 / 15,
                          "daqp", weights_over_time=np.ones((N, 3)), covariance=cov, n_demos=5)
    return arm, imitation, prior, x_d


@pytest.mark.parametrize("upper_j3", [None, 1.8])
def test_the_conditioned_posture_follows_one_mode_of_the_posterior_in_time(arm, upper_j3):
    """Several postures put the hand on each target (elbow up or down, the long way round):
    Gauss-Newton from the prior at each instant on its own leapt to the limits (6.2 rad in one
    sample) and stayed there, 20 cm off. The posture must change between two samples by no
    more than the robot moves in one control period (v dt), and each instant must be a mode
    of its own posterior: theta - theta_d = Sigma J^T (R^-1 (x_d - FK(theta)) - mu e_j), with
    mu >= 0 the multiplier of a joint held at its upper limit (the bounded problem's KKT)."""
    from oc_imitation.imitate.imitation import joint_covariance
    from oc_imitation.imitate.posture import conditioned_posture

    arm, imitation, prior, x_d = _swept(arm, upper_j3)
    resolution = 0.002
    theta = conditioned_posture(arm, prior, joint_covariance(imitation), x_d, [0, 1, 2],
                                np.full(3, resolution), imitation.dt)
    v_dt = arm.velocity_limit * imitation.dt
    assert np.all(np.abs(np.diff(theta, axis=0)) <= v_dt)
    assert np.all((theta >= arm.lower) & (theta <= arm.upper))
    S = imitation.covariance[0]
    j3 = arm.joint_index("j3")
    n_held = 0
    for t in range(len(theta)):
        x, J = arm.forward_and_jacobian(theta[t])
        pull = S @ J.T @ (x_d[t] - x) / resolution**2
        if theta[t, j3] >= arm.upper[j3] - 1e-12:  # held: a multiplier mu >= 0 closes the gap
            n_held += 1
            mu = (pull - (theta[t] - prior[t]))[j3] / S[j3, j3]
            assert mu >= 0
            pull[j3] -= S[j3, j3] * mu
        np.testing.assert_allclose(theta[t] - prior[t], pull, rtol=1e-4, atol=1e-6)
    # free, the hand reaches every target; bounded, the limit holds part of the sweep
    if upper_j3 is None:
        hand = np.array([arm.forward(q) for q in theta])
        assert np.linalg.norm(hand - x_d, axis=1).max() < 2 * resolution
    else:
        assert 0 < n_held < len(theta)


def _energy(arm: Robot, q: np.ndarray, prior: np.ndarray, S_pinv: np.ndarray,
            target: np.ndarray, rows: list[int], resolution: float) -> float:
    """E(theta) of conditioned_posture's docstring, from the robot's own FK."""
    gap = (target - arm.forward(q))[rows]
    return float((q - prior) @ S_pinv @ (q - prior) + gap @ gap / resolution**2)


def test_a_fold_of_the_posterior_is_spread_over_the_samples_before_it(arm):
    """The target swept across the workspace ends the mode the posture follows (a fold: no
    nearby posture puts the hand there at the next sample): the posture jumped 1.06 rad
    (3.2 v dt) in one sample, and the jerk-limited stream through the postures fell 0.72 s
    behind their clock. Now the samples before the fold are one run, steps within FOLD_SPEED
    v dt changing by at most FOLD_STEP_CHANGE v dt from one to the next; every other sample
    is still a mode of its posterior (L-BFGS-B from it finds no lower energy within the joint
    limits), and the stream keeps the clock."""
    from scipy.optimize import minimize

    from oc_imitation.imitate.dispatch import max_lag
    from oc_imitation.imitate.posture import FOLD_SPEED, FOLD_STEP_CHANGE, conditioned_posture
    from oc_imitation.smoothing import smooth

    N, dt, resolution = 60, 1 / 15, 0.002
    S = np.diag([0.0, 0.66**2, 0.66**2])
    prior = np.tile([STILL, 0.97, 1.35], (N, 1))
    x_d = np.zeros((N, 3))
    x_d[:, :2] = np.linspace([0.139, 0.194], [0.066, -0.072], N)
    theta = conditioned_posture(arm, prior, np.tile(S, (N, 1, 1)), x_d, [0, 1, 2],
                                np.full(3, resolution), dt)
    v_dt = arm.velocity_limit * dt
    assert np.all(np.abs(np.diff(theta, axis=0)) <= v_dt)
    S_pinv = np.linalg.pinv(S)
    moving = [arm.joint_index("j2"), arm.joint_index("j3")]

    def is_mode(t: int) -> bool:
        def E(q2: np.ndarray) -> float:
            q = theta[t].copy()
            q[moving] = q2
            return _energy(arm, q, prior[t], S_pinv, x_d[t], [0, 1, 2], resolution)

        best = minimize(E, theta[t, moving], method="L-BFGS-B",
                        bounds=list(zip(arm.lower[moving], arm.upper[moving])))
        return bool(best.fun >= E(theta[t, moving]) * (1 - 1e-6) - 1e-6)

    spread = np.flatnonzero([not is_mode(t) for t in range(N)])
    assert len(spread) >= 3
    np.testing.assert_array_equal(spread, np.arange(spread[0], spread[0] + len(spread)))
    run = theta[spread[0] - 1:spread[-1] + 2]
    assert np.all(np.abs(np.diff(run, axis=0)) <= FOLD_SPEED * v_dt + 1e-12)
    around = theta[spread[0] - 2:spread[-1] + 3]  # the steps into and out of the run
    assert np.all(np.abs(np.diff(around, 2, axis=0)) <= FOLD_STEP_CHANGE * v_dt + 1e-12)
    # under the limits the fold is designed against (FOLD_STEP_CHANGE: full speed within one
    # control step), the stream keeps the controller's clock
    v = arm.velocity_limit
    assert max_lag(smooth(theta, arm, rate_hz=1 / dt, dispatch_hz=50.0, a_max=v / dt,
                          j_max=v / dt ** 2), dt) < 0.02
    hand = np.array([arm.forward(q) for q in theta])
    off = np.flatnonzero(np.linalg.norm(hand - x_d, axis=1) > 2 * resolution)
    assert set(off) <= set(spread)  # the hand leaves the target only while the posture moves


def test_the_conditioned_posture_conditions_on_the_described_rows_only(arm):
    """A hand target only some coordinates of which a description sets (here x): the posture
    puts the hand's x on it and leaves y to the prior (it failed on the rows' shapes)."""
    from oc_imitation.imitate.posture import conditioned_posture

    N, resolution = 5, 0.002
    S = np.tile(np.diag([0.0, 0.3**2, 0.3**2]), (N, 1, 1))
    prior = np.tile([STILL, 0.4, 0.8], (N, 1))
    x_d = np.tile(arm.forward(prior[0]), (N, 1))
    x_d[:, 0] += np.linspace(0.0, 0.03, N)
    x_d[:, 1] = np.nan  # no description sets it: never read
    theta = conditioned_posture(arm, prior, S, x_d, [0], np.full(1, resolution), 1 / 15)
    hand = np.array([arm.forward(q) for q in theta])
    assert np.abs(hand[:, 0] - x_d[:, 0]).max() < resolution
    # the mode of E with the x row alone (KKT: theta - theta_d = S J_x^T R^-1 (x_d - x))
    for t in range(N):
        x, J = arm.forward_and_jacobian(theta[t])
        np.testing.assert_allclose(theta[t] - prior[t],
                                   S[t] @ J[[0]].T @ (x_d[t, [0]] - x[[0]]) / resolution**2,
                                   rtol=1e-4, atol=1e-6)
