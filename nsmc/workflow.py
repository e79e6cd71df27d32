"""An experiment from file to results folder, as ``nsmc run`` does it, for Python callers.

``load_experiment`` and ``run_experiment`` (nsmc.studies.experiment) read and run a file;
:func:`write_results` writes the results folder: the runs, the tables, the figures and
replay.html. It sits above the viewer wing because replay.html needs the viewer, and below
the command line, which calls it.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from nsmc.studies.experiment import Experiment, Run


def write_results(
    folder: Path | str,
    runs: Sequence[Run],
    experiment: Experiment,
    *,
    plots: bool = True,
    html: bool = True,
    overwrite: bool = False,
    note: str | None = None,
) -> Path:
    """The results folder, written atomically: runs, tables, figures, replay.html (and a note).

    Args:
        folder: where (refused if it exists, unless ``overwrite``).
        runs: what ``run_experiment`` returned.
        experiment: the experiment the runs come from (its text is saved beside them).
        plots: the PNG figures (matplotlib, imported only then).
        html: replay.html (the viewer's scene, imported only then).
        note: text for INTERRUPTED.txt (a folder of the runs finished before Ctrl-C).
    """
    from nsmc.results.output import save_runs, slug, write_folder

    def fill(tmp: Path) -> None:
        save_runs(tmp, runs, experiment.text)
        if note:
            (tmp / "INTERRUPTED.txt").write_text(note)
        if plots:
            from nsmc.results import plots as figures

            for run in runs:
                figures.run_figures(run.result, tmp / slug(run.label))
            if len(runs) > 1:
                figures.overlay_figures([r.result for r in runs], tmp)
        if html:
            from nsmc.viewer.replay import write_run_replay

            for warning in write_run_replay(tmp / "replay.html", runs, experiment):
                print(f"  viewer warning: {warning}")

    return write_folder(Path(folder), fill, overwrite=overwrite)
