"""Published values of Küçüktabak et al., T-RO 2024, for side-by-side tables.

Conditions: c1 = no-drive, c2 = simplified, c3 = WECC (Section IV); c4 =
this project's fourth condition, WECC with the closed-chain double stance
(``wecc-closed-chain``: the load cells, β M q̈ and the closed-chain QP,
``models/scenarios/wecc_closed_chain.yaml``), which the paper did not run:
it has a label and a name here and no published value below.
Interaction torques in Nm/kg, mean (SD) after removing inter-subject
variability (Section IV-C); p of the condition effect in the two-way ANOVA
(the paper prints "<0.001" -- stored as the string it prints).
"""

from __future__ import annotations

CLOSED_CHAIN = "wecc-closed-chain"
CONDITION_LABELS = {"no-drive": "c1", "simplified": "c2", "wecc": "c3",
                    CLOSED_CHAIN: "c4"}
CONDITION_NAMES = {"no-drive": "No-drive", "simplified": "Simplified",
                   "wecc": "WECC", CLOSED_CHAIN: "WECC closed chain"}

# Table III: friction parameters and R² of the fit (joint order as printed
# in the paper: LH, RH, LK, RK; keys are our joint names).
TABLE_III = {
    "left_hip": {"c0": 5.01, "c1": 4.58, "r2": 0.96},
    "right_hip": {"c0": 3.26, "c1": 4.67, "r2": 0.94},
    "left_knee": {"c0": 4.30, "c1": 3.25, "r2": 0.96},
    "right_knee": {"c0": 4.45, "c1": 5.16, "r2": 0.96},
}

# Table VI: interaction torques during transparency, Nm/kg.
# {(joint, phase): {condition: (mean, sd), "p": str, "hsd": str}}
TABLE_VI = {
    ("hip", "stance"): {"no-drive": (0.13, 0.03), "simplified": (0.16, 0.03),
                        "wecc": (0.08, 0.01), "p": "<0.001",
                        "hsd": "c3 < c1 < c2"},
    ("hip", "swing"): {"no-drive": (0.11, 0.02), "simplified": (0.06, 0.01),
                       "wecc": (0.07, 0.01), "p": "<0.001",
                       "hsd": "c2 < c3 < c1"},
    ("hip", "whole"): {"no-drive": (0.13, 0.02), "simplified": (0.14, 0.02),
                       "wecc": (0.08, 0.01), "p": "<0.001",
                       "hsd": "c3 < c1 < c2"},
    ("knee", "stance"): {"no-drive": (0.25, 0.02), "simplified": (0.14, 0.03),
                         "wecc": (0.07, 0.01), "p": "<0.001",
                         "hsd": "c3 < c2 < c1"},
    ("knee", "swing"): {"no-drive": (0.001, 0.01), "simplified": (0.07, 0.01),
                        "wecc": (0.07, 0.01), "p": "<0.001",
                        "hsd": "c1 < c3 < c2"},
    ("knee", "whole"): {"no-drive": (0.19, 0.02), "simplified": (0.12, 0.02),
                        "wecc": (0.07, 0.01), "p": "<0.001",
                        "hsd": "c3 < c2 < c1"},
}

# Table VII: muscle activity normalised to the no-drive mean (EMG; the
# simulation reports joint torques of the person instead, see experiments/protocol/report.py).
TABLE_VII = {
    "RF": {"no-drive": (1, 0.19), "simplified": (0.83, 0.14), "wecc": (0.77, 0.14), "hsd": "c3 < c2 < c1"},
    "VL": {"no-drive": (1, 0.19), "simplified": (0.64, 0.15), "wecc": (0.59, 0.09), "hsd": "c3 < c2 < c1"},
    "VM": {"no-drive": (1, 0.21), "simplified": (0.59, 0.14), "wecc": (0.56, 0.09), "hsd": "c1 > c2, c3"},
    "BF": {"no-drive": (1, 0.19), "simplified": (1.32, 0.29), "wecc": (1.94, 0.36), "hsd": "c1 < c2 < c3"},
    "ST": {"no-drive": (1, 0.28), "simplified": (1.57, 0.37), "wecc": (2.51, 0.41), "hsd": "c1 < c2 < c3"},
    "TA": {"no-drive": (1, 0.23), "simplified": (0.97, 0.20), "wecc": (1.06, 0.15), "hsd": "c3 > c1, c2"},
    "LG": {"no-drive": (1, 0.18), "simplified": (1.56, 0.31), "wecc": (1.91, 0.33), "hsd": "c1 < c2 < c3"},
    "MG": {"no-drive": (1, 0.20), "simplified": (1.58, 0.28), "wecc": (1.95, 0.33), "hsd": "c1 < c2 < c3"},
    "SOL": {"no-drive": (1, 0.17), "simplified": (0.76, 0.15), "wecc": (0.72, 0.09), "hsd": "c3 < c2 < c1"},
}
TABLE_VII_P = "<0.001"  # every muscle

# Table VIII: interaction torque error during haptic rendering, Nm/kg.
TABLE_VIII = {
    ("hip", "stance"): {"simplified": (0.12, 0.02), "wecc": (0.05, 0.01), "p": "<0.001"},
    ("hip", "swing"): {"simplified": (0.04, 0.01), "wecc": (0.04, 0.01), "p": "0.49"},
    ("hip", "whole"): {"simplified": (0.10, 0.02), "wecc": (0.05, 0.01), "p": "<0.001"},
    ("knee", "stance"): {"simplified": (0.21, 0.02), "wecc": (0.05, 0.01), "p": "<0.001"},
    ("knee", "swing"): {"simplified": (0.04, 0.01), "wecc": (0.05, 0.01), "p": "<0.001"},
    ("knee", "whole"): {"simplified": (0.17, 0.02), "wecc": (0.05, 0.01), "p": "<0.001"},
}

# Section V: step times [s], mean ± SD.
STEP_TIMES = {
    "transparency": {"no-drive": (1.49, 0.06), "simplified": (1.51, 0.06),
                     "wecc": (1.50, 0.06)},
    "haptic": {"simplified": (1.32, 0.13), "wecc": (1.31, 0.13)},
}
