/* bench_spread: how far the answer after the peak moves when nothing physical changes, and
   whether a knob moves it further. Every setting runs the same scene several times, each
   realisation with the weak points' cohesion factor changed by k x --perturb (k = 0, 1, ..;
   1e-5 by default: far below any physical meaning, the cells' bonds alike to 5 digits),
   or with --vary sigma3 the confinement (one packing brought to each: 1e-5 is 400 Pa). A
   bond either breaks or not, so weak factors close together often give the same run;
   sigma3 loads every cell and parts the realisations more often.
   Before the peak the realisations agree to the cells' rest tolerance; after it each one may
   break other bonds first and follow another branch. The table gives, per setting and
   strain, the realisations' mean sigma1_eff, their spread (largest minus smallest) and the
   setting's mean shift from the defaults' mean; a shift smaller than the spreads is not a
   knob effect that one run can show.
   Scene: the README's small post-peak scene, 2x4 elements, undrained, sigma3 = 40 MPa, a
   120-disc cell (111 after the large discs go; --particles N for another recipe, n / 50 large), dt 20 s,
   2e-4 axial strain per load step.
   Build: cc -O2 -std=c11 -ffp-contract=off -fopenmp -I. bench/spread.c -llapacke -lm -o build/bench_spread
   Run:   build/bench_spread                          (defaults only, 3 realisations to 0.6 %)
          build/bench_spread --only all --strain 0.01 --realisations 4   (every setting: about an
                                                     hour on two cores)
   Writes DIR/spread.csv: one row per run. */
#define _POSIX_C_SOURCE 200809L
#define RVE_IMPLEMENTATION
#define UPFEM_IMPLEMENTATION
#define FEMDEM_IMPLEMENTATION
#include "femdem.h"
#include "examples/example_util.h"

typedef struct setting {
    const char *name;
    double tol, settle_tol, strain_per_step;
    int plain;                /* 1: Newton's corrections not relaxed (the defaults mix them) */
    int tight;                /* 1: every trial settles to settle_tol (no inexact Newton) */
    int max_iterations;       /* Newton iterations per try (0: the default) */
    int line_search;          /* halvings of a correction that raised the residual (0: none) */
    int path_hopeless;        /* path sub-steps cut after this many iterations never within 10 x tol (0: none) */
} setting;

static const setting settings[] = {
    { .name = "defaults" },
    { .name = "tol2e-4", .tol = 2e-4, .settle_tol = 2e-5 },
    { .name = "settle5e-5", .settle_tol = 5e-5 },
    { .name = "steps1.25e-6", .strain_per_step = 1.25e-6 },
    { .name = "plain", .plain = 1 },
    { .name = "tight", .tight = 1 },
    { .name = "iters60", .max_iterations = 60 },
    { .name = "line4", .line_search = 4 },
    { .name = "hopeless30", .path_hopeless = 30 },
};
enum { N_SETTINGS = sizeof settings / sizeof settings[0], MAX_REAL = 16, MAX_AT = 12 };

typedef struct result {
    double s1[MAX_AT], p[MAX_AT];
    double peak, peak_eps, wall, iterations;
    long long cell_steps;
    int unconverged, steps;
} result;

/* Discs inserted per cell (--particles); the large ones follow the cell's default rule,
   n / 50 (2 for the scene's own 120). */
static int spread_particles = 120;
/* Every run's path jump guard and first arc (--path-jump, --path-arc; 0 = the scene's). */
static double spread_path_jump = 0, spread_path_arc = 0;

/* The scene's defaults with its cell recipe (120 discs, 2 large ones). */
static void spread_scene(femdem_scene *sc)
{
    femdem_scene_default(sc);
    sc->nx = 2;
    sc->ny = 4;
    sc->condition = FEMDEM_UNDRAINED;
    sc->sigma3 = 40e6;
    sc->dt = 20;
    sc->cell.n_particles = spread_particles;
    sc->cell.n_large = -1;
    sc->path_jump = spread_path_jump;
    if (spread_path_arc > 0) sc->path_arc = spread_path_arc;
}

/* One realisation: the weak factor and sigma3 given; packing NULL: the scene prepares it
   at sigma3, else that packing (prepared at 40 MPa) is brought to sigma3. */
static int run_one(const setting *st, double weak_factor, double sigma3, const rve_cell *packing, double final_strain,
                   int n_at, const double *at, result *r)
{
    femdem_scene sc;
    spread_scene(&sc);
    sc.final_strain = final_strain;
    sc.weak_factor = weak_factor;
    sc.sigma3 = sigma3;
    sc.packing = packing;
    if (st->tol > 0) sc.tol_force = st->tol;
    if (st->settle_tol > 0) sc.rve.settle_tol = st->settle_tol;
    if (st->strain_per_step > 0) sc.rve.strain_per_step = st->strain_per_step;
    if (st->plain) sc.relaxation = UPFEM_RELAX_NONE;
    if (st->tight) sc.rve.settle_loose = 0;
    if (st->max_iterations > 0) sc.max_iterations = st->max_iterations;
    if (st->line_search > 0) sc.line_search = st->line_search;
    if (st->path_hopeless > 0) sc.path_hopeless = st->path_hopeless;
    sc.checkpoint_every = 0;
    double w0 = ex_now();
    femdem_sim sim;
    femdem_error err;
    if (femdem_sim_init(&sim, &sc, &err)) {
        fprintf(stderr, "bench_spread: %s: %s\n", st->name, err.message);
        return -1;
    }
    if (femdem_sim_run(&sim, &err))
        printf("bench_spread: %s, weak factor %.8g, sigma3 %.10g MPa stopped at eps1 = %.3f %%: %s\n", st->name, weak_factor,
               sigma3 / 1e6, 100 * sim.records[sim.step].eps1, err.message);
    r->wall = ex_now() - w0;
    r->steps = sim.step;
    r->cell_steps = sim.cells.total_dem_steps;
    r->unconverged = 0;
    r->iterations = 0;
    for (int k = 1; k <= sim.step; k++) {
        r->unconverged += !sim.records[k].converged;
        r->iterations += (double)sim.records[k].newton_iters / sim.step;
    }
    int pk = femdem_sim_peak_step(&sim);
    r->peak = sim.records[pk].sigma1_eff;
    r->peak_eps = sim.records[pk].eps1;
    for (int i = 0; i < n_at; i++) {
        r->s1[i] = r->p[i] = NAN;
        for (int k = 0; k <= sim.step; k++)
            if (fabs(sim.records[k].eps1 - at[i]) < 1e-9) {
                r->s1[i] = sim.records[k].sigma1_eff;
                r->p[i] = sim.records[k].p_mean;
            }
    }
    femdem_sim_free(&sim);
    return 0;
}

int main(int argc, char **argv)
{
    int n_real = 3;
    double strain = 0.006, perturb = 1e-5;
    const char *only = "defaults", *out = "build/spread", *vary = "weak";
    ex_option opts[] = {
        { "--strain", EX_DOUBLE, &strain, "final axial strain, a multiple of 2e-4 (default 0.006)", 4e-4, 0.05 },
        { "--realisations", EX_INT, &n_real, "runs per setting (default 3)", 1, MAX_REAL },
        { "--perturb", EX_DOUBLE, &perturb, "relative change of the varied number between realisations (default 1e-5)", 0, 0.1 },
        { "--vary", EX_STRING, &vary, "what the realisations change: weak (the weak points' cohesion factor, the default) or sigma3 (the confinement; one packing, prepared at 40 MPa, brought to each)", 0, 0 },
        { "--only", EX_STRING, &only, "settings, comma-separated, or all: defaults, tol2e-4 (with settle_tol 2e-5), settle5e-5, steps1.25e-6, plain (no relaxation), tight (no inexact Newton), iters60 (60 Newton iterations per try, the default before), line4 (the line search, 4 halvings), hopeless30 (path sub-steps cut after 30 iterations never within 10 x tol)", 0, 0 },
        { "--particles", EX_INT, &spread_particles, "discs inserted per cell (default 120: 111 after the large ones go)", 20, 100000 },
        { "--path-jump", EX_DOUBLE, &spread_path_jump, "every run with this path jump guard (femdem's path_jump; 0 = off, the default)", 0, 1e6 },
        { "--path-arc", EX_DOUBLE, &spread_path_arc, "every run with this first arc of the path (femdem's path_arc; 0 = the scene's, 0.25)", 0, 1 },
        { "--out", EX_STRING, &out, "folder for spread.csv", 0, 0 },
    };
    int rc = ex_parse(argc, argv, opts, (int)(sizeof opts / sizeof opts[0]),
                      "usage: bench_spread [--strain S] [--realisations R] [--perturb X] [--vary weak|sigma3] [--only LIST] [--particles N] [--path-jump K] [--path-arc A] [--out DIR]");
    if (rc) return rc > 0 ? 0 : 2;
    int by_sigma3 = !strcmp(vary, "sigma3");
    if (!by_sigma3 && strcmp(vary, "weak")) {
        fprintf(stderr, "bench_spread: --vary '%s': weak or sigma3\n", vary);
        return 2;
    }
    /* the strains reported, from 0.4 % (past the scene's peak at 0.34 %): every 0.1 % to 0.6 %,
       every 0.2 % to 1 %, then every 0.5 % */
    double at[MAX_AT];
    int n_at = 0;
    for (double e = 0.004; e <= strain + 1e-9 && n_at < MAX_AT; e += e < 0.0059 ? 0.001 : e < 0.0099 ? 0.002 : 0.005)
        at[n_at++] = e;
    if (ex_mkdir_p(out)) { fprintf(stderr, "bench_spread: cannot create '%s'\n", out); return 1; }
    char path[4200];
    snprintf(path, sizeof path, "%s/spread.csv", out);
    FILE *csv = fopen(path, "w");
    if (!csv) { fprintf(stderr, "bench_spread: cannot write '%s'\n", path); return 1; }
    /* varying sigma3, every realisation starts from one packing: preparing it at each
       sigma3 would give another packing, not a perturbed one */
    rve_cell packing = { 0 };
    femdem_scene base;
    spread_scene(&base);
    if (by_sigma3) {
        rve_params p = base.cell;
        p.confinement = base.sigma3;
        rve_error re;
        if (rve_cell_prepare(&packing, &p, &re)) {
            fprintf(stderr, "bench_spread: preparing the packing: %s\n", re.message);
            return 1;
        }
    }
    fprintf(csv, "setting,weak_factor,sigma3,steps,unconverged,iterations,cell_steps,wall_s,peak_sigma1,peak_eps1");
    for (int i = 0; i < n_at; i++) fprintf(csv, ",sigma1_%.4g,p_%.4g", at[i], at[i]);
    fprintf(csv, "\n");
    printf("bench_spread: 2x4 undrained 40 MPa, cells of %d inserted discs, to %.2f %%; %d realisations per setting ("
           "%s x (1 + k %.0e))%s\n", spread_particles, 100 * strain, n_real, by_sigma3 ? "sigma3 40 MPa" : "weak factor 0.8", perturb,
           spread_path_jump > 0 ? "; path jump guard on" : "");
    if (spread_path_arc > 0) printf("bench_spread: every run with path_arc %g\n", spread_path_arc);
    static result res[N_SETTINGS][MAX_REAL];
    double base_mean[MAX_AT];
    int have_base = 0;
    for (int s = 0; s < N_SETTINGS; s++) {
        if (strcmp(only, "all") && !ex_listed(only, settings[s].name)) continue;
        double mean[MAX_AT], lo[MAX_AT], hi[MAX_AT], its = 0, cells = 0, wall = 0, peak_lo = INFINITY, peak_hi = -INFINITY;
        int unc = 0, n_ok[MAX_AT];
        for (int i = 0; i < n_at; i++) {
            mean[i] = 0;
            lo[i] = INFINITY;
            hi[i] = -INFINITY;
            n_ok[i] = 0;
        }
        for (int k = 0; k < n_real; k++) {
            double wf = base.weak_factor * (by_sigma3 ? 1 : 1 + k * perturb);
            double s3 = base.sigma3 * (by_sigma3 ? 1 + k * perturb : 1);
            result *r = &res[s][k];
            if (run_one(&settings[s], wf, s3, by_sigma3 ? &packing : NULL, strain, n_at, at, r)) return 1;
            fprintf(csv, "%s,%.10g,%.10g,%d,%d,%.3f,%lld,%.1f,%.6g,%.4g", settings[s].name, wf, s3, r->steps, r->unconverged,
                    r->iterations, r->cell_steps, r->wall, r->peak, r->peak_eps);
            for (int i = 0; i < n_at; i++) fprintf(csv, ",%.6g,%.6g", r->s1[i], r->p[i]);
            fprintf(csv, "\n");
            fflush(csv);
            for (int i = 0; i < n_at; i++)
                if (!isnan(r->s1[i])) {
                    mean[i] += r->s1[i];
                    n_ok[i]++;
                    lo[i] = fmin(lo[i], r->s1[i]);
                    hi[i] = fmax(hi[i], r->s1[i]);
                }
            its += r->iterations / n_real;
            cells += (double)r->cell_steps / n_real;
            wall += r->wall / n_real;
            unc += r->unconverged;
            peak_lo = fmin(peak_lo, r->peak);
            peak_hi = fmax(peak_hi, r->peak);
        }
        for (int i = 0; i < n_at; i++) mean[i] = n_ok[i] ? mean[i] / n_ok[i] : NAN;
        printf("\n%s: peak %.2f .. %.2f MPa; %.2f iterations per step, %.2f M cell-steps, %.0f s per run; %d steps "
               "unconverged in all\n", settings[s].name, peak_lo / 1e6, peak_hi / 1e6, its, cells / 1e6, wall, unc);
        printf("  %-8s", "eps1 %");
        for (int k = 0; k < n_real; k++) printf(" %7s%-2d", "run", k);
        printf(" %8s %8s %9s\n", "mean", "spread", "shift");
        for (int i = 0; i < n_at; i++) {
            printf("  %-8.2f", 100 * at[i]);
            for (int k = 0; k < n_real; k++) printf(" %9.2f", res[s][k].s1[i] / 1e6);
            printf(" %8.2f %7.1f%%", mean[i] / 1e6, 100 * (hi[i] - lo[i]) / mean[i]);
            if (have_base) printf(" %+8.1f%%", 100 * (mean[i] - base_mean[i]) / base_mean[i]);
            printf("\n");
        }
        if (!have_base && !strcmp(settings[s].name, "defaults")) {
            memcpy(base_mean, mean, sizeof mean);
            have_base = 1;
        }
        fflush(stdout);
    }
    fclose(csv);
    rve_cell_free(&packing);
    printf("\nbench_spread: sigma1_eff in MPa; spread = (largest - smallest) / mean over the realisations; shift = the "
           "setting's mean against the defaults' mean; wrote %s\n", path);
    return 0;
}
