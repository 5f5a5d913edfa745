/* bench/rve.c: speed of the bonded DEM cell (make bench builds build/bench_rve).

   Prepares the default cell (paper recipe, about 750 discs), then times DEM steps under
   quasi-static axial compression (2e-7 strain per step, lateral stress held by the servo
   as in an element test): microseconds per step, disc-steps and contact-updates per
   second on one thread with each vector instruction set the processor has (the widest is
   what the library uses; the bytes of the runs are compared), the contact tangent and
   the copy of a cell that a Newton trial pays, the relaxed (condensed) tangent in
   milliseconds and in DEM steps, then the same work on several cells across 2 OpenMP
   threads (the way femdem.h runs its Gauss points), with the bytes of each cell compared
   with a serial run. Also the preparation time and the memory per cell.

   Compile: cc -O2 -std=c11 -ffp-contract=off -fopenmp -I. bench/rve.c -llapacke -lm -o build/bench_rve
   Run:     ./build/bench_rve [steps per cell, default 20000]   about 8 s. Writes nothing.
*/
#define _POSIX_C_SOURCE 200809L
#define RVE_IMPLEMENTATION
#include "rve.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#ifdef _OPENMP
#include <omp.h>
#endif

static double now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* n_steps of compression in chunks; returns the sum over steps of the contact count. */
static double run(rve_cell *c, int n_steps, int *bad)
{
    rve_control ctl;
    memset(&ctl, 0, sizeof ctl);
    ctl.servo[0] = 1;
    ctl.stress[0] = -10e6;
    ctl.max_rate = 1e-6;
    const int chunk = 500;
    ctl.dH[3] = -2e-7 * chunk;
    double contact_steps = 0;
    for (int k = 0; k < n_steps; k += chunk) {
        int m = n_steps - k < chunk ? n_steps - k : chunk;
        ctl.dH[3] = -2e-7 * m;
        if (rve_cell_deform_mixed(c, &ctl, m, NULL) != RVE_OK) *bad = 1;
        rve_info in;
        rve_cell_info(c, &in);
        contact_steps += (double)in.n_contacts * m;
    }
    return contact_steps;
}

static int same_bytes(const rve_cell *a, const rve_cell *b)
{
    size_t na = 0, nb = 0;
    rve_cell_save(a, NULL, 0, &na, NULL);
    rve_cell_save(b, NULL, 0, &nb, NULL);
    unsigned char *ia = malloc(na), *ib = malloc(nb);
    int same = ia && ib && na == nb && !rve_cell_save(a, ia, na, NULL, NULL) &&
               !rve_cell_save(b, ib, nb, NULL, NULL) && !memcmp(ia, ib, na);
    free(ia);
    free(ib);
    return same;
}

int main(int argc, char **argv)
{
    int steps = argc > 1 ? atoi(argv[1]) : 20000;
    if (steps < 500) steps = 500;
    rve_params p;
    rve_params_default(&p);
    rve_cell base = { 0 };
    rve_error e;
    double t0 = now();
    if (rve_cell_prepare(&base, &p, &e)) { fprintf(stderr, "bench_rve: %s\n", e.message); return 1; }
    double t_prep = now() - t0;
    /* bring it to the element-test state: sigma3 = 10 MPa */
    rve_control iso;
    memset(&iso, 0, sizeof iso);
    iso.servo[0] = iso.servo[3] = 1;
    iso.stress[0] = iso.stress[3] = -10e6;
    iso.max_rate = 2e-5;
    if (rve_cell_deform_mixed(&base, &iso, 5000, &e)) { fprintf(stderr, "bench_rve: %s\n", e.message); return 1; }
    rve_info in;
    rve_cell_info(&base, &in);
    printf("cell: %d discs, %d contacts, porosity %.4f, seed %llu; preparation %.2f s\n",
           in.n_discs, in.n_contacts, in.porosity, (unsigned long long)p.seed, t_prep);
    size_t mem = sizeof(rve_cell) + sizeof(double) * rve__block_doubles((size_t)base.s.n) + 2 * rve__pairs_bytes(base.pair.cap) +
                 sizeof(int) * ((size_t)base.bin_cap + 2 * (size_t)base.s.n);
    size_t image = 0;
    rve_cell_save(&base, NULL, 0, &image, NULL);
    printf("memory per cell: %zu bytes allocated, state image %zu bytes; pairs %d (high-water %d, capacity %d)\n",
           mem, image, in.n_pairs, in.pair_high, base.pair.cap);

    /* one thread, one cell, with each instruction set; the widest last, for what follows */
    static const char *const level_name[] = { "", "baseline", "AVX2", "AVX-512" };
    rve_cell c = { 0 };
    int bad = 0, n = base.s.n, widest = rve__simd_level(&base);
    double dt1 = 0, cs = 0;
    unsigned char *first = NULL;
    size_t first_size = 0;
    int same_levels = 1;
    for (int level = RVE_SIMD_BASELINE; level <= widest; level++) {
        rve_cell_free(&c);
        if (rve_cell_copy(&c, &base, &e)) return 1;
        c.simd = level == widest ? RVE_SIMD_ANY : level;
        run(&c, 1000, &bad); /* warm-up */
        double t1 = now();
        cs = run(&c, steps, &bad);
        dt1 = now() - t1;
        printf("1 thread : %8.2f us/step  %8.3g disc-steps/s  %8.3g contact-updates/s  (%d steps, %s%s)\n",
               1e6 * dt1 / steps, (double)n * steps / dt1, cs / dt1, steps, level_name[level],
               level == widest ? ", the library's choice" : "");
        size_t sz = 0;
        rve_cell_save(&c, NULL, 0, &sz, NULL);
        unsigned char *img = malloc(sz);
        if (!img || rve_cell_save(&c, img, sz, NULL, NULL)) return 1;
        if (!first) { first = img; first_size = sz; }
        else { same_levels &= sz == first_size && !memcmp(img, first, sz); free(img); }
    }
    free(first);
    printf("instruction sets: bytes after the runs identical: %s\n", same_levels ? "yes" : "NO");
    /* the tangent and the copy a Newton trial pays besides its DEM steps (at least 2 of them) */
    double D[16], sum = 0;
    rve_cell trial = { 0 };
    int reps = 2000;
    double tk = now();
    for (int k = 0; k < reps; k++) {
        rve_cell_tangent(&c, D);
        sum += D[0];
    }
    double dtan = (now() - tk) / reps;
    tk = now();
    for (int k = 0; k < reps; k++)
        if (rve_cell_copy(&trial, &c, &e)) return 1;
    double dcopy = (now() - tk) / reps;
    printf("per trial: tangent %.2f us, copy of the committed cell %.2f us (%.2f and %.2f DEM steps)%s\n", 1e6 * dtan,
           1e6 * dcopy, dtan / (dt1 / steps), dcopy / (dt1 / steps), isfinite(sum) ? "" : " (non-finite tangent)");
    /* the relaxed (condensed) tangent: once per load step at most, not per trial */
    rve_relaxed_info rinfo;
    int rreps = 20, rbad = 0;
    tk = now();
    for (int k = 0; k < rreps; k++) {
        if (rve_cell_tangent_relaxed(&c, D, &rinfo, &e)) { fprintf(stderr, "bench_rve: %s\n", e.message); rbad = 1; break; }
        sum += D[0];
    }
    double drel = (now() - tk) / rreps;
    printf("relaxed tangent: %.2f ms per call (%.0f DEM steps), %d unknowns, half band %d, geometric stiffness %s\n",
           1e3 * drel, drel / (dt1 / steps), rinfo.n_unknowns, rinfo.half_band, rinfo.geometric ? "kept" : "dropped");
    if (rbad) bad = 1;
    rve_cell_free(&trial);
    rve_cell_free(&c);

    /* several cells across 2 threads, compared with the same cells run serially */
    enum { NC = 4 };
    rve_cell par[NC], ser[NC];
    memset(par, 0, sizeof par);
    memset(ser, 0, sizeof ser);
    for (int k = 0; k < NC; k++)
        if (rve_cell_copy(&par[k], &base, &e) || rve_cell_copy(&ser[k], &base, &e)) return 1;
    double csum[NC];
    int threads = 1;
    double t2 = now();
#ifdef _OPENMP
#pragma omp parallel for schedule(dynamic) num_threads(2)
#endif
    for (int k = 0; k < NC; k++) {
        int b = 0;
        csum[k] = run(&par[k], steps, &b);
        if (b) bad = 1;
#ifdef _OPENMP
        if (omp_get_thread_num() == 1) threads = 2;
#endif
    }
    double dt2 = now() - t2;
    double ctot = 0;
    for (int k = 0; k < NC; k++) ctot += csum[k];
    double t3 = now();
    for (int k = 0; k < NC; k++) run(&ser[k], steps, &bad);
    double dt3 = now() - t3;
    int same = 1;
    for (int k = 0; k < NC; k++) same &= same_bytes(&par[k], &ser[k]);
    printf("%d threads: %8.2f us/step  %8.3g disc-steps/s  %8.3g contact-updates/s  (%d cells x %d steps)\n",
           threads, 1e6 * dt2 / ((double)NC * steps), (double)n * NC * steps / dt2, ctot / dt2, NC, steps);
    printf("serial   : %8.2f us/step for the same %d cells; speed-up on %d threads %.2f; bytes identical: %s\n",
           1e6 * dt3 / ((double)NC * steps), NC, threads, dt3 / dt2, same ? "yes" : "NO");
    for (int k = 0; k < NC; k++) { rve_cell_free(&par[k]); rve_cell_free(&ser[k]); }
    rve_cell_free(&base);
    if (bad || !same || !same_levels) { fprintf(stderr, "bench_rve: a run failed or differed\n"); return 1; }
    return 0;
}
