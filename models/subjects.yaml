# Three simulated subjects spanning the paper's cohort (Section IV:
# 71.6 +- 12.9 kg, 174 +- 1.7 cm): mean - 1 SD, mean, mean + 1 SD in both
# mass and height. Exo link lengths fitted to each subject: the person's
# hip-knee and knee-ankle distances, thigh = 0.245 H and shank = 0.246 H
# (Drillis & Contini 1966, Winter 2009 Fig. 4.1), rounded to the millimetre
# (exo_drake.station.anthropometry.fitted_link_lengths). Joints aligned with
# the exo's as in Section IV.
subjects:
  - {name: light, body_mass: 58.7, height: 1.723, thigh_length: 0.422, shank_length: 0.424}
  - {name: mean,  body_mass: 71.6, height: 1.740, thigh_length: 0.426, shank_length: 0.428}
  - {name: heavy, body_mass: 84.5, height: 1.757, thigh_length: 0.430, shank_length: 0.432}
