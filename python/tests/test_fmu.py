"""`shhs fmu` checked by an importer nobody here wrote: FMPy validates every exported
model description (FMI 2.0 and 3.0) and simulates the units, model exchange under its
CVode and co-simulation with our Rodas4 inside, against `shhs simulate`'s CSV."""

import ctypes
import pathlib
import shutil
import subprocess

import numpy as np
import pandas as pd
import pytest

import fmpy
from fmpy.validation import validate_fmu

ROOT = pathlib.Path(__file__).resolve().parents[2]
EXAMPLES = sorted((ROOT / "models/examples").glob("*.shhs"))


def export(cli, model, out, *args):
    run = subprocess.run([cli, "fmu", str(model), "-o", str(out), *args], capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    return out


def reference(cli, tmp_path, model, *args):
    """`shhs simulate`'s CSV as a frame, its columns by name without their units."""
    out = tmp_path / "ref.csv"
    run = subprocess.run([cli, "simulate", str(model), "-o", str(out), *args], capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    frame = pd.read_csv(out)
    frame.columns = [c.split(" [")[0] for c in frame.columns]
    return frame


def worst(result, ref, times=None):
    """The largest difference of any output at the reference's times, relative to that
    output's largest magnitude over the run; and the output."""
    times = ref["t"].to_numpy() if times is None else times
    out = (0.0, None)
    for name in result.dtype.names[1:]:
        b = np.interp(times, ref["t"], ref[name])
        a = np.interp(times, result["time"], result[name])
        scale = max(np.abs(ref[name]).max(), 1e-300)
        e = np.abs(a - b).max() / scale if np.abs(ref[name]).max() > 0 else np.abs(a).max()
        if e > out[0]:
            out = (e, name)
    return out


VERSIONS = ["2", "3"]


@pytest.mark.parametrize("fmi", VERSIONS, ids=lambda v: f"fmi{v}")
@pytest.mark.parametrize("model", EXAMPLES, ids=lambda p: p.stem)
def test_every_example_is_a_valid_fmu_that_agrees_with_simulate(cli, tmp_path, model, fmi):
    fmu = export(cli, model, tmp_path / f"{model.stem}.fmu", "--fmi", fmi)
    assert validate_fmu(str(fmu)) == []
    md = fmpy.read_model_description(str(fmu), validate=True)
    assert md.fmiVersion == f"{fmi}.0"
    stop = float(md.defaultExperiment.stopTime)
    dt = stop / 200
    every = ["--every", f"{dt!r}"]
    # Co-simulation at our tolerance: the communication points are the run's stops, and
    # the step carried across them, so the FMU's steps are `simulate`'s.
    ref = reference(cli, tmp_path, model, "--method", "rodas4", "--rtol", "1e-8", *every)
    cs = fmpy.simulate_fmu(str(fmu), fmi_type="CoSimulation", relative_tolerance=1e-8, output_interval=dt)
    e, name = worst(cs, ref)
    assert e < 1e-9, f"co-simulation: `{name}` differs by {e:.2e} of its range"
    # Model exchange under FMPy's CVode, both tight: two integrators, one solution.
    # CVode takes at most 500 steps between output points: the RLC's ringing at 1e-10
    # takes more in `dt`, so its outputs are ten times as dense.
    ref = reference(cli, tmp_path, model, "--method", "rodas4", "--rtol", "1e-11", "--atol", "1e-14", *every)
    me = fmpy.simulate_fmu(
        str(fmu), fmi_type="ModelExchange", relative_tolerance=1e-10, output_interval=dt / 10, record_events=False
    )
    e, name = worst(me, ref)
    assert e < 1e-6, f"model exchange: `{name}` differs by {e:.2e} of its range"


@pytest.fixture(scope="module", params=VERSIONS, ids=lambda v: f"fmi{v}")
def hybrid_fmu(tmp_path_factory, request):
    out = tmp_path_factory.mktemp("fmu") / "shhs.fmu"
    return export(str(ROOT / "target/release/shhs"), ROOT / "models/shhs.shhs", out, "--fmi", request.param)


def test_the_hybrid_over_the_udds_in_co_simulation_is_simulates_run(cli, tmp_path, hybrid_fmu):
    assert validate_fmu(str(hybrid_fmu)) == []
    ref = reference(cli, tmp_path, "models/shhs.shhs", "--method", "rodas4", "--rtol", "1e-8")
    cs = fmpy.simulate_fmu(str(hybrid_fmu), fmi_type="CoSimulation", relative_tolerance=1e-8, output_interval=1.0)
    assert cs["time"][-1] == 1369.0
    e, name = worst(cs, ref)
    assert e < 1e-9, f"`{name}` differs by {e:.2e} of its range"


def test_the_hybrid_over_the_udds_in_model_exchange_under_cvode(cli, tmp_path, hybrid_fmu):
    ref = reference(cli, tmp_path, "models/shhs.shhs", "--method", "rodas4", "--rtol", "1e-10", "--atol", "1e-13",
                    "--every", "0.1")
    # CVode takes at most 500 steps between output points: 0.1 s apart, they suffice.
    me = fmpy.simulate_fmu(str(hybrid_fmu), fmi_type="ModelExchange", relative_tolerance=1e-10, output_interval=0.1,
                           record_events=False)
    assert me["time"][-1] == pytest.approx(1369.0)
    # The cycle's results (efficiencies, energies, the trace miss, what every output ends
    # at) agree to 1e-6 of each output's range.
    end = np.array([ref["t"].iloc[-1]])
    e, name = worst(me, ref, end)
    assert e < 1e-6, f"at the end, `{name}` differs by {e:.2e} of its range"
    # The trajectories agree to 1e-3 of each output's range. Not to 1e-6: at t = 591.9 s
    # a valve's transient makes the model's own solution move by 2e-3 of p_motor's range
    # between rtol 1e-9 and 1e-10, so no integrator's value there means more.
    e, name = worst(me, ref)
    assert e < 1e-3, f"`{name}` differs by {e:.2e} of its range"


@pytest.mark.parametrize("fmi", VERSIONS, ids=lambda v: f"fmi{v}")
@pytest.mark.parametrize("kind", ["CoSimulation", "ModelExchange"])
def test_parameters_set_by_the_importer_are_the_models(cli, tmp_path, fmi, kind):
    fmu = export(cli, "models/examples/rc.shhs", tmp_path / "rc.fmu", "--fmi", fmi)
    r = fmpy.simulate_fmu(str(fmu), fmi_type=kind, start_values={"R": 4.0}, relative_tolerance=1e-10,
                          output_interval=0.05)
    # v = exp(-t / RC), RC = 4 s now.
    assert np.max(np.abs(r["v"] - np.exp(-r["time"] / 4.0))) < 1e-8


@pytest.mark.parametrize("fmi", VERSIONS, ids=lambda v: f"fmi{v}")
def test_a_value_the_model_refuses_is_an_fmi_error_that_says_why(cli, tmp_path, fmi):
    fmu = export(cli, "models/examples/rc.shhs", tmp_path / "rc.fmu", "--fmi", fmi)
    said = []

    def logger(*args):
        # FMI 2.0: (environment, instance, status, category, message); 3.0: no instance.
        said.append(args[-1].decode())

    with pytest.raises(Exception, match=f"fmi{fmi}ExitInitializationMode"):
        fmpy.simulate_fmu(str(fmu), fmi_type="CoSimulation", start_values={"C": -1.0}, logger=logger)
    assert any("`cap` is -1" in m and "must be positive" in m for m in said), said


def test_an_fmi3_unit_lists_its_time_and_event_indicators_as_variables(cli, tmp_path):
    fmu = export(cli, "models/examples/rlc.shhs", tmp_path / "rlc.fmu", "--fmi", "3")
    md = fmpy.read_model_description(str(fmu), validate=True)
    by_name = {v.name: v for v in md.modelVariables}
    assert by_name["time"].causality == "independent"
    assert [e.variable.name for e in md.eventIndicators] == ["eventIndicator[1]"]
    # Each derivative names its state by value reference.
    assert by_name["der(cap.q)"].derivative is by_name["cap.q"]
    # The runtime serves the event indicator as a variable and through
    # fmi3GetEventIndicators, the same number.
    from fmpy.fmi3 import FMU3Model
    unzipped = fmpy.extract(str(fmu))
    try:
        m = FMU3Model(guid=md.guid, unzipDirectory=unzipped, modelIdentifier=md.modelExchange.modelIdentifier)
        m.instantiate()
        m.enterInitializationMode(startTime=0.0)
        m.exitInitializationMode()
        m.enterContinuousTimeMode()
        m.setTime(0.5)
        g = (ctypes.c_double * 1)()
        m.getEventIndicators(g, 1)
        [v] = m.getFloat64([by_name["eventIndicator[1]"].valueReference])
        assert v == g[0] != 0.0
        assert m.getFloat64([by_name["time"].valueReference]) == [0.5]
        assert m.getNumberOfContinuousStates() == 2
        m.terminate()
        m.freeInstance()
    finally:
        shutil.rmtree(unzipped, ignore_errors=True)


def test_values_given_at_export_are_the_fmus_defaults(cli, tmp_path):
    fmu = export(cli, "models/examples/rc.shhs", tmp_path / "rc.fmu", "--set", "R=500 mohm")
    md = fmpy.read_model_description(str(fmu))
    assert {v.name: v.start for v in md.modelVariables}["R"] == "0.5"


def test_what_an_fmu_cannot_carry_is_refused_at_export(cli, tmp_path):
    def refused(*args):
        run = subprocess.run([cli, "fmu", *args], capture_output=True, text=True)
        assert run.returncode == 2, run
        return run.stderr

    assert "FMI versions are 2 and 3" in refused("models/examples/rc.shhs", "-o", str(tmp_path / "x.fmu"), "--fmi", "4")
    assert "leave out --backward" in refused("models/shhs.shhs", "-o", str(tmp_path / "x.fmu"), "--backward")
    assert "a file this run reads" in refused("models/examples/rc.shhs", "-o", "models/examples/rc.shhs")
    assert not (tmp_path / "x.fmu").exists()


@pytest.mark.parametrize("fmi", VERSIONS, ids=lambda v: f"fmi{v}")
def test_an_instantiation_for_another_model_is_refused_and_says_why(cli, tmp_path, fmi):
    fmu = export(cli, "models/examples/rc.shhs", tmp_path / "rc.fmu", "--fmi", fmi)
    md = fmpy.read_model_description(str(fmu))
    said = []

    def logger(*args):
        said.append(args[-1].decode())

    unzipped = fmpy.extract(str(fmu))
    try:
        wrong = "{00000000-0000-0000-0000-000000000000}"
        if fmi == "2":
            from fmpy.fmi2 import FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE

            slave = FMU2Slave(guid=wrong, unzipDirectory=unzipped, modelIdentifier=md.coSimulation.modelIdentifier)
            callbacks = fmi2CallbackFunctions()
            callbacks.logger = fmi2CallbackLoggerTYPE(logger)
            with pytest.raises(Exception, match="instantiate"):
                slave.instantiate(callbacks=callbacks)
        else:
            from fmpy.fmi3 import FMU3Slave

            slave = FMU3Slave(guid=wrong, unzipDirectory=unzipped, modelIdentifier=md.coSimulation.modelIdentifier)
            with pytest.raises(Exception, match="instantiate"):
                slave.instantiate(logMessage=logger)
        assert any("different exports" in m for m in said), said
    finally:
        shutil.rmtree(unzipped, ignore_errors=True)


def test_a_model_that_nests_20000_deep_exports_and_instantiates(cli, tmp_path, deep_model):
    # The export and the unit's instantiation (which compiles the model in the importer's
    # thread) overflowed their stacks and aborted; y = 2 from the start.
    fmu = export(cli, deep_model, tmp_path / "long.fmu")
    result = fmpy.simulate_fmu(str(fmu), stop_time=1.0, fmi_type="CoSimulation", output=["y"])
    assert np.all(result["y"] == 2.0)
