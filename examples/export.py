"""Take the system into another tool: export the FMUs and SSP archives, then run one archive back.

    python examples/export.py [--out DIR]

``export`` writes the FMUs (native by default: no Python needed in the importing tool),
``design.json`` and two SSP 1.0 archives per controller: ``<variant>.ssp``, Jacobi-ready for
any master, and ``<variant>-gauss-seidel.ssp`` for ours. ``run --ssp`` runs an archive with
the FMUs it carries, as another tool would.
"""

from _common import arguments

from robot_cosim import cli


def main() -> None:
    """Run the example."""
    args = arguments(__doc__.splitlines()[0], "export")
    common = ["--fmu-dir", args.fmu_dir] if args.fmu_dir else []
    for command in (["export", "--controller", "rmpct", "--out", str(args.out / "ssp"), *common],
                    ["run", "--ssp", str(args.out / "ssp" / "rmpct.ssp"), "--stop-time", "2",
                     "--out", str(args.out / "results")]):
        code = cli.main(command)
        if code:
            raise SystemExit(code)
    print("archives:", ", ".join(sorted(p.name for p in (args.out / "ssp").glob("*.ssp"))))


if __name__ == "__main__":
    main()
