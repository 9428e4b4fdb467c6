"""Every FMU can be loaded, run and freed many times in one process (as campaigns do).

The process then ends without the interpreter's teardown, as the application's do (docs/limits.md,
"Known limits": pythonfmu 0.7 can leave a heap that glibc rejects at teardown).
"""

import subprocess
import sys
import textwrap

from fmus.builder import FMU_SPECS

SCRIPT = textwrap.dedent("""
    import gc, sys, tempfile
    from pathlib import Path
    from orchestrator.fmu import FMUInstance
    fmu_dir = Path(sys.argv[1])
    for round_ in range(3):
        for model in sys.argv[2:]:
            with tempfile.TemporaryDirectory() as tmp:
                inst = FMUInstance(fmu_dir / f"{model}.fmu", model.lower(), Path(tmp) / "unzip")
                inst.setup_experiment(0.0)
                inst.enter_initialization_mode()
                inst.exit_initialization_mode()
                inst.close()
            gc.collect()
    print("loaded", 3 * (len(sys.argv) - 2), "instances", flush=True)
    # end as the application does (robot_cosim.cli.run_and_exit): pythonfmu 0.7's teardown of
    # the interpreter can abort on a heap it left inconsistent, after every instance is freed
    import os
    os._exit(0)
""")


def test_each_fmu_loads_three_times_in_one_process(project_fmus):
    models = [spec.model_name for spec in FMU_SPECS]
    proc = subprocess.run([sys.executable, "-X", "faulthandler", "-c", SCRIPT, str(project_fmus), *models],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert f"loaded {3 * len(models)} instances" in proc.stdout


def test_only_this_platforms_binaries_are_extracted(project_fmus, tmp_path):
    from fmpy import platform

    from tests.conftest import fmu_instance

    for model in ("Reference", "RmpcT"):
        with fmu_instance(project_fmus, model, tmp_path) as inst:
            assert sorted(p.name for p in (inst.unzipdir / "binaries").iterdir()) == [platform]
            assert (inst.unzipdir / "resources").is_dir()
