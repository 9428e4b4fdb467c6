"""Scenario reading, variants and both validation stages."""

from __future__ import annotations

import copy
from pathlib import Path

import pytest

from orchestrator import ScenarioError, load_scenario, scenario_from_dict, validate_against_fmus, validate_scenario
from orchestrator.scenario import expand_connections, read_model_descriptions

BASE = {
    "simulation": {"step_size": 0.01, "stop_time": 1.0},
    "components": {
        "a": {"fmu": "A.fmu", "output_time": "step_start", "parameters": {"p": 1.0}},
        "b": {"fmu": "B.fmu"},
    },
    "connections": [{"from": "a.y", "to": "b.u"}],
}


def base(**simulation) -> dict:
    d = copy.deepcopy(BASE)
    d["simulation"].update(simulation)
    return d


def renamed(d: dict, name: str) -> None:
    """Rename component ``b`` of :data:`BASE` data to ``name`` (its connection follows)."""
    d["components"][name] = d["components"].pop("b")
    d["connections"][0]["to"] = f"{name}.u"


def one_problem(d: dict, *fragments: str) -> str:
    problems = validate_scenario(d)
    assert len(problems) == 1, problems
    for fragment in fragments:
        assert fragment in problems[0], problems[0]
    return problems[0]


def test_valid_scenario_and_defaults(tmp_path):
    assert validate_scenario(BASE) == []
    sc = scenario_from_dict(BASE, tmp_path)
    assert sc.order == ("a", "b")  # file order
    assert sc.master == "gauss-seidel" and sc.start_time == 0.0 and sc.n_steps == 100
    assert sc.components["a"].fmu == tmp_path / "A.fmu"
    assert sc.components["b"].output_time == "step_end"
    assert sc.components["a"].parameters == {"p": 1.0}
    conn = sc.connections[0]
    assert (conn.source, conn.source_var, conn.target, conn.target_var) == ("a", "y", "b", "u")
    assert validate_scenario(sc) == []


def test_load_scenario_resolves_fmu_dir(tmp_path):
    (tmp_path / "sc").mkdir()
    f = tmp_path / "sc" / "s.toml"
    f.write_text("""
[simulation]
step_size = 0.1
stop_time = 1
fmu_dir = "../fmus"
order = ["b", "a"]
[components.a]
fmu = "A.fmu"
[components.b]
fmu = "/abs/B.fmu"
[[connections]]
from = "a.x.y"
to = "b.u"
""")
    sc = load_scenario(f)
    assert sc.path == f and sc.order == ("b", "a")
    assert sc.fmu_dir == tmp_path / "sc" / "../fmus"
    assert sc.components["a"].fmu == tmp_path / "sc" / "../fmus" / "A.fmu"
    assert sc.components["b"].fmu == Path("/abs/B.fmu")
    assert sc.connections[0].source_var == "x.y"  # the variable name may contain dots


@pytest.mark.parametrize("mutate, fragments", [
    (lambda d: d.update(extra=1), ["unknown top-level key 'extra'"]),
    (lambda d: d["simulation"].update(stepsize=1), ["unknown key 'stepsize' in [simulation]"]),
    (lambda d: d["components"]["a"].update(fmu_path="x"), ["unknown key 'fmu_path' in [components.a]"]),
    (lambda d: d["connections"][0].update(gain=2), ["unknown key 'gain' in connection #1"]),
    (lambda d: d["simulation"].update(step_size="fast"), ["step_size must be a number", "string"]),
    (lambda d: d["simulation"].update(step_size=True), ["step_size must be a number", "boolean"]),
    (lambda d: d["simulation"].update(step_size=0.0), ["step_size must be > 0"]),
    (lambda d: d["simulation"].update(step_size=-0.01), ["step_size must be > 0"]),
    (lambda d: d["simulation"].update(stop_time=0.0), ["stop_time (0) must be greater than start_time (0)"]),
    (lambda d: d["simulation"].update(start_time=2.0), ["must be greater than start_time (2)"]),
    (lambda d: d["simulation"].update(stop_time=1.005), ["not a whole number of steps"]),
    (lambda d: d["simulation"].pop("stop_time"), ["missing key 'stop_time'"]),
    (lambda d: d["simulation"].update(master="newton"), ["unknown master 'newton'"]),
    (lambda d: d["simulation"].update(order=["a", "b", "c"]), ["order names unknown components: c"]),
    (lambda d: d["simulation"].update(order=["a"]), ["order is missing components: b"]),
    (lambda d: d["simulation"].update(order="a"), ["order must be an array"]),
    (lambda d: d["components"]["b"].pop("fmu"), ["missing key 'fmu' in [components.b]"]),
    (lambda d: d["components"]["b"].update(fmu=3), ["fmu must be a string", "integer"]),
    (lambda d: d["components"]["b"].update(output_time="middle"), ["unknown output_time 'middle'"]),
    (lambda d: d["components"]["a"]["parameters"].update(v=[1, 2]), ["parameter 'v' must be", "array"]),
    (lambda d: d["connections"][0].update(to="c.u"), ["unknown component 'c'"]),
    (lambda d: d["connections"][0].update(to="b"), ["'to' must have the form component.variable"]),
    (lambda d: d["connections"][0].update({"from": "a."}), ["'from' must have the form component.variable"]),
    (lambda d: d["connections"][0].pop("to"), ["missing key 'to' in connection #1"]),
    (lambda d: d["connections"].append({"from": "a.z", "to": "b.u"}), ["input b.u is driven by 2 connections"]),
    (lambda d: d["connections"].append({"from": "a.z", "to": "a.w"}), ["connected to itself"]),
    (lambda d: d.update(connections={"from": "a.y"}), ["connections must be an array of tables"]),
    (lambda d: d.update(variants={"v": {"components": {"zz": {"fmu": "Z.fmu"}}}}),
     ["variant 'v'", "unknown component 'zz'"]),
    (lambda d: d.update(variants={"v": {"connections": []}}), ["variant 'v'", "unknown key 'connections'"]),
    (lambda d: d.update(variants={"v": {"components": {"a": {"output_time": "later"}}}}),
     ["variant 'v'", "unknown output_time 'later'"]),
    # the time grid's bounds: round(inf) once overflowed, and 1e-7 s steps ran for minutes
    (lambda d: d["simulation"].update(stop_time=1e308),
     ["stop_time - start_time = 1e+308 s is inf steps of 0.01 s", "more than the 10000000 steps"]),
    (lambda d: d["simulation"].update(start_time=-1e308, stop_time=1e308), ["= inf s is inf steps"]),
    (lambda d: d["simulation"].update(step_size=1e-7, stop_time=6.0),
     ["6 s is 6e+07 steps of 1e-07 s, more than the 10000000 steps"]),
    (lambda d: d["simulation"].update(step_size=1e-300),
     ["step_size 1e-300 s is below the smallest step the master runs, 1e-09 s"]),
    (lambda d: d.update(variants={"long": {"simulation": {"stop_time": 1e308}}}),
     ["variant 'long'", "more than the 10000000 steps"]),
    # component names: the pythonfmu FMUs crash on a name that is not ASCII; a long one is no folder name
    (lambda d: renamed(d, "estimateur_é"), ["invalid component name 'estimateur_é': a component name is 1 to 64 "
                                           "ASCII letters, digits, '_' or '-', beginning with a letter or '_'"]),
    (lambda d: renamed(d, "e" * 100_000), ["invalid component name 'eeee", "... (100000 characters)"]),
    (lambda d: d["components"].update({"../up": {"fmu": "C.fmu"}}), ["invalid component name '../up'"]),
    (lambda d: d["components"].update({"c.d": {"fmu": "C.fmu"}}), ["invalid component name 'c.d'"]),
    # nesting that would overflow the recursive copies of a variant's merge
    (lambda d: d.update(variants={"v": {"components": {"a": {"parameters": {"p": nested_list(100_000)}}}}}),
     ["nests tables and arrays more than 32 levels deep"]),
])
def test_each_problem_is_named(mutate, fragments):
    d = base()
    mutate(d)
    one_problem(d, *fragments)


def nested_list(depth: int) -> list:
    """``[[[...]]]``, ``depth`` arrays deep (built without recursion)."""
    value: list = []
    for _ in range(depth - 1):
        value = [value]
    return value


def test_the_bounds_themselves_are_valid():
    assert validate_scenario(base(step_size=1e-7, stop_time=1.0)) == []  # 10^7 steps
    assert validate_scenario(base(step_size=1e-9, stop_time=1e-3)) == []  # the smallest step
    d = base()
    d["variants"] = {"v": {"components": {"a": {"parameters": {"p": 1.0}}}}}  # the deepest value: 6 levels
    renamed(d, "B_2-" + "x" * 60)  # 64 characters
    assert validate_scenario(d) == []


def test_whole_number_of_steps_tolerance():
    assert validate_scenario(base(step_size=0.01, stop_time=10.0)) == []  # 1000.0000000000001 steps
    assert validate_scenario(base(step_size=0.1, start_time=0.3, stop_time=0.6)) == []


def test_load_scenario_errors(tmp_path):
    with pytest.raises(ScenarioError, match=r"nope\.toml: scenario file not found"):
        load_scenario(tmp_path / "nope.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text('[simulation]\nstep_size = 0.01\nstop_time = = 1\n')
    with pytest.raises(ScenarioError) as info:
        load_scenario(bad)
    text = str(info.value)
    assert str(bad) in text and "not valid TOML" in text and "line 3" in text
    assert "\n" not in text
    invalid = tmp_path / "invalid.toml"
    invalid.write_text('x = 1\n[simulation]\nstep_size = 0\nstop_time = 1\n'
                       '[components.a]\nfmu = "A.fmu"\n')
    with pytest.raises(ScenarioError) as info:
        load_scenario(invalid)
    text = str(info.value)
    assert text.startswith(f"{invalid}: ")
    assert "unknown top-level key 'x'" in text and "; " in text and "step_size must be > 0" in text


@pytest.mark.parametrize("content, words", [
    ("[simulation]\n# caf\xe9\nstep_size = 0.01\n".encode("latin-1"),
     "the scenario file is not UTF-8 text (byte 0xe9 on line 2); TOML files are UTF-8"),
    (("x = " + "[" * 100_000 + "]" * 100_000 + "\n").encode(), "arrays or tables nested too deeply to be parsed"),
])
def test_a_file_that_cannot_be_parsed_is_one_line_naming_it(tmp_path, content, words):
    path = tmp_path / "s.toml"
    path.write_bytes(content)
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    text = str(info.value)
    assert text.startswith(f"{path}: ") and words in text and "\n" not in text, text


def test_variants(tmp_path):
    f = tmp_path / "s.toml"
    f.write_text("""
[simulation]
step_size = 0.01
stop_time = 1.0
[components.plant]
fmu = "Plant.fmu"
[components.controller]
fmu = "Rmpc.fmu"
output_time = "step_start"
parameters = { kp = 1.0, kd = 2.0 }
[[connections]]
from = "plant.q"
to = "controller.q"

[variants.rmpct]
components.controller.fmu = "RmpcT.fmu"
[variants.ctc.components.controller]
fmu = "Ctc.fmu"
parameters = { kp = 900.0, ki = 3 }
[variants.long]
simulation.stop_time = 5.0
""")
    sc = load_scenario(f)
    assert sc.variants == ["rmpct", "ctc", "long"]
    v = sc.with_variant("rmpct")
    assert v.variant == "rmpct"
    assert v.components["controller"].fmu == tmp_path / "RmpcT.fmu"
    assert v.components["controller"].parameters == {"kp": 1.0, "kd": 2.0}
    assert v.components["controller"].output_time == "step_start"
    c = sc.with_variant("ctc")
    assert c.components["controller"].fmu == tmp_path / "Ctc.fmu"
    assert c.components["controller"].parameters == {"kp": 900.0, "kd": 2.0, "ki": 3}
    assert c.components["plant"] == sc.components["plant"]
    assert sc.with_variant("long").n_steps == 500
    assert sc.components["controller"].parameters == {"kp": 1.0, "kd": 2.0}  # base unchanged
    assert sc.with_variant(None) is sc
    with pytest.raises(ScenarioError, match=r"unknown variant 'mpc' \(known: ctc, long, rmpct\)"):
        sc.with_variant("mpc")


# ------------------------------------------------------------------------------------------
# stage 2, against the test FMUs


def fmu_problems(d: dict) -> list[str]:
    return validate_against_fmus(scenario_from_dict(d, "."))


def test_loop_scenario_is_valid_against_fmus(loop_dict):
    sc = scenario_from_dict(loop_dict(), ".")
    mds, problems = read_model_descriptions(sc)
    assert problems == []
    assert validate_against_fmus(sc, mds) == []
    assert validate_against_fmus(sc) == []


def test_missing_fmu_file(loop_dict):
    d = loop_dict()
    d["components"]["gain"]["fmu"] = "Missing.fmu"
    problems = fmu_problems(d)
    assert len(problems) == 1 and "component 'gain': FMU file not found" in problems[0]
    assert "Missing.fmu" in problems[0]


@pytest.mark.parametrize("connection, fragment", [
    ({"from": "source.nope", "to": "gain.u"}, "'source' has no variable 'nope'"),
    ({"from": "source.u", "to": "gain.nope"}, "'gain' has no variable 'nope'"),
    ({"from": "integrator.u", "to": "gain.u"}, "integrator.u has causality input, not output"),
    ({"from": "source.u", "to": "gain.k"}, "gain.k has causality parameter, not input"),
    ({"from": "source.ticks", "to": "gain.u"}, "source.ticks is Integer; only Real"),
])
def test_connection_problems(loop_dict, connection, fragment):
    d = loop_dict()
    d["connections"][0] = connection
    problems = fmu_problems(d)
    assert any(fragment in p for p in problems), problems


@pytest.mark.parametrize("params, fragment", [
    ({"k": "big"}, "parameter 'k' is Real, so its value must be a number, not string 'big'"),
    ({"k": True}, "parameter 'k' is Real"),
    ({"gain": 2.0}, "parameter 'gain' is not a variable of OrchTestGain.fmu"),
    ({"y": 2.0}, "'y' has causality output"),
])
def test_parameter_problems_gain(loop_dict, params, fragment):
    d = loop_dict()
    d["components"]["gain"]["parameters"].update(params)
    problems = fmu_problems(d)
    assert len(problems) == 1 and fragment in problems[0], problems


@pytest.mark.parametrize("params, fragment", [
    ({"count": 2.5}, "parameter 'count' is Integer, so its value must be an integer, not float"),
    ({"count": True}, "parameter 'count' is Integer"),
    ({"flag": 1}, "parameter 'flag' is Boolean, so its value must be a boolean"),
    ({"label": 3}, "parameter 'label' is String, so its value must be a string"),
])
def test_parameter_types(loop_dict, params, fragment):
    d = loop_dict()
    d["components"]["source"]["parameters"].update(params)
    problems = fmu_problems(d)
    assert len(problems) == 1 and fragment in problems[0], problems


def test_parameters_of_every_type_are_accepted(loop_dict):
    d = loop_dict()
    d["components"]["source"]["parameters"].update(count=2, flag=False, label="x", offset=1)
    d["components"]["gain"]["parameters"]["u"] = 0.5  # an input may be given a start value
    assert fmu_problems(d) == []


def test_shorthand_connections(loop_dict):
    d = loop_dict()
    d["connections"][0] = {"from": "source", "to": "gain"}
    sc = scenario_from_dict(d, ".")
    mds, _ = read_model_descriptions(sc)
    assert validate_against_fmus(sc, mds) == []
    assert ("source", "u", "gain", "u") in expand_connections(sc, mds)
    d["connections"].append({"from": "integrator", "to": "source"})
    problems = fmu_problems(d)
    assert len(problems) == 1 and "no output of 'integrator' has the name of a Real input of 'source'" in problems[0]


def test_input_driven_twice_through_shorthand(loop_dict):
    d = loop_dict()
    d["connections"].append({"from": "source", "to": "gain"})  # source.u -> gain.u again
    problems = fmu_problems(d)
    assert len(problems) == 1 and "input gain.u is driven more than once" in problems[0], problems
