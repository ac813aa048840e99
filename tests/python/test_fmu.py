"""ColdSprayImpact.fmu through fmpy: validation, agreement with the CLI, the particle stream,
instance isolation, reset, FMU state, bad inputs and the call sequence.

Scenes are tiny (rigid wall, resolution 6, 150 ns) so the file runs in well under 2 minutes.
Run: bash tests/setup_venv.sh && .venv/bin/python -m pytest tests/python -q
"""

import json
import math
import pathlib
import os
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
from fmpy import simulate_fmu
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    fmi2Discard,
    fmi2Error,
    fmi2LastSuccessfulTime,
    fmi2OK,
    fmi2PendingStatus,
    fmi2Terminated,
    fmi2Warning,
)
from fmpy.validation import validate_fmu

from conftest import TINY_END, TINY_SCENE

CODES = {"undecided": 0, "stuck": 1, "rebounded": 2, "fragmented": 3}
REAL_OUTPUTS = [
    "rebound_velocity",
    "adhesion_energy",
    "plastic_work",
    "max_temperature",
    "energy_error",
    "restitution",
    "contact_time",
]
OUTPUTS = ["sticking_state"] + REAL_OUTPUTS + ["impact_count"]
H = 1e-9  # communication step of the hand-driven loops, s


def assert_matches_cli(out, ref):
    """FMU outputs equal the CLI's JSON to 1e-9 relative (both run the same Impact)."""
    assert out["sticking_state"] == CODES[ref["outcome"]]
    for k in REAL_OUTPUTS:
        assert out[k] == pytest.approx(ref[k], rel=1e-9, abs=0.0), k


def row_outputs(result, i):
    return {k: result[k][i].item() for k in OUTPUTS}


# ---------------------------------------------------------------------------------------------
# The package and its interface
# ---------------------------------------------------------------------------------------------


def test_validate_fmu_reports_no_problem(fmu_path):
    """fmpy's validator (schema, names, ModelStructure, start values, units) finds nothing, and
    so does the `fmpy validate` command line."""
    assert validate_fmu(fmu_path) == []
    p = subprocess.run(
        [sys.executable, "-m", "fmpy", "validate", fmu_path], capture_output=True, text=True
    )
    assert p.returncode == 0, p.stderr
    assert "No problems found" in p.stdout


def test_library_exports_the_fmi_functions_not_the_c_api(fmu_path, tmp_path):
    """The FMU's library is built without coldspray's C ABI (fmu/build.sh builds the FMU crate
    alone, without the `capi` feature): it exports the fmi2 functions and no `cs_*` symbol, so
    a process that also loads libcoldspray.so gets no second copy of them; nor does it export
    the Rust master's logger record function (reached through the logger's environment
    pointer, src/master/logger.c)."""
    import ctypes

    from fmpy import extract

    d = extract(fmu_path, unzipdir=str(tmp_path / "unzipped"))
    lib = ctypes.CDLL(f"{d}/binaries/linux64/ColdSprayImpact.so")
    assert hasattr(lib, "fmi2DoStep") and hasattr(lib, "fmi2Instantiate")
    for name in (
        "cs_impact_new",
        "cs_impact_step",
        "cs_last_error_message",
        "cs_abi_version",
        "coldspray_master_log",
        "coldspray_master_logger",
    ):
        assert not hasattr(lib, name), name


def test_interface_is_as_specified(md):
    """Every variable's type, causality, variability, unit and start value, and the capability
    flags and default experiment, are the documented ones."""
    expected = {
        "particle_velocity": ("Real", "input", "continuous", "m/s", "500"),
        "particle_diameter": ("Real", "input", "continuous", "m", "2e-5"),
        "particle_temperature": ("Real", "input", "continuous", "K", "293"),
        "sticking_state": ("Integer", "output", "discrete", None, None),
        "rebound_velocity": ("Real", "output", "continuous", "m/s", None),
        "adhesion_energy": ("Real", "output", "continuous", "J", None),
        "plastic_work": ("Real", "output", "continuous", "J", None),
        "max_temperature": ("Real", "output", "continuous", "K", None),
        "energy_error": ("Real", "output", "continuous", "1", None),
        "restitution": ("Real", "output", "continuous", "1", None),
        "contact_time": ("Real", "output", "continuous", "s", None),
        "impact_count": ("Integer", "output", "discrete", None, None),
        "particle_material": ("String", "parameter", "fixed", None, "Cu-OFHC"),
        "substrate_material": ("String", "parameter", "fixed", None, "Cu-OFHC"),
        "substrate_kind": ("String", "parameter", "fixed", None, "sph"),
        "substrate_temperature": ("Real", "parameter", "fixed", "K", "293"),
        "resolution": ("Integer", "parameter", "fixed", None, "12"),
        "adhesion_energy_density": ("Real", "parameter", "fixed", "J/m2", "20"),
        "adhesion_stress": ("Real", "parameter", "fixed", "Pa", "2e8"),
        "effect_plasticity": ("Boolean", "parameter", "fixed", None, "true"),
        "effect_strain_rate": ("Boolean", "parameter", "fixed", None, "true"),
        "effect_thermal": ("Boolean", "parameter", "fixed", None, "true"),
        "effect_damage": ("Boolean", "parameter", "fixed", None, "false"),
        "effect_adhesion": ("Boolean", "parameter", "fixed", None, "true"),
        "contact_method": ("String", "parameter", "fixed", None, "lagrange"),
        "end_time": ("Real", "parameter", "fixed", "s", "3e-7"),
        "scene": ("String", "parameter", "fixed", None, ""),
        "accuracy": ("String", "parameter", "fixed", None, ""),
    }
    got = {
        v.name: (v.type, v.causality, v.variability, v.unit, v.start) for v in md.modelVariables
    }
    assert got == expected
    # the declared ranges, inclusive, are the ones the FMU enforces
    ranges = {v.name: (v.min, v.max) for v in md.modelVariables if v.min is not None or v.max is not None}
    assert ranges == {
        "particle_velocity": ("1e-3", "3000"),
        "particle_diameter": ("1e-7", "0.1"),
        "resolution": ("4", "200"),
        "adhesion_energy_density": ("0", "1e4"),
        "adhesion_stress": ("1e5", "1e11"),
    }
    cs = md.coSimulation
    assert cs.modelIdentifier == "ColdSprayImpact"
    assert cs.canHandleVariableCommunicationStepSize
    assert cs.canGetAndSetFMUstate and cs.canSerializeFMUstate
    ex = md.defaultExperiment
    assert (float(ex.startTime), float(ex.stopTime), float(ex.stepSize)) == (0.0, 300e-9, 1e-9)
    assert [c.name for c in md.logCategories] == [
        "logEvents",
        "logStatusWarning",
        "logStatusDiscard",
        "logStatusError",
        "logStatusFatal",
        "logAll",
    ]


# ---------------------------------------------------------------------------------------------
# Call sequence, logging, unsupported functions (no solver needed)
# ---------------------------------------------------------------------------------------------


def test_do_step_before_exit_initialization_is_illegal(slave):
    """fmi2DoStep before fmi2ExitInitializationMode: fmi2Error and "Illegal call sequence"
    logged (even with debug logging off); fmi2Reset makes the instance usable."""
    s = slave()
    s.fmu.setupExperiment(startTime=0.0)
    with pytest.raises(FMICallException) as e:
        s.fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=H)
    assert e.value.status == fmi2Error
    assert "Illegal call sequence" in s.messages()
    assert any(cat == "logStatusError" and st == fmi2Error for st, cat, _ in s.log)
    s.fmu.reset()
    s.fmu.setupExperiment(startTime=0.0)
    s.fmu.enterInitializationMode()
    with pytest.raises(FMICallException):
        s.fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=H)
    s.fmu.reset()


def test_outputs_in_initialization_mode_are_the_t0_values(slave):
    """The outputs are calculated InitialUnknowns (FMI 2.0 3.2): read in initialization mode
    they already hold the values at t = 0 that they have right after
    fmi2ExitInitializationMode (undecided, zeros, and the particle's own temperature as the
    highest temperature reached; impact_count 1: the impact the exit starts at t = 0)."""
    s = slave()
    s.fmu.setupExperiment(startTime=0.0)
    s.set(scene=TINY_SCENE, particle_temperature=400.0)
    s.fmu.enterInitializationMode()
    during = s.outputs()
    s.fmu.exitInitializationMode()
    after = s.outputs()
    assert during == after, (during, after)
    assert after["impact_count"] == 1
    assert after["max_temperature"] == 400.0


def test_reset_restores_start_values(slave, md):
    """Parameters and inputs set before fmi2Reset are back at their start values after it."""
    s = slave()
    s.set(resolution=7, substrate_kind="rigid", effect_adhesion=False, particle_velocity=321.0)
    s.fmu.setupExperiment(startTime=0.0)
    s.fmu.enterInitializationMode()
    assert (s.get("resolution"), s.get("substrate_kind")) == (7, "rigid")
    assert s.get("particle_velocity") == 321.0
    s.fmu.reset()
    s.fmu.setupExperiment(startTime=0.0)
    s.fmu.enterInitializationMode()
    assert s.get("resolution") == 12
    assert s.get("substrate_kind") == "sph"
    assert s.get("effect_adhesion") is True
    assert s.get("particle_velocity") == 500.0
    assert s.get("scene") == ""


def test_logging_categories(slave):
    """fmi2SetDebugLogging accepts the declared categories and rejects unknown ones."""
    s = slave()
    s.fmu.setDebugLogging(True, ["logEvents", "logStatusWarning"])
    s.fmu.setDebugLogging(False, [])
    with pytest.raises(FMICallException):
        s.fmu.setDebugLogging(True, ["noSuchCategory"])
    assert "noSuchCategory" in s.messages()


def test_unsupported_functions_are_errors(slave):
    """Directional derivatives and fmi2CancelStep are not supported: fmi2Error, logged."""
    s = slave()
    s.fmu.setupExperiment(startTime=0.0)
    s.fmu.enterInitializationMode()
    with pytest.raises(FMICallException):
        s.fmu.getDirectionalDerivative([s.vr("rebound_velocity")], [s.vr("particle_velocity")], [1.0])
    assert "not supported" in s.messages()
    s.fmu.reset()
    with pytest.raises(FMICallException):
        s.fmu.cancelStep()


@pytest.mark.parametrize(
    "name,value",
    [("particle_diameter", -1e-6), ("particle_diameter", math.nan), ("particle_velocity", 0.0)],
)
def test_non_positive_inputs_rejected_by_set_real(slave, name, value):
    """NaN or non-positive inputs are refused by fmi2SetReal with a message naming the variable
    and its range (logged although debug logging is off)."""
    s = slave()
    with pytest.raises(FMICallException) as e:
        s.set(**{name: value})
    assert e.value.status == fmi2Error
    msg = s.messages()
    assert name in msg and "> 0" in msg, msg


# ---------------------------------------------------------------------------------------------
# Results (need the solver)
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("interval", [1e-9, 3.7e-9])
def test_simulate_matches_cli(fmu_path, cli, tiny_scene_file, interval):
    """simulate_fmu with start values on the tiny scene gives the CLI's outcome and outputs to
    1e-9 relative, for two communication steps (the component keeps its own time grid)."""
    ref = cli(tiny_scene_file)
    result = simulate_fmu(
        fmu_path,
        start_values={"scene": TINY_SCENE},
        stop_time=TINY_END,
        output_interval=interval,
        output=OUTPUTS,
    )
    assert result["time"][-1] == pytest.approx(TINY_END)
    out = row_outputs(result, -1)
    assert out["impact_count"] == 1
    assert_matches_cli(out, ref)


def test_accuracy_preset_parameter_matches_cli(fmu_path, cli, tmp_path):
    """The `accuracy` parameter sets the same resolution and Courant number as the CLI's
    `--set numerics.accuracy=draft`: identical outputs to 1e-9 relative."""
    scene = '[substrate]\nkind = "rigid"\n\n[numerics]\nend_time = 150e-9\n'
    path = tmp_path / "preset.toml"
    path.write_text(scene)
    ref = cli(path, "numerics.accuracy=draft")
    result = simulate_fmu(
        fmu_path,
        start_values={"scene": scene, "accuracy": "draft"},
        stop_time=TINY_END,
        output_interval=H,
        output=OUTPUTS,
    )
    out = row_outputs(result, -1)
    assert ref["particles"] > 0
    assert_matches_cli(out, ref)


def test_unknown_accuracy_preset_is_an_error(slave):
    """An unknown preset name is refused: fmi2Error, a logged message that names the variable
    and the allowed names, the previous value kept, and a valid preset accepted after reset."""
    s = slave()
    with pytest.raises(FMICallException) as e:
        s.set(accuracy="ultra")
    assert e.value.status == fmi2Error
    msg = s.messages()
    assert "accuracy" in msg and "standard" in msg, msg
    assert s.get("accuracy") == ""
    s.fmu.reset()  # after fmi2Error only fmi2Reset (or fmi2FreeInstance) may follow
    s.set(accuracy="draft")
    s.fmu.setupExperiment(startTime=0.0)
    s.fmu.enterInitializationMode()  # values are readable from here on (FMI 2.0, 4.2.4)
    assert s.get("accuracy") == "draft"
    assert s.get("resolution") == 8


@pytest.mark.parametrize("accuracy_first", [True, False])
@pytest.mark.parametrize("resolution, expected", [(20, 20), (12, 8)])
def test_resolution_beside_the_preset_in_either_order(slave, accuracy_first, resolution, expected):
    """FMI gives the order of fmi2Set calls no meaning: accuracy "draft" and resolution 20 read
    back as ("draft", 20) whichever is set first, in initialization mode and after it (the
    explicit resolution wins over the preset's 8, as beside accuracy in a scene file). A
    parameter set to its start value counts as not set (importers set them all), so with
    resolution 12 (the start value) it reads back as ("draft", 8), the preset's, in either
    order (a read-only review found 12 with the preset set first)."""
    s = slave()
    values = [("accuracy", "draft"), ("resolution", resolution)]
    if not accuracy_first:
        values.reverse()
    s.set(scene='[substrate]\nkind = "rigid"\n[numerics]\nend_time = 150e-9\n')
    for name, value in values:
        s.set(**{name: value})
    s.fmu.setupExperiment(startTime=0.0)
    s.fmu.enterInitializationMode()
    assert (s.get("accuracy"), s.get("resolution")) == ("draft", expected)
    s.fmu.exitInitializationMode()
    assert (s.get("accuracy"), s.get("resolution")) == ("draft", expected)


def test_input_table_feeds_three_particles(fmu_path, cli, tiny_scene_file):
    """A step-wise input table with three particle velocities gives three decided impacts
    (impact_count 3), each equal to the CLI run of that particle."""
    speeds = [400.0, 500.0, 600.0]
    rows = []
    for k, v in enumerate(speeds):
        rows += [(k * TINY_END, v), ((k + 1) * TINY_END, v)]
    table = np.array(rows, dtype=[("time", np.float64), ("particle_velocity", np.float64)])
    result = simulate_fmu(
        fmu_path,
        start_values={"scene": TINY_SCENE},
        stop_time=3 * TINY_END,
        output_interval=H,
        input=table,
        output=OUTPUTS,
    )
    times = result["time"]
    assert result["impact_count"][-1] == 3
    for k, v in enumerate(speeds):
        i = int(np.searchsorted(times, (k + 1) * TINY_END * (1 + 1e-9), side="right")) - 1
        out = row_outputs(result, i)
        assert out["impact_count"] == k + 1
        assert out["sticking_state"] in (1, 2), f"impact {k + 1} at {v} m/s is undecided"
        assert_matches_cli(out, cli(tiny_scene_file, f"particle.velocity={v}"))


def test_inputs_set_at_the_start_time_after_initialization_drive_the_first_impact(slave):
    """FMI 2.0: the inputs set before fmi2DoStep hold from the beginning of that step. An input
    set at the start time after fmi2ExitInitializationMode (which built impact 1 from the
    values then) rebuilds impact 1 before its first step: one impact, equal to the run with
    that value set in initialization mode (a review found the first value simulated, then a
    second impact from the new one). (fmpy's simulate_fmu cannot make such a jump: its table
    holds the first row's value at the start time, so a table jumping at t0 simulates the left
    value first.)"""
    s = slave(name="relatch", logging_on=True)
    s.init(scene=TINY_SCENE, particle_velocity=500.0)
    s.set(particle_velocity=400.0)
    s.run_to(TINY_END, H)
    out = s.outputs()
    assert out["impact_count"] == 1, out
    assert out == run_alone(slave, 400.0)
    assert "rebuilt at t = 0 s before its first step" in s.messages()


def test_inputs_replaced_before_the_running_impact_ends_are_warned(slave):
    """A particle whose inputs are replaced by the next one's before the running impact ends is
    never simulated: the step that replaces them returns fmi2Warning with a message naming the
    lost values, once per impact; the values present when the impact ends start the next one."""
    s = slave(name="stream", logging_on=True)
    s.init(scene=TINY_SCENE, particle_velocity=400.0)
    s.step(H)
    s.set(particle_velocity=500.0)  # waits for impact 1 to end
    s.step(H)
    assert "not simulated" not in s.messages()
    s.set(particle_velocity=600.0)  # replaces 500 before impact 1 ended
    s.step(H)
    lost = [m for st, _, m in s.log if "not simulated" in m]
    assert len(lost) == 1 and "velocity 500 m/s" in lost[0], s.messages()
    assert all(st == fmi2Warning for st, _, m in s.log if "not simulated" in m)
    s.set(particle_velocity=700.0)  # replaced again: reported once per impact
    s.step(H)
    assert sum("not simulated" in m for _, _, m in s.log) == 1
    s.run_to(TINY_END + 3 * H, H)
    assert s.get("impact_count") == 2
    assert "impact 2 starts" in s.messages() and "velocity 700 m/s" in s.messages()


def test_repeated_simulate_fmu_leaves_no_threads_behind(fmu_path):
    """Each instance steps on its own worker threads, and fmi2FreeInstance ends them: fmpy's
    simulate_fmu extracts and loads the FMU anew per call, and with rayon's global pool every
    call left two more idle threads in the process (a review counted 4, 6, 8, 10 over four
    calls). After four more calls the process has no more threads than after the first."""
    def threads():
        return len(os.listdir("/proc/self/task"))

    def run():
        simulate_fmu(fmu_path, start_values={"scene": TINY_SCENE}, stop_time=20e-9,
                     output_interval=5e-9)

    def settled(limit):
        # a freed pool's threads exit on their own, shortly after fmi2FreeInstance
        deadline = time.time() + 5
        while threads() > limit and time.time() < deadline:
            time.sleep(0.05)
        return threads()

    run()
    time.sleep(1.0)  # the first run's pool winds down
    base = threads()
    for _ in range(4):
        run()
    assert settled(base) <= base, (threads(), base)


def test_a_null_out_pointer_is_an_error_naming_the_call(slave, unzipdir):
    """A NULL out pointer is fmi2Error with a message that names the function (a review found
    only "value is NULL")."""
    import ctypes

    s = slave(name="null-out")
    s.init(scene=TINY_SCENE)
    lib = ctypes.CDLL(str(pathlib.Path(unzipdir) / "binaries" / "linux64" / "ColdSprayImpact.so"))
    status = lib.fmi2GetBooleanStatus(ctypes.c_void_p(s.fmu.component), 3, None)
    assert status == fmi2Error
    assert "fmi2GetBooleanStatus: value is NULL" in s.messages(), s.messages()


def run_alone(slave, velocity):
    s = slave(name=f"alone-{velocity}")
    s.init(scene=TINY_SCENE, particle_velocity=velocity)
    s.run_to(TINY_END, H)
    return s.outputs()


def test_two_instances_do_not_interfere(slave):
    """Two instances stepped alternately in one process give the results of each run alone."""
    a, b = slave(name="a"), slave(name="b")
    a.init(scene=TINY_SCENE, particle_velocity=450.0)
    b.init(scene=TINY_SCENE, particle_velocity=550.0)
    for _ in range(int(round(TINY_END / H))):
        a.step(H)
        b.step(H)
    assert a.outputs() == run_alone(slave, 450.0)
    assert b.outputs() == run_alone(slave, 550.0)


def test_two_instances_in_threads(slave):
    """Two instances stepped at the same time from two threads give the results of each run
    alone (no shared state, no locks needed by the master)."""
    a, b = slave(name="ta"), slave(name="tb")
    a.init(scene=TINY_SCENE, particle_velocity=450.0)
    b.init(scene=TINY_SCENE, particle_velocity=550.0)
    errors = []

    def run(s):
        try:
            s.run_to(TINY_END, H)
        except Exception as e:  # reported below
            errors.append(e)

    threads = [threading.Thread(target=run, args=(s,)) for s in (a, b)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors
    assert a.outputs() == run_alone(slave, 450.0)
    assert b.outputs() == run_alone(slave, 550.0)


def test_reset_then_rerun_equals_fresh_run(slave):
    """fmi2Reset followed by the same run gives exactly a fresh instance's outputs."""
    s = slave()
    s.init(scene=TINY_SCENE, particle_velocity=520.0)
    s.run_to(TINY_END / 2, H)
    s.fmu.reset()
    s.init(scene=TINY_SCENE, particle_velocity=480.0)
    s.run_to(TINY_END, H)
    assert s.outputs() == run_alone(slave, 480.0)


def test_get_set_fmu_state_rolls_back_exactly(slave):
    """After fmi2SetFMUstate the FMU continues from the saved time and reproduces the outputs
    bit for bit; the saved time is enforced; the state also rescues an errored instance, and a
    state taken in the error state serializes but is refused by fmi2SetFMUstate."""
    s = slave()
    s.init(scene=TINY_SCENE)
    t1, t2 = 30e-9, 80e-9
    s.run_to(t1, H)
    saved = s.fmu.getFMUstate()
    s.run_to(t2, H)
    later = s.outputs()
    s.fmu.setFMUstate(saved)
    s.time = t1
    assert s.fmu.getRealStatus(fmi2LastSuccessfulTime) == pytest.approx(t1)
    s.run_to(t2, H)
    assert s.outputs() == later
    s.fmu.setFMUstate(saved)
    with pytest.raises(FMICallException):
        s.fmu.doStep(currentCommunicationPoint=t2, communicationStepSize=H)
    # in the error state a state can be taken and serialized (for inspection), not restored
    failed = s.fmu.getFMUstate()
    assert bytes(s.fmu.serializeFMUstate(failed)).startswith(b'{"format":"coldspray-fmu-state/')
    with pytest.raises(FMICallException):
        s.fmu.setFMUstate(failed)
    s.fmu.freeFMUstate(failed)
    s.fmu.setFMUstate(saved)  # allowed in the error state
    s.time = t1
    s.run_to(t2, H)
    assert s.outputs() == later
    s.fmu.freeFMUstate(saved)


def test_serialized_fmu_state_restores_in_another_instance(slave):
    """A serialized state (JSON) deserialized into a fresh instance continues exactly."""
    s = slave()
    s.init(scene=TINY_SCENE)
    t1, t2 = 30e-9, 80e-9
    s.run_to(t1, H)
    state = s.fmu.getFMUstate()
    data = s.fmu.serializeFMUstate(state)
    assert data.startswith(b'{"format":"coldspray-fmu-state/7"')
    s.fmu.freeFMUstate(state)
    s.run_to(t2, H)
    later = s.outputs()

    other = slave(name="other")
    restored = other.fmu.deSerializeFMUstate(data)
    other.fmu.setFMUstate(restored)
    other.fmu.freeFMUstate(restored)
    other.time = t1
    other.run_to(t2, H)
    assert other.outputs() == later


def _find_dict_with(node, keys):
    """The first dict (depth first) holding all of `keys`."""
    if isinstance(node, dict):
        if all(k in node for k in keys):
            return node
        children = node.values()
    elif isinstance(node, list):
        children = node
    else:
        return None
    for c in children:
        found = _find_dict_with(c, keys)
        if found is not None:
            return found
    return None


def test_tampered_serialized_state_is_an_error(slave):
    """fmi2DeSerializeFMUstate checks the solver state it reads (the passes write through
    per-slot pointers): a state with the right format and GUID but a reverse-pair slot out of
    range, or a per-particle array cut short, gives fmi2Error with a logged reason, and the
    instance goes on from its own state."""
    s = slave()
    s.init(scene=TINY_SCENE)
    s.run_to(20e-9, H)
    state = s.fmu.getFMUstate()
    data = json.loads(bytes(s.fmu.serializeFMUstate(state)))
    s.fmu.freeFMUstate(state)
    def neighbours(d):
        return _find_dict_with(d, ["start", "index", "rev"])

    def particles(d):
        return _find_dict_with(d, ["x0", "vol0", "mass"])

    assert neighbours(data) is not None and particles(data) is not None
    for what, edit in [
        ("reverse-pair", lambda d: neighbours(d)["rev"].__setitem__(0, 10**9)),
        ("particles.mass", lambda d: particles(d)["mass"].pop()),
    ]:
        bad = json.loads(json.dumps(data))
        edit(bad)
        other = slave(name="other-" + what)
        with pytest.raises(FMICallException):
            other.fmu.deSerializeFMUstate(json.dumps(bad).encode())
        assert "inconsistent" in other.messages() and what in other.messages(), other.messages()
    s.run_to(40e-9, H)
    assert s.get("impact_count") == 1


def test_resolution_out_of_range_is_an_error(slave):
    """`resolution` outside [4, 200] is refused by fmi2SetInteger itself (not only at
    fmi2ExitInitializationMode), naming the range; a good value then works."""
    s = slave()
    for bad in (0, 3, 201):
        with pytest.raises(FMICallException):
            s.set(resolution=bad)
        assert "[4, 200]" in s.messages()
        s.fmu.reset()
    s.init(scene=TINY_SCENE, resolution=6)
    s.run_to(10e-9, H)
    assert s.get("impact_count") == 1


def test_adhesion_parameters_out_of_range_are_errors(slave):
    """`adhesion_stress` outside [1e5, 1e11] Pa and `adhesion_energy_density` outside
    [0, 1e4] J/m2 (their declared ranges) are refused by fmi2SetReal itself with fmi2Error,
    the range logged; after fmi2Reset good values work."""
    s = slave()
    for name, bad, text in (
        ("adhesion_stress", 1e-300, "[1e5, 1e11]"),
        ("adhesion_stress", 2e11, "[1e5, 1e11]"),
        ("adhesion_energy_density", -1.0, "[0, 1e4]"),
        ("adhesion_energy_density", 2e4, "[0, 1e4]"),
    ):
        with pytest.raises(FMICallException) as e:
            s.set(**{name: bad})
        assert e.value.status == fmi2Error
        assert text in s.messages(), s.messages()
        s.fmu.reset()
    s.init(scene=TINY_SCENE, adhesion_stress=1e5, adhesion_energy_density=1e4)
    s.run_to(10e-9, H)
    assert s.get("impact_count") == 1


def test_logging_category_lists_change_only_those_categories(slave):
    """FMI 2.0 2.1.5: fmi2SetDebugLogging with a category list switches only the listed
    categories; switching logStatusWarning off leaves logEvents on."""
    s = slave(name="listed")
    s.fmu.setDebugLogging(True, ["logEvents"])
    s.fmu.setDebugLogging(False, ["logStatusWarning"])
    s.init(scene=TINY_SCENE)
    s.step(H)
    assert any(cat == "logEvents" and "impact 1 starts" in m for _, cat, m in s.log)
    q = slave(name="unlisted")
    q.fmu.setDebugLogging(True, [])
    q.fmu.setDebugLogging(False, ["logEvents"])
    q.init(scene=TINY_SCENE)
    q.step(H)
    assert "impact 1 starts" not in q.messages()


@pytest.mark.parametrize(
    "name,value,hint",
    [
        ("particle_diameter", -1e-6, "> 0"),
        ("particle_diameter", math.nan, "> 0"),
        ("particle_velocity", 0.0, "> 0"),
        ("particle_temperature", 2000.0, "melting point"),
    ],
)
def test_bad_input_is_an_error_then_reset_and_good_run(slave, name, value, hint):
    """A bad input (negative or NaN diameter, zero velocity, temperature above the copper
    particle's melting point 1356 K) gives fmi2Error with a logged message naming the variable
    and its range, without a crash; after fmi2Reset a good run works."""
    s = slave()
    s.fmu.setupExperiment(startTime=0.0)
    with pytest.raises(FMICallException) as e:
        s.set(scene=TINY_SCENE, **{name: value})
        s.fmu.enterInitializationMode()
        s.fmu.exitInitializationMode()
    assert e.value.status == fmi2Error
    msg = s.messages()
    assert name in msg and hint in msg, msg
    s.fmu.reset()
    s.init(scene=TINY_SCENE)
    s.run_to(10e-9, H)
    assert s.get("impact_count") == 1


def test_bad_input_during_stepping(slave):
    """Inputs set between steps are checked at once: zero velocity and a temperature above the
    melting point give fmi2Error naming the variable; fmi2Reset recovers."""
    s = slave()
    s.init(scene=TINY_SCENE)
    s.run_to(5e-9, H)
    with pytest.raises(FMICallException):
        s.set(particle_velocity=0.0)
    assert "particle_velocity" in s.messages()
    s.fmu.reset()
    s.init(scene=TINY_SCENE)
    s.run_to(5e-9, H)
    with pytest.raises(FMICallException):
        s.set(particle_temperature=1500.0)
    assert "particle_temperature" in s.messages() and "melting point" in s.messages()
    s.fmu.reset()
    s.init(scene=TINY_SCENE)
    s.run_to(5e-9, H)


def test_simulate_fmu_with_bad_start_value_raises(fmu_path):
    """simulate_fmu with a negative velocity start value raises FMICallException, no crash."""
    with pytest.raises(FMICallException):
        simulate_fmu(fmu_path, start_values={"particle_velocity": -3.0}, stop_time=10e-9)


def test_do_step_time_rules_and_status(slave):
    """t must continue where the last step ended, h > 0, the stop time is not passed;
    fmi2Terminated and fmi2LastSuccessfulTime report the progress."""
    s = slave()
    s.init(scene=TINY_SCENE, stop=10e-9)
    s.run_to(5e-9, H)
    assert s.fmu.getBooleanStatus(fmi2Terminated) is False
    assert s.fmu.getRealStatus(fmi2LastSuccessfulTime) == pytest.approx(5e-9)
    with pytest.raises(FMICallException):
        s.fmu.doStep(currentCommunicationPoint=7e-9, communicationStepSize=H)
    assert "must equal" in s.messages()

    s.fmu.reset()
    s.init(scene=TINY_SCENE, stop=10e-9)
    with pytest.raises(FMICallException):
        s.fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=0.0)
    assert "> 0" in s.messages()

    s.fmu.reset()
    s.init(scene=TINY_SCENE, stop=10e-9)
    s.step(4e-9)  # variable communication steps
    s.step(6e-9)
    assert s.fmu.getBooleanStatus(fmi2Terminated) is True
    with pytest.raises(FMICallException):
        s.step(H)
    assert "stop time" in s.messages()


def test_fmpy_last_step_from_a_late_start_time(fmu_path):
    """From a start time far from 0, fmpy takes a grid point within its isclose (relative 1e-9
    of the time) of the stop time for the stop time and steps to it unclipped, past the stop by
    more than the experiment's 1e-9: the FMU takes that last step (fmi2Warning, logged) instead
    of failing it; a step that starts at the stop time is still refused (the test above)."""
    stop = 1.0 + 11.5e-9
    messages = []
    result = simulate_fmu(
        fmu_path,
        start_time=1.0,
        stop_time=stop,
        output_interval=3e-9,
        start_values={"scene": TINY_SCENE},
        output=["impact_count"],
        debug_logging=True,
        logger=lambda *args: messages.append(args[-1].decode()
                                             if isinstance(args[-1], bytes) else str(args[-1])),
    )
    # fmpy's grid: 1, 1 + 3, 6, 9 ns, then 1 + 12 ns (0.5 ns past the stop, within 1e-9 of 1 s)
    assert len(result["time"]) == 5
    assert result["time"][-1] == pytest.approx(stop, rel=1e-9)
    assert result["time"][-1] > stop
    assert any("past the stop time" in m for m in messages), messages


def test_unavailable_status_is_discard_and_the_run_goes_on(slave):
    """A status the FMU cannot give (a pending step's: it never has one) is fmi2Discard with a
    logged reason (FMI 2.0 2.1.3), not fmi2Error: the next step goes on from where it was."""
    s = slave(name="discarding", logging_on=True)
    s.init(scene=TINY_SCENE, stop=10e-9)
    s.run_to(2e-9, H)
    for get in (s.fmu.getRealStatus, s.fmu.getIntegerStatus, s.fmu.getStringStatus):
        with pytest.raises(FMICallException) as e:
            get(fmi2PendingStatus)
        assert e.value.status == fmi2Discard
    assert any(
        st == fmi2Discard and cat == "logStatusDiscard" and "pending" in m for st, cat, m in s.log
    ), s.messages()
    assert s.fmu.getRealStatus(fmi2LastSuccessfulTime) == pytest.approx(2e-9)
    s.run_to(4e-9, H)
    assert s.fmu.getRealStatus(fmi2LastSuccessfulTime) == pytest.approx(4e-9)


@pytest.mark.parametrize("logging_on", [True, False])
def test_setting_without_effect_is_logged_as_a_warning(slave, logging_on):
    """The tiny scene's rigid wall with adhesion left on (the default): initialization
    succeeds, returns fmi2Warning (not fmi2OK) and logs, under logStatusWarning with status
    fmi2Warning, that adhesion has no effect there; with adhesion off it returns fmi2OK.
    The warning is logged with debug logging off too (FMI 2.0 2.1.3: fmi2Warning means the
    logger was called)."""
    s = slave(name="warned", logging_on=logging_on)
    s.fmu.setupExperiment(startTime=0.0)
    s.set(scene=TINY_SCENE)
    s.fmu.enterInitializationMode()
    assert s.fmu.exitInitializationMode() == fmi2Warning
    assert any(
        st == fmi2Warning and cat == "logStatusWarning" and "effects.adhesion" in m and "rigid" in m
        for st, cat, m in s.log
    ), s.messages()
    # the next call does not warn: fmi2OK (fmpy's doStep drops the status: the raw call)
    assert s.fmu.fmi2DoStep(s.fmu.component, 0.0, H, 1) == fmi2OK
    q = slave(name="unwarned", logging_on=logging_on)
    q.fmu.setupExperiment(startTime=0.0)
    q.set(scene=TINY_SCENE, effect_adhesion=False)
    q.fmu.enterInitializationMode()
    assert q.fmu.exitInitializationMode() == fmi2OK
    assert "no effect" not in q.messages()


def test_explicit_parameters_win_over_the_scene_text(slave):
    """Parameters set explicitly win over the `scene` text (which supplies everything else),
    and fmi2ExitInitializationMode logs a warning naming each key the text sets otherwise;
    a key the text sets to the parameter's own value is not named."""
    s = slave(name="overridden", logging_on=True)
    s.set(resolution=20, substrate_kind="rigid", end_time=150e-9)
    s.init(scene='[numerics]\nresolution = 6\nend_time = 150e-9\n[substrate]\nkind = "sph"\n')
    assert (s.get("resolution"), s.get("substrate_kind")) == (20, "rigid")
    warnings = [m for _, cat, m in s.log if cat == "logStatusWarning"]
    for name, key in [("resolution", "numerics.resolution"), ("substrate_kind", "substrate.kind")]:
        assert any(f"parameter {name} =" in m and key in m for m in warnings), warnings
    assert not any("numerics.end_time" in m for m in warnings), warnings


def test_a_parameter_set_to_its_start_value_is_replaced_with_a_warning(slave):
    """A parameter set to its start value counts as not set (importers set every parameter
    to its start value): the scene text's value is used, and fmi2ExitInitializationMode
    returns fmi2Warning and logs that it replaced the parameter (debug logging off); a
    parameter set to its start value that nothing replaces is not named."""
    s = slave(name="start-valued")
    s.set(resolution=12, substrate_material="Cu-OFHC", end_time=150e-9)
    s.fmu.setupExperiment(startTime=0.0)
    s.set(scene=TINY_SCENE)
    s.fmu.enterInitializationMode()
    assert s.fmu.exitInitializationMode() == fmi2Warning
    assert s.get("resolution") == 6
    warnings = [m for st, cat, m in s.log if st == fmi2Warning and cat == "logStatusWarning"]
    assert any(
        "parameter resolution was set to its start value 12" in m and "numerics.resolution = 6" in m
        for m in warnings
    ), warnings
    assert not any("substrate_material" in m for m in warnings), warnings
    assert not any("end_time" in m for m in warnings), warnings


@pytest.mark.parametrize("logging_on", [False, True])
def test_reset_restores_the_logging_of_instantiate(slave, logging_on):
    """fmi2Reset returns to the state after fmi2Instantiate: debug logging switched the other
    way by fmi2SetDebugLogging is back to instantiate's loggingOn (events logged or not)."""
    s = slave(name=f"reset-logging-{logging_on}", logging_on=logging_on)
    s.fmu.setDebugLogging(not logging_on, [])
    s.fmu.reset()
    s.init(scene=TINY_SCENE)
    s.step(H)
    assert ("impact 1 starts" in s.messages()) == logging_on, s.messages()


def test_events_are_logged_only_when_enabled(slave):
    """With loggingOn the start of an impact is logged under logEvents; without it, not."""
    quiet = slave(name="quiet")
    quiet.init(scene=TINY_SCENE)
    quiet.step(H)
    assert "impact 1 starts" not in quiet.messages()
    loud = slave(name="loud", logging_on=True)
    loud.init(scene=TINY_SCENE)
    loud.step(H)
    assert any(cat == "logEvents" and "impact 1 starts" in m for _, cat, m in loud.log)
