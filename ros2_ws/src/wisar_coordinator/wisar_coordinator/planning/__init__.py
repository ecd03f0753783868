"""Search planners: UAV ranges, multi-UAV partition, UGV curves, assignment, baselines.

``METHODS`` maps a method name to its team planner, all with the signature of
:func:`.team.plan_team` (minus ``method``): ``proposed`` (the paper's method), ``am1``
(Archimedean spirals), ``am2`` (information gathering) and ``proposed_plus`` (the paper's
team and roles with the effort placed by optimal search, :mod:`.plus`).
"""

from .team import TeamPlan, TeamPlanOptions, plan_proposed, plan_team


def _am1(*args, **kwargs):
    from .am1 import plan_am1
    return plan_am1(*args, **kwargs)


def _am2(*args, **kwargs):
    from .am2 import plan_am2
    return plan_am2(*args, **kwargs)


def _plus(*args, **kwargs):
    from .plus import plan_plus
    return plan_plus(*args, **kwargs)


METHODS = {'proposed': plan_proposed, 'am1': _am1, 'am2': _am2, 'proposed_plus': _plus}

__all__ = ['METHODS', 'TeamPlan', 'TeamPlanOptions', 'plan_team']
