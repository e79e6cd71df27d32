"""Studies: what many runs are made of. Experiment files (``experiment``), case lists
(``cases``), the Adaline ablation (``ablation``), sweeps on Dask (``sweep``) and the speed
benchmark (``bench``).
"""
