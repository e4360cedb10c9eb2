"""The jobs: what a user runs, each built on the layers below it (README "Layout").

* :mod:`~simvo.jobs.generate`: scene + flight spec -> physics flight -> renders -> Mid-Air files;
* :mod:`~simvo.jobs.evaluate`: checkpoints and baselines over whole trajectories -> metrics, plots, report;
* :mod:`~simvo.jobs.fly`: missions flown closed-loop in ``simvo/VONav-v0`` (one, or the suite);
* :mod:`~simvo.jobs.view`: a dataset as a rerun recording;
* :mod:`~simvo.jobs.regression`: the CI VO regression against ``model/ci/goldens.json``;
* :mod:`~simvo.jobs.study`: several seeds per model trained to early stopping, then evaluated.

The command line (``simvo.commands``) and the benchmarks (``simvo.bench``) call these.

Layer 4 of the package (README "Layout"): imports only its own layer and layers 0-3;
`tests/test_layers.py` checks it.
"""
