"""What a reproduction does with each end effector's orientation.

An end effector whose model has orientation signals (``<ee>_rot_<axis>``, group
``orientation``) reproduces them like any signal. For the others, ``--orientation`` chooses:

* ``hold``: keep the frame's start orientation, its three orientation rows at weight
  :data:`HOLD_WEIGHT` with range :data:`HOLD_RANGE`: W = w / rho^2 (Eq. 6) of an orientation
  signal of the default range 2 pi that the model weighs fully, with the weight below the
  task criterion's significance (0.5): a held orientation is a preference, not a
  demonstrated constraint, and never decides whether the task is feasible;
* ``free``: no orientation rows, Eq. 13 on the hand and joint rows alone.

The default is ``free``, and ``reproduce`` says so on stderr for every end effector moved by
at least :data:`HOLD_MIN_JOINTS` joints (one that could hold its orientation). A tool that
swings through tens of degrees while the hand follows its path is unsafe; but ``hold`` keeps
the orientation of the start posture, which for a model without joint signals is the middle
of the joint ranges, an orientation nobody demonstrated, and holding it changes every
existing reproduction (``scripts/orientation_default.py`` measures the shipped tasks' into
``docs/orientation_default.json``). On the Panda it keeps the fondue's tool within a few
degrees at no cost to the hand. On HOAP-2 the four-joint arms cannot hold an orientation and
a position at once: the tool still swings and the hands leave their learnt paths. On Baxter
the held orientations make the controller's steps faster than the dispatch limits, and the
stream lags behind its clock. Hold an orientation the demonstrations give by recording it
(the ``orientation`` signals), or a start posture of your choosing with ``--orientation
hold`` and ``--start``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import pinocchio as pin

from ..demonstrations.kinds import Orientation
from ..kinematics.robot import Robot

#: The choices of ``--orientation`` for an end effector without orientation signals.
ORIENTATION_MODES = ("hold", "free")
#: What an end effector with orientation signals does (reported in ``reproduction.json``).
LEARNT = "signals"
#: Joints moving an end effector from which it can hold an orientation while its hand keeps
#: a path (six: a pose).
HOLD_MIN_JOINTS = 6
#: Controller weight w of a held orientation row (Eq. 5), below the significance 0.5 of the
#: task criterion.
HOLD_WEIGHT = 0.25
#: Range rho of a held orientation row [rad]: with :data:`HOLD_WEIGHT`, W = w / rho^2 =
#: 1 / (2 pi)^2, a fully weighted signal on the span of a rotation vector's component.
HOLD_RANGE = np.pi


def learnt_orientations(signals: Sequence) -> set[str]:
    """Name the end effectors whose orientation ``signals`` (kind ``Orientation``) describe."""
    return Orientation.oriented(signals)


def orientation_modes(signals: Sequence, frames: Mapping[str, str],
                      mode: str | None = None) -> dict[str, str]:
    """Each model end effector's orientation: :data:`LEARNT`, ``"hold"`` or ``"free"``.

    Parameters
    ----------
    signals : sequence of Signal
        The model's.
    frames : mapping of str to str
        Model end effector -> the frame that plays it.
    mode : {"hold", "free"}, optional
        For the end effectors without orientation signals; default ``free`` (see the module
        docstring).
    """
    if mode is not None and mode not in ORIENTATION_MODES:
        raise ValueError(f"orientation must be one of {ORIENTATION_MODES}, got {mode!r}")
    learnt = learnt_orientations(signals)
    out = {}
    for ee in frames:
        if ee in learnt:
            out[ee] = LEARNT
        else:
            out[ee] = mode or "free"
    return out


def could_hold(robot: Robot, frames: Mapping[str, str], modes: Mapping[str, str]) -> list[str]:
    """Name the end effectors left ``free`` that at least :data:`HOLD_MIN_JOINTS` joints move.

    Those are the ones whose orientation ``--orientation hold`` could keep.
    """
    return [ee for ee, m in modes.items()
            if m == "free" and len(robot.chain_joints(frames[ee])) >= HOLD_MIN_JOINTS]


def held_rows(robot: Robot, frames: Mapping[str, str], hold: Sequence[str]) -> list[slice]:
    """Return the orientation rows of x of the ``hold`` end effectors (``--orientation hold``).

    ``frames`` maps each model end effector to the frame that plays it; ``robot`` stacks
    their rotation rows (:func:`oriented_robot`).
    """
    return [robot.orientation_rows(frames[ee]) for ee in hold]


def oriented_robot(robot: Robot, frames: Mapping[str, str], modes: Mapping[str, str],
                   start: np.ndarray) -> Robot:
    """Give ``robot`` the orientation rows ``modes`` ask for.

    In the base frame for the learnt orientations; seen from the start orientation (at the
    posture ``start``, (n,)) for the held ones, whose target is then 0
    (:meth:`~.Robot.with_orientations`).
    """
    rotations = robot.rotation_vectors(start)
    held = {frames[ee]: pin.exp3(rotations[robot.end_effectors.index(frames[ee])])
            for ee, m in modes.items() if m == "hold"}
    return robot.with_orientations([frames[ee] for ee, m in modes.items() if m != "free"], held)
