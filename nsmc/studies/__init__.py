"""Studies: what many runs are made of. Experiment files (``experiment``), case lists
(``cases``), the Adaline ablation (``ablation``), sweeps on Dask (``sweep``), tuning every
law with the same budget (``tune``, its outputs ``tune_report``) and the speed benchmark
(``bench``).
"""
