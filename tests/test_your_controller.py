"""A user's own controller (docs/your-controller.md): the template, FILE.py:NAME and MODULE:NAME
names, and crobot-eval --check finding each kind of fault."""

import pickle
import re
from pathlib import Path

import pytest

from crobot_gym.cli import main as eval_main
from crobot_gym.evaluation import get_policy_factory
from crobot_gym.evaluation.check import check_policy

ROOT = Path(__file__).resolve().parents[1]
TEMPLATE = ROOT / "baselines" / "template.py"


def test_the_page_shows_the_template_file_as_it_is():
    page = (ROOT / "docs" / "your-controller.md").read_text()
    block = re.search(r"^```python file=my_controller.py\n(.*?)^```", page, re.S | re.M).group(1)
    assert block == TEMPLATE.read_text()
    assert len(block.strip().splitlines()) <= 32  # "a controller in 20 lines" of code, with its docstrings


def test_the_template_passes_every_check_on_both_arms():
    for scenario in ("paper", "wall3:paper"):
        results = check_policy(f"{TEMPLATE}:my_pd", scenario, steps=100)
        assert [r.name for r in results] == ["builds", "protocol", "one arm", "reset", "batch", "speed"]
        assert all(r.ok for r in results), [r.line() for r in results]


def test_a_file_factory_pickles_as_its_spec_for_worker_processes():
    factory = get_policy_factory(f"{TEMPLATE}:my_pd")
    again = pickle.loads(pickle.dumps(factory))
    assert again.spec == factory.spec and again.__doc__.startswith("PD + gravity")


def test_module_names_resolve_too():
    assert get_policy_factory("baselines.template:my_pd").__doc__.startswith("PD + gravity")


def test_a_plugin_on_a_new_path_is_seen_though_the_names_are_read_once(tmp_path, monkeypatch):
    """The registry reads the installed entry points once per sys.path (6 ms a read): a plugin's
    distribution that a new path entry brings is listed and resolves."""
    from crobot_gym.evaluation.registry import list_policies

    before = list_policies()
    assert "my_plugin_pd" not in before and list_policies() == before  # read again from the cache
    dist = tmp_path / "my_plugin-1.0.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: my-plugin\nVersion: 1.0\n")
    (dist / "entry_points.txt").write_text("[crobot_gym.policies]\nmy_plugin_pd = baselines.template:my_pd\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    assert list_policies() == sorted(before + ["my_plugin_pd"])
    assert get_policy_factory("my_plugin_pd").__doc__.startswith("PD + gravity")


@pytest.mark.parametrize("spec, message", [
    ("nope.py:my_pd", "there is no file nope.py"),
    (f"{TEMPLATE}:nope", "has no callable 'nope' .a factory f.context. -> controller.; it defines MyPD, my_pd"),
    ("no_such_module_xyz:f", "no_such_module_xyz does not import"),
])  # fmt: skip
def test_a_bad_spec_is_refused_with_what_is_there(spec, message):
    with pytest.raises(ValueError, match=message):
        get_policy_factory(spec)


FAULTS = '''
import numpy as np
from baselines.template import MyPD

class WrongShape(MyPD):
    def __call__(self, obs):
        return np.zeros(3)

class NotFinite(MyPD):
    def __call__(self, obs):
        return np.full(2, np.nan)

class Mutates(MyPD):
    def __call__(self, obs):
        obs[0] = 0.0
        return super().__call__(obs)

class Leaks(MyPD):
    """Keeps a counter that reset() does not clear."""
    calls = 0
    def __call__(self, obs):
        Leaks.calls += 1
        return super().__call__(obs) + 1e-3 * Leaks.calls

class BadBatch(MyPD):
    """Says batched but serves only the first arm's torque to every arm."""
    def __call__(self, obs):
        u = super().__call__(obs)
        return np.broadcast_to(u[:1], u.shape).copy() if u.ndim == 2 else u

class Raises(MyPD):
    def __call__(self, obs):
        raise RuntimeError("boom")

def wrong_shape(c): return WrongShape(c)
def not_finite(c): return NotFinite(c)
def mutates(c): return Mutates(c)
def leaks(c): return Leaks(c)
def bad_batch(c): return BadBatch(c)
def raises(c): return Raises(c)
def not_callable(c): return object()
def unbatched(c):
    p = MyPD(c)
    p.batched = False
    return p
'''


@pytest.mark.parametrize("factory, check, message", [
    ("wrong_shape", "one arm", "call 1: returned float64 of shape .3,.; 2 real torques are needed"),
    ("not_finite", "one arm", "call 1: returned .nan, nan., not finite"),
    ("mutates", "one arm", "changed the observation it was given"),
    ("leaks", "reset", "state carried over, or unseeded randomness"),
    ("bad_batch", "batch", "4 arms at once differ from each arm alone"),
    ("raises", "one arm", "call 1 raised RuntimeError: boom"),
    ("not_callable", "protocol", "is not callable"),
])  # fmt: skip
def test_check_names_the_fault(tmp_path, factory, check, message):
    (tmp_path / "faults.py").write_text(FAULTS)
    results = check_policy(f"{tmp_path / 'faults.py'}:{factory}", steps=50)
    failed = [r for r in results if not r.ok]
    assert failed and failed[0].name == check and re.search(message, failed[0].detail), [r.line() for r in results]


def test_an_unbatched_controller_passes_and_is_told_what_batched_means(tmp_path):
    (tmp_path / "faults.py").write_text(FAULTS)
    batch = {r.name: r for r in check_policy(f"{tmp_path / 'faults.py'}:unbatched", steps=50)}["batch"]
    assert batch.ok and "set batched = True" in batch.detail


def test_crobot_eval_check_exits_0_or_1_and_scores_the_file(tmp_path, capsys):
    (tmp_path / "faults.py").write_text(FAULTS)
    assert eval_main(["--check", f"{TEMPLATE}:my_pd"]) == 0
    assert "passed: put it on the leaderboard with crobot-eval -c" in capsys.readouterr().out
    assert eval_main(["--check", f"{tmp_path / 'faults.py'}:not_finite"]) == 1
    assert "FAIL one arm" in capsys.readouterr().out
    out = tmp_path / "r"
    assert eval_main(["-c", f"{TEMPLATE}:my_pd", "--duration", "0.3", "--no-figures", "--no-progress", "--out", str(out)]) == 0
    assert f"{TEMPLATE}:my_pd" in (out / "leaderboard.md").read_text()


def test_a_controller_that_cannot_drive_the_arm_is_refused_before_any_episode(tmp_path, capsys):
    (tmp_path / "two.py").write_text("from baselines.template import MyPD\n"
                                     "def two_only(c):\n    if c.nominal.n != 2:\n        raise ValueError('two joints only')\n"
                                     "    return MyPD(c)\n")  # fmt: skip
    code = eval_main(["-c", f"{tmp_path / 'two.py'}:two_only", "-t", "wall3", "--no-progress", "--out", str(tmp_path / "r")])
    assert code == 2 and "cannot run on wall3:paper: two joints only" in capsys.readouterr().err
    assert not (tmp_path / "r" / "metrics.json").exists()
