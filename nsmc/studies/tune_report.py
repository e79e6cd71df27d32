"""What ``nsmc tune`` writes (nsmc.studies.tune): the best gains as a ready experiment file,
the tables, the convergence figure and the meta, each file written atomically.

- ``tuned.toml``: explicit gains, one ``[[cases]]`` per draw (``tune: LABEL``, ``held-out: LABEL``):
  ``nsmc run`` of it reproduces the tune's numbers.
- ``tune.md``/``tune.csv``: one row per law, matched and tuned gains on the tuning and held-out draws.
- ``runs.md``: the metrics table of the tuned gains on every draw; ``trials.csv``: every trial.
- ``convergence.png``: best feasible objective against the trial; ``meta.json``: settings, counts, times.
"""

from __future__ import annotations

import dataclasses
import json
import math
import sys
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from nsmc.studies.tune import (
    AGGREGATES,
    OBJECTIVES,
    PENALTY,
    STARTUP_TRIALS,
    TUNED_FILE,
    Draw,
    Tune,
    absolute_paths,
    aggregate_value,
    controller_entry,
    objective_value,
    trials_time,
)


def _toml_value(x: Any) -> str:
    if isinstance(x, bool):
        return "true" if x else "false"
    if isinstance(x, str):
        return json.dumps(x, ensure_ascii=False)  # a JSON string is a TOML basic string
    if isinstance(x, Mapping):
        return "{ " + ", ".join(f"{_toml_key(k)} = {_toml_value(v)}" for k, v in x.items()) + " }"
    if isinstance(x, (list, tuple)):
        return "[" + ", ".join(_toml_value(v) for v in x) + "]"
    if isinstance(x, float):
        return repr(x) if math.isfinite(x) else ("nan" if x != x else ("inf" if x > 0 else "-inf"))
    return str(x)


def _toml_key(key: str) -> str:
    return key if key.replace("_", "").replace("-", "").isalnum() and key.isascii() else json.dumps(key)


def tuned_toml(tune: Tune, results: dict[str, Any]) -> str:
    """The best gains as a ready experiment file: one [[cases]] per draw, explicit gains."""
    doc = absolute_paths({k: v for k, v in tune.doc.items() if k not in ("tune", "scenario", "output", "controllers")}, tune.path)
    name = f"{tune.base.name}_tuned"
    lines = [
        f"# Written by nsmc tune {tune.path.name}: the best gains of every law ({tune.trials} trials each, more where a"
        f" range widened; seed {tune.seed},",
        f"# objective {tune.objective}, {AGGREGATES[tune.aggregate]}). `nsmc run` this file to reproduce them: the cases",
        "# 'tune: ...' are the draws the gains were tuned on, 'held-out: ...' the others.",
        f"name = {_toml_value(name)}",
        f"description = {_toml_value('tuned gains of ' + tune.base.name)}",
    ]
    for key, value in doc.items():
        if key in ("name", "description"):
            continue
        if isinstance(value, Mapping):
            lines += ["", f"[{key}]", *(f"{_toml_key(k)} = {_toml_value(v)}" for k, v in value.items())]
        else:
            lines.append(f"{_toml_key(key)} = {_toml_value(value)}")
    # results/<name>, not results/tuned (the file's stem) that every tune's file would share
    lines += ["", "[output]", f"folder = {_toml_value(str(Path('results') / name))}"]
    for draw in tune.draws + tune.held_out:
        lines += ["", "[[cases]]", f"label = {_toml_value(case_label(draw))}", f"scenario = {_toml_value(draw.scenario)}"]
    for item in results["summary"]:
        law, chosen = item["law"], item["multipliers"]
        spec = law.at(chosen)
        lines += ["", "[[controllers]]", f"# x {', '.join(f'{k} {v:.4g}' for k, v in chosen.items())} of the matched gains"]
        lines += [f"{_toml_key(k)} = {_toml_value(v)}" for k, v in controller_entry(spec).items()]
    return "\n".join(lines) + "\n"


def case_label(draw: Draw) -> str:
    return f"{'held-out' if draw.held_out else 'tune'}: {draw.label}"


def _status_summary(statuses: Sequence[str]) -> str:
    """'ok', or the statuses that are not, counted ('2 chattering, 1 diverged')."""
    bad = [s for s in statuses if s != "ok"]
    if not bad:
        return "ok"
    return ", ".join(f"{bad.count(s)} {s}" for s in dict.fromkeys(bad))


def summary_rows(tune: Tune, results: dict[str, Any]) -> list[dict[str, Any]]:
    """One row per law: its trials, and the matched and tuned gains on the tuning and held-out draws."""
    n = len(tune.draws)
    rows = []
    for item in results["summary"]:
        law, trials = item["law"], item["trials"]
        row: dict[str, Any] = {"law": law.spec.label, "controller": law.spec.name, "tuned gains": " ".join(law.names)}
        row["trials"] = len(trials)
        row["feasible"] = sum(t.user_attrs.get("not_ok", 0) == 0 for t in trials)
        row["best trial"] = trials.index(item["best"])  # its place in the budget (interrupted trials not counted)
        for which in ("matched", "tuned"):
            outcomes = item[f"{which}_outcomes"]
            for part, chunk in (("tune", outcomes[:n]), ("held-out", outcomes[n:])):
                if not chunk:
                    continue
                values = [objective_value(m, tune.objective) for _, m, _ in chunk]
                row[f"{which} {part}"] = aggregate_value(values, tune.aggregate) if all(map(math.isfinite, values)) else math.inf
                row[f"{which} {part} status"] = _status_summary([s for s, _, _ in chunk])
        row["multipliers"] = " ".join(f"{k}×{v:.3g}" for k, v in item["multipliers"].items())
        box = item["box"]
        ranges = box.describe(trials, (tune.low, tune.high))
        row["range"] = "; ".join(f"{k} {v}" for k, v in ranges.items())
        row["stopped"] = box.stopped
        rows.append(row)
    return rows


def summary_markdown(tune: Tune, rows: list[dict[str, Any]]) -> str:
    keys = [k for k in rows[0] if k != "controller"]
    lines = ["| " + " | ".join(keys) + " |", "|" + "---|" * len(keys)]
    for row in rows:
        lines.append(
            "| " + " | ".join(f"{row[k]:.3g}" if isinstance(row[k], float) else str(row.get(k, "")) for k in keys) + " |"
        )
    note = (
        f"\nObjective: {OBJECTIVES[tune.objective]}, {AGGREGATES[tune.aggregate]} ('tune': the {len(tune.draws)} draw(s) tuned on,"
        f" 'held-out': the {len(tune.held_out)} other(s), {AGGREGATES[tune.aggregate].replace('tuning', 'held-out')}); 'matched':"
        " the matched gains as nsmc run gives them (trial 0, the box's centre, unless an effort limit scaled the poles),"
        " 'tuned': the best trial's (feasible trials first). Status: every"
        f" draw ok, else the draws that are not. {tune.trials} trials per law, seed {tune.seed}, multipliers ×{tune.low:g} to"
        f" ×{tune.high:g} (log scale) on the matched gains at unscaled poles; where the best sat at a bound its range"
        f" widened (at most {tune.widenings} times, half the budget more each: 'range', 'stopped').\n"
    )
    return "\n".join(lines) + "\n" + note


def _csv(rows: Sequence[Mapping[str, Any]]) -> str:
    import csv
    import io

    header: dict[str, None] = {}
    for row in rows:
        header.update(dict.fromkeys(row))
    buffer = io.StringIO()
    writer = csv.writer(buffer)
    writer.writerow(list(header))
    for row in rows:
        writer.writerow([repr(row[k]) if isinstance(row.get(k), float) else row.get(k, "") for k in header])
    return buffer.getvalue()


def trial_rows(results: dict[str, Any]) -> list[dict[str, Any]]:
    rows = []
    for item in results["summary"]:
        for k, trial in enumerate(item["trials"]):
            row: dict[str, Any] = {"law": item["law"].spec.label, "trial": k, "value": float(trial.value)}
            row["feasible"] = int(trial.user_attrs.get("not_ok", 0) == 0)
            row["statuses"] = " ".join(trial.user_attrs.get("statuses", []))
            row.update({f"x {k}": float(v) for k, v in trial.params.items()})
            rows.append(row)
    return rows


def runs_markdown(tune: Tune, results: dict[str, Any]) -> str:
    """The metrics table (nsmc.results.table's columns) of the tuned gains on every draw."""
    from nsmc.results import table

    @dataclasses.dataclass
    class _Row:  # what table.rows reads of a run
        label: str
        metrics: dict
        error: str | None

    runs = []
    for item in results["summary"]:
        for draw, (_, metrics, error) in zip(tune.draws + tune.held_out, item["tuned_outcomes"]):
            if metrics is not None:
                runs.append(_Row(f"{case_label(draw)}: {item['law'].spec.label}", metrics, error))
    return table.markdown(runs)


def convergence_figure(results: dict[str, Any], tune: Tune, path: Path) -> Path:
    """Best feasible objective so far against the trial number, one line per law."""
    from nsmc.results.plots import subplots

    fig, ax = subplots(figsize=(7, 4))
    for item in results["summary"]:
        best, xs, ys = math.inf, [], []
        for i, trial in enumerate(item["trials"]):
            if trial.user_attrs.get("not_ok", 0) == 0:
                best = min(best, trial.value)
            if math.isfinite(best):
                xs.append(i)
                ys.append(best)
        ax.step(xs, ys, where="post", label=item["law"].spec.label)
    ax.set_yscale("log")
    ax.set(xlabel="trial", ylabel=f"best feasible {tune.objective}", title=f"nsmc tune {tune.path.stem}: convergence")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3, which="both")
    fig.tight_layout()
    fig.savefig(path, dpi=110, format="png")
    return path


def _writer(text: str) -> Callable[[Path], int]:
    return lambda tmp: tmp.write_text(text, encoding="utf-8")


def write_outputs(tune: Tune, results: dict[str, Any], folder: Path, plots: bool = True, resumed: bool = False) -> list[Path]:
    """tuned.toml, tune.md/.csv, runs.md, trials.csv, convergence.png, meta.json (each written atomically)."""
    from nsmc import __version__
    from nsmc.results.output import write_file

    folder = Path(folder)
    rows = summary_rows(tune, results)
    texts = {
        TUNED_FILE: tuned_toml(tune, results),
        "tune.md": summary_markdown(tune, rows),
        "tune.csv": _csv(rows),
        "runs.md": runs_markdown(tune, results),
        "trials.csv": _csv(trial_rows(results)),
    }
    meta = {
        "file": str(tune.path),
        "objective": tune.objective,
        "objective_text": OBJECTIVES[tune.objective],
        "aggregate": tune.aggregate,
        "constraint": "status ok on every tuning draw (not diverged, saturated or chattering)",
        "penalty": PENALTY,
        "trials_per_law": tune.trials,
        "seed": tune.seed,
        "multiplier_range": [tune.low, tune.high],  # the first box; each law's final one under "laws"
        "widenings": tune.widenings,
        "sampler": {
            "name": "TPESampler",
            "multivariate": True,
            "n_startup_trials": min(STARTUP_TRIALS, max(1, tune.trials // 3)),
        },
        "draws": [d.label for d in tune.draws],
        "held_out": [d.label for d in tune.held_out],
        "laws": {
            row["law"]: {
                "trials": row["trials"],
                "feasible": row["feasible"],
                "best_trial": row["best trial"],
                "tuned": row["tuned gains"],
                "ranges": {k: list(v) for k, v in item["box"].ranges.items()},
                "widenings": item["box"].widened,
                "stopped": item["box"].stopped,
            }
            for row, item in zip(rows, results["summary"])
        },
        "wall_s": results["wall_s"],  # this invocation: its trials and the final evaluation
        "tuning_wall_s": results["tuning_wall_s"],
        "cpu_s": results["cpu_s"],
        "trials_wall_s": sum(trials_time(item["trials"]) for item in results["summary"]),  # every invocation's trials
        "trials_cpu_s": sum(trials_time(item["trials"], "cpu_s") for item in results["summary"]),
        "resumed": resumed,
        "optuna": results["optuna"],
        "nsmc": __version__,
    }
    texts["meta.json"] = json.dumps(meta, indent=2) + "\n"
    written = [write_file(folder / name, _writer(text)) for name, text in texts.items()]
    if plots:
        try:
            written.append(write_file(folder / "convergence.png", lambda tmp: convergence_figure(results, tune, tmp)))
        except Exception as exc:  # a figure that fails is a warning, never the tune's loss
            print(f"nsmc: warning: convergence figure not written ({type(exc).__name__}: {exc})", file=sys.stderr)
    return written
