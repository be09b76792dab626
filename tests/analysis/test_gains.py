"""Generalized gains (eqs. 1-17), the 5-link biped model, invariances, and the numba kernels against the
numpy reference."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from bruce.analysis import biped5 as B
from bruce.analysis import gains as Gm
from bruce.analysis import kernels as K

RNG = np.random.default_rng(8)
PARAMS = B.Biped5Params(mb=0.6, lb=0.3, mt=0.4, lt=0.55, cb=0.35, ct=0.6, cs=0.3)


def random_pose(cfg: B.Biped5Config, rng=RNG) -> np.ndarray:
    lo = np.array([cfg.pose_ranges[n][0] for n in B.POSE_NAMES])
    hi = np.array([cfg.pose_ranges[n][1] for n in B.POSE_NAMES])
    return lo + rng.random(7) * (hi - lo)


@pytest.fixture(scope="module")
def cfg():
    return B.load_biped5()


# ------------------------------------------------------------------------------------------ planar 2-link

def test_planar_two_link_against_hand_derivation():
    """Point masses m1 at the end of link 1 (passive, on the contact) and m2 at the end of link 2 (actuated).
    Hand derivation: the passive joint takes no impulse, so the angular momentum about the contact stays zero:
    (m1 l1^2 + m2 |p2|^2) dth1 + m2 p2.(p2 - p1) dth2 = 0; then dc = sum m_i v_i / m with v = z x r."""
    m1, m2, l1, l2, th1, th2 = 2.0, 3.0, 0.7, 0.5, 0.3, -0.8
    u1 = np.array([-np.sin(th1), np.cos(th1)])
    u2 = np.array([-np.sin(th1 + th2), np.cos(th1 + th2)])
    p1 = l1 * u1
    p2 = p1 + l2 * u2
    m = m1 + m2
    c = (m1 * p1 + m2 * p2) / m

    def zx(r):  # z x r in the plane
        return np.array([-r[1], r[0]])

    # augmented inertia [x, y, th1, th2] from the point-mass Jacobians
    J1 = np.column_stack([np.eye(2), zx(p1), np.zeros(2)])
    J2 = np.column_stack([np.eye(2), zx(p2), zx(p2 - p1)])
    H = m1 * J1.T @ J1 + m2 * J2.T @ J2
    b = Gm.gain_basis(H, c, m, n0=2, n_p=1)
    g = Gm.horizontal_gains(b)

    H11 = m1 * l1**2 + m2 * p2 @ p2
    H12 = m2 * p2 @ (p2 - p1)
    H22 = m2 * (p2 - p1) @ (p2 - p1)
    dth1 = -H12 / H11  # per unit dth2
    dc = (m1 * zx(p1) * dth1 + m2 * (zx(p2) * dth1 + zx(p2 - p1))) / m
    Gv = dc[0]
    Gw = (c[0] * dc[1] - c[1] * dc[0]) / (c @ c)
    Hbar22 = H22 - H12**2 / H11  # impulse per unit joint-velocity step
    Gm_ = m * dc[0] / Hbar22
    Go = m * (c[0] * dc[1] - c[1] * dc[0]) / Hbar22
    assert g["va"].shape == (1, 1)
    np.testing.assert_allclose([g["va"][0, 0], g["wa"][0, 0], g["ma"][0, 0], g["oa"][0, 0]], [Gv, Gw, Gm_, Go],
                               rtol=1e-12)
    # and the angular momentum about the contact really is zero after the step
    v1 = zx(p1) * dth1
    v2 = zx(p2) * dth1 + zx(p2 - p1)
    L = m1 * (p1[0] * v1[1] - p1[1] * v1[0]) + m2 * (p2[0] * v2[1] - p2[1] * v2[0])
    assert abs(L) < 1e-12


# ------------------------------------------------------------------------------------------ eqs 10-11, 13, 9

def test_momentum_is_velocity_times_hbar_aa_inverse(cfg):
    for _ in range(5):
        H, c = B.augmented_inertia(PARAMS, random_pose(cfg))
        b = Gm.gain_basis(H, c, cfg.mass_total)
        g = Gm.horizontal_gains(b)
        Haa_bar = Gm.hbar(H, np.arange(3, 6), np.arange(6, 12), np.arange(6, 12))
        inv = np.linalg.inv(Haa_bar)
        np.testing.assert_allclose(g["ma"], cfg.mass_total * g["va"] @ inv, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(g["oa"], cfg.mass_total * (c @ c) * g["wa"] @ inv, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(Gm.momentum_from_velocity(g["va"], b, "va"), g["ma"], rtol=1e-9, atol=1e-12)


def test_gains_solve_the_impulsive_dynamics(cfg):
    """Eq. (2)/(9) directly: for a joint impulse iota_a (no passive impulse, virtual joints locked), solve the
    9 lower rows of H' and read iota_0 = dl; the gain matrices must give the same dl_xy and (c x dl)_xy."""
    H, c = B.augmented_inertia(PARAMS, random_pose(cfg))
    b = Gm.gain_basis(H, c, cfg.mass_total)
    g = Gm.horizontal_gains(b)
    iota = RNG.normal(size=6)
    dq = np.linalg.solve(H[3:, 3:], np.concatenate([np.zeros(3), iota]))
    dl = H[:3, 3:] @ dq
    np.testing.assert_allclose(g["ma"] @ iota, dl[:2], rtol=1e-9)
    np.testing.assert_allclose(g["oa"] @ iota, np.cross(c, dl)[:2], rtol=1e-9)
    # velocity step: the passive joints react so the angular momentum about the contact stays zero
    dqa = RNG.normal(size=6)
    dqp = -np.linalg.solve(H[3:6, 3:6], H[3:6, 6:] @ dqa)
    dc = (H[:3, 3:6] @ dqp + H[:3, 6:] @ dqa) / cfg.mass_total
    np.testing.assert_allclose(g["va"] @ dqa, dc[:2], rtol=1e-9)
    np.testing.assert_allclose(g["wa"] @ dqa, (np.cross(c, dc) / (c @ c))[:2], rtol=1e-9)


def test_spatial_gain_structure(cfg):
    """Eqs. (12)-(15): G_h(dq) = [-[c x]; I] Hbar_0a, i.e. k_C = -m c^2 G_w and l = m [G_v; G_g]."""
    H, c = B.augmented_inertia(PARAMS, random_pose(cfg))
    b = Gm.gain_basis(H, c, cfg.mass_total)
    Gh = Gm.table_gain(b, "spatial_velocity")
    Gw = Gm.table_gain(b, "angular_velocity")
    Gv = Gm.table_gain(b, "linear_velocity")
    m = cfg.mass_total
    np.testing.assert_allclose(Gh[:3], -m * (c @ c) * Gw, atol=1e-12)
    np.testing.assert_allclose(Gh[3:5], m * Gv, atol=1e-12)
    Ghm = Gm.table_gain(b, "spatial_momentum")
    np.testing.assert_allclose(Ghm[:3], -Gm.table_gain(b, "angular_momentum"), atol=1e-12)
    np.testing.assert_allclose(Ghm, Gh @ b.Hbar_aa_inv, atol=1e-12)


def test_passive_parameterisation_does_not_matter(cfg):
    """Gains are unchanged by any invertible change of the passive velocity coordinates."""
    H, c = B.augmented_inertia(PARAMS, random_pose(cfg))
    T = np.eye(12)
    T[3:6, 3:6] = RNG.normal(size=(3, 3)) + 3 * np.eye(3)
    g1 = Gm.horizontal_gains(Gm.gain_basis(H, c, cfg.mass_total))
    g2 = Gm.horizontal_gains(Gm.gain_basis(T.T @ H @ T, c, cfg.mass_total))
    for k in Gm.GAIN_NAMES:
        np.testing.assert_allclose(g1[k], g2[k], rtol=1e-9, atol=1e-12)


# ------------------------------------------------------------------------------------------ 5-link model

def _pinocchio_biped5(phys: np.ndarray) -> pin.Model:
    """The same biped built independently as a pinocchio tree: PX, PY, PZ, spherical, then revolute joints."""
    m_, lh, ls, lt, cs, ct, cb, ms, mt, mb, Is, It, Ib = phys
    model = pin.Model()
    j = 0
    for jm in (pin.JointModelPX(), pin.JointModelPY(), pin.JointModelPZ()):
        j = model.addJoint(j, jm, pin.SE3.Identity(), f"virt{j}")

    def rod(mass, lever, I):
        return pin.Inertia(mass, np.asarray(lever, float), np.diag([I, I, 0.0]))

    sph = model.addJoint(j, pin.JointModelSpherical(), pin.SE3.Identity(), "passive")
    model.appendBodyToJoint(sph, rod(ms, [0, 0, cs], Is), pin.SE3.Identity())
    k1 = model.addJoint(sph, pin.JointModelRX(), pin.SE3(np.eye(3), np.array([0, 0, ls])), "k1")
    model.appendBodyToJoint(k1, rod(mt, [0, 0, ct], It), pin.SE3.Identity())
    h1x = model.addJoint(k1, pin.JointModelRX(), pin.SE3(np.eye(3), np.array([0, 0, lt])), "h1x")
    h1y = model.addJoint(h1x, pin.JointModelRY(), pin.SE3.Identity(), "h1y")
    model.appendBodyToJoint(h1y, rod(mb, [lh / 2, 0, cb], Ib), pin.SE3.Identity())
    h2y = model.addJoint(h1y, pin.JointModelRY(), pin.SE3(np.eye(3), np.array([lh, 0, 0])), "h2y")
    h2x = model.addJoint(h2y, pin.JointModelRX(), pin.SE3.Identity(), "h2x")
    model.appendBodyToJoint(h2x, rod(mt, [0, 0, -(lt - ct)], It), pin.SE3.Identity())
    k2 = model.addJoint(h2x, pin.JointModelRX(), pin.SE3(np.eye(3), np.array([0, 0, -lt])), "k2")
    model.appendBodyToJoint(k2, rod(ms, [0, 0, -(ls - cs)], Is), pin.SE3.Identity())
    return model


@pytest.mark.parametrize("radii", [(0.0, 0.0, 0.0), (0.3, 0.5, 0.2)])
def test_biped5_matches_an_independent_pinocchio_model(cfg, radii):
    p = B.Biped5Params(*PARAMS.as_array()[:7], *radii)
    phys = B.physical(p, cfg.mass_total, cfg.length_total, cfg.hip_width_ratio)
    model = _pinocchio_biped5(phys)
    data = model.createData()
    for _ in range(4):
        px, py, bx, by, lx, ly, k = random_pose(cfg)
        R = pin.utils.rpyToMatrix(0, py, 0) @ pin.utils.rpyToMatrix(px, 0, 0)
        quat = pin.Quaternion(R).coeffs()  # x y z w
        q = np.concatenate([[0, 0, 0], quat, [0.0, bx - px, by - py, ly - by, lx - bx, -k]])
        M = pin.crba(model, data, q)
        c_pin = pin.centerOfMass(model, data, q)
        H, c = B.augmented_inertia(p, [px, py, bx, by, lx, ly, k], cfg.mass_total, cfg.length_total,
                                   cfg.hip_width_ratio)
        np.testing.assert_allclose(c, c_pin, atol=1e-12)
        S = np.diag([1.0] * 11 + [-1.0])  # our swing knee coordinate is minus pinocchio's joint angle
        Mp = S @ M @ S
        bp = Gm.gain_basis(Mp, c_pin, cfg.mass_total)
        b = Gm.gain_basis(H, c, cfg.mass_total)
        np.testing.assert_allclose(H[:3, 6:], Mp[:3, 6:], atol=1e-10)
        np.testing.assert_allclose(H[6:, 6:], Mp[6:, 6:], atol=1e-10)
        np.testing.assert_allclose(b.Hbar_0a, bp.Hbar_0a, atol=1e-10)
        np.testing.assert_allclose(b.Hbar_aa, bp.Hbar_aa, atol=1e-10)


def test_numba_kernel_matches_reference(cfg):
    s = K.GainScratch(6)
    G = np.zeros((4, 2, 6))
    nrm = np.zeros((4, 3, 3))
    wg = np.array([2.0, 0.5])
    Wa = np.diag(cfg.weights["wa_hips"]) + 0.1  # a full SPD weight
    Wa_inv = np.linalg.inv(Wa)
    from bruce.analysis.norms import weighted_norm

    for _ in range(5):
        H, c = B.augmented_inertia(PARAMS, random_pose(cfg))
        K.gains_and_norms_kernel(H, c, cfg.mass_total, wg, Wa_inv, s.Hpp_inv, s.X, s.Hb0a, s.Hbaa, s.L, s.M, s.A,
                                 G, nrm)
        ref = Gm.horizontal_gains(Gm.gain_basis(H, c, cfg.mass_total))
        for i, name in enumerate(Gm.GAIN_NAMES):
            np.testing.assert_allclose(G[i], ref[name], rtol=1e-8, atol=1e-12)
            for r, rows in enumerate(([0, 1], [0], [1])):
                for n, p in enumerate(("1", "2", "inf")):
                    want = weighted_norm(ref[name][rows], p, np.diag(wg[rows]), Wa)
                    assert nrm[i, r, n] == pytest.approx(want, rel=1e-8)


def test_singular_poses_use_the_pseudo_inverse(cfg):
    """Point masses: Hbar_aa is singular exactly when the swing knee is straight and lx = bx. On an odd grid
    that is N^4 of the N^7 poses; with body inertia none are. The momentum gains there use the pseudo-inverse."""
    res = B.grid_objectives(PARAMS, 3, cfg)
    assert res.n_singular == 3**4
    res_r = B.grid_objectives(B.Biped5Params(*PARAMS.as_array()[:7], 0.2, 0.2, 0.2), 3, cfg)
    assert res_r.n_singular == 0
    pose = np.array([0.2, 0.1, 0.1, -0.05, 0.1, 0.05, 0.0])
    H, c = B.augmented_inertia(PARAMS, pose)
    b = Gm.gain_basis(H, c, cfg.mass_total)
    assert b.singular
    assert np.linalg.eigvalsh(b.Hbar_aa)[0] < 1e-12 * np.linalg.eigvalsh(b.Hbar_aa)[-1]
    # the null motion moves no mass (zero linear momentum), so any impulse in the range of Hbar_aa gives one
    # well-defined momentum change, and the pseudo-inverse gives exactly that one
    w, V = np.linalg.eigh(b.Hbar_aa)
    assert np.abs(b.Hbar_0a @ V[:, 0]).max() < 1e-9 * np.abs(b.Hbar_0a).max()
    g0 = Gm.horizontal_gains(b)
    u = RNG.normal(size=6)
    np.testing.assert_allclose(g0["ma"] @ (b.Hbar_aa @ u), b.Hbar_0a[:2] @ u, rtol=1e-7, atol=1e-9)
    # the numba kernel takes the same pseudo-inverse
    s = K.GainScratch(6)
    G = np.zeros((4, 2, 6))
    assert K.gains_and_norms_kernel(H, c, cfg.mass_total, np.ones(2), np.eye(6), s.Hpp_inv, s.X, s.Hb0a, s.Hbaa,
                                    s.L, s.M, s.A, G, np.zeros((4, 3, 3)))
    np.testing.assert_allclose(G[2], g0["ma"], rtol=1e-6, atol=1e-8)
    # an off-grid pose with a bent knee is regular
    assert not Gm.gain_basis(*B.augmented_inertia(PARAMS, pose + [0, 0, 0, 0, 0, 0, 0.3]), cfg.mass_total).singular


# ------------------------------------------------------------------------------------------ invariances

def _objectives(p, m, l, n=2, cfg=None):
    phys = B.physical(p, m, l, cfg.hip_width_ratio)
    return B._grid_with(phys, B.pose_grid(cfg, n), np.ones(2), np.eye(6)).mean


def test_gains_invariant_to_total_mass(cfg):
    a = _objectives(PARAMS, 50.0, 1.0, cfg=cfg)
    b = _objectives(PARAMS, 173.0, 1.0, cfg=cfg)
    np.testing.assert_allclose(a, b, rtol=1e-9)
    pose = random_pose(cfg)
    ga = Gm.horizontal_gains(Gm.gain_basis(*B.augmented_inertia(PARAMS, pose, 50.0), 50.0))
    gb = Gm.horizontal_gains(Gm.gain_basis(*B.augmented_inertia(PARAMS, pose, 7.0), 7.0))
    for k in Gm.GAIN_NAMES:
        np.testing.assert_allclose(ga[k], gb[k], rtol=1e-9, atol=1e-14)


def test_length_scaling(cfg):
    """Angular gains are invariant to the total length; G_v scales as l (units m), G_m as 1/l (units 1/m)."""
    s = 2.7
    a = _objectives(PARAMS, 50.0, 1.0, cfg=cfg)
    b = _objectives(PARAMS, 50.0, s, cfg=cfg)
    gi = {g: i for i, g in enumerate(Gm.GAIN_NAMES)}
    np.testing.assert_allclose(b[gi["wa"]], a[gi["wa"]], rtol=1e-9)
    np.testing.assert_allclose(b[gi["oa"]], a[gi["oa"]], rtol=1e-9)
    np.testing.assert_allclose(b[gi["va"]], s * a[gi["va"]], rtol=1e-9)
    np.testing.assert_allclose(b[gi["ma"]], a[gi["ma"]] / s, rtol=1e-9)
    # and the linear gains do change (the assertion above is not vacuous)
    assert not np.allclose(b[gi["va"]], a[gi["va"]])


def test_objective_depends_on_parameters(cfg):
    a = B.grid_objectives(PARAMS, 2, cfg).mean
    b = B.grid_objectives(B.Biped5Params(0.7, 0.3, 0.4, 0.55, 0.35, 0.6, 0.3), 2, cfg).mean
    assert np.all(np.abs(a - b) > 1e-6 * np.abs(a))


def test_grid_is_product_of_ranges(cfg):
    g = B.pose_grid(cfg, 5)
    assert g.shape == (7, 5)
    assert g[0, 0] == pytest.approx(-np.pi / 6) and g[0, -1] == pytest.approx(np.pi / 6)
    assert g[1, 0] == pytest.approx(-np.pi / 18) and g[1, -1] == pytest.approx(np.pi / 9)
    assert g[6, 0] == 0.0 and g[6, -1] == pytest.approx(np.pi / 3)
    # grid mean = mean of per-pose objectives computed one by one with the reference
    p = PARAMS
    n = 2
    grid = B.pose_grid(cfg, n)
    import itertools

    from bruce.analysis.norms import weighted_norm

    vals = []
    for idx in itertools.product(range(n), repeat=7):
        q = grid[np.arange(7), list(idx)]
        g = Gm.horizontal_gains(Gm.gain_basis(*B.augmented_inertia(p, q), cfg.mass_total))
        vals.append(weighted_norm(g["oa"], "2"))
    assert B.grid_objectives(p, n, cfg).objective("oa", "xy", "2") == pytest.approx(np.mean(vals), rel=1e-10)


def test_parse_params_errors(cfg):
    from bruce.errors import UserError

    p = B.parse_params("mb=0.5,lb=0.25,mt=0.25,lt=0.33333,cb=0.75,ct=0.25,cs=0.25", cfg)
    assert p.lt == pytest.approx(1 / 3)
    for bad in ("mb=0.5", "mb=0.9,lb=0.3,mt=0.4,lt=0.5,cb=0.5,ct=0.5,cs=0.5", "mb=x,lb=0.3",
                "zz=1,mb=0.6,lb=0.3,mt=0.4,lt=0.5,cb=0.5,ct=0.5,cs=0.5"):
        with pytest.raises(UserError):
            B.parse_params(bad, cfg)
