"""Each scripted law recomputed by hand from its documented equations, at states drawn at random,
with gains away from the paper's (so a factor that is 1 or 0 there cannot hide), one arm and a
batch; and the names, signals and error messages the laws expose."""

import math

import numpy as np
import pytest

from baselines import (
    ComputedTorqueGains,
    PDGravityGains,
    VSCGains,
    adaptive_vsc,
    computed_torque,
    fixed_vsc,
    pd_gravity,
)
from crobot_gym.model import ArmParams, Circle, ConstrainedModel
from crobot_gym.policy import ControlContext

# An off-centre circle: L(q1) is not [1 0]^T, so L and J^T enter the laws for real.
MODEL = ConstrainedModel(ArmParams.paper(), Circle(radius=0.9, centre=(0.6, 0.3)))
CTX = ControlContext(nominal=MODEL, control_period=0.002, torque_limit=150.0)


def _states(n, seed=0):
    rng = np.random.default_rng(seed)
    q1 = rng.uniform(0.1, 0.5, n)
    q2 = MODEL.sigma(q1)
    qd1 = rng.uniform(-1.5, 1.5, n)
    _, L = MODEL.constraint_matrices(np.stack([q1, q2], -1))
    qd2 = L[:, 1, 0] * qd1
    lam = rng.uniform(5, 15, n)
    ref = rng.uniform([-0.2, -1, -3, 5], [0.8, 1, 3, 15], (n, 4))
    return np.column_stack([q1, q2, qd1, qd2, lam, ref])


def _JL(o):
    J, L = MODEL.constraint_matrices(o[:2][None])
    return J[0, 0], L[0, :, 0]


VSC = VSCGains(K_d=3.0, Lambda=2.5, K_lambda=0.5, eta=(1.0, 2.0, 3.0), delta=0.3, modulation_inner=0.05,
               modulation_outer=0.3, beta1=2.0, beta2=1.5, beta3=0.4, rho0=(1.0, 2.0, 0.5))  # fmt: skip


def _vsc_by_hand(o, g, rho):
    q1, qd1, lam, q1d, qd1d, qdd1d, lam_d = o[0], o[2], o[4], o[5], o[6], o[7], o[8]
    J, L = _JL(o)
    e, ed = q1 - q1d, qd1 - qd1d
    s1 = ed + g.Lambda * e
    qd_r, qdd_r = qd1d - g.Lambda * e, qdd1d - g.Lambda * ed
    factors = np.array([abs(qdd_r), (1 + g.beta3) * abs(qd1) * abs(qd_r), 1.0])
    gain = rho @ factors
    lam_c = lam_d - g.K_lambda * (lam - lam_d)
    u = -g.K_d * L * s1 - (g.beta2 / g.beta1) * gain * L * s1 / (abs(s1) + g.delta) - J * lam_c
    x = math.hypot(e, ed)
    m = min(max((x - g.modulation_inner) / (g.modulation_outer - g.modulation_inner), 0.0), 1.0)
    rho_next = rho + 0.002 * np.array(g.eta) * g.beta2 * m * s1 * s1 / (abs(s1) + g.delta) * factors
    return u, s1, lam_c, rho_next, x, m


def test_adaptive_vsc_is_11_to_16():
    obs = _states(6)
    c = adaptive_vsc(CTX, VSC)
    assert c.name == "adaptive_vsc" and np.array_equal(c.rho_hat, [1.0, 2.0, 0.5])
    c.reset()
    rho = np.array(VSC.rho0)
    for o in obs:  # one arm, six steps: the estimate carries over
        u, s1, lam_c, rho_next, x, m = _vsc_by_hand(o, VSC, rho)
        np.testing.assert_allclose(c(o), u, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(c.signals["s1"], [s1], rtol=1e-12)
        np.testing.assert_allclose(c.signals["lambda_c"], [lam_c], rtol=1e-12)
        np.testing.assert_allclose(c.signals["rho_hat"], rho, rtol=1e-12)  # the estimate the torque used
        assert c.signals["x_norm"] == pytest.approx(x) and c.signals["modulation"] == pytest.approx(m)
        np.testing.assert_allclose(c.rho_hat, rho_next, rtol=1e-12)
        rho = rho_next
    assert np.any(rho != np.array(VSC.rho0))
    batch = adaptive_vsc(CTX, VSC)  # a batch: each arm its own state, as one arm alone
    batch.reset()
    np.testing.assert_allclose(batch(obs), np.array([_vsc_by_hand(o, VSC, np.array(VSC.rho0))[0] for o in obs]), rtol=1e-12)


def test_fixed_vsc_holds_its_gains():
    g = VSCGains(**{**VSC.__dict__, "adapt": False})
    c = fixed_vsc(CTX, g)
    assert c.name == "fixed_vsc"
    c.reset()
    for o in _states(3, seed=1):
        np.testing.assert_allclose(c(o), _vsc_by_hand(o, g, np.array(g.rho0))[0], rtol=1e-12)
    np.testing.assert_array_equal(c.rho_hat, g.rho0)
    assert VSCGains.paper_fixed().rho0 == (3.5, 3.5, 20.0) and not VSCGains.paper_fixed().adapt
    with pytest.raises(ValueError, match="fixed_vsc holds rho_hat: pass gains with adapt=False"):
        fixed_vsc(CTX, VSC)


def test_computed_torque_is_mcclamroch_and_wang():
    g = ComputedTorqueGains(Lambda=3.0, K_lambda=0.6)
    c = computed_torque(CTX, g)
    c.reset()
    for o in _states(4, seed=2):
        q, qd = o[:2], o[2:4]
        t = MODEL.terms_at(q, qd)
        e, ed = o[0] - o[5], o[2] - o[6]
        qdd_cmd = o[7] - 2 * 3.0 * ed - 9.0 * e  # K_v = 2 Lambda, K_p = Lambda^2
        lam_c = o[8] - 0.6 * (o[4] - o[8])
        u = (t.D @ t.L)[:, 0] * qdd_cmd + t.B1[:, 0] * o[2] + t.G - t.J[0] * lam_c
        np.testing.assert_allclose(c(o), u, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(c.signals["s1"], [ed + 3.0 * e], rtol=1e-12)
        np.testing.assert_allclose(c.signals["lambda_c"], [lam_c], rtol=1e-12)
        np.testing.assert_allclose(c.signals["qdd_cmd"], [qdd_cmd], rtol=1e-12)


def test_pd_gravity_is_pd_on_s1_plus_gravity():
    g = PDGravityGains(K_d=2.0, Lambda=1.5, K_lambda=0.3)
    c = pd_gravity(CTX, g)
    c.reset()
    for o in _states(4, seed=3):
        J, L = _JL(o)
        s1 = (o[2] - o[6]) + 1.5 * (o[0] - o[5])
        lam_c = o[8] - 0.3 * (o[4] - o[8])
        u = -2.0 * L * s1 + MODEL.arm.gravity_vector(o[:2]) - J * lam_c
        np.testing.assert_allclose(c(o), u, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(c.signals["s1"], [s1], rtol=1e-12)
        np.testing.assert_allclose(c.signals["lambda_c"], [lam_c], rtol=1e-12)


@pytest.mark.parametrize("factory, gains, field", [
    (computed_torque, ComputedTorqueGains(Lambda=(1.0, 2.0)), "Lambda"),
    (computed_torque, ComputedTorqueGains(K_lambda=(1.0, 2.0)), "K_lambda"),
    (pd_gravity, PDGravityGains(K_d=(1.0, 2.0, 3.0)), "K_d"),
    (pd_gravity, PDGravityGains(Lambda=(1.0, 2.0)), "Lambda"),
    (pd_gravity, PDGravityGains(K_lambda=(1.0, 2.0)), "K_lambda"),
    (adaptive_vsc, VSCGains(K_d=(1.0, 2.0, 3.0)), "K_d"),
])  # fmt: skip
def test_a_gain_of_the_wrong_shape_is_named(factory, gains, field):
    with pytest.raises(ValueError, match=f"gain {field} must be a scalar"):
        factory(CTX, gains)


def test_controllers_describe_themselves():
    for factory, gains in ((adaptive_vsc, VSC), (computed_torque, ComputedTorqueGains()), (pd_gravity, PDGravityGains())):
        c = factory(CTX, gains)
        assert repr(c) == f"{type(c).__name__}({gains!r})"


def test_regressor_adaptive_is_slotine_li_on_the_reduced_model():
    """u = D a + C v + G - K_d L s1 - J^T lambda_c with v = L q_r1', a = L q_r1'' + L' q_r1'
    (Y theta is the model torque, and theta starts at the nominal parameters); L' by a central
    difference of L along q1, so the L' term is checked where it is not zero (off-centre circle).
    Then theta moves by -dt Gamma Y^T L s1."""
    from baselines import RegressorGains, regressor_adaptive

    g = RegressorGains(K_d=3.0, Lambda=2.0, K_lambda=0.4, Gamma=2.5)
    c = regressor_adaptive(CTX, g)
    c.reset()
    arm = MODEL.arm
    for o in _states(3, seed=4):
        q, qd = o[:2], o[2:4]
        J, L = _JL(o)
        h = 1e-6
        Lp = MODEL.constraint_matrices(np.array([[o[0] + h, MODEL.sigma(o[0] + h)]]))[1][0, :, 0]
        Lm = MODEL.constraint_matrices(np.array([[o[0] - h, MODEL.sigma(o[0] - h)]]))[1][0, :, 0]
        L_dot = (Lp - Lm) / (2 * h) * o[2]
        e, ed = o[0] - o[5], o[2] - o[6]
        s1, qd_r, qdd_r = ed + 2.0 * e, o[6] - 2.0 * e, o[7] - 2.0 * ed
        v, a = L * qd_r, L * qdd_r + L_dot * qd_r
        lam_c = o[8] - 0.4 * (o[4] - o[8])
        theta = c.theta_hat.copy()
        Y = arm.regressor(q, qd, v, a)
        model_torque = arm.inertia_matrix(q) @ a + arm.coriolis_matrix(q, qd) @ v + arm.gravity_vector(q)
        np.testing.assert_allclose(Y @ arm.theta(), model_torque, rtol=1e-9, atol=1e-9)  # Y theta_nominal = D a + C v + G
        u = Y @ theta - 3.0 * L * s1 - J * lam_c
        np.testing.assert_allclose(c(o), u, rtol=1e-6, atol=1e-6)  # L' by differences: ~1e-9
        np.testing.assert_allclose(c.signals["s1"], [s1], rtol=1e-12)
        np.testing.assert_allclose(c.signals["lambda_c"], [lam_c], rtol=1e-12)
        np.testing.assert_allclose(c.signals["theta_hat"], theta, rtol=1e-12)
        np.testing.assert_allclose(c.theta_hat, theta - 0.002 * 2.5 * (Y.T @ (L * s1)), rtol=1e-6, atol=1e-9)
    assert abs(L_dot).max() > 0.01  # the L' term was there to check


def test_vsc_gains_refuse_what_the_assumptions_exclude():
    VSCGains(beta3=0.0, modulation_inner=0.0)  # the boundaries themselves are allowed
    for bad, match in (({"delta": 0.0}, "delta must be > 0"), ({"modulation_inner": 0.4}, "modulation_inner < modulation_outer"),
                       ({"modulation_inner": -0.1}, "0 <= modulation_inner"), ({"beta1": 0.0}, "beta1 > 0"),
                       ({"beta2": 0.0}, "beta2 > 0"), ({"beta3": -0.1}, "beta3 >= 0"), ({"eta": (1.0, 2.0)}, "eta and rho0"),
                       ({"eta": (1.0, -2.0, 1.0)}, "eta and rho0"), ({"rho0": (1.0, 1.0)}, "eta and rho0"),
                       ({"rho0": (1.0, 1.0, -1.0)}, "eta and rho0")):  # fmt: skip
        with pytest.raises(ValueError, match=match):
            VSCGains(**bad)


@pytest.mark.parametrize("field", ["Lambda", "K_lambda"])
def test_vsc_and_regressor_gains_of_the_wrong_shape_are_named(field):
    from baselines import RegressorGains, regressor_adaptive

    for factory, gains in ((adaptive_vsc, VSCGains(**{field: (1.0, 2.0)})), (regressor_adaptive, RegressorGains(**{field: (1.0, 2.0)}))):
        with pytest.raises(ValueError, match=f"gain {field} must be a scalar"):
            factory(CTX, gains)
    with pytest.raises(ValueError, match="gain K_d must be a scalar"):
        regressor_adaptive(CTX, RegressorGains(K_d=(1.0, 2.0, 3.0)))


def test_residual_features_filter_and_scale_by_hand():
    """The residual policy's input and filter, entry by entry, with scales that differ per
    feature and per joint (a swapped or inverted scale changes a value)."""
    import math as _m

    from agents.residual import FEATURE_CLIP, MAX_SCALE, FeatureScales, ResidualFilter, _check_scale, residual_features

    s = FeatureScales(angle_error=0.1, velocity_error=0.2, force_error=3.0, velocity=4.0, acceleration=5.0, force=6.0, torque=7.0)
    o = np.array([0.3, 1.1, 0.8, -0.2, 12.0, 0.25, 0.4, -1.5, 9.0])
    f = residual_features(o, np.array([14.0, -21.0]), np.array([2.0, -3.0]), np.array([10.0, 5.0]), s)
    expected = [(0.3 - 0.25) / 0.1, (0.8 - 0.4) / 0.2, (12.0 - 9.0) / 3.0, _m.sin(0.3), _m.cos(0.3), 0.8 / 4.0, 0.4 / 4.0,
                -1.5 / 5.0, 9.0 / 6.0, 14.0 / 7.0, -21.0 / 7.0, 2.0 / 10.0, -3.0 / 5.0]  # fmt: skip
    np.testing.assert_allclose(f, expected, rtol=1e-6)
    assert f.dtype == np.float32
    far = residual_features(o * [100, 1, 1, 1, 100, 1, 1, 1, 1], np.array([1e4, -1e4]), np.zeros(2), np.array([10.0, 5.0]), s)
    assert far.max() == FEATURE_CLIP and far.min() == -FEATURE_CLIP
    batch = residual_features(np.stack([o, o]), np.array([14.0, -21.0]), np.array([2.0, -3.0]), np.array([10.0, 5.0]), s)
    np.testing.assert_allclose(batch, [f, f])

    scale = _check_scale((10.0, 5.0))
    filt = ResidualFilter(scale, 0.02, 0.002)
    alpha = 1.0 - _m.exp(-0.1)
    assert filt.alpha == pytest.approx(alpha) and np.array_equal(filt.r, [0.0, 0.0])
    np.testing.assert_allclose(filt(np.array([3.0, -2.0])), alpha * np.array([10.0, -5.0]))  # the action is clipped to [-1, 1]
    assert ResidualFilter(scale, 0.0, 0.002)(np.array([0.5, -0.5])) == pytest.approx([5.0, -2.5])  # no filter: at once
    filt.reset()
    np.testing.assert_array_equal(filt.r, [0.0, 0.0])
    out = filt(np.array([[1.0, 1.0], [-1.0, -1.0], [0.5, 0.0]]))  # a batch: one residual per arm
    assert out.shape == (3, 2)
    filt.reset(indices=np.array([1]))
    np.testing.assert_array_equal(filt.r[1], [0.0, 0.0])
    assert np.all(filt.r[0] > 0)
    for bad in (0.0, -1.0, MAX_SCALE + 1e-9, float("nan"), (1.0, 0.0)):
        with pytest.raises(ValueError, match="residual scale must be a number or two numbers in"):
            _check_scale(bad)
    assert np.array_equal(_check_scale(MAX_SCALE), [MAX_SCALE, MAX_SCALE]) and np.array_equal(_check_scale(0.5), [0.5, 0.5])
    for bad in (-0.01, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="filter_time must be >= 0"):
            ResidualFilter(scale, bad, 0.002)
