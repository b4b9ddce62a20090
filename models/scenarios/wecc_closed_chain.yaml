# WECC with its double stance on the closed chain (not in the paper; the
# protocol's fourth condition, "wecc-closed-chain", c4): the default trial
# (models/scenarios/default.yaml) with the three options of the closed-chain
# WECC and the load cells they need. Every other field is the default's.
# docs/architecture.md ("The closed-chain WECC") gives each option's
# physical reason; docs/results.md ("Double stance") what each one buys.
# Equal to the defaults + experiments.protocol.options.CLOSED_CHAIN_OVERRIDES
# (tests/test_protocol_plan.py).
controller:
  # The QP on the closed chain: with both feet down the exo's 5 coordinates
  # keep 3 degrees of freedom; the paper's alpha-blend of eqs. 4-7 pursues
  # accelerations that move one ankle against the other and squeezes the
  # ground along the co-contraction direction (Section II-B) instead.
  double_stance: closed_chain
  estimator:
    # The exo's own ankle forces in eqs. 16-17: the plates measure the
    # person's and the exo's load together; alpha and gamma split it as if
    # it were the exo's (Appendix D), which at foot-flat puts the trailing
    # exo leg's force on the wrong foot.
    foot_forces: load_cells
    # M q-ddot in the estimate: the stance hip row of M is ~12 kg m^2 (the
    # whole exo about the stance ankle), the paper's eq. 15 drops it.
    inertia: measured
    # beta: the least-squares gain of the causal acceleration estimate
    # (backward difference + 10 Hz Butterworth, 25 ms group delay at 2 Hz)
    # on the true acceleration, measured 0.80-0.82 at the hips, 0.76-0.78 at
    # the knees in closed-chain walks (LMMSE shrinkage of a delayed, noisy
    # estimate: Kay, Fundamentals of Statistical Signal Processing I, ch. 12).
    inertia_gain: 0.8
  # closed_chain: the defaults (ControllerConfig.closed_chain):
  # double_stance_mass_scale 0.3 -- Table IV's double-stance masses guard the
  # alpha-blend's blocked co-contraction mode, which the closed chain has
  # not; the walk turns unstable between 0.05 and 0.1 (docs/tuning.md's
  # rule), 0.3 keeps a 3x margin. effort_weight 0.05: the motor-effort
  # regularisation that resolves the co-contraction direction.
sensors:
  load_cells:
    # Two-axis strain-gauge load cells between shoe and footplate, errors of
    # a three-axis force sensor's class (ME-Messsysteme's accuracy note:
    # crosstalk ~1 % of nominal, accuracy class 0.5 %): offset within
    # +-0.5 % of 2 kN per axis, 1 % crosstalk, 2 N noise (the defaults).
    enabled: true
