"""``afc-sweep``: robustness sweeps (grids and Monte Carlo) over scenario keys, run on Dask.

The package: ``grammar`` (``--param KEY=SPEC`` and the plan of runs), ``execution`` (one run on
a worker, the Dask loop, the journal), ``report`` (the table, ``summary.md``, the plots),
``cli`` (the ``afc-sweep`` command line; ``python -m afc_drake.apps.sweep`` runs it too).

    afc-sweep SCENARIO.yaml [--scenario-text YAML] --param KEY=SPEC ... [--modes none,hosm]
              [--runs N] [--seed S] [--scheduler tcp://HOST:PORT | --workers K] [--out DIR]
              [--resume] [--format parquet|csv] [--timeout-s T] [--retries R]

``KEY`` is any dotted scenario key (``plant.friction_scale``, ``plant.actuator.torque_factor_error``,
``controller.mass_error``, ``duration``), checked against the schema before anything runs.
``SPEC`` is a grid ``0.5:2.0:7`` (7 values, ends included), a list ``[ekf, ground_truth]``, a
fixed value ``4.0``, or a draw ``uniform(-0.1,0.1)`` / ``normal(mean,std)``.

The runs are the grid points (cartesian product of the grid and list parameters) times ``--runs``
replicates (a *case* each) times the ``--modes`` (``controller.compensator``). A case's random
draws and its ``random_seed`` (every noise stream of the run) come from
``SeedSequence([--seed, case index])``: the same in every mode (the modes meet the same robot and
noise) and in every repetition of the sweep.

Each run is one Dask task that receives YAML text only (the scenario file's text, the
``--scenario-text`` and the run's overrides), loads the scenario with
:mod:`afc_drake.scenario` and builds its own diagram: nothing Drake-side is pickled, so any
worker with ``afc_drake`` installed can run it. Without ``--scheduler`` a ``LocalCluster`` of
``--workers`` single-threaded worker processes (default: one per CPU) runs on 127.0.0.1.

Output, in ``DIR`` (default ``runs/<scenario name>_sweep``):

- ``runs.jsonl``: one JSON row per finished run, appended (and flushed) as each run finishes, so
  an interrupted sweep keeps what it finished; ``--resume`` skips the rows done (``status: ok``)
  and re-runs the failed ones. ``sweep.json`` records the sweep's definition, which ``--resume``
  checks.
- ``runs.parquet`` (or ``runs.csv``): the same rows as a table, rewritten every few seconds and at
  the end. Columns: ``run_id``, ``case``, ``mode``, ``seed``, one column per ``--param`` (named by
  its key), ``status`` (``ok``/``failed``), ``task_error`` (why a run failed: exception, timeout,
  worker lost), ``worker``, ``task_wall_s`` (the whole task: load, build, simulate, metrics), then
  every ``metrics.json`` key (``error`` there is a simulation that stopped early, e.g. a fall that
  broke the contact solver); list and dict values (``theta_final``) are JSON strings.
- ``summary.md``: per mode the runs, failures, fall rate (humanoid) and the median and 95th
  percentile of the main error metric (``com_z_rmse_m`` humanoid, ``z_rmse_m`` arm); per grid
  parameter the median per value.
- ``sweep_error_vs_<key>.png`` per swept parameter, and ``sweep_map_<key1>__<key2>.png`` (error
  map and fall regions) for the first two swept parameters.

Failures: a run that raises or exceeds ``--timeout-s`` is retried ``--retries`` times (Dask's
``retries=``, for transient failures) and then recorded as a failed row; the sweep goes on. A
worker that dies mid-run has its tasks rescheduled on the other workers by the scheduler (up to
``distributed.scheduler.allowed-failures`` deaths per task, then the run is recorded as failed with
``KilledWorker``). With ``--timeout-s`` each run executes in a child process of the worker so that
it can be killed (Drake's ``AdvanceTo`` cannot be interrupted from Python).
"""
