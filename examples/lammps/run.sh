#!/usr/bin/env bash
# The LAMMPS comparison of `coldspray bench --case lammps`: the same copper sphere on a copper
# plate, TLSPH both bodies, ≈ 28 neighbours per particle, timed on this machine by LAMMPS'
# MACHDYN (pair_style smd/tlsph, 1 and 2 MPI ranks) and by coldspray (1 and 2 threads).
# Installs LAMMPS (PyPI wheel `lammps`, built with MACHDYN, and `mpich`) into
# examples/lammps/.venv on first use.
#   bash examples/lammps/run.sh [RES] [STEPS] [REPEAT]   µs per particle-step, 1 and 2 each
#   bash examples/lammps/run.sh scaling [R1,R2,...] [EOS] whole impacts on 2 each, LAMMPS to the
#                                 time coldspray decided at: steps, wall time, exponents in N
#                                 (EOS: a LAMMPS EOS keyword instead of the deck's, "*EOS_LINEAR")
set -euo pipefail
cd "$(dirname "$0")"
mode=speed
if [ "${1:-}" = scaling ]; then
    mode=scaling
    resolutions=${2:-8,12,16}
    eos=${3:-} # e.g. "*EOS_LINEAR" instead of the deck's Mie-Grüneisen EOS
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
log=$PWD/run.log # LAMMPS' and coldspray's own output of the last call, for when a run fails
: >"$log"
fail() {
    echo "run.sh: $1 (see $log)" >&2
    exit 1
}
if [ "$mode" = scaling ]; then
    # coldspray first: each LAMMPS run then goes to the simulated time at which coldspray
    # decided the impact at that resolution
    cs_json=$("$cs" bench --case lammps --scaling "$resolutions" --threads 2 --steps 20 \
        --repeat 1 --json 2>>"$log") || fail "coldspray bench --scaling failed"
    rows=()
    for r in ${resolutions//,/ }; do
        t_end=$(python3 -c 'import json, sys; print(next(p["time"] for p in json.loads(sys.argv[1])["scaling"] if p["resolution"] == int(sys.argv[2])))' "$cs_json" "$r")
        # steps (10 + the impact's), atoms, wall time of both runs
        eos_var=()
        [ -z "$eos" ] || eos_var=(-var eos "$eos")
        if "$venv/bin/mpirun" -np 2 "$venv/bin/lmp" -in in.cu_sphere_plate -log none \
            -var res "$r" -var t_end "$t_end" "${eos_var[@]}" >"$log.$r" 2>>"$log"; then
            row=$(awk '/^Loop time of/ {t += $4; n += $9; a = $12} END {if (n > 0) print n, a, t}' "$log.$r")
            [ -n "$row" ] || fail "no LAMMPS timing at resolution $r"
            # particles LAMMPS deleted because det F left its stable range
            deleted=$(grep -c '^deleting particle' "$log.$r" || true)
            echo "LAMMPS res $r to $t_end s: steps, atoms, wall s = $row; $deleted deleted" >&2
            rows+=("$r $row $deleted")
        else
            # a run that LAMMPS aborts is reported, not timed
            echo "LAMMPS res $r FAILED: $(grep -c '^deleting particle' "$log.$r") particles deleted" \
                "(det F out of range), then: $(grep -m1 '^ERROR' "$log.$r")" >&2
        fi
    done
    python3 - "$cs_json" "${rows[@]+"${rows[@]}"}" <<'PY'
import json, math, sys
cs = json.loads(sys.argv[1])["scaling"]
lm = [tuple(float(v) for v in row.split()) for row in sys.argv[2:]]
done = {int(r) for r, *_ in lm}
failed = [p["resolution"] for p in cs if p["resolution"] not in done]
def fit(x, y):
    if len(set(x)) < 2:
        return float("nan")
    lx, ly = [math.log(v) for v in x], [math.log(v) for v in y]
    mx, my = sum(lx) / len(lx), sum(ly) / len(ly)
    return sum((a - mx) * (b - my) for a, b in zip(lx, ly)) / sum((a - mx) ** 2 for a in lx)
end = {p["resolution"]: p["time"] for p in cs}
print("| code | res | particles | simulated, ns | steps | wall time, s (2 ranks / threads) | particles deleted |")
print("|---|---|---|---|---|---|---|")
for r, n, a, t, dl in lm:
    print(f"| LAMMPS MACHDYN | {int(r)} | {int(a)} | {end[int(r)] * 1e9:.1f} | {int(n)} | {t:.1f} | {int(dl)} |")
for p in cs:
    print(f"| coldspray | {p['resolution']} | {p['particles']} | {p['time'] * 1e9:.1f} | {p['steps']} | {p['wall_time']:.1f} | — |")
for r in failed:
    print(f"| LAMMPS MACHDYN | {r} | — | {end[r] * 1e9:.1f} | failed (see run.sh's stderr) | — | — |")
for name, pts in (("LAMMPS" + (f" (resolutions {sorted(done)} only)" if failed else ""),
                   [(a, n, t) for _, n, a, t, _ in lm]),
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
        -var res "$res" -var nsteps "$steps" >"$log.out" 2>>"$log" ||
        fail "LAMMPS failed on $1 rank(s)"
    awk '/^Loop time of/ {t = $4; n = $9; a = $12} END {if (n > 0) printf "%.4f\n", 1e6 * t / (n * a)}' "$log.out"
}
cs_us() {
    "$cs" bench --case lammps --set numerics.resolution="$res" --steps "$steps" --threads "$1" \
        --repeat 1 --json 2>>"$log" |
        python3 -c 'import json, sys; print(json.load(sys.stdin)["us_per_particle_step"])'
}
# one timing of the same steps each (coldspray: --repeat 1, as LAMMPS runs them once)
# the four timings take turns, so that a slower spell of the machine does not fall on one only;
# the ratios are taken within each round (the machine's speed drifts between rounds)
rounds=()
for k in $(seq "$repeat"); do
    l1=$(lammps_us 1) && l2=$(lammps_us 2) && c1=$(cs_us 1) && c2=$(cs_us 2) ||
        fail "a timing failed in round $k"
    [ -n "$l1" ] && [ -n "$l2" ] || fail "no LAMMPS timing in round $k"
    row="$l1 $l2 $c1 $c2"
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
      f"{min(r2):.2f}-{max(r2):.2f}x on 2 (median {statistics.median(r2):.2f})")
print("speed-up 1 -> 2: LAMMPS " + ", ".join(f"{l1 / l2:.2f}" for l1, l2, _, _ in rows)
      + "; coldspray " + ", ".join(f"{c1 / c2:.2f}" for _, _, c1, c2 in rows))
PY
