"""Scenarios to and from YAML files.

A file holds one scenario::

    name: heavy_payload
    plant: {m2: 1.0}                 # ArmParams fields; omitted ones keep the paper's values
    nominal: {}                      # what controllers are told (default: the task's arm)
    surface: {radius: 1.3849}        # Circle fields (default: the task's surface); or
                                     # {kind: wall, normal: [0, -1], offset: -1.2}, {kind: ellipse, ...}
    reference:                       # a name of crobot_gym.references.REFERENCES, or:
      trajectory: {type: paper}
      force: {type: steps, initial: 10, times: [2.0], values: [15]}
    perturbations:
      - {type: friction, viscous: 0.2, coulomb: 0.5}
      - {type: force_sensor, noise_std: 0.5}
    duration: 5.0

A file without ``plant``, ``nominal``, ``surface`` and ``reference`` (or with the reference
``paper`` or ``random``) leaves them to the task it runs on (``crobot-eval -t wall -s file.yml``):
the paper's circle's by default, and on the ``wall`` task the wall's. A file with a part of its
own runs on the paper's circle only (with a circle fit to its own arm, when it gives no surface).

Every error names the file and the place in it that is wrong.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from crobot_gym.episodes import split_name, task_of
from crobot_gym.model.params import ArmParams
from crobot_gym.model.surfaces import SURFACES, Circle
from crobot_gym.perturbations import PERTURBATIONS
from crobot_gym.references import (
    REFERENCES,
    ConstantForce,
    PaperTrajectory,
    RampForce,
    RandomForce,
    RandomTrajectory,
    Reference,
    SineForce,
    StepForce,
    WaypointTrajectory,
)  # fmt: skip
from crobot_gym.scenarios import TASK_RANDOM, Scenario, list_families
from crobot_gym.tasks import CIRCLE

TRAJECTORIES = {"paper": PaperTrajectory, "waypoints": WaypointTrajectory, "random": RandomTrajectory}
FORCES = {"constant": ConstantForce, "steps": StepForce, "ramp": RampForce, "sine": SineForce, "random": RandomForce}
#: What a file's scenario may say: a Scenario's fields but those that putting it on a task sets.
_SCENARIO_FIELDS = {f.name for f in dataclasses.fields(Scenario)} - {"task", "variation"}
#: The reference names that leave the reference to the task: on the paper's circle, the paper's
#: and the seeded random one of crobot_gym.references.REFERENCES.
_TASK_REFERENCES = {None: None, "paper": None, "random": TASK_RANDOM}


class ScenarioFileError(ValueError):
    """A scenario file that cannot be read: the message names the file and the place."""


def _tuples(x):
    if isinstance(x, list):
        return tuple(_tuples(v) for v in x)
    if isinstance(x, dict):
        return {k: _tuples(v) for k, v in x.items()}
    return x


def _plain(x):
    """Tuples as lists, for YAML (which writes inf as .inf itself)."""
    if isinstance(x, tuple | list):
        return [_plain(v) for v in x]
    return x


def _build(cls, data, where: str, src: str, *, typed: bool = False):
    if not isinstance(data, dict):
        raise ScenarioFileError(f"{src}: {where}: expected a mapping of {cls.__name__} fields, got {repr(data)[:60]}.")
    data = {k: v for k, v in data.items() if not (typed and k == "type")}
    names = [f.name for f in dataclasses.fields(cls)]
    unknown = [k for k in data if k not in names]
    if unknown:
        raise ScenarioFileError(
            f"{src}: {where}: unknown field(s) {', '.join(map(repr, unknown))} for {cls.__name__}; "
            f"its fields are: {', '.join(names)}."
        )
    try:
        return cls(**_tuples(data))
    except (ValueError, TypeError) as exc:
        raise ScenarioFileError(f"{src}: {where}: {exc}") from exc


def _typed(table: dict, data, where: str, src: str):
    if not isinstance(data, dict) or "type" not in data:
        raise ScenarioFileError(f"{src}: {where}: expected a mapping with a 'type' (one of {', '.join(table)}), got {repr(data)[:60]}.")
    kind = data["type"]
    if not isinstance(kind, str) or kind not in table:
        raise ScenarioFileError(f"{src}: {where}: unknown type {str(kind)[:40]!r}; known types: {', '.join(table)}.")
    return _build(table[kind], data, f"{where} ({kind})", src, typed=True)


def scenario_from_dict(data: dict, source: str = "<dict>") -> Scenario:
    """Build a :class:`Scenario` from plain data (as read from YAML)."""
    if not isinstance(data, dict):
        raise ScenarioFileError(f"{source}: a scenario file must hold a mapping, got {type(data).__name__}.")
    unknown = [k for k in data if k not in _SCENARIO_FIELDS]
    if unknown:
        raise ScenarioFileError(f"{source}: unknown key(s) {', '.join(map(repr, unknown))}; known keys: {', '.join(sorted(_SCENARIO_FIELDS))}.")
    if "name" not in data:
        raise ScenarioFileError(f"{source}: missing key 'name'.")
    kw = {k: _tuples(v) for k, v in data.items() if k not in ("plant", "nominal", "surface", "nominal_surface", "reference", "perturbations")}
    for key in ("plant", "nominal"):
        if key in data:
            kw[key] = _build(ArmParams, data[key] or {}, key, source)
    for key in ("surface", "nominal_surface"):
        if data.get(key) is not None:
            spec = data[key]
            kind = spec.get("kind", "circle") if isinstance(spec, dict) else "circle"
            if not isinstance(kind, str) or kind not in SURFACES:
                raise ScenarioFileError(f"{source}: {key}: unknown kind {str(kind)[:40]!r}; known kinds: {', '.join(SURFACES)}.")
            fields = {k: v for k, v in spec.items() if k != "kind"} if isinstance(spec, dict) else spec
            kw[key] = _build(SURFACES[kind], fields, key, source)
    if "surface" not in kw and "plant" in kw:  # an arm of its own on the paper's circle for it
        kw["surface"] = Circle.paper(kw["plant"])
    ref = data.get("reference")
    if ref is None or (isinstance(ref, str) and ref in _TASK_REFERENCES):  # the task's (on the circle: the paper's, the seeded random one)
        kw["reference"] = _TASK_REFERENCES[ref]
    elif isinstance(ref, str):
        if ref not in REFERENCES:
            raise ScenarioFileError(f"{source}: reference: unknown name {repr(ref)[:60]}; known: {', '.join(REFERENCES)}.")
        kw["reference"] = REFERENCES[ref]()
    elif isinstance(ref, dict):
        extra = set(ref) - {"trajectory", "force"}
        if extra:
            raise ScenarioFileError(f"{source}: reference: unknown key(s) {sorted(extra)}; use 'trajectory' and 'force'.")
        traj = _typed(TRAJECTORIES, ref.get("trajectory", {"type": "paper"}), "reference.trajectory", source)
        force = _typed(FORCES, ref.get("force", {"type": "constant"}), "reference.force", source)
        kw["reference"] = Reference(traj, force)
    else:
        raise ScenarioFileError(f"{source}: reference: expected a name or a mapping, got {repr(ref)[:60]}.")
    perts = data.get("perturbations") or []
    if not isinstance(perts, list):
        raise ScenarioFileError(f"{source}: perturbations: expected a list, got {repr(perts)[:60]}.")
    kw["perturbations"] = tuple(_typed(PERTURBATIONS, p, f"perturbations[{i}]", source) for i, p in enumerate(perts))
    try:
        return Scenario(**kw)
    except (ValueError, TypeError) as exc:
        raise ScenarioFileError(f"{source}: {exc}") from exc


def _fields(obj) -> dict:
    return {f.name: _plain(getattr(obj, f.name)) for f in dataclasses.fields(obj)}


def _surface_fields(surface) -> dict:
    kinds = {v: k for k, v in SURFACES.items()}
    if type(surface) not in kinds:
        raise ValueError(f"{surface!r} cannot be saved to a scenario file; only {', '.join(SURFACES)} surfaces can.")
    kind = kinds[type(surface)]
    return {**({} if kind == "circle" else {"kind": kind}), **_fields(surface)}


def _reference_data(sc: Scenario):
    ref = sc.reference
    if ref is None or ref == TASK_RANDOM:
        return "paper" if ref is None else "random"
    if not isinstance(ref, Reference):
        raise ValueError(f"Scenario {sc.name!r}: only Reference(trajectory, force) references can be saved, not {type(ref).__name__}.")
    inv_t = {v: k for k, v in TRAJECTORIES.items()}
    inv_f = {v: k for k, v in FORCES.items()}
    if type(ref.trajectory) not in inv_t or type(ref.force) not in inv_f:
        raise ValueError(f"Scenario {sc.name!r}: the reference parts {type(ref.trajectory).__name__}, {type(ref.force).__name__} cannot be saved.")
    return {
        "trajectory": {"type": inv_t[type(ref.trajectory)], **_fields(ref.trajectory)},
        "force": {"type": inv_f[type(ref.force)], **_fields(ref.force)},
    }


def scenario_to_dict(sc: Scenario) -> dict:
    """Plain data for :func:`scenario_from_dict` (round-trips). The parts a scenario leaves to
    its task are left out (its reference is then ``paper`` or ``random``): a scenario on the
    paper's circle is saved as the scenario it was (:attr:`~Scenario.variation`), which runs on any
    task, and one on another task with that task's parts as its own."""
    if sc.task == CIRCLE and sc.variation is not None:
        sc = sc.variation
    out = {"name": sc.name, "description": sc.description}
    for key in ("plant", "nominal"):
        if getattr(sc, key) is not None:
            out[key] = _fields(getattr(sc, key))
    for key in ("surface", "nominal_surface"):
        if getattr(sc, key) is not None:
            out[key] = _surface_fields(getattr(sc, key))
    out.update({
        "reference": _reference_data(sc),
        "perturbations": [{"type": p.kind, **_fields(p)} for p in sc.perturbations],
        "initial_q1": sc.initial_q1,
        "initial_qd1": sc.initial_qd1,
        "duration": sc.duration,
        "control_period": sc.control_period,
        "torque_limit": sc.torque_limit,
        "episode_seeds": None if sc.episode_seeds is None else list(sc.episode_seeds),
    })  # fmt: skip
    return out


#: Bounds on any YAML file the project reads (scenarios, hyperparameters, residual.yml, config.yml):
#: its size [bytes], its nesting depth, and the values it expands to (aliases included).
YAML_MAX_BYTES, YAML_MAX_DEPTH, YAML_MAX_VALUES = 1 << 20, 50, 100_000


def read_yaml(path: str | Path, what: str = "file", loader=None):
    """A YAML file's data, read safely and within bounds: at most :data:`YAML_MAX_BYTES`, nested at
    most :data:`YAML_MAX_DEPTH` deep and expanding (aliases followed) to at most
    :data:`YAML_MAX_VALUES` values. Anything else raises ``ValueError`` naming the file: a
    5 000-deep nesting (a RecursionError before) or an alias chain that expands to millions of
    values is refused before it is used or printed. ``loader``: a ``yaml.SafeLoader`` subclass
    (default: libyaml's ``CSafeLoader``, else ``SafeLoader`` itself)."""
    import yaml

    path = Path(path)
    try:
        size = path.stat().st_size
        if size > YAML_MAX_BYTES:
            raise ValueError(f"{path}: a {what} of {size} bytes; at most {YAML_MAX_BYTES} are read.")
        text = path.read_text()
    except OSError as exc:
        raise ValueError(f"{path}: cannot read the {what} ({exc.strerror or exc}).") from None
    except UnicodeDecodeError:
        raise ValueError(f"{path}: the {what} is not text (UTF-8).") from None
    # libyaml's parser where PyYAML has it: a 1 MiB list took 16 s to read in Python, 2.3 s so
    default = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
    too_deep = f"{path}: the {what} is nested too deep to read (at most {YAML_MAX_DEPTH} levels)."
    too_many = (f"{path}: the {what} expands to more than {YAML_MAX_VALUES} values (YAML aliases?); "
                "write it out plainly.")  # fmt: skip
    nodes = (yaml.ScalarEvent, yaml.SequenceStartEvent, yaml.MappingStartEvent, yaml.AliasEvent)
    try:
        # Its nodes counted on the parser's events first: a file of more values than the bound is
        # refused before PyYAML builds them (200 000 scalars took 0.4 s to build, to be refused
        # after); the count of the data below, aliases followed, is at least this one.
        count = 0
        for event in yaml.parse(text, Loader=loader or default):
            count += isinstance(event, nodes)
            if count > YAML_MAX_VALUES:
                raise ValueError(too_many)
        data = yaml.load(text, Loader=loader or default)  # noqa: S506 - a safe loader
    except RecursionError:  # Python's parser
        raise ValueError(too_deep) from None
    except yaml.YAMLError as exc:
        if "maximum nesting depth" in str(exc):  # libyaml's
            raise ValueError(too_deep) from None
        raise ValueError(f"{path}: not valid YAML ({str(exc).splitlines()[0][:160]}).") from None
    budget = [YAML_MAX_VALUES]

    def walk(x, depth):
        budget[0] -= 1
        if budget[0] < 0:
            raise ValueError(too_many)
        if depth > YAML_MAX_DEPTH:
            raise ValueError(f"{path}: the {what} is nested more than {YAML_MAX_DEPTH} levels deep.")
        if isinstance(x, dict):
            for k, v in x.items():
                walk(k, depth + 1)
                walk(v, depth + 1)
        elif isinstance(x, list):
            for v in x:
                walk(v, depth + 1)

    walk(data, 0)
    return data


def load_scenario(path: str | Path) -> Scenario:
    """Read a scenario from a YAML file (errors name the file and the place in it)."""
    path = Path(path)
    if not path.is_file():
        raise ScenarioFileError(f"{path}: no such scenario file.")
    try:
        data = read_yaml(path, "scenario file")
    except ValueError as exc:
        raise ScenarioFileError(str(exc)) from None
    return scenario_from_dict(data, str(path))


def save_scenario(sc: Scenario, path: str | Path) -> Path:
    """Write ``sc`` as YAML; :func:`load_scenario` reads it back equal."""
    import yaml

    path = Path(path)
    path.write_text(yaml.safe_dump(scenario_to_dict(sc), sort_keys=False))
    return path


def training_task(scenario) -> tuple[str | None, str]:
    """``(task, scenario or family)`` a policy trained on ``scenario`` (a name, a family name or a
    YAML file's path, as ``crobot-train --scenario`` takes) was made for: ``"wall:train"`` ->
    ``("wall", "train")``, ``"train"`` -> ``("circle", "train")``; a file's own surface or arm
    gives no task (``None``)."""
    task, rest = split_name(scenario)
    if task is not None:
        return task, rest
    if rest in list_families():
        return CIRCLE, rest
    if isinstance(rest, str) and rest.endswith((".yaml", ".yml")):
        return task_of(load_scenario(rest)), rest
    return task_of(rest), rest
