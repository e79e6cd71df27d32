"""Controllers by name: entry points, and laws registered at run time (register_controller)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

import nsmc
from nsmc.control import registry
from nsmc.errors import BadParameter, UnknownController


@dataclasses.dataclass(frozen=True)
class HoldParams:
    kp: tuple[float, ...] | float = nsmc.gain(50.0)
    kd: tuple[float, ...] | float = nsmc.gain(10.0)


class NotebookPD(nsmc.Controller):
    """PD on the joint errors, defined here as a user would in a notebook."""

    name = "notebook_pd"
    Params = HoldParams

    def _reset(self, robot, t0, q0, v0, ref0) -> None:
        pass

    def compute(self, t, q, v, ref) -> np.ndarray:
        return self.gains["kp"] * (ref.q - q) + self.gains["kd"] * (ref.v - v)


@pytest.fixture
def registered():
    before = dict(registry._REGISTERED)
    yield nsmc.register_controller(NotebookPD)
    registry._REGISTERED.clear()
    registry._REGISTERED.update(before)


EXPERIMENT = """
name = "notebook"
[robot]
name = "planar2"
[reference]
preset = "paper"
posture = [-0.5, 1.5]
[simulation]
duration = 0.5
[[controllers]]
name = "notebook_pd"
label = "my PD"
kp = [400, 100]
kd = [40, 10]
[[controllers]]
name = "computed_torque"
"""


def test_a_law_registered_at_run_time_runs_from_an_experiment_document(registered, tmp_path: Path):
    path = tmp_path / "notebook.toml"
    path.write_text(EXPERIMENT)
    runs = nsmc.run_experiment(nsmc.load_experiment(path))
    assert [r.label for r in runs] == ["my PD", "computed_torque"] and all(r.error is None for r in runs)
    assert runs[0].result.meta["controller"] == {"name": "notebook_pd", "kp": [400.0, 100.0], "kd": [40.0, 10.0]}
    assert runs[0].metrics["rms_joint_error"][0] < 0.05  # it tracks: a real law, run by name
    folder = nsmc.write_results(tmp_path / "out", runs, nsmc.load_experiment(path), plots=False, html=False)
    assert (folder / "my_PD" / "meta.json").is_file()


def test_registered_names_join_the_list_and_make_controller(registered):
    assert "notebook_pd" in nsmc.controller_names()
    assert isinstance(nsmc.make_controller("notebook_pd", kp=1.0), NotebookPD)
    assert nsmc.register_controller(NotebookPD) is NotebookPD  # the same class again: harmless


def test_a_taken_name_or_a_non_law_is_refused(registered):
    class Other(NotebookPD):
        pass

    with pytest.raises(BadParameter, match="'notebook_pd' is taken by .*NotebookPD; pass name="):
        nsmc.register_controller(Other)
    with pytest.raises(BadParameter, match="'computed_torque' is taken by nsmc.controllers.computed_torque"):
        nsmc.register_controller(Other, name="computed_torque")
    with pytest.raises(BadParameter, match="needs a Controller subclass"):
        nsmc.register_controller(dict)  # type: ignore[arg-type]
    assert nsmc.register_controller(Other, name="other_pd") is Other
    assert registry.controller_class("other_pd") is Other


def test_an_unregistered_name_lists_the_known_ones():
    with pytest.raises(UnknownController, match="unknown controller 'notebook_pdd'.*registered: computed_torque"):
        registry.controller_class("notebook_pdd")


def test_the_shipped_laws_are_installed_inside_nsmc():
    cls = registry.controller_class("neuro_sliding_mode")
    assert cls.__module__ == "nsmc.controllers.neuro_sliding_mode"


@pytest.mark.parametrize("value", [float("nan"), float("inf"), float("-inf")])
def test_a_law_parameter_that_is_not_finite_is_refused_naming_it(value):
    with pytest.raises(BadParameter, match=r"controller 'neuro_sliding_mode': parameter 'leakage' must be finite"):
        nsmc.make_controller("neuro_sliding_mode", leakage=value)
