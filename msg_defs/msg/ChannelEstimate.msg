# Kalman estimate of one absolute pressure and its rate (seed Eq. 23-25, x = [p, dp/dt]).
float64 pressure_pa            # estimated absolute pressure [Pa]
float64 rate_pa_per_s          # estimated dp/dt [Pa/s]
float64[4] covariance          # row-major 2x2 posterior covariance of [p, dp/dt] [Pa^2, Pa^2/s, Pa^2/s, Pa^2/s^2]
float64 innovation_pa          # measurement minus prediction at this step [Pa]
