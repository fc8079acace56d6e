"""One BLAS thread in a run child: through the fork server (the environment, set before numpy
loads) and in a process that loaded numpy first (the libraries' own calls). Each check runs in a
fresh interpreter without the test session's thread variables."""

import json
import os
import subprocess
import sys

from seasnake.server.child_threads import THREAD_ENV

FORKSERVER = """
import json, multiprocessing as mp
from seasnake.server.worker import _context

def report(q):
    import os
    from seasnake.server.child_threads import blas_threads
    q.put({"blas": blas_threads(), "env": os.environ.get("OPENBLAS_NUM_THREADS")})

if __name__ == "__main__":
    import numpy
    from seasnake.server.child_threads import blas_threads as parent_threads
    ctx = _context("forkserver")
    q = ctx.Queue()
    p = ctx.Process(target=report, args=(q,))
    p.start()
    got = q.get(timeout=120)
    p.join()
    got["parent"] = parent_threads()
    print(json.dumps(got))
"""

LOADED_FIRST = """
import json, numpy
from seasnake.server.child_threads import blas_threads, pin_threads
before = blas_threads()
print(json.dumps({"before": before, "after": pin_threads()}))
"""


def python(code: str | None, cwd, script: str | None = None) -> dict:
    env = {k: v for k, v in os.environ.items() if k not in THREAD_ENV}
    args = [script] if script is not None else ["-c", code]
    res = subprocess.run([sys.executable, *args], capture_output=True, text=True, env=env, cwd=cwd, timeout=300)
    assert res.returncode == 0, res.stderr
    return json.loads(res.stdout.strip().splitlines()[-1])


def test_a_forkserver_child_has_one_blas_thread(tmp_path):
    (tmp_path / "probe.py").write_text(FORKSERVER)
    got = python(None, tmp_path, script="probe.py")
    assert got["blas"] and set(got["blas"].values()) == {1}
    assert got["env"] == "1"
    if (os.cpu_count() or 1) > 1:  # the parent keeps its pool: only the children are pinned
        assert max(got["parent"].values()) > 1


def test_pin_threads_sets_the_pools_of_libraries_already_loaded(tmp_path):
    got = python(LOADED_FIRST, tmp_path)
    assert got["before"] and set(got["after"].values()) == {1}
    if (os.cpu_count() or 1) > 1:
        assert max(got["before"].values()) > 1
