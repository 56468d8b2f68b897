"""shhs from Python: compile a ``.shhs`` model once, simulate it many times.

>>> import shhs
>>> m = shhs.load("models/examples/rc.shhs")
>>> r = m.simulate(t_end="2 s")
>>> r.to_pandas()["v"].iloc[-1]          # doctest: +SKIP

Values with units are strings (``"28 cc/rev"``, ``"2 s"``); plain numbers are SI.
"""

from __future__ import annotations

import json
import os
import tempfile
import types
from typing import Any, Callable, Dict, Iterable, List, Mapping, Optional, Union

import numpy as np

from . import _shhs
from .errors import ModelError, SimulationError

__all__ = ["load", "Model", "Result", "Optimum", "ModelError", "SimulationError"]

Quantity = Union[str, float, int]


def _text(value: Optional[Quantity]) -> Optional[str]:
    """A quantity as the core parses it: strings as written, numbers in SI (repr keeps
    every bit of a float)."""
    if value is None:
        return None
    if isinstance(value, bool):
        raise TypeError(f"expected a number or a string with a unit, got {value!r}")
    if isinstance(value, (int, float, np.floating, np.integer)):
        return repr(float(value))
    if isinstance(value, str):
        return value
    raise TypeError(f"expected a number or a string with a unit, got {value!r}")


def _names(value: Union[None, str, Iterable[str]]) -> Optional[List[str]]:
    if value is None:
        return None
    if isinstance(value, str):
        return [value]
    return list(value)


def load(path: str, params: Optional[str] = None,
         set: Optional[Mapping[str, Quantity]] = None,
         quasi_static: Union[None, str, Iterable[str]] = None,
         backward: bool = False) -> "Model":
    """Load, check, derive and compile the model at ``path``.

    ``params`` is a parameter file (``NAME = VALUE`` lines), ``set`` a mapping of
    parameter names to values applied after it, ``quasi_static`` the storages to hold
    in equilibrium (names, instances, ``*`` patterns), ``backward`` the backward-facing
    evaluation of the model's ``follow`` statement. Raises :class:`ModelError` with
    the diagnostics if the model has errors, ``ValueError`` for a value it does not
    take.
    """
    items = None if set is None else [f"{k}={_text(v)}" for k, v in set.items()]
    return Model(_shhs.load(str(path), params, items, _names(quasi_static), bool(backward)))


class Model:
    """A compiled model. Reuse it across calls and threads: each ``simulate`` releases
    the GIL while it integrates."""

    def __init__(self, core: Any):
        self._core = core

    @property
    def name(self) -> str:
        return self._core.name

    @property
    def parameters(self) -> List[Dict[str, Any]]:
        """Each independent parameter: ``name``, ``value`` (SI), ``unit``, and ``design``
        (``(lo, hi, step)`` in SI where the model declares a range, else None)."""
        return self._core.parameters

    @property
    def states(self) -> List[Dict[str, str]]:
        """Each state: ``name``, ``unit``, ``meaning``."""
        return self._core.states

    @property
    def outputs(self) -> List[Dict[str, str]]:
        """Each output: ``name``, ``unit``."""
        return self._core.outputs

    def equations(self) -> str:
        """The state equations, as ``shhs equations`` prints them."""
        return self._core.equations()

    def graph(self) -> str:
        """The bond graph as Graphviz DOT, as ``shhs graph`` prints it."""
        return self._core.graph()

    def simulate(self, cycle: Optional[str] = None, t_end: Optional[Quantity] = None,
                 every: Optional[Quantity] = None, method: Optional[str] = None,
                 rtol: float = 1e-6, atol: float = 1e-10, audit: bool = False,
                 **overrides: Quantity) -> "Result":
        """Integrate the model, as ``shhs simulate`` does.

        ``cycle`` drives the model's ``cycle`` input (``"udds"``, ``"hwfet"``,
        ``"us06"``, ``"wltc"`` or a CSV path); ``t_end`` defaults to the end of the input
        tables; ``every`` records on a grid (default: every step); ``method`` is
        ``"bdf"`` (the default), ``"rodas4"`` or ``"dopri5"`` (``"midpoint"`` for a
        backward model); ``audit`` adds the energy audit; keyword arguments set
        parameters for this run only, without compiling again (``D_tm="28 cc/rev"``).

        Raises :class:`SimulationError` (with the partial result) if the integration
        fails, ``ValueError`` for an option or value it does not take.
        """
        ran = self._core.simulate(
            cycle=cycle, t_end=_text(t_end), every=_text(every), method=method,
            rtol=float(rtol), atol=float(atol), audit=bool(audit),
            set=[(k, _text(v)) for k, v in overrides.items()],
        )
        result = Result(ran)
        if result.failure is not None:
            message, time, state = result.failure
            raise SimulationError(message, time, state, result)
        return result

    def sweep(self, output: str, var: Union[None, str, Iterable[str]] = None,
              objective: str = "eta", mass_penalty: float = 1e-4,
              limit: Union[None, str, Iterable[str]] = None, no_default_limits: bool = False,
              max_miss_rms: Optional[Quantity] = None, acc_mass: Optional[Quantity] = None,
              precharge_rule: bool = False, cycle: Optional[str] = None,
              t_end: Optional[Quantity] = None, rtol: float = 1e-6, atol: float = 1e-10,
              method: str = "rodas4", resume: bool = False, shard: Optional[str] = None,
              threads: Optional[int] = None,
              progress: Union[None, bool, Callable[[int, int], Any]] = None,
              verify: Optional[int] = None):
        """``shhs sweep``: every design of the grid (``var=["V_a=8L..20L:4L", …]``, or
        the model's ``design`` ranges), on all cores, written to ``output`` as it goes
        (``resume=True`` goes on with an interrupted one; ``shard="K/N"`` takes a part).
        Returns the rows as a DataFrame, the report in ``df.attrs["report"]`` (the file is
        a plain table; what study it is of is in ``output + ".json"``).

        ``progress``: by default the command line's progress on stderr; ``True`` a tqdm
        bar (in a notebook, its widget; tqdm must be installed); ``False`` nothing; or a
        callable ``progress(done, total)``, called after every design with the designs
        done and to do in this run (from the sweep's threads, one call at a time). An
        exception it raises, or Ctrl-C (``KeyboardInterrupt``), stops the sweep and is raised:
        the rows done stay in ``output + ".partial"``, and ``resume=True`` goes on.

        ``verify=N`` (a model loaded with ``quasi_static`` or ``backward=True``; default 10
        backward, none quasi-static): the N best designs are simulated again with the
        model as written, the reduced evaluation having done the searching.
        ``df.attrs["verified"]`` lists them, best first: ``index`` (the row's),
        ``quasi_static`` and ``full`` (the objective searched and as written), ``eta`` (as
        written), ``feasible`` and ``why`` (what the model as written violates)."""
        import pandas as pd

        words = _study(var, objective, mass_penalty, limit, no_default_limits, max_miss_rms,
                       acc_mass, precharge_rule, cycle, t_end, rtol, atol)
        def on_bar(done, total):
            if bar.total != total:
                bar.total = total
            bar.update(done - bar.n)

        callback = _callback(progress, on_bar, "progress(done, total)")
        bar = _bar(desc="sweep", unit="design") if progress is True else None
        try:
            report, verified = self._core.sweep(words, str(output), method, bool(resume), shard,
                                                threads, callback,
                                                None if verify is None else int(verify))
        finally:
            if bar is not None:
                bar.close()
        df = pd.read_csv(output)
        df.attrs["report"] = report
        df.attrs["verified"] = verified
        return df

    def optimize(self, var: Union[None, str, Iterable[str]] = None, objective: str = "eta",
                 mass_penalty: float = 1e-4, limit: Union[None, str, Iterable[str]] = None,
                 no_default_limits: bool = False, max_miss_rms: Optional[Quantity] = None,
                 acc_mass: Optional[Quantity] = None, precharge_rule: bool = False,
                 cycle: Optional[str] = None, t_end: Optional[Quantity] = None,
                 rtol: float = 1e-6, atol: float = 1e-10, method: str = "bfgs",
                 max_evals: int = 60, starts: int = 1, history: Optional[str] = None,
                 plot: Optional[str] = None,
                 progress: Union[None, bool, Callable[[Dict[str, Any]], Any]] = None,
                 compare_with: Union[None, str, Iterable[str]] = None) -> "Optimum":
        """``shhs optimize``: projected BFGS with exact gradients (and/or Nelder–Mead)
        over the design variables' box, with the command line's objective and limits.
        Returns an :class:`Optimum`; ``history`` and ``plot`` also write the iterations'
        CSV and the figures' SVG. ``compare_with``: parameter files whose designs are set
        beside the start and the optimum (``models/shhs-table5.params``, the paper's).
        On a model loaded with ``backward=True`` it searches the backward evaluation
        (gradients by central differences) and simulates its optimum again with the model
        as written: ``summary["verified"]``, as ``shhs optimize --backward``'s JSON.

        ``progress``: by default the iterations are printed on stderr as they come;
        ``True`` a tqdm bar of the evaluations spent against the budget, with the last
        iterate's η_EE and merit (tqdm must be installed); ``False``
        nothing; or a callable ``progress(iterate)``, called at every iterate with a dict,
        the iterate's record in ``shhs optimize --format json``: ``method`` ("bfgs" or
        "nelder-mead"), ``start`` (which start, 0 for the model's design), ``iteration``,
        ``evaluations``, ``trials``, ``merit``, ``design`` (SI, by name), ``objective``,
        ``eta_EE``, ``E_in_J``, ``E_out_J``, ``miss_rms_m_per_s`` (None without a
        trace-miss constraint; backward, the RMS speed lost while short), ``short_s``
        (backward, the time short of the cycle; None forward), ``feasible``,
        ``violations`` and ``failure``. An exception
        it raises, or Ctrl-C (``KeyboardInterrupt``), stops the searches at that iterate,
        writes ``history`` as far as they got, and is raised."""
        import pandas as pd

        words = _study(var, objective, mass_penalty, limit, no_default_limits, max_miss_rms,
                       acc_mass, precharge_rule, cycle, t_end, rtol, atol)
        spent: Dict[Any, int] = {}

        def on_bar(it):
            spent[(it["method"], it["start"])] = it["evaluations"]
            bar.update(sum(spent.values()) - bar.n)
            bar.set_postfix(eta=f"{100 * it['eta_EE']:.2f} %", merit=f"{it['merit']:.6g}")

        callback = _callback(progress, on_bar, "progress(iterate)")
        bar = None
        if progress is True:
            # The evaluations' budget: max_evals per BFGS start, and as many for Nelder–Mead.
            searches = (max(1, int(starts)) if method in ("bfgs", "both") else 0) + (method != "bfgs")
            bar = _bar(desc="optimize", unit="evaluation", total=int(max_evals) * searches)
        try:
            with tempfile.TemporaryDirectory() as scratch:
                path = str(history) if history else os.path.join(scratch, "history.csv")
                report, summary = self._core.optimize(words, method, int(max_evals), int(starts), path,
                                                      None if plot is None else str(plot), callback,
                                                      [str(f) for f in _names(compare_with) or []])
                table = pd.read_csv(path)
        finally:
            if bar is not None:
                bar.close()
        return Optimum(report, table, json.loads(summary))


def _callback(progress, on_bar, signature):
    """The core's callback for ``progress=``: ``on_bar`` for ``True`` (the caller draws
    the bar), one that tells nothing for ``False``, the caller's own callable, or
    ``None`` (the core prints on stderr)."""
    if progress is True:
        return on_bar
    if progress is False:
        return lambda *told: None
    if progress is None or callable(progress):
        return progress
    raise TypeError(f"progress={progress!r}: give True, False or a callable {signature}")


def _bar(**options):
    """A tqdm bar (in a notebook, its widget) for ``progress=True``."""
    try:
        from tqdm.auto import tqdm
    except ImportError:
        raise ImportError("progress=True draws a tqdm bar: `pip install tqdm`, or pass a callable") from None
    return tqdm(**options)


def _study(var, objective, mass_penalty, limit, no_default_limits, max_miss_rms, acc_mass,
           precharge_rule, cycle, t_end, rtol, atol):
    """A study's words as the command line takes them (``--var``, ``--limit``, …)."""
    return types.SimpleNamespace(
        vars=_names(var) or [], objective=str(objective), mass_penalty=float(mass_penalty),
        limits=_names(limit) or [], no_default_limits=bool(no_default_limits),
        max_miss_rms=_text(max_miss_rms), acc_mass=_text(acc_mass),
        precharge_rule=bool(precharge_rule), cycle=cycle, t_end=_text(t_end),
        rtol=float(rtol), atol=float(atol))


class Optimum:
    """What ``Model.optimize`` found: ``report`` (the text ``shhs optimize`` prints),
    ``summary`` (the JSON ``shhs optimize --format json`` prints: the study, every
    search with its iterates, and the designs compared: start, those of ``compare_with``, the optimum),
    ``history`` (a DataFrame, one row per iteration of the best search: evaluations,
    merit, η_EE, trace miss and the design in SI), and ``design`` (the last iteration's
    design, SI)."""

    def __init__(self, report: str, history, summary: Optional[Dict[str, Any]] = None):
        self.report = report
        self.summary = summary or {}
        self.history = history
        last = history.iloc[-1] if len(history) else None
        self.design: Dict[str, float] = {} if last is None else {
            c[:-len(" [SI]")]: float(last[c]) for c in history.columns if c.endswith(" [SI]")}

    def __repr__(self) -> str:
        return f"<shhs.Optimum: {len(self.history)} iterations, design {self.design}>"


class Result:
    """A simulation's recorded solution and its summary."""

    def __init__(self, ran: Dict[str, Any]):
        self.columns: List[str] = list(ran["columns"])
        self.units: List[str] = list(ran["units"])
        data = np.frombuffer(ran["data"], dtype=np.float64)
        self._data = data.reshape(-1, len(self.columns)).copy()
        self._summary_json: str = ran["summary"]
        self._summary: Optional[Dict[str, Any]] = None
        self.failure = ran["failure"]

    @property
    def summary(self) -> Dict[str, Any]:
        """The keys of ``shhs simulate --format json``: steps, evaluations, wall time,
        final integrals, ratios, fuel, trace miss, shortfall, audit."""
        if self._summary is None:
            self._summary = json.loads(self._summary_json)
        return self._summary

    @property
    def audit(self) -> Optional[Dict[str, Any]]:
        """The energy audit of the summary (a run with ``audit=True``), else None."""
        return self.summary.get("audit")

    @property
    def time(self) -> np.ndarray:
        return self._data[:, 0]

    def __getitem__(self, name: str) -> np.ndarray:
        """One column (a state or an output) by name, SI."""
        try:
            return self._data[:, self.columns.index(name)]
        except ValueError:
            raise KeyError(name) from None

    def to_numpy(self) -> np.ndarray:
        """Rows of time, states and outputs (``columns`` order), SI."""
        return self._data.copy()

    def to_pandas(self):
        """A DataFrame indexed by time (s), one column per state and output, in SI;
        ``df.attrs["units"]`` maps each column to its unit."""
        import pandas as pd

        df = pd.DataFrame(self._data[:, 1:], columns=self.columns[1:],
                          index=pd.Index(self._data[:, 0], name="t"))
        df.attrs["units"] = dict(zip(self.columns, self.units))
        return df

    def __repr__(self) -> str:
        return f"<shhs.Result: {len(self._data)} rows × {len(self.columns)} columns>"
