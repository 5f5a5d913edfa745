/* biaxial: the paper's multiscale biaxial test (FEM x DEM, dry, drained or undrained) with
   every scene option as a flag; writes the global response, field snapshots, histories,
   checkpoints and pictures.

   Build:  cc -O2 -std=c11 -ffp-contract=off -fopenmp -I. examples/biaxial.c -llapacke -lm -o build/biaxial
   Run:    build/biaxial --mesh 12x20 --condition undrained --sigma3 40e6 --platens smooth --strain 0.02 --out DIR
           build/biaxial --resume DIR          (continues a killed run with its own flags;
                                                only --threads, --quiet, --no-plots besides)
           build/biaxial --help                (every flag, its unit and default)
   Time:   the paper's 12x20 scene to 2 % takes minutes on 2 cores (see README); a 2x4
           mesh with small cells takes seconds.
   Writes: DIR/global.csv (step,eps1,sigma1_eff,sigma3_eff,p_mean,N_g,newton_iters,converged,wall_s;
           compression positive, Pa), DIR/steps.csv (residuals, cuts, time split),
           DIR/history.csv, DIR/snap_epsX.vtk|csv|quads at the snapshot strains (X: the
           strain in percent, 4 decimals), DIR/checkpoint.bin (step 0, every
           --checkpoint-every steps, the last), DIR/cell.rve (the packing it prepared, or
           re-confined from --cell), DIR/command.txt, and with gnuplot DIR/global.png,
           DIR/map_epsX.png, DIR/flux_epsX.png. Its summary names the files it wrote. A
           fresh run that fails removes its files and the folders it made.
   --cell: an .rve image only (a scene's cell.rve, rve_ucs --save; rve_ucs --import FILE
           --save CELL.rve turns a cell of data/ in the exchange format into one); a cell
           at another stress than --sigma3 is re-confined to it (femdem_sim_init), and the
           log says so. */
#define RVE_IMPLEMENTATION
#define UPFEM_IMPLEMENTATION
#define FEMDEM_IMPLEMENTATION
#include "femdem.h"
#include "examples/scene_flags.h"

static const scene_program BIAXIAL = { "biaxial", "usage: biaxial [options]  (multiscale FEMxDEM biaxial test; SI units)",
                                       "out/biaxial", NULL, 0, NULL, NULL };

/* "DIR/a, b, c": the files of the list that are in dir (a run's summary names only what
   it wrote). */
static void written(char *out, size_t cap, const char *dir, const char *const *names)
{
    size_t k = (size_t)snprintf(out, cap, "%s/", dir);
    int first = 1;
    for (const char *const *n = names; *n && k < cap; n++) {
        char path[4300];
        snprintf(path, sizeof path, "%s/%s", dir, *n);
        if (!ex_exists(path)) continue;
        k += (size_t)snprintf(out + k, cap - k, "%s%s", first ? "" : ", ", *n);
        first = 0;
    }
}

/* ", on N MPI ranks" in the MPI build. */
static const char *ranks_note(const femdem_sim *sim)
{
    static char note[64];
    note[0] = 0;
    if (sim->cells.n_ranks > 1) snprintf(note, sizeof note, " per rank, on %d MPI ranks", sim->cells.n_ranks);
    return note;
}

int main(int argc, char **argv)
{
    static args a;
    int r = scene_parse(argc, argv, &a, &BIAXIAL);
    if (r) return r > 0 ? 0 : 2;
    if (a.resume && (r = scene_resume(&a, &BIAXIAL))) return r;
    int threads = scene_threads(a.threads);
    femdem_scene *sc = &a.sc;
    sc->cell_file = a.cell_file;
    sc->out_dir = a.out;
    if ((r = scene_check_plot_dir("biaxial", sc->out_dir, a.no_plots))) return r;
    char ckpt[4200], made[4096] = "";
    snprintf(ckpt, sizeof ckpt, "%s/checkpoint.bin", sc->out_dir);
    if (a.resume && !ex_exists(ckpt)) {
        fprintf(stderr, "biaxial: --resume: '%s' has no checkpoint.bin: the run stopped before its first step (while "
                        "preparing its packing), so there is nothing to continue: start it again\n", sc->out_dir);
        return 1;
    }
    femdem_sim sim;
    femdem_error err;
    if (a.resume ? femdem_sim_resume_file(&sim, sc, ckpt, &err) : femdem_sim_init(&sim, sc, &err)) {
        fprintf(stderr, "biaxial: %s\n", err.message);
        return 1;
    }
    /* a fresh run writes nothing before its scene is built, and takes back what it wrote
       when it fails */
    if (scene_agree(!a.resume && scene_rank == 0 &&
                    (ex_mkdir_made(sc->out_dir, made, sizeof made) || scene_write_command("biaxial", sc->out_dir, &a, NULL, "", "")))) {
        fprintf(stderr, "biaxial: cannot create '%s' and its command.txt\n", sc->out_dir);
        if (scene_rank == 0) ex_rmdir_made(sc->out_dir, made);
        femdem_sim_free(&sim);
        return 1;
    }
    rve_info cell;
    rve_cell_info(sim.cells.committed[sim.cells.point_begin], &cell); /* a cell this rank holds */
    static const char *cond[3] = { "dry", "drained", "undrained" };
    printf("biaxial: %gx%g m, %dx%d elements (%d cells of %d discs), %s, sigma3 = %g MPa, %s platens, to %g %% in %d steps "
           "on %d thread%s%s%s\n", sc->width, sc->height, sc->nx, sc->ny, sim.model.n_points, cell.n_discs, cond[sc->condition],
           sc->sigma3 / 1e6, sc->platens ? "rough" : "smooth", 100 * sc->final_strain, sim.n_steps, threads,
           threads == 1 ? "" : "s", ranks_note(&sim), a.resume ? " (resumed)" : "");
    if (sc->weak_points)
        printf("biaxial: weak Gauss points %d at (%.4g, %.4g) m and %d at (%.4g, %.4g) m\n", sim.weak[0],
               sim.model.point_xy[2 * sim.weak[0]], sim.model.point_xy[2 * sim.weak[0] + 1], sim.weak[1],
               sim.model.point_xy[2 * sim.weak[1]], sim.model.point_xy[2 * sim.weak[1] + 1]);
    if (a.resume) printf("biaxial: resuming at step %d of %d\n", sim.step, sim.n_steps);
    fflush(stdout);
    const int first_step = sim.step;
    femdem_status st = femdem_sim_run(&sim, &err);
    if (st) {
        fprintf(stderr, "biaxial: %s\n", err.message);
        /* a run that committed steps keeps them (its files hold them, up to the failing one);
           one that failed in its first step takes back what it wrote */
        if (sim.step > first_step && scene_rank == 0)
            fprintf(stderr, "biaxial: the run failed in step %d: its files in '%s' hold steps 0 to %d\n", sim.step + 1,
                    sc->out_dir, sim.step);
        else if (!a.resume && scene_rank == 0) {
            scene_remove_outputs(sc, sc->out_dir);
            ex_rmdir_made(sc->out_dir, made);
            fprintf(stderr, "biaxial: the run failed: its files in '%s' are removed\n", sc->out_dir);
        }
        femdem_sim_free(&sim);
        return 1;
    }
    int pictures = a.no_plots || scene_rank != 0 ? 0 : scene_plot(&sim, "biaxial");
    const femdem_record *pk = &sim.records[femdem_sim_peak_step(&sim)];
    double peak = pk->sigma1_eff, at = pk->eps1;
    const femdem_record *last = &sim.records[sim.step];
    int n_unconverged = 0, n_path = 0, n_sub = 0, its = 0;
    double back = 0, travel = 0, path_strain = 0;
    for (int k = 1; k <= sim.step; k++) {
        const femdem_record *r = &sim.records[k];
        n_unconverged += !r->converged;
        n_path += r->path_substeps > 0;
        n_sub += r->path_substeps;
        its += r->newton_iters;
        if (r->path_back > back) back = r->path_back;
        travel += r->path_travel;
        if (r->path_substeps) path_strain += r->eps1 - sim.records[k - 1].eps1;
    }
    char tol[96];
    if (sc->condition == FEMDEM_DRY) snprintf(tol, sizeof tol, "force %g", sc->tol_force);
    else snprintf(tol, sizeof tol, "force %g, flow %g", sc->tol_force, sc->tol_flow);
    printf("biaxial: %d of %d steps converged to the tolerances (%s)%s\n", sim.step - n_unconverged, sim.step, tol,
           n_unconverged ? "; the others are marked converged = 0 in global.csv" : "");
    printf("biaxial: %.2f Newton iterations per step; %d steps followed the path through a snap-back (%d sub-steps, the "
           "platen back by up to %.3f %%)\n", sim.step > 0 ? (double)its / sim.step : 0.0, n_path, n_sub, 100 * back);
    if (n_path > 0)
        printf("biaxial: on the path the platen travelled %.1f times those steps' own increments, back and forth\n",
               path_strain > 0 ? travel / path_strain : 0.0);
    printf("biaxial: peak sigma1' = %.2f MPa at eps1 = %.3f %%; final sigma1' = %.2f MPa, mean p = %.3f MPa\n", peak / 1e6,
           100 * at, last->sigma1_eff / 1e6, last->p_mean / 1e6);
    char since[64] = "";
    if (sim.start_step > 0) snprintf(since, sizeof since, " since the resume at step %d", sim.start_step);
    const femdem_record *first = &sim.records[sim.start_step];
    printf("biaxial: %lld DEM cell-steps and %.1f s in DEM%s; %.1f s in total\n", last->dem_steps - first->dem_steps,
           sim.cells.time_dem, since, last->wall_s);
    if (sim.cells.n_ranks > 1)
        printf("biaxial: MPI: %d ranks, %d to %d cells each; %lld gathers of the answers (%.0f bytes each), %.3f s in them "
               "(waiting for the slowest rank included)%s\n", sim.cells.n_ranks, sim.cells.rank_points[1] - sim.cells.rank_points[0],
               sim.cells.rank_points[sim.cells.n_ranks] - sim.cells.rank_points[sim.cells.n_ranks - 1], sim.cells.n_exchanges,
               sim.cells.exchange_bytes, sim.cells.time_exchange, since);
    if (sc->rve.quasi_static)
    {
        const femdem_cells *fc = &sim.cells;
        long long elastic = fc->n_answers - fc->n_failing;
        printf("biaxial: cells: %lld settled answers (%lld DEM steps of settling, %lld answers at settle_max), %lld "
               "reused, %lld relaxed tangents%s\n", last->dem_answers - first->dem_answers,
               last->settle_steps - first->settle_steps, fc->n_capped, last->reused - first->reused,
               last->relaxed_tangents - first->relaxed_tangents, since);
        printf("biaxial: settling per answer: %.0f DEM steps where no bond broke (%lld answers), %.0f where bonds broke "
               "(%lld answers)%s\n", elastic > 0 ? (double)(fc->n_settle_steps - fc->n_failing_settle) / elastic : 0.0,
               elastic, fc->n_failing > 0 ? (double)fc->n_failing_settle / fc->n_failing : 0.0, fc->n_failing,
               sim.start_step > 0 ? " (whole run)" : "");
    }
    static const char *const names[] = { "global.csv", "steps.csv", "history.csv", "checkpoint.bin", "cell.rve",
                                         "command.txt", NULL };
    char list[8192];
    written(list, sizeof list, sc->out_dir, names);
    printf("biaxial: wrote %s", list);
    if (sim.next_snapshot)
        printf(", %d snapshot%s (snap_epsX.vtk, .csv, .quads; X = the strain in %%)", sim.next_snapshot,
               sim.next_snapshot == 1 ? "" : "s");
    printf("%s\n", !a.no_plots && !pictures && ex_have_gnuplot() ? ", the pictures (global.png and the maps)" : "");
    femdem_sim_free(&sim);
    return pictures ? 1 : 0;
}
