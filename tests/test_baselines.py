"""Scripted baselines on the paper scenario, and the evaluation CLI."""

import json

import gymnasium as gym
import numpy as np
import pytest

import crobot_gym  # noqa: F401
from baselines import CONTROLLERS, VSCGains, adaptive_vsc, fixed_vsc, modulation
from crobot_gym.cli import main
from crobot_gym.evaluation import evaluate, get_policy_factory
from crobot_gym.metrics import METRICS, compute_metrics
from crobot_gym.rollout import run_episode


@pytest.fixture(scope="module")
def paper_runs():
    env = gym.make("ConstrainedArm-v1")
    ctx = env.unwrapped.control_context
    return env, {name: run_episode(env, f(ctx), seed=0) for name, f in CONTROLLERS.items()}


#: Peak tracking error [deg] over the paper episode, per controller: the measured peak (17.7,
#: 2.16, 0.020, 0.008, 6.1) with about 15% margin. The paper's Fig. 4 has both VSC laws settle;
#: our adaptive law peaks at 17.7 deg (docs/reproducing-the-paper.md explains why).
PEAK_TRACKING_DEG = {"adaptive_vsc": 20.0, "fixed_vsc": 2.5, "computed_torque": 0.025, "regressor_adaptive": 0.01,
                     "pd_gravity": 7.0}  # fmt: skip


@pytest.mark.parametrize("name", list(CONTROLLERS))
def test_state_stays_within_what_the_paper_shows(paper_runs, name):
    """Bounds from the paper's results: after the first 0.1 s the force stays within its 1.5 N/m
    of lambda_d = 10 (the paper's "final maximum error"); the joints move no faster than 1.5 rad/s
    (the reference peaks at 0.92 x 1.26 = 1.15 rad/s); after 0.1 s the torques stay within 15 and
    20 N m (holding the arm and lambda_d takes 12.1 and 16.1 N m at the peaks); the tracking error
    stays under the per-controller bound above."""
    r = paper_runs[1][name]
    assert r.truncated and not r.terminated and r.steps == 2500
    assert np.all(np.isfinite(r.obs))
    settled = r.t > 0.1
    assert np.abs(r.obs[:, 2:4]).max() < 1.5  # joint speed [rad/s]
    assert np.abs(r.force_error[settled]).max() < 1.5  # lambda - lambda_d [N/m]
    peak_u = np.abs(r.u[settled]).max(axis=0)
    assert peak_u[0] < 15.0 and peak_u[1] < 20.0  # [N m]
    assert np.degrees(np.abs(r.tracking_error)).max() < PEAK_TRACKING_DEG[name]


def test_computed_torque_exact_model_tracks(paper_runs):
    """With the exact nominal model only the sampling (torque held 2 ms) leaves an error:
    stated tolerance 0.05 deg on the joint and 0.01 N/m on lambda after the first 0.1 s."""
    m = compute_metrics(paper_runs[1]["computed_torque"])
    assert m["tracking_max_deg"] < 0.05
    assert m["force_max"] < 0.01


@pytest.mark.parametrize("name", list(CONTROLLERS))
def test_force_error_settles_where_24_predicts(paper_runs, name):
    """(24): e_lambda = (1 + K_lambda)^-1 zeta, with zeta the multiplier the plant would produce
    under the motion part of the torque alone (u + J^T lambda_c), computed from the model."""
    env, runs = paper_runs
    r = runs[name]
    plant = env.unwrapped.plant
    K = 0.8
    q1, qd1 = r.obs[:, 0], r.obs[:, 2]
    J1, J2 = plant.jacobian(q1, r.obs[:, 1])
    lam_c = r.signals["lambda_c"][:, 0]
    zeta = plant.multiplier(q1, qd1, r.u[:, 0] + J1 * lam_c, r.u[:, 1] + J2 * lam_c)
    # Steady state: after the first 0.1 s, and not within 60 ms (30 periods, 0.8^30 ~ 1e-3)
    # of the reference's switch at pi/1.26 s, where q1d'' jumps and zeta with it.
    t_switch = np.pi / 1.26
    settled = (r.t > 0.1) & ~((r.t > t_switch) & (r.t < t_switch + 0.06))
    predicted = zeta[settled] / (1 + K)
    actual = r.force_error[settled]
    # The discrete loop e_{k+1} = -K e_k + zeta_{k+1} lags a changing zeta by about
    # dzeta/(1+K)^2 per step; 0.02 N/m + 2% of the largest residual covers it.
    tol = 0.02 + 0.02 * np.abs(zeta[settled]).max()
    assert np.abs(actual - predicted).max() < tol
    if name in ("adaptive_vsc", "fixed_vsc", "pd_gravity"):  # model-free laws leave a real residual: the test has teeth
        assert np.abs(predicted).max() > 0.2


def test_fixed_vsc_never_changes_rho(paper_runs):
    rho = paper_runs[1]["fixed_vsc"].signals["rho_hat"]
    assert np.all(rho == np.array([3.5, 3.5, 20.0]))


def test_adaptive_vsc_rho_never_decreases_and_is_frozen_in_the_dead_zone(paper_runs):
    r = paper_runs[1]["adaptive_vsc"]
    rho, mod = r.signals["rho_hat"], r.signals["modulation"]
    steps = np.diff(rho, axis=0)
    assert np.all(steps >= 0)
    inside = mod[:-1] == 0.0
    assert inside.any() and (~inside).any()  # both regimes occur in this run
    assert np.all(steps[inside] == 0.0)
    assert np.all(steps[~inside].sum(axis=1) > 0)
    assert np.all(rho[-1] > rho[0])


def test_modulation_shape():
    assert modulation(0.1, 0.2, 0.4) == 0.0
    assert modulation(0.3, 0.2, 0.4) == pytest.approx(0.5)
    assert modulation(1.0, 0.2, 0.4) == 1.0


def test_controllers_use_only_the_nominal_model():
    """A plant/nominal mismatch changes the plant, not what the controller is told."""
    heavy = crobot_gym.ArmParams.paper().replace(m2=1.0)
    env = gym.make("ConstrainedArm-v1", params=heavy)
    ctx = env.unwrapped.control_context
    assert ctx.nominal.params == crobot_gym.ArmParams.paper()
    assert env.unwrapped.plant.params == heavy
    assert not hasattr(ctx, "plant")


def test_bad_gains():
    with pytest.raises(ValueError, match="delta must be > 0"):
        VSCGains(delta=0.0)
    with pytest.raises(ValueError, match="adapt=False"):
        fixed_vsc(gym.make("ConstrainedArm-v1").unwrapped.control_context, VSCGains())
    with pytest.raises(ValueError, match="gain K_d must be"):
        adaptive_vsc(gym.make("ConstrainedArm-v1").unwrapped.control_context, VSCGains(K_d=(1.0, 2.0, 3.0)))


def test_unknown_names_list_the_known_ones():
    with pytest.raises(ValueError, match="Known: adaptive_vsc, computed_torque, fixed_vsc, pd_gravity"):
        get_policy_factory("nope")
    # Other tests register scenarios of their own: match the suite's names wherever they sort.
    with pytest.raises(ValueError, match="Known scenarios: .*delay, .*paper.* Families: .*all, .*test, .*train"):
        evaluate(["fixed_vsc"], scenarios=["nope"])


def test_python_api_returns_records():
    res = evaluate(["fixed_vsc"], seeds=[0, 1], env_kwargs={"duration": 0.1}, keep_rollouts=True)
    assert [r["seed"] for r in res.records] == [0, 1]
    assert ("fixed_vsc", "paper", 1, "analytic") in res.rollouts


def test_cli_end_to_end(tmp_path, capsys):
    out = tmp_path / "run"
    code = main(["--controller", "fixed_vsc", "--controller", "computed_torque", "--scenario", "paper",
                 "--seeds", "2", "--duration", "0.2", "--out", str(out), "--no-progress"])  # fmt: skip
    assert code == 0
    records = json.loads((out / "metrics.json").read_text())
    assert len(records) == 4
    required = {"controller", "scenario", "seed", "backend", "compute_us_per_step", *METRICS}
    for rec in records:
        assert required <= set(rec)
        assert rec["steps"] == 100 and rec["backend"] == "analytic"
    assert (out / "metrics.csv").read_text().startswith("controller,scenario,seed,backend")
    for fig in ("fig3_desired_trajectory", "fig4_tracking_error", "fig5_contact_force",
                "fig6_torque_joint1", "fig7_torque_joint2"):  # fmt: skip
        assert (out / f"paper_{fig}.png").stat().st_size > 1000
    table = capsys.readouterr().out
    assert "| paper | fixed_vsc | 2 |" in table


def test_cli_rejects_unknown_controller(capsys):
    assert main(["--controller", "nope", "--no-progress"]) == 2
    assert "Known: adaptive_vsc" in capsys.readouterr().err


def test_regressor_times_theta_is_the_model_torque():
    from crobot_gym.model import TwoLinkArm

    arm = TwoLinkArm(crobot_gym.ArmParams(l1=1.1, l2=0.7, m1=0.6, m2=0.9, g=9.81, rotor_inertia=(0.2, 0.05)))
    rng = np.random.default_rng(0)
    q, qd, v, a = (rng.uniform(-3, 3, (50, 2)) for _ in range(4))
    Y = arm.regressor(q, qd, v, a)
    expected = (arm.inertia_matrix(q) @ a[..., None] + arm.coriolis_matrix(q, qd) @ v[..., None])[..., 0] + arm.gravity_vector(q)
    np.testing.assert_allclose(Y @ arm.theta(), expected, atol=1e-12)


def test_regressor_adaptive_adapts_toward_a_heavier_plant():
    from baselines import regressor_adaptive

    env = gym.make("ConstrainedArm-v1", scenario="payload")
    ctrl = regressor_adaptive(env.unwrapped.control_context)
    assert ctrl.n_adapted == 7
    r = run_episode(env, ctrl, seed=0)
    theta = r.signals["theta_hat"]
    assert theta[-1][4] > theta[0][4] + 1.0  # m2 l2 g grows with the 0.5 kg payload
    exact = run_episode(gym.make("ConstrainedArm-v1"), regressor_adaptive(env.unwrapped.control_context), seed=0)
    assert compute_metrics(exact)["tracking_max_deg"] < 0.05  # starts at the exact model: as computed torque


def test_default_job_runs_every_registered_policy_with_figures(tmp_path):
    """The README's main job, shortened: every baseline and shipped policy, figures written."""
    from crobot_gym.evaluation import default_policies

    names = default_policies()
    assert {"adaptive_vsc", "fixed_vsc", "computed_torque", "regressor_adaptive", "pd_gravity"} <= set(names)
    assert main(["--duration", "0.1", "--out", str(tmp_path), "--no-progress"]) == 0
    records = json.loads((tmp_path / "metrics.json").read_text())
    assert {r["controller"] for r in records} == set(names)
    assert (tmp_path / "paper_fig8_adapted_parameters.png").is_file()
