"""A small Monte-Carlo campaign: 4 perturbed 2 s runs per controller on a local Dask cluster.

    python examples/campaign.py [--out DIR]

Campaigns are a command of their own: ``robot_cosim.cli.main`` runs any command of
``python -m orchestrator`` from Python and returns its exit code; the campaign's results are
files (campaign.csv, summary.json, the figures), read back here.
"""

import json

from _common import arguments

from robot_cosim import cli


def main() -> None:
    """Run the example."""
    args = arguments(__doc__.splitlines()[0], "campaign")
    command = ["sweep", "--samples", "4", "--stop-time", "2", "--workers", "2", "--controller", "rmpct,ctc",
               "--out", str(args.out), "--fmu-kind", args.fmu_kind]
    if args.fmu_dir:
        command += ["--fmu-dir", args.fmu_dir]
    code = cli.main(command)
    if code:
        raise SystemExit(code)
    summary = json.loads((args.out / "summary.json").read_text())
    print("controllers:", ", ".join(summary["controllers"]))


if __name__ == "__main__":  # Dask's worker processes import this file again
    main()
