/* bench_femdem: cost of the paper's 12x20 undrained scene (sigma3 = 40 MPa, smooth platens,
   960 cells of the default packing): seconds per load step and where they go (DEM,
   assembly, linear solve, the rest), DEM throughput, peak memory.
   Build: cc -O2 -std=c11 -ffp-contract=off -fopenmp -I. bench/femdem.c -llapacke -lm -o build/bench_femdem
   Run:   build/bench_femdem [--steps N] [--full] [--mesh NXxNY] [--cell FILE] [--threads N] [--rule R]
                                [--out DIR [--checkpoint-every N]] [--progress]
          (default: the first 5 load steps; --full: the whole scene to 2 % axial strain; --rule
          reference: the reference implementation's rule instead of quasi-static cells; --out:
          the scene's files (build/biaxial's snapshots at 0.35, 1 and 2 % among them) and
          checkpoints in DIR, and a run whose checkpoint is there goes on
          from it (a scene longer than a sitting): the figures of the steps this call ran, then
          those of the whole run from its records, which the checkpoint carries)
   It also times the committed cell of point 0 after the run (2000 DEM steps, median of three)
   alone on one thread and as one copy per thread at once, and gives the coupled run's DEM rate
   per thread against both: the second is what the cores give when all of them are busy. */
#define _POSIX_C_SOURCE 200809L
#define RVE_IMPLEMENTATION
#define UPFEM_IMPLEMENTATION
#define FEMDEM_IMPLEMENTATION
#include "femdem.h"
#include "examples/example_util.h"
#include <sys/resource.h>
#ifdef _OPENMP
#include <omp.h>
#endif

static double median3(const double v[3])
{
    double lo = fmin(v[0], v[1]), hi = fmax(v[0], v[1]);
    return fmax(lo, fmin(hi, v[2]));
}

/* A resumed run's figures over all its steps, from the records its checkpoint carried. */
static void whole_run(const femdem_sim *sim, int n_discs)
{
    const femdem_record *r0 = &sim->records[0], *rn = &sim->records[sim->step];
    double dem = 0, asmb = 0, sol = 0, path_wall = 0, prev_wall = r0->wall_s;
    int iters = 0, unconverged = 0, on_path = 0;
    for (int k = 1; k <= sim->step; k++) {
        const femdem_record *r = &sim->records[k];
        dem += r->time_dem;
        asmb += r->time_assembly;
        sol += r->time_solve;
        iters += r->newton_iters;
        unconverged += !r->converged;
        if (r->path_substeps) {
            on_path++;
            path_wall += r->wall_s - prev_wall;
        }
        prev_wall = r->wall_s;
    }
    const double wall = rn->wall_s - r0->wall_s;
    const int n = sim->step;
    if (n == 0 || wall <= 0) return;
    printf("bench_femdem: the whole run, steps 1-%d to eps1 = %.3f %% (from its records, over the calls that ran it): %.1f s "
           "(%.2f s per load step), %.2f Newton iterations per step, %d of %d converged\n",
           n, 100 * rn->eps1, wall, wall / n, (double)iters / n, n - unconverged, n);
    printf("bench_femdem: the whole run's time: DEM %.1f %%, assembly %.1f %%, solve %.1f %%, other (files included) %.1f "
           "%%; %d steps on the path took %.1f %% of it\n", 100 * dem / wall, 100 * asmb / wall, 100 * sol / wall,
           100 * (wall - dem - asmb - sol) / wall, on_path, 100 * path_wall / wall);
    const double cell_steps = (double)(rn->dem_steps - r0->dem_steps);
    printf("bench_femdem: the whole run's DEM: %.4g cell-steps, %.4g disc-steps, %.1f million disc-steps per second (all "
           "threads)\n", cell_steps, cell_steps * n_discs, dem > 0 ? cell_steps * n_discs / dem / 1e6 : 0.0);
    /* where the time goes: the five costliest steps (a snap's path is most of its step's cost) */
    enum { TOP = 5 };
    int top[TOP], n_top = 0;
    for (int k = 1; k <= n; k++) {
        const double t = sim->records[k].wall_s - sim->records[k - 1].wall_s;
        int at = n_top < TOP ? n_top++ : TOP;
        while (at > 0 && sim->records[top[at - 1]].wall_s - sim->records[top[at - 1] - 1].wall_s < t) {
            if (at < TOP) top[at] = top[at - 1];
            at--;
        }
        if (at < TOP) top[at] = k;
    }
    for (int i = 0; i < n_top; i++) {
        const femdem_record *r = &sim->records[top[i]];
        printf("bench_femdem:   step %d (eps1 %.2f %%): %.1f s (%.1f %% of the run), %d iterations, %d path sub-steps, "
               "%.3g cell-steps\n", r->step, 100 * r->eps1, r->wall_s - sim->records[top[i] - 1].wall_s,
               100 * (r->wall_s - sim->records[top[i] - 1].wall_s) / wall, r->newton_iters, r->path_substeps,
               (double)(r->dem_steps - sim->records[top[i] - 1].dem_steps));
    }
}

int main(int argc, char **argv)
{
    int steps = 5, full = 0, threads = 0, checkpoint_every = 10, progress = 0;
    const char *mesh = "12x20", *cell = NULL, *rule = "quasi-static", *out = NULL;
    ex_option opts[] = {
        { "--steps", EX_INT, &steps, "load steps to time", 1, 100000 },
        { "--full", EX_FLAG, &full, "run the whole scene (to 2 % axial strain)", 0, 0 },
        { "--mesh", EX_STRING, &mesh, "elements NXxNY", 0, 0 },
        { "--cell", EX_STRING, &cell, "prepared cell file (default: prepare the default packing)", 0, 0 },
        { "--threads", EX_INT, &threads, "OpenMP threads (0 = default)", 0, 4096 },
        { "--rule", EX_STRING, &rule, "quasi-static | reference", 0, 0 },
        { "--out", EX_STRING, &out, "folder for the scene's files and checkpoints; a checkpoint there is resumed", 0, 0 },
        { "--checkpoint-every", EX_INT, &checkpoint_every, "with --out: steps between checkpoints", 1, 100000 },
        { "--progress", EX_FLAG, &progress, "the scene's progress lines on stderr (a line a step, one a minute in a long step)", 0, 0 },
    };
    int r = ex_parse(argc, argv, opts, (int)(sizeof opts / sizeof opts[0]), "usage: bench_femdem [options]");
    if (r) return r > 0 ? 0 : 2;
#ifdef _OPENMP
    if (threads > 0) omp_set_num_threads(threads);
    int n_threads = omp_get_max_threads();
#else
    int n_threads = 1;
#endif
    femdem_scene sc;
    femdem_scene_default(&sc);
    if (!strcmp(rule, "reference")) femdem_scene_reference_rule(&sc);
    else if (strcmp(rule, "quasi-static")) { fprintf(stderr, "bench_femdem: --rule quasi-static or reference\n"); return 2; }
    if (sscanf(mesh, "%dx%d", &sc.nx, &sc.ny) != 2) { fprintf(stderr, "bench_femdem: --mesh NXxNY\n"); return 2; }
    sc.condition = FEMDEM_UNDRAINED;
    sc.sigma3 = 40e6;
    sc.cell_file = cell;
    double t0 = 0;
    {
        struct timespec ts;
        timespec_get(&ts, TIME_UTC);
        t0 = ts.tv_sec + 1e-9 * ts.tv_nsec;
    }
    if (progress) {
        sc.log = ex_log_stderr;
        sc.progress_every = 60;
    }
    char ckpt[4200] = "";
    int resuming = 0;
    if (out) {
        if (ex_mkdir_p(out)) { fprintf(stderr, "bench_femdem: cannot create '%s'\n", out); return 1; }
        sc.out_dir = out;
        sc.checkpoint_every = checkpoint_every;
        /* build/biaxial's snapshots, for its maps */
        const double at[] = { 0.0035, 0.01, 0.02 };
        sc.n_snapshots = 3;
        memcpy(sc.snapshot_strain, at, sizeof at);
        snprintf(ckpt, sizeof ckpt, "%s/checkpoint.bin", out);
        resuming = ex_exists(ckpt);
    } else
        sc.checkpoint_every = 0;
    femdem_sim sim;
    femdem_error err;
    if (resuming ? femdem_sim_resume_file(&sim, &sc, ckpt, &err) : femdem_sim_init(&sim, &sc, &err)) {
        fprintf(stderr, "bench_femdem: %s\n", err.message);
        return 1;
    }
    /* the start's files (a fresh run's step-0 checkpoint among them) */
    if (out && femdem_sim_write_step(&sim, &err)) { fprintf(stderr, "bench_femdem: %s\n", err.message); return 1; }
    rve_info cell_info;
    rve_cell_info(sim.cells.committed[0], &cell_info);
    struct timespec ts;
    timespec_get(&ts, TIME_UTC);
    double t_init = ts.tv_sec + 1e-9 * ts.tv_nsec - t0;
    const int start = sim.step;
    int n = full ? sim.n_steps - start : (steps < sim.n_steps - start ? steps : sim.n_steps - start);
    printf("bench_femdem: %dx%d undrained, sigma3 = 40 MPa, %s rule, %d cells of %d discs, %d threads; set-up (packing + "
           "cells) %.1f s\n", sc.nx, sc.ny, rule, sim.model.n_points, cell_info.n_discs, n_threads, t_init);
    if (resuming) printf("bench_femdem: resumed from %s at step %d of %d\n", ckpt, start, sim.n_steps);
    double dem = 0, asmb = 0, sol = 0, wall = 0;
    long long dem_steps0 = sim.cells.total_dem_steps;
    const femdem_cells c0 = sim.cells; /* the counters at the call's start */
    int iters = 0, unconverged = 0, stopped = 0;
    /* from the third load step on every cell has been a trial and a committed cell once, so
       their memory has been written once (first-touch page faults fall in the first two) */
    const int warm_from = 2;
    double dem_warm = 0;
    long long cell_steps_warm = 0;
    for (int k = 0; k < n; k++) {
        const long long before = sim.cells.total_dem_steps;
        timespec_get(&ts, TIME_UTC);
        double a = ts.tv_sec + 1e-9 * ts.tv_nsec;
        femdem_status fs = femdem_sim_step(&sim, &err);
        timespec_get(&ts, TIME_UTC);
        if (fs) {
            /* a scene that stops is a result too: the figures of the steps before it */
            fprintf(stderr, "bench_femdem: %s\n", err.message);
            printf("bench_femdem: the scene stopped in load step %d after %.1f s in it (%s); the figures below are those "
                   "of the %d steps before\n", sim.step + 1, ts.tv_sec + 1e-9 * ts.tv_nsec - a, femdem_status_name(fs), k);
            stopped = 1;
            n = k;
            break;
        }
        wall += ts.tv_sec + 1e-9 * ts.tv_nsec - a;
        /* the files (a checkpoint every checkpoint_every steps) outside the step's time */
        if (out && femdem_sim_write_step(&sim, &err)) { fprintf(stderr, "bench_femdem: %s\n", err.message); return 1; }
        const femdem_record *rec = &sim.records[sim.step];
        dem += rec->time_dem;
        if (k >= warm_from) {
            dem_warm += rec->time_dem;
            cell_steps_warm += sim.cells.total_dem_steps - before;
        }
        asmb += rec->time_assembly;
        sol += rec->time_solve;
        iters += rec->newton_iters;
        unconverged += !rec->converged;
    }
    long long cell_steps = sim.cells.total_dem_steps - dem_steps0;
    double disc_steps = (double)cell_steps * cell_info.n_discs;
    struct rusage ru;
    getrusage(RUSAGE_SELF, &ru);
    if (n == 0) {
        if (!stopped) printf("bench_femdem: no load step left to run (the checkpoint is the scene's last step)\n");
    } else {
    printf("bench_femdem: %d load steps to eps1 = %.3f %%: %.2f s per load step, %.1f Newton iterations per step, %d unconverged\n",
           n, 100 * sim.records[sim.step].eps1, wall / n, (double)iters / n, unconverged);
    printf("bench_femdem: time split: DEM %.1f %%, assembly %.1f %%, solve %.1f %%, other %.1f %%\n", 100 * dem / wall,
           100 * asmb / wall, 100 * sol / wall, 100 * (wall - dem - asmb - sol) / wall);
    printf("bench_femdem: DEM: %.3g cell-steps, %.3g disc-steps, %.1f million disc-steps per second (all threads)\n",
           (double)cell_steps, disc_steps, disc_steps / dem / 1e6);
    if (sc.rve.quasi_static) {
        /* this call's share of the counters (a checkpoint carries them from the start) */
        const femdem_cells *fc = &sim.cells;
        const long long answers = fc->n_answers - c0.n_answers, failing = fc->n_failing - c0.n_failing,
                        settle = fc->n_settle_steps - c0.n_settle_steps,
                        failing_settle = fc->n_failing_settle - c0.n_failing_settle, elastic = answers - failing;
        printf("bench_femdem: cells: %lld settled answers, %.0f DEM steps each (%.0f of them settling), %lld reused, %lld "
               "relaxed tangents, %lld answers at settle_max\n", answers,
               (double)cell_steps / (double)(answers ? answers : 1), (double)settle / (double)(answers ? answers : 1),
               fc->n_reused - c0.n_reused, fc->n_relaxed - c0.n_relaxed, fc->n_capped - c0.n_capped);
        printf("bench_femdem: settling per answer: %.0f DEM steps where no bond broke (%lld answers), %.0f where bonds "
               "broke (%lld)\n", elastic > 0 ? (double)(settle - failing_settle) / elastic : 0.0, elastic,
               failing ? (double)failing_settle / failing : 0.0, failing);
    }
    /* the committed cell of point 0 run alone on one thread (the other cores idle), and one
       copy per thread at once (every core busy, as in the scene): medians of three runs */
    double lone_rate = NAN, busy_rate = NAN;
    rve_cell *copies = calloc((size_t)n_threads, sizeof *copies);
    int copied = copies != NULL;
    for (int t = 0; copied && t < n_threads; t++) copied = rve_cell_copy(&copies[t], sim.cells.committed[0], NULL) == RVE_OK;
    if (copied) {
        const double zero[4] = { 0, 0, 0, 0 };
        double alone[3], busy[3];
        rve_cell_deform(&copies[0], zero, 200, NULL); /* warm caches */
        for (int rep = 0; rep < 3; rep++) {
            double a = ex_now();
            rve_cell_deform(&copies[0], zero, 2000, NULL);
            alone[rep] = 2000.0 * cell_info.n_discs / (ex_now() - a);
            a = ex_now();
#ifdef _OPENMP
#pragma omp parallel for schedule(static, 1) num_threads(n_threads)
#endif
            for (int t = 0; t < n_threads; t++) rve_cell_deform(&copies[t], zero, 2000, NULL);
            busy[rep] = 2000.0 * cell_info.n_discs / (ex_now() - a);
        }
        lone_rate = median3(alone);
        busy_rate = median3(busy);
    }
    for (int t = 0; copies && t < n_threads; t++) rve_cell_free(&copies[t]);
    free(copies);
    double per_thread = disc_steps / dem / n_threads;
    printf("bench_femdem: per thread %.1f million disc-steps per second in the scene (DEM time, tangents and copies "
           "included); one cell alone %.1f million (%.0f %%), one cell per thread at once %.1f million (%.0f %%)\n",
           per_thread / 1e6, lone_rate / 1e6, 100 * per_thread / lone_rate, busy_rate / 1e6, 100 * per_thread / busy_rate);
    if (n > warm_from && dem_warm > 0) {
        const double warm = (double)cell_steps_warm * cell_info.n_discs / dem_warm / n_threads;
        printf("bench_femdem: per thread from load step %d on (every cell's memory written once before): %.1f million "
               "(%.0f %% of one cell alone, %.0f %% of one cell per thread at once)\n", warm_from + 1, warm / 1e6,
               100 * warm / lone_rate, 100 * warm / busy_rate);
    }
    }
    if (start > 0) whole_run(&sim, cell_info.n_discs);
    printf("bench_femdem: peak resident memory %.0f MiB%s\n", ru.ru_maxrss / 1024.0, start > 0 ? " (this call's)" : "");
    femdem_sim_free(&sim);
    return stopped;
}
