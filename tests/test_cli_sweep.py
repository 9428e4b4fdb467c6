"""``python -m orchestrator sweep`` in a subprocess: what it leaves in the temporary folder."""

import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_a_local_cluster_leaves_no_scratch_space_in_the_temporary_folder(project_fmus, tmp_path):
    temporary = tmp_path / "tmp"  # the sweep's TMPDIR: Dask put its dask-scratch-space there, and left it
    temporary.mkdir()
    out = tmp_path / "campaign"
    proc = subprocess.run([sys.executable, "-m", "orchestrator", "sweep", "--samples", "1", "--workers", "1",
                           "--controller", "rmpct", "--stop-time", "0.1", "--out", str(out), "--fmu-dir",
                           str(project_fmus), "--no-build"], cwd=ROOT, capture_output=True, text=True,
                          timeout=600, env={**os.environ, "TMPDIR": str(temporary)})
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert (out / "campaign.csv").is_file()
    left = sorted(p.name for p in temporary.iterdir())
    assert "dask-scratch-space" not in left and not [n for n in left if n.startswith("orchestrator-cluster-")], left
    # the worker fork server removes its socket's folder when it ends, just after the command
    for _ in range(100):
        left = sorted(p.name for p in temporary.iterdir() if p.name.startswith(("pymp-", "rmpct-forkserver-")))
        if not left:
            break
        time.sleep(0.1)
    assert not left, left
