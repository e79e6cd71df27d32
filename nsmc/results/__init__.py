"""Results: the ``Result`` of one run (plain arrays and metadata, saved and loaded),
its metrics, tables, figures, provenance and the atomic writing of results folders.

Below ``sim`` because the simulator fills a ``Result``; it knows nothing of how runs are made.
"""
