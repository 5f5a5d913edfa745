/* rve_biaxial: drained biaxial tests of the bonded sandstone cell alone (the isolated
   markers of the paper's Fig. 6b: failure envelope in q-p' with the failure mode).

   Each test brings a copy of the default cell (or of a loaded / imported one) to the
   isotropic stress sigma3, then compresses it axially (H22 strain-controlled) with the
   lateral stress held at sigma3 by the servo. Where a chunk of axial strain leaves
   sigma3 more than 0.5 % off (after the peak, when bonds break in bursts), the axial
   strain is held until the servo has brought sigma3 back within 0.25 %; a test whose
   sigma3 cannot be brought back within 1 % stops there, says so, and its CSV ends with
   a "# stopped" line (0 % means 1 % of 1 MPa at sigma3 = 0). The failure point is the
   peak of q = sigma1 - sigma3 within --max-strain; the mode comes from the strain
   increments over the 0.5 % of axial strain after the peak: volume increase -> dilative
   shear, else d eps_q / d eps_v >= 2.5 -> compactive shear, else compaction; a test still
   hardening at --max-strain is marked compaction (no peak), and one whose isotropic
   loading to sigma3 already broke more than 5 % of the bonds is marked compaction
   (isotropic, before shear): sigma3 was beyond the cell's isotropic yield.

   Compile: cc -O2 -std=c11 -ffp-contract=off -fopenmp -I. examples/rve_biaxial.c -llapacke -lm -o build/rve_biaxial
   Run:     ./build/rve_biaxial [--sigma3 PA --csv FILE] [--out DIR] [--seed N] [--thickness T]
                                [--strain-per-step S] [--max-strain E] [--import FILE] [--load FILE]
            (--help: every flag) one confinement: about 3 s; the sweep (9 confinements,
            0-80 MPa, across the OpenMP threads): about 10 s on 2 cores. Long phases print
            a progress line every 5 s (--progress).
   Writes:  with --sigma3: FILE of --csv, first line "# particles=N thickness=T seed=S sigma3=P",
            columns eps1,sigma1,sigma3,porosity,broken (compression positive, Pa).
            Sweep: DIR/envelope.csv (sigma3,p,q,eps1_peak,mode; Pa, p' = (s1+s3)/2,
            q = s1 - s3), DIR/curve_<sigma3 in MPa>.csv (columns as above), and, when gnuplot
            is installed, DIR/envelope.png and DIR/curves.png. DIR defaults to out/rve_biaxial.
            A run that fails leaves none of the CSV files behind.
*/
#define RVE_IMPLEMENTATION
#include "rve.h"
#include "examples/example_util.h"
#ifdef _OPENMP
#include <omp.h>
#endif

typedef struct record { double eps1, sigma1, sigma3, porosity, epsv, epsq; int broken; } record;

typedef struct test_result {
    double sigma3;
    record *rec;
    int n_rec;
    int peak;            /* index of the peak of q */
    const char *mode;
    char mode_text[96];  /* mode when it needs a number */
    double ratio;        /* d eps_q / d eps_v after the peak (NaN: none) */
    int broken_iso;      /* bonds broken while bringing the cell to sigma3 */
    int holds;           /* pauses of the axial strain for the servo */
    long long hold_steps;/* DEM steps spent in them */
    double worst;        /* largest |sigma3 - target| of the records, relative to the scale */
    int lost;            /* 1: stopped, sigma3 could not be held within 1 % */
    char lost_text[160];
    int status;          /* 0 = ok */
    char message[512];
} test_result;

/* Progress of the tests, shared by the threads (printed in a critical section). */
static ex_progress progress;

static int hold_isotropic(rve_cell *c, double p, double rate, char *msg)
{
    rve_control u;
    memset(&u, 0, sizeof u);
    u.servo[0] = u.servo[3] = 1;
    u.stress[0] = u.stress[3] = -p;
    u.max_rate = rate;
    double tol = fmax(1e4, 2e-3 * p);
    for (int k = 0; k < 400; k++) {
        rve_error e;
        if (rve_cell_deform_mixed(c, &u, 500, &e)) { snprintf(msg, 512, "%s", e.message); return 1; }
        rve_info in;
        rve_cell_info(c, &in);
        if (fabs(in.stress[0] + p) < tol && fabs(in.stress[3] + p) < tol && in.unbalanced < 0.01) return 0;
    }
    snprintf(msg, 512, "no isotropic equilibrium at %g Pa", p);
    return 1;
}

/* The servo's tolerances are fractions of this stress: sigma3, or 1 MPa at small sigma3. */
static double servo_scale(double sigma3) { return fmax(sigma3, 1e6); }

/* With the axial strain held, servo sigma11 back to within 0.25 % of the scale: a faster
   servo (gain 0.5 against 0.2, ten times the rate) than during the loading, which the
   axial strain does not disturb now. Returns 0 when back, 1 when the budget ran out. */
static int hold_sigma3(rve_cell *c, const rve_control *ctl, double sigma3, int chunk, test_result *res, rve_info *in)
{
    rve_control hold = *ctl;
    hold.dH[3] = 0;
    hold.gain = 0.5;
    hold.max_rate = 10 * ctl->max_rate;
    double scale = servo_scale(sigma3);
    res->holds++;
    for (int k = 0; k < 4000; k++) {
        if (fabs(-in->stress[0] - sigma3) <= 0.0025 * scale) return 0;
        rve_error e;
        if (rve_cell_deform_mixed(c, &hold, chunk, &e)) {
            res->status = 1;
            snprintf(res->message, sizeof res->message, "%s", e.message);
            return 1;
        }
        res->hold_steps += chunk;
        rve_cell_info(c, in);
    }
    return fabs(-in->stress[0] - sigma3) > 0.01 * scale;
}

/* One drained biaxial test on cell (modified). */
static void run_test(rve_cell *c, double sigma3, double sps, double max_strain, test_result *res)
{
    memset(res, 0, sizeof *res);
    res->sigma3 = sigma3;
    res->ratio = NAN;
    if (hold_isotropic(c, sigma3, 2e-5, res->message)) { res->status = 1; return; }
    rve_info in0;
    rve_cell_info(c, &in0);
    res->broken_iso = in0.n_broken;
    int bonds0 = in0.n_initial_contacts;
    rve_cell_set_reference(c);
    int chunk = (int)ceil(1e-5 / sps);
    int cap = (int)(max_strain / (sps * chunk)) + 3;
    res->rec = malloc(sizeof(record) * (size_t)cap);
    if (!res->rec) { res->status = 1; snprintf(res->message, 512, "out of memory"); return; }
    rve_control ctl;
    memset(&ctl, 0, sizeof ctl);
    ctl.servo[0] = 1;
    ctl.stress[0] = -sigma3;
    ctl.dH[3] = -sps * chunk;
    ctl.max_rate = fmax(5 * sps, 1e-6);
    double qmax = -INFINITY, scale = servo_scale(sigma3);
    for (int m = 0; m < cap; m++) {
        rve_info in;
        rve_cell_info(c, &in);
        if (m > 0) {
            rve_error e;
            if (rve_cell_deform_mixed(c, &ctl, chunk, &e)) { res->status = 1; snprintf(res->message, 512, "%s", e.message); return; }
            rve_cell_info(c, &in);
            if (fabs(-in.stress[0] - sigma3) > 0.005 * scale && hold_sigma3(c, &ctl, sigma3, chunk, res, &in)) {
                if (res->status) return;
                res->lost = 1;
                snprintf(res->lost_text, sizeof res->lost_text,
                         "stopped at eps1 = %.4f %%: sigma3 could not be held within 1 %% (%.4g MPa against %.4g)",
                         100 * -(in.F[3] - 1), -in.stress[0] * 1e-6, sigma3 * 1e-6);
                break;
            }
        }
        record *r = &res->rec[m];
        double e11 = -(in.F[0] - 1), e22 = -(in.F[3] - 1), e12 = -0.5 * (in.F[1] + in.F[2]);
        r->eps1 = e22 + 0.0; /* + 0.0: no "-0" in the CSV */
        r->sigma1 = -in.stress[3];
        r->sigma3 = -in.stress[0];
        r->porosity = in.porosity;
        r->broken = in.n_broken;
        r->epsv = e11 + e22;
        r->epsq = sqrt((e22 - e11) * (e22 - e11) + 4 * e12 * e12);
        res->n_rec = m + 1;
        res->worst = fmax(res->worst, fabs(r->sigma3 - sigma3) / scale);
        double q = r->sigma1 - r->sigma3;
        if (q > qmax) { qmax = q; res->peak = m; }
#ifdef _OPENMP
#pragma omp critical(rve_biaxial_progress)
#endif
        if (ex_progress_due(&progress)) {
            printf("rve_biaxial: sigma3 %g MPa: eps1 %.3f %%, q %.4g MPa, %d broken bonds\n", sigma3 * 1e-6, 100 * r->eps1,
                   q * 1e-6, r->broken);
            fflush(stdout);
        }
        if (r->eps1 >= max_strain) break;
        if (r->eps1 > res->rec[res->peak].eps1 + 0.006 && q < 0.7 * qmax) break; /* well past a brittle peak */
    }
    /* failure mode from the increments over 0.5 % strain after the peak */
    const record *pk = &res->rec[res->peak], *last = &res->rec[res->n_rec - 1];
    if (res->broken_iso > 0.05 * bonds0) {
        /* the isotropic stress alone collapsed the bonded skeleton: what follows is the
           shear of a compacted material, not a failure of the cell */
        res->mode = "compaction (isotropic, before shear)";
        return;
    }
    if (res->lost && last->eps1 < pk->eps1 + 0.005) {
        snprintf(res->mode_text, sizeof res->mode_text, "unknown (sigma3 not held after eps1 = %.3f %%)", 100 * last->eps1);
        res->mode = res->mode_text;
        return;
    }
    if (last->eps1 - pk->eps1 < 0.002) {
        res->mode = "compaction (no peak)";
        const record *a = &res->rec[res->n_rec / 2];
        if (last->epsv != a->epsv) res->ratio = (last->epsq - a->epsq) / (last->epsv - a->epsv);
        return;
    }
    const record *b = pk;
    for (int m = res->peak; m < res->n_rec; m++) {
        b = &res->rec[m];
        if (b->eps1 >= pk->eps1 + 0.005) break;
    }
    double dv = b->epsv - pk->epsv, dq = b->epsq - pk->epsq;
    res->ratio = dv != 0 ? dq / fabs(dv) : INFINITY;
    if (dv < 0) res->mode = "dilative shear";
    else if (dq / dv >= 2.5) res->mode = "compactive shear";
    else res->mode = "compaction";
}

/* " (d eps_q/d eps_v X)" when the ratio was computed, else nothing. */
static const char *ratio_text(char *buf, size_t size, double ratio)
{
    if (isnan(ratio)) buf[0] = 0;
    else if (isinf(ratio)) snprintf(buf, size, " (no volume change after the peak)");
    else snprintf(buf, size, " (d eps_q/d eps_v %.3g)", ratio);
    return buf;
}

static int write_curve(ex_output *o, const char *path, const test_result *r, int n_discs, double t, unsigned long long seed)
{
    FILE *f = ex_output_open(o, path, "rve_biaxial");
    if (!f) return 1;
    fprintf(f, "# particles=%d thickness=%.6g seed=%llu sigma3=%.6g\n", n_discs, t, seed, r->sigma3);
    fprintf(f, "eps1,sigma1,sigma3,porosity,broken\n");
    for (int m = 0; m < r->n_rec; m++)
        fprintf(f, "%.8g,%.8g,%.8g,%.8g,%d\n", r->rec[m].eps1, r->rec[m].sigma1, r->rec[m].sigma3, r->rec[m].porosity, r->rec[m].broken);
    if (r->lost) fprintf(f, "# %s\n", r->lost_text);
    return 0;
}

static void servo_report(const test_result *r)
{
    if (r->lost) printf("rve_biaxial: sigma3 = %g MPa: %s\n", r->sigma3 * 1e-6, r->lost_text);
    else if (r->holds)
        printf("rve_biaxial: sigma3 = %g MPa: held within %.2f %% (%d pauses of the axial strain, %lld DEM steps)\n",
               r->sigma3 * 1e-6, 100 * r->worst, r->holds, r->hold_steps);
}

int main(int argc, char **argv)
{
    const char *csv = NULL, *import = NULL, *load = NULL, *out = NULL;
    rve_params p;
    rve_params_default(&p);
    double thickness = 0, sps = 5e-7, max_strain = 0.03, sigma3 = -1, every = 5;
    int seed = (int)p.seed;
    ex_option opts[] = {
        { "--sigma3", EX_DOUBLE, &sigma3, "one test at this confinement (Pa, compression positive) (default: the sweep 0-80 MPa)", 0, 1e9 },
        { "--csv", EX_STRING, &csv, "with --sigma3: write eps1,sigma1,sigma3,porosity,broken to this file", 0, 0 },
        { "--out", EX_STRING, &out, "folder of the sweep's envelope and curves (default out/rve_biaxial)", 0, 0 },
        { "--seed", EX_INT, &seed, "packing seed of a prepared cell", 0, 2147483647 },
        { "--thickness", EX_DOUBLE, &thickness,
          "out-of-plane disc length (m) of a prepared or imported cell (default 0.00671, or the imported file's)", 1e-9, 1 },
        { "--strain-per-step", EX_DOUBLE, &sps, "axial strain per DEM step", 1e-12, 1e-4 },
        { "--max-strain", EX_DOUBLE, &max_strain, "axial strain where a test stops at the latest", 1e-4, 0.49 },
        { "--import", EX_STRING, &import, "cell in the plain exchange format instead of preparing one", 0, 0 },
        { "--load", EX_STRING, &load, "cell image (.rve: a scene's cell.rve, rve_ucs --save) instead of preparing one", 0, 0 },
        { "--progress", EX_DOUBLE, &every, "seconds between progress lines of long phases (0 = none)", 0, 1e6 },
    };
    int r = ex_parse(argc, argv, opts, (int)(sizeof opts / sizeof opts[0]),
                     "usage: rve_biaxial [options]  (drained biaxial tests of the bonded cell alone)");
    if (r) return r > 0 ? 0 : 2;
    if (csv && sigma3 < 0) { fprintf(stderr, "rve_biaxial: --csv needs --sigma3 (the sweep writes into --out)\n"); return 2; }
    if (out && sigma3 >= 0) { fprintf(stderr, "rve_biaxial: --out is for the sweep; one test writes --csv\n"); return 2; }
    if (import && load) { fprintf(stderr, "rve_biaxial: --import and --load: give one cell\n"); return 2; }
    if (load && thickness > 0) { fprintf(stderr, "rve_biaxial: --thickness applies to prepared or imported cells, not to --load\n"); return 2; }
    if (!out) out = "out/rve_biaxial";
    /* the sweep's folder must be one gnuplot can be given, checked before anything is written */
    if (sigma3 < 0 && (r = ex_check_picture_paths("rve_biaxial", out, NULL, "choose another --out"))) return r;
    p.seed = (uint64_t)seed;
    if (thickness > 0) p.thickness = thickness;
    ex_progress_start(&progress, "rve_biaxial", every);
    p.log = ex_progress_log;
    p.log_user = &progress;
    rve_cell base = { 0 };
    rve_error e;
    double t0 = ex_now();
    rve_status st;
    if (import) st = rve_cell_import(&base, &p, import, thickness, &e);
    else if (load) st = rve_cell_load_file(&base, load, &e);
    else st = rve_cell_prepare(&base, &p, &e);
    if (st) { fprintf(stderr, "rve_biaxial: %s\n", e.message); return 1; }
    rve_info in;
    rve_cell_info(&base, &in);
    double t = base.s.params.thickness;
    unsigned long long sd = import ? 0ull : (unsigned long long)base.s.params.seed;
    printf("cell: %d discs, porosity %.4f, coordination %.3f, thickness %.4g m (%.1f s)\n",
           in.n_discs, in.porosity, in.coordination, t, ex_now() - t0);

    double single[1] = { sigma3 };
    double sweep[] = { 0, 5e6, 10e6, 20e6, 30e6, 40e6, 50e6, 60e6, 80e6 };
    int nt = sigma3 >= 0 ? 1 : (int)(sizeof sweep / sizeof sweep[0]);
    const double *s3 = sigma3 >= 0 ? single : sweep;
    test_result *res = calloc((size_t)nt, sizeof *res);
    rve_cell *cells = calloc((size_t)nt, sizeof *cells);
    ex_output *files = calloc((size_t)nt + 1, sizeof *files);
    if (!res || !cells || !files) return 1;
    for (int k = 0; k < nt; k++)
        if (rve_cell_copy(&cells[k], &base, &e)) { fprintf(stderr, "rve_biaxial: %s\n", e.message); return 1; }
    double t1 = ex_now();
    ex_progress_start(&progress, "rve_biaxial", every);
    /* one cell per iteration, each writes only its own slot */
#ifdef _OPENMP
#pragma omp parallel for schedule(dynamic)
#endif
    for (int k = 0; k < nt; k++) run_test(&cells[k], s3[k], sps, max_strain, &res[k]);
    double t_run = ex_now() - t1;
    int bad = 0;
    for (int k = 0; k < nt; k++)
        if (res[k].status) { fprintf(stderr, "rve_biaxial: sigma3 = %g Pa: %s\n", s3[k], res[k].message); bad = 1; }
    char rt[64];
    if (!bad && sigma3 >= 0) {
        const record *pk = &res[0].rec[res[0].peak];
        printf("sigma3 %.4g MPa: peak sigma1 %.4g MPa at eps1 %.3f %%, p' %.4g MPa, q %.4g MPa, mode %s%s\n",
               s3[0] * 1e-6, pk->sigma1 * 1e-6, 100 * pk->eps1, 0.5 * (pk->sigma1 + pk->sigma3) * 1e-6,
               (pk->sigma1 - pk->sigma3) * 1e-6, res[0].mode, ratio_text(rt, sizeof rt, res[0].ratio));
        servo_report(&res[0]);
        if (csv && (write_curve(&files[0], csv, &res[0], in.n_discs, t, sd) || ex_output_commit(&files[0], "rve_biaxial"))) bad = 1;
    } else if (!bad) {
        char path[4200];
        if (ex_mkdir_p(out)) { fprintf(stderr, "rve_biaxial: cannot create folder '%s'\n", out); bad = 1; }
        snprintf(path, sizeof path, "%s/envelope.csv", out);
        FILE *f = bad ? NULL : ex_output_open(&files[nt], path, "rve_biaxial");
        if (!f) bad = 1;
        if (f) {
            fprintf(f, "# particles=%d thickness=%.6g seed=%llu strain_per_step=%.3g\n", in.n_discs, t, sd, sps);
            fprintf(f, "sigma3,p,q,eps1_peak,mode\n");
            printf("%10s %10s %10s %9s %9s %9s  %s\n", "sigma3/MPa", "p'/MPa", "q/MPa", "eps1/%", "iso.broken", "s3 off/%",
                   "mode (d eps_q / d eps_v)");
        }
        for (int k = 0; f && k < nt; k++) {
            const record *pk = &res[k].rec[res[k].peak];
            double pp = 0.5 * (pk->sigma1 + pk->sigma3), q = pk->sigma1 - pk->sigma3;
            fprintf(f, "%.8g,%.8g,%.8g,%.8g,%s\n", s3[k], pp, q, pk->eps1, res[k].mode);
            printf("%10.4g %10.4g %10.4g %9.3f %9d %9.2f  %s%s\n", s3[k] * 1e-6, pp * 1e-6, q * 1e-6, 100 * pk->eps1,
                   res[k].broken_iso, 100 * res[k].worst, res[k].mode, ratio_text(rt, sizeof rt, res[k].ratio));
            snprintf(path, sizeof path, "%s/curve_%g.csv", out, s3[k] * 1e-6);
            if (write_curve(&files[k], path, &res[k], in.n_discs, t, sd)) bad = 1;
        }
        int holds = 0;
        long long hold_steps = 0;
        for (int k = 0; k < nt; k++) {
            holds += res[k].holds;
            hold_steps += res[k].hold_steps;
            if (res[k].lost) servo_report(&res[k]);
        }
        printf("servo: %d pauses of the axial strain to bring sigma3 back, %lld DEM steps\n", holds, hold_steps);
        int n_done = 0;
        for (; !bad && n_done <= nt; n_done++)
            if (ex_output_commit(&files[n_done], "rve_biaxial")) bad = 1;
        if (bad) /* all or nothing: the files renamed before the failure go too */
            for (int k = 0; k < n_done - 1; k++) remove(files[k].path);
        if (!bad) printf("wrote %s/envelope.csv and %s/curve_*.csv\n", out, out);
        FILE *g = !bad && ex_have_gnuplot() ? ex_gp_begin("rve_biaxial", out, "plot.gp", path, sizeof path) : NULL;
        if (g) {
            char qpng[8500], qcsv[8500], shown[8500];
            ex_gp_file(qpng, sizeof qpng, out, "envelope.png");
            ex_gp_file(qcsv, sizeof qcsv, out, "envelope.csv");
            fprintf(g, "set datafile separator ','\nset terminal pngcairo size 900,650\n"
                       "set output %s\nset key top left\n"
                       "set xlabel \"p' (MPa)\"\nset ylabel 'q (MPa)'\n"
                       "set title 'cell alone: drained biaxial failure points'\n"
                       "plot %s every ::1 using ($2/1e6):(strcol(5) eq 'dilative shear' ? $3/1e6 : 1/0) w p pt 7 ps 2 t 'dilative shear', \\\n"
                       "  '' every ::1 using ($2/1e6):(strcol(5) eq 'compactive shear' ? $3/1e6 : 1/0) w p pt 6 ps 2 t 'compactive shear', \\\n"
                       "  '' every ::1 using ($2/1e6):(strcol(5) eq 'compaction' ? $3/1e6 : 1/0) w p pt 5 ps 2 t 'compaction', \\\n"
                       "  '' every ::1 using ($2/1e6):(strcol(5) eq 'compaction (no peak)' ? $3/1e6 : 1/0) w p pt 12 ps 2 t 'compaction (no peak)', \\\n"
                       "  '' every ::1 using ($2/1e6):(strcol(5) eq 'compaction (isotropic, before shear)' ? $3/1e6 : 1/0) w p pt 13 ps 2 t 'isotropic compaction before shear'\n",
                    qpng, qcsv);
            ex_gp_file(qpng, sizeof qpng, out, "curves.png");
            fprintf(g, "set output %s\nset key top right\nset xlabel 'eps1 (%%)'\nset ylabel 'sigma1 (MPa)'\n"
                       "set title 'axial stress against axial strain'\nplot ", qpng);
            for (int k = 0; k < nt; k++) {
                char name[64];
                snprintf(name, sizeof name, "curve_%g.csv", s3[k] * 1e-6);
                ex_gp_file(qcsv, sizeof qcsv, out, name);
                fprintf(g, "%s%s every ::1 using ($1*100):($2/1e6) w l t 'sigma3 = %g MPa'", k ? ", " : "", qcsv, s3[k] * 1e-6);
            }
            fprintf(g, "\n");
            snprintf(shown, sizeof shown, "%s/envelope.png and %s/curves.png", out, out);
            if (ex_gp_end("rve_biaxial", g, path, shown, 0)) bad = 1;
        }
    }
    if (bad)
        for (int k = 0; k <= nt; k++) ex_output_discard(&files[k]);
    int threads = 1;
#ifdef _OPENMP
    threads = omp_get_max_threads();
#endif
    if (!bad)
        printf("%d test(s) in %.1f s on %d thread(s), strain per step %.3g; total %.1f s\n", nt, t_run, threads, sps,
               ex_now() - t0);
    for (int k = 0; k < nt; k++) { free(res[k].rec); rve_cell_free(&cells[k]); }
    free(res);
    free(cells);
    free(files);
    rve_cell_free(&base);
    return bad;
}
