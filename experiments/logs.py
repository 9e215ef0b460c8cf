"""Per-period trial logs: every 4 ms period of a trial in one Parquet file, and the loader.

`--save-logs` on a sweep command (campaign, unknown goal, stability) writes DIR/logs/<trial>.parquet for every trial
it runs: one row per control period from the first period to the operator's release (or the time limit, or the fault
that ended the loop), the columns of `SCHEMA` (name, unit, meaning), then, for a trial of the multi-goal law
(`admittance.law = "multi_goal"`, controller/goal_inference.py) only, the variable group `VARIABLE_SCHEMA`: one
`belief_g<i>` column per candidate goal (i = 0..K-1; `belief_columns`). The file's metadata holds the trial's key, seed,
how it ended and the goal, so a log can be analysed on its own. The file is written atomically (a temporary file,
then a rename): an interrupted run never leaves half a log.

The stability stages (controller/oscillation_monitor.py, controller/energy_tank.py; Diagnostics.stages, a
`StageReport`) are the columns `osc_index_N`, `osc_tripped`, `osc_trips`, `d_add_Ns_per_m`, `tank_J`,
`tank_refused_W` and `tank_refusals`, in every log whatever the configuration (so every log has the same
`COLUMNS`). A period with a report holds its values (a stage that is off while the other is on reports nan / False
/ 0 itself). A period without one (both stages off, or a hold) has nan in the four float columns, False in
`osc_tripped`, and in the two counts the last report's value (0 before the first): the counts do not drop to 0 in a
hold, so between controller resets `np.diff(log.column("tank_refusals")) > 0` marks exactly the periods with a
refusal (and `osc_trips` the threshold crossings).

    from experiments import logs
    log = logs.read("results/campaign/logs/v003_VAF_r0.parquet")   # or logs.read("results/campaign", "v003_VAF_r0")
    log.column("t_s"), log.column("d_xy_Ns_per_m"), log.meta["end"]

`read` returns a `TrialLog`: the pyarrow Table itself (`.table`), numpy columns (`.column(name)`, `.vector(prefix)`
for the x/y/z or j1..j6 columns of one quantity as an (n, k) array, `.belief()` for the belief columns as an (n, K)
array, K = 0 for any other law) and the metadata (`.meta`); no pandas needed.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from experiments.errors import ExperimentConfigError

LOGS_DIR = "logs"
SUFFIX = ".parquet"
_XYZ, _J6 = ("x", "y", "z"), tuple(f"j{i}" for i in range(1, 7))
_W6 = ("fx", "fy", "fz", "tx", "ty", "tz")


def _vec(prefix: str, axes: tuple[str, ...], unit: str, meaning: str) -> list[tuple[str, str, str]]:
    return [(f"{prefix}_{a}", unit, f"{meaning}, {a}") for a in axes]


# (column, unit, meaning): the documented schema of a trial log (README "Trial logs" prints it)
SCHEMA: tuple[tuple[str, str, str], ...] = (
    ("t_s", "s", "time since the loop started (the operator's first period)"),
    *_vec("f_hand", _XYZ, "N", "force the operator's hand applies at the grip, world frame"),
    *_vec("intent", _XYZ, "m", "the operator's intended point (neural target x_d), world frame (nan: not reported)"),
    ("planned_speed_m_s", "m/s", "the operator's planned speed σ (nan: not reported)"),
    ("operator_phase", "-", "the operator's phase (transport, correct, probe, explore, stop, stiff, ...; '' if none)"),
    *[(f"w_raw_{c}", "N" if c[0] == "f" else "N·m", f"raw FT reading given to the controller, sensor frame, {c}") for c in _W6],
    ("t_sample_s", "s", "time stamp of that FT sample (sample-and-hold), since the loop started"),
    *_vec("f_filtered", _XYZ, "N", "the controller's preprocessed force (tared, weight-compensated, low-passed, "
          "deadband), world frame"),
    *_vec("q", _J6, "rad", "measured joint angle"),
    *_vec("qd", _J6, "rad/s", "measured joint speed"),
    *_vec("q_ref", _J6, "rad", "joint position reference sent this period"),
    *_vec("qd_ref", _J6, "rad/s", "joint speed reference sent this period"),
    *_vec("p_grip", _XYZ, "m", "measured grip position, world frame"),
    *_vec("v_grip", _XYZ, "m/s", "measured grip velocity, world frame"),
    *_vec("v_ref", _XYZ, "m/s", "commanded grip velocity after safety and joint limits, world frame"),
    ("m_xy_kg", "kg", "virtual mass, horizontal"),
    ("d_xy_Ns_per_m", "N·s/m", "virtual damping, horizontal"),
    ("m_z_kg", "kg", "virtual mass, vertical"),
    ("d_z_Ns_per_m", "N·s/m", "virtual damping, vertical"),
    ("m_across_kg", "kg", "a damping-tensor law's (VAF-tensor) virtual mass across v1; m_xy_kg is then the mass along "
     "v1 (nan: a scalar law)"),
    ("d_across_Ns_per_m", "N·s/m", "a damping-tensor law's virtual damping across v1; d_xy_Ns_per_m is then the "
     "damping along v1 (nan: a scalar law)"),
    *_vec("v1", _XYZ, "-", "the VAF's easy axis (zeros for a law without one)"),
    ("s_bar", "-", "look-ahead parameter s̄ of the minimum-curvature path (eq. 3.31)"),
    ("c", "-", "cosine between the force and v1"),
    ("qp_status", "-", "the axis QP's status ('off' without one)"),
    ("qp_active", "-", "the axis QP's active constraints, comma-separated"),
    ("qp_solve_us", "µs", "the axis QP's solve time (nan where the compiled period solved it: not timed there)"),
    ("faults", "-", "the controller's fault flags this period, names joined by '|' ('' for none)"),
    ("faults_bits", "-", "the same as an integer (controller.types.Fault)"),
    ("holding", "-", "the controller held (zero velocity at the current reference)"),
    ("speed_capped", "-", "the Cartesian speed cap scaled the velocity down"),
    ("workspace_clipped", "-", "a workspace boundary removed a velocity component"),
    ("joint_limited", "-", "the joint references could not deliver the velocity"),
    ("joint_refs_status", "-", "the joint references' status (ok, limited, failed, bad_input, hold)"),
    ("speed_guarded", "-", "the final check scaled the joint step down"),
    ("committed_goal", "-", "the multi-goal law's committed goal, an index into goal_inference.goals_world_m "
     "(-1: free, and always for any other law)"),
    # the stability stages (controller.types.StageReport; oscillation.enabled, tank.enabled): every log has them; a
    # period without a report (both stages off, or a hold) has nan / False, and the last report's counts (0 before any)
    ("osc_index_N", "N", "the oscillation monitor's index: RMS preprocessed force above oscillation.band_hz "
     "(nan: the stage off, or no report)"),
    ("osc_tripped", "-", "the index is above oscillation.threshold_N (with hysteresis; False: the stage off, or no "
     "report)"),
    ("osc_trips", "-", "the index's threshold crossings since the controller's reset (0: the stage off; no report: the "
     "last report's)"),
    ("d_add_Ns_per_m", "N·s/m", "the oscillation adaptation's extra damping, included in d_xy and d_z (0: the stage "
     "off and the tank on; nan: no report)"),
    ("tank_J", "J", "the energy tank's level after the period (nan: the stage off, or no report)"),
    ("tank_refused_W", "W", "the power of the mass increase the tank refused this period (0: none, or the stage off "
     "and the oscillation stage on; nan: no report)"),
    ("tank_refusals", "-", "periods in which the tank refused a mass increase, since the controller's reset (0: the "
     "stage off; no report: the last report's)"),
)
COLUMNS = tuple(name for name, _, _ in SCHEMA)  # the columns every log has, in this order
BELIEF_PREFIX = "belief_g"
# (column pattern, unit, meaning): groups of columns a log has only for some laws, after COLUMNS
VARIABLE_SCHEMA: tuple[tuple[str, str, str], ...] = (
    (f"{BELIEF_PREFIX}<i>", "-", "the multi-goal law's belief in candidate goal i (i = 0..K-1, K goals in "
     "goal_inference.goals_world_m); the K columns sum to 1; only in a multi-goal trial's log"),
)
_STRINGS = {"operator_phase", "qp_status", "qp_active", "faults", "joint_refs_status"}
_BOOLS = {"holding", "speed_capped", "workspace_clipped", "joint_limited", "speed_guarded", "osc_tripped"}
_INTS = {"faults_bits", "committed_goal", "osc_trips", "tank_refusals"}


def belief_columns(k: int) -> tuple[str, ...]:
    """The names of the belief columns of a multi-goal trial with k candidate goals: belief_g0 .. belief_g{k-1}."""
    return tuple(f"{BELIEF_PREFIX}{i}" for i in range(k))
_NAN3 = (math.nan, math.nan, math.nan)


class LogRecorder:
    """Hook (sim.loop.Hook) that keeps every period of a trial as a row of `SCHEMA`, and the multi-goal law's
    belief (`VARIABLE_SCHEMA`) when the law reports one."""

    def __init__(self) -> None:
        self._rows: list[tuple] = []
        self._beliefs: list[tuple[float, ...]] = []  # one per row: LawOutput.goal_belief (() for any other law)
        self._t0_s: float | None = None
        self._counts = (0, 0)  # (osc_trips, tank_refusals) of the last stage report: a period without one keeps them

    def before_period(self, k: int, t_s: float) -> None:
        pass

    def after_period(self, rec: Any) -> None:
        from controller.types import fault_names

        if self._t0_s is None:
            self._t0_s = rec.t_s
        t0, st, op, step = self._t0_s, rec.plant, rec.operator, rec.step
        d, cmd = step.diag, step.command
        law, lim = d.law, d.limits
        op_diag = getattr(op, "diag", None)
        f_hand = tuple(op.force_world_N.tolist()) if op is not None else (0.0, 0.0, 0.0)
        intent = tuple(np.asarray(getattr(op_diag, "p_world_intended", _NAN3), float).tolist())
        self._rows.append((
            rec.t_s - t0, *f_hand, *intent, float(getattr(op_diag, "v_planned_m_s", math.nan)),
            str(getattr(op_diag, "phase", "")), *np.asarray(rec.w_sensor, float).tolist(), rec.t_sample_s - t0,
            *d.f_world_N.tolist(), *st.q_rad.tolist(), *st.qd_rad_s.tolist(), *np.asarray(cmd.q_ref_rad, float).tolist(),
            *np.asarray(cmd.qd_ref_rad_s, float).tolist(), *st.p_world_grip.tolist(), *st.v_world_grip.tolist(),
            *np.asarray(d.v_ref_m_s, float).tolist(), law.m_xy_kg, law.d_xy_Ns_per_m, law.m_z_kg, law.d_z_Ns_per_m,
            float(getattr(law, "m_across_kg", math.nan)), float(getattr(law, "d_across_Ns_per_m", math.nan)), *law.v1, law.s_bar, law.c, law.qp_status, ",".join(law.qp_active), law.qp_solve_us,
            fault_names(d.faults) if d.faults else "", int(d.faults), bool(d.holding), lim.speed_capped,
            lim.workspace_clipped, lim.joint_limited, lim.joint_refs_status, lim.speed_guarded,
            int(getattr(law, "committed_goal", -1)), *self._stages(getattr(d, "stages", None)),
        ))  # fmt: skip
        self._beliefs.append(tuple(getattr(law, "goal_belief", ())))

    def _stages(self, r: Any) -> tuple[float, bool, int, float, float, float, int]:
        """The stage columns of one period (SCHEMA's osc_index_N .. tank_refusals) from its StageReport `r` (None:
        both stages off, or a hold: nan / False, and the last report's counts)."""
        if r is None:
            trips, refusals = self._counts
            return math.nan, False, trips, math.nan, math.nan, math.nan, refusals
        self._counts = (int(r.osc_trips), int(r.tank_refusals))
        return (float(r.osc_index_N), bool(r.osc_tripped), int(r.osc_trips), float(r.d_add_Ns_per_m), float(r.tank_J),
                float(r.tank_refused_W), int(r.tank_refusals))

    def table(self, meta: Mapping[str, Any] | None = None) -> Any:
        """The rows as a pyarrow Table with `SCHEMA`'s columns (units and meanings in the field metadata), then the
        belief columns if the law reported a belief in any period (a period without one: nan), and `meta`
        (JSON-encoded) as the table's metadata."""
        import pyarrow as pa

        cols = list(zip(*self._rows)) if self._rows else [()] * len(COLUMNS)
        fields, arrays = [], []
        for (name, unit, meaning), values in zip(SCHEMA, cols):
            kind = pa.string() if name in _STRINGS else pa.bool_() if name in _BOOLS else pa.int64() if name in _INTS else pa.float64()
            fields.append(pa.field(name, kind, metadata={"unit": unit, "meaning": meaning}))
            arrays.append(pa.array(list(values), type=kind))
        k = max(map(len, self._beliefs), default=0)
        if k:
            belief = np.full((len(self._beliefs), k), np.nan)
            for i, b in enumerate(self._beliefs):
                belief[i, :len(b)] = b
            unit = VARIABLE_SCHEMA[0][1]
            for i, name in enumerate(belief_columns(k)):
                meaning = f"the multi-goal law's belief in candidate goal {i} of {k}; the {k} belief columns sum to 1"
                fields.append(pa.field(name, pa.float64(), metadata={"unit": unit, "meaning": meaning}))
                arrays.append(pa.array(belief[:, i], type=pa.float64()))
        metadata = {"vaf_trial": json.dumps(dict(meta or {}), default=_json_default)}
        return pa.Table.from_arrays(arrays, schema=pa.schema(fields, metadata=metadata))


def _json_default(value: Any) -> Any:
    if isinstance(value, (np.integer, np.floating)):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    return str(value)


def write(path: str | Path, recorder: LogRecorder, meta: Mapping[str, Any]) -> Path:
    """Write the log atomically (temporary file + rename) to `path` (.parquet)."""
    import pyarrow.parquet as pq

    path = Path(path)
    if path.suffix != SUFFIX:
        raise ExperimentConfigError(f"log path {str(path)!r} must end in {SUFFIX}")
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    pq.write_table(recorder.table(meta), tmp, compression="zstd")
    os.replace(tmp, path)
    return path


class TrialLog(NamedTuple):
    """One trial's per-period log as read back."""

    table: Any  # pyarrow.Table with SCHEMA's columns
    meta: dict[str, Any]  # the trial's key, seed, end, fault, t_end_s, goal, ...

    def column(self, name: str) -> np.ndarray:
        """One column as a numpy array (strings as an object array)."""
        if name not in self.table.column_names:
            raise ExperimentConfigError(f"no column {name!r} in this log; columns: {', '.join(self.table.column_names)}")
        return self.table.column(name).to_numpy(zero_copy_only=False)

    def vector(self, prefix: str) -> np.ndarray:
        """The x/y/z (or j1..j6, or fx..tz) columns of one quantity as an (n, k) array, e.g. vector('p_grip')."""
        names = [c for c in self.table.column_names if c.startswith(prefix + "_") and
                 c[len(prefix) + 1:] in (*_XYZ, *_J6, *_W6)]
        if not names:
            raise ExperimentConfigError(f"no vector {prefix!r} in this log (e.g. p_grip, f_hand, q, w_raw)")
        return np.column_stack([self.column(c) for c in names])

    def belief(self) -> np.ndarray:
        """The multi-goal law's belief columns belief_g0.. as an (n, K) array; (n, 0) for any other law's log."""
        names = [c for c in self.table.column_names if c.startswith(BELIEF_PREFIX) and c[len(BELIEF_PREFIX):].isdigit()]
        names.sort(key=lambda c: int(c[len(BELIEF_PREFIX):]))
        if not names:
            return np.zeros((len(self), 0))
        return np.column_stack([self.column(c) for c in names]).astype(float)

    def __len__(self) -> int:
        return self.table.num_rows


def read(path: str | Path, trial: str = "") -> TrialLog:
    """A trial's log: a .parquet file, or a results folder (or its logs/ folder) and the trial's file stem."""
    import pyarrow.parquet as pq

    path = Path(path)
    if trial:
        folder = path / LOGS_DIR if (path / LOGS_DIR).is_dir() else path
        path = folder / (trial if trial.endswith(SUFFIX) else trial + SUFFIX)
    if not path.is_file():
        hint = ""
        if path.parent.is_dir():
            names = sorted(p.stem for p in path.parent.glob("*" + SUFFIX))[:5]
            hint = f"; {path.parent} holds e.g. {', '.join(names)}" if names else f"; {path.parent} holds no logs"
        raise ExperimentConfigError(f"no trial log {str(path)!r}{hint} (write them with --save-logs)")
    try:
        table = pq.read_table(path)
    except Exception as exc:  # pyarrow raises several types for a damaged file
        raise ExperimentConfigError(f"{path}: not a readable Parquet trial log ({exc})") from None
    raw = (table.schema.metadata or {}).get(b"vaf_trial", b"{}")
    return TrialLog(table, json.loads(raw.decode("utf-8")))


def schema_markdown() -> str:
    """The schema as a Markdown table (the README's)."""
    lines = ["| column | unit | meaning |", "|---|---|---|"]
    i = 0
    while i < len(SCHEMA):
        name, unit, meaning = SCHEMA[i]
        group = [name]
        base = name.rsplit("_", 1)[0]
        while i + len(group) < len(SCHEMA) and SCHEMA[i + len(group)][0].rsplit("_", 1)[0] == base and \
                SCHEMA[i + len(group)][0].rsplit("_", 1)[1] in (*_XYZ, *_J6, *_W6):
            group.append(SCHEMA[i + len(group)][0])
        if len(group) > 1 and name.rsplit("_", 1)[1] in (*_XYZ, *_J6, *_W6):
            units = sorted({SCHEMA[i + j][1] for j in range(len(group))})
            lines.append(f"| `{base}_{{{','.join(g.rsplit('_', 1)[1] for g in group)}}}` | {' / '.join(units)} | "
                         f"{meaning.rsplit(', ', 1)[0]} |")
        else:
            lines.append(f"| `{name}` | {unit} | {meaning} |")
        i += len(group)
    for name, unit, meaning in VARIABLE_SCHEMA:
        lines.append(f"| `{name}` | {unit} | {meaning} |")
    return "\n".join(lines)
