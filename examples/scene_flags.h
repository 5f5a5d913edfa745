/* The biaxial scene's flags, shared by the scene examples (biaxial, drained_vs_dry,
   mesh_dependency): every femdem_scene field as a --flag with its unit and default. */
#ifndef FEMDEM_SCENE_FLAGS_H
#define FEMDEM_SCENE_FLAGS_H
#include "examples/example_util.h"

typedef struct args {
    femdem_scene sc;
    const char *mesh, *condition, *platens, *snapshots, *resume, *cell_file, *out, *history, *tangent;
    int particles, threads, no_plots;
    long long seed;
    double thickness;
} args;

/* The scene defaults plus the examples' snapshot strains: 0.35 %, 1 % and 2 %. */
static inline void scene_args_default(args *a)
{
    memset(a, 0, sizeof *a);
    femdem_scene_default(&a->sc);
    a->sc.n_snapshots = 3;
    a->sc.snapshot_strain[0] = 0.0035;
    a->sc.snapshot_strain[1] = 0.01;
    a->sc.snapshot_strain[2] = 0.02;
    a->mesh = "12x20";
    a->condition = "dry";
    a->platens = "smooth";
}

/* Parses argv into a (whose scene holds the defaults); 0 = go on, 1 = help shown, -1 = bad flag. */
static inline int scene_parse(int argc, char **argv, args *a, const char *usage)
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
        { "--large", EX_INT, &sc->cell.n_large, "pre-inserted large discs removed after bonding (-1: particles / 50)", -1, 100000 },
        { "--seed", EX_DOUBLE, &seed, "packing seed", 0, 9e15 },
        { "--thickness", EX_DOUBLE, &sc->cell.thickness, "out-of-plane thickness of the discs (m)", 1e-12, 1e3 },
        { "--strain-per-step", EX_DOUBLE, &sc->rve.strain_per_step, "largest strain per DEM step", 1e-15, 1 },
        { "--min-steps", EX_INT, &sc->rve.min_steps, "least DEM steps per cell evaluation", 1, 100000000 },
        { "--relax-steps", EX_INT, &sc->rve.relax_steps, "extra DEM steps at fixed shape per evaluation", 0, 100000000 },
        { "--damping", EX_DOUBLE, &sc->rve.damping, "local damping of the cells (< 0: the cell's own)", -1, 0.999 },
        { "--tangent", EX_STRING, &a->tangent, "cell tangent: contact | secant | fd", 0, 0 },
        { "--fd-step", EX_DOUBLE, &sc->rve.fd_step, "finite-difference perturbation of dH", 1e-12, 0.009 },
        { "--elastic-shortcut", EX_INT, &sc->rve.elastic_shortcut, "1 = elastic cells answer Newton from their path secant", 0, 1 },
        { "--elastic-strain", EX_DOUBLE, &sc->rve.elastic_strain, "largest dH carried by the tangent before a DEM check", 0, 0.09 },
        { "--elastic-tol", EX_DOUBLE, &sc->rve.elastic_tol, "allowed mismatch of the check (fraction of the stress change)", 1e-12, 1e3 },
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
    int r = ex_parse(argc, argv, opts, (int)(sizeof opts / sizeof opts[0]), usage);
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
    if (a->tangent) {
        if (!strcmp(a->tangent, "contact")) sc->rve.tangent = FEMDEM_TANGENT_CONTACT;
        else if (!strcmp(a->tangent, "secant")) sc->rve.tangent = FEMDEM_TANGENT_SECANT;
        else if (!strcmp(a->tangent, "fd")) sc->rve.tangent = FEMDEM_TANGENT_FD;
        else { fprintf(stderr, "--tangent '%s': contact, secant or fd\n", a->tangent); return -1; }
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
static inline void scene_place_weak_points(femdem_scene *sc)
{
    sc->weak_xy[0] = sc->width / 3;
    sc->weak_xy[1] = sc->height / 2;
    sc->weak_xy[2] = 2 * sc->width / 3;
    sc->weak_xy[3] = sc->height / 2;
}

#endif
