"""warm_once: the realization's kernels loaded before the first chunk, once per process."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[3]

# A fresh process: which kernel signatures are loaded before, after warm_once, and after a
# takeover of its own (a path beside a wall above a table, as the runtime tests use).
CHILD = """
import dataclasses, json, sys
from numba.core.registry import CPUDispatcher
from pipeline.runtime.realization import realize as R
from pipeline.runtime.realization.warm import warm_once, _warmed
from pipeline.runtime.settings import runtime_settings
from tests.runtime import support as S

def loaded():
    return sorted(
        f"{name}.{key}:{len(v.signatures)}"
        for name, mod in list(sys.modules.items()) if name.startswith("pipeline")
        for key, v in vars(mod).items() if isinstance(v, CPUDispatcher) and v.signatures
    )

rt = runtime_settings(S.runtime_config())
opt, check = rt.limits(None)
before = loaded()
first = warm_once(rt.config, opt, check)
after = loaded()
again = warm_once(rt.config, opt, check)
path = S.make_path()
wall, table = S.wall_beside(path, 0.05), S.table_below(path, -0.01)
lim = dataclasses.replace(S.limits(wall), envelope=table)
head = S.state_on(path, 0.55, rate=0.9)
R.ProgressProblem(path, head, 0.55, 0.8, 0.25, lim, rt.config.realize).solve()
got = {"before": before, "after": after, "used": loaded(), "first": first, "again": again}
print(json.dumps(got))
"""


def test_warm_once_loads_every_kernel_a_takeover_uses_once_per_process():
    out = subprocess.run(
        [sys.executable, "-c", CHILD], cwd=REPO, check=True, capture_output=True, text=True
    )
    got = json.loads(out.stdout.strip().splitlines()[-1])
    assert got["before"] == []  # nothing compiled is loaded by importing the runtime
    assert any("_tracking_jit.progress_eval" in k for k in got["after"])
    assert any("_fused_jit.forward" in k for k in got["after"])
    assert got["used"] == got["after"]  # the later realization loaded nothing new
    assert got["first"] > 0 and got["again"] == got["first"]  # the second call did nothing
