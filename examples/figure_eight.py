"""Your own trajectory: a figure of eight given as a CSV table of t, x, y, tracked by every controller.

    python examples/figure_eight.py [--out DIR]

``robot_cosim.scenario_from_table`` turns the table into a scenario (the paper's system with
the table as its reference; the Reference FMU interpolates it with continuous velocity and
acceleration), ``robot_cosim.run`` checks the table against each controller's design and
co-simulates them, and ``Study.write`` writes the report.
"""

from _common import HERE, arguments

import robot_cosim as rc


def main() -> None:
    """Run the example."""
    args = arguments(__doc__.splitlines()[0], "figure_eight")
    scenario = rc.scenario_from_table(HERE / "figure_eight.csv", args.out / "scenario")
    study = rc.run(scenario, controllers="all", fmu_dir=args.fmu_dir, fmu_kind=args.fmu_kind, log=print)
    print(study.table())
    for line in study.warnings():
        print("warning:", line)
    rmpct = study["rmpct"]
    print(f"RMPC-T: true-TCP MSE {rmpct.summary['mse']:.3e} m2, "
          f"largest |x - x_ref| {abs(rmpct['plant.x'] - rmpct['reference.x_ref_0']).max() * 1000:.2f} mm")
    print("report:", study.write(args.out / "results"))


if __name__ == "__main__":
    main()
