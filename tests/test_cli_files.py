"""crobot-eval's files: strict JSON, nothing outside --out, --out checked first, SIGTERM saves."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import crobot_gym  # noqa: F401
from crobot_gym.cli import main, safe_name


def _reject_nan(text):
    return json.loads(text, parse_constant=lambda c: pytest.fail(f"metrics.json holds {c}, which is not JSON"))


def test_undefined_metrics_are_null_in_strict_json(tmp_path):
    """A 0.1 s episode has no force samples after the 0.1 s settling time: force_rms is undefined."""
    assert main(["-c", "fixed_vsc", "--duration", "0.1", "--no-progress", "--no-figures", "--out", str(tmp_path)]) == 0
    recs = _reject_nan((tmp_path / "metrics.json").read_text())
    assert recs[0]["force_rms"] is None and recs[0]["tracking_rms_deg"] is not None
    assert not list(tmp_path.glob(".*.tmp"))  # the atomic writes left no temporary file


@pytest.mark.parametrize("name", ["../../escape", "/tmp/absolute_escape", "a/b"])
def test_scenario_names_never_write_outside_out(tmp_path, name):
    from crobot_gym.scenario_io import save_scenario
    from crobot_gym.scenarios import Scenario

    yml = tmp_path / "sc.yaml"
    save_scenario(Scenario(name=name, duration=0.05), yml)
    out = tmp_path / "out"
    assert main(["-c", "fixed_vsc", "--scenario", str(yml), "--no-progress", "--out", str(out)]) == 0
    written = {p.resolve() for p in tmp_path.rglob("*") if p.is_file()} | {p.resolve() for p in Path("/tmp").glob("*escape*")}
    assert all(out.resolve() in p.parents or p == yml.resolve() for p in written), written
    assert safe_name(name) in {p.name.split("_fig")[0] for p in out.glob("*_fig*.png")}


def test_unwritable_out_fails_before_any_episode(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("")
    t0 = time.perf_counter()
    assert main(["--scenario", "test", "--seeds", "10", "--no-progress", "--out", str(blocker / "sub")]) == 2
    assert "cannot write the results to --out" in capsys.readouterr().err
    assert time.perf_counter() - t0 < 5  # no episode ran (the job takes far longer)


def _numba_interrupt() -> SystemError:
    """What numba raises when a signal handler's KeyboardInterrupt arrives while a kernel calls
    back into Python: a SystemError caused by a SystemError caused by the interrupt (as a clean
    clone's test_sigterm_saves_what_is_done met it)."""
    try:
        try:
            try:
                raise KeyboardInterrupt
            except KeyboardInterrupt as k:
                raise SystemError("<function _numba_unpickle> returned a result with an exception set") from k
        except SystemError as inner:
            raise SystemError("CPUDispatcher(<function _period_kernel>) returned a result with an exception set") from inner
    except SystemError as outer:
        return outer


def test_an_interrupt_is_told_from_other_errors_through_numbas_system_error():
    from crobot_gym.model import is_interrupt

    assert is_interrupt(KeyboardInterrupt()) and is_interrupt(_numba_interrupt())
    assert not is_interrupt(SystemError("a real one")) and not is_interrupt(ValueError("x"))
    try:
        raise ValueError("during the interrupt's handling") from KeyboardInterrupt()
    except ValueError as exc:
        assert not is_interrupt(exc)  # another error raised while handling one is that error


def test_an_interrupt_during_a_kernel_call_saves_what_is_done(tmp_path, monkeypatch):
    """crobot-eval saves the finished episodes and exits 130 when the interrupt comes as numba's
    SystemError, as it does for a KeyboardInterrupt (before, the run died with exit 1, unsaved)."""
    import crobot_gym.cli as cli

    real = cli.evaluate

    def evaluate(*args, on_record=None, **kw):
        real(["fixed_vsc"], ["paper"], [0], env_kwargs={"duration": 0.02}, on_record=on_record)
        raise _numba_interrupt()

    monkeypatch.setattr(cli, "evaluate", evaluate)
    # An interrupted run leaves its handlers in place (its process ends): this one's are put back.
    handlers = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    out = tmp_path / "out"
    try:
        assert main(["-c", "fixed_vsc", "--seeds", "3", "--no-progress", "--no-figures", "--out", str(out)]) == 130
    finally:
        for s, h in handlers.items():
            signal.signal(s, h)
    records = json.loads((out / "metrics.json").read_text())
    assert [(r["controller"], r["seed"]) for r in records] == [("fixed_vsc", 0)]

    def failing(*args, **kw):
        raise SystemError("not an interrupt")

    monkeypatch.setattr(cli, "evaluate", failing)
    with pytest.raises(SystemError, match="not an interrupt"):
        main(["-c", "fixed_vsc", "--no-progress", "--no-figures", "--out", str(tmp_path / "other")])


def test_a_signal_while_the_results_are_written_saves_every_episode(tmp_path, monkeypatch, capsys):
    """A Ctrl-C after the last episode, while the figures are drawn: exit 130 with every episode
    in metrics.json and a message that says so (before, the run's handlers were gone by then: a
    Ctrl-C said "interrupted before any episode ran; nothing written" and a SIGTERM killed it)."""
    from crobot_gym import plotting

    def figures(*args, **kw):
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(5)  # the handler runs within it, at the next bytecode
        raise AssertionError("no interrupt")

    monkeypatch.setattr(plotting, "paper_figures", figures)
    handlers = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    out = tmp_path / "out"
    try:
        code = main(["-c", "fixed_vsc", "-c", "pd_gravity", "--seeds", "2", "--duration", "0.05", "--no-progress",
                     "--out", str(out)])  # fmt: skip
        ignored = [signal.getsignal(s) for s in handlers]  # a later signal cannot cut the save short
    finally:
        for s, h in handlers.items():
            signal.signal(s, h)
    err = capsys.readouterr().err
    assert code == 130 and "interrupted while writing the results: all 4 episodes saved" in err, err
    assert ignored == [signal.SIG_IGN, signal.SIG_IGN]
    records = json.loads((out / "metrics.json").read_text())
    assert sorted((r["controller"], r["seed"]) for r in records) == [("fixed_vsc", 0), ("fixed_vsc", 1),
                                                                   ("pd_gravity", 0), ("pd_gravity", 1)]  # fmt: skip


def test_the_signal_handlers_are_put_back_after_a_run(tmp_path):
    """A finished run (in-process, as a notebook calls ``main``) leaves Ctrl-C and SIGTERM as they were."""
    handlers = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    assert main(["-c", "fixed_vsc", "--duration", "0.02", "--no-progress", "--no-figures", "--out",
                 str(tmp_path / "out")]) == 0  # fmt: skip
    assert {s: signal.getsignal(s) for s in handlers} == handlers


STARTED_PROBE = """
import sys
from crobot_gym import cli
from crobot_gym.model import _jit

def lock(out, _lock=cli._lock_out):
    print("numba started before --out:", bool(_jit._start_kernel.signatures), flush=True)
    return _lock(out)

cli._lock_out = lock
sys.exit(cli.main(sys.argv[1:]))
"""


def test_crobot_eval_starts_numba_before_it_creates_its_folder_and_takes_the_signals(tmp_path):
    """numba's start-up (its runtime compiled by LLVM, which calls back into Python) comes before
    crobot-eval creates --out and takes Ctrl-C and SIGTERM: a signal inside those callbacks is
    printed and lost, and the run went on to its end (tests/fuzz.py's signal case, a SIGINT 0, 0.01,
    0.03 or 0.06 s after --out appeared, 20 times each: 10 of the 80 when numba started inside the
    run, none with its start moved first)."""
    args = [sys.executable, "-c", STARTED_PROBE, "-c", "pd_gravity", "--duration", "0.01", "--no-figures",
            "--no-progress", "--out", str(tmp_path / "out")]  # fmt: skip
    out = subprocess.run(args, capture_output=True, text=True, check=True, cwd=tmp_path).stdout
    assert "numba started before --out: True" in out, out


@pytest.mark.slow
def test_sigterm_saves_what_is_done(tmp_path):
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "crobot_gym.cli", "-c", "fixed_vsc", "--scenario", "test", "--seeds", "50",
           "--engine", "serial", "--no-progress", "--no-figures", "--out", str(out)]  # fmt: skip
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 60
    while time.time() < deadline and not out.exists():
        time.sleep(0.2)
    time.sleep(3)  # some episodes finish (one takes about 0.4 s)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    recs = _reject_nan((out / "metrics.json").read_text())
    assert 0 < len(recs) < 200 and "interrupted" in err


@pytest.mark.slow
@pytest.mark.parametrize("engine, sig, gap", [
    (["--engine", "serial", "--workers", "2"], signal.SIGINT, 0.01),  # Ctrl-C reaches the pool's workers too
    (["--engine", "serial", "--workers", "2"], signal.SIGINT, 0.3),
    ([], signal.SIGTERM, 0.01),  # a second SIGTERM once gave a traceback from the finally block
])  # fmt: skip
def test_repeated_signals_exit_at_once_and_save_what_is_done(tmp_path, engine, sig, gap):
    """Three signals 10-300 ms apart (serial with two workers hung in 4 of 5 tries; batched gave a
    traceback): exit 130 with what finished saved, no traceback, no hang. 32 seeds: the batched run
    lasts about 10 s on a quiet machine (with 4 it ended 3.8 s after --out appeared, just past the
    signals)."""
    out = tmp_path / "out"
    cmd = [str(Path(sys.executable).with_name("crobot-eval")), "--scenario", "test", "--seeds", "32", *engine,
           "--no-progress", "--no-figures", "--out", str(out)]  # the console script users run  # fmt: skip
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    deadline = time.time() + 60
    while time.time() < deadline and not out.exists():
        time.sleep(0.2)
    time.sleep(3)
    for _ in range(3):
        os.killpg(proc.pid, sig) if sig == signal.SIGINT else proc.send_signal(sig)
        time.sleep(gap)
    try:
        _, err = proc.communicate(timeout=30)  # a hang, not a speed: an interrupted run ends in well under a second
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        raise AssertionError("crobot-eval did not exit after repeated signals") from None
    assert proc.returncode == 130 and "Traceback" not in err and "interrupted" in err, err
    _reject_nan((out / "metrics.json").read_text())


@pytest.mark.parametrize("args, match", [
    (["--duration", "0"], "--duration must be a positive"),
    (["--seed-start", "-5"], "--seed-start must be >= 0"),
    (["--duration", "1e-9"], "control_period"),
])  # fmt: skip
def test_bad_arguments_exit_2_with_a_message(tmp_path, capsys, args, match):
    assert main([*args, "-c", "fixed_vsc", "--no-progress", "--out", str(tmp_path)]) == 2
    assert match in capsys.readouterr().err


def test_bad_policy_folders_exit_2_with_a_message(tmp_path, capsys):
    from agents.actor import MlpActor

    run = tmp_path / "run"
    run.mkdir()
    (run / "residual.yml").write_text("algo: ppo\nscale: 20.0\n")
    MlpActor([np.zeros((2, 13))], [np.zeros(2)]).save(run / "actor.safetensors")
    assert main(["--policy", str(run), "--no-progress", "--out", str(tmp_path / "o")]) == 2
    assert "lacks base" in capsys.readouterr().err
    (run / "residual.yml").write_text("algo: ppo\nbase: adaptive_vsc\nscale: 20.0\n")
    (run / "actor.safetensors").write_bytes(b"")  # empty
    assert main(["--policy", str(run), "--no-progress", "--out", str(tmp_path / "o")]) == 2
    assert "not a readable actor file" in capsys.readouterr().err


def test_the_force_figure_of_a_wall_from_a_file_is_in_newtons(tmp_path, monkeypatch):
    """A YAML scenario on a wall is not registered under its name: the force figure takes the
    unit its records carry (N), not the by-name lookup's fallback (N/m)."""
    import matplotlib.axes

    yml = tmp_path / "my_wall.yaml"
    yml.write_text("name: my_wall_from_a_file\nduration: 0.1\nsurface: {kind: wall, normal: [0, -1], offset: -1.2}\n"
                   "reference: {trajectory: {type: paper, start: 0.8, amplitude: 0.4}, force: {type: constant, value: 20}}\n")  # fmt: skip
    labels = []
    real_set = matplotlib.axes.Axes.set
    monkeypatch.setattr(matplotlib.axes.Axes, "set", lambda self, **kw: (labels.append(kw.get("ylabel")), real_set(self, **kw))[1])
    assert main(["-c", "fixed_vsc", "--scenario", str(yml), "--no-progress", "--out", str(tmp_path / "out")]) == 0
    assert "lambda [N]" in labels and "lambda [N/m]" not in labels
    assert json.loads((tmp_path / "out" / "metrics.json").read_text())[0]["force_unit"] == "N"
