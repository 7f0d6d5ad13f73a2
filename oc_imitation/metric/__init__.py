"""Task constraints (Sec. 2.3): weights w_i = f(d_i) (Eq. 5) and the cost H (Eqs. 4, 6)."""
