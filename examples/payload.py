"""A changed robot: a 2 kg payload at the TCP, redesigned from one design file.

    python examples/payload.py [--out DIR] [--fmu-dir DIR]

The design configuration ``payload.toml`` is the only input: ``design_config=`` runs the
offline design for it (its sets shrink: a heavier TCP leaves less acceleration for the same
torques), builds the FMUs for it in a folder of their own (``build/fmus-<hash>``), and the
plant, the estimator and the controllers take it from there. The first run pays for the
design and the build; later runs reuse them.
"""

from _common import HERE, arguments

import robot_cosim as rc
from orchestrator.scenario import model_description


def main() -> None:
    """Run the example."""
    args = arguments(__doc__.splitlines()[0], "payload", kind="python")  # its build: no C to compile
    study = rc.run(controllers=["rmpct", "ctc"], design_config=HERE / "payload.toml", fmu_dir=args.fmu_dir,
                   fmu_kind=args.fmu_kind, log=print)
    print(study.table())
    for line in study.warnings():
        print("warning:", line)
    design, plant = study.system.design, study.system.scenario.components["plant"].fmu
    m_c = next(v.start for v in model_description(plant).modelVariables if v.name == "m_c")
    box = ", ".join(f"{v:.3g}" for v in design.raw["info"]["U_inner_box"])
    print(f"design {design.config_sha256[:12]} ({design.config_source}): U's inner box {box} m/s2; "
          f"the plant FMU {plant} starts with m_c = {m_c} kg")
    print("report:", study.write(args.out / "results"))


if __name__ == "__main__":
    main()
