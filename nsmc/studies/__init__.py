"""Studies: what many runs are made of. The Adaline ablation (``ablation``), batches of runs
(``batch``, ``bench_batch``), sweeps on Dask (``sweep``), tuning every law with the same budget
(``tune``, its outputs ``tune_report``) and the speed benchmark (``bench``). One experiment (its
file, schema, default and results folder) is ``nsmc.experiment``, below.
"""
