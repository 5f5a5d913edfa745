/* biaxial: the paper's multiscale biaxial test (FEM x DEM, dry, drained or undrained) with
   every scene option as a flag; writes the global response, field snapshots, histories,
   checkpoints and pictures.

   Build:  cc -O2 -std=c11 -ffp-contract=off -fopenmp -I. examples/biaxial.c -llapacke -lm -o build/biaxial
   Run:    build/biaxial --mesh 12x20 --condition undrained --sigma3 40e6 --platens smooth --strain 0.02 --out DIR
           build/biaxial --resume DIR          (continues a killed run with its own flags)
           build/biaxial --help                (every flag, its unit and default)
   Time:   the paper's 12x20 scene to 2 % takes minutes on 2 cores (see README); a 2x4
           mesh with small cells takes seconds.
   Writes: DIR/global.csv (step,eps1,sigma1_eff,sigma3_eff,p_mean,N_g,newton_iters,converged,wall_s;
           compression positive, Pa), DIR/steps.csv (residuals, cuts, time split),
           DIR/history.csv, DIR/snap_epsX.vtk|csv|quads at the snapshot strains,
           DIR/checkpoint.bin, DIR/cell.rve (the prepared packing), DIR/command.txt,
           and with gnuplot DIR/global.png, DIR/map_epsX.png, DIR/flux_epsX.png. */
#define RVE_IMPLEMENTATION
#define UP_FEM_IMPLEMENTATION
#define FEMDEM_IMPLEMENTATION
#include "femdem.h"
#include "examples/example_util.h"
#ifdef _OPENMP
#include <omp.h>
#endif

typedef struct args {
    femdem_scene sc;
    const char *mesh, *condition, *platens, *snapshots, *resume, *cell_file, *out, *history;
    int particles, threads, no_plots;
    long long seed;
    double thickness;
} args;

static int parse_args(int argc, char **argv, args *a)
{
    femdem_scene *sc = &a->sc;
    double seed = (double)sc->cell.seed;
    ex_option opts[] = {
        { "--mesh", EX_STRING, &a->mesh, "elements NXxNY", 0, 0 },
        { "--width", EX_DOUBLE, &sc->width, "specimen width (m)", 1e-6, 1e3 },
        { "--height", EX_DOUBLE, &sc->height, "specimen height (m)", 1e-6, 1e3 },
        { "--condition", EX_STRING, &a->condition, "dry | drained | undrained", 0, 0 },
        { "--sigma3", EX_DOUBLE, &sc->sigma3, "confining pressure (Pa, compression positive)", 0, 1e10 },
        { "--platens", EX_STRING, &a->platens, "smooth | rough", 0, 0 },
        { "--strain", EX_DOUBLE, &sc->final_strain, "final axial strain", 1e-9, 0.49 },
        { "--rate", EX_DOUBLE, &sc->strain_rate, "axial strain rate (1/s)", 1e-15, 1e6 },
        { "--dt", EX_DOUBLE, &sc->dt, "time step (s)", 1e-12, 1e12 },
        { "--weak", EX_INT, &sc->weak_points, "1 = two weak Gauss points, 0 = homogeneous", 0, 1 },
        { "--weak-factor", EX_DOUBLE, &sc->weak_factor, "cohesion factor of the weak points", 0, 100 },
        { "--Kf", EX_DOUBLE, &sc->fluid_bulk_modulus, "fluid bulk modulus (Pa)", 1e-3, 1e30 },
        { "--viscosity", EX_DOUBLE, &sc->fluid_viscosity, "fluid viscosity (Pa s)", 1e-12, 1e12 },
        { "--grain-diameter", EX_DOUBLE, &sc->grain_diameter, "Kozeny-Carman grain diameter (m)", 1e-12, 1 },
        { "--tortuosity", EX_DOUBLE, &sc->tortuosity, "Kozeny-Carman tortuosity", 1e-6, 1e6 },
        { "--cell", EX_STRING, &a->cell_file, "prepared cell file (from a previous DIR/cell.rve) instead of preparing", 0, 0 },
        { "--particles", EX_INT, &sc->cell.n_particles, "discs inserted when preparing the packing", 2, 1000000 },
        { "--large", EX_INT, &sc->cell.n_large, "pre-inserted large discs removed after bonding", 0, 100000 },
        { "--seed", EX_DOUBLE, &seed, "packing seed", 0, 9e15 },
        { "--thickness", EX_DOUBLE, &sc->cell.thickness, "out-of-plane thickness of the discs (m)", 1e-12, 1e3 },
        { "--strain-per-step", EX_DOUBLE, &sc->rve.strain_per_step, "largest strain per DEM step", 1e-15, 1 },
        { "--min-steps", EX_INT, &sc->rve.min_steps, "least DEM steps per cell evaluation", 1, 100000000 },
        { "--relax-steps", EX_INT, &sc->rve.relax_steps, "extra DEM steps at fixed shape per evaluation", 0, 100000000 },
        { "--damping", EX_DOUBLE, &sc->rve.damping, "local damping of the cells (< 0: the cell's own)", -1, 0.999 },
        { "--tol", EX_DOUBLE, &sc->tol_force, "relative force residual tolerance", 1e-16, 1 },
        { "--tol-flow", EX_DOUBLE, &sc->tol_flow, "relative flow residual tolerance", 1e-16, 1 },
        { "--max-iters", EX_INT, &sc->max_iterations, "Newton iterations per try", 1, 10000 },
        { "--max-cuts", EX_INT, &sc->max_cuts, "step halvings before giving up", 0, 30 },
        { "--accept-unconverged", EX_INT, &sc->accept_unconverged, "1 = keep going past an unconverged step (recorded), 0 = stop", 0, 1 },
        { "--snapshots", EX_STRING, &a->snapshots, "comma-separated axial strains of the field snapshots", 0, 0 },
        { "--history", EX_STRING, &a->history, "comma-separated Gauss points for history.csv (-1 = a weak point)", 0, 0 },
        { "--checkpoint-every", EX_INT, &sc->checkpoint_every, "steps between checkpoints (0 = none)", 0, 100000000 },
        { "--out", EX_STRING, &a->out, "output folder", 0, 0 },
        { "--resume", EX_STRING, &a->resume, "continue the run in this folder", 0, 0 },
        { "--threads", EX_INT, &a->threads, "OpenMP threads (0 = default)", 0, 4096 },
        { "--no-plots", EX_FLAG, &a->no_plots, "skip the gnuplot pictures", 0, 0 },
        { "--quiet", EX_FLAG, &sc->quiet, "no progress line", 0, 0 },
    };
    int r = ex_parse(argc, argv, opts, (int)(sizeof opts / sizeof opts[0]),
                     "usage: biaxial [options]  (multiscale FEMxDEM biaxial test; SI units)");
    if (r) return r;
    sc->cell.seed = (uint64_t)seed;
    if (a->mesh) {
        int nx, ny;
        char extra;
        if (sscanf(a->mesh, "%dx%d%c", &nx, &ny, &extra) != 2 || nx < 1 || ny < 1 || nx > 1000 || ny > 1000) {
            fprintf(stderr, "--mesh '%s': expected NXxNY, e.g. 12x20\n", a->mesh);
            return -1;
        }
        sc->nx = nx;
        sc->ny = ny;
    }
    if (a->condition) {
        if (!strcmp(a->condition, "dry")) sc->condition = FEMDEM_DRY;
        else if (!strcmp(a->condition, "drained")) sc->condition = FEMDEM_DRAINED;
        else if (!strcmp(a->condition, "undrained")) sc->condition = FEMDEM_UNDRAINED;
        else { fprintf(stderr, "--condition '%s': dry, drained or undrained\n", a->condition); return -1; }
    }
    if (a->platens) {
        if (!strcmp(a->platens, "smooth")) sc->platens = FEMDEM_SMOOTH;
        else if (!strcmp(a->platens, "rough")) sc->platens = FEMDEM_ROUGH;
        else { fprintf(stderr, "--platens '%s': smooth or rough\n", a->platens); return -1; }
    }
    if (a->snapshots) {
        sc->n_snapshots = 0;
        const char *s = a->snapshots;
        while (*s) {
            char *end;
            double v = strtod(s, &end);
            if (end == s || !isfinite(v) || v < 0 || sc->n_snapshots >= FEMDEM_MAX_SNAPSHOTS || (*end && *end != ',')) {
                fprintf(stderr, "--snapshots '%s': comma-separated strains, at most %d\n", a->snapshots, FEMDEM_MAX_SNAPSHOTS);
                return -1;
            }
            sc->snapshot_strain[sc->n_snapshots++] = v;
            s = *end ? end + 1 : end;
        }
    }
    if (a->history) {
        sc->n_history = 0;
        const char *s = a->history;
        while (*s) {
            char *end;
            long v = strtol(s, &end, 10);
            if (end == s || v < -1 || v > 4000000 || sc->n_history >= FEMDEM_MAX_HISTORY || (*end && *end != ',')) {
                fprintf(stderr, "--history '%s': comma-separated Gauss points, at most %d\n", a->history, FEMDEM_MAX_HISTORY);
                return -1;
            }
            sc->history_points[sc->n_history++] = (int)v;
            s = *end ? end + 1 : end;
        }
    }
    return 0;
}

/* the weak points follow the specimen size: (W/3, H/2) and (2W/3, H/2) */
static void place_weak_points(femdem_scene *sc)
{
    sc->weak_xy[0] = sc->width / 3;
    sc->weak_xy[1] = sc->height / 2;
    sc->weak_xy[2] = 2 * sc->width / 3;
    sc->weak_xy[3] = sc->height / 2;
}

int main(int argc, char **argv)
{
    args a;
    memset(&a, 0, sizeof a);
    femdem_scene_default(&a.sc);
    a.sc.n_snapshots = 3;
    a.sc.snapshot_strain[0] = 0.0035;
    a.sc.snapshot_strain[1] = 0.01;
    a.sc.snapshot_strain[2] = 0.02;
    int r = parse_args(argc, argv, &a);
    if (r) return r > 0 ? 0 : 2;
    char saved[8192];
    if (a.resume) {
        /* the flags of the run that is continued, read back from its folder */
        char path[4200];
        snprintf(path, sizeof path, "%s/command.txt", a.resume);
        FILE *f = fopen(path, "r");
        if (!f) { fprintf(stderr, "biaxial: --resume: cannot read '%s'\n", path); return 1; }
        size_t n = fread(saved, 1, sizeof saved - 1, f);
        fclose(f);
        saved[n] = 0;
        char *av[256];
        int ac = 0;
        av[ac++] = argv[0];
        for (char *t = strtok(saved, "\n"); t && ac < 255; t = strtok(NULL, "\n")) av[ac++] = t;
        const char *resume_dir = a.resume;
        int threads = a.threads, quiet = a.sc.quiet;
        memset(&a, 0, sizeof a);
        femdem_scene_default(&a.sc);
        a.sc.n_snapshots = 3;
        a.sc.snapshot_strain[0] = 0.0035;
        a.sc.snapshot_strain[1] = 0.01;
        a.sc.snapshot_strain[2] = 0.02;
        if (parse_args(ac, av, &a)) { fprintf(stderr, "biaxial: bad flags in '%s'\n", path); return 1; }
        a.resume = resume_dir;
        a.out = resume_dir;
        if (threads) a.threads = threads;
        if (quiet) a.sc.quiet = 1;
    }
#ifdef _OPENMP
    if (a.threads > 0) omp_set_num_threads(a.threads);
#endif
    femdem_scene *sc = &a.sc;
    place_weak_points(sc);
    sc->plots = !a.no_plots;
    sc->cell_file = a.cell_file;
    sc->out_dir = a.out ? a.out : "out/biaxial";
    if (ex_mkdir_p(sc->out_dir)) { fprintf(stderr, "biaxial: cannot create '%s'\n", sc->out_dir); return 1; }
    if (!a.resume) {
        char path[4200];
        snprintf(path, sizeof path, "%s/command.txt", sc->out_dir);
        FILE *f = fopen(path, "w");
        if (f) {
            for (int i = 1; i < argc; i++) {
                if (!strcmp(argv[i], "--threads") || !strcmp(argv[i], "--out")) { i++; continue; }
                if (!strcmp(argv[i], "--quiet")) continue;
                fprintf(f, "%s\n", argv[i]);
            }
            fclose(f);
        }
    }
    char ckpt[4200];
    snprintf(ckpt, sizeof ckpt, "%s/checkpoint.bin", sc->out_dir);
    femdem_sim sim;
    femdem_error err;
    if (femdem_sim_init(&sim, sc, a.resume ? ckpt : NULL, &err)) {
        fprintf(stderr, "biaxial: %s\n", err.message);
        return 1;
    }
    static const char *cond[3] = { "dry", "drained", "undrained" };
    printf("biaxial: %gx%g m, %dx%d elements (%d cells of %d discs), %s, sigma3 = %g MPa, %s platens, to %g %% in %d steps%s\n",
           sc->width, sc->height, sc->nx, sc->ny, sim.model.n_points, sim.cells.committed[0]->s.n, cond[sc->condition],
           sc->sigma3 / 1e6, sc->platens ? "rough" : "smooth", 100 * sc->final_strain, sim.n_steps,
           a.resume ? " (resumed)" : "");
    if (sc->weak_points)
        printf("biaxial: weak Gauss points %d at (%.4g, %.4g) m and %d at (%.4g, %.4g) m\n", sim.weak[0],
               sim.model.point_xy[2 * sim.weak[0]], sim.model.point_xy[2 * sim.weak[0] + 1], sim.weak[1],
               sim.model.point_xy[2 * sim.weak[1]], sim.model.point_xy[2 * sim.weak[1] + 1]);
    if (a.resume) printf("biaxial: resuming at step %d of %d\n", sim.step, sim.n_steps);
    fflush(stdout);
    femdem_status st = femdem_sim_run(&sim, &err);
    if (st) {
        fprintf(stderr, "biaxial: %s\n", err.message);
        femdem_sim_write_global(&sim, NULL);
        femdem_sim_free(&sim);
        return 1;
    }
    double peak = 0, at = 0;
    for (int k = 0; k <= sim.step; k++)
        if (sim.records[k].sigma1_eff > peak) { peak = sim.records[k].sigma1_eff; at = sim.records[k].eps1; }
    const femdem_record *last = &sim.records[sim.step];
    int n_unconverged = 0;
    for (int k = 1; k <= sim.step; k++) n_unconverged += !sim.records[k].converged;
    printf("biaxial: %d of %d steps converged to the tolerance (%g); the others are marked converged = 0 in global.csv\n",
           sim.step - n_unconverged, sim.step, sc->tol_force);
    printf("biaxial: peak sigma1' = %.2f MPa at eps1 = %.3f %%; final sigma1' = %.2f MPa, mean p = %.3f MPa\n", peak / 1e6,
           100 * at, last->sigma1_eff / 1e6, last->p_mean / 1e6);
    printf("biaxial: %lld DEM cell-steps, %.1f s in DEM, %.1f s in total\n", sim.cells.total_dem_steps, sim.cells.time_dem,
           last->wall_s);
    printf("biaxial: wrote %s/global.csv, steps.csv, history.csv, snapshots, checkpoint.bin%s\n", sc->out_dir,
           sc->plots && ex_have_gnuplot() ? ", global.png and the maps" : "");
    femdem_sim_free(&sim);
    return 0;
}
