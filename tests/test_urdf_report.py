"""nsmc check's second reading of a URDF by yourdfpy: looks per link, and its validator's complaints."""

from __future__ import annotations

from pathlib import Path

from nsmc.robots.robot import URDF_DIR, load_robot
from nsmc.robots.urdf_report import urdf_report


def test_the_shipped_arm_s_shapes_and_materials_are_listed():
    lines, warnings = urdf_report(URDF_DIR / "planar2.urdf")
    assert warnings == []
    by_link = dict(line.split(": ", 1) for line in lines)
    assert set(by_link) == {"base", "link1", "link2", "tool"}
    assert by_link["link1"].startswith("box size 0.5 0.05 0.05, material 'link1_orange' rgba 0.95 0.45 0.1 1")
    # the tool names a material defined at the top of the file: its colour is looked up
    assert by_link["tool"] == "sphere radius 0.025, material 'link2_blue' rgba 0.15 0.45 0.9 1"


def test_mesh_files_are_listed_with_their_scale():
    lines, warnings = urdf_report(load_robot("ur5").urdf_path)
    assert warnings == []
    assert any(line.startswith("wrist_3_link: mesh package://") and line.endswith("wrist3.dae, no material") for line in lines)


def test_yourdfpy_complaints_become_one_line_warnings(tmp_path: Path):
    # A revolute limit without lower/upper is legal URDF (both default to 0); yourdfpy's
    # validator rejects it, which must come back as warnings naming the file, not as an exception.
    path = tmp_path / "no_range.urdf"
    path.write_text(
        (URDF_DIR / "planar2.urdf").read_text().replace('lower="-6.2832" upper="6.2832" effort="100"', 'effort="100"')
    )
    _, warnings = urdf_report(path)
    assert warnings and all(w.startswith(f"{path}: yourdfpy: ") and "\n" not in w for w in warnings)
    assert any("'upper'" in w for w in warnings)


def test_a_file_yourdfpy_cannot_read_is_a_warning(tmp_path: Path):
    path = tmp_path / "broken.urdf"
    path.write_text("<robot name='x'><link name='a'/><joint name='j' type='revolute'>")
    lines, warnings = urdf_report(path)
    assert lines == [] and len(warnings) == 1 and "could not load the file" in warnings[0]
