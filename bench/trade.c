/* bench_trade: the speed-accuracy trade of the multiscale scene. Each knob is moved one at
   a time from the defaults (the paper's undrained biaxial scene at sigma3 = 40 MPa, smooth
   platens, weak points, quasi-static cells; 6x10 mesh) and every run is compared with the
   most accurate setting of the same knob: peak sigma1_eff and its axial strain, sigma1_eff
   and p at half the final strain and at the end, band dip at the end. The "rule" group
   sets the reference implementation's rule (dynamic cells) beside the defaults; the "noise"
   group moves a knob by 1 % (the force tolerance by 5 %, the weak points' cohesion by 1e-6),
   which cannot matter to the physics: the answer's own sensitivity, the floor for the other groups' errors.
   Prints a table; writes DIR/runs.csv (each run's row as it ends, errors not yet known: a
   sweep stopped half-way resumes with --from DIR/runs.csv), DIR/trade.csv and, with gnuplot, DIR/pareto.png (error against
   CPU time: with --jobs the runs share the cores, and a run's own thread time stays its cost).
   Build: cc -O2 -std=c11 -ffp-contract=off -fopenmp -I. bench/trade.c -llapacke -lm -o build/bench_trade
   Run:   build/bench_trade                 (short: three settings to 0.28 %, through the peak and the
                                            band's first snap-backs, a few minutes)
          build/bench_trade --full          (every knob to 2 %: hours on two cores)
          build/bench_trade --full --strain 0.006 --only tol,settle   (some knobs: tol, settle, steps,
                                                  rule, noise, discs, mesh, to 0.6 %; --append adds
                                                  them to DIR/trade.csv, taking the runs it holds to
                                                  the same strain instead of running them again (as
                                                  --from CSV does); --only none --append redraws
                                                  the plot)
          build/bench_trade --full --only tol,settle,steps --references --jobs 2
                                            (the base and each knob tightened, two runs at a time
                                             on one thread each)
          ... --path-jump 10                 (every run with the path's jump guard, femdem's
                                             path_jump; rows read with --from or --append are
                                             taken as they are: keep such sweeps in their own DIR)
          ... --checkpoint-every 10          (runs longer than a sitting: each run's files and a
                                             checkpoint every 10 steps in DIR/KNOB_LABEL/; the same
                                             command again goes on from them, its wall and CPU
                                             seconds carried on from DIR/KNOB_LABEL/times.txt)
   Errors: stresses relative to the reference, strains in absolute percentage points, dip in
   degrees, between |dip| (a band and its mirror image are the same band in a symmetric
   specimen). "error" is the largest of the relative stress errors. */
#define _POSIX_C_SOURCE 200809L
#define RVE_IMPLEMENTATION
#define UPFEM_IMPLEMENTATION
#define FEMDEM_IMPLEMENTATION
#include "femdem.h"
#include "examples/example_util.h"
#include <ctype.h>
#include <time.h>

/* One run: the scene's defaults (quasi-static cells, 800 discs inserted, 6x10, tolerance
   1e-3) with the fields given; a zero field keeps the default. */
typedef struct setting {
    const char *knob;         /* group: its rows are compared with its reference */
    const char *label;
    int reference;            /* 1: the group's most accurate setting */
    int rule;                 /* 0: quasi-static cells (the defaults); 1: the reference rule */
    int particles;            /* discs inserted when preparing (after rattlers: ~93 %) */
    double strain_per_step;
    double settle_tol;
    int nx, ny;
    double tol;
    double weak_factor;       /* cohesion factor of the weak points (the paper's 0.8) */
} setting;

#define BASE(group, ref) { .knob = group, .label = "base", .reference = ref }

static const setting full_settings[] = {
    BASE("tol", 0),
    { .knob = "tol", .label = "tol 1e-2", .tol = 1e-2 },
    { .knob = "tol", .label = "tol 1e-4", .tol = 1e-4 },
    /* a force tolerance below about 5 settle_tol asks for more than cells at rest give */
    { .knob = "tol", .label = "tol 1e-4 settle 2e-5", .reference = 1, .tol = 1e-4, .settle_tol = 2e-5 },
    BASE("settle", 0),
    { .knob = "settle", .label = "settle tol 2e-4", .settle_tol = 2e-4 },
    { .knob = "settle", .label = "settle tol 5e-5", .reference = 1, .settle_tol = 5e-5 },
    BASE("steps", 0),
    { .knob = "steps", .label = "5e-6 per step", .strain_per_step = 5e-6 },
    { .knob = "steps", .label = "1.25e-6 per step", .reference = 1, .strain_per_step = 1.25e-6 },
    BASE("rule", 1),
    { .knob = "rule", .label = "reference rule", .rule = 1 },
    { .knob = "rule", .label = "ref. tol 1e-4", .rule = 1, .tol = 1e-4 },
    { .knob = "rule", .label = "ref. 2.5e-6/step", .rule = 1, .strain_per_step = 2.5e-6 },
    BASE("noise", 1),
    { .knob = "noise", .label = "weak x (1+1e-6)", .weak_factor = 0.8 * (1 + 1e-6) },
    /* knobs moved by 1 %, far less than any row above moves them: how far such a change,
       which cannot matter to the physics, moves the answer is the floor under which a
       knob's error says nothing (the defaults times 1.01, as the rows above give theirs as
       numbers). The force tolerance by 5 %: 1 % changed no convergence check of the
       defaults' run (the same bytes to 0.51 %). Not sigma3: the packing is prepared at it,
       so another sigma3 would be another packing */
    { .knob = "noise", .label = "settle tol x 1.01", .settle_tol = 1e-4 * 1.01 },
    { .knob = "noise", .label = "per step x 1.01", .strain_per_step = 2.5e-6 * 1.01 },
    { .knob = "noise", .label = "tol x 1.05", .tol = 1e-3 * 1.05 },
    { .knob = "discs", .label = "~200 discs", .particles = 215 },
    { .knob = "discs", .label = "~400 discs", .particles = 430 },
    BASE("discs", 1),
    BASE("mesh", 0),
    { .knob = "mesh", .label = "9x15 mesh", .nx = 9, .ny = 15 },
    { .knob = "mesh", .label = "12x20 mesh", .reference = 1, .nx = 12, .ny = 20 },
};

static const setting short_settings[] = {
    BASE("short", 1),
    { .knob = "short", .label = "~200 discs", .particles = 215 },
    { .knob = "short", .label = "reference rule", .rule = 1 },
};

typedef struct result {
    double wall, cpu;
    int discs, unconverged;
    double iterations;        /* Newton iterations per load step */
    long long cell_steps;     /* DEM steps of all cells */
    double mean_res, dem_share;
    double peak, peak_eps, s1[2], p[2], dip;
    int failed;               /* 1: the run stopped early; the fields hold what it reached */
    double stop_eps;
    char why[6144];           /* why it stopped */
} result;

static double wall_now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

/* with runs side by side (--jobs) each one's own thread, else the process's */
static int cpu_of_thread;

static double cpu_now(void)
{
    struct timespec ts;
    clock_gettime(cpu_of_thread ? CLOCK_THREAD_CPUTIME_ID : CLOCK_PROCESS_CPUTIME_ID, &ts);
    return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

/* the record whose eps1 is nearest to e (NAN when the run stopped short of it) */
static const femdem_record *at_strain(const femdem_sim *sim, double e)
{
    if (sim->records[sim->step].eps1 < e * (1 - 1e-9)) return NULL;
    int best = 0;
    for (int k = 0; k <= sim->step; k++)
        if (fabs(sim->records[k].eps1 - e) < fabs(sim->records[best].eps1 - e)) best = k;
    return &sim->records[best];
}

/* the scene's progress lines into the run's log file */
static void log_to_file(void *user, const char *message)
{
    FILE *f = (FILE *)user;
    fprintf(f, "%s\n", message);
    fflush(f);
}

/* wall and CPU seconds of a checkpointed run up to its checkpoint at `step`, from the
   lines "step wall cpu" that run_one writes before each checkpoint (the last one for the
   step counts: a run killed between its line and its checkpoint wrote that step again
   after the resume). 0: not found. */
static int times_at(const char *path, int step, double *wall, double *cpu)
{
    FILE *f = fopen(path, "r");
    if (!f) return 0;
    int k, found = 0;
    double w, c;
    while (fscanf(f, "%d %lf %lf", &k, &w, &c) == 3)
        if (k == step) { *wall = w; *cpu = c; found = 1; }
    fclose(f);
    return found;
}

static int times_add(const char *path, int step, double wall, double cpu)
{
    FILE *f = fopen(path, "a");
    if (!f) return -1;
    int bad = fprintf(f, "%d %.3f %.3f\n", step, wall, cpu) < 0;
    return fclose(f) || bad ? -1 : 0;
}

/* One run. With run_dir (checkpoint_every > 0) the scene writes its files there
   (global.csv, steps.csv, checkpoint.bin every checkpoint_every steps) and a run whose
   checkpoint is there goes on from it, its times from run_dir/times.txt. */
static int run_one(const setting *st, double final_strain, double path_jump, const char *log_path,
                   const char *run_dir, int checkpoint_every, result *r)
{
    femdem_scene sc;
    femdem_scene_default(&sc);
    sc.nx = 6;
    sc.ny = 10;
    sc.condition = FEMDEM_UNDRAINED;
    sc.sigma3 = 40e6;
    sc.final_strain = final_strain;
    if (st->rule) femdem_scene_reference_rule(&sc);
    if (st->particles) sc.cell.n_particles = st->particles;
    if (st->strain_per_step > 0) sc.rve.strain_per_step = st->strain_per_step;
    if (st->settle_tol > 0) sc.rve.settle_tol = st->settle_tol;
    if (st->nx) {
        sc.nx = st->nx;
        sc.ny = st->ny;
    }
    if (st->tol > 0) sc.tol_force = st->tol;
    if (st->weak_factor > 0) sc.weak_factor = st->weak_factor;
    sc.path_jump = path_jump;
    sc.checkpoint_every = run_dir ? checkpoint_every : 0;
    sc.out_dir = run_dir;
    sc.n_snapshots = 0;
    char ckpt[4600] = "", times[4600] = "";
    double wall_before = 0, cpu_before = 0;
    int resuming = 0;
    if (run_dir) {
        if (ex_mkdir_p(run_dir)) {
            snprintf(r->why, sizeof r->why, "cannot create '%s'", run_dir);
            return -1;
        }
        snprintf(ckpt, sizeof ckpt, "%s/checkpoint.bin", run_dir);
        snprintf(times, sizeof times, "%s/times.txt", run_dir);
        resuming = ex_exists(ckpt);
    }
    FILE *log = log_path ? fopen(log_path, resuming ? "a" : "w") : NULL;
    if (log) {
        sc.log = log_to_file;
        sc.log_user = log;
        sc.progress_every = 60;
    }
    double w0 = wall_now(), c0 = cpu_now();
    femdem_sim sim;
    femdem_error err;
    femdem_status fs = resuming ? femdem_sim_resume_file(&sim, &sc, ckpt, &err) : femdem_sim_init(&sim, &sc, &err);
    if (!fs && resuming && !times_at(times, sim.step, &wall_before, &cpu_before)) {
        fs = FEMDEM_ERR_BAD_FILE;
        snprintf(err.message, sizeof err.message, "'%s' has no line for its step %d", times, sim.step);
        femdem_sim_free(&sim);
    }
    if (fs) {
        snprintf(r->why, sizeof r->why, "%s", err.message);
        if (resuming) snprintf(r->why + strlen(r->why), sizeof r->why - strlen(r->why), " (remove %s to run again)", ckpt);
        if (log) fclose(log);
        return -1;
    }
    if (log && resuming) fprintf(log, "bench_trade: resumed at step %d from %s\n", sim.step, ckpt);
    /* femdem_sim_run's loop, with each checkpoint's times written before it */
    if (run_dir && !resuming && times_add(times, 0, wall_now() - w0, cpu_now() - c0)) {
        fs = FEMDEM_ERR_IO;
        snprintf(err.message, sizeof err.message, "cannot write '%s'", times);
    }
    if (!fs) fs = femdem_sim_write_step(&sim, &err);
    while (!fs && sim.step < sim.n_steps) {
        fs = femdem_sim_step(&sim, &err);
        if (!fs && run_dir && (sim.step % checkpoint_every == 0 || sim.step == sim.n_steps) &&
            times_add(times, sim.step, wall_before + wall_now() - w0, cpu_before + cpu_now() - c0)) {
            fs = FEMDEM_ERR_IO;
            snprintf(err.message, sizeof err.message, "cannot write '%s'", times);
        }
        if (!fs) fs = femdem_sim_write_step(&sim, &err);
    }
    /* a run that stops early is a result too: its row shows where */
    r->failed = fs != FEMDEM_OK;
    r->stop_eps = sim.records[sim.step].eps1;
    snprintf(r->why, sizeof r->why, "%s", r->failed ? err.message : "");
    r->wall = wall_before + wall_now() - w0;
    r->cpu = cpu_before + cpu_now() - c0;
    if (log) fclose(log);
    rve_info cell;
    rve_cell_info(sim.cells.committed[0], &cell);
    r->discs = cell.n_discs;
    r->unconverged = 0;
    r->mean_res = 0;
    r->iterations = 0;
    r->cell_steps = sim.cells.total_dem_steps;
    double dem = 0;
    for (int k = 1; k <= sim.step; k++) {
        r->unconverged += !sim.records[k].converged;
        r->iterations += (double)sim.records[k].newton_iters / sim.step;
        r->mean_res += sim.records[k].res_force / sim.step;
        dem += sim.records[k].time_dem;
    }
    r->dem_share = dem / r->wall;
    int pk = femdem_sim_peak_step(&sim);
    r->peak = sim.records[pk].sigma1_eff;
    r->peak_eps = sim.records[pk].eps1;
    for (int i = 0; i < 2; i++) {
        const femdem_record *rec = at_strain(&sim, 0.5 * final_strain * (i + 1));
        r->s1[i] = rec ? rec->sigma1_eff : NAN;
        r->p[i] = rec ? rec->p_mean : NAN;
    }
    r->dip = at_strain(&sim, final_strain) ? sim.records[sim.step].dip_total : NAN;
    femdem_sim_free(&sim);
    return 0;
}

static const char csv_header[] =
    "knob,setting,reference,discs,mesh,wall_s,cpu_s,dem_share,unconverged,mean_res,iterations,cell_steps,peak_sigma1,"
    "peak_eps1,sigma1_half,p_half,sigma1_end,p_end,dip_end,err_peak,err_peak_eps,err_sigma1_half,err_p_half,"
    "err_sigma1_end,err_p_end,err_dip,error,stopped_at_eps1,final_strain\n";

/* The run labelled `label` in a trade.csv of ours to the same strain (a base row of any
   group), so that it is not run again. 1: found; 0: none; -1: the file is not one of ours
   (another header). */
static int read_row(const char *path, const char *label, double final_strain, result *r)
{
    FILE *f = fopen(path, "r");
    if (!f) return 0;
    char line[2048];
    int found = 0;
    if (!fgets(line, sizeof line, f) || strcmp(line, csv_header)) found = -1;
    while (found == 0 && fgets(line, sizeof line, f)) {
        double v[29];
        char *field = line;
        int n = 0;
        for (; n < 29 && field; n++) {
            char *comma = strchr(field, ',');
            if (comma) *comma = 0;
            if (n == 1 && strcmp(field, label)) break;
            v[n] = strtod(field, NULL);
            field = comma ? comma + 1 : NULL;
        }
        if (n != 29 || fabs(v[28] - final_strain) > 1e-12 * final_strain) continue;
        memset(r, 0, sizeof *r);
        r->discs = (int)v[3];
        r->wall = v[5];
        r->cpu = v[6];
        r->dem_share = v[7];
        r->unconverged = (int)v[8];
        r->mean_res = v[9];
        r->iterations = v[10];
        r->cell_steps = (long long)v[11];
        r->peak = v[12];
        r->peak_eps = v[13];
        r->s1[0] = v[14];
        r->p[0] = v[15];
        r->s1[1] = v[16];
        r->p[1] = v[17];
        r->dip = v[18];
        r->failed = !isnan(v[27]);
        r->stop_eps = r->failed ? v[27] : final_strain;
        found = 1;
    }
    fclose(f);
    return found;
}

/* "NXxNY" of the setting's mesh (6x10 unless it sets one) */
static void mesh_name(const setting *st, char mesh[32])
{
    snprintf(mesh, 32, "%dx%d", st->nx ? st->nx : 6, st->nx ? st->ny : 10);
}

/* One row of trade.csv (e: the seven errors and the largest, NaN where not known yet). */
static void write_row(FILE *csv, const setting *st, int is_ref, const result *r, const double e[8], double final_strain)
{
    char mesh[32];
    mesh_name(st, mesh);
    fprintf(csv, "%s,%s,%d,%d,%s,%.2f,%.2f,%.3f,%d,%.4g,%.3f,%lld,%.9g,%.6g,%.9g,%.9g,%.9g,%.9g,%.4g,%.4g,%.4g,%.4g,"
                 "%.4g,%.4g,%.4g,%.4g,%.4g,%.4g,%.4g\n",
            st->knob, st->label, is_ref, r->discs, mesh, r->wall, r->cpu, r->dem_share, r->unconverged, r->mean_res,
            r->iterations, r->cell_steps, r->peak, r->peak_eps, r->s1[0], r->p[0], r->s1[1], r->p[1], r->dip, e[0], e[1],
            e[2], e[3], e[4], e[5], e[6], e[7], r->failed ? r->stop_eps : NAN, final_strain);
    fflush(csv);
}

static double rel(double a, double b) { return fabs(a - b) / fabs(b); }

int main(int argc, char **argv)
{
    int full = 0, append = 0, references = 0, jobs = 1, checkpoint_every = 0;
    double strain = 0, path_jump = 0;
    const char *only = NULL, *out = "build/trade", *skip = NULL, *from = NULL;
    ex_option opts[] = {
        { "--full", EX_FLAG, &full, "every knob (to 2 % unless --strain)", 0, 0 },
        { "--strain", EX_DOUBLE, &strain, "final axial strain (default 0.02 with --full, 0.0028 without)", 1e-4, 0.2 },
        { "--only", EX_STRING, &only, "knobs, comma-separated: tol, settle, steps, rule, noise, discs, mesh", 0, 0 },
        { "--references", EX_FLAG, &references, "of each knob only the base and its reference (does the answer move when the knob tightens?)", 0, 0 },
        { "--jobs", EX_INT, &jobs, "runs side by side, one thread each (times then compare runs under the same load)", 1, 64 },
        { "--skip", EX_STRING, &skip, "settings (labels, comma-separated) left out", 0, 0 },
        { "--from", EX_STRING, &from, "a trade.csv of ours: runs found there (same label and strain) are taken from it, not run", 0, 0 },
        { "--append", EX_FLAG, &append, "add the rows to an existing DIR/trade.csv (the plot shows them all)", 0, 0 },
        { "--path-jump", EX_DOUBLE, &path_jump, "every run with this path jump guard (femdem's path_jump; 0 = off, the scene's default)", 0, 1e6 },
        { "--checkpoint-every", EX_INT, &checkpoint_every, "each run's files in DIR/KNOB_LABEL/ with a checkpoint every N steps; a run whose checkpoint is there goes on from it (0 = none)", 0, 1000000 },
        { "--out", EX_STRING, &out, "folder for trade.csv and pareto.png", 0, 0 },
    };
    int rc = ex_parse(argc, argv, opts, (int)(sizeof opts / sizeof opts[0]), "usage: bench_trade [--full] [--strain S] [--only KNOB,...] [--references] [--jobs N] [--skip LABEL,...] [--from CSV] [--append] [--path-jump K] [--checkpoint-every N] [--out DIR]");
    if (rc) return rc > 0 ? 0 : 2;
    const setting *set = full ? full_settings : short_settings;
    int n = full ? (int)(sizeof full_settings / sizeof *set) : (int)(sizeof short_settings / sizeof *set);
    double final_strain = strain > 0 ? strain : full ? 0.02 : 0.0028;
    if (ex_mkdir_p(out)) { fprintf(stderr, "bench_trade: cannot create '%s'\n", out); return 1; }
    char path[4200];
    snprintf(path, sizeof path, "%s/trade.csv", out);
    FILE *old = append ? fopen(path, "r") : NULL;
    if (old) fclose(old);
    /* runs already made: the file appended to, or --from */
    const char *made = from ? from : old ? path : NULL;
    result probe;
    if (made && read_row(made, "base", final_strain, &probe) < 0) {
        fprintf(stderr, "bench_trade: '%s' has another header than this program writes%s\n", made,
                from ? "" : ": not appended to");
        return 1;
    }
    FILE *csv = fopen(path, old ? "a" : "w");
    if (!csv) { fprintf(stderr, "bench_trade: cannot write '%s'\n", path); return 1; }
    if (!old) fputs(csv_header, csv);
    printf("bench_trade: undrained 40 MPa scene to %.3g %%%s; errors against each knob's reference (*)\n", 100 * final_strain,
           path_jump > 0 ? ", path jump guard on" : "");
    printf("%-9s %-21s %5s %6s %8s %7s %5s %5s | %6s %5s %6s %6s %6s %6s %5s | %7s %6s %6s %6s %6s %6s %5s %7s\n",
           "knob", "setting", "discs", "mesh", "wall s", "cpu s", "unc", "its", "peak", "eps", "s1@h", "p@h", "s1@end",
           "p@end", "dip", "e_peak", "e_eps", "e_s1@h", "e_p@h", "e_s1@e", "e_p@e", "e_dip", "error");
    /* the settings to run (the base once), side by side with --jobs; then the rows of each
       group once its reference is known */
    enum { MAX_SETTINGS = 64 };
    result res[MAX_SETTINGS];
    int chosen[MAX_SETTINGS] = { 0 }, todo[MAX_SETTINGS], n_todo = 0, base_at = -1;
    for (int k = 0; k < n; k++) {
        int is_base = !strcmp(set[k].label, "base");
        if (only && !ex_listed(only, set[k].knob)) continue;
        if (references && !is_base && !set[k].reference) continue;
        if (skip && ex_listed(skip, set[k].label)) continue;
        chosen[k] = 1;
        if (is_base && base_at >= 0) continue;
        if (is_base) base_at = k;
        if (made && read_row(made, set[k].label, final_strain, &res[k]) == 1) {
            printf("bench_trade: %s to %.2f %% from '%s'\n", set[k].label, 100 * final_strain, made);
            continue;
        }
        todo[n_todo++] = k;
    }
    /* every run's row as it ends, so that a sweep stopped half-way keeps what it made (--from) */
    char runs_path[4200];
    snprintf(runs_path, sizeof runs_path, "%s/runs.csv", out);
    FILE *runs = n_todo > 0 ? fopen(runs_path, "a") : NULL;
    if (runs && ftell(runs) == 0) fputs(csv_header, runs);
    cpu_of_thread = jobs > 1;
#ifdef _OPENMP
    if (jobs > 1) omp_set_max_active_levels(1); /* the cells of each run on its own thread */
#endif
    int failed_init = 0;
#ifdef _OPENMP
#pragma omp parallel for schedule(dynamic) num_threads(jobs) if (jobs > 1) reduction(+ : failed_init)
#endif
    for (int t = 0; t < n_todo; t++) {
        int k = todo[t];
        /* each run's progress in DIR/KNOB_LABEL.log (a long sweep says where it is), its
           files and checkpoints in DIR/KNOB_LABEL/ */
        char name[4400];
        int w = snprintf(name, sizeof name, "%s/%s_%s", out, set[k].knob, set[k].label);
        for (int c = (int)strlen(out) + 1; c < w && c < (int)sizeof name; c++)
            if (!(isalnum((unsigned char)name[c]) || name[c] == '.' || name[c] == '-')) name[c] = '_';
        char log_path[4500];
        snprintf(log_path, sizeof log_path, "%s.log", name);
        int bad = run_one(&set[k], final_strain, path_jump, log_path, checkpoint_every ? name : NULL, checkpoint_every, &res[k]) != 0;
        failed_init += bad;
#ifdef _OPENMP
#pragma omp critical(bench_trade_print)
#endif
        {
            if (!bad && runs) {
                const double unknown[8] = { NAN, NAN, NAN, NAN, NAN, NAN, NAN, NAN };
                write_row(runs, &set[k], 0, &res[k], unknown, final_strain);
            }
            if (bad) fprintf(stderr, "bench_trade: %s: %s\n", set[k].label, res[k].why);
            else if (res[k].failed)
                printf("bench_trade: %s %s stopped at eps1 = %.3f %%: %s\n", set[k].knob, set[k].label, 100 * res[k].stop_eps, res[k].why);
            else
                printf("bench_trade: %s %s done: %.1f s, %d unconverged, %.2f iterations a step, %lld cell-steps; peak "
                       "%.2f MPa at %.3f %%, sigma1' / p %.2f / %.2f MPa at half, %.2f / %.2f at the end\n",
                       set[k].knob, set[k].label, res[k].wall, res[k].unconverged, res[k].iterations, res[k].cell_steps,
                       1e-6 * res[k].peak, 100 * res[k].peak_eps, 1e-6 * res[k].s1[0], 1e-6 * res[k].p[0],
                       1e-6 * res[k].s1[1], 1e-6 * res[k].p[1]);
            fflush(stdout);
        }
    }
    if (runs) fclose(runs);
    if (failed_init) return 1;
    for (int k = 0; k < n; k++)
        if (chosen[k] && !strcmp(set[k].label, "base")) res[k] = res[base_at];
    double floor_e[7] = { 0 }; /* the largest of each error over the noise rows */
    int n_noise = 0;
    for (int i = 0; i < n;) {
        int j = i;
        while (j < n && !strcmp(set[j].knob, set[i].knob)) j++;
        int ref = -1;
        for (int k = i; k < j; k++)
            if (chosen[k] && (ref < 0 || set[k].reference)) ref = k;
        if (ref < 0) { i = j; continue; }
        const result *R = &res[ref];
        for (int k = i; k < j; k++) {
            if (!chosen[k]) continue;
            const result *r = &res[k];
            double e[7] = { rel(r->peak, R->peak), 100 * fabs(r->peak_eps - R->peak_eps), rel(r->s1[0], R->s1[0]),
                            rel(r->p[0], R->p[0]), rel(r->s1[1], R->s1[1]), rel(r->p[1], R->p[1]), fabs(fabs(r->dip) - fabs(R->dip)) };
            /* over the measures the reference has; NaN when this run fell short of one */
            double worst = e[0];
            for (int q = 2; q < 6; q++) {
                double want = q % 2 ? R->p[(q - 2) / 2] : R->s1[(q - 2) / 2];
                if (!isnan(want) && (e[q] > worst || isnan(e[q]))) worst = e[q];
            }
            char mesh[32];
            mesh_name(&set[k], mesh);
            printf("%-9s %-20s%s %5d %6s %8.1f %7.1f %5d %5.2f | %6.2f %5.3f %6.2f %6.2f %6.2f %6.2f %5.1f | %6.2f%% %6.3f %5.2f%% "
                   "%5.2f%% %5.2f%% %5.2f%% %5.1f %6.2f%%\n",
                   set[k].knob, set[k].label, k == ref ? "*" : " ", r->discs, mesh, r->wall, r->cpu, r->unconverged,
                   r->iterations, r->peak * 1e-6, 100 * r->peak_eps, r->s1[0] * 1e-6, r->p[0] * 1e-6, r->s1[1] * 1e-6, r->p[1] * 1e-6,
                   r->dip, 100 * e[0], e[1], 100 * e[2], 100 * e[3], 100 * e[4], 100 * e[5], e[6], 100 * worst);
            if (!strcmp(set[k].knob, "noise") && k != ref) {
                n_noise++;
                for (int q = 0; q < 7; q++) floor_e[q] = isnan(e[q]) || isnan(floor_e[q]) ? NAN : fmax(floor_e[q], e[q]);
            }
            double ew[8] = { e[0], e[1], e[2], e[3], e[4], e[5], e[6], worst };
            write_row(csv, &set[k], k == ref, r, ew, final_strain);
        }
        fflush(stdout);
        i = j;
    }
    if (n_noise)
        printf("bench_trade: noise floor (the largest change of %d noise rows against their base): peak %.2f %%, its strain "
               "%.3f points, sigma1' / p %.2f / %.2f %% at half, %.2f / %.2f %% at the end, dip %.1f deg; a knob's "
               "error below it is not resolved\n",
               n_noise, 100 * floor_e[0], floor_e[1], 100 * floor_e[2], 100 * floor_e[3], 100 * floor_e[4],
               100 * floor_e[5], floor_e[6]);
    fclose(csv);
    int drawn = 0;
    char png[8500], file[8500];
    FILE *gp = ex_have_gnuplot() ? ex_gp_begin("bench_trade", out, "pareto.gp", path, sizeof path) : NULL;
    if (gp) {
        ex_gp_file(png, sizeof png, out, "pareto.png");
        ex_gp_file(file, sizeof file, out, "trade.csv");
        fprintf(gp,
                 "set terminal pngcairo size 900,600\nset output %s\nset datafile separator ','\n"
                 "set logscale xy\nset xlabel 'CPU time of the scene (s; its own thread with --jobs)'\n"
                 "set ylabel 'largest stress error against the reference (%%; 0 drawn at 0.1)'\nset yrange [0.05:200]\n"
                 "set title 'speed against accuracy (undrained 40 MPa, %.1f %% axial strain; open: references)'\n"
                 "set key outside right\nset grid\nf(e) = e > 1e-3 ? 100 * e : 0.1\n"
                 "groups = 'tol settle steps rule noise discs mesh short'\nfile = %s\n"
                 "plot for [i = 1:words(groups)] file using (strcol(1) eq word(groups, i) && $3 == 0 ? $7 : 1/0):(f($27)) "
                 "with points pt 7 ps 1.5 lc i title word(groups, i), "
                 "for [i = 1:words(groups)] file using (strcol(1) eq word(groups, i) && $3 == 1 ? $7 : 1/0):(f($27)) "
                 "with points pt 6 ps 2 lc i notitle, "
                 "file using 7:(f($27)):2 with labels offset 0,1 font ',8' noenhanced notitle\n",
                 png, 100 * final_strain, file);
        drawn = ex_gp_end("bench_trade", gp, path, "pareto.png", 1) == 0;
    }
    printf("bench_trade: wrote %s/trade.csv%s\n", out, drawn ? " and pareto.png" : "");
    return 0;
}
