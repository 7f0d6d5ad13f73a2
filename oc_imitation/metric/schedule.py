"""What the controller weighs by: the weight schedule's mode, and the one parser of its name.

One schedule, two modes. The constant weights w_i of Eq. 5 (the paper) are a schedule W(t)
with one row, broadcast over the time of the reproduction; the time-varying weights W(t) of
the paper's Sec. 5 (:mod:`.timevarying`) have one row per sample, and the trajectories are
then retrieved on W(t)'s phases. Both go through one retrieval and one builder of the desired
trajectories (:func:`~oc_imitation.imitate.imitation.desired_at`).

The mode is named in a task config (``[reproduction] weights``), on the command line
(``--weights``) and in a model file (the estimator's ``weights`` parameter, stored by name).
Those readers call :func:`weight_mode`; every layer below them receives a
:class:`WeightMode`.
"""

from __future__ import annotations

from enum import StrEnum


class WeightMode(StrEnum):
    """What the controller weighs by.

    A :class:`~enum.StrEnum`: its value is the name a config, the command line and a model
    file give it, and what JSON outputs write.
    """

    #: The constant w_i of Eq. 5 (the paper): one row of W(t) for the whole task.
    CONSTANT = "constant"
    #: W(t), one row per sample (the paper's Sec. 5, :mod:`.timevarying`).
    OVER_TIME = "time-varying"

    def __repr__(self) -> str:
        """Return the name's repr, as a config spells it.

        A task config's repr, which its run id digests (:mod:`oc_imitation.provenance`), then
        depends on the setting, not on how the code types it.
        """
        return repr(self.value)

    @property
    def over_time(self) -> bool:
        """Whether the weights, and the retrieval, follow W(t)'s phases."""
        return self is WeightMode.OVER_TIME


#: The names of the modes, in the order a help text lists them.
WEIGHT_MODES = tuple(m.value for m in WeightMode)


def weight_mode(value: str | WeightMode) -> WeightMode:
    """Return the :class:`WeightMode` a name stands for.

    Parameters
    ----------
    value : str or WeightMode
        One of :data:`WEIGHT_MODES`, or a mode (returned as it is).

    Returns
    -------
    WeightMode

    Raises
    ------
    ValueError
        ``value`` names no mode; the message lists them.
    """
    try:
        return WeightMode(value)
    except ValueError:
        raise ValueError(f"weights must be one of {WEIGHT_MODES}, got {value!r}") from None
