"""Joint torque regressor of BRUCE hung by the torso (fixed base), from pinocchio.

``pin.computeJointTorqueRegressor`` gives ``Y(q, v, a)`` (16 x 110) with ``tau = Y pi + armature * a`` for the
free-flyer model of :func:`bruce.model.pin_model.build_model`; ``pi`` stacks the 10 parameters of the 11 bodies in
:data:`bruce.sysid.params.BODY_NAMES` order. For the robot hung by the torso the base is at rest, upright
(identity orientation, gravity along -z of the base frame), so only the ten leg-joint rows (6..15) are measured and
the base columns drop out.

Identifiability. Besides the massless links (hip roll: fixed at zero, they are merged into the next body in
MuJoCo) some parameter combinations never reach any joint torque: a point mass on the axis of joint ``j`` moves the
same whether it belongs to link ``j-1`` or ``j`` (for the hip yaw joint, to the torso: not measured), so per-link
masses are only known through the regularizer (see ``docs/sysid.md``). :func:`identifiable_basis` finds the
identifiable subspace numerically (SVD of a random-state regressor stack).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bruce.config import RobotConfig
from bruce.sysid.params import BODY_NAMES, N_PARAMS, robot_params

N_LEG_JOINTS = 10
JOINT_ROWS = slice(6, 16)


@dataclass(frozen=True)
class FixedBaseRegressor:
    """Evaluates the fixed-base joint-torque regressor for trajectories (model built once)."""

    model: object
    data: object
    q_base: np.ndarray  # 7: base position and quaternion (x, y, z, w)
    armature: np.ndarray  # 10 joint armatures [kg m^2]

    @classmethod
    def from_robot(cls, robot: RobotConfig) -> "FixedBaseRegressor":
        from bruce.model.pin_model import build_model

        model = build_model(robot)
        q_base = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0])
        return cls(model, model.createData(), q_base, np.array(model.armature[6:]))

    def rows(self, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray, wrench: bool = False) -> np.ndarray:
        """(10 x 110) regressor of the leg-joint torques at one state (joint angles [rad], rates [rad/s, rad/s^2]);
        with ``wrench`` (16 x 110): first the 6 rows of the wrench [force; torque] the world exerts on the hung
        torso at its frame origin, torso frame (what a load cell in the hanger measures)."""
        import pinocchio as pin

        qf = np.concatenate([self.q_base, q])
        vf = np.concatenate([np.zeros(6), dq])
        af = np.concatenate([np.zeros(6), ddq])
        Y = pin.computeJointTorqueRegressor(self.model, self.data, qf, vf, af)
        return np.array(Y if wrench else Y[JOINT_ROWS])

    def stack(self, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray, wrench: bool = False) -> np.ndarray:
        """Stacked regressor ((r N) x 110, r = 10 or 16 with ``wrench``) for N samples (arrays N x 10),
        sample-major rows."""
        n = q.shape[0]
        r = N_LEG_JOINTS + (6 if wrench else 0)
        out = np.empty((n * r, N_PARAMS * len(BODY_NAMES)))
        for k in range(n):
            out[k * r:(k + 1) * r] = self.rows(q[k], dq[k], ddq[k], wrench)
        return out

    def torques(self, pi: np.ndarray, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray) -> np.ndarray:
        """Predicted joint torques (N x 10) [N m] for parameters ``pi`` (110), including the armature term."""
        Y = self.stack(q, dq, ddq)
        return (Y @ pi).reshape(-1, N_LEG_JOINTS) + ddq * self.armature


def body_columns(names: list[str] | tuple[str, ...]) -> np.ndarray:
    """Regressor column indices of the named bodies (10 each, in the given order)."""
    idx = [BODY_NAMES.index(n) for n in names]
    return np.concatenate([np.arange(i * N_PARAMS, (i + 1) * N_PARAMS) for i in idx])


def identified_bodies(robot: RobotConfig, legs_only: bool = True) -> list[str]:
    """Bodies whose parameters are fitted: all bodies with nominal mass > 0 (the torso excluded when hung: its
    parameters reach no joint torque)."""
    out = []
    for n in BODY_NAMES:
        if legs_only and n == "body":
            continue
        li = robot.body if n == "body" else robot.links[n]
        if li.mass > 0:
            out.append(n)
    return out


def param_scale(robot: RobotConfig, names: list[str], length: float = 0.1) -> np.ndarray:
    """Typical magnitude of each parameter of the named bodies: mass m0, first moments m0 L, inertias m0 L^2
    (``length`` L [m]); used to make the regressor columns comparable."""
    pi0 = robot_params(robot)
    out = []
    for n in names:
        m0 = pi0[BODY_NAMES.index(n) * N_PARAMS]
        out.append(m0 * np.array([1.0] + [length] * 3 + [length ** 2] * 6))
    return np.concatenate(out)


def identifiable_basis(reg: FixedBaseRegressor, robot: RobotConfig, names: list[str], n_samples: int = 200,
                       seed: int = 0, rtol: float = 1e-5, wrench: bool = False) -> np.ndarray:
    """Orthonormal basis (columns) of the identifiable subspace in SCALED coordinates (``pi = scale * x``) of the
    named bodies, from the regressor at random states within the joint limits (with the hanger wrench rows when
    ``wrench``)."""
    rng = np.random.default_rng(seed)
    lo = np.tile(robot.joints.lower, 2)
    hi = np.tile(robot.joints.upper, 2)
    q = rng.uniform(lo, hi, size=(n_samples, N_LEG_JOINTS))
    dq = rng.normal(scale=3.0, size=q.shape)
    ddq = rng.normal(scale=20.0, size=q.shape)
    Y = reg.stack(q, dq, ddq, wrench)[:, body_columns(names)] * param_scale(robot, names)
    e, V = np.linalg.eigh(Y.T @ Y)  # Gram eigen-decomposition: singular values squared, ascending
    keep = e > (rtol ** 2) * e[-1]
    return V[:, keep][:, ::-1]
