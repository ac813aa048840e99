"""examples/sweep_dask.py: the FMU swept on a Dask cluster through fmpy gives exactly the results of
`coldspray sweep` / `coldspray deposition`, streams its CSV, and resumes a killed sweep.

The grid is 3 x 3 (300..900 m/s x 5..50 µm) on the default scene at resolution 6, so the file runs
in about a minute on 2 cores.
Run: bash tests/setup_venv.sh && .venv/bin/python -m pytest tests/python/test_sweep_dask.py -q
"""

import csv
import json
import os
import signal
import subprocess
import sys
import time

import pytest
from dask.distributed import LocalCluster

from conftest import CLI, ROOT

SCRIPT = ROOT / "examples" / "sweep_dask.py"
GRID = ["--velocity", "300:900:3", "--diameter", "5e-6:50e-6:3"]
SETS = ["--set", "numerics.resolution=6"]
KEYS = ["particle.velocity_m_s", "particle.diameter_m"]  # the CSVs' first columns
# Columns both CSVs carry (the CLI's also has simulated and wall time; the FMU's the maximum
# temperature and contact time).
COMPARED = [
    "outcome",
    "rebound_velocity_m_s",
    "restitution",
    "adhesion_energy_J",
    "plastic_work_J",
    "energy_error",
]
DEPOSITION = ["--d50", "10e-6", "--sigma-g", "1.5", "--v-ref", "600", "--d-ref", "10e-6",
              "--alpha", "0.3", "--bins", "4"]


def read_rows(path, nkeys=2):
    """{point (floats): row} of a sweep CSV; a point appearing twice is an error."""
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    out = {}
    for r in rows:
        key = tuple(float(r[k]) for k in list(r)[:nkeys])
        assert key not in out, f"{path}: point {key} appears twice"
        out[key] = r
    return out


def same(a, b):
    """Both rows give the same outcome and the same floats (round-trip values compared ==)."""
    for k in COMPARED:
        if k == "outcome":
            assert a[k] == b[k], (k, a, b)
        else:
            assert float(a[k]) == float(b[k]), (k, a[k], b[k])


@pytest.fixture(scope="session")
def reference(cli, tmp_path_factory):
    """`coldspray sweep` on the grid (the release CLI, built by the `cli` fixture)."""
    d = tmp_path_factory.mktemp("ref")
    subprocess.run(
        [str(CLI), "sweep", *GRID, *SETS, "--output", str(d / "ref.csv"), "--png", str(d / "ref.png")],
        check=True, cwd=ROOT, capture_output=True,
    )
    rows = read_rows(d / "ref.csv")
    assert len(rows) == 9
    assert list(next(iter(rows.values())))[:2] == KEYS, "the swept keys' columns carry their units"
    return rows


@pytest.fixture(scope="session")
def cluster():
    """A LocalCluster of 2 worker processes with one thread each."""
    c = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None)
    yield c
    c.close()


def run_script(fmu_path, *args, timeout=300):
    p = subprocess.run([sys.executable, str(SCRIPT), fmu_path, *args, "--json"],
                       capture_output=True, text=True, cwd=ROOT, timeout=timeout)
    assert p.returncode == 0, p.stderr[-3000:]
    return json.loads(p.stdout.strip().splitlines()[-1])


def test_dask_sweep_equals_cli_sweep(fmu_path, reference, cluster, tmp_path):
    """On a 2-worker LocalCluster (reached by its scheduler address) the 3 x 3 grid gives
    exactly `coldspray sweep`'s outcomes and values; both workers take part, each unpacked the
    FMU once and reused one instance; the sticking-window PNG is written."""
    out = tmp_path / "sweep.csv"
    s = run_script(fmu_path, *GRID, *SETS, "--scheduler", cluster.scheduler_address,
                   "--output", str(out))
    assert s["points"] == 9 and s["computed"] == 9
    rows = read_rows(out)
    assert list(next(iter(rows.values())))[:2] == KEYS
    assert set(rows) == set(reference)
    for k, ref in reference.items():
        same(rows[k], ref)
    assert len(s["worker_pids"]) == 2, s["worker_pids"]
    for pid, w in s["workers"].items():
        assert w == {"extractions": 1, "instances": 1}, (pid, w)
    png = tmp_path / "sweep.png"
    assert png.stat().st_size > 1000 and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_killed_sweep_resumes_each_point_once(fmu_path, reference, cluster, tmp_path):
    """A sweep (its own LocalCluster) killed with SIGKILL to its whole process group once the
    CSV holds at least 2 but not all rows keeps those rows; `--resume` computes only the
    missing points, and every point then appears exactly once with the reference values."""
    out = tmp_path / "sweep.csv"
    p = subprocess.Popen([sys.executable, str(SCRIPT), fmu_path, *GRID, *SETS, "--workers", "2",
                          "--output", str(out)], cwd=ROOT, start_new_session=True,
                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.time() + 240
        rows = 0
        while time.time() < deadline and p.poll() is None:
            if out.exists():
                rows = out.read_text().count("\n") - 1
                if rows >= 2:
                    break
            time.sleep(0.05)
        assert p.poll() is None, "the sweep ended before it could be killed"
        assert 2 <= rows < 9, rows
    finally:
        try:
            os.killpg(p.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        p.wait()
    kept = read_rows(out)  # complete rows only
    assert 2 <= len(kept) < 9
    for k, r in kept.items():
        same(r, reference[k])
    # the group (script, nanny and worker processes) is gone
    for _ in range(100):
        try:
            os.killpg(p.pid, 0)
        except ProcessLookupError:
            break
        time.sleep(0.05)
    else:
        pytest.fail("processes of the killed sweep are still alive")

    s = run_script(fmu_path, *GRID, *SETS, "--scheduler", cluster.scheduler_address,
                   "--output", str(out), "--resume")
    rows = read_rows(out)  # asserts no point twice
    assert set(rows) == set(reference)
    assert s["computed"] == 9 - len(kept), (s["computed"], len(kept))
    for k, ref in reference.items():
        same(rows[k], ref)


PSD_CSV = "diameter_m,mass_fraction\n5e-6,1\n10e-6,2\n20e-6,1\n"
TABLE_CSV = "diameter_m,velocity_m_s,temperature_K\n4e-6,800,300\n25e-6,500,350\n"


@pytest.mark.parametrize("powder", ["lognormal", "tables"])
def test_dask_deposition_equals_cli_deposition(fmu_path, cli, cluster, tmp_path, powder):
    """The script's deposition option bins the powder exactly as `coldspray deposition` (same
    diameters, class edges, velocities, temperatures and mass fractions, bit for bit), gets the
    same outcome per class and the same DE and DE range: for a log-normal powder (d50 10 µm, σ_g 1.5,
    v = 600 (d/10 µm)^-0.3 m/s, 4 classes) and for a 3-row PSD CSV with a 2-row velocity and
    temperature table (linear in d)."""
    if powder == "lognormal":
        args = DEPOSITION
        n = 4
    else:
        (tmp_path / "psd.csv").write_text(PSD_CSV)
        (tmp_path / "table.csv").write_text(TABLE_CSV)
        args = ["--psd", str(tmp_path / "psd.csv"), "--table", str(tmp_path / "table.csv")]
        n = 3
    p = subprocess.run([str(CLI), "deposition", *args, *SETS, "--json",
                        "--output", str(tmp_path / "cli.csv"), "--png", str(tmp_path / "cli.png")],
                       capture_output=True, text=True, cwd=ROOT, check=True)
    ref = json.loads(p.stdout)
    s = run_script(fmu_path, *args, *SETS, "--scheduler", cluster.scheduler_address,
                   "--output", str(tmp_path / "dask.csv"))
    assert len(s["classes"]) == len(ref["classes"]) == n
    for a, b in zip(s["classes"], ref["classes"]):
        for k in ("diameter", "lower", "upper", "mass_fraction", "velocity", "temperature", "outcome"):
            assert a[k] == b[k], (k, a, b)
    for k in ("deposition_efficiency", "deposition_efficiency_min", "deposition_efficiency_max"):
        assert s[k] == ref[k], (k, s[k], ref[k])
    assert abs(sum(c["mass_fraction"] for c in s["classes"]) - 1.0) < 1e-14
    assert (tmp_path / "dask.png").stat().st_size > 1000


@pytest.mark.parametrize(
    "text, why",
    [
        ("O.5e-5,0.3\n10e-6,0.4\n", "line 1"),  # a typo in the first row is no header
        ("diameter_m,mass_fraction\n10e-6,0.4,7\n", "line 2"),  # an extra column
        ("diameter_m,mass_fraction\n10e-6,0.4\nabc,0.2\n", "line 3"),
    ],
)
def test_dask_deposition_refuses_the_psd_rows_the_cli_refuses(fmu_path, cluster, tmp_path, text, why):
    """The script reads a PSD CSV by the CLI's rules (deposition::parse_csv_rows): it refuses
    what `coldspray deposition` refuses, naming the line (it skipped a malformed first row as
    a header and accepted extra columns, so its DE could differ from the CLI's)."""
    psd = tmp_path / "psd.csv"
    psd.write_text(text)
    c = subprocess.run([str(CLI), "deposition", "--psd", str(psd), "--v-ref", "600", *SETS],
                       capture_output=True, text=True, cwd=ROOT, timeout=60)
    assert c.returncode == 2 and why in c.stderr, c.stderr
    p = subprocess.run([sys.executable, str(SCRIPT), fmu_path, "--psd", str(psd), "--v-ref", "600",
                        *SETS, "--scheduler", cluster.scheduler_address, "--json"],
                       capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert p.returncode != 0 and why in p.stderr, p.stderr[-2000:]


def run_script_status(fmu_path, *args, timeout=300):
    """(exit code, stdout, stderr) of the script."""
    p = subprocess.run([sys.executable, str(SCRIPT), fmu_path, *args],
                       capture_output=True, text=True, cwd=ROOT, timeout=timeout)
    return p.returncode, p.stdout, p.stderr


@pytest.mark.parametrize("args, says", [
    (["--set", "bogus.key=1"], "bogus"),  # a scene key the FMU does not know
    (["--set", "numerics.resolution=3"], "numerics.resolution"),  # out of range
    (["--velocity", "300,5000"], "5000"),  # one point's input out of range
])
def test_a_sweep_the_fmu_refuses_stops_before_any_impact(fmu_path, tmp_path, args, says):
    """As `coldspray sweep` (exit 2, before the first impact), the script refuses a scene or a
    point the FMU refuses, naming it, and writes no CSV."""
    out = tmp_path / "s.csv"
    grid = [] if "--velocity" in args else ["--velocity", "300,400"]
    code, _, err = run_script_status(fmu_path, *grid, *args, "--diameter", "5e-6",
                                     "--workers", "1", "--output", str(out))
    assert code == 2, err
    assert "error: the FMU refuses the point" in err and says in err, err
    assert not out.exists()


def test_all_failed_is_exit_1_and_resume_computes_failed_points_again(fmu_path, tmp_path):
    """A sweep whose every point failed (a rigid wall at 1000 m/s loses its energy balance at
    resolution 8) exits with 1 naming the reason, the CSV keeps the failed row; --resume
    computes that point again (it appears once), and refuses a CSV computed with another
    scene."""
    out = tmp_path / "f.csv"
    fail = ["--velocity", "1000", "--diameter", "20e-6", "--set", 'substrate.kind="rigid"',
            "--set", "numerics.resolution=8", "--workers", "1", "--output", str(out)]
    code, _, err = run_script_status(fmu_path, *fail)
    assert code == 1, err
    assert "all 1 points failed" in err and "energy balance" in err, err
    rows = read_rows(out, nkeys=2)
    assert [r["outcome"] for r in rows.values()] == ["error"]
    code, summary, err = run_script_status(fmu_path, *fail, "--resume", "--json")
    assert code == 1, err
    assert json.loads(summary.strip().splitlines()[-1])["computed"] == 1, summary
    assert len(read_rows(out, nkeys=2)) == 1
    code, _, err = run_script_status(fmu_path, *fail, "--set", "numerics.cfl=0.2", "--resume")
    assert code == 2 and "another scene" in err, err


def _script_module():
    import importlib.util
    spec = importlib.util.spec_from_file_location("sweep_dask", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_dask_efficiency_range_is_the_cli_rule():
    """The script's DE range is src/deposition.rs's rule (the cases of its test
    `efficiency_range_spans_the_transitions`, exact sums): the half of a class facing another
    outcome may go either way, an undecided or failed class wholly."""
    rng = _script_module().efficiency_range

    def classes(cells):
        return [{"mass_fraction": m, "outcome": o} for m, o in cells]

    def close(got, want):
        assert abs(got[0] - want[0]) < 1e-15 and abs(got[1] - want[1]) < 1e-15, (got, want)

    close(rng(classes([(0.1, "stuck"), (0.4, "stuck"), (0.4, "rebounded"), (0.1, "rebounded")])), (0.3, 0.7))
    close(rng(classes([(0.5, "stuck"), (0.5, "stuck")])), (1.0, 1.0))
    close(rng(classes([(0.5, "rebounded"), (0.5, "fragmented")])), (0.0, 0.0))
    close(rng(classes([(0.3, "stuck"), (0.2, "undecided"), (0.2, "error"), (0.3, "rebounded")])),
          (0.15, 0.3 + 0.2 + 0.2 + 0.15))


@pytest.mark.parametrize("args, says", [
    (["--bins", "0"], "--bins"),
    (["--bins", "10001"], "--bins"),
    (["--temperature", "293:393:3"], "--temperature"),  # a powder takes one temperature
    (["--temperature", "-5"], "--temperature"),
])
def test_dask_deposition_refuses_the_flags_the_cli_refuses(fmu_path, tmp_path, args, says):
    """The powder flags `coldspray deposition` refuses (exit 2, naming the flag) the script
    refuses too, with a usage error before any impact (it ran 0 or 10 001 classes, and a
    temperature range crashed with a traceback)."""
    powder = ["--d50", "10e-6", "--sigma-g", "1.5", "--v-ref", "600"]
    c = subprocess.run([str(CLI), "deposition", *powder, *args, *SETS, "--output", str(tmp_path / "c.csv")],
                       capture_output=True, text=True, cwd=ROOT, timeout=60)
    assert c.returncode == 2 and says in c.stderr, c.stderr
    out = tmp_path / "d.csv"
    code, _, err = run_script_status(fmu_path, *powder, *args, *SETS, "--workers", "1", "--output", str(out))
    assert code == 2 and says in err and "Traceback" not in err, err
    assert not out.exists()
