"""Basins of attraction on section slices: a label for every point of a grid of post-impact states.

A *basin grid* varies one or more section coordinates (``axes``) over ``lo .. hi`` on
``shape`` points; the other section coordinates are fixed (``fixed=``, or the
reference gait's value). Each grid point z is lifted to a post-impact state and walked
stride by stride until it

* lands within ``tol`` (max-norm in section coordinates) of a post-impact state of a
  stable gait found and confirmed by Newton: ``label`` = the gait's index in
  ``Basin.gaits`` (its period is ``gaits[label].k``), ``steps`` = strides taken (0 if
  it starts there);
* fails a stride (the fall predicate, no strike within ``t_max``, solver failure):
  ``label = FELL``, ``fell_at`` = the 0-based index of the failed stride (``NO_FALL`` =
  -1 elsewhere), ``fall_status`` its StrideStatus, ``steps = fell_at``; stores keep the
  1-based ``fall_step = fell_at + 1`` (``Basin.fall_step``);
* does neither within ``steps`` strides: ``label = UNDECIDED``.

Label codes (``LABEL_CODES``): ``FELL = -1``, ``UNDECIDED = -2``, ``MISSING = -3`` (a
chunk not yet computed; only seen in an unfinished store).

**New attractors.** Gaits come from the model's catalogue (stable ones are targets,
unstable ones are kept for the figure). With ``discover=True`` a *scout* batch, one
chunk of points spread over the grid, is walked first; points that end on a cycle
(‖z_N − z_{N−q}‖ < 10 tol for some q ≤ 8) seed Newton on Pᵍ, and stable gaits that
are new are added before the grid is computed. After the grid, cycles still left
undecided go through the same step; points that end within ``tol`` of a gait found
then get its label, with ``steps = N`` (they were walked the whole budget).

**Layout.** ``result`` (grid, gaits, the Basin), ``kernel`` (the compiled chunk),
``discovery`` (catalogue gaits and new attractors), ``driver`` (executor, sinks,
``compute_basin``); this package re-exports their public names.

**Computation.** The grid is cut into rectangular chunks of equal shape (the last ones
padded), each one jitted, vmapped computation: the integrator's ``walk_batch``, in
which ``lanes`` points walk side by side and, with ``LeanDOP853`` on a one-domain
walker, a lane takes the chunk's next point as soon as its point stops (several
domains, or another integrator: the chunk walks a stride at a time until every point is
done). A falling point is a status, never an exception. Chunks run in this process (``workers=0``), on a local
Dask cluster of ``workers`` single-threaded processes, or on a running scheduler
(``scheduler="tcp://..."``). Every chunk is computed by the same compiled function at
the same lane positions, so results do not depend on where or in which order chunks run.

**Store.** Results go to a sink (``driver.BasinSink``) as each chunk finishes. With
``store=`` a ``BasinStorage`` (``gaitcycle.io.basin_store.ZarrBasinStorage(PATH)``, or
just ``PATH``) they go to a Zarr store; a rerun with the same arguments computes only missing chunks
and gives the same store; a store made with other arguments is refused.

    >>> import gaitcycle as gc
    >>> from gaitcycle.families.basin import BasinGrid, compute_basin
    >>> grid = BasinGrid(("theta", "theta_dot"), (0.15, -0.30), (0.25, -0.15), (8, 8))
    >>> b = compute_basin(gc.models.simplest, grid, params={"slope": 0.009}, steps=40, workers=0)
    >>> sorted(b.counts().items())  # this corner of the plane mostly falls (tests/test_basin.py runs it)
    [('fell', 62), ('long (period 1)', 2)]
"""

from .discovery import MAX_NEWTON, catalogue_gaits, discover  # noqa: F401  (the former module's names)
from .driver import BasinSink, BasinStorage, MemorySink, compute_basin, default_integrator  # noqa: F401
from .kernel import HISTORY, LANES, MAX_TARGETS, run_chunk  # noqa: F401
from .result import FELL, LABEL_CODES, MISSING, NO_FALL, UNDECIDED, Basin, BasinGait, BasinGrid, fall_step_of, fell_at_of  # noqa: F401

__all__ = [
    "FELL",
    "LABEL_CODES",
    "MISSING",
    "NO_FALL",
    "UNDECIDED",
    "Basin",
    "BasinGait",
    "BasinGrid",
    "BasinSink",
    "BasinStorage",
    "MemorySink",
    "compute_basin",
]
