"""Preprocessing (Sec. 2.1): left-right HMM variability d_i (Eq. 2) and the transfer function f (Fig. 6)."""
