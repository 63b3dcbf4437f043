"""The mission executor's world, compiled once per module that asks for it."""

from __future__ import annotations

import pytest

from tests.scenegraph.mission.support import make_world


@pytest.fixture(scope="module")
def world(tmp_path_factory):
    return make_world(tmp_path_factory.mktemp("mission"))
