"""Circle references kept on disk (nsmc.sim.reference_cache): a cached circle is the very arrays a fresh
solve gives, any change to what the circle depends on misses the cache, and a damaged or
unwritable cache only costs a fresh solve."""

from __future__ import annotations

import numpy as np
import pytest

import nsmc
from nsmc.errors import BadReference
from nsmc.sim import reference
from nsmc.sim import reference_cache as cache
from nsmc.sim.reference import PAPER_CIRCLE as PAPER

#: the paper's circle with experiments/paper_theorem1.toml's IK seed (q = 0 is singular)
PAPER_CIRCLE = {**PAPER, "posture": [-0.5, 1.5]}


@pytest.fixture
def folder(tmp_path, monkeypatch):
    monkeypatch.setenv("NSMC_CACHE_DIR", str(tmp_path / "cache"))
    return tmp_path / "cache" / "references"


@pytest.fixture(scope="module")
def planar2():
    return nsmc.load_robot("planar2")


def _no_ik(monkeypatch):
    def refuse(*args, **kwargs):
        raise AssertionError("solved the IK again instead of reading the cache")

    monkeypatch.setattr(reference, "solve_ik", refuse)


def test_a_cached_circle_is_the_fresh_one_exactly(folder, planar2, monkeypatch):
    fresh = cache.cached_circle(planar2, 1.0, 1e-3, **PAPER_CIRCLE)
    assert len(list(folder.glob("*.npz"))) == 1
    _no_ik(monkeypatch)
    again = cache.cached_circle(planar2, 1.0, 1e-3, **PAPER_CIRCLE)
    for field in ("t", "q", "v", "a", "p"):
        np.testing.assert_array_equal(getattr(again, field), getattr(fresh, field))
    assert again.kind == "circle"


def test_a_different_circle_grid_or_robot_is_solved_afresh(folder, planar2):
    base = cache.circle_key(planar2, 1.0, 1e-3, dict(PAPER_CIRCLE))
    others = [
        cache.circle_key(planar2, 1.0, 1e-3, {**PAPER_CIRCLE, "radius": 0.11}),
        cache.circle_key(planar2, 1.0, 5e-4, dict(PAPER_CIRCLE)),
        cache.circle_key(planar2, 2.0, 1e-3, dict(PAPER_CIRCLE)),
        cache.circle_key(planar2, 1.0, 1e-3, {**PAPER_CIRCLE, "posture": [-0.4, 1.4]}),
        cache.circle_key(nsmc.load_robot("planar2_vertical"), 1.0, 1e-3, dict(PAPER_CIRCLE)),
    ]
    assert len({base, *others}) == 1 + len(others)
    assert cache.circle_key(planar2, 1.0, 1e-3, dict(PAPER_CIRCLE)) == base  # and the key is stable


def test_a_damaged_cache_file_is_solved_again_and_rewritten(folder, planar2):
    fresh = cache.cached_circle(planar2, 0.5, 1e-3, **PAPER_CIRCLE)
    (path,) = folder.glob("*.npz")
    path.write_bytes(b"not an npz file")
    again = cache.cached_circle(planar2, 0.5, 1e-3, **PAPER_CIRCLE)
    np.testing.assert_array_equal(again.q, fresh.q)
    with np.load(path) as stored:  # rewritten whole
        np.testing.assert_array_equal(stored["a"], fresh.a)


def test_an_unwritable_cache_is_no_error(tmp_path, monkeypatch, planar2):
    blocker = tmp_path / "a file, not a folder"
    blocker.write_text("")
    monkeypatch.setenv("NSMC_CACHE_DIR", str(blocker))
    ref = cache.cached_circle(planar2, 0.2, 1e-3, **PAPER_CIRCLE)
    assert ref.q.shape == (201, 2)


def test_only_the_newest_are_kept(folder, planar2, monkeypatch):
    monkeypatch.setattr(cache, "KEEP", 2)
    for radius in (0.05, 0.06, 0.07):
        cache.cached_circle(planar2, 0.1, 1e-3, **{**PAPER_CIRCLE, "radius": radius})
    assert len(list(folder.glob("*.npz"))) == 2
    assert not list(folder.glob("*.tmp"))
    _no_ik(monkeypatch)  # the newest survived
    cache.cached_circle(planar2, 0.1, 1e-3, **{**PAPER_CIRCLE, "radius": 0.07})


def test_an_ik_failure_is_not_cached(folder, planar2):
    far = {**PAPER_CIRCLE, "centre": (5.0, 0.0, 0.0)}
    for _ in range(2):
        with pytest.raises(BadReference):
            cache.cached_circle(planar2, 0.1, 1e-3, **far)
    assert not list(folder.glob("*"))
