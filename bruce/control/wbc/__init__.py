"""Whole-body control (dissertation section 4.4): weighted QP over joint accelerations and contact forces.

- :mod:`~bruce.control.wbc.references`: :class:`WbcReferences`, what the planner asks for.
- :mod:`~bruce.control.wbc.command`: :class:`WbcCommand` (the one :class:`JointCommand` + the QP solution) and
  :class:`WbcStatus`.
- :mod:`~bruce.control.wbc.params`: ``config/wbc.toml`` (Table 4.1 weights and gains per phase).
- :mod:`~bruce.control.wbc.qp`: the OSQP problem with a fixed sparsity pattern, updated in place.
- :mod:`~bruce.control.wbc.swing_ik`: swing-leg IK for the joint-PD compensation (4.43).
- :mod:`~bruce.control.wbc.controller`: :class:`WholeBodyController`, the component.
"""

from bruce.control.wbc.command import MODE_DAMPING, MODE_PD, MODE_TORQUE, JointCommand, WbcCommand, WbcStatus
from bruce.control.wbc.controller import WholeBodyController
from bruce.control.wbc.params import WbcParams, load_wbc_params
from bruce.control.wbc.references import WbcReferences

__all__ = ["JointCommand", "MODE_DAMPING", "MODE_PD", "MODE_TORQUE", "WbcCommand", "WbcParams", "WbcReferences",
           "WbcStatus", "WholeBodyController", "load_wbc_params"]
