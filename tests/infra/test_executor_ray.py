"""The Ray backend: a local instance, then the sharded stages on a real two-node cluster.

The cluster tests are slow (a cluster and four stages).  The cluster is started with
Ray's own commands, ``ray start --head`` and ``ray start --address``, each node with one
CPU, so the stages' tasks must spread over both.  A copy of the session's smoke
repository points ``executor`` at it (``executor=ray executor.ray_address=auto``,
``$RAY_ADDRESS`` naming the head) and ``dvc repro --force`` runs the sharded stages again
there; what DVC records of their outputs must equal the process pool's (a second copy,
``executor=process``, runs them again in a local pool of two workers) and the smoke
repository's own (its preset runs them in process).  Then a node is killed in the middle
of the plan stage.
"""

from __future__ import annotations

import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from pipeline import constants as C
from pipeline.config import load_config
from pipeline.infra.executor import Task, make_executor
from pipeline.infra.executor_ray import forwarded_env
from tests import smoke_dag
from tests.infra.test_executor import TASKS, check_outcomes, square_or_fail

RAY = Path(sys.executable).with_name("ray")
SHARDED = ("plan", "render", "aggregate", "evaluate")


def where_and_what(_: int) -> tuple[str, str | None]:
    """A task's working folder and its BLAS kernel variable."""
    return os.getcwd(), os.environ.get("OPENBLAS_CORETYPE")


def test_only_the_variables_that_decide_the_bytes_travel_and_only_where_set():
    env = {"OPENBLAS_CORETYPE": "Haswell", "MUJOCO_GL": "egl", "HOME": "/root"}
    assert forwarded_env(env) == {"OPENBLAS_CORETYPE": "Haswell", "MUJOCO_GL": "egl"}


def test_a_local_instance_started_and_shut_down_by_the_executor(tmp_path, monkeypatch):
    ray = pytest.importorskip("ray")
    cfg = load_config(["executor=ray", "executor.task_timeout_s=1"]).executor
    assert not ray.is_initialized()
    with make_executor(cfg) as ex:
        assert ray.is_initialized() and ray.cluster_resources()["CPU"] == 2
        check_outcomes(ex.map(square_or_fail, TASKS))
        monkeypatch.chdir(tmp_path)  # after the workers started elsewhere
        where = ex.run(where_and_what, [Task("a", (0,)), Task("b", (1,))])
        assert where == [(str(tmp_path), os.environ.get("OPENBLAS_CORETYPE"))] * 2
        assert sum(ex.nodes.values()) == len(TASKS) + 2 and len(ex.nodes) == 1
    assert not ray.is_initialized()


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Cluster:
    """A head and worker nodes, each a ``ray start --block`` in its own process group."""

    def __init__(self, tmp: Path):
        self.tmp = tmp
        self.address = f"127.0.0.1:{_free_port()}"
        self.nodes: list[subprocess.Popen] = []
        self.killed: list[subprocess.Popen] = []

    def env(self) -> dict[str, str]:
        return {**smoke_dag.env(), "RAY_USAGE_STATS_ENABLED": "0", "RAY_ADDRESS": self.address}

    def start(self, *args: str) -> subprocess.Popen:
        cmd = [str(RAY), "start", "--block", "--num-cpus=1", *args]
        with (self.tmp / f"node{len(self.nodes)}.log").open("w") as log:
            node = subprocess.Popen(
                cmd, env=self.env(), stdout=log, stderr=subprocess.STDOUT, start_new_session=True
            )
        self.nodes.append(node)
        return node

    def alive(self) -> int:
        """Nodes the head reports alive (``ray status``), 0 while it cannot be reached."""
        p = subprocess.run(
            [str(RAY), "status", f"--address={self.address}"],
            env=self.env(),
            capture_output=True,
            text=True,
        )
        if p.returncode != 0:
            return 0
        active = p.stdout.split("Active:", 1)[-1].split("Pending:", 1)[0]
        return len(re.findall(r"node_[0-9a-f]+", active))

    def wait_for(self, n: int, timeout: float = 120) -> None:
        end = time.monotonic() + timeout
        while self.alive() != n:
            assert time.monotonic() < end, f"the cluster did not reach {n} nodes"
            live = [p for p in self.nodes if p not in self.killed]
            assert all(p.poll() is None for p in live), "a ray node exited"
            time.sleep(1)

    def kill(self, node: subprocess.Popen) -> None:
        """SIGKILL the node's whole process group: its raylet and its workers die at once."""
        os.killpg(node.pid, signal.SIGKILL)
        node.wait()
        self.killed.append(node)

    def stop(self) -> None:
        """SIGTERM (``ray start --block`` stops its node and forgets the cluster), then
        SIGKILL what is left after 15 s."""
        for node in reversed(self.nodes):
            if node.poll() is None:
                os.killpg(node.pid, signal.SIGTERM)
        for node in self.nodes:
            try:
                node.wait(timeout=15)
            except subprocess.TimeoutExpired:
                os.killpg(node.pid, signal.SIGKILL)
                node.wait()


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    c = Cluster(tmp_path_factory.mktemp("ray"))
    c.start("--head", f"--port={c.address.rsplit(':', 1)[1]}", "--include-dashboard=false")
    c.wait_for(1)
    c.start(f"--address={c.address}")
    c.wait_for(2)
    yield c
    c.stop()


def _copy_with(smoke_repo, folder: Path, *overrides: str) -> Path:
    """A copy of the smoke repository whose params.yaml has ``overrides`` on smoke."""
    root = folder / "repo"
    shutil.copytree(smoke_repo.root, root, symlinks=True)
    cmd = (sys.executable, "-m", "pipeline.config", "--write-params", "preset=smoke")
    smoke_dag.sh(root, *cmd, *overrides)
    return root


@pytest.fixture(scope="module")
def ray_repo(smoke_repo, cluster, tmp_path_factory):
    """A copy of the smoke repository whose params send sharded work to the cluster."""
    overrides = ("executor=ray", "executor.ray_address=auto")
    return _copy_with(smoke_repo, tmp_path_factory.mktemp("ray_repo"), *overrides)


@pytest.fixture(scope="module")
def pool_repo(smoke_repo, tmp_path_factory):
    """A copy whose sharded stages ran again in a local pool of two worker processes."""
    overrides = ("executor=process", "executor.workers=2")
    root = _copy_with(smoke_repo, tmp_path_factory.mktemp("pool_repo"), *overrides)
    smoke_dag.dvc(root, "repro", "--force", "--single-item", *SHARDED)
    return root


def _outs(repo: Path, stages) -> dict[str, str]:
    lock = yaml.safe_load((repo / "dvc.lock").read_text())["stages"]
    return {
        o["path"]: o["md5"]
        for s in stages
        for o in lock[s].get("outs", [])
        if not o["path"].startswith("metrics/")
    }


def _repro(repo: Path, cluster: Cluster, *stages: str, **popen) -> subprocess.Popen:
    cmd = [str(smoke_dag.DVC), "repro", "--force", "--single-item", *stages]
    return subprocess.Popen(cmd, cwd=repo, env=cluster.env(), text=True, **popen)


@pytest.mark.slow
def test_the_sharded_stages_on_two_nodes_give_the_process_pools_bytes(
    smoke_repo, pool_repo, ray_repo, cluster
):
    p = _repro(ray_repo, cluster, *SHARDED, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    out, _ = p.communicate(timeout=900)
    assert p.returncode == 0, out[-4000:]
    used = [int(n) for n in re.findall(r"ray: \d+ tasks ran on (\d+) nodes", out)]
    assert len(used) >= len(SHARDED) and max(used) == 2, out[-4000:]
    assert _outs(ray_repo, SHARDED) == _outs(pool_repo, SHARDED)
    assert _outs(pool_repo, SHARDED) == _outs(smoke_repo.root, SHARDED)  # and in process


@pytest.mark.slow
def test_a_node_killed_mid_stage_costs_a_retry_and_the_same_bytes(smoke_repo, ray_repo, cluster):
    rollouts = ray_repo / "data" / "rollouts"
    shutil.rmtree(rollouts)  # every episode planned afresh
    p = _repro(ray_repo, cluster, "plan", stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    end = time.monotonic() + 300
    while not list(rollouts.glob("*/*/shard.json")):
        assert p.poll() is None and time.monotonic() < end, "no shard finished"
        time.sleep(0.2)
    cluster.kill(cluster.nodes[1])
    finished = len(list(rollouts.glob("*/*/shard.json")))
    out, _ = p.communicate(timeout=900)
    assert p.returncode == 0, out[-4000:]
    assert finished < len(C.SKILLS)  # the kill came while episodes were still being planned
    cluster.wait_for(1)  # the head saw the node go
    assert _outs(ray_repo, ["plan"]) == _outs(smoke_repo.root, ["plan"])
