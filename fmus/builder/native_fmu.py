"""One native FMU: C sources of ``fmus/native/`` compiled into a self-contained FMI 2.0 FMU.

A native FMU needs no Python in the importing process: the shared FMI glue
(``fmi2_glue.c``), the block's model file and the robot model (``robot5r.c``) compiled
with the host's C compiler into ``binaries/<platform>/<Model>.so`` (with MinGW-w64 also into
``binaries/win64/<Model>.dll``: :mod:`.native_win64`); the MPCs also DAQP's C library
(:mod:`.daqp_source`) and, as the resource ``tube_mpc_qp.bin``, their condensed QP
(:mod:`.native_mpc_data`). Its interface is the pythonfmu slave's, read from an instance of
the slave class: :func:`variables_source` writes the value references, kinds, causalities
and start values into ``variables.h`` / ``variables.c``, and the model description comes
from the same writer (:func:`~.model_description.model_description_xml`) with the native
additions (no execution tool, ``SourceFiles``, Model Exchange for the plant) and the same
vendor annotation naming the embedded design (:mod:`.design_identity`). ``sources/`` in the
FMU holds everything needed to compile it elsewhere (fmpy's FMI 2.0 headers, DAQP's files in
``sources/daqp``, the runtime's data as C in ``runtime_data.h``: :mod:`.native_data`). The
build is skipped when a stamp records the same hash of all inputs (the C sources, the slave's
interface code, the compilers' commands and versions); the GUID derives from it.
"""

from __future__ import annotations

import contextlib
import hashlib
import importlib
import os
import platform
import re
import shutil
import subprocess
import tempfile
import uuid
import zipfile
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from .daqp_source import DAQP_CFLAGS, DAQP_SOURCES, cache_dir, extract_daqp
from .design_identity import resources_design_identity
from .model_description import NativeInterface, model_description_xml
from .native_data import write_generated_headers
from .native_win64 import win64_identity, write_win64_binary
from .pythonfmu_fmu import PROJECT_VERSION, check_slave_design, hash_files, hash_resources, python_files, stamp_matches
from .specs import BUILDER_DIR, RUNTIME_DIR, BuildError, FmuSpec

#: The C sources of every native FMU.
NATIVE_DIR = Path(__file__).resolve().parents[1] / "native"
COMMON_SOURCES = ("fmi2_glue.c", "fmi2_sequence.c", "fmi2_state.c", "fmi2_model_exchange.c", "robot5r.c",
                  "robot_plant.c", "glibc_baseline.c")  #: compiled into every native FMU besides its model file
COMMON_HEADERS = ("model.h", "robot5r.h", "robot_plant.h", "wall_clock.h")
FMI_HEADERS = ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h")
#: Warnings are errors; no floating-point contraction, so the C rounds as the Python does.
CFLAGS = ("-std=c11", "-D_POSIX_C_SOURCE=200809L", "-O2", "-fPIC", "-shared", "-fvisibility=hidden",
          "-ffp-contract=off", "-Wall", "-Wextra", "-Werror")
#: The flags DAQP's objects are compiled with besides DAQP's own (:data:`.daqp_source.DAQP_CFLAGS`).
DAQP_OBJECT_FLAGS = "-fPIC -fvisibility=hidden"


@dataclass(frozen=True)
class NativeModel:
    """How a block is built natively.

    Attributes
    ----------
    source : str
        The model file in :data:`NATIVE_DIR`.
    parts : tuple of str
        Further C files of the block in :data:`NATIVE_DIR`, each with its header of the same
        name (the estimator's monitor and fault injection).
    constants : callable, optional
        ``constants(slave)``: more ``#define`` lines for ``variables.h``, from the slave
        instance (what the block's C takes from ``design.json`` at build time).
    interface : NativeInterface
        Model Exchange states and dependencies (none: Co-Simulation only).
    data : callable, optional
        ``data(slave)``: resource files the builder writes for the block, ``{name: bytes}``
        (the MPCs' condensed QP).
    daqp : bool
        Whether DAQP's C library is compiled in (:mod:`.daqp_source`).
    """

    source: str
    interface: NativeInterface = field(default_factory=NativeInterface)
    parts: tuple[str, ...] = ()
    constants: Callable[[object], list[str]] | None = None
    data: Callable[[object], dict[str, bytes]] | None = None
    daqp: bool = False


def controller_constants(slave) -> list[str]:
    """What a native controller takes from ``design.json``: its Ts and the loop delays it has designs for."""
    from fmus.runtime.design_data import DELAY_TOLERANCE

    design, delays = slave.design, slave.design.loop_delays
    return [f"#define DESIGN_TS {design.Ts!r}", f"#define DESIGN_DELAY_TOLERANCE {DELAY_TOLERANCE!r}",
            f"#define DESIGNED_LOOP_DELAY_COUNT {len(delays)}",
            "#define DESIGNED_LOOP_DELAYS {" + ", ".join(repr(float(d)) for d in delays) + "}"]


def tube_mpc_constants(slave) -> list[str]:
    """A native MPC's constants: the controller's, and which of the three variants it is."""
    return [*controller_constants(slave), f"#define USES_PREVIEW {int(slave.uses_preview)}",
            f"#define COMPENSATED {int(slave.compensated)}"]


def tube_mpc_data(slave) -> dict[str, bytes]:
    """A native MPC's resource: its condensed QP for every designed loop delay (:mod:`.native_mpc_data`)."""
    from .native_mpc_data import RESOURCE_NAME, tube_mpc_qp_data

    return {RESOURCE_NAME: tube_mpc_qp_data(slave.design, slave.uses_preview, slave.compensated)}


#: RmpcT, Rmpc and RmpcTDC: one model file, as the three Python slaves share one class.
_TUBE_MPC = NativeModel("tube_mpc_slave.c", parts=("controller.c", "sampling.c", "resource_path.c", "tube_mpc.c",
                                                   "tube_mpc_data.c"),
                        constants=tube_mpc_constants, data=tube_mpc_data, daqp=True)
_PLANT_STATES = ("x", "y", "vx", "vy")
#: The blocks that have a native implementation, by model name.
NATIVE_MODELS: dict[str, NativeModel] = {
    "Plant5R": NativeModel("plant5r.c", NativeInterface(
        model_exchange_states=(("x", "der(x)", "m/s"), ("y", "der(y)", "m/s"),
                               ("vx", "der(vx)", "m/s2"), ("vy", "der(vy)", "m/s2")),
        state_dependencies={
            "x": ("x",), "y": ("y",), "vx": ("vx",), "vy": ("vy",), "q1": ("x", "y"), "q2": ("x", "y"),
            "dq1": _PLANT_STATES, "dq2": _PLANT_STATES, "der(x)": ("vx",), "der(y)": ("vy",),
            "der(vx)": (*_PLANT_STATES, "tau1", "tau2"), "der(vy)": (*_PLANT_STATES, "tau1", "tau2")})),
    "Reference": NativeModel("reference.c", parts=("resource_path.c", "reference_table.c")),
    "TcpEstimator": NativeModel("tcp_estimator.c", parts=("monitor.c", "sensor_faults.c", "sampling.c")),
    "Ctc": NativeModel("ctc.c", parts=("controller.c", "sampling.c"), constants=controller_constants),
    "RmpcT": _TUBE_MPC,
    "RmpcTDC": _TUBE_MPC,
    "Rmpc": _TUBE_MPC,
}


def platform_folder() -> str:
    """The FMI 2.0 binaries folder of this machine (``linux64``, ``darwin64``, ``win64``)."""
    system = {"Linux": "linux", "Darwin": "darwin", "Windows": "win"}.get(platform.system(), platform.system().lower())
    return f"{system}{64 if platform.architecture()[0] == '64bit' else 32}"


def compiler() -> str:
    """The C compiler (``$CC``, default ``gcc``) as a path.

    Raises
    ------
    BuildError
        In one line, if there is none: what is missing and what to do.
    """
    name = os.environ.get("CC", "gcc")
    path = shutil.which(name)
    if path is None:
        raise BuildError(f"native FMUs need a C compiler: no '{name}' on PATH (install gcc, or set CC to one; "
                         f"'python -m fmus build --kind python' builds the pythonfmu FMUs alone)")
    return path


def fmi_headers_dir() -> Path:
    """The FMI 2.0 headers (fmpy ships the standard's copies)."""
    import fmpy

    folder = Path(fmpy.__file__).parent / "c-code"
    if not all((folder / h).is_file() for h in FMI_HEADERS):
        raise BuildError(f"the FMI 2.0 headers are missing from fmpy's {folder}; reinstall fmpy")
    return folder


def compiler_version(cc: str) -> str:
    """The compiler's first ``--version`` line (part of the build hash)."""
    proc = subprocess.run([cc, "--version"], capture_output=True, text=True)
    return (proc.stdout.splitlines() or [cc])[0]


def slave_instance(spec: FmuSpec, resources_dir: Path):
    """An instance of ``spec``'s pythonfmu slave class: the interface the native FMU has too.

    Its start values are the native FMU's (``variables.c``): the plant's real robot and the
    estimator's identified geometry come from the ``design.json`` in ``resources_dir``.

    Raises
    ------
    BuildError
        If the slave could not read that design (:func:`~.pythonfmu_fmu.check_slave_design`).
    """
    module = importlib.import_module(f"fmus.runtime.slaves.{Path(spec.script).stem}")
    slave = getattr(module, spec.model_name)(instance_name="modelDescription", resources=str(resources_dir))
    check_slave_design(spec, slave)
    return slave


def _c_name(name: str) -> str:
    return re.sub(r"\W", "_", name.replace("(", "_").replace(")", ""))


def variables_source(slave, guid: str, native: NativeInterface, constants: list[str] = ()) -> tuple[str, str]:
    """``variables.h`` and ``variables.c`` of a native FMU from its slave's variables.

    Returns
    -------
    (str, str)
        The header (model name, GUID, count, one ``VR_<name>`` per variable, the Model
        Exchange state count, ``constants``) and the tables (kind, causality, name and start per value
        reference; derivatives appended after the slave's variables).
    """
    from pythonfmu import Fmi2Causality, Integer, Real

    rows = []
    for var in slave.vars.values():
        if isinstance(var, Real):
            kind, start = "r", slave.get_real([var.value_reference])[0]
        elif isinstance(var, Integer):
            kind, start = "i", float(slave.get_integer([var.value_reference])[0])
        else:
            raise BuildError(f"{slave.modelName}.{var.name}: only Real and Integer variables are native")
        causality = {Fmi2Causality.parameter: "p", Fmi2Causality.input: "i",
                     Fmi2Causality.output: "o"}.get(var.causality, "l")
        rows.append((var.name, kind, causality, float(start)))
    rows += [(name, "r", "l", 0.0) for _, name, _ in native.model_exchange_states]
    header = [f"/* Generated by the rmpct-5r builder from the {slave.modelName} slave's interface: do not edit. */",
              "#ifndef VARIABLES_H", "#define VARIABLES_H", "",
              f'#define MODEL_NAME "{slave.modelName}"', f'#define INSTANTIATION_TOKEN "{guid}"',
              f"#define N_VARIABLES {len(rows)}", f"#define MODEL_EXCHANGE_STATES {len(native.model_exchange_states)}",
              ""]
    header += [f"#define VR_{_c_name(name)} {vr}" for vr, (name, *_) in enumerate(rows)]
    header += ["", *constants] if constants else []
    header += ["", "extern const char VARIABLE_KIND[N_VARIABLES + 1];       /* 'r' Real, 'i' Integer */",
               "extern const char VARIABLE_CAUSALITY[N_VARIABLES + 1];  /* 'p' parameter, 'i' input, 'o' output, "
               "'l' local */",
               "extern const char *const VARIABLE_NAMES[N_VARIABLES];",
               "extern const double VARIABLE_START[N_VARIABLES];", "", "#endif", ""]
    body = [f"/* Generated by the rmpct-5r builder from the {slave.modelName} slave's interface: do not edit. */",
            '#include "variables.h"', "",
            f'const char VARIABLE_KIND[N_VARIABLES + 1] = "{"".join(r[1] for r in rows)}";',
            f'const char VARIABLE_CAUSALITY[N_VARIABLES + 1] = "{"".join(r[2] for r in rows)}";',
            "const char *const VARIABLE_NAMES[N_VARIABLES] = {",
            *(f'    "{name}",' for name, *_ in rows), "};",
            "const double VARIABLE_START[N_VARIABLES] = {",
            *(f"    {start!r}," for *_, start in rows), "};", ""]
    return "\n".join(header), "\n".join(body)


def compile_or_fail(model_name: str, command: list[str]) -> None:
    """Run a compiler command; its first error line as a :class:`BuildError` if it fails."""
    proc = subprocess.run(command, capture_output=True, text=True)
    if proc.returncode != 0:
        first = next((line for line in proc.stderr.splitlines() if "error" in line), proc.stderr.strip())
        raise BuildError(f"compiling the native {model_name} failed: {first}")


def compile_daqp(cc: str, folder: Path, objects: Path) -> list[Path]:
    """DAQP's C library into object files, with DAQP's own flags (:mod:`.daqp_source`).

    Compiled once per (sources, compiler, flags) into the cache beside DAQP's archive
    (``daqp-objects/<sha256>``, renamed into place whole): the MPCs and later builds link them.

    Parameters
    ----------
    cc : str
        The C compiler.
    folder : Path
        Where its sources are unpacked (the FMU's ``sources/daqp``).
    objects : Path
        Where the object files are compiled when the cache cannot hold them (created).

    Returns
    -------
    list of Path
        The object files.
    """
    sources = extract_daqp(folder)
    digest = hashlib.sha256(f"{compiler_version(cc)}|{' '.join(DAQP_CFLAGS)}|{DAQP_OBJECT_FLAGS}".encode())
    for source in sorted(folder.rglob("*")):
        if source.is_file():
            digest.update(f"{source.relative_to(folder).as_posix()}\0".encode() + source.read_bytes())
    entry = cache_dir() / "daqp-objects" / digest.hexdigest()
    names = [f"daqp_{source.stem}.o" for source in sources]
    if all((entry / name).is_file() for name in names):
        return [entry / name for name in names]
    objects.mkdir()
    out = []
    for source, name in zip(sources, names):
        target = objects / name
        compile_or_fail("DAQP", [cc, "-c", *DAQP_OBJECT_FLAGS.split(), *DAQP_CFLAGS, "-I", str(folder),
                                 "-o", str(target), str(source)])
        out.append(target)
    with contextlib.suppress(OSError):  # no cache (read-only home, a full disk): the objects of this build
        entry.parent.mkdir(parents=True, exist_ok=True)
        staging = Path(tempfile.mkdtemp(prefix=".new-", dir=entry.parent))
        for target in out:
            shutil.copy2(target, staging / target.name)
        try:
            os.rename(staging, entry)
        except OSError:  # another build put the same entry in place first
            shutil.rmtree(staging, ignore_errors=True)
    return out


def native_inputs_hash(spec: FmuSpec, cc: str, resources: tuple[Path, ...] = ()) -> str:
    """SHA-256 over everything that goes into ``spec``'s native FMU."""
    digest = hashlib.sha256()
    import numpy

    # numpy too: the MPCs' QP resource is computed with it at build time
    digest.update(f"{spec}|native|{PROJECT_VERSION}|{' '.join(CFLAGS)}|{compiler_version(cc)}|"
                  f"numpy {numpy.__version__}|{win64_identity()}".encode())
    hash_files(digest, sorted(NATIVE_DIR.glob("*.[ch]")), NATIVE_DIR.parent)
    hash_files(digest, list(python_files(RUNTIME_DIR)) + list(python_files(BUILDER_DIR)), RUNTIME_DIR.parent)
    hash_resources(digest, resources)
    return digest.hexdigest()


def native_stamp(out_dir: Path, spec: FmuSpec) -> Path:
    """Where the build stamp of ``spec``'s native FMU is kept in ``out_dir``."""
    return Path(out_dir) / ".stamps" / f"{spec.model_name}.native.sha256"


def native_is_up_to_date(spec: FmuSpec, out_dir: Path, resources: tuple[Path, ...] = ()) -> bool:
    """Whether ``spec``'s native FMU in ``out_dir`` was built from the current inputs."""
    return stamp_matches(Path(out_dir) / f"{spec.model_name}.fmu", native_stamp(out_dir, spec),
                         lambda: native_inputs_hash(spec, compiler(), resources))


def build_native(spec: FmuSpec, out_dir: Path, resources: tuple[Path, ...] = ()) -> Path:
    """Compile ``spec``'s native FMU into ``out_dir/<Model>.fmu`` (atomically).

    Parameters
    ----------
    spec : FmuSpec
        A block with an entry in :data:`NATIVE_MODELS`.
    out_dir : Path
        The native build folder (created if missing).
    resources : tuple of Path
        Files embedded in the FMU's ``resources/`` folder.

    Returns
    -------
    Path
        The FMU file.

    Raises
    ------
    BuildError
        No native implementation, no compiler, or the compiler's error (its first line).
    """
    model = NATIVE_MODELS.get(spec.model_name)
    if model is None:
        raise BuildError(f"{spec.model_name} has no native implementation")
    cc = compiler()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    digest = native_inputs_hash(spec, cc, resources)
    design = resources_design_identity(resources)
    guid = "{" + str(uuid.uuid5(uuid.NAMESPACE_URL, f"rmpct-5r:native:{spec.model_name}:{digest}")) + "}"
    own = (*COMMON_SOURCES, *model.parts, model.source)
    headers = (*COMMON_HEADERS, *(Path(part).with_suffix(".h").name for part in model.parts))
    with tempfile.TemporaryDirectory(prefix=f"native_{spec.model_name}_") as tmp:
        tmp = Path(tmp)
        src, res_dir = tmp / "sources", tmp / "resources"
        src.mkdir()
        res_dir.mkdir()
        for folder, names in ((NATIVE_DIR, (*own, *headers)), (fmi_headers_dir(), FMI_HEADERS)):
            for name in names:
                shutil.copy2(folder / name, src / name)
        write_generated_headers(src)  # runtime_data.h, where the sources include it
        library = []
        if model.daqp:
            (src / "daqp").mkdir()
            library = compile_daqp(cc, src / "daqp", tmp / "objects")
        for res in resources:
            shutil.copy2(res, res_dir / Path(res).name)
        slave = slave_instance(spec, res_dir)
        for name, data in (model.data(slave) if model.data else {}).items():
            (res_dir / name).write_bytes(data)
        sources = (*own, "variables.c", *(f"daqp/{name}" for name in DAQP_SOURCES if model.daqp))
        interface = NativeInterface(model.interface.model_exchange_states, model.interface.state_dependencies,
                                    sources)
        header, table = variables_source(slave, guid, interface, model.constants(slave) if model.constants else ())
        (src / "variables.h").write_text(header)
        (src / "variables.c").write_text(table)
        xml = model_description_xml(slave, guid, f"rmpct-5r {PROJECT_VERSION} (native C)",
                                    capabilities=dict(spec.capabilities), native=interface, design=design)
        binary = tmp / f"{spec.model_name}.so"
        compile_or_fail(spec.model_name, [cc, *CFLAGS, "-I", str(src), "-o", str(binary),
                                          *(str(src / s) for s in (*own, "variables.c")), *map(str, library), "-lm"])
        final = tmp / "final.fmu"
        with zipfile.ZipFile(final, "w", zipfile.ZIP_DEFLATED) as fmu:
            fmu.writestr("modelDescription.xml", xml)
            fmu.write(binary, f"binaries/{platform_folder()}/{spec.model_name}.so")
            write_win64_binary(fmu, spec.model_name, src, (*own, "variables.c"), model.daqp, tmp)
            for f in sorted(src.rglob("*")):
                if f.is_file():
                    fmu.write(f, f"sources/{f.relative_to(src).as_posix()}")
            for f in sorted(res_dir.iterdir()):
                fmu.write(f, f"resources/{f.name}")
        target, moving = out_dir / f"{spec.model_name}.fmu", out_dir / f".{spec.model_name}.fmu.tmp"
        shutil.move(str(final), str(moving))
        os.replace(moving, target)
    stamp = native_stamp(out_dir, spec)
    stamp.parent.mkdir(exist_ok=True)
    stamp.write_text(digest + "\n")
    return target
