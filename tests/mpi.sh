#!/usr/bin/env bash
# The MPI build (make mpi) against the plain one: a 2x4 and a short 6x10 undrained scene
# give the same bytes in global.csv, steps.csv (but the wall-clock columns), history.csv
# and the snapshots for mpirun -np 1, 2, 3, 4 (oversubscribed), each with 1 and 2 threads;
# a run killed under -np 3 and resumed (with -np 3, with -np 2, and with the plain build)
# gives the same files; a bad flag and more ranks than Gauss points end every rank with
# one message; the 2x4 scene with the line search (its cells put back) under -np 3 gives the
# plain build's bytes. Skipped (with a line saying so) when mpicc or mpirun is missing.
# Usage: bash tests/mpi.sh [BUILD]   (BUILD holds biaxial and mpi/biaxial; default build)
# The last line is "N passed, N failed".
set -u
B=${1:-build}
passed=0
failed=0
ok() { passed=$((passed + 1)); printf '  ok   %s\n' "$1"; }
bad() { failed=$((failed + 1)); printf '  FAIL %s\n' "$1"; [ -z "${2:-}" ] || printf '       %s\n' "$2"; }
echo "mpi: the MPI build against the plain one"
if ! command -v mpirun > /dev/null 2>&1 || [ ! -x "$B/mpi/biaxial" ]; then
    echo "mpi: skipped: no mpirun or no $B/mpi/biaxial (bash tools/deps.sh mpi as root, then make mpi)"
    echo "$passed passed, $failed failed"
    exit 0
fi
. "$(dirname "${BASH_SOURCE[0]}")/kill_on_line.sh"
T=$(mktemp -d "${TMPDIR:-/tmp}/femdem_mpi.XXXXXX")
trap 'rm -rf "$T"' EXIT
MPIRUN=(mpirun --oversubscribe)
[ "$(id -u)" = 0 ] && MPIRUN+=(--allow-run-as-root)
export OMP_NUM_THREADS=1

# same DIR_A DIR_B: the scene's files of A are in B with the same bytes, but for the
# wall-clock columns (global.csv: wall_s; steps.csv: dem_s, assembly_s, solve_s).
same() {
    local a=$1 b=$2 f rel out=""
    for f in "$a"/global.csv "$a"/steps.csv "$a"/history.csv "$a"/snap_*; do
        rel=${f#"$a"/}
        [ -e "$f" ] || { out="$out no $f;"; continue; }
        [ -e "$b/$rel" ] || { out="$out no $b/$rel;"; continue; }
        case $rel in
            global.csv) cmp -s <(cut -d, -f1-8 "$f") <(cut -d, -f1-8 "$b/$rel") ;;
            steps.csv) cmp -s <(cut -d, -f1-5,9- "$f") <(cut -d, -f1-5,9- "$b/$rel") ;;
            *) cmp -s "$f" "$b/$rel" ;;
        esac || out="$out $rel differs;"
    done
    [ -z "$out" ] || { echo "$out"; return 1; }
}

S="--particles 120 --large 2 --seed 11 --no-plots --quiet"
if ! nice "$B/biaxial" --mesh 1x1 $S --sigma3 40e6 --strain 1e-4 --checkpoint-every 0 --out "$T/cell" > /dev/null; then
    bad "a small cell for the scenes" "build/biaxial --mesh 1x1 failed"
    echo "$passed passed, $failed failed"
    exit 1
fi
C="--cell $T/cell/cell.rve --sigma3 40e6 --condition undrained --no-plots --quiet"
SMALL="--mesh 2x4 $C --dt 20 --strain 0.005 --snapshots 0.003 --history -1,5"
LARGE="--mesh 6x10 $C --dt 20 --strain 0.0004 --snapshots 0.0004"

for scene in SMALL LARGE; do
    flags=${!scene}
    name=$(echo "$flags" | cut -d' ' -f2)
    if ! nice "$B/biaxial" $flags --out "$T/$scene.plain" > /dev/null 2> "$T/err"; then
        bad "$name: the plain build runs" "$(tail -n 2 "$T/err")"
        continue
    fi
    # the scene must do something the distribution could get wrong: bonds break in it
    broke=$(awk -F, 'NR > 1 && $6 > 0 { n++ } END { print n + 0 }' "$T/$scene.plain/global.csv")
    if [ "$scene" = SMALL ]; then
        [ "$broke" -gt 0 ] && ok "$name: bonds break in the scene ($broke steps with N_g > 0)" ||
            bad "$name: bonds break in the scene" "no step with N_g > 0: the comparison would test little"
    fi
    for np in 1 2 3 4; do
        for th in 1 2; do
            d="$T/$scene.np$np.t$th"
            if ! OMP_NUM_THREADS=$th nice "${MPIRUN[@]}" -np $np "$B/mpi/biaxial" $flags --threads $th --out "$d" > /dev/null 2> "$T/err"; then
                bad "$name: mpirun -np $np, $th thread(s) runs" "$(tail -n 2 "$T/err")"
                continue
            fi
            if why=$(same "$T/$scene.plain" "$d"); then
                ok "$name: mpirun -np $np, $th thread(s): the plain build's bytes"
            else
                bad "$name: mpirun -np $np, $th thread(s): the plain build's bytes" "$why"
            fi
        done
    done
done

# ---- the line search: its cells put back point by point, on their owners ----
L="$SMALL --line-search 2"
if nice "$B/biaxial" $L --out "$T/L.plain" > /dev/null 2> "$T/err" &&
    OMP_NUM_THREADS=2 nice "${MPIRUN[@]}" -np 3 "$B/mpi/biaxial" $L --threads 2 --out "$T/L.np3" > /dev/null 2> "$T/err"; then
    if why=$(same "$T/L.plain" "$T/L.np3"); then
        ok "2x4 --line-search 2: mpirun -np 3, 2 threads: the plain build's bytes"
    else
        bad "2x4 --line-search 2: mpirun -np 3, 2 threads: the plain build's bytes" "$why"
    fi
else
    bad "2x4 --line-search 2: the plain build and mpirun -np 3 run" "$(tail -n 2 "$T/err")"
fi

# ---- a run killed under -np 3, resumed ----
# 50 load steps: the kill at the 9th leaves 41 to go, so that it lands inside the run even when the
# machine is fast (with 25 a fast machine once finished the run before the kill)
K="--mesh 2x4 $C --dt 10 --strain 0.005 --snapshots 0.003 --history -1,5 --checkpoint-every 4"
killed() {
    # killed the moment its 9th step's line arrives (tests/kill_on_line.sh); niced, so that the
    # reader is not starved by the three ranks. A launch that ends at once with nothing from the
    # program (mpirun's own failure to start, seen on a loaded machine) is tried again, up to
    # three times; its output is in the message otherwise.
    local d=$1 launch
    for launch in 1 2 3; do
        rm -rf "$d"
        kill_on_line "^step 9/" "$T/kill.out" "$T/kill.log" \
            nice "${MPIRUN[@]}" -np 3 "$B/mpi/biaxial" ${K/--quiet/} --out "$d" && return 0
        [ -s "$T/kill.log" ] && break
        echo "  (launch $launch under -np 3 ended at once with nothing from the program; again)"
    done
    if [ $killed_seen = 0 ]; then
        why_killed="it had not reached step 9 (exit $killed_rc): $(tail -n 3 "$T/kill.log" "$T/kill.out" 2> /dev/null | tr '\n' ' ')"
    else
        why_killed="the run ended before it was killed (exit $killed_rc)"
    fi
    return 1
}
nice "$B/biaxial" $K --out "$T/K.plain" > /dev/null 2>&1
for how in "np3" "np2" "plain"; do
    d="$T/K.$how"
    if ! killed "$d"; then
        bad "killed under -np 3 at step 9 ($how resume)" "$why_killed"
        continue
    fi
    last=$(tail -n 1 "$d/global.csv" | cut -d, -f1)
    case $how in
        np3) cmd=("${MPIRUN[@]}" -np 3 "$B/mpi/biaxial") ;;
        np2) cmd=("${MPIRUN[@]}" -np 2 "$B/mpi/biaxial") ;;
        plain) cmd=("$B/biaxial") ;;
    esac
    if ! nice "${cmd[@]}" --resume "$d" --quiet > /dev/null 2> "$T/err"; then
        bad "killed under -np 3 at step $last, resumed ($how)" "$(tail -n 2 "$T/err")"
    elif why=$(same "$T/K.plain" "$d"); then
        ok "killed under -np 3 at step $last, resumed with ${how/np/-np }: the uninterrupted run's bytes"
    else
        bad "killed under -np 3 at step $last, resumed ($how): the uninterrupted run's bytes" "$why"
    fi
done

# ---- errors end every rank with one message ----
out=$(nice "${MPIRUN[@]}" -np 3 "$B/mpi/biaxial" --mesh 2x4 --cell "$T/cell/cell.rve" --sigma3 -5 --no-plots --out "$T/e1" 2>&1)
rc=$?
n=$(printf '%s\n' "$out" | grep -c "sigma3")
[ $rc -ne 0 ] && [ "$n" -eq 1 ] && ok "a bad flag under -np 3: exit $rc, one message" ||
    bad "a bad flag under -np 3: one message and a failing exit" "exit $rc, $n lines naming sigma3: $out"
out=$(timeout 60 nice "${MPIRUN[@]}" -np 5 "$B/mpi/biaxial" --mesh 1x1 --cell "$T/cell/cell.rve" --sigma3 40e6 --no-plots --quiet --strain 1e-4 --out "$T/e2" 2>&1)
rc=$?
n=$(printf '%s\n' "$out" | grep -c "5 MPI ranks for 4 Gauss points")
[ $rc -ne 0 ] && [ $rc -ne 124 ] && [ "$n" -eq 1 ] && ok "-np 5 for 4 Gauss points: refused once, no hang" ||
    bad "-np 5 for 4 Gauss points: refused once, no hang" "exit $rc: $out"
# a cell that blows up (far too few DEM steps for its 0.5 % increment; no halving of the step
# and no best iterate committed in its place, either of which carries it) on one rank of 3:
# every rank ends, with the plain build's message once, naming the rank besides the point and
# step (the timeout only catches a hang)
BLOW="--mesh 2x4 --cell $T/cell/cell.rve --sigma3 40e6 --strain 0.01 --dt 500 --strain-per-step 0.05 --min-steps 1 --settle-max 50 --max-cuts 0 --accept-unconverged 0 --no-plots --quiet"
plain=$(nice "$B/biaxial" $BLOW --out "$T/e3" 2>&1 | grep "load step .*Gauss point")
out=$(timeout 600 nice "${MPIRUN[@]}" -np 3 "$B/mpi/biaxial" $BLOW --out "$T/e4" 2>&1)
rc=$?
msg=$(printf "%s\n" "$out" | grep "load step .*Gauss point")
g=$(printf '%s\n' "$plain" | sed -n 's/.*Gauss point \([0-9]*\) (element \([0-9]*\)).*/\1/p')
r=0 # the owner of point g: rank r holds [32 r / 3, 32 (r + 1) / 3)
while [ -n "$g" ] && [ $r -lt 2 ] && [ $(( 32 * (r + 1) / 3 )) -le "$g" ]; do r=$((r + 1)); done
want=$(printf '%s\n' "$plain" | sed "s/(element \([0-9]*\))/(element \\1, rank $r)/")
if [ -n "$plain" ] && [ $rc -ne 0 ] && [ $rc -ne 124 ] && [ "$msg" = "$want" ]; then
    ok "a cell that blows up under -np 3: one message, the plain one's with its rank: ${msg#*: }"
else
    bad "a cell that blows up under -np 3: one message, the plain one's with its rank" "exit $rc; plain: '$plain'; mpi: '$msg'"
fi
echo "$passed passed, $failed failed"
[ "$failed" -eq 0 ]
