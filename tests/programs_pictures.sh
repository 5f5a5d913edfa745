# Cases of tests/programs.sh (sourced, with its helpers) for the pictures of terzaghi and
# mandel at legitimate extremes (k = 0, dt = 0: a picture without the time scale, with a
# note naming why, never inf or nan in the script), and for output folders gnuplot cannot
# be given (a line break), refused by every program that draws before it writes anything.
# Needs gnuplot; without it the programs draw nothing and these cases are left out.

echo "programs: pictures at the extremes, folders gnuplot cannot read"

if ! command -v gnuplot > /dev/null 2>&1; then
    echo "  (gnuplot is not installed: the picture cases are left out)"
else
    # png FILE: a non-empty PNG file.
    png() { [ -s "$1" ] && [ "$(head -c 8 "$1" | od -An -tx1 | tr -d ' \n')" = 89504e470d0a1a0a ]; }
    # no_inf_nan FILE: no number in the gnuplot script is inf or nan.
    no_inf_nan() { ! grep -Eiqw -- '-?(inf|nan)' "$1"; }

    # ---- k = 0 and dt = 0 are legitimate: rc 0, the picture drawn, the reason in its title ----
    for c in "terzaghi --k 0|k = 0: nothing drains" "terzaghi --dt 0|dt = 0: no time passes, so nothing drains" \
             "mandel --k 0|k = 0: nothing drains" "mandel --dt 0|dt = 0: no time passes, so nothing drains"; do
        run=${c%%|*} why=${c#*|}
        prog=${run%% *} arg=${run#* }
        d="$T/pic_${prog}_${arg// /}"
        # shellcheck disable=SC2086
        expect "$run --out D: rc 0, no gnuplot error" 0 --lacks "gnuplot failed|undefined" -- "$B/$prog" $arg --quiet --out "$d"
        holds "$run --out D: $prog.png drawn" "no PNG in $d" png "$d/$prog.png"
        holds "$run --out D: no inf or nan in $prog.gp" "inf or nan in $d/$prog.gp" no_inf_nan "$d/$prog.gp"
        holds "$run --out D: the picture says why ($why)" "no note in $d/$prog.gp" grep -qF "$why" "$d/$prog.gp"
    done
    # a run that ends before the window, and steps that jump over it: still drawn, and said
    for c in "terzaghi --dt 1e-9|the run ends at T = " "mandel --dt 1e-9|the run ends at c t/a^2 = " \
             "terzaghi --dt 1e9|T = 0.000" "mandel --dt 1e9|jump over 1e-3 to 1"; do
        run=${c%%|*} why=${c#*|}
        prog=${run%% *} arg=${run#* }
        d="$T/pic_${prog}_${arg// /}"
        # shellcheck disable=SC2086
        expect "$run --out D: rc 0" 0 --lacks "gnuplot failed|undefined" -- "$B/$prog" $arg --quiet --out "$d"
        holds "$run --out D: $prog.png drawn, no inf or nan" "no PNG, inf or nan, or no note in $d/$prog.gp" \
            bash -c "$(declare -f png no_inf_nan); png '$d/$prog.png' && no_inf_nan '$d/$prog.gp' && grep -qF '$why' '$d/$prog.gp'"
    done
    # the default pictures keep their time scale and all five isochrones
    expect "terzaghi --out D: the default picture" 0 -- "$B/terzaghi" --quiet --out "$T/pic_terzaghi"
    # isochrones FILE: the titles of the isochrones in a terzaghi.gp, on one line
    isochrones() { grep -o "title 'T = [0-9.]*'" "$1" | tr '\n' ' '; }
    five="title 'T = 0.050' title 'T = 0.101' title 'T = 0.201' title 'T = 0.503' title 'T = 1.006' "
    holds "terzaghi default: five isochrones in T, no note" "other isochrones" \
        bash -c "$(declare -f isochrones); [ \"\$(isochrones '$T/pic_terzaghi/terzaghi.gp')\" = \"$five\" ] && ! grep -q 'before T' '$T/pic_terzaghi/terzaghi.gp'"
    expect "mandel --out D: the default picture" 0 -- "$B/mandel" --quiet --out "$T/pic_mandel"
    holds "mandel default: on the log axis of c t/a^2" "no log axis" grep -q "^set logscale x" "$T/pic_mandel/mandel.gp"

    # ---- a folder name with a line break: refused before anything is written ----
    # nl_dir PROGRAM: a folder of its own, with a line break in its name
    nl_dir() { printf '%s/%s line\nbreak' "$T" "$1"; }
    expect "terzaghi --out (line break): refused" 2 --has "gnuplot cannot read the folder name" -- "$B/terzaghi" --out "$(nl_dir terzaghi)"
    holds "terzaghi --out (line break): nothing written" "partial output" absent "$(nl_dir terzaghi)"
    expect "terzaghi --out D --csv (line break): refused" 2 --has "gnuplot cannot read the file name" -- \
        "$B/terzaghi" --out "$T/nl_t" --csv "$(nl_dir terzaghi).csv"
    holds "terzaghi --csv (line break): nothing written" "partial output" absent "$T/nl_t" "$(nl_dir terzaghi).csv" "$(nl_dir terzaghi).csv.part"
    expect "mandel --out (line break): refused" 2 --has "gnuplot cannot read the folder name" -- "$B/mandel" --out "$(nl_dir mandel)"
    holds "mandel --out (line break): nothing written" "partial output" absent "$(nl_dir mandel)"
    expect "mandel --out D --csv (line break): refused" 2 --has "gnuplot cannot read the file name" -- \
        "$B/mandel" --out "$T/nl_m" --csv "$(nl_dir mandel).csv"
    holds "mandel --csv (line break): nothing written" "partial output" absent "$T/nl_m" "$(nl_dir mandel).csv" "$(nl_dir mandel).csv.part"
    expect "rve_biaxial --out (line break): refused" 2 --has "gnuplot cannot read the folder name" -- \
        "$B/rve_biaxial" --load "$T/small.rve" --max-strain 0.002 --progress 0 --out "$(nl_dir rve_biaxial)"
    holds "rve_biaxial --out (line break): nothing written" "partial output" absent "$(nl_dir rve_biaxial)"
    for prog in biaxial drained_vs_dry; do
        expect "$prog --out (line break): refused" 2 --has "gnuplot cannot read the folder name" -- \
            "$B/$prog" --mesh 1x1 --particles 120 --large 2 --strain 1e-4 --quiet --out "$(nl_dir "$prog")"
        holds "$prog --out (line break): nothing written" "partial output" absent "$(nl_dir "$prog")"
    done
    expect "mesh_dependency --out (line break): refused" 2 --has "gnuplot cannot read the folder name" -- \
        "$B/mesh_dependency" --meshes 1x1 --particles 120 --large 2 --strain 1e-4 --quiet --out "$(nl_dir mesh_dependency)"
    holds "mesh_dependency --out (line break): nothing written" "partial output" absent "$(nl_dir mesh_dependency)"
fi
