"""Sweeps: the sweep file and its points (``spec``), running them on Dask (``run``), the
per-point store that makes a sweep resumable (``store``) and its summary figures (``plots``).
"""
