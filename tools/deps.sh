#!/usr/bin/env bash
# Checks the build dependencies (a C11 compiler with OpenMP, LAPACKE with a BLAS; with
# "mpi", Open MPI for make mpi; with "fuzz", clang for make fuzz) and,
# when run as root on Debian, installs what is missing. gnuplot is optional: without it
# the programs still write their CSV and VTK files, only the PNG pictures are skipped.
set -u
CC=${CC:-cc}
need=()
probe() { printf '%s\n' "$1" | $CC -x c - -o /dev/null $2 >/dev/null 2>&1; }
probe '#include <lapacke.h>
int main(void){ lapack_int p[1]; double a[1]={2}, b[1]={1}; return LAPACKE_dgesv(LAPACK_ROW_MAJOR,1,1,a,1,p,b,1); }' \
      "-llapacke -lm" || need+=(liblapacke-dev)
probe '#include <omp.h>
int main(void){ return omp_get_max_threads() > 0 ? 0 : 1; }' "-fopenmp" || need+=(gcc)
# "deps.sh fuzz": also clang (libFuzzer) for make fuzz
if [ "${1:-}" = fuzz ] && ! command -v clang >/dev/null 2>&1; then need+=(clang); fi
# "deps.sh mpi": also Open MPI (mpicc, mpirun) for make mpi
if [ "${1:-}" = mpi ]; then
  command -v mpicc >/dev/null 2>&1 || need+=(libopenmpi-dev)
  command -v mpirun >/dev/null 2>&1 || need+=(openmpi-bin)
fi
if [ "${FEMDEM_NO_GNUPLOT:-0}" != 1 ] && ! command -v gnuplot >/dev/null 2>&1; then
  want_plot=gnuplot-nox
else
  want_plot=
fi
if [ ${#need[@]} -eq 0 ] && [ -z "$want_plot" ]; then exit 0; fi
if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
  echo "deps: installing ${need[*]} $want_plot" >&2
  export DEBIAN_FRONTEND=noninteractive
  apt-get update -qq >&2 || true
  if [ ${#need[@]} -gt 0 ] && ! apt-get install -y -qq "${need[@]}" >&2; then
    echo "deps: apt-get install ${need[*]} failed" >&2
    exit 1
  fi
  # the pictures are optional: a failed gnuplot install leaves the CSV and VTK files
  [ -z "$want_plot" ] || apt-get install -y -qq $want_plot >&2 || echo "deps: gnuplot not installed; PNG pictures skipped" >&2
  exit 0
fi
if [ ${#need[@]} -gt 0 ]; then
  echo "deps: missing ${need[*]}; run:  sudo apt-get install ${need[*]} $want_plot" >&2
  exit 1
fi
echo "deps: gnuplot not found (PNG pictures skipped); to get them: sudo apt-get install gnuplot-nox" >&2
exit 0
