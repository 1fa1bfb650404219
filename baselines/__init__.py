"""Scripted baselines: the paper's adaptive VSC, its fixed-gain version, computed torque, PD+G,
and a regressor-based (Slotine-Li) adaptive law.

Each is a factory ``f(context, gains=None) -> controller``; the controller maps an
observation of ``ConstrainedArm-v1`` to joint torques and can be reset. They are registered with
the evaluation as the ``crobot_gym.policies`` entry points of this distribution, and listed in
:data:`CONTROLLERS`.
"""

from baselines.computed_torque import (
    ComputedTorque,
    ComputedTorqueGains,
    PDGravity,
    PDGravityGains,
    computed_torque,
    pd_gravity,
)
from baselines.regressor_adaptive import RegressorAdaptive, RegressorGains, regressor_adaptive
from baselines.vsc import VariableStructureController, VSCGains, adaptive_vsc, fixed_vsc, modulation

# The order of tables and figures (crobot_gym.evaluation.default_policies): the paper's laws first.
for _rank, _factory in enumerate((adaptive_vsc, fixed_vsc, computed_torque, regressor_adaptive, pd_gravity)):
    _factory.rank = _rank

#: The scripted baselines by name.
CONTROLLERS = {
    "adaptive_vsc": adaptive_vsc,
    "fixed_vsc": fixed_vsc,
    "computed_torque": computed_torque,
    "pd_gravity": pd_gravity,
    "regressor_adaptive": regressor_adaptive,
}

__all__ = [
    "CONTROLLERS", "ComputedTorque", "ComputedTorqueGains", "PDGravity", "PDGravityGains",
    "VSCGains", "VariableStructureController", "adaptive_vsc", "computed_torque", "fixed_vsc",
    "modulation", "pd_gravity", "RegressorAdaptive", "RegressorGains", "regressor_adaptive",
]  # fmt: skip
