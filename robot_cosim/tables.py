"""A scenario's own trajectory: ``[components.<name>] table = "path.csv"``.

:func:`attach_reference_tables` reads every ``table`` key of a scenario's data (in the base
and in the variants), checks the table (:func:`fmus.runtime.reference_table.read_reference_table`:
columns, rows, finite values, increasing time; and every row inside the design's workspace),
checks that the component's FMU takes a table (it publishes ``table_rows``) and that no
sinusoid parameter is set beside it, and points the component at a copy of its FMU that
carries the table as the resource ``reference_table.csv``
(:func:`orchestrator.fmu_resources.with_resource_files`, one file per FMU and table content
in the build folder's ``tables/``). The copy is a whole FMU: an exported system carries the
table with it. Paths are relative to the scenario file.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from fmus.runtime.design_data import ControllerDesign
from fmus.runtime.reference import SinusoidalReference
from fmus.runtime.reference_table import REFERENCE_TABLE_RESOURCE, ReferenceTable, read_reference_table
from orchestrator.fmu_resources import with_resource_files
from orchestrator.scenario import model_description

from .errors import CommandError

__all__ = ["TABLE_KEY", "TABLES_DIR", "attach_reference_tables", "rows_outside_workspace", "table_of"]

#: The component key that names a table.
TABLE_KEY = "table"
#: The folder of the FMUs with a table, inside the build folder.
TABLES_DIR = "tables"
#: The sinusoid's parameters, which a table replaces.
SINUSOID_PARAMETERS = tuple(SinusoidalReference.__dataclass_fields__)
#: The output an FMU that takes a table publishes (its row count).
TABLE_OUTPUT = "table_rows"
#: The table file each FMU copy made by this process carries, by the copy's resolved path.
_SOURCES: dict[str, str] = {}


def table_of(fmu: str | Path) -> str | None:
    """The table file an FMU made by :func:`attach_reference_tables` carries (``None``: not one of them)."""
    return _SOURCES.get(str(Path(fmu).resolve()))


def rows_outside_workspace(table: ReferenceTable, design: ControllerDesign, tol: float = 1e-9
                           ) -> list[tuple[int, float, float, float]]:
    """The rows whose position lies outside the design's workspace X.

    Parameters
    ----------
    table : ReferenceTable
        The table.
    design : ControllerDesign
        Supplies X (its position rows; the speed rows with the table's velocities when it
        has them, else at rest).
    tol : float
        Tolerance on every row of X.

    Returns
    -------
    list of (int, float, float, float)
        ``(row, x, y, excess)``: the row (the file's line, as the table's other messages
        name rows; without line numbers the data row, 1 the first) and by how much it
        leaves X.
    """
    n = table.rows
    v = (table.vx, table.vy) if table.vx is not None else (np.zeros(n), np.zeros(n))
    z = np.column_stack([table.x, table.y, v[0], v[1]])
    hs = design.sets["X"]
    excess = np.max(z @ hs.H.T - hs.h, axis=1)
    rows = table.lines or tuple(range(1, n + 1))
    return [(rows[i], float(z[i, 0]), float(z[i, 1]), float(excess[i])) for i in np.flatnonzero(excess > tol)]


def _table_path(value: Any, where: str, base_dir: Path) -> Path:
    if not isinstance(value, str) or not value.strip():
        raise CommandError(f"{where}: '{TABLE_KEY}' must name a CSV file (columns t, x, y and optionally "
                           f"vx, vy, ax, ay), got {value!r}")
    path = Path(value)
    return path if path.is_absolute() else base_dir / path


def _fmu_path(value: Any, base_dir: Path, fmu_dir: Path) -> Path | None:
    if not isinstance(value, str):
        return None
    path = Path(value)
    if path.is_absolute():
        return path
    return fmu_dir / path


def attach_reference_tables(data: dict[str, Any], scenario_dir: Path, fmu_dir: Path,
                            design: ControllerDesign | None) -> dict[str, str]:
    """Replace every component's ``table`` key by an FMU that carries the table.

    Parameters
    ----------
    data : dict
        The scenario's TOML data, changed in place (its ``[simulation] fmu_dir`` already set).
    scenario_dir : Path
        The scenario file's folder (table paths are relative to it).
    fmu_dir : Path
        The build folder: the copies go into its ``tables/``.
    design : ControllerDesign or None
        Its workspace X holds every row (no check without a design).

    Returns
    -------
    dict of str to str
        ``"component"`` (or ``"variant/component"``) → the table file, for the run's settings.

    Raises
    ------
    CommandError, ReferenceTableError
        Naming the file, the row and the problem: an unreadable or malformed table, a row
        outside the workspace, an FMU that takes no table, or sinusoid parameters beside it.
    """
    simulation = data.get("simulation") if isinstance(data.get("simulation"), dict) else {}
    base = Path(simulation.get("fmu_dir") or fmu_dir)
    base = base if base.is_absolute() else scenario_dir / base
    tables: dict[str, str] = {}
    base_components = data.get("components") if isinstance(data.get("components"), dict) else {}
    groups = [(None, base_components)]
    for name, variant in (data.get("variants") or {}).items():
        if isinstance(variant, dict) and isinstance(variant.get("components"), dict):
            groups.append((name, variant["components"]))
    for variant, components in groups:
        for name, component in components.items():
            if not isinstance(component, dict) or TABLE_KEY not in component:
                continue
            where = f"component '{name}'" + (f" of variant '{variant}'" if variant else "")
            path = _table_path(component.pop(TABLE_KEY), where, scenario_dir)
            table = read_reference_table(path)
            if design is not None:
                outside = rows_outside_workspace(table, design)
                if outside:
                    row, x, y, excess = outside[0]
                    raise CommandError(f"reference table {path}: row {row}: the position ({x:.4g}, {y:.4g}) m "
                                       f"is outside the workspace X by {excess:.3g} ({len(outside)} row(s) "
                                       "outside); move the path inward")
            fmu_value = component.get("fmu", (base_components.get(name) or {}).get("fmu"))
            fmu = _fmu_path(fmu_value, scenario_dir, base)
            if fmu is None or not fmu.is_file():
                raise CommandError(f"{where}: FMU file not found: {fmu or fmu_value!r}")
            variables = {v.name for v in model_description(fmu).modelVariables}
            if TABLE_OUTPUT not in variables:
                raise CommandError(f"{where}: its FMU {fmu.name} takes no table (it has no output "
                                   f"'{TABLE_OUTPUT}'); '{TABLE_KEY}' needs the project's Reference FMU")
            parameters = {**((base_components.get(name) or {}).get("parameters") or {}),
                          **(component.get("parameters") or {})}
            clash = [k for k in parameters if k in SINUSOID_PARAMETERS]
            if clash:
                raise CommandError(f"{where}: a table replaces the sinusoid; drop its parameter(s) "
                                   f"{', '.join(clash)} (or the '{TABLE_KEY}' key)")
            copy = with_resource_files(fmu, {REFERENCE_TABLE_RESOURCE: path}, Path(fmu_dir) / TABLES_DIR)
            component["fmu"] = str(Path(copy).resolve())
            _SOURCES[component["fmu"]] = str(path)
            tables[f"{variant}/{name}" if variant else name] = str(path)
    return tables
