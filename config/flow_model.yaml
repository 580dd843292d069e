# Polytropic factors a_in, a_out of Eq. (1), fitted to chamber tests at fixed volume.
# Produced by: pneumatic-arc identify-thermal --plot docs/figures/thermal_identification.png
# Chamber B between 200000 and 400000 Pa abs; valve B at 5.5, 5.8, 6.5, 4.5, 4.2, 3.5 V; seed 0.
# The seed uses a_in = 1.4, a_out = 1.0; a (volume change) keeps the seed's 1.2.
alpha_in: 1.3276
alpha_out: 1.1607
