"""`scc reproduce`: rebuild the figures and headline numbers of the paper's Sec. V.

Modules, one job each:

- :mod:`.experiments` the experiments of Sec. V as data (what to run) and the pure functions a
  worker calls to run one unit of them (a batch-engine run or chunk, or a lockstep SIL run);
- :mod:`.executors` where units run: an embedded process pool, a Dask cluster, a local thread
  lane for the SIL (all hand back ``concurrent.futures.Future`` objects);
- :mod:`.store` the out directory: atomic per-experiment result JSON, resolved configs;
- :mod:`.progress` the terminal progress (bar on a TTY, one line per finished experiment);
- :mod:`.analysis` numbers derived from results (envelopes, reductions, SIL agreement);
- :mod:`.headline` the paper's headline numbers beside ours;
- :mod:`.figures` the PNG figures; :mod:`.report` ``report.md``;
- :mod:`.runner` ``main(args)``: plan, schedule, resume, then figures and report.
"""
