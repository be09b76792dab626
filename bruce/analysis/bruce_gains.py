"""BRUCE's balance gains from the pinocchio model, with a stance foot's mid-foot point as the passive contact.

For stance leg ``s`` the mechanism is re-rooted at the mid-foot point ``mid_s`` (frame of
:func:`bruce.model.pin_model.build_model`): a passive spherical joint between the ground and the stance foot,
three virtual prismatic joints at the contact, and all 10 leg joints actuated (columns in the package's joint
order: right leg hip yaw .. ankle, then left leg; DH joint rates [rad/s]). The augmented inertia in the
coordinates ``q' = [v_c (3, world, the contact point's velocity), w_f (3, world, the stance foot's angular
velocity), thetadot (10)]`` is ``H' = T^T M T`` with ``v = T q'`` from the stance foot's
``LOCAL_WORLD_ALIGNED`` Jacobian ``J = [J_b | J_q]``: ``v_b = J_b^-1 (twist_f - J_q thetadot)``. Kinetic energy
is coordinate-free, so this is exactly the augmented inertia of eq. (2) (joint armature of the model included:
it is rotor inertia the actuators must also move).

Gains: rows world x and y (z up), the four horizontal gains of :mod:`bruce.analysis.gains`, unweighted norms.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bruce.analysis import kernels as K
from bruce.analysis.gains import GAIN_NAMES
from bruce.config import RobotConfig, load_toml
from bruce.enums import LEGS
from bruce.errors import UserError

NA = 10


@dataclass
class LegGains:
    """Gains with one stance foot as the passive contact. ``G`` (4, 2, 10): va, wa, ma, oa, rows world x, y;
    ``norms`` (4, 3, 3): [gain, rows (xy, x, y), norm (1, 2, inf)]; ``c`` (3,) contact -> COM [m] (world);
    ``singular``: Hbar_aa was pseudo-inverted."""

    G: np.ndarray
    norms: np.ndarray
    c: np.ndarray
    singular: bool = False

    def as_dict(self) -> dict[str, object]:
        d: dict[str, object] = {"c": self.c.copy(), "singular": bool(self.singular)}
        for i, g in enumerate(GAIN_NAMES):
            d[g] = self.G[i].copy()
            for r, row in enumerate(K.ROWS):
                for n, nk in enumerate(("1", "2", "inf")):
                    d[f"{g}_{row}_norm{nk}"] = float(self.norms[i, r, n])
        return d


class BruceGains:
    """Preallocated gain computation for BRUCE (one instance per thread). ``compute(q)`` fills ``self.legs``."""

    def __init__(self, robot: RobotConfig) -> None:
        import pinocchio as pin

        from bruce.model.pin_model import build_model

        self._pin = pin
        self.model = build_model(robot)
        self.data = self.model.createData()
        self.frame_ids = {leg: self.model.getFrameId(f"mid_{leg}") for leg in LEGS}
        self.mass = float(sum(inert.mass for inert in self.model.inertias))
        nv = self.model.nv
        self.J = np.zeros((6, nv))
        self.T = np.zeros((nv, nv))
        self.T[6:, 6:] = np.eye(nv - 6)
        self.Hp = np.zeros((nv, nv))
        self.c = np.zeros(3)
        self.wg = np.ones(2)
        self.Wa_inv = np.eye(NA)
        self.scratch = K.GainScratch(NA)
        self.legs = {leg: LegGains(np.zeros((4, 2, NA)), np.zeros((4, 3, 3)), np.zeros(3)) for leg in LEGS}

    def augmented(self, leg: str) -> tuple[np.ndarray, np.ndarray]:
        """``(H' (16, 16), c (3,))`` for stance leg ``leg`` at the configuration of the last :meth:`update`."""
        pin = self._pin
        J = pin.getFrameJacobian(self.model, self.data, self.frame_ids[leg], pin.LOCAL_WORLD_ALIGNED)
        Jb_inv = np.linalg.inv(J[:, :6])
        self.T[:6, :6] = Jb_inv
        self.T[:6, 6:] = -Jb_inv @ J[:, 6:]
        M = self.data.M
        np.matmul(self.T.T, M @ self.T, out=self.Hp)
        c = self.data.com[0] - self.data.oMf[self.frame_ids[leg]].translation
        return self.Hp, np.array(c)

    def update(self, q: np.ndarray) -> None:
        """Run the pinocchio algorithms for configuration ``q`` (17: base position, quaternion xyzw, 10 DH)."""
        pin = self._pin
        pin.crba(self.model, self.data, q)  # pinocchio 4.x fills the full symmetric data.M
        pin.computeJointJacobians(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)
        pin.centerOfMass(self.model, self.data, q, False)

    def compute(self, q: np.ndarray, legs: tuple[str, ...] = LEGS) -> dict[str, LegGains]:
        """Gains and norms for each stance leg in ``legs`` at configuration ``q``; returns ``self.legs``
        (arrays are overwritten by the next call)."""
        self.update(q)
        s = self.scratch
        for leg in legs:
            H, c = self.augmented(leg)
            out = self.legs[leg]
            out.c[:] = c
            out.singular = bool(K.gains_and_norms_kernel(H, out.c, self.mass, self.wg, self.Wa_inv, s.Hpp_inv, s.X,
                                                         s.Hb0a, s.Hbaa, s.L, s.M, s.A, out.G, out.norms))
        return self.legs


def named_poses(robot: RobotConfig) -> dict[str, np.ndarray]:
    """Per-leg DH joint angles (5,) of the named poses: ``stand`` and ``straight`` (robot.toml) and the extra
    analysis poses of ``config/gains.toml`` ``[bruce.poses]``."""
    poses = {"stand": np.asarray(robot.joints.stand, float), "straight": np.asarray(robot.joints.straight, float)}
    for k, v in load_toml("gains").get("bruce", {}).get("poses", {}).items():
        poses[k] = np.asarray(v, float)
    return poses


def configuration(theta: np.ndarray, quat_xyzw: np.ndarray | None = None,
                  p_wb: np.ndarray | None = None) -> np.ndarray:
    """Pinocchio ``q`` (17) from 10 DH joint angles (or 5, used for both legs), base orientation and position."""
    th = np.asarray(theta, float).ravel()
    if th.size == 5:
        th = np.concatenate([th, th])
    if th.size != NA:
        raise UserError(f"expected 5 or 10 joint angles, got {th.size}")
    q = np.zeros(17)
    if p_wb is not None:
        q[:3] = p_wb
    if quat_xyzw is None:
        q[6] = 1.0
    else:
        qq = np.asarray(quat_xyzw, float)
        n = float(np.linalg.norm(qq))
        if not np.isfinite(n) or n < 1e-9:
            raise UserError("base quaternion must be non-zero")
        q[3:7] = qq / n
    q[7:] = th
    return q
