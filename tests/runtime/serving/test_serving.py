"""What a server serves (``pipeline.runtime.serving.serving``): a verified bundle's policy, really
served on a free port with its metadata read by the client, and a checkpoint folder's."""

from __future__ import annotations

import pytest

from pipeline.runtime.bundle.core import load_bundle
from pipeline.runtime.serving.serving import bundle_metadata, checkpoint_inference, make_server
from tests.policy.compact_support import single_thread  # noqa: F401 (a fixture)
from tests.runtime.bundle_support import (  # noqa: F401 (fixtures)
    RUNTIME,
    built_fixture,
    inputs_fixture,
)

pytestmark = pytest.mark.usefixtures("single_thread")


def test_the_bundle_is_really_served_and_its_metadata_reaches_a_client(built):
    from pipeline.runtime.serving.client import PolicyClient

    with load_bundle(built.tar) as bundle:
        server = make_server(bundle, port=0, seed=1).start()
        try:
            with PolicyClient("127.0.0.1", server.port, timeout=30) as client:
                meta = client.get_server_metadata()
        finally:
            server.stop()
    assert meta["policy_type"] == "compact" and meta["image_size"] == [64, 64]
    assert meta["bundle"]["runtime"] == RUNTIME
    with load_bundle(built.dir) as bundle:
        assert meta["bundle"]["manifest_sha256"] == bundle_metadata(bundle)["manifest_sha256"]


def test_a_checkpoint_folder_must_be_one_and_only_one(tmp_path):
    with pytest.raises(ValueError, match="not a policy checkpoint folder"):
        checkpoint_inference(tmp_path)
    with pytest.raises(ValueError, match="exactly one of a checkpoint folder"):
        checkpoint_inference()
    with pytest.raises(ValueError, match="exactly one of a checkpoint folder"):
        checkpoint_inference(tmp_path, lerobot_policy=tmp_path)
