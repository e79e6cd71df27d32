"""One experiment: its file and schema (``experiment``, ``schema``), the default experiment of a
robot (``default_experiment``), a case list run on one reference (``cases``), the run of one
experiment and its results folder with figures and replay.html (``results_folder``), and the
run shown live in the browser (``live_view``). ``nsmc.studies``, above, is what many runs are
made of and imports this wing, never the other way.
"""
