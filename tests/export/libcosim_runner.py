"""Run an SSP archive in libcosim (libcosimpy) and dump every output after every step.

Usage: ``python libcosim_runner.py FILE.ssp STEPS OUT.json``. Run it in a subprocess: the
pythonfmu FMUs load into this interpreter, and libcosim owns the process while it runs.

The execution is created from the SSP alone (``CosimExecution.from_ssp_file``): the step
comes from the SSD's ``osp:FixedStepAlgorithm`` annotation, i.e. libcosim's
``fixed_step_algorithm`` (a Jacobi master). Instance indices come in hash order, so every
slave is looked up by name. A last-value observer is read after each ``step()``: sample
``n`` (n = 1..STEPS) holds the outputs each FMU reported after its ``doStep`` from
``t_{n-1}`` to ``t_n``. If step ``n`` fails (an FMU returns discard or worse), the dump
stops there and says ``failed_step = n``.
"""

from __future__ import annotations

import json
import os
import sys

from libcosimpy.CosimEnums import CosimVariableCausality, CosimVariableType
from libcosimpy.CosimExecution import CosimExecution
from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
from libcosimpy.CosimObserver import CosimObserver


def main(ssp: str, steps: int, out: str) -> int:
    log_output_level(CosimLogLevel.WARNING)
    execution = CosimExecution.from_ssp_file(ssp)
    observer = CosimObserver.create_last_value()
    if not execution.add_observer(observer):
        raise RuntimeError("cannot add the observer")
    slaves = {}
    for info in execution.slave_infos():
        name = info.name.decode()
        index = execution.slave_index_from_instance_name(name)
        reals, integers = [], []
        for var in execution.slave_variables(index):
            if CosimVariableCausality(var.causality) != CosimVariableCausality.OUTPUT:
                continue
            kind = CosimVariableType(var.type)
            if kind == CosimVariableType.REAL:
                reals.append((var.name.decode(), var.reference))
            elif kind == CosimVariableType.INTEGER:
                integers.append((var.name.decode(), var.reference))
        slaves[name] = {"index": index, "reals": reals, "integers": integers,
                        "names": [n for n, _ in reals] + [n for n, _ in integers], "samples": []}
    times = []
    failed_step = None
    for n in range(1, steps + 1):
        if not execution.step():  # an FMU refused the step (or libcosim failed)
            failed_step = n
            break
        times.append(int(execution.status().current_time))
        for slave in slaves.values():
            values = []
            if slave["reals"]:
                values += observer.last_real_values(slave["index"], [r for _, r in slave["reals"]])
            if slave["integers"]:
                values += observer.last_integer_values(slave["index"], [r for _, r in slave["integers"]])
            slave["samples"].append([float(v) for v in values])
    result = {"times_ns": times, "failed_step": failed_step, "slaves": {n: {"index": s["index"], "names": s["names"],
                                                  "samples": s["samples"]} for n, s in slaves.items()}}
    with open(out, "w") as f:
        json.dump(result, f)
    return 0


if __name__ == "__main__":
    code = main(sys.argv[1], int(sys.argv[2]), sys.argv[3])
    sys.stdout.flush()
    sys.stderr.flush()
    # without the interpreter's teardown, as the application ends (robot_cosim.cli.run_and_exit):
    # pythonfmu 0.7's teardown can abort on a heap it left inconsistent, after the dump is written
    os._exit(code)
