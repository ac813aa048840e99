#!/usr/bin/env python3
"""Sweep the ColdSprayImpact FMU over a grid of particles on a Dask cluster (fmpy + dask.distributed).

    python examples/sweep_dask.py target/fmu/ColdSprayImpact.fmu \\
        --velocity 300:900:3 --diameter 5e-6:50e-6:3 [--temperature 293] \\
        [--scene scene.toml] [--set numerics.resolution=8 ...] \\
        [--workers 2 | --scheduler tcp://host:8786] [--output sweep.csv] [--resume] [--png sweep.png]

    # deposition efficiency of a powder (log-normal PSD, power-law velocity):
    python examples/sweep_dask.py target/fmu/ColdSprayImpact.fmu \\
        --d50 20e-6 --sigma-g 1.6 --v-ref 600 --d-ref 20e-6 --alpha 0.3 --bins 15 \\
        --output deposition.csv --png deposition.png

Grid syntax as `coldspray sweep`: START:END:COUNT (linear) or v1,v2,... (SI units: m/s, m, K).
Every point is one impact run to its end (decided, or the scene's end time) through fmpy's
FMU2Slave: each worker process unpacks the FMU once (cache keyed by the FMU's path and content
hash) and keeps one instance per worker thread, reused through fmi2Reset. Results are appended
to the CSV as the tasks finish (flushed and fsynced row by row, floats written with repr so they
round-trip), so an interrupted sweep keeps its finished points; `--resume` skips the points
already in the CSV (a failed point is computed again) and refuses a CSV computed with another
FMU build or scene (recorded beside it in `<output>.settings.json`). Before any impact, the FMU
checks the scene and every point's inputs (exit code 2 on a refusal, as `coldspray sweep`); a
sweep whose every point failed exits with 1, one with some failed points warns. The scene is the FMU's default scene overlaid with `--scene` and `--set`
(passed to the FMU's `scene` parameter), the same keys and values `coldspray sweep` takes, and
the results equal `coldspray sweep` / `coldspray deposition` on the same grid bit for bit (the
values; the CSVs' columns differ: this script writes the FMU's outputs, maximum temperature and
contact time among them, the CLI the simulated and wall time).

Without `--scheduler`, a LocalCluster with `--workers` processes of one thread each is started.
With `--scheduler ADDRESS` the script connects to a running scheduler (`dask scheduler` plus
`dask worker ADDRESS` on each machine, or dask-jobqueue); the FMU is sent to the workers by the
client (no shared file system needed).
"""

import argparse
import atexit
import hashlib
import itertools
import json
import math
import os
import shutil
import sys
import tempfile
import threading
import time
import tomllib
import types

AXES = {  # CLI flag -> (scene key, FMU input, CSV column: the key with its unit, as `coldspray sweep`)
    "velocity": ("particle.velocity", "particle_velocity", "particle.velocity_m_s"),
    "diameter": ("particle.diameter", "particle_diameter", "particle.diameter_m"),
    "temperature": ("particle.temperature", "particle_temperature", "particle.temperature_K"),
}
OUTCOMES = {0: "undecided", 1: "stuck", 2: "rebounded", 3: "fragmented"}
# Output columns: (CSV name, FMU output variable).
RESULT_COLUMNS = [
    ("rebound_velocity_m_s", "rebound_velocity"),
    ("restitution", "restitution"),
    ("adhesion_energy_J", "adhesion_energy"),
    ("plastic_work_J", "plastic_work"),
    ("energy_error", "energy_error"),
    ("max_temperature_K", "max_temperature"),
    ("contact_time_s", "contact_time"),
]
# Half-width of the discretised log-normal in standard deviations of ln d, and Simpson
# sub-intervals per class: the same constants as src/deposition.rs.
LOGNORMAL_HALF_WIDTH = 3.0
SIMPSON_INTERVALS = 512


# ---------------------------------------------------------------------------------------------
# Grid and scene (client side)
# ---------------------------------------------------------------------------------------------


def parse_values(key, text):
    """`a:b:n` (n values from a to b, linear) or `v1,v2,...`, exactly as src/sweep.rs."""

    def num(s):
        try:
            v = float(s.strip())
        except ValueError:
            v = math.nan
        if not math.isfinite(v):
            raise SystemExit(f"error: {key}: `{s}` is not a finite number")
        return v

    parts = text.split(":")
    if len(parts) == 3:
        a, b = num(parts[0]), num(parts[1])
        try:
            n = int(parts[2].strip())
        except ValueError:
            n = 0
        if n < 1:
            raise SystemExit(f"error: {key}: `{parts[2]}` is not a count >= 1")
        if n == 1:
            return [a]
        return [a + (b - a) * i / (n - 1) for i in range(n)]
    if len(parts) == 1:
        return [num(s) for s in text.split(",")]
    raise SystemExit(f"error: {key}: `{text}`: expected START:END:COUNT or v1,v2,...")


def parse_set_value(text):
    """A `--set` value read as a TOML value; a bare word becomes a string (as src/scene.rs)."""
    text = text.strip()
    try:
        t = tomllib.loads(f"v = {text}")
        if len(t) == 1 and "v" in t:
            return t["v"]
    except tomllib.TOMLDecodeError:
        pass
    try:
        return float(text)
    except ValueError:
        return text


def apply_set(scene, kv):
    if "=" not in kv:
        raise SystemExit(f"error: --set {kv}: expected KEY=VALUE")
    key, value = kv.split("=", 1)
    parts = [p.strip() for p in key.split(".")]
    if any(not p for p in parts):
        raise SystemExit(f"error: --set {kv}: not a dotted key (expected e.g. particle.velocity)")
    t = scene
    for p in parts[:-1]:
        t = t.setdefault(p, {})
        if not isinstance(t, dict):
            raise SystemExit(f"error: --set {kv}: `{p}` is a value, not a section")
    t[parts[-1]] = parse_set_value(value)


def _toml_key(k):
    ok = k and all(c.isalnum() or c in "-_" for c in k) and k.isascii()
    return k if ok else json.dumps(k)


def _toml_value(v):
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        r = repr(v)
        return r if any(c in r for c in ".en") else r + ".0"
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{_toml_key(k)} = {_toml_value(x)}" for k, x in v.items()) + "}"
    raise SystemExit(f"error: cannot write {v!r} as TOML")


def to_toml(table, prefix=()):
    """TOML text of a nested dict (scalars first, then sub-tables as [a.b] sections)."""
    lines = []
    subs = []
    for k, v in table.items():
        if isinstance(v, dict):
            subs.append((k, v))
        else:
            lines.append(f"{_toml_key(k)} = {_toml_value(v)}")
    out = ""
    if prefix and (lines or not subs):
        out += "[" + ".".join(_toml_key(p) for p in prefix) + "]\n"
    out += "".join(line + "\n" for line in lines)
    for k, v in subs:
        out += to_toml(v, prefix + (k,))
    return out


def fmu_start_values(fmu_path):
    from fmpy import read_model_description

    md = read_model_description(fmu_path)
    return {v.name: v.start for v in md.modelVariables}


# ---------------------------------------------------------------------------------------------
# Deposition efficiency: the binning of src/deposition.rs, operation for operation
# ---------------------------------------------------------------------------------------------


def _gauss(z):
    return math.exp(-0.5 * z * z)


def _gauss_mass(a, b):
    m = SIMPSON_INTERVALS
    h = (b - a) / m
    s = _gauss(a) + _gauss(b)
    for k in range(1, m):
        w = 4.0 if k % 2 == 1 else 2.0
        s += w * _gauss(a + h * k)
    return s * h / 3.0


MAX_BINS = 10_000  # src/deposition.rs MAX_BINS


def lognormal_classes(d50, sigma_g, bins):
    """[(diameter m, lower m, upper m, mass fraction)]: as deposition::lognormal_classes."""
    if not (math.isfinite(d50) and d50 > 0):
        raise SystemExit(f"error: --d50: must be finite and > 0 m, got {d50}")
    if not (math.isfinite(sigma_g) and sigma_g >= 1):
        raise SystemExit(f"error: --sigma-g: must be finite and >= 1, got {sigma_g}")
    if bins < 1:
        raise SystemExit("error: --bins: must be >= 1")
    if sigma_g == 1.0:
        return [(d50, d50, d50, 1.0)]
    ln_s = math.log(sigma_g)
    z = LOGNORMAL_HALF_WIDTH
    n = bins

    def edge(k):
        return -z + 2.0 * z * k / n

    masses = [_gauss_mass(edge(k), edge(k + 1)) for k in range(n)]
    total = 0.0
    for m in masses:
        total += m
    out = []
    for k in range(n):
        a, b = edge(k), edge(k + 1)
        c = 0.5 * (a + b)
        out.append((d50 * math.exp(ln_s * c), d50 * math.exp(ln_s * a), d50 * math.exp(ln_s * b), masses[k] / total))
    return out


def power_law_velocity(d, v_ref, d_ref, alpha):
    return v_ref * (d / d_ref) ** (-alpha)


def _is_number(field):
    try:
        float(field)
        return True
    except ValueError:
        return False


def parse_csv_rows(flag, path, cols):
    """Numeric rows of a CSV, as deposition::parse_csv_rows: blank lines and # comments are
    skipped, and so is one header line, the first other line, when none of its fields is or
    starts like a number; every other line must hold exactly `cols` numbers."""
    rows = []
    first = True
    with open(path, encoding="utf-8") as f:
        for i, line in enumerate(f):
            line = line.strip()
            if not line or line.startswith("#"):
                continue
            fields = [x.strip() for x in line.split(",")]
            header = first and all(
                not _is_number(x) and not (x[:1].isdigit() or x[:1] in ("+", "-", ".")) for x in fields
            )
            first = False
            if header:
                continue
            if len(fields) != cols:
                raise SystemExit(
                    f"error: {flag}: line {i + 1}: expected {cols} comma-separated columns, got {len(fields)}"
                )
            for x in fields:
                if not _is_number(x):
                    raise SystemExit(f"error: {flag}: line {i + 1}: `{x}` is not a number")
            rows.append([float(x) for x in fields])
    if not rows:
        raise SystemExit(f"error: {flag}: no data rows")
    return rows


def table_classes(rows, bins):
    """Classes from (diameter m, mass fraction) rows: as deposition::table_classes."""
    if bins < 1:
        raise SystemExit("error: --bins: must be >= 1")
    for i, (d, w) in enumerate(rows):
        if not (math.isfinite(d) and d > 0):
            raise SystemExit(f"error: --psd: row {i + 1}: diameter must be finite and > 0 m, got {d}")
        if not (math.isfinite(w) and w >= 0):
            raise SystemExit(f"error: --psd: row {i + 1}: mass fraction must be finite and >= 0, got {w}")
    # rows with mass only, equal diameters summed into one
    merged = []
    for d, w in sorted((r for r in rows if r[1] > 0), key=lambda r: r[0]):
        if merged and merged[-1][0] == d:
            merged[-1] = (d, merged[-1][1] + w)
        else:
            merged.append((d, w))
    rows = merged
    total = 0.0
    for r in rows:
        total += r[1]
    if total <= 0:
        raise SystemExit("error: --psd: the mass fractions sum to 0")
    n = len(rows)
    if n <= bins:
        out = []
        for i in range(n):
            d = rows[i][0]
            if i > 0:
                lower = math.sqrt(rows[i - 1][0] * d)
            elif n > 1:
                lower = d * d / math.sqrt(rows[1][0] * d)
            else:
                lower = d
            if i + 1 < n:
                upper = math.sqrt(rows[i + 1][0] * d)
            elif n > 1:
                upper = d * d / math.sqrt(rows[n - 2][0] * d)
            else:
                upper = d
            out.append((d, lower, upper, rows[i][1] / total))
        return out
    lo, hi = math.log(rows[0][0]), math.log(rows[-1][0])
    width = (hi - lo) / bins
    mass = [0.0] * bins
    lnd = [0.0] * bins
    for d, w in rows:
        k = min(int(math.floor((math.log(d) - lo) / width)), bins - 1) if width > 0 else 0
        mass[k] += w
        lnd[k] += w * math.log(d)
    return [(math.exp(lnd[k] / mass[k]), math.exp(lo + width * k), math.exp(lo + width * (k + 1)), mass[k] / total)
            for k in range(bins) if mass[k] > 0]


def mass_median(classes):
    """As deposition::mass_median: ln-d interpolation inside the class holding half the mass."""
    cum = 0.0
    for d, lo, hi, w in classes:
        if cum + w >= 0.5 and w > 0:
            t = (0.5 - cum) / w
            return math.exp(math.log(lo) + t * (math.log(hi) - math.log(lo)))
        cum += w
    return classes[-1][0]


def table_conditions(rows):
    """(diameter m, velocity m/s, temperature K) rows -> function d -> (v, T): linear in d,
    end rows held outside (as deposition::Conditions::Table)."""
    import bisect

    rows = sorted(rows, key=lambda r: r[0])
    for i, (d, v, t) in enumerate(rows):
        for name, x, unit in (("diameter", d, "m"), ("velocity", v, "m/s"), ("temperature", t, "K")):
            if not (math.isfinite(x) and x > 0):
                raise SystemExit(f"error: --table: row {i + 1}: {name} must be finite and > 0 {unit}, got {x}")
    if any(b[0] <= a[0] for a, b in zip(rows, rows[1:])):
        raise SystemExit("error: --table: diameters must be strictly increasing")
    ds = [r[0] for r in rows]

    def at(d):
        if d <= rows[0][0]:
            return rows[0][1], rows[0][2]
        if d >= rows[-1][0]:
            return rows[-1][1], rows[-1][2]
        i = bisect.bisect_right(ds, d) - 1
        a, b = rows[i], rows[i + 1]
        t = (d - a[0]) / (b[0] - a[0])
        return a[1] + t * (b[1] - a[1]), a[2] + t * (b[2] - a[2])

    return at


# ---------------------------------------------------------------------------------------------
# Worker side: one unpacked FMU per process, one instance per thread, reused with fmi2Reset
# ---------------------------------------------------------------------------------------------


def _worker_cache():
    """Process-wide cache (a module in sys.modules, so it survives however Dask ships this
    function): unpacked FMUs by (path, sha256), instances by (sha256, thread)."""
    mod = sys.modules.get("_coldspray_fmu_cache")
    if mod is None:
        mod = types.ModuleType("_coldspray_fmu_cache")
        mod.lock = threading.Lock()
        mod.unzipped = {}  # (path, digest) -> (unzipdir, model description)
        mod.instances = {}  # (digest, thread id) -> _Instance
        mod.routes = {}  # componentEnvironment key -> message list
        mod.next_key = [1]
        mod.logger = None
        mod.extractions = 0
        sys.modules["_coldspray_fmu_cache"] = mod
    return mod


class _Instance:
    """An FMU2Slave with a logger that records this instance's messages."""

    def __init__(self, cache, unzipdir, md):
        from ctypes import byref

        from fmpy import calloc, free
        from fmpy.fmi2 import (
            FMU2Slave,
            fmi2CallbackAllocateMemoryTYPE,
            fmi2CallbackFreeMemoryTYPE,
            fmi2CallbackFunctions,
            fmi2CallbackLoggerTYPE,
        )
        from fmpy.logging import addLoggerProxy

        if cache.logger is None:
            # fmpy's logger proxy keeps one Python logger per process: route by environment.
            def route(env, instance_name, status, category, message):
                log = cache.routes.get(env)
                if log is not None:
                    log.append(message.decode("utf-8", "replace"))

            cache.logger = (
                fmi2CallbackLoggerTYPE(route),
                fmi2CallbackAllocateMemoryTYPE(calloc),
                fmi2CallbackFreeMemoryTYPE(free),
            )
        key = cache.next_key[0]
        cache.next_key[0] += 1
        self.log = []
        cache.routes[key] = self.log
        cb = fmi2CallbackFunctions()
        cb.logger, cb.allocateMemory, cb.freeMemory = cache.logger
        cb.componentEnvironment = key
        addLoggerProxy(byref(cb))
        self.cb = cb
        self.vars = {v.name: v for v in md.modelVariables}
        self.fmu = FMU2Slave(
            guid=md.guid,
            unzipDirectory=unzipdir,
            modelIdentifier=md.coSimulation.modelIdentifier,
            instanceName=f"sweep-{os.getpid()}-{threading.get_ident()}",
        )
        self.fmu.instantiate(callbacks=cb, loggingOn=False)
        self.used = False

    def vr(self, name):
        return [self.vars[name].valueReference]


def _unpack(cache, fmu_name, digest, blob):
    key = (fmu_name, digest)
    with cache.lock:
        if key not in cache.unzipped:
            from fmpy import extract, read_model_description

            d = tempfile.mkdtemp(prefix="coldspray-fmu-")
            atexit.register(shutil.rmtree, d, True)
            path = os.path.join(d, "model.fmu")
            with open(path, "wb") as f:
                f.write(blob)
            unzipdir = extract(path, unzipdir=os.path.join(d, "unzipped"))
            cache.unzipped[key] = (unzipdir, read_model_description(path))
            cache.extractions += 1
        return cache.unzipped[key]


def run_point(fmu_name, digest, blob, scene_text, point):
    """One impact through the FMU: `point` maps FMU inputs to values. Returns the outputs
    (floats as the FMU returned them), or outcome "error" with the FMU's messages."""
    from fmpy.fmi1 import FMICallException

    cache = _worker_cache()
    unzipdir, md = _unpack(cache, fmu_name, digest, blob)
    ikey = (digest, threading.get_ident())
    inst = cache.instances.get(ikey)
    if inst is None:
        inst = cache.instances[ikey] = _Instance(cache, unzipdir, md)
    fmu = inst.fmu
    inst.log.clear()
    result = {"pid": os.getpid(), "extractions": cache.extractions, "instances": len(cache.instances)}
    try:
        if inst.used:
            fmu.reset()
        inst.used = True
        fmu.setupExperiment(startTime=0.0)
        fmu.setString(inst.vr("scene"), [scene_text])
        for name, value in point.items():
            fmu.setReal(inst.vr(name), [float(value)])
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        end = fmu.getReal(inst.vr("end_time"))[0]
        # The component keeps its own time grid: one communication step to the end time runs
        # exactly the internal steps `Impact::run` takes (stopping at the decision).
        fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=end)
        state = fmu.getInteger(inst.vr("sticking_state"))[0]
        result["outcome"] = OUTCOMES.get(state, f"code {state}")
        for col, var in RESULT_COLUMNS:
            result[col] = fmu.getReal(inst.vr(var))[0]
        result["error"] = ""
    except FMICallException as e:
        msg = "; ".join(inst.log) or str(e)
        result.update({"outcome": "error", "error": msg})
        for col, _ in RESULT_COLUMNS:
            result[col] = None
    return result


# ---------------------------------------------------------------------------------------------
# CSV streaming, resume, progress
# ---------------------------------------------------------------------------------------------


def _csv_field(v):
    if v is None:
        return ""
    if isinstance(v, float):
        return repr(v)
    s = str(v)
    if any(c in s for c in ',"\n'):
        s = '"' + s.replace('"', "'").replace("\n", " ") + '"'
    return s


def _split_csv(line):
    import csv

    return next(csv.reader([line]))


def read_done(path, header, nkeys):
    """Rows already in `path` keyed by their first `nkeys` fields (floats); drops a partial last
    line (a killed writer) and checks the header."""
    if not os.path.exists(path) or os.path.getsize(path) == 0:
        return {}
    with open(path, "rb+") as f:
        data = f.read()
        if not data.endswith(b"\n"):
            cut = data.rfind(b"\n") + 1
            f.seek(cut)
            f.truncate()
            data = data[:cut]
    lines = data.decode().splitlines()
    if not lines:
        return {}
    if _split_csv(lines[0]) != header:
        raise SystemExit(
            f"error: --resume: {path} has columns {lines[0]!r}, this sweep writes {','.join(header)!r}"
        )
    done = {}
    kept = [lines[0]]
    for line in lines[1:]:
        fields = _split_csv(line)
        if len(fields) != len(header):
            continue
        row = dict(zip(header, fields))
        if row.get("outcome") == "error":
            continue  # a failed point is computed again
        done[tuple(float(x) for x in fields[:nkeys])] = row
        kept.append(line)
    if len(kept) != len(lines):
        # drop the failed (and malformed) rows, so that each point appears once
        tmp = path + ".tmp"
        with open(tmp, "w", encoding="utf-8") as f:
            f.write("\n".join(kept) + "\n")
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    return done


def fail(message, code=2):
    """Prints `error: message` on stderr and exits with `code` (2: a bad argument, as the CLI)."""
    print(f"error: {message}", file=sys.stderr)
    sys.exit(code)


def settings_path(output):
    """The file beside the CSV that records what its rows were computed with."""
    return output + ".settings.json"


def check_settings(output, settings, resume):
    """With --resume, the CSV's rows must come from the same FMU and scene (the record beside
    it); otherwise (or when it matches) the record is (re)written."""
    path = settings_path(output)
    if resume and os.path.exists(output) and os.path.getsize(output) > 0:
        try:
            with open(path, encoding="utf-8") as f:
                old = json.load(f)
        except (OSError, ValueError):
            fail(f"--resume: {output} has no record of the settings it was computed with ({path}); "
                 "run without --resume, or with another --output")
        for k in settings:
            if old.get(k) != settings[k]:
                what = {"fmu_sha256": "another FMU build", "scene": "another scene (--scene / --set)",
                        "columns": "other swept keys"}.get(k, k)
                fail(f"--resume: {output} was computed with {what} ({path}); "
                     "run without --resume, or with another --output")
    tmp = path + ".tmp"
    with open(tmp, "w", encoding="utf-8") as f:
        json.dump(settings, f, indent=1)
    os.replace(tmp, path)


def check_points(fmu_path, scene_text, points):
    """Refuses the sweep before any impact when the FMU refuses its scene or a point's inputs,
    as `coldspray sweep` checks its grid before it runs: one local instance is initialized with
    the scene and the first point (the scene's checks), then takes every point's inputs
    (fmi2SetReal checks their ranges once initialized; no impact is stepped). Checks that need
    a point's impact (its diameter against the substrate) stay the point's own error."""
    from fmpy import extract, read_model_description
    from fmpy.fmi1 import FMICallException

    d = tempfile.mkdtemp(prefix="coldspray-check-")
    try:
        unzipdir = extract(fmu_path, unzipdir=os.path.join(d, "unzipped"))
        md = read_model_description(fmu_path)
        inst = _Instance(_worker_cache(), unzipdir, md)
        fmu = inst.fmu
        try:
            for n, (key, inputs, _) in enumerate(points):
                inst.log.clear()
                try:
                    if n == 0:
                        fmu.setupExperiment(startTime=0.0)
                        fmu.setString(inst.vr("scene"), [scene_text])
                    for name, value in inputs.items():
                        fmu.setReal(inst.vr(name), [float(value)])
                    if n == 0:
                        fmu.enterInitializationMode()
                        fmu.exitInitializationMode()
                except FMICallException as e:
                    where = ", ".join(f"{k} = {v!r}" for k, v in inputs.items())
                    fail(f"the FMU refuses the point {where}: {'; '.join(inst.log) or e}")
        finally:
            fmu.freeInstance()
    finally:
        shutil.rmtree(d, ignore_errors=True)


class CsvStream:
    """Appends rows, each flushed and fsynced, the header once."""

    def __init__(self, path, header, append):
        new = not (append and os.path.exists(path) and os.path.getsize(path) > 0)
        self.f = open(path, "w" if new else "a", encoding="utf-8")
        if new:
            self.write(header)

    def write(self, fields):
        self.f.write(",".join(_csv_field(v) for v in fields) + "\n")
        self.f.flush()
        os.fsync(self.f.fileno())

    def close(self):
        self.f.close()


class Progress:
    """A text progress bar on stderr (redrawn in place on a terminal, else a line per 10 %)."""

    def __init__(self, total, done):
        self.total, self.done, self.t0 = total, done, time.time()
        self.start_done = done
        self.tty = sys.stderr.isatty()
        self.last_decile = -1
        self.show()

    def step(self):
        self.done += 1
        self.show()

    def show(self):
        frac = self.done / self.total if self.total else 1.0
        run = self.done - self.start_done
        el = time.time() - self.t0
        eta = f"{el / run * (self.total - self.done):.1f} s" if run else "-"
        bar = "#" * int(30 * frac) + "-" * (30 - int(30 * frac))
        text = f"[{bar}] {self.done}/{self.total} impacts ({100 * frac:.0f} %), {el:.1f} s elapsed, eta {eta}"
        if self.tty:
            sys.stderr.write("\r" + text)
            if self.done == self.total:
                sys.stderr.write("\n")
        elif int(10 * frac) != self.last_decile or self.done == self.total:
            self.last_decile = int(10 * frac)
            sys.stderr.write(text + "\n")
        sys.stderr.flush()


# ---------------------------------------------------------------------------------------------
# Plots
# ---------------------------------------------------------------------------------------------


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


COLORS = {"stuck": "tab:green", "rebounded": "tab:red", "fragmented": "tab:orange"}


def plot_window(path, keys, rows):
    """Sticking window over velocity x diameter (one panel per temperature)."""
    plt = _plt()
    kv, kd, kt = (AXES[f][2] for f in ("velocity", "diameter", "temperature"))
    temps = sorted({r[kt] for r in rows}) if kt in keys else [None]
    fig, axs = plt.subplots(1, len(temps), figsize=(6 * len(temps), 4.8), squeeze=False)
    for ax, t in zip(axs[0], temps):
        sel = [r for r in rows if t is None or r[kt] == t]
        for outcome in ("stuck", "rebounded", "fragmented", "undecided", "error"):
            pts = [r for r in sel if r["outcome"] == outcome]
            if pts:
                ax.scatter(
                    [r.get(kd, math.nan) * 1e6 for r in pts],
                    [r.get(kv, math.nan) for r in pts],
                    s=160, marker="s", c=COLORS.get(outcome, "0.6"), label=outcome,
                )
        ax.set_xlabel("particle diameter (µm)")
        ax.set_ylabel("impact velocity (m/s)")
        ax.set_title("Sticking window" + (f" at {t:g} K" if t is not None else ""))
        ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def efficiency_range(classes):
    """(lowest, highest) DE the class outcomes allow, as src/deposition.rs's efficiency_range:
    the half of a class facing a neighbour with another outcome may go either way, a class
    without an outcome (undecided, error) wholly."""
    def side(c):
        if c["outcome"] == "stuck":
            return "stuck"
        if c["outcome"] in ("rebounded", "fragmented"):
            return "not"
        return "unknown"
    lo = hi = 0.0
    for k, c in enumerate(classes):
        m = c["mass_fraction"]
        me = side(c)
        neighbours = [side(classes[j]) for j in (k - 1, k + 1) if 0 <= j < len(classes)]
        if me == "stuck":
            lo += m
            hi += m
            lo -= 0.5 * m * sum(1 for n in neighbours if n != "stuck")
        elif me == "not":
            hi += 0.5 * m * sum(1 for n in neighbours if n != "not")
        else:
            hi += m
    return max(lo, 0.0), min(hi, 1.0)


def plot_deposition(path, classes, de, de_range):
    """Mass distribution bars coloured by outcome, impact velocity on the right axis."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(8, 4.8))
    for c in classes:
        lo, hi = c["lower"] * 1e6, c["upper"] * 1e6
        if hi <= lo:
            lo, hi = c["diameter"] * 1e6 / 1.02, c["diameter"] * 1e6 * 1.02
        ax.bar(lo, c["mass_fraction"], width=hi - lo, align="edge",
               color=COLORS.get(c["outcome"], "0.6"), edgecolor="black")
    ax.set_xscale("log")
    ax.set_xlabel("particle diameter (µm)")
    ax.set_ylabel("mass fraction per class (-)")
    ax2 = ax.twinx()
    ax2.plot([c["diameter"] * 1e6 for c in classes], [c["velocity"] for c in classes], "o-", color="tab:blue")
    ax2.set_ylabel("impact velocity (m/s)")
    ax.set_title(f"Deposition efficiency DE = {de:.4f} (between {de_range[0]:.4f} and {de_range[1]:.4f})\n"
                 "green: stuck, red: rebounded, orange: fragmented, grey: undecided", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# ---------------------------------------------------------------------------------------------
# Main
# ---------------------------------------------------------------------------------------------


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("fmu", help="the FMU, e.g. target/fmu/ColdSprayImpact.fmu")
    p.add_argument("--velocity", help="impact speeds, m/s: START:END:COUNT or v1,v2,...")
    p.add_argument("--diameter", help="particle diameters, m: START:END:COUNT or d1,d2,...")
    p.add_argument("--temperature", help="particle temperatures, K: START:END:COUNT or T1,T2,... "
                   "(with --d50: the one particle temperature of the power law, K)")
    p.add_argument("--scene", help="scene file (TOML) overlaid on the FMU's default scene")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scene key, e.g. numerics.resolution=8 (SI units; repeatable)")
    p.add_argument("--workers", type=int, default=2, help="LocalCluster worker processes (one thread each)")
    p.add_argument("--scheduler", help="address of a running Dask scheduler, e.g. tcp://10.0.0.1:8786")
    p.add_argument("--output", default=None, help="CSV streamed as impacts finish (default sweep.csv, or deposition.csv with --d50)")
    p.add_argument("--resume", action="store_true", help="keep the rows already in --output and skip their points")
    p.add_argument("--png", default=None, help="plot (default: --output with .png)")
    p.add_argument("--json", action="store_true", help="print a JSON summary on stdout")
    g = p.add_argument_group("deposition efficiency (instead of a grid)")
    g.add_argument("--d50", type=float, help="log-normal PSD by mass: mass-median diameter, m")
    g.add_argument("--sigma-g", type=float, help="log-normal PSD: geometric standard deviation (>= 1)")
    g.add_argument("--psd", help="PSD as a CSV: diameter (m), mass fraction (instead of --d50/--sigma-g)")
    g.add_argument("--table", help="impact conditions as a CSV: diameter (m), velocity (m/s), temperature (K) "
                   "(instead of the power law)")
    g.add_argument("--v-ref", type=float, help="power law v = v_ref (d/d_ref)^-alpha: velocity at d_ref, m/s")
    g.add_argument("--d-ref", type=float, help="power law: reference diameter, m (default --d50)")
    g.add_argument("--alpha", type=float, default=0.0, help="power law: exponent (dimensionless)")
    g.add_argument("--bins", type=int, default=15, help="number of size classes (one impact each)")
    a = p.parse_args(argv)

    deposition = a.d50 is not None or a.sigma_g is not None or a.psd is not None
    if deposition:
        if not 1 <= a.bins <= MAX_BINS:
            p.error(f"--bins: must be in [1, {MAX_BINS}] (one impact per class), got {a.bins}")
        if (a.psd is None) == (a.d50 is None or a.sigma_g is None):
            p.error("deposition needs --d50 M and --sigma-g S, or --psd CSV")
        if (a.table is None) == (a.v_ref is None):
            p.error("deposition needs --v-ref M_PER_S [--d-ref M --alpha A --temperature K], or --table CSV")
        if a.velocity or a.diameter:
            p.error("--d50 replaces --velocity/--diameter (the classes are the points)")
    elif not (a.velocity or a.diameter or a.temperature):
        p.error("give at least one of --velocity, --diameter, --temperature, or --d50 ...")
    output = a.output or ("deposition.csv" if deposition else "sweep.csv")
    png = a.png or os.path.splitext(output)[0] + ".png"

    fmu_path = os.path.abspath(a.fmu)
    with open(fmu_path, "rb") as f:
        blob = f.read()
    digest = hashlib.sha256(blob).hexdigest()
    starts = fmu_start_values(fmu_path)

    scene = {}
    if a.scene:
        with open(a.scene, "rb") as f:
            scene = tomllib.load(f)
    for kv in a.set:
        apply_set(scene, kv)
    particle = scene.get("particle", {})
    base = {}
    for flag, (key, var, _) in AXES.items():
        field = key.split(".")[1]
        base[var] = float(particle.pop(field)) if field in particle else float(starts[var])
    if "particle" in scene and not scene["particle"]:
        del scene["particle"]
    scene_text = to_toml(scene)

    # The points: (key tuple, FMU inputs, extra CSV fields).
    if deposition:
        if a.psd is not None:
            classes = table_classes([(r[0], r[1]) for r in parse_csv_rows("--psd", a.psd, 2)], a.bins)
        else:
            classes = lognormal_classes(a.d50, a.sigma_g, a.bins)
        if a.table is not None:
            conditions = table_conditions(parse_csv_rows("--table", a.table, 3))
        else:
            d_ref = a.d_ref if a.d_ref is not None else (a.d50 if a.d50 is not None else mass_median(classes))
            if not (math.isfinite(a.v_ref) and a.v_ref > 0 and math.isfinite(d_ref) and d_ref > 0
                    and math.isfinite(a.alpha)):
                p.error("--v-ref (m/s) and --d-ref (m) must be finite and > 0, --alpha finite")
            try:
                temp = float(a.temperature) if a.temperature else base["particle_temperature"]
            except ValueError:
                p.error(f"--temperature: with a powder, one particle temperature in K (as `coldspray "
                        f"deposition --temperature`), got {a.temperature!r}")
            if not (math.isfinite(temp) and temp > 0):
                p.error(f"--temperature: must be finite and > 0 K, got {temp}")

            def conditions(d):
                return power_law_velocity(d, a.v_ref, d_ref, a.alpha), temp
        keys = ["diameter_m", "velocity_m_s", "temperature_K"]
        header = keys + ["lower_m", "upper_m", "mass_fraction", "outcome"] + [c for c, _ in RESULT_COLUMNS] + ["error"]
        points = []
        for d, lo, hi, w in classes:
            v, temp = conditions(d)
            inputs = dict(base, particle_diameter=d, particle_velocity=v, particle_temperature=temp)
            points.append(((d, v, temp), inputs, [lo, hi, w]))
    else:
        axes = [(flag, AXES[flag]) for flag in ("velocity", "diameter", "temperature") if getattr(a, flag)]
        values = [parse_values(key, getattr(a, flag)) for flag, (key, _, _) in axes]
        keys = [column for _, (_, _, column) in axes]
        header = keys + ["outcome"] + [c for c, _ in RESULT_COLUMNS] + ["error"]
        points = []
        for combo in itertools.product(*values):
            inputs = dict(base)
            for (_, (_, var, _)), v in zip(axes, combo):
                inputs[var] = v
            points.append((tuple(combo), inputs, []))

    check_points(fmu_path, scene_text, points)
    check_settings(output, {"fmu_sha256": digest, "scene": scene_text, "columns": header}, a.resume)
    done = read_done(output, header, len(keys)) if a.resume else {}
    todo = [pt for pt in points if pt[0] not in done]
    stream = CsvStream(output, header, append=a.resume)
    progress = Progress(len(points), len(points) - len(todo))

    from dask.distributed import Client, LocalCluster, as_completed

    cluster = None
    if a.scheduler:
        client = Client(a.scheduler)
    else:
        cluster = LocalCluster(n_workers=a.workers, threads_per_worker=1, processes=True,
                               dashboard_address=None)
        client = Client(cluster)
    t0 = time.time()
    pids = set()
    per_worker = {}  # pid -> FMU extractions and instances in that worker process
    try:
        if todo:
            blob_f = client.scatter(blob, broadcast=True)
            name = os.path.basename(fmu_path)
            futs = {}
            for key, inputs, extra in todo:
                f = client.submit(run_point, name, digest, blob_f, scene_text, inputs, pure=False)
                futs[f] = (key, extra)
            for f in as_completed(futs):
                key, extra = futs[f]
                r = f.result()
                pids.add(r["pid"])
                per_worker[r["pid"]] = {"extractions": r["extractions"], "instances": r["instances"]}
                row = list(key) + extra + [r["outcome"]] + [r[c] for c, _ in RESULT_COLUMNS] + [r["error"]]
                stream.write(row)
                done[key] = dict(zip(header, [_csv_field(x) for x in row]))
                progress.step()
    finally:
        stream.close()
        client.close()
        if cluster is not None:
            cluster.close()
    wall = time.time() - t0

    # Every point of this sweep, in grid order, from the CSV's text.
    rows = []
    for key, inputs, extra in points:
        d = done[key]
        row = {h: d[h] for h in header}
        for h in header:
            if h not in ("outcome", "error") and d[h] != "":
                row[h] = float(d[h])
        rows.append(row)
    summary = {"points": len(points), "computed": len(todo), "wall_time": wall, "worker_pids": sorted(pids),
               "workers": {str(k): v for k, v in per_worker.items()},
               "output": output}
    try:
        if deposition:
            cls = [{"diameter": r["diameter_m"], "velocity": r["velocity_m_s"], "temperature": r["temperature_K"],
                    "lower": r["lower_m"], "upper": r["upper_m"], "mass_fraction": r["mass_fraction"],
                    "outcome": r["outcome"]} for r in rows]
            de = 0.0
            for c in cls:
                if c["outcome"] == "stuck":
                    de += c["mass_fraction"]
            de_min, de_max = efficiency_range(cls)
            summary.update(deposition_efficiency=de, deposition_efficiency_min=de_min,
                           deposition_efficiency_max=de_max, classes=cls)
            plot_deposition(png, cls, de, (de_min, de_max))
        elif AXES["velocity"][2] in keys and AXES["diameter"][2] in keys:
            plot_window(png, keys, rows)
        else:
            png = None
    except Exception as e:  # a plot failure must not lose the sweep
        print(f"warning: no plot: {e}", file=sys.stderr)
        png = None
    summary["png"] = png
    if a.json:
        print(json.dumps(summary))
    else:
        print(f"{len(todo)} impacts computed ({len(points) - len(todo)} resumed) in {wall:.1f} s -> {output}")
        if deposition:
            print("| diameter (µm) | velocity (m/s) | mass fraction | outcome |")
            print("|---|---|---|---|")
            for c in summary["classes"]:
                print(f"| {c['diameter'] * 1e6:.3f} | {c['velocity']:.1f} | {c['mass_fraction']:.4f} | {c['outcome']} |")
            print(f"deposition efficiency {summary['deposition_efficiency']:.4f}, between "
                  f"{summary['deposition_efficiency_min']:.4f} and {summary['deposition_efficiency_max']:.4f} "
                  "where the outcomes change between classes")
        if png:
            print(f"plot -> {png}")
    failed = [r for r in rows if r["outcome"] == "error"]
    if failed:
        first = failed[0]["error"]
        if len(failed) == len(rows):
            print(f"error: all {len(rows)} points failed; the first: {first}", file=sys.stderr)
            return 1
        print(f"warning: {len(failed)} of {len(rows)} points failed (their `error` column says why); "
              f"the first: {first}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
