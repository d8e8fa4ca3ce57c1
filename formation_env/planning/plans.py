"""Plans of N formations: :class:`FormationPlan`, its tables and :class:`PlanTable`.

* :class:`FormationPlan`: per formation a centroid path and shape schedule, or a
  :class:`TrajectoryTable` it follows instead.
* :class:`TrajectoryTable`: one trajectory tabulated on the control grid t_k = k dt (read
  at grid coordinates snapped within :data:`GRID_SNAP`). It lives here, beside
  FormationPlan, because each needs the other: a plan holds tables, and a table evaluates
  as a one-formation plan.
* :class:`PlanTable`: a batch of plans in writable arrays (the env step's ``plan``
  argument), re-planned in place formation by formation.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from formation_env.errors import ConfigError
from formation_env.geometry import infeasible_shape_mask
from formation_env.planning._args import _batch_size, _frozen, _times
from formation_env.planning.paths import _PATH_FIELDS, SinusoidPath
from formation_env.planning.shapes import ShapeSchedule
from formation_env.validation import config_real


@dataclass(frozen=True, eq=False)
class FormationPlan:
    """Off-line plan for N formations: centroid path + shape schedule, or a table.

    Attributes:
        path: centroid path (gives xFd, yFd, psiFd).
        shape: shape schedule (gives pFd, qFd, betaFd).
        family: (N,) labels of the path family of each formation (informational).
        tables: None (every formation analytic), or (N,) object array holding, per
            formation, a :class:`TrajectoryTable` it follows instead of its path and shape
            (whose rows are then placeholders: see :meth:`from_table`), or None.
    """

    path: SinusoidPath
    shape: ShapeSchedule
    family: np.ndarray = field(default=None)  # type: ignore[assignment]
    tables: np.ndarray | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.path, SinusoidPath) or not isinstance(self.shape, ShapeSchedule):
            raise ConfigError("FormationPlan needs a SinusoidPath and a ShapeSchedule")
        n = self.path.num_formations
        if self.shape.num_formations != n:
            raise ConfigError(f"path has {n} formations but the shape schedule has "
                              f"{self.shape.num_formations}")
        family = np.full(n, "custom") if self.family is None else np.asarray(self.family, str)
        if family.shape != (n,):
            raise ConfigError(f"family must have shape ({n},), got {family.shape}")
        object.__setattr__(self, "family", _frozen(family.copy()))
        if self.tables is not None:
            tables = np.empty(n, dtype=object)
            try:
                tables[:] = list(self.tables)
            except (TypeError, ValueError):
                raise ConfigError(f"tables must be a sequence of {n} TrajectoryTable or None") from None
            if not all(tb is None or isinstance(tb, TrajectoryTable) for tb in tables):
                raise ConfigError("tables must hold TrajectoryTable or None entries")
            # no table at all: the analytic plan, so its fast paths stay as they were
            object.__setattr__(self, "tables", None if all(tb is None for tb in tables) else
                               _frozen(tables))

    @classmethod
    def _trusted(cls, path: SinusoidPath, shape: ShapeSchedule, family: np.ndarray) -> FormationPlan:
        """An analytic plan from parts already checked to agree (N formations each, family
        (N,) str): no checks, no copies (a partial reset draws one every step)."""
        obj = object.__new__(cls)
        for name, value in (("path", path), ("shape", shape), ("family", _frozen(family)), ("tables", None)):
            object.__setattr__(obj, name, value)
        return obj

    @classmethod
    def from_table(cls, table: TrajectoryTable, n: int = 1) -> FormationPlan:
        """n formations following ``table``. Their path and shape rows are placeholders
        (a unit-speed line along the first row's heading, its shape held) that nothing
        evaluates: the table gives q_des (see :meth:`__call__`)."""
        if not isinstance(table, TrajectoryTable):
            raise ConfigError(f"from_table needs a TrajectoryTable, got {type(table).__name__}")
        n = _batch_size(n)
        q0 = table.values[0, :6]
        path = SinusoidPath._trusted(
            offset=np.tile(q0[:2], (n, 1)), velocity=np.tile([np.sin(q0[2]), np.cos(q0[2])], (n, 1)),
            amplitude=np.zeros((n, 2, 0)), frequency=np.zeros((n, 2, 0)), phase=np.zeros((n, 2, 0)))
        shape = ShapeSchedule._trusted(np.zeros((n, 0)), np.tile(q0[3:], (n, 1, 1)), np.zeros(n))
        return cls(path, shape, np.full(n, table.name), np.full(n, table, dtype=object))

    @property
    def num_formations(self) -> int:
        return self.path.num_formations

    @property
    def tabulated(self) -> np.ndarray:
        """(N,) bool: formations that follow a :class:`TrajectoryTable`."""
        if self.tables is None:
            return np.zeros(self.num_formations, dtype=bool)
        return np.array([tb is not None for tb in self.tables])

    def __len__(self) -> int:
        return self.num_formations

    def __call__(self, t: object) -> tuple[np.ndarray, np.ndarray]:
        """q_des(t) and q_des_dot(t), each (N, 6) = [xF, yF, psiF, pF, qF, betaF] (eq. 6).

        Args:
            t: (N,) per-formation times or a scalar for all [s]; finite. A plan of one
                formation also takes a 1-D array of M times and returns (M, 6) (the plan
                along a time grid; so a one-formation plan is a trajectory function for
                :func:`tabulate`).
        Returns:
            q_des [m, m, rad, m, m, rad] and its rate [per s]: analytic for the path and
            shape schedule (psiF wrapped to [-pi, pi)), or read from the formation's
            :class:`TrajectoryTable` (see :meth:`TrajectoryTable.__call__`).
        Raises:
            InputError: t is not finite or has the wrong shape.
            ConfigError: a centroid path stops at t (heading undefined).
        """
        n = self.num_formations
        if n == 1 and np.ndim(t) == 1 and np.size(t) > 1:
            return self.select(np.zeros(np.size(t), dtype=np.intp))(t)
        t = _times(t, n)
        q, rate = np.empty((t.shape[0], 6)), np.empty((t.shape[0], 6))
        self.path._pose(t, q, rate)
        self.shape._evaluate(t, q, rate)
        if self.tables is not None:
            from formation_env.planning.kernels import table_batch

            stack, index, dt = self._table_arrays
            table_batch(stack, index, _grid_coordinate(t, dt), q, rate)
        return q, rate

    @cached_property
    def _table_arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(tables (U, R, 12), index (N, 2) int64, dt (N,)) for the compiled kernels: the
        distinct tables stacked (R = the most rows; shorter ones padded with their last
        row), and per formation [its table's slot (-1: analytic), that table's K];
        zero-size tables when no formation is tabulated."""
        n = self.num_formations
        index = np.zeros((n, 2), dtype=np.int64)
        index[:, 0] = -1
        dt = np.ones(n)
        unique: dict[int, int] = {}
        owners: list[TrajectoryTable] = []
        for k, tb in enumerate(() if self.tables is None else self.tables):
            if tb is not None:
                index[k] = unique.setdefault(id(tb), len(owners)), tb.num_steps
                if index[k, 0] == len(owners):
                    owners.append(tb)
                dt[k] = tb.dt
        stack = np.empty((len(owners), max((tb.values.shape[0] for tb in owners), default=1), 12))
        for j, tb in enumerate(owners):
            _put_table(stack, j, tb)
        return stack, index, dt

    def require_grid(self, dt: float) -> None:
        """ConfigError unless every table of the plan is on the grid of step ``dt`` [s] (the
        env reads row k at step k, so a table of another step would run at the wrong speed)."""
        for tb in () if self.tables is None else self.tables:
            if tb is not None and tb.dt != dt:
                raise ConfigError(f"trajectory {tb.name!r} is tabulated at dt = {tb.dt:g} s but the env "
                                  f"steps at dt = {dt:g} s; tabulate it at the env's dt")

    def select(self, indices: object) -> FormationPlan:
        """Sub-batch (or reordering / repetition) of formations by integer or bool index."""
        idx = np.asarray(indices)
        if idx.dtype.kind not in "iub" or idx.ndim != 1:
            raise ConfigError(f"indices must be a 1-D integer or boolean array, got {indices!r}")
        if idx.dtype.kind == "b" and idx.shape != (self.num_formations,):
            raise ConfigError(f"boolean indices must have shape ({self.num_formations},)")
        try:
            family = self.family[idx]
        except IndexError as exc:
            raise ConfigError(f"bad formation indices: {exc}") from None
        if family.size == 0:
            raise ConfigError("selection is empty")
        tables = None if self.tables is None else self.tables[idx]
        return FormationPlan(self.path.select(idx), self.shape.select(idx), family, tables)

    @classmethod
    def concatenate(cls, plans: Sequence[FormationPlan]) -> FormationPlan:
        """Stack plans into one batch (fewer path terms / switches are padded)."""
        plans = list(plans)
        if not plans or not all(isinstance(p, FormationPlan) for p in plans):
            raise ConfigError("concatenate needs a non-empty sequence of FormationPlan")
        terms = max(p.path.num_terms for p in plans)
        switches = max(p.shape.num_switches for p in plans)
        paths = [p.path.padded(terms) for p in plans]
        scheds = [p.shape.padded(switches) for p in plans]
        path = SinusoidPath._trusted(
            **{k: np.concatenate([getattr(p, k) for p in paths]) for k in _PATH_FIELDS})
        shape = ShapeSchedule._trusted(*(np.concatenate([getattr(s, k) for s in scheds])
                                         for k in ("times", "shapes", "transition")))
        tables = None
        if any(p.tables is not None for p in plans):
            tables = np.concatenate([np.full(p.num_formations, None, dtype=object) if p.tables is None
                                     else p.tables for p in plans])
        return cls(path, shape, np.concatenate([p.family for p in plans]), tables)

    def replace(self, indices: object, other: FormationPlan) -> FormationPlan:
        """A copy whose formations ``indices`` (integer, 1-D) come from ``other`` in order.

        Typical use: re-plan the formations of a vectorised env that reset.
        """
        idx = np.asarray(indices)
        if idx.dtype.kind not in "iu" or idx.ndim != 1 or idx.size != other.num_formations:
            raise ConfigError(f"indices must be 1-D integers, one per formation of other "
                              f"({other.num_formations}), got {indices!r}")
        if np.unique(idx).size != idx.size or np.any(idx < -self.num_formations) or np.any(
                idx >= self.num_formations):
            raise ConfigError("indices must be distinct and within the batch")
        both = FormationPlan.concatenate([self, other])
        order = np.arange(self.num_formations)
        order[idx] = self.num_formations + np.arange(idx.size)
        return both.select(order)


def _put_table(stack: np.ndarray, j: int, tb: TrajectoryTable) -> None:
    """Slot j of a (U, R, 12) table array now holds ``tb`` (padded with its last row)."""
    k = tb.values.shape[0]
    stack[j, :k] = tb.values
    stack[j, k:] = tb.values[-1]


class PlanTable:
    """A batch of plans held in writable arrays, re-planned in place formation by formation.

    What a vectorised env needs when a few of its N formations reset each step:
    :meth:`FormationPlan.replace` builds a new N-formation plan (O(N) copies, ~1 ms at
    N = 4096), :meth:`write` overwrites the rows. :attr:`plan` is the equivalent
    (immutable) FormationPlan. :attr:`arrays` is the env step's ``plan`` argument, eight
    arrays (numba unboxes each argument array at every call, ~85 ns): path offset (N, 2),
    velocity (N, 2), terms (3, N, 2, K) = amplitude, frequency, phase; shape times (N, M),
    shapes (N, M + 1, 3), transition (N,); tables (U, R, 12) and index (N, 2) int64 =
    [slot of the formation's table (-1: analytic), that table's K].

    Tabulated formations may mix with analytic ones. Each distinct :class:`TrajectoryTable`
    (by identity: every formation of a trajectory scenario shares one) is stored once, in
    a slot of the tables array; a slot no formation uses any more is reused by the next
    new table, so re-planning with fresh tables does not grow the array without bound.
    With no tabulated formation left the tables are zero-size again (U = 0).
    """

    def __init__(self, plan: FormationPlan) -> None:
        self._set(plan)

    def _set(self, plan: FormationPlan) -> None:
        stack, index, _ = plan._table_arrays
        path = plan.path
        self.arrays = (np.array(path.offset), np.array(path.velocity),
                       np.stack([path.amplitude, path.frequency, path.phase]),
                       *(np.array(a) for a in plan.shape._arrays()), stack.copy(), index.copy())
        self._owners: list[TrajectoryTable | None] = [None] * stack.shape[0]  # the table in each slot
        for k, j in enumerate(index[:, 0]):
            if j >= 0:
                self._owners[j] = plan.tables[k]
        self.family = plan.family.astype(object)  # names of any length
        self._plan: FormationPlan | None = plan

    @property
    def num_formations(self) -> int:
        return self.arrays[0].shape[0]

    @property
    def table_slots(self) -> int:
        """U: trajectory tables the arrays have room for (0: no formation is tabulated)."""
        return self.arrays[6].shape[0]

    @property
    def widths(self) -> tuple[int, int]:
        """(path terms K, shape switches M) the arrays hold per formation (padded)."""
        return self.arrays[2].shape[3], self.arrays[3].shape[1]

    def fits(self, other: FormationPlan) -> bool:
        """True if writing ``other`` over every formation leaves the arrays equal to
        ``PlanTable(other)``'s (as many formations, path terms and shape switches, no trajectory
        table on either side): a full re-plan in place, the arrays' identities kept (the env
        step's records then need no rebuild)."""
        return (other.num_formations == self.num_formations and other.tables is None
                and self.table_slots == 0 and other.path.num_terms == self.arrays[2].shape[3]
                and other.shape.num_switches == self.arrays[3].shape[1])

    def write(self, indices: np.ndarray, other: FormationPlan) -> None:
        """Formations ``indices`` (distinct ints) now follow ``other`` (one per index)."""
        idx = np.asarray(indices)
        if idx.shape != (other.num_formations,):
            raise ConfigError(f"need one index per formation of other ({other.num_formations}), "
                              f"got shape {idx.shape}")
        terms, switches = self.arrays[2].shape[3], self.arrays[3].shape[1]
        if other.path.num_terms > terms or other.shape.num_switches > switches:  # rare: grow
            self._set(FormationPlan.concatenate([self.plan, other]).select(np.arange(self.num_formations)))
            terms, switches = self.arrays[2].shape[3], self.arrays[3].shape[1]
        path, shape = other.path.padded(terms), other.shape.padded(switches)
        offset, velocity, path_terms, times, shapes, transition = self.arrays[:6]
        offset[idx], velocity[idx] = path.offset, path.velocity
        for k, part in enumerate((path.amplitude, path.frequency, path.phase)):  # (no np.stack copy)
            path_terms[k, idx] = part
        times[idx], shapes[idx], transition[idx] = shape._arrays()
        self._write_tables(idx, other)
        self.family[idx] = other.family
        self._plan = None

    def _write_tables(self, idx: np.ndarray, other: FormationPlan) -> None:
        """Point formations ``idx`` at the slots of ``other``'s tables (storing new ones)."""
        index = self.arrays[7]
        index[idx] = (-1, 0)
        if other.tables is None and not self._owners:  # analytic into analytic: nothing to do
            return
        slot = index[:, 0]
        in_use = np.zeros(len(self._owners), dtype=bool)
        in_use[slot[slot >= 0]] = True
        for j in np.flatnonzero(~in_use):  # free: no formation reads them any more
            self._owners[j] = None
        where = {id(tb): j for j, tb in enumerate(self._owners) if tb is not None}
        for k, tb in enumerate(() if other.tables is None else other.tables):
            if tb is not None:
                j = where.get(id(tb))
                if j is None:
                    j = where[id(tb)] = self._store(tb)
                index[idx[k]] = j, tb.num_steps
        if not any(tb is not None for tb in self._owners):  # all analytic again: zero-size
            self.arrays = (*self.arrays[:6], np.zeros((0, 1, 12)), index)
            self._owners = []

    def _store(self, tb: TrajectoryTable) -> int:
        """A free slot (after growing the tables if there is none) now holding ``tb``."""
        free = next((j for j, owner in enumerate(self._owners) if owner is None), None)
        width = self.arrays[6].shape[1]
        if free is None or tb.values.shape[0] > width:
            size = len(self._owners) if free is not None else max(1, 2 * len(self._owners))
            self._grow(size, max(tb.values.shape[0], width))
            free = next(j for j, owner in enumerate(self._owners) if owner is None)
        _put_table(self.arrays[6], free, tb)
        self._owners[free] = tb
        return free

    def _grow(self, size: int, rows: int) -> None:
        """Room for ``size`` tables of up to ``rows`` rows (the stored ones kept)."""
        stack = self.arrays[6]
        used, width = stack.shape[:2]
        grown = np.zeros((size, rows, 12))
        grown[:used, :width] = stack
        grown[:used, width:] = stack[:, -1:]  # a table is padded with its last row
        self._owners += [None] * (size - used)
        self.arrays = (*self.arrays[:6], grown, self.arrays[7])

    @property
    def plan(self) -> FormationPlan:
        """The table as a FormationPlan (a snapshot, rebuilt after each write)."""
        if self._plan is None:
            offset, velocity, terms, times, shapes, transition = (a.copy() for a in self.arrays[:6])
            path = SinusoidPath._trusted(offset=offset, velocity=velocity, amplitude=terms[0],
                                         frequency=terms[1], phase=terms[2])
            tables = None
            if self._owners:
                tables = np.array([None if j < 0 else self._owners[j] for j in self.arrays[7][:, 0]],
                                  dtype=object)
            self._plan = FormationPlan(path, ShapeSchedule._trusted(times, shapes, transition),
                                       self.family, tables)
        return self._plan


# --------------------------------------------------------------------------------------
# tabulated trajectories (user-defined tasks)

#: Grid coordinates t / dt within this many steps of an integer read that row exactly.
GRID_SNAP = 1e-6

_Q_NAMES = ("xF", "yF", "psiF", "pF", "qF", "betaF")


def _grid_coordinate(t: np.ndarray, dt: np.ndarray) -> np.ndarray:
    """u = t / dt, snapped to the nearest integer within GRID_SNAP (so k * dt reads row k
    exactly, whatever the rounding of the product and the quotient)."""
    u = t / dt
    r = np.rint(u)
    return np.where(np.abs(u - r) <= GRID_SNAP, r, u)


@dataclass(frozen=True, eq=False)
class TrajectoryTable:
    """One desired formation trajectory tabulated on the control grid t_k = k dt, k = 0..K.

    Attributes:
        values: (K + 1, 12), K >= 1: row k is [q_des(t_k), q_des_dot(t_k)], q_des = [xF (m),
            yF (m), psiF (rad, eq. 3's: from +y, clockwise), pF (m), qF (m), betaF (rad)]
            and its rate [m/s, rad/s]. psiF is kept as given (the control layer wraps the
            heading error, eq. 6), so wrapped or continuous headings both work.
        dt: grid step [s]: the env's control period Ts.
        name: label (error messages, :attr:`FormationPlan.family`).

    Every value must be finite and every shape a triangle (pF, qF > 0, 0 < betaF < pi):
    ConfigError naming the first bad time otherwise. Build one with :func:`tabulate`.
    """

    values: np.ndarray
    dt: float
    name: str = "custom"

    def __post_init__(self) -> None:
        name = self.name if isinstance(self.name, str) and self.name else "custom"
        object.__setattr__(self, "name", name)
        dt = config_real(self.dt, f"trajectory {name!r}: dt", low=0.0, strict=True)
        object.__setattr__(self, "dt", dt)
        try:
            values = np.array(self.values, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"trajectory {name!r}: values must be numeric ({exc})") from None
        if values.ndim != 2 or values.shape[1] != 12 or values.shape[0] < 2:
            raise ConfigError(f"trajectory {name!r}: values must have shape (K + 1, 12) with K >= 1, "
                              f"got {values.shape}")
        bad = ~np.isfinite(values)
        if bad.any():
            k, c = (int(i) for i in np.argwhere(bad)[0])
            what = f"q_des {_Q_NAMES[c]}" if c < 6 else f"q_des_dot {_Q_NAMES[c - 6]}"
            raise ConfigError(f"trajectory {name!r}: {what} is {values[k, c]} at t = {k * dt:.6g} s "
                              f"(row {k}); every value must be finite")
        infeasible = infeasible_shape_mask(values[:, :6])
        if infeasible.any():
            k = int(np.argmax(infeasible))
            raise ConfigError(f"trajectory {name!r}: the desired shape at t = {k * dt:.6g} s (row {k}) "
                              f"is not a triangle: [pF, qF, betaF] = {values[k, 3:6].tolist()} "
                              "(need pF, qF > 0 m and 0 < betaF < pi rad)")
        object.__setattr__(self, "values", _frozen(values))

    @property
    def num_steps(self) -> int:
        """K: the table holds t_0 = 0 .. t_K = K dt."""
        return self.values.shape[0] - 1

    @property
    def duration(self) -> float:
        """K dt [s]."""
        return self.num_steps * self.dt

    def __call__(self, t: object) -> tuple[np.ndarray, np.ndarray]:
        """q_des, q_des_dot (M, 6) at M times t [s] (a scalar gives M = 1).

        At grid times t = k dt (within GRID_SNAP steps) row k exactly; between grid times
        linear interpolation of q_des (psiF along the wrapped difference) and, separately,
        of q_des_dot; before 0 and after K dt the end rows hold with zero rate.
        """
        return FormationPlan.from_table(self)(np.atleast_1d(np.asarray(t, dtype=np.float64)))
