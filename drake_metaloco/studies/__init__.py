"""The paper's studies: episodes run in parallel, reports beside the paper's figures.

Importing the package registers every study (`registry.STUDIES`); `evaluate` runs one.
"""

from drake_metaloco.studies import (  # noqa: F401
    experts,
    friction,
    meta,
    one_controller,
    sudden_events,
    three_legs,
    unitree_a1,
    velocity,
)
