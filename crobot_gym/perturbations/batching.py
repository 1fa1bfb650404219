"""Batching the plant torques: the sum of a member's torque terms (time-only ones once per
stage time) and one pass over a batch of arms from several members (:func:`stacked_torque_fn`).
Below the per-episode runtimes (:mod:`crobot_gym.perturbations.runtime`), above nothing."""

from __future__ import annotations

import functools

import numpy as np

from crobot_gym.perturbations.compiled import planar_torque_period, plan_of, torque_period


def _summed(timed: list, state: list):
    """``(t, q, qd) -> torques``, the sum of the ``(t, q, qd) -> one torque per joint`` functions
    ``timed`` (time only: computed once per stage time, the integrator passing the same time
    object to the two midpoint stages of RK4) and ``state``, in that order."""
    last: list = [None, None]  # the last time object and the time-only torques there

    def total(t, q, qd):
        if last[0] is not t:
            acc = 0.0
            for fn in timed:
                acc = acc + _rows(fn(t, q, qd))
            last[0], last[1] = t, acc
        acc = last[1]
        for fn in state:
            acc = acc + _rows(fn(t, q, qd))
        return acc

    return total


def _rows(x):
    """A torque function's value (one torque per joint) as one array, a row a joint: the built-in
    stacked ones give one; a runtime's ``torque`` gives a sequence of rows, of one shape or (a user's)
    numbers beside arrays, which are broadcast. The rows are summed elementwise: the same sums,
    row by row, as a list of them."""
    if isinstance(x, np.ndarray):
        return x
    try:
        rows = np.asarray(x, dtype=np.float64)
    except ValueError:  # rows of several shapes
        return np.array(np.broadcast_arrays(*x), dtype=np.float64)
    return rows[:, None] if rows.ndim == 1 else rows  # a number a joint: a row of one, for any arms


def stacked_torque_fn(members: list, n: int):
    """The plant torques of a batch of ``n`` arms from several members, each kind of torque once
    over the whole batch (:meth:`Runtime.stacked`), or None if no member has one.

    ``members``: ``(perturbations, positions, idx)`` for each member present, its
    :class:`EpisodePerturbations`, where its arms sit in the batch and their arm indices. Each
    arm gets its member's :meth:`EpisodePerturbations.torque_fn` values bit for bit: the same
    terms, summed in the member's own order (time-only ones first, each computed once per stage
    time), the kinds of all members in one order that keeps every member's (a kind a member
    lacks adds an exact 0 on its arms); members that list two kinds in opposite orders, or a
    runtime without a stacked form (a user's perturbation), make it run the members one by one.
    """
    slots: dict = {}  # (runtime class, its occurrence in the member) -> [(runtime, positions, idx)]
    order: list = []  # the slots in an order that keeps each member's
    lists = []
    for perts, j, idx in members:
        seen: dict = {}
        keys = []
        for r in perts.torques:
            occ = seen[type(r)] = seen.get(type(r), -1) + 1
            key = (type(r), occ)
            if key not in slots:  # right after the member's kind before it (first if none)
                order.insert(order.index(keys[-1]) + 1 if keys else 0, key)
            slots.setdefault(key, []).append((r, j, idx))
            keys.append(key)
        lists.append(keys)
    if not slots:
        return None
    if any([k for k in order if k in keys] != keys for keys in lists):  # two members disagree on an order
        return _scattered(members, n)
    fns = [(key[0].time_only, key[0].stacked(slots[key], n)) for key in order]
    if any(fn is None for _, fn in fns):
        return _scattered(members, n)
    fns = [x for x in fns if x[0]] + [x for x in fns if not x[0]]  # the summing order: time-only ones first
    total = _summed([fn for timed, fn in fns if timed], [fn for timed, fn in fns if not timed])
    joints = members[0][0].joints
    plan = plan_of(fns, n, joints)
    if plan is not None:  # every kind a built-in one, once: the period in one compiled call (the models' advance)
        if joints == 2:
            total.period = functools.partial(torque_period, plan)
        total.planar_period = functools.partial(planar_torque_period, plan)
    return total


def _scattered(members: list, n: int):
    """The members' torque functions one by one, each on its arms (positions) of the batch."""
    parts = [(j, fn) for perts, j, idx in members if (fn := perts.torque_fn(idx)) is not None]
    last: list = [None, None]  # the last time object, and its slices (passed on as the same objects)

    def total(t, q, qd):
        if last[0] is not t:
            last[0], last[1] = t, [t[j] for j, _ in parts]
        out = [np.zeros(n) for _ in q]
        for (j, fn), tj in zip(parts, last[1]):
            for o, x in zip(out, fn(tj, [x[j] for x in q], [x[j] for x in qd])):
                o[j] = x
        return out

    return total
