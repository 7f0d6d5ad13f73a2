"""Simulated kinesthetic demonstrations (Sec. 4): a person moving the robot's arms.

There are no recordings of the original HOAP-2, so each demonstration is simulated the way
it was made: the demonstrator backdrives the arms through the task (:mod:`.gestures` says
what the task's invariant is), with the variations of a person:

* each demonstration has its own duration, drawn from ``[simulator] duration``;
* time is warped non-uniformly (a random monotone phase, :func:`time_warp`);
* the gesture carries small, smooth noise (``gesture_noise`` in m on the guided hand paths,
  five times that in rad on the kept posture: a 0.2 m arm);
* the objects are displaced between demonstrations (``[objects.*] spread``, spread evenly
  over the range as a demonstrator would, :func:`_displacements`);
* the stereo tracker of Sec. 4 (colour and skin-colour segmentation, 15 Hz, 10 mm) measures
  the objects *and the hands*: every object and hand position is recorded at ``rate_hz`` with
  Gaussian noise of ``tracking_noise`` (10 mm) per axis and sample, independently for each
  tracked thing, so absolute and relative hand signals are measurements, not forward
  kinematics (a relative signal is the measured hand minus the measured object);
* the joints are simulated at ``sim_rate_hz`` and down-sampled to ``rate_hz`` (the encoders
  are exact to their resolution);
* the demonstrator's stiffness about the posture is drawn per joint and per demonstration,
  log-uniformly in ``[simulator] stiffness`` (the same range for every joint), so which joint
  gives way to a displaced object is decided by the arm's kinematics and chance, not by the
  config (:func:`stiffnesses`).

Guiding the arm is the project's own controller (:func:`~oc_imitation.control.reproduce`,
Eq. 8 s.t. Eq. 7 with joint-limit bounds) with the demonstrator's posture weights: the hand
is held on its target (to 1 mm) and the redundancy left by the 4-DOF arm goes where the
posture is least stiff.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..control.reproduce import Desired, TaskWeights, reproduce
from ..demonstrations.dataset import Demonstration, DemonstrationSet
from ..demonstrations.kinds import FRAME_ROWS, Recording
from ..exceptions import ConfigError
from ..kinematics.robot import Robot
from .config import TaskConfig
from .gestures import Targets

#: How closely the demonstrator holds a guided hand on its target [m] (its rho in Eq. 6).
HAND_TOLERANCE = 1e-3
#: Bounded QP backend of the demonstrator (joint limits are active while guiding).
DEMONSTRATOR_BACKEND = "daqp"
#: Steps the arms are given to settle on the first target before recording starts.
SETTLE_STEPS = 200


def time_warp(u: np.ndarray, amplitude: float, rng: np.random.Generator, n_modes: int = 3) -> np.ndarray:
    r"""Return a random non-uniform monotone time warp of [0, 1] onto itself.

    :math:`s(u) = u + a \sum_k c_k \sin(\pi k u) / (\pi k)` with :math:`\sum_k |c_k| = 1`, so
    :math:`ds/du \ge 1 - a > 0` and :math:`s(0) = 0`, :math:`s(1) = 1`.

    Parameters
    ----------
    u : array, shape (n_samples,)
        Normalised time in [0, 1].
    amplitude : float
        a in [0, 1): 0 is no warping.
    """
    c = rng.uniform(-1.0, 1.0, n_modes)
    c /= max(np.abs(c).sum(), 1e-12)
    k = np.arange(1, n_modes + 1)
    return u + amplitude * (np.sin(np.pi * np.outer(u, k)) / (np.pi * k)) @ c


def smooth_noise(n: int, dims: int, scale: float, rng: np.random.Generator, n_modes: int = 4) -> np.ndarray:
    """Low-frequency noise (random sinusoids, rms about ``scale``), array, shape (n, dims)."""
    if scale == 0.0:
        return np.zeros((n, dims))
    u = np.linspace(0.0, 1.0, n)[:, None, None]
    freq = rng.uniform(0.5, 3.0, (1, dims, n_modes))
    phase = rng.uniform(0.0, 2 * np.pi, (1, dims, n_modes))
    amp = rng.normal(0.0, scale * np.sqrt(2.0 / n_modes), (1, dims, n_modes))
    return (amp * np.sin(2 * np.pi * freq * u + phase)).sum(axis=2)


def stiffnesses(n_joints: int, bounds: tuple[float, float], rng: np.random.Generator) -> np.ndarray:
    """One demonstration's posture stiffness per joint, log-uniform in ``bounds``.

    Returns
    -------
    array, shape (n_joints,)
        Relative stiffnesses (a guided hand's is 1 per mm^2, :data:`HAND_TOLERANCE`).
    """
    lo, hi = np.log(bounds[0]), np.log(bounds[1])
    return np.exp(rng.uniform(lo, hi, n_joints))


def drive(robot: Robot, targets: Targets, dt: float, backend: str = DEMONSTRATOR_BACKEND) -> np.ndarray:
    """Guide the arms through ``targets`` with the project's controller (:func:`reproduce`).

    The demonstrator's cost is Eq. 6 with the guided hands held to :data:`HAND_TOLERANCE`
    (rho = 1 mm, w = 1) and each joint to its posture with rho = 1/sqrt(posture weight); the
    joint-limit bounds of the QP keep the arms inside their limits. The arms first settle
    for :data:`SETTLE_STEPS` on the first target (the person places them).

    Parameters
    ----------
    dt : float
        Simulation period [s], for the velocity limits.

    Returns
    -------
    theta : array, shape (n_samples, n)
        Joint angles [rad], within the joint limits.
    """
    n_samples = targets.posture.shape[0]
    w_x = np.zeros(robot.m)
    x_d = np.zeros((n_samples, robot.m))
    for ee in robot.end_effectors:
        if ee in targets.hands:
            w_x[robot.frame_rows(ee)] = 1.0
            x_d[:, robot.frame_rows(ee)] = targets.hands[ee]
    settle = np.r_[np.zeros(SETTLE_STEPS, dtype=int), np.arange(n_samples)]
    weights = TaskWeights(np.ones(robot.n), w_x, 1.0 / np.sqrt(targets.posture_weights),
                          np.full(robot.m, HAND_TOLERANCE))
    start = targets.posture[0] if targets.start is None else targets.start
    rep = reproduce(robot, Desired(targets.posture[settle], x_d[settle]), weights,
                    backend=backend, start=np.clip(start, robot.lower, robot.upper), dt=dt)
    return rep.theta[SETTLE_STEPS:]


def _displacements(config: TaskConfig, rng: np.random.Generator) -> dict:
    """Where the demonstrator puts each object in each demonstration, (n_demos, 3) per object.

    A person displacing an object "between demonstrations" spreads it over the range on
    purpose: per axis, evenly spaced offsets over [-spread, +spread] in a random order, plus a
    jitter of a tenth of the spacing.
    """
    K = config.simulator.n_demos
    levels = np.linspace(-1.0, 1.0, K)
    out = {}
    for o in config.objects:
        u = np.column_stack([rng.permutation(levels) for _ in range(3)])
        u += rng.uniform(-0.1, 0.1, u.shape) * (2.0 / max(K - 1, 1))
        out[o.name] = np.asarray(o.position) + u * np.asarray(o.spread)
    return out


def _record(config: TaskConfig, robot: Robot, t: np.ndarray, theta: np.ndarray,
            objects: dict, rng: np.random.Generator) -> np.ndarray:
    """Return the recorded columns, in the order of ``config.signals``.

    Encoders exact, hands and (already noisy) ``objects`` as the stereo tracker measures them, the
    hands' orientations (rotation vectors in the base frame) exact, as an inertial sensor on the
    hand would.
    """
    x = np.array([robot.forward(q) for q in theta])
    noise = config.simulator.tracking_noise
    rotations = np.array([robot.rotation_vectors(q) for q in theta]).reshape(len(theta), -1, 3)
    recording = Recording(
        joints={name: theta[:, j] for j, name in enumerate(robot.joint_names)},
        frames={ee: x[:, robot.frame_rows(ee)] + rng.normal(0.0, noise, (len(t), FRAME_ROWS))
                for ee in robot.end_effectors},
        objects=objects, task_object=config.task_object.name,
        rotations={ee: rotations[:, k] for k, ee in enumerate(robot.end_effectors)})
    columns = []
    for sig in config.signals:
        try:
            columns.append(sig.kind.measure(sig.name, sig.parts, recording))
        except ValueError:
            raise ConfigError(config.source, f"[signals] {sig.group}: cannot simulate "
                              f"{sig.name!r}; name position signals <ee>_<axis>, <ee>_rel_<axis>, "
                              "<ee>_rel_<object>_<axis>, hands_rel_<axis>, <object>_<axis> or <ee>_rot_<axis>"
                              ) from None
    return np.column_stack(columns)


def simulate(config: TaskConfig, random_state: int | None = None) -> DemonstrationSet:
    """Simulate the task's kinesthetic demonstrations.

    Parameters
    ----------
    config : TaskConfig
    random_state : int, optional
        Seed; defaults to the config's ``seed``.

    Returns
    -------
    DemonstrationSet
        ``n_demos`` demonstrations at ``rate_hz``, signals as in the config; demonstration k
        performs the gesture's ``demonstrations(n_demos)[k]``
        (:meth:`~.gestures.Gesture.demonstrations`).
    """
    sim = config.simulator
    rng = np.random.default_rng(config.seed if random_state is None else random_state)
    gesture = sim.params
    if gesture.demonstrator is None:
        robot = config.robot()
    else:  # another body than the imitator's (Figs. 1-2)
        robot = Robot.from_urdf(gesture.demonstrator, config.end_effectors)
    performed = gesture.demonstrations(sim.n_demos)
    placed = _displacements(config, rng)
    demos = []
    for k in range(sim.n_demos):
        duration = rng.uniform(*sim.duration)
        n_sim = int(round(duration * sim.sim_rate_hz)) + 1
        s = time_warp(np.linspace(0.0, 1.0, n_sim), sim.time_warp, rng)
        objects = {name: at[k] for name, at in placed.items()}
        targets = performed[k].targets(robot, s, objects, rng)
        noisy = Targets(
            {ee: h + smooth_noise(n_sim, 3, sim.gesture_noise, rng) for ee, h in targets.hands.items()},
            targets.posture + smooth_noise(n_sim, robot.n, 5.0 * sim.gesture_noise, rng),
            targets.posture_weights * stiffnesses(robot.n, sim.stiffness, rng),
            targets.objects, targets.start)
        theta_sim = drive(robot, noisy, 1.0 / sim.sim_rate_hz)
        t_sim = np.linspace(0.0, duration, n_sim)
        t = np.arange(0.0, duration + 1e-9, 1.0 / sim.rate_hz)
        theta = np.column_stack([np.interp(t, t_sim, theta_sim[:, j]) for j in range(robot.n)])
        tracked = {name: np.column_stack([np.interp(t, t_sim, path[:, a]) for a in range(3)])
                   + rng.normal(0.0, sim.tracking_noise, (len(t), 3))
                   for name, path in targets.objects.items()}
        demos.append(Demonstration(t, _record(config, robot, t, theta, tracked, rng),
                                   source=f"{config.name} demonstration {k + 1}"))
    return DemonstrationSet(config.signals, demos, rate_hz=sim.rate_hz, source=config.source,
                            task_object=config.task_object.name)


def simulate_to_folder(config: TaskConfig, path: str | Path,
                       random_state: int | None = None) -> DemonstrationSet:
    """:func:`simulate`, then written as an ordinary demo folder (CSV + ``signals.toml``).

    The folder is staged beside ``path`` from the start and swapped in whole at the end
    (:func:`~oc_imitation.fileio.atomic_dir`): an earlier folder is replaced, and a run killed
    while simulating leaves it as it was.
    """
    from ..demonstrations.io import write_demo_files
    from ..fileio import atomic_dir

    Path(path).parent.mkdir(parents=True, exist_ok=True)
    with atomic_dir(path) as staging:
        demo_set = simulate(config, random_state)
        write_demo_files(demo_set, staging)
    return demo_set
