"""Plant service: the building thermal model (paper Eqs. 1, 4-8) stepping every 30 s."""
