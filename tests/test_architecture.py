"""The layout's rules that no behaviour test sees (docs/architecture.md): the import graph of the
project's modules has no circle, counting the imports inside functions (they hid the one between
tasks and scenarios), and a task and a scenario know nothing of each other."""

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("crobot_gym", "agents", "baselines")


def _modules() -> dict[str, Path]:
    out = {}
    for package in PACKAGES:
        for path in (ROOT / package).rglob("*.py"):
            parts = path.relative_to(ROOT).with_suffix("").parts
            out[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return out


def _run_time_nodes(node):
    """Every node of ``node``'s tree but those under ``if TYPE_CHECKING:`` (imports for
    annotations only, which never run)."""
    yield node
    for child in ast.iter_child_nodes(node):
        test = getattr(child, "test", None) if isinstance(child, ast.If) else None
        if test is not None and "TYPE_CHECKING" in ast.unparse(test):
            yield from (n for orelse in child.orelse for n in _run_time_nodes(orelse))
            continue
        yield from _run_time_nodes(child)


def import_graph() -> dict[str, set[str]]:
    """Module -> the project's modules it imports anywhere in its text (top level or in a
    function, but not under ``if TYPE_CHECKING:``); ``from package import name`` counts as
    importing ``package.name`` when that is a module, else ``package``."""
    mods = _modules()

    def owner(name: str) -> str | None:
        while name and name not in mods:
            name = name.rpartition(".")[0]
        return name or None

    graph: dict[str, set[str]] = {m: set() for m in mods}
    for mod, path in mods.items():
        for node in _run_time_nodes(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                targets = [owner(a.name) for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                targets = [owner(f"{node.module}.{a.name}") for a in node.names]
            else:
                continue
            graph[mod] |= {t for t in targets if t is not None and t != mod}
    return graph


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One import circle of ``graph`` (its modules in order, the first repeated last), or None."""
    state: dict[str, int] = {}  # 1: on the current path, 2: done
    path: list[str] = []

    def visit(m: str) -> list[str] | None:
        state[m] = 1
        path.append(m)
        for t in sorted(graph.get(m, ())):
            if state.get(t) == 1:
                return path[path.index(t):] + [t]
            if t not in state and (found := visit(t)):
                return found
        state[m] = 2
        path.pop()
        return None

    for m in sorted(graph):
        if m not in state and (found := visit(m)):
            return found
    return None


def test_find_cycle_finds_a_circle_and_only_a_circle():
    typed = ast.parse("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    import a\nelse:\n    import b\nimport c\n")
    assert [n.names[0].name for n in _run_time_nodes(typed) if isinstance(n, ast.Import)] == ["b", "c"]
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b", "c"}, "b": {"c"}, "c": set()}) is None


def test_the_import_graph_has_no_circle():
    graph = import_graph()
    assert len(graph) > 40 and "crobot_gym.scenarios" in graph["crobot_gym.envs.task"]  # it read the files
    assert find_cycle(graph) is None, " -> ".join(find_cycle(graph))


def test_tasks_and_scenarios_import_nothing_of_each_other():
    """A task (arm, surface, references) and a scenario (perturbations, timing, seeds) meet in
    one module, crobot_gym.episodes, which imports both."""
    graph = import_graph()
    scenario_side = {"crobot_gym.scenarios", "crobot_gym.scenario_io", "crobot_gym.suite", "crobot_gym.episodes"}
    assert not graph["crobot_gym.tasks"] & scenario_side
    assert not graph["crobot_gym.scenarios"] & {"crobot_gym.tasks", "crobot_gym.episodes"}
    assert not graph["crobot_gym.suite"] & {"crobot_gym.tasks", "crobot_gym.episodes"}
    assert {"crobot_gym.tasks", "crobot_gym.scenarios"} <= graph["crobot_gym.episodes"]


def test_only_the_episodes_module_reads_task_scenario_names():
    """``"wall:test_hard"`` is split in one place (crobot_gym.episodes.split_name): no other
    module of the project uses the separator, or splits or builds a name on it itself."""
    from crobot_gym.tasks import SEPARATOR

    readers = []
    for mod, path in _modules().items():
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            named = isinstance(node, ast.Name) and node.id == "SEPARATOR"
            defines = isinstance(node, ast.FunctionDef) and node.name == "split_name"
            if (named or defines) and mod not in ("crobot_gym.episodes", "crobot_gym.tasks"):
                readers.append((mod, node.lineno))
    assert readers == []
    tasks = ast.parse((ROOT / "crobot_gym" / "tasks.py").read_text())
    assert not [n for n in ast.walk(tasks) if isinstance(n, ast.FunctionDef) and n.name == "split_name"]
    assert SEPARATOR == ":"


def test_the_env_ids_are_the_task_tables():
    import gymnasium as gym

    import crobot_gym
    from crobot_gym.tasks import get_task, list_tasks

    assert list(crobot_gym.ENV_IDS) == [get_task(t).env_id for t in list_tasks()]
    for env_id, (cls, task, _) in crobot_gym.ENV_IDS.items():
        spec = gym.spec(env_id)
        assert spec.entry_point.endswith(":" + cls) and spec.kwargs == ({} if task is None else {"task": task})


#: Lowest first: a module imports modules of its own layer or below, never above (the data path
#: of docs/architecture.md). A name covers the module and everything under it.
LAYERS = (
    ("crobot_gym.model",),
    ("crobot_gym.references", "crobot_gym.perturbations", "crobot_gym.tasks", "crobot_gym.scenarios", "crobot_gym.policy"),
    ("crobot_gym.episodes", "crobot_gym.scenario_io", "crobot_gym.suite"),
    ("crobot_gym.envs",),
    ("crobot_gym.rollout", "crobot_gym.metrics"),
    ("crobot_gym.evaluation", "crobot_gym.plotting"),
    ("crobot_gym.report", "crobot_gym.cli", "crobot_gym"),
    ("baselines",),
    ("agents",),
)


def layer_of(module: str) -> int:
    best = max((len(name), i) for i, names in enumerate(LAYERS) for name in names
               if module == name or module.startswith(name + "."))  # fmt: skip
    return best[1]


def test_every_module_imports_only_its_layer_or_below():
    """The perturbations' MuJoCo hook imported the MuJoCo backend (envs) until the env passed
    its MujocoParams in; no module reaches up now."""
    assert layer_of("crobot_gym.envs.task") == 3 and layer_of("crobot_gym") == 6 and layer_of("crobot_gym.model.arm") == 0
    up = [(m, t) for m, targets in import_graph().items() for t in targets if layer_of(t) > layer_of(m)]
    assert up == [], up


def test_the_suites_longest_files_exist_and_run_first(pytestconfig):
    """``conftest.LONGEST_FIRST`` names test files that exist, and the xdist option that would put
    the files in another order (by their number of tests) is there and turned off (docs/testing.md)."""
    import types

    import conftest

    assert all((ROOT / "tests" / name).is_file() for name in conftest.LONGEST_FIRST)
    assert hasattr(pytestconfig.option, "loadscopereorder")  # pytest-xdist's --loadscope-reorder
    option = types.SimpleNamespace(loadscopereorder=True)
    conftest.keep_the_collection_order(types.SimpleNamespace(option=option))
    assert option.loadscopereorder is False


def test_the_suite_writes_bytecode_caches_where_the_shell_says_not_to(monkeypatch):
    """``conftest.write_bytecode_caches``: ``PYTHONDONTWRITEBYTECODE`` taken out of the environment
    the workers and the tests' processes inherit, and this process writing its caches; an
    environment without it is left as it is (docs/testing.md)."""
    import os
    import sys

    import conftest

    assert "PYTHONDONTWRITEBYTECODE" not in os.environ  # this run's, whatever the shell set
    monkeypatch.setattr(sys, "dont_write_bytecode", True)
    environ = {"PYTHONDONTWRITEBYTECODE": "1", "HOME": "/root"}
    conftest.write_bytecode_caches(environ)
    assert environ == {"HOME": "/root"} and not sys.dont_write_bytecode
    monkeypatch.setattr(sys, "dont_write_bytecode", True)  # -B given on the command line: left as asked
    conftest.write_bytecode_caches(environ)
    assert environ == {"HOME": "/root"} and sys.dont_write_bytecode
