# Cases of tests/programs.sh (sourced, with its helpers) for the scene programs: biaxial,
# drained_vs_dry, mesh_dependency, peer_scene (issue 12, items 3, 5, 6, 10-12, 14). Tiny
# meshes (1x1, 1x2) and a 114-disc cell, so that the whole file runs in seconds.

echo "programs: the scene programs"

# csv_col FILE STEP COLUMN: the value in the row of that step (first column).
csv_col() { awk -F, -v s="$2" -v c="$3" '$1 == s { print $c; exit }' "$1"; }

# near A B REL: |A - B| <= REL * |B|.
near() { awk -v a="$1" -v b="$2" -v r="$3" 'BEGIN { d = a - b; if (d < 0) d = -d; m = b < 0 ? -b : b; exit !(d <= r * m) }'; }

# same_run DIR_A DIR_B: every file of DIR_A is in DIR_B with the same bytes, but for the
# wall-clock columns (global.csv: wall_s; steps.csv: dem_s, assembly_s, solve_s), the
# checkpoint (which holds the wall time) and the folder's own name in command.txt; DIR_B
# has no other file.
same_run() {
    local a=$1 b=$2 f rel bad=0
    while IFS= read -r f; do
        rel=${f#"$a"/}
        case $rel in
            */checkpoint.bin|checkpoint.bin) [ -e "$b/$rel" ] || { echo "       no $b/$rel"; bad=1; }; continue ;;
        esac
        if [ ! -e "$b/$rel" ]; then echo "       no $b/$rel"; bad=1; continue; fi
        case $rel in
            global.csv|*/global.csv) cmp -s <(cut -d, -f1-8 "$f") <(cut -d, -f1-8 "$b/$rel") ;;
            steps.csv|*/steps.csv) cmp -s <(cut -d, -f1-5,9- "$f") <(cut -d, -f1-5,9- "$b/$rel") ;;
            command.txt|*/command.txt) cmp -s <(sed "s#^$a/#DIR/#" "$f") <(sed "s#^$b/#DIR/#" "$b/$rel") ;;
            *) cmp -s "$f" "$b/$rel" ;;
        esac || { echo "       $rel differs"; bad=1; }
    done < <(find "$a" -type f | sort)
    [ "$(find "$a" -type f | wc -l)" = "$(find "$b" -type f | wc -l)" ] || { echo "       other files in $b"; bad=1; }
    return $bad
}

# kill_on_line: a run killed (SIGKILL, as a crash or a shut-down machine would) the moment a
# line of its stderr matches
. "$(dirname "${BASH_SOURCE[0]}")/kill_on_line.sh"

S="--particles 120 --large 2 --seed 11 --no-plots"

# ---- a prepared cell at 30 MPa for the cases below ----
expect "biaxial: a small cell prepared at 30 MPa" 0 -- "$B/biaxial" --mesh 1x1 $S --sigma3 30e6 --strain 1e-4 --quiet \
    --out "$T/c30"

# ---- item 3: a cell from another confinement is re-confined to the scene's sigma3 ----
expect "biaxial --cell (30 MPa) --sigma3 40e6: re-confined" 0 \
    --has "carried 30 and 30 MPa, not sigma3 = 40 MPa: re-confined to 40 and 40 MPa" -- \
    "$B/biaxial" --mesh 1x1 --cell "$T/c30/cell.rve" --sigma3 40e6 --strain 1e-4 --no-plots --out "$T/c40"
holds "biaxial --cell --sigma3 40e6: step 0 at sigma1' = 40 MPa" "step 0's sigma1' is not 40 MPa" \
    near "$(csv_col "$T/c40/global.csv" 0 3)" 40e6 0.005
holds "biaxial --cell --sigma3 40e6: the re-confined packing as cell.rve" "no cell.rve" test -s "$T/c40/cell.rve"
expect "biaxial --cell at its own sigma3: used as it is" 0 --lacks "re-confined" -- \
    "$B/biaxial" --mesh 1x1 --cell "$T/c30/cell.rve" --sigma3 30e6 --strain 1e-4 --no-plots --out "$T/c30b"
expect "biaxial --cell with a plain exchange file: says what --cell takes" 1 --has "must be an rve image" -- \
    "$B/biaxial" --mesh 1x1 --cell data/yade_cell_751.txt --strain 1e-4 --quiet --out "$T/txt"
expect "biaxial --help: --cell takes .rve images, re-confined" 0 --has "--cell .*\.rve.*rve_ucs --import FILE --save.*re-confined" -- \
    "$B/biaxial" --help

# ---- item 5: a cell whose law or state does not fit; progress of long phases ----
expect "peer_scene --cell data/yade_cell_751.txt: refused, bonded contacts named" 1 \
    --has "1246 of its 1248 contacts are bonded, but the peer's contact law has no cohesion" -- \
    timeout 60 "$B/peer_scene" --cell data/yade_cell_751.txt --steps 1 --out "$T/peer751"
holds "peer_scene refused: no output" "partial output" absent "$T/peer751"
expect "biaxial --progress: lines while preparing and during Newton iterations" 0 \
    --has "^femdem: packing: compaction: step" --has "^femdem: step 1/1 still running: iteration 1" -- \
    "$B/biaxial" --mesh 1x1 $S --strain 1e-4 --progress 1e-6 --out "$T/progress"

# ---- item 6: --meshes refused when empty, too long or without a value ----
mkdir -p "$T/existing"
expect "mesh_dependency --meshes '': refused" 2 --has "--meshes: empty value" -- \
    "$B/mesh_dependency" --meshes "" --out "$T/existing"
holds "mesh_dependency --meshes '': the folder left empty" "files written" bash -c "[ -z \"\$(ls -A \"$T/existing\")\" ]"
expect "mesh_dependency: a 7th mesh refused" 2 --has "at most 6 meshes" -- \
    "$B/mesh_dependency" --meshes 1x1,1x2,2x1,2x2,1x3,3x1,2x3 --out "$T/existing"
expect "mesh_dependency --meshes without a value" 2 --has "--meshes needs a value" --lacks "unknown option" -- \
    "$B/mesh_dependency" --out "$T/existing" --meshes

# ---- item 10: flags a program does not use are refused and left out of --help ----
expect "drained_vs_dry --condition: refused" 2 --has "unknown option '--condition'" -- "$B/drained_vs_dry" --condition dry
expect "drained_vs_dry --help: no --condition" 0 --lacks "^  --condition" --has "^  --resume" -- "$B/drained_vs_dry" --help
expect "mesh_dependency --mesh: refused" 2 --has "unknown option '--mesh'" -- "$B/mesh_dependency" --mesh 2x2
expect "mesh_dependency --help: --meshes, no --mesh" 0 --lacks "^  --mesh " --has "^  --meshes .*\(default 6x10,9x15,12x20\)" -- \
    "$B/mesh_dependency" --help
expect "biaxial --help: no --meshes" 0 --lacks "--meshes" -- "$B/biaxial" --help
expect "biaxial --resume with scene flags: refused, each named" 2 --has "--mesh, --strain cannot be given with it" -- \
    "$B/biaxial" --resume "$T/c30" --strain 0.004 --mesh 3x3 --no-plots
expect "drained_vs_dry --threads 1: honoured" 0 --has "on 1 thread" -- \
    "$B/drained_vs_dry" --mesh 1x1 --cell "$T/c30/cell.rve" --strain 1e-4 --no-plots --quiet --threads 1 --out "$T/dvd1"
expect "mesh_dependency --threads 1: honoured" 0 --has "on 1 thread" -- \
    "$B/mesh_dependency" --meshes 1x1 --cell "$T/c30/cell.rve" --sigma3 30e6 --strain 1e-4 --no-plots --quiet --threads 1 \
    --out "$T/md1"

# ---- item 12: help defaults, the written files, the counts of a resumed run ----
expect "biaxial --help: the defaults of --snapshots, --tangent, --history" 0 \
    --has "--snapshots .*\(default 0\.0035,0\.01,0\.02\)" --has "--tangent .*\(default relaxed\)" \
    --has "--history .*\(default -1,-1\)" --lacks "--(snapshots|tangent|history) .*default none" -- "$B/biaxial" --help
expect "biaxial without snapshots or checkpoints: says so" 0 --has "wrote .*global\.csv" --lacks "snapshot|checkpoint" -- \
    "$B/biaxial" --mesh 1x1 --cell "$T/c30/cell.rve" --strain 1e-4 --no-plots --quiet --snapshots 0.4 --checkpoint-every 0 \
    --out "$T/nosnap"
expect "biaxial drained: both tolerances named" 0 --has "converged to the tolerances \(force 0\.001, flow 1e-05\)" -- \
    "$B/biaxial" --mesh 1x1 --cell "$T/c30/cell.rve" --strain 1e-4 --no-plots --quiet --condition drained --out "$T/drained"

# ---- item 11: stopped before the first periodic checkpoint, resumed, same files ----
# (1e-7 of strain per DEM step: about 50 ms a step, so that the stop lands well before step 10)
R="--mesh 1x2 --cell $T/c30/cell.rve --strain 0.0012 --snapshots 0.001 --no-plots --strain-per-step 1e-7"
# shellcheck disable=SC2086
expect "biaxial: the run uninterrupted" 0 -- "$B/biaxial" $R --quiet --out "$T/whole"
cp "$T/stdout" "$T/whole.out"
# shellcheck disable=SC2086
holds "biaxial stopped after step 1 of 12 (checkpoints every 10)" "it ended before it was stopped" \
    kill_on_line "^step 1/" /dev/null "$T/stop.log" "$B/biaxial" $R --out "$T/stopped"
expect "biaxial --resume after a stop before step 10: from step 0" 0 --has "resuming at step 0 of 12" \
    --lacks "since the resume" -- "$B/biaxial" --resume "$T/stopped" --quiet
cp "$T/stdout" "$T/resumed.out"
dem_steps() { grep -Eo '[0-9]+ DEM cell-steps' "$1"; }
holds "biaxial resumed from step 0: the whole run's DEM cell-steps" "other DEM cell-steps" \
    test "$(dem_steps "$T/resumed.out")" = "$(dem_steps "$T/whole.out")"
holds "biaxial resumed: the uninterrupted run's files" "files differ" same_run "$T/whole" "$T/stopped"
mkdir -p "$T/nockpt"
cp "$T/whole/command.txt" "$T/nockpt/"
expect "biaxial --resume without checkpoint.bin: says why" 1 --has "stopped before its first step" -- \
    "$B/biaxial" --resume "$T/nockpt"
expect "biaxial --resume of a folder without command.txt" 1 --has "cannot read .*command\.txt" -- \
    "$B/biaxial" --resume "$T/existing"

# ---- item 11: a comparison stopped and resumed, each of its runs resumable alone ----
D="--mesh 1x2 $S --strain 0.0012 --snapshots 0.001 --checkpoint-every 3"
# shellcheck disable=SC2086
expect "drained_vs_dry: uninterrupted" 0 -- "$B/drained_vs_dry" $D --quiet --out "$T/dvd_whole"
# shellcheck disable=SC2086
holds "drained_vs_dry stopped in its dry run (step 5 of 12)" "it ended before it was stopped" \
    kill_on_line "^step 5/" /dev/null "$T/stop_dvd.log" "$B/drained_vs_dry" $D --out "$T/dvd_stopped"
expect "drained_vs_dry --resume" 0 --has "dry: resumed at step [0-9]+ of 12" -- \
    "$B/drained_vs_dry" --resume "$T/dvd_stopped" --quiet
holds "drained_vs_dry resumed: the uninterrupted comparison's files" "files differ" same_run "$T/dvd_whole" "$T/dvd_stopped"
expect "biaxial --resume of a comparison's run folder" 0 --has "resuming at step 12 of 12" \
    --has "0 DEM cell-steps and .* since the resume at step 12" -- \
    "$B/biaxial" --resume "$T/dvd_stopped/drained" --quiet

# ---- item 14: a failed run leaves nothing behind ----
F="--mesh 1x1 --cell $T/c30/cell.rve --strain 1e-4 --no-plots --quiet --accept-unconverged 0 --max-iters 1 --tol 1e-12"
# shellcheck disable=SC2086
expect "biaxial that fails in its first step" 1 --has "files in .* are removed" -- "$B/biaxial" $F --out "$T/failed/run"
holds "biaxial failed: no folder, no command.txt" "partial output" absent "$T/failed"
# a run that fails after committing steps keeps them: its global.csv ends at the last one
expect "biaxial that fails after committed steps" 1 --has "failed in step [0-9]+: its files in .* hold steps 0 to [1-9]" \
    -- "$B/biaxial" --mesh 1x1 --cell "$T/c30/cell.rve" --strain 0.003 --no-plots --quiet --accept-unconverged 0 \
    --max-iters 1 --out "$T/failed_late"
cp "$T/log" "$T/failed_late.log" 2> /dev/null
kept_steps() {
    local n last
    n=$(grep -oE "hold steps 0 to [0-9]+" "$T/failed_late.log" | grep -oE "[0-9]+$")
    last=$(tail -n 1 "$T/failed_late/global.csv" | cut -d, -f1)
    [ -n "$n" ] && [ "$last" = "$n" ] && [ -s "$T/failed_late/checkpoint.bin" ] && [ -s "$T/failed_late/command.txt" ]
}
holds "biaxial failed late: global.csv up to the last committed step, the checkpoint" "files missing" kept_steps
mkdir -p "$T/mine"
echo keep > "$T/mine/notes.txt"
# shellcheck disable=SC2086
expect "biaxial that fails in a folder of the user's" 1 -- "$B/biaxial" $F --out "$T/mine"
holds "biaxial failed: only the user's file left" "partial output" bash -c "[ \"\$(ls -A \"$T/mine\")\" = notes.txt ]"
expect "biaxial that fails to build its scene" 1 -- "$B/biaxial" --cell "$T/no_such.rve" --quiet --out "$T/nothing"
holds "biaxial failed to start: no folder" "partial output" absent "$T/nothing"
# shellcheck disable=SC2086
expect "drained_vs_dry that fails" 1 --has "files in .* are removed" -- "$B/drained_vs_dry" $F --out "$T/dvd_failed"
holds "drained_vs_dry failed: nothing left" "partial output" absent "$T/dvd_failed"
