"""Named policies: the ``crobot_gym.policies`` entry points, run-time registrations, policy files.

Policies are named factories ``f(context) -> policy`` (see :mod:`crobot_gym.policy`). The
scripted baselines and any plugin register theirs as ``crobot_gym.policies`` entry points;
:func:`register_policy` adds more at run time; trained policies stored in files are read by the
``crobot_gym.policy_loaders`` entry points. ``crobot_gym`` itself imports none of them.

A factory may carry two optional attributes that tables and figures use: ``rank`` (a number:
lower comes first in default listings; unranked ones follow, by name) and ``description`` (one
line for ``crobot-eval --list``; the first line of its docstring otherwise). A third,
``requires``, maps the modules the policy needs beyond the core install to how to install them
(``{"safetensors": 'pip install -e ".[policies]" in the crobot-gym folder'}``): a policy whose modules are missing
is left out of :func:`default_policies`, and :func:`missing_requirements` says what to install.
A fourth, ``tasks``, names the tasks of :mod:`crobot_gym.tasks` a trained policy was made for
(``("wall",)``): :func:`default_policies` of other tasks leave it out (it is still evaluated when
named). Without it a policy belongs to every task (the scripted baselines). Evaluating a
policy with ``tasks`` on a scenario of another task is refused (:func:`off_task_pairs`) unless
asked for (``evaluate(..., off_task=True)``, ``crobot-eval --off-task``): its records then say
``off_task: true`` and every table labels the row. A fifth, ``trained_on``, says in words what
it was trained on (``"the circle task's train family"``), for that message.
"""

from __future__ import annotations

import functools
import importlib.util
import os
import sys
from collections.abc import Callable
from importlib.metadata import entry_points

from crobot_gym.policy import ControlContext, Policy

PolicyFactory = Callable[[ControlContext], Policy]
ENTRY_POINT_GROUP = "crobot_gym.policies"
LOADER_GROUP = "crobot_gym.policy_loaders"

_RUNTIME: dict[str, PolicyFactory] = {}


def register_policy(name: str, factory: PolicyFactory, *, overwrite: bool = False) -> None:
    """Make ``name`` resolvable by :func:`get_policy_factory` and ``crobot-eval --controller``."""
    if name in _RUNTIME and not overwrite:
        raise ValueError(f"Policy {name!r} is already registered; pass overwrite=True to replace it.")
    _RUNTIME[name] = factory


def _entry_points() -> dict:
    return {ep.name: ep for ep in _group(ENTRY_POINT_GROUP, tuple(sys.path))}


@functools.lru_cache(maxsize=8)
def _group(group: str, path: tuple) -> tuple:
    """The installed entry points of ``group``, read once for each ``sys.path`` (``path``):
    :func:`importlib.metadata.entry_points` reads every installed distribution's metadata, 6 ms
    a call here, and an evaluation resolves its policies' names tens of times."""
    return tuple(entry_points(group=group))


def list_policies() -> list[str]:
    """Names of every registered policy (entry points and run-time registrations), sorted."""
    return sorted(set(_entry_points()) | set(_RUNTIME))


def get_policy_factory(name: str) -> PolicyFactory:
    """Resolve a policy name, or a factory in your own code: ``FILE.py:NAME`` (the file is run
    as a module, as ``python FILE.py`` would) or ``MODULE:NAME`` (imported). Unknown names raise
    ``ValueError`` listing the known ones."""
    if name in _RUNTIME:
        return _RUNTIME[name]
    eps = _entry_points()
    if name not in eps and ":" in name:
        return UserFactory(name)
    if name not in eps:
        known = ", ".join(list_policies()) or "(none: is the package installed with pip install -e .?)"
        raise ValueError(f"Unknown controller/policy {name!r}. Known: {known}.")
    return eps[name].load()


def _load_attribute(spec: str) -> PolicyFactory:
    """The factory ``NAME`` of ``FILE.py:NAME`` or ``MODULE:NAME``."""
    import importlib

    where, _, attr = spec.rpartition(":")
    try:
        if where.endswith(".py"):
            path = os.path.abspath(where)
            if not os.path.isfile(path):
                raise ValueError(f"{spec}: there is no file {where}.")
            module_name = f"crobot_user_{abs(hash(path))}"
            mod_spec = importlib.util.spec_from_file_location(module_name, path)
            module = importlib.util.module_from_spec(mod_spec)
            import sys

            sys.modules[module_name] = module  # picklable for worker processes of this interpreter's kind
            mod_spec.loader.exec_module(module)
        else:
            module = importlib.import_module(where)
    except ValueError:
        raise
    except Exception as exc:  # noqa: BLE001 - the user's file does not import
        raise ValueError(f"{spec}: {where} does not import ({type(exc).__name__}: {exc}).") from None
    factory = getattr(module, attr, None)
    if not callable(factory):
        found = [n for n, v in vars(module).items() if callable(v) and not n.startswith("_") and getattr(v, "__module__", None) == module.__name__]
        raise ValueError(f"{spec}: {where} has no callable {attr!r} (a factory f(context) -> controller); it defines "
                         f"{', '.join(found) or 'none'}.")  # fmt: skip
    return factory


class UserFactory:
    """A factory in the user's code, ``FILE.py:NAME`` or ``MODULE:NAME``, that pickles as its
    spec: a worker process (the serial engine's, Ray's) loads the file again. It carries the
    factory's optional attributes (``rank``, ``description``, ``requires``, ``tasks``)."""

    def __init__(self, spec: str):
        self.spec = spec
        self._factory = _load_attribute(spec)
        for attr in ("rank", "description", "requires", "tasks", "trained_on"):
            if hasattr(self._factory, attr):
                setattr(self, attr, getattr(self._factory, attr))
        self.__doc__ = self._factory.__doc__

    def __call__(self, context: ControlContext) -> Policy:
        return self._factory(context)

    def __reduce__(self):
        return (UserFactory, (self.spec,))


def missing_requirements(factory: PolicyFactory) -> dict[str, str]:
    """``{module: how to install it}`` for the modules in the factory's ``requires`` that are
    not installed (empty when the policy can run)."""
    needs = getattr(factory, "requires", None) or {}
    return {mod: hint for mod, hint in needs.items() if importlib.util.find_spec(mod) is None}


def default_policies(skipped: dict[str, str] | None = None, tasks=None) -> list[str]:
    """Every registered policy that can run here, ordered by the factories' ``rank`` (then by
    name). Policies that do not load, or whose ``requires`` are missing, are left out; pass a
    dict as ``skipped`` to receive ``{name: why}`` for them. ``tasks`` (names of
    :mod:`crobot_gym.tasks`, default the paper's circle): policies made for other tasks only
    (their factory's ``tasks``) are left out too."""
    wanted = set(tasks or ["circle"])
    ranked = []
    for name in list_policies():
        try:
            factory = get_policy_factory(name)
        except Exception as exc:  # noqa: BLE001 - an optional part (a policy's extra) is not installed
            if skipped is not None:
                skipped[name] = f"does not load ({type(exc).__name__}: {exc})"
            continue
        made_for = getattr(factory, "tasks", None)
        if made_for is not None and not wanted & set(made_for):
            continue  # made for other tasks: not a default row here (nor worth a "left out" line)
        missing = missing_requirements(factory)
        if missing:
            if skipped is not None:
                skipped[name] = f"needs {', '.join(missing)} ({'; '.join(dict.fromkeys(missing.values()))})"
            continue
        ranked.append((getattr(factory, "rank", float("inf")), name))
    return [name for _, name in sorted(ranked)]


def off_task_pairs(factories: dict[str, PolicyFactory | None], scenarios) -> list[tuple[str, str, tuple, str | None]]:
    """``(policy, scenario, tasks it was made for, the scenario's task)`` for every pair of a
    policy with a ``tasks`` attribute (a factory, or ``None``: resolved by name) and a scenario
    (name or :class:`~crobot_gym.scenarios.Scenario`) on a task it was not made for."""
    from crobot_gym.episodes import task_of

    out = []
    for name, factory in factories.items():
        made_for = getattr(factory if factory is not None else get_policy_factory(name), "tasks", None)
        if made_for is None:
            continue
        for sc in scenarios:
            task = task_of(sc)
            if task not in made_for:
                out.append((name, sc if isinstance(sc, str) else sc.name, tuple(made_for), task))
    return out


def trained_words(factory, made_for=None) -> str:
    """What a trained policy was trained on, in words: its factory's ``trained_on``, else its
    ``tasks`` (or ``made_for``) as ``"the circle task"``."""
    tasks = made_for or getattr(factory, "tasks", None) or ("another",)
    return getattr(factory, "trained_on", None) or f"the {' and '.join(tasks)} task"


def off_task_message(pairs, factories: dict | None = None, flag: str = "--off-task") -> str:
    """One line on the first off-task pair (and how many more there are), saying what to pass."""
    name, scenario, made_for, task = pairs[0]
    trained = trained_words((factories or {}).get(name), made_for)
    where = f"the {task} task" if task is not None else "no task of the family (a surface or arm of its own)"
    more = f" (and {len(pairs) - 1} more such pairs)" if len(pairs) > 1 else ""
    return (f"{name} was trained on {trained}, and {scenario} is on {where}{more}; pass {flag} to evaluate it "
            "there anyway (its rows are then labelled off task).")


def describe_policy(name: str) -> str:
    """A line on a policy: its factory's ``description`` or the first paragraph of its docstring
    (its first sentence may run over several lines of the source)."""
    factory = get_policy_factory(name)
    text = getattr(factory, "description", None) or (factory.__doc__ or "").strip().split("\n\n")[0]
    return " ".join(text.split())


def load_policy_path(path: str, trust_pickle: bool = False) -> tuple[str, PolicyFactory]:
    """``(name, factory)`` for a trained policy stored at ``path``, through the
    ``crobot_gym.policy_loaders`` entry points (``agents`` provides the residual RL loader).
    The name is the factory's ``name`` attribute if the loader sets one (the residual loader
    names a run's policy by folder, file and step count), else the folder's (or file's) name. ``trust_pickle`` lets a loader read a file that
    is unpickled when loaded (an SB3 zip), which can run code: only for trusted files."""
    loaders = list(_group(LOADER_GROUP, tuple(sys.path)))
    if not loaders:
        raise ValueError(f"No policy loader is installed to read {path}: install the rl extra (pip install -e \".[rl]\" in the crobot-gym folder).")
    errors = []
    for ep in loaders:
        try:
            factory = ep.load()(path, trust_pickle=True) if trust_pickle else ep.load()(path)
        except ValueError as exc:
            errors.append(f"{ep.name}: {exc}")
            continue
        name = getattr(factory, "name", None) or os.path.basename(os.path.normpath(path)).removesuffix(".zip")
        return name, factory
    raise ValueError(f"No loader could read {path}: " + "; ".join(errors))
