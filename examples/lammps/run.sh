#!/usr/bin/env bash
# The LAMMPS comparison of `coldspray bench --case lammps`: the same copper sphere on a copper
# plate, TLSPH both bodies, ≈ 28 neighbours per particle, timed on this machine by LAMMPS'
# MACHDYN (pair_style smd/tlsph, 1 and 2 MPI ranks) and by coldspray (1 and 2 threads).
# Installs LAMMPS (PyPI wheel `lammps`, built with MACHDYN, and `mpich`) into
# examples/lammps/.venv on first use.
#   bash examples/lammps/run.sh [RES] [STEPS] [REPEAT]   µs per particle-step, 1 and 2 each
#   bash examples/lammps/run.sh scaling [R1,R2,...]       whole impacts (to 65 ns, 2 each): steps,
#                                                         wall time, exponents in N
set -euo pipefail
cd "$(dirname "$0")"
mode=speed
if [ "${1:-}" = scaling ]; then
    mode=scaling
    resolutions=${2:-8,12,16}
else
    res=${1:-12}
    steps=${2:-100}
    repeat=${3:-3}
fi
venv=.venv
if [ ! -x "$venv/bin/lmp" ]; then
    python3 -m venv "$venv"
    "$venv/bin/pip" install -q "lammps==2025.7.22.4.0" "mpich==5.0.2"
fi
export LD_LIBRARY_PATH="$PWD/$venv/lib${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}"
export OMP_NUM_THREADS=1
(cd ../.. && cargo build --release --quiet --bin coldspray)
cs=../../target/release/coldspray
if [ "$mode" = scaling ]; then
    t_end=65e-9 # s: where coldspray's impact of this case is decided (rebounded)
    rows=()
    for r in ${resolutions//,/ }; do
        # steps (10 + the impact's), atoms, wall time of both runs
        row=$("$venv/bin/mpirun" -np 2 "$venv/bin/lmp" -in in.cu_sphere_plate -log none \
            -var res "$r" -var t_end "$t_end" 2>/dev/null |
            awk '/^Loop time of/ {t += $4; n += $9; a = $12} END {print n, a, t}')
        echo "LAMMPS res $r: steps, atoms, wall s = $row" >&2
        rows+=("$r $row")
    done
    cs_json=$("$cs" bench --case lammps --scaling "$resolutions" --threads 2 --steps 20 --repeat 1 --json 2>/dev/null)
    python3 - "$cs_json" "${rows[@]}" <<'PY'
import json, math, sys
cs = json.loads(sys.argv[1])["scaling"]
lm = [tuple(float(v) for v in row.split()) for row in sys.argv[2:]]
def fit(x, y):
    lx, ly = [math.log(v) for v in x], [math.log(v) for v in y]
    mx, my = sum(lx) / len(lx), sum(ly) / len(ly)
    return sum((a - mx) * (b - my) for a, b in zip(lx, ly)) / sum((a - mx) ** 2 for a in lx)
print("| code | res | particles | steps | wall time, s (2 ranks / threads) |")
print("|---|---|---|---|---|")
for r, n, a, t in lm:
    print(f"| LAMMPS MACHDYN | {int(r)} | {int(a)} | {int(n)} | {t:.1f} |")
for p in cs:
    print(f"| coldspray | {p['resolution']} | {p['particles']} | {p['steps']} | {p['wall_time']:.1f} |")
for name, pts in (("LAMMPS", [(a, n, t) for _, n, a, t in lm]),
                  ("coldspray", [(p["particles"], p["steps"], p["wall_time"]) for p in cs])):
    n = [p[0] for p in pts]
    print(f"{name}: particle-steps ∝ N^{fit(n, [p[0] * p[1] for p in pts]):.2f}, "
          f"wall time ∝ N^{fit(n, [p[2] for p in pts]):.2f}")
PY
    exit 0
fi
# µs per particle-step of a LAMMPS run: the timed run's loop time / (steps × atoms)
lammps_us() {
    "$venv/bin/mpirun" -np "$1" "$venv/bin/lmp" -in in.cu_sphere_plate -log none \
        -var res "$res" -var nsteps "$steps" 2>/dev/null |
        awk '/^Loop time of/ {t = $4; n = $9; a = $12} END {printf "%.4f\n", 1e6 * t / (n * a)}'
}

cs_us() {
    "$cs" bench --case lammps --set numerics.resolution="$res" --steps "$steps" --threads "$1" --repeat 1 \
        --json 2>/dev/null | python3 -c 'import json, sys; print(json.load(sys.stdin)["us_per_particle_step"])'
}
# one timing of the same steps each (coldspray: --repeat 1, as LAMMPS runs them once)
# the four timings take turns, so that a slower spell of the machine does not fall on one only;
# the ratios are taken within each round (the machine's speed drifts between rounds)
rounds=()
for k in $(seq "$repeat"); do
    row="$(lammps_us 1) $(lammps_us 2) $(cs_us 1) $(cs_us 2)"
    echo "round $k of $repeat: LAMMPS 1 / 2, coldspray 1 / 2 = $row" >&2
    rounds+=("$row")
done
python3 - "$res" "$steps" "${rounds[@]}" <<'PY'
import statistics, sys
res, steps = sys.argv[1], sys.argv[2]
rows = [tuple(map(float, r.split())) for r in sys.argv[3:]]
print(f"lammps case, resolution {res}, {steps} timed steps, {len(rows)} rounds; µs per particle-step")
print("| round | LAMMPS 1 rank | LAMMPS 2 ranks | coldspray 1 thread | coldspray 2 threads | ratio at 1 | ratio at 2 |")
print("|---|---|---|---|---|---|---|")
for k, (l1, l2, c1, c2) in enumerate(rows, 1):
    print(f"| {k} | {l1:.2f} | {l2:.2f} | {c1:.2f} | {c2:.2f} | {l1 / c1:.2f}x | {l2 / c2:.2f}x |")
r1 = [l1 / c1 for l1, _, c1, _ in rows]
r2 = [l2 / c2 for _, l2, _, c2 in rows]
print(f"coldspray over LAMMPS: {min(r1):.2f}-{max(r1):.2f}x on 1 (median {statistics.median(r1):.2f}), "
      f"{min(r2):.2f}-{max(r2):.2f}x on 2 (median {statistics.median(r2):.2f}); "
      "issue 5's bound, 0.5 against LAMMPS' 2.0-2.3 on 2, is 4.0-4.6x")
print("speed-up 1 -> 2: LAMMPS " + ", ".join(f"{l1 / l2:.2f}" for l1, l2, _, _ in rows)
      + "; coldspray " + ", ".join(f"{c1 / c2:.2f}" for _, _, c1, c2 in rows))
PY
