"""Synthetic pour demonstrations on the Panda: the tool tilts 60 degrees over a cup that moves
between demonstrations.

The tool (``panda_hand_tcp``) points forward and down; it approaches a point above the cup,
rolls 60 degrees about the base's -x axis, holds, and rolls back. Each
demonstration is the Panda's inverse kinematics (damped least squares on the position and
the rotation vector, the rows of ``Robot.with_orientations``) of that tool pose profile,
time-warped, with the cup elsewhere and the tracker's noise on every signal.
"""

from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

import numpy as np
import pinocchio as pin

from oc_imitation.kinematics.robot import Robot

from .synthetic_demos import warp

TOOL = "panda_hand_tcp"
#: The tool's roll over the pour [rad].
TILT = np.deg2rad(60.0)
#: Where the cup is on average [m], and how far it moves between demonstrations.
CUP = np.array([0.65, 0.0, 0.1])
CUP_SPREAD = 0.06
#: Rate and duration of a demonstration.
RATE_HZ, DURATION = 30.0, 4.0
#: How far the timing of a demonstration is warped (:func:`~.synthetic_demos.warp`).
WARP = 0.03
#: The tool's orientation before the pour: its z (pointing) axis forward and 45 degrees down
#: (a rotation vector of 135 degrees, which the roll keeps below 145: away from the half turn
#: where a rotation vector flips).
START = pin.utils.rotate("y", 0.75 * np.pi)


def tilt(s: np.ndarray) -> np.ndarray:
    """The roll [rad] at phase s in [0, 1]: 0, up to :data:`TILT` over [0.3, 0.55], held,
    back to 0 over [0.75, 1]."""
    up = np.clip((s - 0.3) / 0.25, 0.0, 1.0)
    down = np.clip((s - 0.75) / 0.25, 0.0, 1.0)
    smooth = lambda u: u * u * (3 - 2 * u)  # noqa: E731
    return TILT * (smooth(up) - smooth(down))


def relative_path(s: np.ndarray) -> np.ndarray:
    """The tool's position relative to the cup at phase s [m], (len(s), 3): from behind and
    above the cup to just above its rim, held over the pour."""
    u = np.clip(s / 0.3, 0.0, 1.0)
    u = u * u * (3 - 2 * u)
    start, over = np.array([-0.15, 0.05, 0.3]), np.array([-0.05, 0.0, 0.2])
    return start + u[:, None] * (over - start)


def rotation(angle: float) -> np.ndarray:
    """The tool's rotation in the base frame after rolling ``angle`` about the base's -x
    (toward the robot's right, where the Panda's wrist has room)."""
    return pin.utils.rotate("x", -angle) @ START


class PourDemo(NamedTuple):
    """One demonstration: times (T,), cup position (3,), tool positions and rotation vectors
    (T, 3) in the base frame."""

    t: np.ndarray
    cup: np.ndarray
    position: np.ndarray
    rotation: np.ndarray


def panda(urdf: Path) -> Robot:
    """The Panda with its tool's orientation rows."""
    return Robot.from_urdf(urdf, [TOOL]).with_orientations([TOOL])


def _solve(robot: Robot, target: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, float]:
    """Damped least squares from ``q`` towards ``target`` (6,): the posture and its error."""
    for _ in range(300):
        x, J = robot.forward_and_jacobian(q)
        e = target - x
        if np.abs(e).max() < 1e-8:
            break
        e *= min(1.0, 0.1 / np.linalg.norm(e))  # short steps: the linearisation holds
        q = np.clip(q + J.T @ np.linalg.solve(J @ J.T + 1e-4 * np.eye(6), e),
                    robot.lower, robot.upper)
    return q, float(np.abs(target - robot.forward(q)).max())


def inverse_kinematics(robot: Robot, targets: np.ndarray, q0: np.ndarray) -> np.ndarray:
    """Joint paths (T, n) reaching ``targets`` (T, 6: position, rotation vector).

    Each sample starts from the previous one; where that stops at a joint limit short of the
    target, from the middle of the ranges and then from seeded random postures (a
    demonstration records the tool's pose, not the joints). A target none reaches is an
    error.
    """
    rng = np.random.default_rng(0)
    q, out = q0.copy(), []
    for target in targets:
        starts = [q, robot.middle(), *rng.uniform(robot.lower, robot.upper, (20, robot.n))]
        for start in starts:
            q, error = _solve(robot, target, start)
            if error < 1e-6:
                break
        else:
            raise AssertionError(f"no posture reaches the tool pose {target}")
        out.append(q.copy())
    return np.array(out)


def pour_demos(urdf: Path, n_demos: int = 5, seed: int = 0) -> list[PourDemo]:
    """``n_demos`` pours with the cup moved and the timing warped (seeded)."""
    rng = np.random.default_rng(seed)
    robot = panda(urdf)
    q0 = robot.middle()
    demos = []
    for _ in range(n_demos):
        cup = CUP + np.r_[rng.uniform(-CUP_SPREAD, CUP_SPREAD, 2), 0.0]
        t = np.arange(int(DURATION * RATE_HZ) + 1) / RATE_HZ
        s = warp(t / t[-1], rng.uniform(-WARP, WARP))
        targets = np.column_stack([cup + relative_path(s),
                                   [pin.log3(rotation(a)) for a in tilt(s)]])
        theta = inverse_kinematics(robot, targets, q0)
        x = np.array([robot.forward(q) for q in theta])
        demos.append(PourDemo(t, cup, x[:, :3], x[:, 3:]))
    return demos


#: Tracker noise (std) on positions [m] and rotation vectors [rad].
NOISE = (0.001, 0.003)


def write_pour(folder: Path, demos: list[PourDemo], orientation: bool = True,
               seed: int = 0) -> Path:
    """A demo folder (docs/formats.md): one CSV per demonstration and ``signals.toml``; the
    cup's position, the tool relative to the cup and, with ``orientation``, its rotation
    vector."""
    rng = np.random.default_rng(seed)
    folder.mkdir(parents=True, exist_ok=True)
    groups = {f"cup_{a}": "object" for a in "xyz"}
    groups.update({f"{TOOL}_rel_{a}": "relative" for a in "xyz"})
    if orientation:
        groups.update({f"{TOOL}_rot_{a}": "orientation" for a in "xyz"})
    spec = {"object": (1.0, 0.005), "relative": (1.0, 0.005), "orientation": (2 * np.pi, 0.01)}
    lines = [f"rate_hz = {RATE_HZ}", 'task_object = "cup"']
    for name, group in groups.items():
        lines += [f"[signals.{name}]", f'group = "{group}"',
                  f"range = {spec[group][0]!r}", f"resolution = {spec[group][1]!r}"]
    (folder / "signals.toml").write_text("\n".join(lines) + "\n")
    for k, d in enumerate(demos):
        T = len(d.t)
        cols = [np.tile(d.cup, (T, 1)), d.position - d.cup]
        if orientation:
            cols.append(d.rotation)
        values = np.column_stack(cols)
        noise = np.where([g == "orientation" for g in groups.values()], NOISE[1], NOISE[0])
        values = values + rng.normal(0.0, 1.0, values.shape) * noise
        rows = [",".join(["t", *groups])]
        rows += [",".join(repr(float(v)) for v in (t, *row)) for t, row in zip(d.t, values, strict=False)]
        (folder / f"demo_{k}.csv").write_text("\n".join(rows) + "\n")
    return folder
