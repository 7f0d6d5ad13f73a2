"""The HMMs of Sec. 2.1-2.2, one home for both stages that use them.

``engine`` adapts hmmlearn's Gaussian HMM (a covariance floor; the only module touching its
hooks; ``scaled`` its compiled scaled forward-backward), ``left_right`` is the left-right model along which the variability of Eq. 2 is
measured, ``full`` the fully-connected model chosen by BIC (Eq. 3), ``dwell`` the per-phase
duration laws that recognition scores timing with.
"""

from .dwell import DwellChain, fit_dwell, forward_log_likelihood
from .engine import FlooredGaussianHMM
from .full import BicSelection, fit_full_hmm, select_by_bic
from .left_right import LeftRightHMM, left_right_states

__all__ = ["BicSelection", "DwellChain", "FlooredGaussianHMM", "LeftRightHMM", "fit_dwell",
           "fit_full_hmm", "forward_log_likelihood", "left_right_states", "select_by_bic"]
