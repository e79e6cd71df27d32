"""An experiment from file to results folder, as ``nsmc run`` does it, for Python callers.

``load_experiment`` and ``run_experiment`` (nsmc.experiment.experiment) read and run a file;
:func:`write_results` writes the results folder: the runs, the tables, the figures and
replay.html. It sits above the viewer wing because replay.html needs the viewer, and below
the command line, which calls it.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from nsmc.errors import NsmcError, interrupts_deferred
from nsmc.experiment.experiment import Experiment, Run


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

    A figure or replay.html that fails is a warning, never the runs' loss.

    Raises:
        NsmcError: the folder cannot be written (disk full, a file size limit, ...); nothing saved.
    """
    return write_results_folder(folder, runs, experiment, plots=plots, html=html, overwrite=overwrite, note=note)[0]


def write_results_folder(
    folder: Path | str,
    runs: Sequence[Run],
    experiment: Experiment,
    *,
    plots: bool = True,
    html: bool = True,
    overwrite: bool = False,
    note: str | None = None,
) -> tuple[Path, bool]:
    """:func:`write_results`, and whether a Ctrl-C came while it was written: the runs are then
    kept and the figures and replay.html still to come skipped (a second Ctrl-C abandons the
    folder). The command line uses this to exit 130 with the runs saved."""
    notice = "nsmc: interrupted; saving the finished runs (Ctrl-C again to abandon them)"
    with interrupts_deferred(notice) as deferred:
        from nsmc.results.output import save_runs, slug, write_folder

        def extra(what: str, make) -> None:
            if deferred.requested:
                return
            try:
                make()
            except OSError:
                raise  # the disk: nothing more can be written
            except Exception as exc:  # noqa: BLE001 - the runs are worth more than one figure
                print(f"  warning: {what} not written ({type(exc).__name__}: {' '.join(str(exc).split())[:200]})")

        def fill(tmp: Path) -> None:
            save_runs(tmp, runs, experiment.text)
            robot = experiment.robot
            if robot.file is not None and robot.urdf_path is not None:  # a xacro's expansion, inertias added: the model's URDF
                (tmp / "robot.urdf").write_bytes(robot.urdf_path.read_bytes())
            if note:
                (tmp / "INTERRUPTED.txt").write_text(note)
            if plots:
                from nsmc.results import plots as figures

                for run in runs:
                    extra(f"the figures of {run.label}", lambda run=run: figures.run_figures(run.result, tmp / slug(run.label)))
                if len(runs) > 1:
                    extra("the overlay figures", lambda: figures.overlay_figures([r.result for r in runs], tmp))
            if html:
                from nsmc.viewer.replay import write_run_replay

                extra("replay.html", lambda: _say_viewer_warnings(write_run_replay(tmp / "replay.html", runs, experiment)))

        try:
            written = write_folder(Path(folder), fill, overwrite=overwrite)
        except OSError as exc:  # disk full, file size limit, a location gone read-only since the check
            raise NsmcError(f"{folder}: cannot write the results folder ({exc.strerror or exc}); nothing was saved") from None
    return written, deferred.requested


def _say_viewer_warnings(warnings: list[str]) -> None:
    for warning in warnings:
        print(f"  viewer warning: {warning}")
