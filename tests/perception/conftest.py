"""Scenes of their own for the perception tests that move things about."""

from __future__ import annotations

import pytest

from tests.perception.scenes import Scene


@pytest.fixture
def fresh(tmp_path):
    """A scene of its own for a test that moves things."""
    scene = Scene("grasp_rect_block", 302, tmp_path)
    yield scene
    scene.renderer.close()


@pytest.fixture
def roomy(tmp_path):
    """A scene of its own with a large object (a storage box) to move about."""
    scene = Scene("store_block", 302, tmp_path)
    yield scene
    scene.renderer.close()
