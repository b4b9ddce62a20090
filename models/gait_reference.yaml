# Kinematic design of the simulated person's slow treadmill gait
# (exo_drake/station/gait_reference.py explains the construction).
# Fractions are of the gait cycle, starting at that leg's heel strike.
# Values chosen to follow the trends reported for very slow walking -- longer
# double support, smaller loading-response and swing knee flexion, smaller
# heel-strike and push-off foot angles -- in Koopman, van Asseldonk & van der
# Kooij, J. Biomech. 47:1447-1458 (2014), 0.5-5 km/h; Smith, Lemaire & Nantel,
# PLoS ONE 13:e0203934 (2018), 0.2-0.8 m/s; Wu et al., Sci. Rep. 9:18079
# (2019), 0.1-0.6 m/s. Rocker phases after Perry & Burnfield, Gait Analysis,
# 2nd ed. (2010). Not digitised from those papers: design values.
stance_fraction: 0.68            # toe-off; double support 18% of the cycle each
foot_flat_fraction: 0.07         # end of the heel rocker
heel_off_fraction: 0.40          # start of the forefoot rocker
heel_strike_foot_pitch_deg: 8.0  # sole angle at heel strike, toes up
toe_off_foot_pitch_deg: -40.0    # sole angle at toe-off, heel up
toe_off_pitch_rate: 1.5          # forefoot-rocker pitch still turning at toe-off (push-off)
swing_clearance: 0.040           # m, extra ankle lift in early swing
heel_strike_speed: 0.05          # m/s, the heel comes down at this speed (heel strike)
min_knee_flexion_deg: 5.0        # the stance knee never straightens beyond this
hip_height_margin: 0.002         # m
height_harmonics: 4              # Fourier terms of the hip height (period = step)
trunk_pitch_deg: 0.0             # upright, hands on the rails (Section IV)
samples_per_stride: 1200
smoothing_time: 0.01             # s, Gaussian smoothing of the samples (spreads the heel strike)
stand_knee_flexion_deg: 5.0      # standing postures (tests)
stand_ankle_behind_hip: 0.0      # m
stand_lifted_hip_deg: 25.0
stand_lifted_knee_deg: -45.0
