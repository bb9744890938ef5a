"""Learned gains: dump them, convert them to an autopilot's parameters, push with review and rollback.

Modules: :mod:`.profile` (profile files), :mod:`.conversion` (gains -> parameter values),
:mod:`.report` (``gains dump``), :mod:`.gainsfile` (``push --from``), :mod:`.plan` (review and
refusals), :mod:`.backup` (backup files), :mod:`.transaction` (set with echo, rollback),
:mod:`.session` (the push / revert steps), :mod:`.cli` (the sub-commands). See docs/gains.md.
"""

from a2cpid_mav.gains.conversion import ConversionResult, Gains, Target, Unmapped, convert
from a2cpid_mav.gains.plan import ParamChange, Plan, build_plan
from a2cpid_mav.gains.profile import Profile, load_profile

__all__ = [
    "ConversionResult",
    "Gains",
    "ParamChange",
    "Plan",
    "Profile",
    "Target",
    "Unmapped",
    "build_plan",
    "convert",
    "load_profile",
]
