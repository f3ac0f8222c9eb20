"""sweep: many runs of one compiled model, a few numbers per run.

The one sweep engine of the project, below every command that sweeps
(``bondleg sweep``, the study's element sweep, ``bondleg robustness``,
parameter sweeps from Python):

- :mod:`sweep.design`: what is run: grid axes, space-filling samples
  (Sobol', Latin hypercube, random) and element subsets, crossed;
- :mod:`sweep.engine`: runs on a compiled model in batches whose buffers are
  made once, reduced to metrics on the batch's arrays, retried where another
  method may pass; the one chunk/map/merge loop;
- :mod:`sweep.metrics`: the metrics (status, final state, events, extrema,
  cost against a reference) and their table columns;
- :mod:`sweep.executors`: where chunks run: this process, local processes, Dask;
- :mod:`sweep.table`: the tidy table as CSV (and Parquet).

Nothing here knows a particular model. Importing the package imports none of
its modules (``import sweep`` is cheap); import the module you use.
"""
