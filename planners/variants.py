"""Paper-literal variants of the baselines, each its own method (one row in ``evaluate.compare``).

Our defaults of RVO and GAP differ from the paper's description where the literal setting loses episodes or
safety margin for reasons unrelated to the method; these rows measure what the difference costs:

- ``rvo-keep``: RVO with the paper's rule for duplicate goals (``duplicates="keep"``): two robots that pick
  the same nearest goal both drive to it, so the episode cannot succeed (``planners/rvo.py``).
- ``gap-greedy``: GAP with the greedy nearest-goal assignment (straight-line distance, duplicates resolved,
  blind to obstacles) instead of the lexicographic bottleneck assignment, and paths at full speed
  (``speed_fraction=1``) instead of 90 %, which leaves the tracker no speed to correct the actuator noise
  (``planners/gap_policy.py``).

And one yardstick for the learned teams: ``oracle-labeled``, the oracle's shortest paths at full speed with
one fixed labeling (robot i takes goal i in every scene) instead of the optimal assignment. With the paper's
0.2 m sensing a robot knows nothing of its teammates' starts, and a start-independent labeling is the one
conflict-free convention it can keep; this row is what such a labeling costs with perfect paths.
"""

from __future__ import annotations

from typing import Any

from envs.policy import register_policy
from planners.gap_policy import GapPolicy
from planners.oracle import OraclePolicy
from planners.rvo import RVOPolicy


@register_policy
class RVOKeepPolicy(RVOPolicy):
    """RVO with the paper's duplicate-goal rule (``duplicates="keep"``); other arguments as ``RVOPolicy``."""

    name = "rvo-keep"

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**{"duplicates": "keep", **kwargs})


@register_policy
class GapGreedyPolicy(GapPolicy):
    """GAP with greedy assignment at full speed; other arguments as ``GapPolicy``."""

    name = "gap-greedy"

    def __init__(self, speed_fraction: float = 1.0, **gap: Any) -> None:
        super().__init__(speed_fraction=speed_fraction, **{"assignment": "greedy_resolved", **gap})


@register_policy
class OracleLabeledPolicy(OraclePolicy):
    """The oracle with a fixed labeling (robot i -> goal i); other arguments as ``OraclePolicy``."""

    name = "oracle-labeled"

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**{"fixed_labeling": True, **kwargs})
