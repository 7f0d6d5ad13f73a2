"""Probabilistic encoding (Sec. 2.2): fully-connected HMM, BIC (Eq. 3), recognition, retrieval."""
