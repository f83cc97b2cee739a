"""CRS A465 (first three joints) rebuilt from [V] App. A, C, D — see docs/crs_a465.md."""
from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import mujoco
import numpy as np
import pytest

from mjmanip.model import crs_a465 as crs
from mjmanip.util.compat import full_inertia
from mjmanip.model.mjcf import to_model
from mjmanip.servo.open_loop import check_model
from mjmanip.vision.scenes import scene_file, write_assets

ASSETS = Path(__file__).resolve().parents[1] / "assets"
RNG = np.random.default_rng(20090)


def random_q(n: int, rng: np.random.Generator = RNG) -> np.ndarray:
    return rng.uniform(crs.Q_LIMITS[:, 0], crs.Q_LIMITS[:, 1], (n, 3))


@pytest.fixture(scope="module", params=crs.VARIANTS)
def variant(request) -> str:
    return request.param


@pytest.fixture(scope="module")
def models() -> dict[str, mujoco.MjModel]:
    return {v: to_model(crs.crs_a465(v), **crs.MJCF_OPTIONS) for v in crs.VARIANTS}


def forward(model: mujoco.MjModel, q, qd=(0.0, 0.0, 0.0)) -> mujoco.MjData:
    data = mujoco.MjData(model)
    data.qpos[:], data.qvel[:] = q, qd
    mujoco.mj_forward(model, data)
    return data


def christoffel_fd(H_of, q: np.ndarray, qd: np.ndarray, eps: float = 1e-6) -> np.ndarray:
    """C from the Christoffel symbols of any H(q), by central differences (independent of the
    closed-form dH/dq in the module)."""
    dH = np.array([(H_of(q + eps * e) - H_of(q - eps * e)) / (2 * eps) for e in np.eye(3)])  # [i, k, j]
    gamma = 0.5 * (dH + dH.transpose(2, 1, 0) - dH.transpose(1, 0, 2))
    return np.einsum("ikj,i->kj", gamma, qd)


# ---------------------------------------------------------------------------------------------
# constants and kinematics [V App. C, D]
# ---------------------------------------------------------------------------------------------
def test_constants():
    assert crs.VOLT_TO_TORQUE == pytest.approx(100 * 0.1424 / 0.84) == pytest.approx(16.952380952)
    assert len(crs.P) == 18 and crs.P[3] == 0.0024 and crs.P[18] == 11.0
    assert crs.G_THESIS / 9.81 == pytest.approx(142.499, abs=1e-3)


def test_fk_matches_thesis_and_mujoco(models):
    robot = crs.crs_a465()
    assert robot.links[0].alpha == np.pi / 2 and (robot.links[1].a, robot.links[2].a) == (0.305, 0.406)
    np.testing.assert_allclose(crs.fk_position(crs.Q_HOME), [0.406, 0.0, 0.305], atol=1e-15)
    Q = random_q(25)
    np.testing.assert_allclose(robot.fk(Q)[:, :3, 3], crs.fk_position(Q), atol=1e-14)  # [V C.4–C.6]
    site = mujoco.mj_name2id(models["thesis"], mujoco.mjtObj.mjOBJ_SITE, "ee")
    for q in Q:
        np.testing.assert_allclose(forward(models["thesis"], q).site_xpos[site], crs.fk_position(q), atol=1e-12)


def test_jacobian_matches_thesis_and_mujoco(models):
    robot = crs.crs_a465()
    Q = random_q(25)
    F = robot.frames(Q)
    z1 = np.stack([np.sin(Q[:, 0]), -np.cos(Q[:, 0]), np.zeros(len(Q))], axis=1)
    np.testing.assert_allclose(F[:, 1, :3, 2], z1, atol=1e-15)  # z1 = z2 [V App. D]
    np.testing.assert_allclose(F[:, 2, :3, 2], z1, atol=1e-15)
    np.testing.assert_allclose(robot.jacobian(Q)[:, :3], crs.position_jacobian(Q), atol=1e-14)  # [V D.2]
    m = models["thesis"]
    site = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "ee")
    jacp = np.zeros((3, m.nv))
    for q in Q[:10]:
        mujoco.mj_jacSite(m, forward(m, q), jacp, None, site)
        np.testing.assert_allclose(jacp, crs.position_jacobian(q), atol=1e-12)


def test_limits_and_home():
    lim = crs.crs_a465().qlim
    np.testing.assert_allclose(lim, crs.Q_LIMITS)
    assert np.all((lim[:, 0] < crs.Q_HOME) & (crs.Q_HOME < lim[:, 1]))
    # CRS ±175°, ±90°, ±110° about its zero pose, which is our home
    np.testing.assert_allclose(np.rad2deg(lim - crs.Q_HOME[:, None]), [[-175, 175], [-90, 90], [-110, 110]])


# ---------------------------------------------------------------------------------------------
# source defects (docs/crs_a465.md §2)
# ---------------------------------------------------------------------------------------------
def test_resolved_forms_are_the_printed_ones_with_q3_offset():
    Q = random_q(30)
    Qd = crs.to_dynamic_q(Q)
    np.testing.assert_allclose(Qd[:, 2], Q[:, 2] + np.pi / 2)
    np.testing.assert_allclose(crs.to_kinematic_q(Qd), Q, atol=1e-15)
    np.testing.assert_allclose(crs.inertia(Q), crs.printed_inertia(Qd), atol=1e-14)  # aux7 resolved
    np.testing.assert_allclose(crs.gravity(Q), crs.printed_gravity(Qd), atol=1e-13)
    # H symmetric positive definite everywhere, with either aux7
    for aux7 in ("printed", "resolved"):
        ev = np.linalg.eigvalsh(crs.printed_inertia(crs.to_dynamic_q(random_q(400)), aux7=aux7))
        assert 2.0 < ev.min() and ev.max() < 11.83


def test_aux7_resolved_by_the_printed_coriolis(monkeypatch):
    """With only p7 non-zero, the printed C equals the Christoffel matrix of H with aux7 =
    ½ − ½cos 2q2, and the negative of the one with the printed aux7 = ½ + ½cos 2q2."""
    monkeypatch.setattr(crs, "P", {k: float(k == 7) for k in range(1, 19)})
    for q, qd in zip(random_q(5), RNG.normal(size=(5, 3))):
        qdyn = crs.to_dynamic_q(q)
        printed = crs.printed_coriolis(qdyn, qd)
        resolved = christoffel_fd(lambda x: crs.printed_inertia(x, aux7="resolved"), qdyn, qd)
        as_printed = christoffel_fd(lambda x: crs.printed_inertia(x, aux7="printed"), qdyn, qd)
        assert np.abs(printed).max() > 1e-3
        np.testing.assert_allclose(printed, resolved, atol=1e-9)
        np.testing.assert_allclose(printed, -as_printed, atol=1e-9)
    # and the printed aux7 would make p7 indistinguishable from p6 (identical regressors)
    qd_grid = crs.to_dynamic_q(random_q(50))
    a = crs._aux(qd_grid, "printed")
    np.testing.assert_array_equal(a[6], a[7])


#: Which printed C entries are wrong per parameter (only p_k ≠ 0): the table of the doc.
PRINTED_C_DEFECTS = {
    1: {(0, 0), (0, 1), (0, 2), (1, 0), (2, 0)},  # p1 parts of aux1 missing in sin(2q2+2q3) terms
    2: {(0, 0), (0, 1), (0, 2), (1, 0), (2, 0)},  # p2, likewise
    3: {(2, 0)},  # C31: cos(2q2+q3) coefficient printed 1, Christoffel ½
    4: {(0, 0), (0, 1), (0, 2), (1, 0), (2, 0)},  # p4, likewise
    5: set(),
    6: {(0, 1), (1, 0)},  # C12/C21: sin q2 printed, sin 2q2 needed
    7: set(),  # (with the resolved aux7)
}


@pytest.mark.parametrize("k", sorted(PRINTED_C_DEFECTS))
def test_printed_coriolis_defects_per_parameter(monkeypatch, k):
    monkeypatch.setattr(crs, "P", {j: float(j == k) for j in range(1, 19)})
    wrong = set()
    for q, qd in zip(random_q(6), RNG.normal(size=(6, 3))):
        qdyn = crs.to_dynamic_q(q)
        diff = crs.printed_coriolis(qdyn, qd) - christoffel_fd(crs.printed_inertia, qdyn, qd)
        wrong |= {tuple(ix) for ix in np.argwhere(np.abs(diff) > 1e-8)}
    assert wrong == PRINTED_C_DEFECTS[k]


def test_printed_coriolis_is_not_christoffel_but_ours_is():
    for q, qd in zip(random_q(10), RNG.normal(size=(10, 3))):
        qdyn = crs.to_dynamic_q(q)
        C = crs.coriolis(q, qd)
        np.testing.assert_allclose(C, christoffel_fd(crs.printed_inertia, qdyn, qd), atol=1e-9)
        Hdot = np.einsum("kij,k->ij", crs.inertia_derivative(q), qd)
        np.testing.assert_allclose(Hdot, (crs.inertia(q + 1e-6 * qd) - crs.inertia(q - 1e-6 * qd)) / 2e-6,
                                   atol=1e-8)
        N = Hdot - 2 * C
        np.testing.assert_allclose(N, -N.T, atol=1e-14)  # the Christoffel property
        Np = Hdot - 2 * crs.printed_coriolis(qdyn, qd)
        assert np.abs(Np + Np.T).max() > 1e-4  # the printed C breaks it
        assert np.abs(crs.printed_coriolis(qdyn, qd) - C).max() > 1e-4


def test_q3_offset_puts_the_forearm_com_on_the_forearm():
    """Fit H22 and g3 of the printed model, for a trial offset q3_dyn = q3_kin + δ, to a rigid
    link 3 whose first moment about the elbow is (μ along the forearm, ν across it):
    H22 = c + 2 a2 (μ cos q3 − ν sin q3), g3 = G (μ cos s − ν sin s), s = q2 + q3 (kinematic).
    Both H and g put the COM on the forearm line towards the tool only for δ = +π/2."""
    Q = random_q(40)
    s = Q[:, 1] + Q[:, 2]
    for delta, (mu_sign, nu_sign) in {np.pi / 2: (1, 0), 0.0: (0, -1), -np.pi / 2: (-1, 0)}.items():
        Qd = Q.copy()
        Qd[:, 2] += delta
        A = np.stack([np.ones(len(Q)), 2 * crs.A2 * np.cos(Q[:, 2]), -2 * crs.A2 * np.sin(Q[:, 2])], axis=1)
        (_, mu, nu), res, *_ = np.linalg.lstsq(A, crs.printed_inertia(Qd)[:, 1, 1], rcond=None)
        assert res[0] < 1e-20
        (Gmu, Gnu), res_g, *_ = np.linalg.lstsq(np.stack([np.cos(s), -np.sin(s)], 1),
                                               crs.printed_gravity(Qd)[:, 2], rcond=None)
        assert res_g[0] < 1e-20
        np.testing.assert_allclose([mu, nu], np.array([mu_sign, nu_sign]) * crs.P[3] / crs.A2, atol=1e-13)
        np.testing.assert_allclose([Gmu, Gnu], np.array([mu_sign, nu_sign]) * crs.P[18], atol=1e-12)


def test_printed_g_is_inconsistent_with_printed_h(models):
    """H identifies link 3's first moment about the elbow (m3·c3 = p3/a2) — it is the same in every
    rigid chain that reproduces H — while p18 = G·m3·c3 needs G = 142.5 × 9.81 m/s². p17's
    combination m2·c2 + m3·a2 is not identified by H, so p17 alone is consistent."""
    grid = crs._fit_grid()
    iu = np.triu_indices(3)
    Y = np.concatenate([crs.inertia_regressor(q)[iu] for q in grid])
    h = np.concatenate([crs.inertia(q)[iu] for q in grid])
    x, _, rank, sv = np.linalg.lstsq(Y, h, rcond=None)
    null = np.linalg.svd(Y)[2][rank:]  # rows span the null space
    w3 = np.zeros(33)
    w3[21], w3[20] = 1.0, crs.A3  # h3x + a3·m3: link 3's first moment about the elbow along x3
    w2 = np.zeros(33)
    w2[11], w2[10], w2[20] = 1.0, crs.A2, crs.A2  # (h2x + a2·m2) + a2·m3
    assert np.abs(null @ w3).max() < 1e-12  # identified by H ...
    # ... = 0.00787 kg·m, to the precision of the minimum-norm solution (√(m·r)·κ·ε·‖x‖∞·‖w3‖₁)
    kappa = sv[0] / sv[rank - 1]
    precision = np.sqrt(Y.shape[0] * rank) * kappa * np.finfo(float).eps * np.abs(x).max() * np.abs(w3).sum()
    assert abs(w3 @ x - crs.P[3] / crs.A2) <= precision
    assert np.abs(null @ w2).max() > 0.1  # not identified
    g3_at_earth = 9.81 * crs.P[3] / crs.A2
    assert g3_at_earth == pytest.approx(0.0772, abs=1e-4)
    assert crs.P[18] / g3_at_earth == pytest.approx(142.499, abs=1e-3)
    # the same on the compiled thesis chain put under 9.81 m/s²
    earth = to_model(crs.crs_a465("thesis").replace(gravity=(0, 0, -9.81)))
    q = np.array([0.3, 0.4, -0.4])  # q2 + q3 = 0: forearm horizontal
    assert forward(earth, q).qfrc_bias[2] == pytest.approx(g3_at_earth, rel=1e-12)


# ---------------------------------------------------------------------------------------------
# fitted rigid bodies and the two variants
# ---------------------------------------------------------------------------------------------
def test_full_regressor_fit_is_exact_and_the_variants_use_it():
    grid = crs._fit_grid()
    iu = np.triu_indices(3)
    Y = np.concatenate([crs.inertia_regressor(q)[iu] for q in grid])
    h = np.concatenate([crs.inertia(q)[iu] for q in grid])
    x, _, rank, _ = np.linalg.lstsq(Y, h, rcond=None)
    assert rank == 14
    assert np.abs(Y @ x - h).max() < 1e-12 * np.abs(h).max()
    pi = crs.fit_inertial_parameters("thesis").pi()
    assert np.abs(Y @ pi - h).max() < 1e-12 * np.abs(h).max()  # one of the exact solutions


def test_bounded_fit_agrees_with_scipy(variant):
    lsq_linear = pytest.importorskip("scipy.optimize").lsq_linear
    rng = np.random.default_rng(1)
    A, b = rng.normal(size=(40, 6)), rng.normal(size=40)
    lb = np.array([0.3, -np.inf, 0.0, 0.2, -1.0, 0.5])
    x, _ = crs._bounded_lstsq(A, b, np.where(np.isinf(lb), -1e300, lb))
    np.testing.assert_allclose(x, lsq_linear(A, b, bounds=(lb, np.inf), method="bvls").x, atol=1e-10)
    fit = crs.fit_inertial_parameters(variant)
    assert fit.active == (() if variant == "thesis" else ("sigma3_x", "sigma3_y"))
    assert fit.rms_residual < (1e-13 if variant == "thesis" else 0.31)


def test_links_are_physical(variant):
    robot = crs.crs_a465(variant)  # Link() refuses non-physical inertias
    fit = crs.fit_inertial_parameters(variant)
    assert np.all(fit.mass > 0) and np.all(fit.armature > 0)
    for link in robot.links:
        w = np.linalg.eigvalsh(link.inertia)
        assert w[0] > 0 and w[0] + w[1] >= w[2]
    c2, c3 = fit.com[1, 0] + crs.A2, fit.com[2, 0] + crs.A3  # COM distance from joints 2, 3
    assert 0 < c2 < crs.A2 and 0 < c3 < crs.A3  # inside the links


def test_thesis_variant_is_the_printed_plant(models):
    m = models["thesis"]
    assert m.opt.gravity[2] == pytest.approx(-crs.G_THESIS, rel=1e-14)
    for q in random_q(25):
        d = forward(m, q)
        H = crs.inertia(q)
        assert np.abs(full_inertia(m, d) - H).max() <= 1e-9 * np.abs(H).max()
        g = crs.gravity(q)
        assert np.abs(d.qfrc_bias - g).max() <= 1e-9 * np.abs(g).max()
        qd = RNG.normal(size=3)
        Cqd = forward(m, q, qd).qfrc_bias - d.qfrc_bias  # MuJoCo's Coriolis = Christoffel C of H
        np.testing.assert_allclose(Cqd, crs.coriolis(q, qd) @ qd, atol=1e-9 * np.abs(H).max())


def test_motor_friction_and_actuators(models, variant):
    m = models[variant]
    np.testing.assert_allclose(m.dof_damping, [25, 35, 36])
    np.testing.assert_allclose(m.dof_frictionloss, [0.2, 2.5, 2.5])
    np.testing.assert_allclose(m.actuator_gear[:, 0], crs.VOLT_TO_TORQUE)
    np.testing.assert_allclose(m.actuator_ctrlrange, [[-70, 70]] * 3)
    np.testing.assert_allclose(m.jnt_range, crs.Q_LIMITS)
    np.testing.assert_allclose(m.key_qpos[0], crs.Q_HOME)


#: Physical variant: max |ΔH_ij| over q (kg·m²), as reported in docs/crs_a465.md.
PHYSICAL_H_ERROR = np.array([[0.8640, 0.0, 0.0], [0.0, 0.6792, 0.6844], [0.0, 0.6844, 0.0]])


def test_physical_variant_g_exact_and_h_residual(models):
    m = models["physical"]
    fit = crs.fit_inertial_parameters("physical")
    assert m.opt.gravity[2] == -9.81
    np.testing.assert_allclose(fit.mass, crs.MASSES_PHYSICAL)
    errs = []
    for q in random_q(25):
        d = forward(m, q)
        g = crs.gravity(q)
        assert np.abs(d.qfrc_bias - g).max() <= 1e-9 * np.abs(g).max()
        M = full_inertia(m, d)  # the compiled model is the fitted bodies ...
        assert np.abs(M - crs.inertia_regressor(q) @ fit.pi()).max() <= 1e-12 * np.abs(M).max()
        errs.append(np.abs(M - crs.inertia(q)))
    res = crs.inertia_residual("physical")  # ... so the residual over the q grid is the model's
    np.testing.assert_allclose(res["abs"], PHYSICAL_H_ERROR, atol=1e-4)
    assert np.all(np.max(errs, axis=0) <= res["abs"] + 1e-9)
    assert res["rel_entry"][0, 0] == pytest.approx(0.428, abs=1e-3)  # H11: 43 % of its size
    assert res["rel_entry"][1, 1] == pytest.approx(0.0574, abs=1e-4)  # H22: 5.7 %
    assert res["rel_norm"] == pytest.approx(0.0933, abs=1e-4)
    thesis = crs.inertia_residual("thesis")
    # the thesis variant reproduces H exactly, to the fit's precision (≈ 1.5e-12 kg·m²)
    assert np.all(thesis["abs"] <= fit_precision(crs.fit_inertial_parameters("thesis")))


# ---------------------------------------------------------------------------------------------
# zero-voltage drop from home [V A.1] vs MuJoCo
# ---------------------------------------------------------------------------------------------
def reference_rhs(x: np.ndarray, v: np.ndarray) -> np.ndarray:
    """[V A.1] from the resolved closed forms. Coulomb friction p·sgn(q') for q' ≠ 0; at q' = 0
    the joint sticks while the rest of the torque is within ±p, else the friction is p·sgn(torque)
    (the set-valued sgn(0); sgn(0) = 0 would miss the friction over the first RK4 stage)."""
    q, qd = x[:3], x[3:]
    tau = crs.VOLT_TO_TORQUE * v - crs.coriolis(q, qd) @ qd - np.diag([crs.P[11], crs.P[12], crs.P[13]]) @ qd \
        - crs.gravity(q)
    p = np.array([crs.P[14], crs.P[15], crs.P[16]])
    fc = np.where(qd == 0, np.clip(tau, -p, p), p * np.sign(qd))
    return np.concatenate([qd, np.linalg.solve(crs.inertia(q), tau - fc)])


def rk4_drop(seconds: float = 2.0, h: float = 1e-3) -> np.ndarray:
    x = np.concatenate([crs.Q_HOME, np.zeros(3)])
    v = np.zeros(3)
    out = [x]
    for _ in range(int(round(seconds / h))):
        k1 = reference_rhs(x, v)
        k2 = reference_rhs(x + h / 2 * k1, v)
        k3 = reference_rhs(x + h / 2 * k2, v)
        k4 = reference_rhs(x + h * k3, v)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        out.append(x)
    return np.array(out)


@pytest.fixture(scope="module")
def reference_drop() -> np.ndarray:
    return rk4_drop()


def test_reference_drop_is_a_one_signed_droop(reference_drop):
    X = reference_drop
    assert np.all(X[:, 0] == 0) and np.all(X[:, 3] == 0)  # joint 1 sticks (g1 = 0, H12 = H13 = 0)
    assert np.all(X[1:, 4] < 0) and np.all(X[1:, 5] < 0)  # joints 2, 3 never reverse: sgn is constant
    z = crs.fk_position(X[:, :3])[:, 2]
    assert z[0] == pytest.approx(0.305) and z[-1] == pytest.approx(-0.0602, abs=1e-4)
    half = rk4_drop(h=5e-4)[::2]
    assert np.abs(half[:, :3] - X[:, :3]).max() < 1e-10  # the reference is converged in h
    np.testing.assert_allclose(crs.forward_dynamics(X[500, :3], X[500, 3:], np.zeros(3)),
                               reference_rhs(X[500], np.zeros(3))[3:], rtol=1e-14)


def test_mujoco_drop_matches_reference(models, reference_drop):
    """MuJoCo's frictionloss is a soft constraint: inside |J·qacc − aref| < R·p it acts like a stiff
    damper, outside it is exactly ±p. The droop starts with a net torque of −8.5 N·m on joints 2, 3,
    so it is outside that band from the first step; joint 1 has zero net torque and stays put."""
    m = models["thesis"]
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, 0)
    err = 0.0
    for k in range(1, 2001):
        mujoco.mj_step(m, d)
        err = max(err, np.abs(d.qpos - reference_drop[k, :3]).max())
        assert d.nefc == 3  # the three friction rows, no limit active
        np.testing.assert_allclose(np.abs(d.efc_force), [0.0, crs.P[15], crs.P[16]], atol=1e-12)
    assert err <= 1e-3
    assert err < 1e-4  # measured 4.7e-5 rad (implicitfast, 1 ms; RK4 at 1 ms gives 7e-11)
    # the physical variant (same g, H off by the residual above) ends the drop docs/crs_a465.md's
    # 3.9e-3 rad away (rounded to 0.1e-3), give or take the integration error bounded above
    mp = models["physical"]
    dp = mujoco.MjData(mp)
    mujoco.mj_resetDataKeyframe(mp, dp, 0)
    mujoco.mj_step(mp, dp, nstep=2000)
    assert np.abs(dp.qpos - reference_drop[-1, :3]).max() == pytest.approx(3.9e-3, abs=0.05e-3 + 1e-4)


# ---------------------------------------------------------------------------------------------
# assets, model check, bad input
# ---------------------------------------------------------------------------------------------
ASSET_FILES = sorted(p.name for p in ASSETS.glob("*.xml"))


@pytest.mark.parametrize("variant", ["thesis", "physical"])
@pytest.mark.parametrize("part", ["robot", "scene"])
def test_committed_assets_are_current(variant, part):
    """The committed file is what the code emits, as parsed XML: the same elements, attributes
    and words, and every number to the precision it is determined to. The inertials and
    armatures come from the least-squares fit (:func:`crs.fit_inertial_parameters`), whose
    backward-stable solution is determined to about √(m·n)·κ·ε·‖θ‖∞ absolute (Golub & Van Loan
    §5.3; m×n the system, κ its condition number, ≈ 12); every number is written with 15
    significant digits, so two writings of one value differ by up to 1e-14 relative. Written on
    MuJoCo 4.0.1 and emitted on 4.2.0 with today's numpy, the fitted inertias differ by up to
    8.5e-14 kg·m² (the tolerance here is ~1e-12)."""
    name = crs.asset_name(variant, part)
    text = crs.asset_xml(variant) if part == "robot" else scene_file(variant)
    atol = fit_precision(crs.fit_inertial_parameters(variant))
    _assert_same_xml(ET.fromstring((ASSETS / name).read_text()), ET.fromstring(text), atol=atol, rtol=1e-14,
                     where=f"assets/{name} (regenerate with `python scripts/make_assets.py`)")


def fit_precision(fit: crs.InertialFit) -> float:
    """√(m·n)·κ·ε·‖θ‖∞: how precisely the backward-stable least-squares fit determines its unknowns
    (Golub & Van Loan §5.3), m×n the system (6 upper-triangle entries of H per grid point × the
    unknowns left free), κ its condition number."""
    m, n = 6 * len(crs._fit_grid()), 6 - len(fit.active)
    return float(np.sqrt(m * n) * fit.condition * np.finfo(float).eps * max(abs(v) for v in fit.theta.values()))


def _numbers(text: str) -> np.ndarray | None:
    try:
        return np.array([float(w) for w in text.split()])
    except ValueError:
        return None


def _assert_same_xml(a: ET.Element, b: ET.Element, *, atol: float, rtol: float, where: str, path: str = "") -> None:
    path = f"{path}/{a.tag}[{a.get('name', '')}]"
    assert a.tag == b.tag and sorted(a.attrib) == sorted(b.attrib), f"{where}: {path} differs: {a.attrib} vs {b.attrib}"
    for key, va in a.attrib.items():
        vb = b.attrib[key]
        na, nb = _numbers(va), _numbers(vb)
        if na is None or nb is None or na.shape != nb.shape:
            assert va == vb, f"{where}: {path} {key}={va!r}, emitted {vb!r}"
        else:
            assert np.all(np.abs(na - nb) <= atol + rtol * np.abs(nb)), f"{where}: {path} {key}={va!r}, emitted {vb!r}"
    assert (a.text or "").strip() == (b.text or "").strip(), f"{where}: {path} text differs"
    assert len(a) == len(b), f"{where}: {path} has {len(a)} children, emitted {len(b)}"
    for ca, cb in zip(a, b):
        _assert_same_xml(ca, cb, atol=atol, rtol=rtol, where=where, path=path)


def test_the_asset_comparison_sees_a_changed_number_and_a_changed_word():
    text = crs.asset_xml("thesis")
    fit = crs.fit_inertial_parameters("thesis")
    assert fit.condition < 100  # the fit is well-conditioned: the tolerance above is ~1e-12 kg·m²
    for old, new in (('damping="25"', 'damping="25.000001"'), ('type="hinge"', 'type="slide"')):
        assert old in text
        with pytest.raises(AssertionError):
            _assert_same_xml(ET.fromstring(text.replace(old, new, 1)), ET.fromstring(text), atol=1e-12, rtol=1e-14,
                             where="test")


def test_assets_follow_menageries_split_and_load_and_write(tmp_path):
    """Robot files carry no floor, light or camera; scene files include their robot file and add
    them (the thesis' two cameras, an offscreen buffer for 2452 × 1026)."""
    assert ASSET_FILES == ["crs_a465.xml", "crs_a465_physical.xml", "scene_crs_a465.xml",
                           "scene_crs_a465_physical.xml"]
    paths = write_assets(tmp_path)
    assert sorted(p.name for p in paths) == ASSET_FILES
    robot = mujoco.MjModel.from_xml_path(str(tmp_path / "crs_a465.xml"))
    scene = mujoco.MjModel.from_xml_path(str(tmp_path / "scene_crs_a465.xml"))
    assert robot.ncam == 0 and robot.nlight == 0 and robot.ngeom == scene.ngeom - 2  # + floor, pedestal
    assert scene.ncam == 2 and (scene.vis.global_.offwidth, scene.vis.global_.offheight) == (2452, 1026)
    assert robot.nkey == 1 and robot.key(0).name == "home"
    d = mujoco.MjData(scene)
    d.qpos[:] = crs.Q_HOME
    mujoco.mj_forward(scene, d)
    np.testing.assert_allclose(d.qfrc_bias, crs.gravity(crs.Q_HOME), atol=1e-12)


@pytest.mark.parametrize("name", ASSET_FILES)
def test_check_model_over_every_committed_asset(name):
    """Menagerie's check on each file as committed: 2 s of random voltages, zero warnings, no NaN."""
    result = check_model(mujoco.MjModel.from_xml_path(str(ASSETS / name)), seconds=2.0)
    assert result.ok and not result["warnings"] and not result["nan"], result


def test_check_model(models, variant):
    result = check_model(models[variant], seconds=1.0)
    assert result.ok, result


@pytest.mark.parametrize("bad", ["bogus", "", "Thesis", None])
def test_bad_variant(bad):
    with pytest.raises(ValueError, match=r"thesis.*physical"):
        crs.crs_a465(bad)
    with pytest.raises(ValueError, match=r"thesis.*physical"):
        crs.fit_inertial_parameters(bad)
