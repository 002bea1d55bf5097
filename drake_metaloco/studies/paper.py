"""The paper's figures and claims that the study reports print beside ours.

Keyed by the reports' row and column labels; the text is printed as it stands here.
"""

from __future__ import annotations

# `expert`, per condition: Table I's default-expert row, and the text for the other two.
PAPER_EXPERT = {
    "default": "100 %, 3.2 ± 0.2 m (Table I)",
    "slippery": "20 %, 0.7 ± 0.7 m (Table I)",
    "lateral_force": "40 %, 2.0 ± 1.0 m (Table I)",
    "damaged_motor": "100 %, 0.7 ± 0.2 m (Table I)",
    "amputation": "keeps walking on three legs (Fig. 5d)",
    "push": "withstands several 10 N pushes of 0.2 s",  # the paper's text on pushes
}

# `amputation` and `amputation_any_leg`: the missing leg of Fig. 5d.
PAPER_THREE_LEGS = "walks with a missing leg after 300 episodes in that condition (Fig. 5d)"
PAPER_ANY_LEG = f"Paper: {PAPER_THREE_LEGS}; one leg only, no figure per leg."

# `leg_loss`: online adaptation (Sec. V-C); the paper loses no leg mid-walk.
PAPER_LEG_LOSS = (
    "Paper: adapts online to the damage it was meta-trained on (Sec. V-C); no three-legged figure."
)

# `sampling_ablation`: the paper's ablation of its constrained sampling (Sec. III-A2)
# against unconstrained sampling: (distance, desired-joint jerk RMS), and the t-test.
PAPER_SAMPLING_ABLATION = {
    "constrained": ("3.16 ± 0.12 m", "2.4e3 ± 60"),
    "unconstrained": ("1.64 ± 0.12 m", "1.3e4 ± 260"),
}
PAPER_SAMPLING_ABLATION_P = "(paper: p ≤ 0.001 for both, 20 episodes)"

# `velocity_tracking`: Fig. 4, a plot only.
PAPER_VELOCITY = "The paper shows the tracking as a plot (its Fig. 4), with no RMSE"

# `table1`: Table I, success and distance (m) in default, slippery, lateral_force and
# damaged_motor.
PAPER_TABLE1 = {
    "default expert": (
        "100 %, 3.2 ± 0.2",
        "20 %, 0.7 ± 0.7",
        "40 %, 2.0 ± 1.0",
        "100 %, 0.7 ± 0.2",
    ),
    "slippery expert": (
        "30 %, 1.3 ± 0.5",
        "90 %, 2.4 ± 0.4",
        "10 %, 0.7 ± 0.4",
        "100 %, 0.4 ± 0.1",
    ),
    "lateral_force expert": ("0 %", "0 %", "70 %, 2.3 ± 0.7", "90 %, 0.4 ± 0.1"),
    "damaged_motor expert": (
        "90 %, 0.5 ± 0.2",
        "70 %, 0.3 ± 0.2",
        "30 %, 0.6 ± 0.3",
        "100 %, 2.5 ± 0.1",
    ),
    "meta-trained": ("70 %, 3.0 ± 0.6", "80 %, 2.4 ± 0.7", "40 %, 2.0 ± 1.3", "100 %, 2.7 ± 0.1"),
}

# `sequence`: the paper's 20 s sequence of conditions, distance per model.
PAPER_SEQUENCE = {"meta-trained": "5.1 ± 1.5 m", "default expert": "2.6 ± 0.8 m"}

# `decreasing_friction`: the paper's friction decreasing over the episode.
PAPER_DECREASING_FRICTION = (
    "Paper: meta 3.38 m vs experts 3.07 m (p < 0.05); condition estimate 0.6 "
    "until ~4.5 s, 0.4 until ~7 s, then 0.2."
)

# `friction_sweep`: the paper's fixed frictions over the range.
PAPER_FRICTION_SWEEP = "Paper: the meta-trained model beats each expert over the range."
