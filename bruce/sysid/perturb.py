"""A deliberately perturbed "true" robot for identification studies in simulation.

From a seed, every body with mass (torso and leg links; massless links stay massless) gets: mass scaled by a uniform
factor in ``1 +- mass_frac``; its COM moved by ``com_shift`` [m] in a random direction (link frame); and the
principal second moments of its mass distribution (eigenvalues of ``S = tr(I)/2 - I`` about the COM) scaled by
log-uniform factors in ``inertia_range`` — scaling S rather than I keeps every perturbed body physically consistent
(triangle inequalities hold). The perturbed config is an ordinary :class:`RobotConfig`, so the MuJoCo model is
generated from it exactly as for the nominal robot.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from bruce.config import LinkInertia, RobotConfig


def perturb_link(li: LinkInertia, rng: np.random.Generator, mass_frac: float, com_shift: float,
                 inertia_range: tuple[float, float]) -> LinkInertia:
    """One perturbed body (unchanged when ``li.mass == 0``)."""
    if li.mass <= 0:
        return li
    m = li.mass * (1.0 + rng.uniform(-mass_frac, mass_frac))
    d = rng.normal(size=3)
    com = np.asarray(li.com, float) + com_shift * d / np.linalg.norm(d)
    I = np.asarray(li.inertia, float)
    S = 0.5 * np.trace(I) * np.eye(3) - I
    w, V = np.linalg.eigh(S)
    lo, hi = np.log(inertia_range[0]), np.log(inertia_range[1])
    w = np.maximum(w, 0.0) * np.exp(rng.uniform(lo, hi, size=3))
    S2 = (V * w) @ V.T
    I2 = np.trace(S2) * np.eye(3) - S2
    return LinkInertia(m, com, 0.5 * (I2 + I2.T))


def perturb_robot(robot: RobotConfig, seed: int, mass_frac: float = 0.2, com_shift: float = 0.01,
                  inertia_range: tuple[float, float] = (0.5, 2.0)) -> RobotConfig:
    """The perturbed "true" robot of ``seed`` (deterministic). Kinematics, limits and armature are unchanged."""
    rng = np.random.default_rng(seed)
    body = perturb_link(robot.body, rng, mass_frac, com_shift, inertia_range)
    links = {k: perturb_link(v, rng, mass_frac, com_shift, inertia_range) for k, v in robot.links.items()}
    return dataclasses.replace(robot, body=body, links=links, source=f"{robot.source} perturbed seed={seed}")


def perturb_joints(robot: RobotConfig, seed: int, armature_frac: float = 0.3,
                   damping_range: tuple[float, float] = (0.005, 0.03),
                   friction_range: tuple[float, float] = (0.005, 0.03)) -> dict[str, np.ndarray]:
    """Joint-side truth of ``seed`` for the 10 leg joints (package order): ``armature`` [kg m^2] (config value x
    U(1 +- armature_frac)), viscous ``damping`` [N m s/rad] and dry ``frictionloss`` [N m] (uniform in the ranges).
    Drawn from a stream separate from :func:`perturb_robot`'s, so the body perturbation of a seed is unchanged."""
    rng = np.random.default_rng([seed, 7919])
    arm = np.tile(robot.actuators.joint_armature, 2) * (1 + rng.uniform(-armature_frac, armature_frac, 10))
    return {"armature": arm, "damping": rng.uniform(*damping_range, 10), "frictionloss": rng.uniform(*friction_range, 10)}
