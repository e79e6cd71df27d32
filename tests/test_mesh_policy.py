"""The mesh rule: which folders a URDF's meshes (and the files they name) may be read from."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from nsmc.robots.mesh_policy import allowed_roots, check_mesh, collada_images, inside

STL = b"solid s\nendsolid s\n"


@pytest.fixture
def robot(tmp_path: Path) -> Path:
    (tmp_path / "robot" / "urdf").mkdir(parents=True)
    (tmp_path / "robot" / "meshes").mkdir()
    (tmp_path / "robot" / "meshes" / "a.stl").write_bytes(STL)
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "b.stl").write_bytes(STL)
    return tmp_path / "robot" / "urdf" / "arm.urdf"


def test_the_urdf_folder_and_its_parent_are_allowed(robot):
    assert allowed_roots(robot) == (robot.parent, robot.parent.parent)
    assert check_mesh("../meshes/a.stl", robot).path == robot.parent.parent / "meshes" / "a.stl"


def test_broad_folders_are_never_a_tree_of_the_urdf(tmp_path, monkeypatch):
    monkeypatch.setenv("HOME", str(tmp_path))
    assert allowed_roots(tmp_path / "arm.urdf") == ()  # ~/arm.urdf: neither ~ nor /home
    assert allowed_roots(tmp_path / "x" / "arm.urdf") == (tmp_path / "x",)  # ~/x/arm.urdf: x, not ~


def test_package_dirs_add_their_trees(robot, tmp_path):
    found = check_mesh("package://other/b.stl", robot, [tmp_path])
    assert found.path == tmp_path / "other" / "b.stl" and found.problem is None


@pytest.mark.parametrize(
    ("filename", "refused", "fragment"),
    [
        ("../../other/b.stl", True, "outside the folders a URDF may read"),
        ("ftp://host/b.stl", True, "is a URL"),
        ("../meshes/none.stl", False, "not found"),
        ("", False, "has no filename"),
        ("package://x/b.stl", False, "no package folder is declared"),
    ],
)
def test_what_is_refused_and_what_is_only_missing(robot, filename, refused, fragment):
    check = check_mesh(filename, robot)
    assert check.path is None and check.refused is refused and fragment in check.problem


def test_a_refused_mesh_names_the_package_dir_that_reads_it_unless_that_is_a_broad_folder(robot, tmp_path, monkeypatch):
    """dexmate-urdf's arms name their hands' meshes as ``../../hands/...``: the refusal names the
    folder both lie in, and with it declared the mesh is read; a file whose mesh lies beyond the
    home folder gets no such hint (declaring ~ would let it read all of it)."""
    check = check_mesh("../../other/b.stl", robot)
    assert check.refused and check.problem.endswith(f"(--package-dir {tmp_path} lets nsmc read there)")
    assert check_mesh("../../other/b.stl", robot, [tmp_path]).path == tmp_path / "other" / "b.stl"
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    home_robot = tmp_path / "home" / "me" / "urdf" / "arm.urdf"
    home_robot.parent.mkdir(parents=True)
    (tmp_path / "home" / ".ssh").mkdir()
    (tmp_path / "home" / ".ssh" / "id.stl").write_bytes(STL)
    check = check_mesh("../../.ssh/id.stl", home_robot)
    assert check.refused and check.problem.endswith("outside the folders a URDF may read")


def test_symlinks_are_resolved_before_the_check(robot, tmp_path):
    os.symlink(tmp_path / "other" / "b.stl", robot.parent.parent / "meshes" / "link.stl")
    assert check_mesh("../meshes/link.stl", robot).refused


def test_collada_images_are_listed_resolved(tmp_path):
    dae = tmp_path / "m.dae"
    dae.write_text(
        '<COLLADA xmlns="http://www.collada.org/2005/11/COLLADASchema"><library_images>'
        "<image><init_from>t.png</init_from></image><image><init_from><ref>../u.png</ref></init_from></image>"
        "</library_images><library_effects><effect><init_from>not-a-file-id</init_from></effect></library_effects></COLLADA>"
    )
    assert collada_images(dae) == [("t.png", tmp_path / "t.png"), ("../u.png", tmp_path.parent / "u.png")]


def test_inside_is_by_path_components(tmp_path):
    assert inside(tmp_path / "a" / "b", [tmp_path / "a"])
    assert not inside(tmp_path / "ab", [tmp_path / "a"])  # a prefix of the name is not a parent
