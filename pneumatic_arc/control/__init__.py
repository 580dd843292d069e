"""Controllers of chamber B: the seed's flow model, the valve area map, ARC, its estimators, PID."""
