#!/usr/bin/env bash
# The example programs as a user meets them: each case runs a command and checks its exit
# status, what it prints and the files it leaves. `make test` runs this after building
# the examples (in build/); the last line is "N passed, N failed".
# Usage: bash tests/programs.sh [SUBSTRING]   (only the cases whose name contains it)
# More cases: every tests/programs_*.sh is sourced after these, with the same helpers.
set -u
B=${B:-build}
ONLY=${1:-}
T=$(mktemp -d "${TMPDIR:-/tmp}/femdem_programs.XXXXXX")
trap 'rm -rf "$T"' EXIT
passed=0
failed=0

_skip() { [ -n "$ONLY" ] && [[ "$1" != *"$ONLY"* ]]; }
_fail() {
    failed=$((failed + 1))
    printf '  FAIL %s: %s\n' "$1" "$2"
    if [ -f "$T/log" ]; then sed -e 's/^/       | /' "$T/log" | head -n 12; fi
}
_pass() { passed=$((passed + 1)); printf '  ok   %s\n' "$1"; }

# expect NAME RC [--has REGEX]... [--lacks REGEX]... [--quiet-stderr] -- COMMAND...
#   RC: an exit status, or "nonzero". --has / --lacks: extended regexes on stdout + stderr;
#   --quiet-stderr: nothing on stderr (e.g. --help goes to stdout).
expect() {
    local name=$1 want=$2
    shift 2
    local has=() lacks=() quiet=0
    while [ "$1" != "--" ]; do
        case $1 in
            --has) has+=("$2"); shift 2 ;;
            --lacks) lacks+=("$2"); shift 2 ;;
            --quiet-stderr) quiet=1; shift ;;
            *) echo "programs.sh: bad expect option $1" >&2; exit 2 ;;
        esac
    done
    shift
    _skip "$name" && return 0
    "$@" > "$T/stdout" 2> "$T/stderr"
    local rc=$?
    cat "$T/stdout" "$T/stderr" > "$T/log"
    if [ "$want" = nonzero ]; then
        [ "$rc" -ne 0 ] || { _fail "$name" "exit status 0, expected non-zero"; return 0; }
    elif [ "$rc" -ne "$want" ]; then
        _fail "$name" "exit status $rc, expected $want"
        return 0
    fi
    local r
    for r in "${has[@]+"${has[@]}"}"; do
        grep -Eq -- "$r" "$T/log" || { _fail "$name" "no line matches '$r'"; return 0; }
    done
    for r in "${lacks[@]+"${lacks[@]}"}"; do
        if grep -Eq -- "$r" "$T/log"; then _fail "$name" "a line matches '$r'"; return 0; fi
    done
    if [ "$quiet" = 1 ] && [ -s "$T/stderr" ]; then _fail "$name" "wrote to stderr"; return 0; fi
    _pass "$name"
}

# holds NAME DESCRIPTION COMMAND...: the command (a check on files) must succeed.
holds() {
    local name=$1 what=$2
    shift 2
    _skip "$name" && return 0
    rm -f "$T/log"
    if "$@"; then _pass "$name"; else _fail "$name" "$what"; fi
}

# every_within CSV COLUMN TARGET REL: every data row's column within REL of TARGET.
every_within() {
    awk -F, -v c="$2" -v t="$3" -v r="$4" '
        /^#/ || $1 == "eps1" { next }
        { n++; d = $c - t; if (d < 0) d = -d; if (d > r * t) bad++ }
        END { if (n == 0 || bad) { printf "       %d of %d rows off by more than %g\n", bad, n, r; exit 1 } }' "$1"
}

absent() { local f; for f in "$@"; do [ ! -e "$f" ] || { echo "       $f exists"; return 1; }; done; }

echo "programs: flags, messages and files of the example programs"

# ---- up_fem: steps in which nothing flows converge (issue 12, item 1) ----
for a in "--k 0" "--k 1e-30" "--k 1e-22" "--dt 0" "--dt 1e9"; do
    # shellcheck disable=SC2086
    expect "terzaghi $a" 0 --lacks "not converged" -- "$B/terzaghi" --quiet $a
done
for a in "--k 0" "--dt 0" "--dt 1e9"; do
    # shellcheck disable=SC2086
    expect "mandel $a" 0 --lacks "not converged" -- "$B/mandel" --quiet $a
done
expect "biaxial drained, very permeable (grain 1 m, tortuosity 1e-3)" 0 --has "5 of 5 steps converged" -- \
    "$B/biaxial" --mesh 2x4 --particles 200 --strain 0.0005 --condition drained --grain-diameter 1 --tortuosity 1e-3 \
    --no-plots --quiet --out "$T/drained"

# ---- the comparisons with closed forms say when they could not be made ----
expect "terzaghi --dt 1e-9: window not reached" 0 --has "not computed" --lacks "0\.0000 %" -- "$B/terzaghi" --quiet --dt 1e-9
expect "mandel --dt 1e-9: window not reached" 0 --has "not computed" --lacks "0\.0000 %" -- "$B/mandel" --quiet --dt 1e-9
expect "terzaghi --dt 1e9: steps over the window" 0 --has "no step ends inside" -- "$B/terzaghi" --quiet --dt 1e9
expect "terzaghi --k 0: nothing drains" 0 --has "k = 0: nothing drains" -- "$B/terzaghi" --quiet --k 0
expect "mandel --k 0: nothing drains" 0 --has "\(k = 0: nothing drains\)" -- "$B/mandel" --quiet --k 0
# dt = 0 at the default k: the reason is the time step, not the permeability
for p in terzaghi mandel; do
    expect "$p --dt 0: no time passes" 0 --has "\(dt = 0: no time passes, so nothing drains\)" --lacks "k = 0" -- \
        "$B/$p" --quiet --dt 0
done
expect "terzaghi --k 0 --dt 0: both named" 0 --has "\(k = 0 and dt = 0: nothing drains, and no time passes\)" -- \
    "$B/terzaghi" --quiet --k 0 --dt 0
expect "terzaghi --dt 1e-4: part of the window" 0 --has "T <= 0\.10.. \(the run ends there\)" -- "$B/terzaghi" --quiet --dt 1e-4
expect "terzaghi default" 0 --has "over 0\.05 <= T <= 1: 0\.3220 %" -- "$B/terzaghi" --quiet

# ---- flags: refused with the value named, integers called integers ----
expect "terzaghi --nz 1e9" 2 --has "'1e9' is not an integer in \[1, 4000\]" -- "$B/terzaghi" --nz 1e9
expect "rve_ucs --particles abc" 2 --has "'abc'" -- "$B/rve_ucs" --particles abc
expect "rve_ucs --particles -5" 2 --has "'-5' is not an integer" -- "$B/rve_ucs" --particles -5
expect "rve_ucs --seed abc" 2 --has "--seed: 'abc'" -- "$B/rve_ucs" --seed abc
expect "rve_ucs --thickness nan" 2 --has "--thickness: 'nan'" -- "$B/rve_ucs" --thickness nan
expect "rve_ucs --max-strain 1e-9" 2 --has "--max-strain: '1e-9'" -- "$B/rve_ucs" --max-strain 1e-9
expect "rve_ucs --bogus" 2 --has "unknown option '--bogus'" -- "$B/rve_ucs" --bogus
expect "rve_biaxial --sigma3 abc" 2 --has "--sigma3: 'abc'" -- "$B/rve_biaxial" --sigma3 abc
expect "rve_biaxial --sigma3 -5e6" 2 --has "--sigma3: '-5e6'" -- "$B/rve_biaxial" --sigma3 -5e6
expect "rve_biaxial --csv without --sigma3" 2 --has "--csv needs --sigma3" -- "$B/rve_biaxial" --csv "$T/x.csv"
expect "rve_ucs --help" 0 --quiet-stderr --has "--particles .*\(default 800\)" \
    --has "--thickness .*\(default 0\.00671, or the imported file's\)" --lacks "--out|--sigma3" -- "$B/rve_ucs" --help
expect "rve_biaxial --help" 0 --quiet-stderr --has "--sigma3 .*\(default: the sweep 0-80 MPa\)" \
    --has "--out .*\(default out/rve_biaxial\)" --lacks "--particles" -- "$B/rve_biaxial" --help

# ---- cells: sizes, files and laws ----
expect "rve_ucs --particles 8: too small, says what it needs" 1 --has "n_particles = 9 or more" -- \
    "$B/rve_ucs" --particles 8 --max-strain 1e-4
for n in 25 26; do
    expect "rve_ucs --particles $n: the large disc left out" 0 --has "cell: prepared, 2[0-9] discs" -- \
        "$B/rve_ucs" --particles "$n" --max-strain 1e-4
done
mkdir -p "$T/folder"
expect "rve_ucs --load FOLDER" 1 --has "cannot read .*a folder" --lacks "9223372036854775807" -- "$B/rve_ucs" --load "$T/folder"
printf 'cell 1e300 0 0 1e300\nthickness 0.01\ndiscs 1\n0 0 0.001\ncontacts 0\n' > "$T/huge.txt"
expect "rve_ucs --import a 1e300 m cell" 1 --has "must be finite" --lacks "nan" -- "$B/rve_ucs" --import "$T/huge.txt"
expect "rve_ucs --import a cohesionless cell" 1 --has "no bonded contact" --lacks "GPa" -- \
    "$B/rve_ucs" --import data/yade_cell_400.txt
expect "rve_ucs: no peak within --max-strain" 0 --has "UCS not reached within --max-strain" --lacks "nan" -- \
    "$B/rve_ucs" --particles 120 --max-strain 1e-4
expect "rve_ucs --progress: progress lines" 0 --has "^rve_ucs: (compaction|confinement|eps1)" -- \
    "$B/rve_ucs" --particles 300 --max-strain 0.004 --progress 0.05
expect "rve_ucs: a small cell for the cases below" 0 -- "$B/rve_ucs" --particles 120 --max-strain 1e-4 --save "$T/small.rve"

# ---- rve_biaxial: sigma3 held within 1 % over the whole curve (item 2), no "(nan)" ----
expect "rve_biaxial peer cell at 40 MPa" 0 --has "held within 0\.[0-9]+ %" -- "$B/rve_biaxial" \
    --import data/yade_cell_751.txt --thickness 0.00821 --sigma3 40e6 --csv "$T/peer40.csv"
holds "rve_biaxial peer cell: every sigma3 within 1 %" "sigma3 drifted" every_within "$T/peer40.csv" 3 40e6 0.01
expect "rve_biaxial default cell at 40 MPa" 0 --has "held within 0\.[0-9]+ %" -- "$B/rve_biaxial" --sigma3 40e6 \
    --csv "$T/default40.csv"
holds "rve_biaxial default cell: every sigma3 within 1 %" "sigma3 drifted" every_within "$T/default40.csv" 3 40e6 0.01
expect "rve_biaxial isotropic collapse: no (nan)" 0 --has "compaction \(isotropic, before shear\)" --lacks "nan" -- \
    "$B/rve_biaxial" --load "$T/small.rve" --max-strain 0.002 --sigma3 2e8 --csv "$T/iso.csv"

# ---- a failed run leaves no partial output (item 14) ----
expect "terzaghi out of memory" 1 --has "system matrix" -- \
    bash -c "ulimit -v 2000000; exec \"$B/terzaghi\" --nz 4000 --dense --csv \"$T/t.csv\""
holds "terzaghi failed: no CSV left" "partial output" absent "$T/t.csv" "$T/t.csv.part"
expect "mandel out of memory" 1 --has "system matrix" -- \
    bash -c "ulimit -v 2000000; exec \"$B/mandel\" --nx 2000 --ny 20 --dense --csv \"$T/m.csv\""
holds "mandel failed: no CSV left" "partial output" absent "$T/m.csv" "$T/m.csv.part"
expect "rve_ucs whose CSV cannot be written" 1 --has "cannot write" -- \
    "$B/rve_ucs" --load "$T/small.rve" --save "$T/s.rve" --chains "$T/chains.csv" --csv "$T/no/such/x.csv"
holds "rve_ucs failed: no --save, --chains left" "partial output" absent "$T/s.rve" "$T/s.rve.part" "$T/chains.csv"
mkdir -p "$T/sweep/curve_40.csv"
expect "rve_biaxial sweep with a curve that cannot be written" 1 --has "error writing" -- \
    "$B/rve_biaxial" --load "$T/small.rve" --max-strain 0.002 --progress 0 --out "$T/sweep"
holds "rve_biaxial failed: no curve or envelope left" "partial output" \
    bash -c "[ -z \"\$(find \"$T/sweep\" -type f)\" ]"

for f in tests/programs_*.sh; do
    # shellcheck disable=SC1090
    [ -e "$f" ] && . "$f"
done
echo "$passed passed, $failed failed"
[ "$failed" -eq 0 ]
