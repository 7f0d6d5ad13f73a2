"""Figs. 1-2 for the ``sfigure`` task.

The demonstrator's two branches and the imitator reproducing the S under three weightings
(:func:`~oc_imitation.plots.sfigure.sfigure_figure`).

The imitator is given the learnt desired trajectories (Sec. 2.2) with the sheet at its nominal
position, and is run three times by the project's controller (Eq. 13 s.t. the joint limits):

* joints only: w_theta = 1, W_x = 0 (the joint trajectories satisfied, whatever the hand does);
* hand only: W_theta -> 0 (w_theta = :data:`VANISHING`), w_x = 1;
* learnt: the weights w_i = f(d_i) of Eq. 5.
"""

from __future__ import annotations

import os
from typing import NamedTuple

import numpy as np

from ..control.reproduce import TaskWeights, reproduce
from ..imitate import APPROACH, desired_at
from ..kinematics.robot import Robot
from ..plots.sfigure import sfigure_figure
from .imitation import Learnt

#: w_theta standing for W_theta -> 0 (a small regulariser keeps the 2-DOF step well posed).
VANISHING = 1e-3
#: Links whose origins draw a planar arm: the elbow and the hand.
ARM_FRAMES = ("forearm", "hand")


class SFigure(NamedTuple):
    """The S figure's run step: how closely the imitator's hand drew the S per weighting.

    Attributes
    ----------
    hand_rmse : dict of str to float
        RMS distance [m] of the imitator's hand to the demonstrated path after the approach,
        per weighting (``"joints"``, ``"hand"``, ``"learnt"``).
    """

    hand_rmse: dict[str, float]

    def json(self) -> dict[str, object]:
        """``sfigure_hand_rmse`` of ``summary.json``."""
        return {"sfigure_hand_rmse": {k: round(v, 6) for k, v in self.hand_rmse.items()}}


def _chain(arm: Robot, theta: np.ndarray) -> np.ndarray:
    """Elbow and hand (x, y) over time, array, shape (N, 2, 2) [m]."""
    return np.array([arm.forward(q).reshape(len(ARM_FRAMES), 3)[:, :2] for q in theta])


def write_sfigure(learnt: Learnt, path: str | os.PathLike) -> SFigure:
    """Draw Figs. 1-2 to ``path``: the run step of the ``sfigure`` gesture.

    The demonstrator is ``[simulator.params] demonstrator``; the imitator is the config's
    robot (its own arm, with the elbow as a second frame), reproducing with the imitation's
    solver backend.
    """
    config, demo_set, imitation = learnt.config, learnt.demos, learnt.imitation
    imitator = config.robot()  # the URDF as parsed once for the run, other frames
    body = config.simulator.params.demonstrator  # None: the imitator demonstrated itself
    demonstrator = (Robot(imitator.model, ARM_FRAMES, source=imitator.source) if body is None
                    else Robot.from_urdf(body, ARM_FRAMES))
    shown = []
    for demo in demo_set.demos[:2]:  # the starts alternate: elbow up, elbow down
        theta = np.zeros((demo.n_samples, demonstrator.n))
        for j, name in enumerate(demonstrator.joint_names):
            theta[:, j] = demo.values[:, demo_set.index(name)]
        shown.append(_chain(demonstrator, theta))
    arm = Robot(imitator.model, ARM_FRAMES, source=imitator.source)
    desired, learnt_weights = desired_at(imitation, np.asarray(config.task_object.position))
    ones_theta, ones_x = np.ones_like(learnt_weights.w_theta), np.ones_like(learnt_weights.w_x)
    weightings = {
        "joints only ($W_x = 0$)": learnt_weights._replace(w_theta=ones_theta,
                                                           w_x=np.zeros_like(ones_x)),
        r"hand only ($W_\theta \to 0$)": learnt_weights._replace(w_theta=VANISHING * ones_theta,
                                                                w_x=ones_x),
        "learnt weights (Eq. 5)": learnt_weights,
    }
    chains, error = {}, {}
    for (label, weights), key in zip(weightings.items(), ("joints", "hand", "learnt")):
        rep = reproduce(imitation.robot, desired, TaskWeights(*weights),
                        backend=imitation.backend, dt=imitation.dt)
        # the approach from theta_d(0) to the sheet is not part of the drawing
        after = int(np.ceil(APPROACH * len(rep.theta)))
        chains[label] = _chain(arm, rep.theta[after:])
        gap = rep.x[after:] - desired.x_d[after:]
        error[key] = float(np.sqrt(np.mean(np.sum(gap ** 2, axis=1))))
    sfigure_figure(shown, chains, desired.x_d[after:, :2], path)
    return SFigure(error)
