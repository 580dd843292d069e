"""State estimation: the seed's Kalman filter on [p, dp/dt] (Eq. 23-25)."""
