"""The Python package against closed forms, the command line's own CSV, and its errors."""

import csv
import math
import subprocess
import threading

import numpy as np
import pytest

import shhs


def rc():
    return shhs.load("models/examples/rc.shhs")


def test_rc_discharge_follows_the_closed_form():
    r = rc().simulate(t_end="2 s", method="rodas4", rtol=1e-10, atol=1e-14)
    t, v = r.time, r["v"]
    assert t[0] == 0.0 and t[-1] == 2.0
    # v = q/C = exp(-t / RC), RC = 2 s.
    assert np.max(np.abs(v - np.exp(-t / 2.0))) < 1e-8
    # The heat is what the capacitor lost: (1 - exp(-2t/RC)) / 2 J.
    assert abs(r["E_heat"][-1] - 0.5 * (1 - math.exp(-2.0))) < 1e-8


def test_a_run_sets_parameters_without_recompiling_and_checks_their_units():
    m = rc()
    for value, rc_time in [("0.5 ohm", 0.5), (8.0, 8.0)]:
        r = m.simulate(t_end=2.0, method="rodas4", rtol=1e-10, atol=1e-14, R=value)
        assert abs(r["v"][-1] - math.exp(-2.0 / rc_time)) < 1e-8
    with pytest.raises(ValueError, match="is in"):
        m.simulate(t_end=1.0, R="3 s")
    with pytest.raises(ValueError, match="did you mean `R`"):
        m.simulate(t_end=1.0, RR=3.0)
    with pytest.raises(ValueError, match="method `euler`"):
        m.simulate(t_end=1.0, method="euler")
    with pytest.raises(ValueError, match="must be positive"):
        m.simulate(t_end="-1 s")


def test_the_model_describes_itself():
    m = rc()
    assert m.name == "RcDischarge"
    params = {p["name"]: p for p in m.parameters}
    assert params["R"]["value"] == 2.0 and params["C"]["value"] == 1.0
    assert [s["name"] for s in m.states] == ["cap.q", "E_heat"]
    assert {o["name"]: o["unit"] for o in m.outputs}["v"]
    assert "cap.q" in m.equations()
    assert m.graph().startswith("digraph")
    hybrid = shhs.load("models/shhs.shhs")
    designs = {p["name"]: p["design"] for p in hybrid.parameters if p["design"]}
    assert set(designs) >= {"V_a", "P0"}
    lo, hi, step = designs["V_a"]
    assert lo < hi and step > 0


def cli_csv(cli, tmp_path, *args):
    out = tmp_path / "run.csv"
    subprocess.run([cli, "simulate", *args, "-o", str(out), "--every", "step"],
                   check=True, capture_output=True)
    with open(out) as f:
        rows = [r for r in csv.reader(f) if not r[0].startswith("#")]
    header = [h.rsplit(" [", 1)[0] for h in rows[0]]
    return header, np.array([[float(v) for v in r] for r in rows[1:]])


@pytest.mark.parametrize("args,kwargs", [
    (["models/examples/rc.shhs", "--method", "rodas4"], dict(method="rodas4")),
    (["models/shhs.shhs", "--cycle", "udds"], dict(cycle="udds")),
    (["models/shhs.shhs", "--backward", "--cycle", "hwfet"], dict(cycle="hwfet")),
])
def test_the_numbers_equal_the_command_lines_csv_exactly(cli, tmp_path, args, kwargs):
    header, table = cli_csv(cli, tmp_path, *args)
    m = shhs.load(args[0], backward="--backward" in args)
    r = m.simulate(**kwargs)
    assert header == ["t"] + r.columns[1:]
    assert table.shape == r.to_numpy().shape
    # The CSV writes the shortest text that reads back as the same f64.
    assert np.array_equal(table, r.to_numpy(), equal_nan=True)


def test_pandas_frame_has_time_index_and_units():
    df = rc().simulate(t_end=1.0).to_pandas()
    assert df.index.name == "t"
    assert list(df.columns) == ["cap.q", "E_heat", "v", "i"]
    assert df.attrs["units"]["t"] == "s" and df.attrs["units"]["E_heat"] == "J"


def test_the_summary_and_audit_are_the_command_lines_json(cli):
    r = shhs.load("models/shhs.shhs").simulate(audit=True)
    out = subprocess.run([cli, "simulate", "models/shhs.shhs", "--audit", "--format", "json"],
                         check=True, capture_output=True, text=True).stdout
    import json
    theirs = json.loads(out)
    assert set(r.summary) == set(theirs)
    for key in ("final_integrals_SI", "ratios", "fuel", "trace_miss_m_per_s", "steps"):
        assert r.summary[key] == theirs[key], key
    assert r.audit is not None and r.audit == theirs["audit"]
    assert abs(r.audit["residual_relative"]) < 1e-6


def test_model_errors_carry_structured_diagnostics():
    with pytest.raises(shhs.ModelError) as e:
        shhs.load("tests/errors/follow-demand-range.shhs")
    d = e.value.diagnostics
    assert [x["code"] for x in d] == ["shhs::dimension-mismatch", "shhs::bad-follow"]
    assert "`mni`" in d[1]["message"]
    assert all(x["file"].endswith("follow-demand-range.shhs") for x in d)
    # Both are on the `follow` statement, line 12; the columns are where each label is.
    assert [x["line"] for x in d] == [12, 12]
    assert all(isinstance(x["column"], int) and x["column"] > 1 for x in d)
    assert "2 errors in" in str(e.value)
    with pytest.raises(ValueError, match="no such file"):
        shhs.load("models/nothing-here.shhs")
    with pytest.raises(ValueError, match="has no parameter `Q`"):
        shhs.load("models/examples/rc.shhs", set={"Q": 1})


def test_a_numerical_failure_raises_with_when_where_and_the_partial_result():
    m = shhs.load("tests/models/blow-up.shhs")
    with pytest.raises(shhs.SimulationError) as e:
        m.simulate(t_end=2.0)
    err = e.value
    assert err.state == "mass.p" and err.element == "mass"
    assert 0.9 < err.time <= 1.0
    part = err.partial
    assert len(part.time) > 10 and part.time[-1] <= err.time
    # p = 1/(1 - t) before the blow-up.
    t, p = part.time, part["mass.p"]
    ok = t < 0.9
    assert np.max(np.abs(p[ok] - 1 / (1 - t[ok])) / p[ok]) < 1e-4


def test_one_compiled_model_runs_on_several_threads_alike():
    m = shhs.load("models/shhs.shhs")
    results = [None] * 3

    def run(k):
        results[k] = m.simulate(t_end="200 s").to_numpy()

    threads = [threading.Thread(target=run, args=(k,)) for k in range(3)]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    assert all(np.array_equal(results[0], r) for r in results[1:])


def test_a_model_with_names_of_its_own_is_optimised_from_its_own_roles(tmp_path):
    # tests/models/heater.shhs declares its study's energies and its current limit: the
    # optimum is on that limit, Rs* = 3 ohm, and a parameter file's design is set beside.
    (tmp_path / "guess.params").write_text("Rs = 5 ohm\n")
    m = shhs.load("tests/models/heater.shhs")
    o = m.optimize(t_end="1 s", progress=False, compare_with=str(tmp_path / "guess.params"))
    assert abs(o.design["Rs"] - 3.0) < 1e-2, o
    names = [d["name"] for d in o.summary["designs"]]
    assert names == ["start", "guess", "BFGS optimum"], names
    guess = o.summary["designs"][1]
    assert guess["design"]["Rs"] == 5.0 and abs(guess["eta_EE"] - 1 / 6) < 1e-3


def test_optimize_finds_the_dividers_optimum_known_by_hand(tmp_path):
    # eta = R2/(R1 + R2) grows as R1 shrinks, until max(i) <= 2.5 A holds it at
    # R1* = V/I_max - R2 = 3 ohm.
    m = shhs.load("tests/models/divider.shhs")
    o = m.optimize(t_end="1 s", limit="max(i) <= 2.5 A", acc_mass=0,
                   history=str(tmp_path / "history.csv"))
    assert 3.0 - 1e-6 <= o.design["R1"] <= 3.0 + 3e-3, o
    assert list(o.history.columns[:4]) == ["iteration", "evaluations", "trials", "merit"]
    assert abs(o.history["eta_EE"].iloc[-1] - 0.25) < 1e-3
    assert "BFGS iterations" in o.report
    assert (tmp_path / "history.csv").exists()
    # The summary is `shhs optimize --format json`'s: its best search's iterates are the history.
    assert o.summary["command"] == "optimize"
    best = next(x for x in o.summary["searches"] if x["best"])
    assert [it["design"]["R1"] for it in best["iterations"]] == list(o.history["R1 [SI]"])


def test_sweep_rows_equal_the_command_lines_file(cli, tmp_path):
    ours, theirs = tmp_path / "py.csv", tmp_path / "cli.csv"
    m = shhs.load("models/shhs.shhs")
    df = m.sweep(str(ours), var="V_a=8L..12L:4L", t_end="100 s")
    subprocess.run([cli, "sweep", "models/shhs.shhs", "--var", "V_a=8L..12L:4L",
                    "--t-end", "100s", "-o", str(theirs)], check=True, capture_output=True)
    import pandas as pd
    cli_rows = pd.read_csv(theirs)
    assert len(df) == 2 and list(df["V_a [SI]"]) == [0.008, 0.012]
    assert df.equals(cli_rows)
    assert "best designs" in df.attrs["report"]
    with pytest.raises(ValueError, match="a sweep needs a grid step"):
        m.sweep(str(tmp_path / "x.csv"), var="V_a=8L..12L")
    with pytest.raises(TypeError, match="progress="):
        m.sweep(str(tmp_path / "x.csv"), var="V_a=8L..12L:4L", progress="yes")
    with pytest.raises(ValueError, match="a file this run reads"):
        m.sweep("models/shhs.shhs", var="V_a=8L..12L:4L")


def test_a_sweeps_progress_is_told_to_a_callback_in_order_and_its_exception_raised(tmp_path, capfd):
    m = shhs.load("tests/models/divider.shhs")
    told = []
    df = m.sweep(str(tmp_path / "a.csv"), var="R1=1..8:1", t_end="1 s", acc_mass=0, threads=2,
                 progress=lambda done, total: told.append((done, total)))
    assert told == [(k, 8) for k in range(1, 9)]
    assert len(df) == 8
    # The callback replaces the progress on stderr; False silences it.
    assert "designs/s, ETA" not in capfd.readouterr().err
    m.sweep(str(tmp_path / "b.csv"), var="R1=1..8:1", t_end="1 s", acc_mass=0, progress=False)
    assert "designs/s, ETA" not in capfd.readouterr().err
    m.sweep(str(tmp_path / "c.csv"), var="R1=1..8:1", t_end="1 s", acc_mass=0)
    assert "sweep: 8/8 designs" in capfd.readouterr().err
    m.sweep(str(tmp_path / "e.csv"), var="R1=1..8:1", t_end="1 s", acc_mass=0, progress=True)
    bar = capfd.readouterr().err
    assert "sweep: 100%" in bar and "8/8" in bar, bar

    # An exception stops the calls and is the sweep's; the rows done are kept, and a
    # resumed sweep finishes the grid.
    calls = []

    def fails(done, total):
        calls.append(done)
        if done == 3:
            raise KeyError("stop here")

    with pytest.raises(KeyError, match="stop here"):
        m.sweep(str(tmp_path / "d.csv"), var="R1=1..8:1", t_end="1 s", acc_mass=0, threads=1, progress=fails)
    assert calls == [1, 2, 3]
    assert not (tmp_path / "d.csv").exists()
    kept = (tmp_path / "d.csv.partial").read_text().splitlines()
    assert len([r for r in kept if r and not r.startswith("#")]) == 1 + 3  # the column names, 3 rows
    df = m.sweep(str(tmp_path / "d.csv"), var="R1=1..8:1", t_end="1 s", acc_mass=0, resume=True)
    assert len(df) == 8 and "5 resumed" not in df.attrs["report"] and "3 resumed" in df.attrs["report"]


def test_a_sweeps_verify_rescores_its_best_with_the_model_as_written_as_the_cli(cli, tmp_path):
    # The reduced model (oil held quasi-static) searches; the model as written gives the
    # verdict. Python's verified designs equal `shhs sweep --verify`'s lines.
    words = ["--var", "V_a=8L..16L:4L", "--t-end", "100s"]
    done = subprocess.run([cli, "sweep", "models/shhs.shhs", "--quasi-static", "*.oil", *words,
                           "--verify", "2", "-o", str(tmp_path / "cli.csv")],
                          check=True, capture_output=True, text=True)
    lines = [l.split() for l in done.stdout.splitlines() if l.startswith("  #") and " as written " in l]
    m = shhs.load("models/shhs.shhs", quasi_static="*.oil")
    df = m.sweep(str(tmp_path / "py.csv"), var="V_a=8L..16L:4L", t_end="100 s", verify=2, progress=False)
    verified = df.attrs["verified"]
    assert len(verified) == len(lines) == 2
    for v, l in zip(verified, lines):
        assert l[0] == f"#{v['index']}"
        assert l[1:3] == ["searched", f"{v['quasi_static']:.6f}"]
        assert l[3:6] == ["as", "written", f"{v['full']:.6f}"]
        assert (l[7] == "feasible") == v["feasible"] and v["feasible"] == (v["why"] == [])
        # The search's objective is the reduced model's row; the verdict differs from it.
        row = df[df["index"] == v["index"]].iloc[0]
        assert row["objective"] == pytest.approx(v["quasi_static"], rel=1e-12)
        assert 0 < v["eta"] < 1
    assert "again with the model as written" in df.attrs["report"]
    with pytest.raises(ValueError, match="quasi_static or backward=True"):
        shhs.load("models/shhs.shhs").sweep(str(tmp_path / "x.csv"), var="V_a=8L..16L:4L", verify=1)


def test_studies_search_backward_and_verify_as_written_as_the_cli(cli, tmp_path):
    # The backward evaluation searches the sized cart; its 8 feasible rows are simulated
    # again as written (the default 10 at most), with the command line's verdicts.
    cart = "tests/models/sized-cart.shhs"
    done = subprocess.run([cli, "sweep", cart, "--backward", "-o", str(tmp_path / "cli.csv")],
                          check=True, capture_output=True, text=True)
    lines = [l.split() for l in done.stdout.splitlines() if l.startswith("  #") and " as written " in l]
    m = shhs.load(cart, backward=True)
    df = m.sweep(str(tmp_path / "py.csv"), progress=False)
    verified = df.attrs["verified"]
    assert len(verified) == len(lines) == 8
    for v, l in zip(verified, lines):
        assert l[0] == f"#{v['index']}" and l[5] == f"{v['full']:.6f}"
    # The optimum (on the trace bound, between the sweep's 140 N and 160 N), checked as written.
    o = m.optimize(progress=False)
    best = next(d for d in o.summary["designs"] if d["name"] == "BFGS optimum")
    assert 140 < best["design"]["F_max"] < 160
    [checked] = o.summary["verified"]
    assert checked["label"] == "BFGS optimum"
    assert checked["as_written"]["design"] == best["design"]


def test_an_optimisations_iterates_are_told_to_a_callback_and_its_exception_raised(tmp_path, capfd):
    m = shhs.load("tests/models/divider.shhs")
    told = []
    o = m.optimize(t_end="1 s", limit="max(i) <= 2.5 A", acc_mass=0, progress=told.append)
    # One call per iterate of the history, with its numbers and design.
    assert [t["iteration"] for t in told] == list(o.history["iteration"])
    assert [t["design"]["R1"] for t in told] == list(o.history["R1 [SI]"])
    assert [t["eta_EE"] for t in told] == list(o.history["eta_EE"])
    # The record is `optimize --format json`'s.
    best = next(x for x in o.summary["searches"] if x["best"])
    assert [{k: v for k, v in t.items() if k not in ("method", "start")} for t in told] == best["iterations"]
    assert {t["method"] for t in told} == {"bfgs"} and {t["start"] for t in told} == {0}
    assert told[-1]["feasible"] and told[-1]["failure"] is None
    # The callback replaces the iterations on stderr.
    assert "merit" not in capfd.readouterr().err
    m.optimize(t_end="1 s", limit="max(i) <= 2.5 A", acc_mass=0, method="nelder-mead",
               progress=told.append)
    assert told[-1]["method"] == "nelder-mead"
    with pytest.raises(TypeError, match="progress="):
        m.optimize(t_end="1 s", acc_mass=0, progress="yes")
    # True: a tqdm bar of the evaluations against the budget (two starts of 60 each).
    capfd.readouterr()
    m.optimize(t_end="1 s", limit="max(i) <= 2.5 A", acc_mass=0, starts=2, progress=True)
    bar = capfd.readouterr().err
    assert "optimize:" in bar and "/120" in bar and "eta=" in bar and "iter" not in bar, bar

    # An exception stops the search at that iterate, the history written so far.
    def fails(it):
        if it["iteration"] == 2:
            raise KeyError("enough")

    history = tmp_path / "history.csv"
    with pytest.raises(KeyError, match="enough"):
        m.optimize(t_end="1 s", limit="max(i) <= 2.5 A", acc_mass=0, history=str(history), progress=fails)
    import pandas as pd
    assert list(pd.read_csv(history)["iteration"]) == [0, 1, 2]


@pytest.fixture
def ctrl_c_raises():
    """SIGINT raising KeyboardInterrupt, as in an interactive interpreter or a notebook.
    A process started in the background inherits SIGINT ignored, and then Python leaves
    it so and `_thread.interrupt_main()` does nothing."""
    import signal

    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, previous)


def test_ctrl_c_stops_a_sweep_and_keeps_its_rows(tmp_path, ctrl_c_raises):
    import _thread

    m = shhs.load("tests/models/divider.shhs")
    out = tmp_path / "big.csv"

    def ctrl_c_at_the_100th(done, total):
        # Ctrl-C, as the interpreter sees it, 100 designs into a sweep of 19,001.
        if done == 100:
            _thread.interrupt_main()

    with pytest.raises(KeyboardInterrupt):
        m.sweep(str(out), var="R1=0.5..10:0.0005", t_end="1 s", acc_mass=0, progress=ctrl_c_at_the_100th)
    rows = [r for r in (tmp_path / "big.csv.partial").read_text().splitlines() if r and not r.startswith("#")]
    assert 1 < len(rows) < 1 + 19001
    assert not out.exists()


def test_ctrl_c_stops_an_optimisation_at_its_next_iterate(tmp_path, ctrl_c_raises):
    import _thread
    import threading

    import pandas as pd

    # Uninterrupted, this search takes 10 iterations (34 s here).
    m = shhs.load("models/shhs.shhs")
    history = tmp_path / "history.csv"
    threading.Timer(1.0, _thread.interrupt_main).start()
    with pytest.raises(KeyboardInterrupt):
        m.optimize(t_end="200 s", history=str(history))
    # The search ended at the iterate after Ctrl-C, its history written as far as it got.
    assert len(pd.read_csv(history)) <= 2


def test_the_design_study_example_prints_figure_9_and_draws_figures_7_and_8(tmp_path, capsys):
    import importlib.util

    spec = importlib.util.spec_from_file_location("design_study", "python/examples/design_study.py")
    example = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(example)
    example.main(str(tmp_path))
    printed = capsys.readouterr().out
    sound = shhs.load("models/shhs.shhs").simulate(cycle="udds", every="1 s").summary
    eta = f"{100 * sound['ratios']['eta_EE']:.1f} %"
    line = next(l for l in printed.splitlines() if l.startswith("eta_EE"))
    assert line.split()[-4:-2] == eta.split(), (line, eta)
    for name in ("figure7.png", "figure8.png"):
        png = (tmp_path / name).read_bytes()
        assert png.startswith(b"\x89PNG") and len(png) > 20_000, name


def test_an_exponent_parameter_is_fixed_at_load_and_a_run_is_told_why():
    m = shhs.load("tests/models/quadratic-drag.shhs")
    assert "n" not in [p["name"] for p in m.parameters]
    with pytest.raises(ValueError, match="fixed when model `QuadraticDrag` is compiled"):
        m.simulate(t_end="1 s", n=3)
    # Given at load, it is checked with the law: n = 3 makes the drag a power.
    with pytest.raises(shhs.ModelError, match="must be a force"):
        shhs.load("tests/models/quadratic-drag.shhs", set={"n": 3})


def test_a_model_that_nests_20000_deep_loads_and_runs_even_from_a_small_stack(deep_model):
    # Its derivation and compilation overflowed the caller's stack and aborted the
    # interpreter; they now run on a thread of their own with a stack for it.
    got = {}

    def run():
        m = shhs.load(str(deep_model))
        got["equations"] = m.equations()
        got["y"] = m.simulate(t_end="1 s")["y"]

    threading.stack_size(512 * 1024)
    try:
        th = threading.Thread(target=run)
        th.start()
        th.join()
    finally:
        threading.stack_size(0)
    assert "y = 1 + 0.5 * (1 + 0.5 *" in got["equations"]
    assert np.all(got["y"] == 2.0)


def test_a_value_given_to_a_run_meets_the_models_requirements():
    # It ran (issue 31, item 1): `simulate` is refused as `--set` is, naming the requirement.
    m = shhs.load("tests/models/required-cart.shhs")
    with pytest.raises(shhs.ModelError, match=r"requires `F_max >= 170 N`.*`F_max` = 100 N"):
        m.simulate(F_max="100 N")
    assert m.simulate(F_max="180 N").summary["complete"]
