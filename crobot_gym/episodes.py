"""A task and a scenario composed into the spec of one episode.

A task (:mod:`crobot_gym.tasks`: the arm, its surface, the references that suit them, the env id)
and a scenario (:mod:`crobot_gym.scenarios`: perturbations, timing, seeds) know nothing of each
other. This module alone puts one on the other, and alone reads the names that say which:
``"wall:test_hard"`` is the ``test_hard`` scenario on the wall task, ``"wall:test"`` the test
family on it, and a plain name (``"test_hard"``) the scenario on the paper's circle. What it
returns is a :class:`~crobot_gym.scenarios.Scenario` with the task's arm, surface and references
in it: what an env runs.
"""

from __future__ import annotations

from crobot_gym.scenarios import TASK_RANDOM, Scenario, list_families, registered
from crobot_gym.tasks import CIRCLE, SEPARATOR, ArmTask, get_task


def split_name(name: str) -> tuple[str | None, str]:
    """``"wall:test_hard" -> ("wall", "test_hard")``; a plain name has no task (``None``)."""
    if isinstance(name, str) and SEPARATOR in name:
        task, rest = name.split(SEPARATOR, 1)
        return task, rest
    return None, name


def episode_name(task: str | None, name: str) -> str:
    """The name of scenario ``name`` on ``task``: ``("wall", "test_hard") -> "wall:test_hard"``;
    the paper's circle (or no task) keeps the plain name."""
    return _join(None if task == CIRCLE else task, name)


def _task_and_name(name) -> tuple[ArmTask, str, str | None]:
    """``"wall:test_hard"`` -> (the wall task, ``"test_hard"``, its prefix ``"wall"``); a plain
    name is on the circle, with no prefix. An unknown task raises, naming the known ones."""
    prefix, rest = split_name(name)
    return get_task(CIRCLE if prefix is None else prefix), rest, prefix


def _join(task, name: str) -> str:
    return name if task is None else f"{task}{SEPARATOR}{name}"


def expand_names(names) -> list[str]:
    """Scenario names with families (``all``, ``train``, ``test``...) expanded to their
    members, duplicates dropped, order kept. A task prefix carries over to the members
    (``"wall:test"`` -> ``"wall:test_nominal"``, ...). Unknown names raise ``ValueError``."""
    out: list[str] = []
    for n in names:
        _, rest, prefix = _task_and_name(n)
        families = list_families()
        if rest in families:
            members = [_join(prefix, m) for m in families[rest]]
        else:
            get_scenario(n)
            members = [n]
        out += [m for m in members if m not in out]
    return out


def resolve_members(name) -> list[Scenario]:
    """A scenario, a scenario name, or a family name -> the list of scenarios it stands for.

    An env made with a family picks one member per episode from its ``np_random``.
    """
    if isinstance(name, Scenario):
        return [get_scenario(name)]
    if isinstance(name, (list, tuple)):
        if not name:
            raise ValueError("scenario is an empty list; give a scenario or family name, a Scenario, or a list of them.")
        return [s for n in name for s in resolve_members(n)]
    if not isinstance(name, str):
        raise ValueError(f"scenario must be a name, a Scenario or a list of them, got a {type(name).__name__} "
                         f"({str(name)[:40]}); a scenario given as a mapping is read by crobot_gym.scenario_io.scenario_from_dict.")  # fmt: skip
    task, rest, _ = _task_and_name(name)
    families = list_families()
    return [put_on_task(task, registered(m)) for m in families.get(rest, (rest,))]


def get_scenario(name: str | Scenario) -> Scenario:
    """A scenario name, on its task: a plain name (``"test_hard"``) on the paper's circle,
    ``"<task>:<name>"`` on a task of :mod:`crobot_gym.tasks` (``"wall:test_hard"``). A
    :class:`Scenario` not on a task yet goes on the circle; one on a task passes through.

    Raises:
        ValueError: for an unknown name, listing the known ones.
    """
    if isinstance(name, Scenario):
        return name if name.variation is not None else put_on_task(get_task(CIRCLE), name)
    task, rest, _ = _task_and_name(name)
    return put_on_task(task, registered(rest))


def put_on_task(task: ArmTask, scenario: Scenario) -> Scenario:
    """``scenario`` on ``task``: its perturbations and timing, the task's arm, surface and
    references in the parts it leaves to the task (``None``): the task's ``reference``, or its
    ``random_reference`` for a scenario of :data:`~crobot_gym.scenarios.TASK_RANDOM`. A scenario
    with parts of its own (an arm, a surface, a reference) goes on the paper's circle only, with
    the circle's parts where it has none (there is no telling what its own parts mean on another
    surface). A scenario on the circle goes on another task as the scenario it was; one on any other
    task stays there."""
    if not isinstance(scenario, Scenario):
        raise TypeError(f"put_on_task takes a Scenario, got {type(scenario).__name__}.")
    if scenario.variation is not None:  # on a task already
        if scenario.task == task.name:
            return scenario
        if scenario.task == CIRCLE:
            return put_on_task(task, scenario.variation)
        if scenario.task is not None:
            raise ValueError(f"Scenario {scenario.name!r} is on the {scenario.task!r} task already; name the plain scenario "
                             f"({split_name(scenario.name)[1]!r}) to put it on {task.name!r}.")  # fmt: skip
        if task.name == CIRCLE:  # on the circle with parts of its own
            return scenario
        scenario = scenario.variation  # the parts of its own are refused below
    own = scenario.own_parts()
    if own and task.name != CIRCLE:
        what = {"plant": "an arm", "nominal": "an arm", "surface": "a surface", "nominal_surface": "a surface",
                "reference": "a reference"}[own[0]]  # fmt: skip
        hint = (" (give the env reference=..., or leave the scenario's reference to the task: None, or "
                "crobot_gym.scenarios.TASK_RANDOM for its random one)") if own[0] == "reference" else ""
        raise ValueError(f"Scenario {scenario.name!r} has {what} of its own ({own[0]}); only a scenario that leaves the arm, "
                         f"the surface and the reference to its task runs on the {task.name!r} task{hint}.")  # fmt: skip
    reference = scenario.reference
    if reference is None:
        reference = task.reference
    elif reference == TASK_RANDOM:
        reference = task.random_reference
    return scenario.replace(
        name=episode_name(task.name, scenario.name),
        plant=task.plant if scenario.plant is None else scenario.plant,
        nominal=task.plant if scenario.nominal is None else scenario.nominal,
        surface=task.surface if scenario.surface is None else scenario.surface,
        reference=reference,
        description=scenario.description if task.name == CIRCLE else f"{task.name} task: {scenario.description}",
        task=None if own else task.name,
        variation=scenario,
    )


def force_unit(scenario, default: str | None = None) -> str:
    """The unit of ``lambda`` (and of the force metrics) on a scenario's surface: ``N/m`` on a
    circle, ``N`` on a wall; read from the scenario itself (a name is looked up, and an unknown
    one raises ``ValueError``, or gives ``default`` if one is given), so a wall loaded from a
    file says N."""
    try:
        return get_scenario(scenario).surface.force_unit
    except ValueError:
        if default is None:
            raise
        return default


def task_of(scenario) -> str | None:
    """The task a scenario (or scenario name) runs on: ``"wall"`` for ``"wall:test_hard"``,
    ``"circle"`` for a plain scenario that leaves its arm, surface and reference to its task, and
    ``None`` for one with parts of its own (a YAML file's, say): no task of the family."""
    return get_scenario(scenario).task


def on_task(scenario, task):
    """``scenario`` (a :class:`~crobot_gym.scenarios.Scenario` or a name) on ``task`` (a name or
    an :class:`ArmTask`; ``None`` leaves it as it is)."""
    sc = get_scenario(scenario)
    return sc if task is None else put_on_task(get_task(task), sc)
