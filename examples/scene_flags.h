/* The biaxial scene's flags and pictures, shared by the scene examples (biaxial,
   drained_vs_dry, mesh_dependency): every femdem_scene field as a --flag with its unit and
   default, a program's own flags beside them, --resume from a run's command.txt, the
   progress log, the files a failed run takes back, and the gnuplot pictures of a finished
   scene. */
#ifndef FEMDEM_SCENE_FLAGS_H
#define FEMDEM_SCENE_FLAGS_H
#include "examples/example_util.h"
#ifdef _OPENMP
#include <omp.h>
#endif

/* The MPI build (make mpi, -DFEMDEM_MPI): every rank runs the program with the same flags;
   the library splits the cells and keeps the ranks in step, rank 0 alone prints, makes
   folders and writes files (the others' stdout and stderr go to /dev/null). The program's
   main becomes scene_main, called between MPI_Init and MPI_Finalize; its exit code is the
   largest of the ranks'. scene_agree(bad) makes a decision that only rank 0 took (a
   folder it could not make) every rank's, so that none is left waiting. */
#ifdef FEMDEM_MPI
#include <mpi.h>
static int scene_rank = 0;
int scene_main(int argc, char **argv);
int main(int argc, char **argv)
{
    int provided = 0;
    if (MPI_Init_thread(&argc, &argv, MPI_THREAD_FUNNELED, &provided) != MPI_SUCCESS) {
        fprintf(stderr, "MPI_Init_thread failed\n");
        return 1;
    }
    MPI_Comm_rank(MPI_COMM_WORLD, &scene_rank);
    if (scene_rank != 0 && (!freopen("/dev/null", "w", stdout) || !freopen("/dev/null", "w", stderr))) return 1;
    int r = scene_main(argc, argv), worst = r;
    MPI_Allreduce(&r, &worst, 1, MPI_INT, MPI_MAX, MPI_COMM_WORLD);
    MPI_Finalize();
    return worst;
}
#define main scene_main
static inline int scene_agree(int bad)
{
    int any = bad;
    MPI_Allreduce(&bad, &any, 1, MPI_INT, MPI_MAX, MPI_COMM_WORLD);
    return any;
}
#else
#define scene_rank 0
static inline int scene_agree(int bad) { return bad; }
#endif

#define SCENE_MAX_ARGS 256

typedef struct args {
    femdem_scene sc;
    const char *mesh, *condition, *platens, *snapshots, *resume, *cell_file, *out, *history, *tangent;
    const char *rule, *relaxation;
    int threads, no_plots, quiet;
    int weak, shortcut, accept, quasi_static, warm_start, predict; /* the scene's bool fields, parsed as 0 or 1 */
    /* the flags in effect: the command line's, or after --resume those of DIR/command.txt */
    int argc;
    char **argv;
    const char *given[SCENE_MAX_ARGS]; /* the flags given on the command line */
    int n_given;
    char saved[8192];                  /* DIR/command.txt of --resume, and its argv */
    char *saved_argv[SCENE_MAX_ARGS];
} args;

/* A program on the scene's flags: its usage line, flags of its own (their values set by
   the parse; kept in command.txt), its default output folder, the scene flags it does not use (left out of the table
   and of --help, so refused as unknown; NULL-terminated, or NULL), and its own defaults,
   set before the flags are read (or NULL). */
typedef struct scene_program {
    const char *name, *usage, *out; /* out: the default output folder */
    const ex_option *extra;
    int n_extra;
    const char *const *unused;
    void (*defaults)(args *a);
} scene_program;

/* --threads (0: OpenMP's default); the number of threads the runs will use. */
static inline int scene_threads(int threads)
{
#ifdef _OPENMP
    if (threads > 0) omp_set_num_threads(threads);
    return omp_get_max_threads();
#else
    (void)threads;
    return 1;
#endif
}

/* The scene defaults, with the examples' snapshot strains (0.35 %, 1 % and 2 %) and
   every list flag's default as its text, so that --help shows it. */
static inline void scene__defaults(args *a)
{
    femdem_scene_default(&a->sc);
    a->mesh = "12x20";
    a->condition = "dry";
    a->platens = "smooth";
    a->snapshots = "0.0035,0.01,0.02";
    a->history = "-1,-1";
    a->rule = "quasi-static";
}

static inline const char *scene__tangent_name(femdem_tangent t)
{
    return t == FEMDEM_TANGENT_RELAXED ? "relaxed" : t == FEMDEM_TANGENT_FD ? "fd" : t == FEMDEM_TANGENT_SECANT ? "secant"
                                                                                                                  : "contact";
}

static inline const char *scene__relaxation_name(upfem_relaxation r)
{
    return r == UPFEM_RELAX_AITKEN ? "aitken" : r == UPFEM_RELAX_ANDERSON ? "anderson" : "none";
}

/* --rule, read before the other flags so that they override it and --help shows its
   values: quasi-static (the library's defaults) or reference (femdem_scene_reference_rule). */
static inline int scene__rule(int argc, char **argv, args *a)
{
    for (int i = 1; i + 1 < argc; i++)
        if (!strcmp(argv[i], "--rule")) a->rule = argv[i + 1];
    if (!strcmp(a->rule, "reference")) femdem_scene_reference_rule(&a->sc);
    else if (strcmp(a->rule, "quasi-static")) {
        fprintf(stderr, "--rule '%s': quasi-static or reference\n", a->rule);
        return -1;
    }
    a->tangent = scene__tangent_name(a->sc.rve.tangent);
    a->relaxation = scene__relaxation_name(a->sc.relaxation);
    return 0;
}

static inline int scene__list_double(const char *flag, const char *text, double *v, int *n, int cap)
{
    *n = 0;
    for (const char *s = text; *s;) {
        char *end;
        double x = strtod(s, &end);
        if (end == s || !isfinite(x) || x < 0 || *n >= cap || (*end && *end != ',')) {
            fprintf(stderr, "%s '%s': comma-separated strains, at most %d\n", flag, text, cap);
            return -1;
        }
        v[(*n)++] = x;
        s = *end ? end + 1 : end;
    }
    return 0;
}

/* Parses argv into a, from the scene's and the program's defaults; 0 = go on, 1 = help
   shown, -1 = bad flag (message on stderr). */
static inline int scene_parse(int argc, char **argv, args *a, const scene_program *prog)
{
    memset(a, 0, offsetof(args, saved));
    scene__defaults(a);
    a->out = prog->out;
    if (prog->defaults) prog->defaults(a);
    if (scene__rule(argc, argv, a)) return -1;
    femdem_scene *sc = &a->sc;
    double seed = (double)sc->cell.seed;
    a->weak = sc->weak_points;
    a->shortcut = sc->rve.elastic_shortcut;
    a->accept = sc->accept_unconverged;
    a->quasi_static = sc->rve.quasi_static;
    a->warm_start = sc->rve.warm_start;
    a->predict = sc->rve.predict;
    const ex_option all[] = {
        { "--mesh", EX_STRING, &a->mesh, "elements NXxNY", 0, 0 },
        { "--width", EX_DOUBLE, &sc->width, "specimen width (m)", 1e-6, 1e3 },
        { "--height", EX_DOUBLE, &sc->height, "specimen height (m)", 1e-6, 1e3 },
        { "--condition", EX_STRING, &a->condition, "dry | drained | undrained", 0, 0 },
        { "--sigma3", EX_DOUBLE, &sc->sigma3, "confining pressure (Pa, compression positive)", 0, 1e10 },
        { "--platens", EX_STRING, &a->platens, "smooth | rough", 0, 0 },
        { "--strain", EX_DOUBLE, &sc->final_strain, "final axial strain", 1e-9, 0.49 },
        { "--rate", EX_DOUBLE, &sc->strain_rate, "axial strain rate (1/s)", 1e-15, 1e6 },
        { "--dt", EX_DOUBLE, &sc->dt, "time step (s)", 1e-12, 1e12 },
        { "--weak", EX_INT, &a->weak, "1 = two weak Gauss points, 0 = homogeneous", 0, 1 },
        { "--weak-factor", EX_DOUBLE, &sc->weak_factor, "cohesion factor of the weak points", 0, 100 },
        { "--Kf", EX_DOUBLE, &sc->fluid_bulk_modulus, "fluid bulk modulus (Pa)", 1e-3, 1e30 },
        { "--viscosity", EX_DOUBLE, &sc->fluid_viscosity, "fluid viscosity (Pa s)", 1e-12, 1e12 },
        { "--grain-diameter", EX_DOUBLE, &sc->grain_diameter, "Kozeny-Carman grain diameter (m)", 1e-12, 1 },
        { "--tortuosity", EX_DOUBLE, &sc->tortuosity, "Kozeny-Carman tortuosity", 1e-6, 1e6 },
        { "--cell", EX_STRING, &a->cell_file,
          "prepared cell image instead of preparing one: an .rve file (a scene's DIR/cell.rve, rve_ucs --save; "
          "a data/*.txt cell becomes one with rve_ucs --import FILE --save CELL.rve); one that carries another "
          "stress than --sigma3 is re-confined to it first (the log says from what)", 0, 0 },
        { "--particles", EX_INT, &sc->cell.n_particles, "discs inserted when preparing the packing", 2, 1000000 },
        { "--large", EX_INT, &sc->cell.n_large, "pre-inserted large discs removed after bonding (default -1: particles / 50)", -1, 100000 },
        { "--seed", EX_DOUBLE, &seed, "packing seed", 0, 9e15 },
        { "--thickness", EX_DOUBLE, &sc->cell.thickness, "out-of-plane thickness of the discs (m)", 1e-12, 1e3 },
        { "--rule", EX_STRING, &a->rule, "the cells' and Newton's settings: quasi-static (cells answer at rest, relaxed "
                                         "tangent) | reference (the reference implementation's: dynamic cells, 1e-5 per DEM "
                                         "step, contact tangent, 10 iterations, Aitken); the flags below override it", 0, 0 },
        { "--quasi-static", EX_INT, &a->quasi_static, "1 = cells settle to rest after each increment", 0, 1 },
        { "--settle-window", EX_INT, &sc->rve.settle_window, "DEM steps per rest check", 1, 100000000 },
        { "--settle-tol", EX_DOUBLE, &sc->rve.settle_tol, "rest: stress moved by at most this fraction of the stress scale over a window", 1e-12, 0.999 },
        { "--settle-max", EX_INT, &sc->rve.settle_max, "DEM steps of settling before a point counts as still settling", 1, 100000000 },
        { "--reuse-strain", EX_DOUBLE, &sc->rve.reuse_strain, "a trial whose increment moved less reuses the last answer", 0, 0.009 },
        { "--settle-loose", EX_DOUBLE, &sc->rve.settle_loose, "inexact Newton: while the force residual r is large, cells settle only to settle-loose x r (0 = always settle-tol)", 0, 1 },
        { "--warm-start", EX_INT, &a->warm_start, "1 = a later Newton trial goes on from the previous trial's cell, 0 = from the committed one", 0, 1 },
        { "--packing-tol", EX_DOUBLE, &sc->rve.packing_tol, "the packing's rest, once before the run: stress moved by at most this fraction of the stress scale over a window", 1e-12, 0.999 },
        { "--predict", EX_INT, &a->predict, "1 = an increment carries the discs' predicted fluctuation (settles in fewer steps), 0 = affine only", 0, 1 },
        { "--tangent-refresh", EX_INT, &sc->rve.tangent_refresh, "new relaxed tangent after this many more broken bonds", 1, 100000000 },
        { "--strain-per-step", EX_DOUBLE, &sc->rve.strain_per_step, "largest strain per DEM step", 1e-15, 1 },
        { "--min-steps", EX_INT, &sc->rve.min_steps, "least DEM steps per cell evaluation", 1, 100000000 },
        { "--relax-steps", EX_INT, &sc->rve.relax_steps, "extra DEM steps at fixed shape per evaluation", 0, 100000000 },
        { "--damping", EX_DOUBLE, &sc->rve.damping, "local damping of the cells (default -1: the cell's own)", -1, 0.999 },
        { "--tangent", EX_STRING, &a->tangent, "cell tangent: relaxed | contact | secant | fd", 0, 0 },
        { "--fd-step", EX_DOUBLE, &sc->rve.fd_step, "finite-difference perturbation of dH", 1e-12, 0.009 },
        { "--elastic-shortcut", EX_INT, &a->shortcut, "1 = elastic cells answer Newton from their path secant", 0, 1 },
        { "--elastic-strain", EX_DOUBLE, &sc->rve.elastic_strain, "largest dH carried by the tangent before a DEM check", 0, 0.09 },
        { "--elastic-tol", EX_DOUBLE, &sc->rve.elastic_tol, "allowed mismatch of the check (fraction of the stress change)", 1e-12, 1e3 },
        { "--tol", EX_DOUBLE, &sc->tol_force, "relative force residual tolerance", 1e-16, 1 },
        { "--tol-flow", EX_DOUBLE, &sc->tol_flow, "relative flow residual tolerance", 1e-16, 1 },
        { "--max-iters", EX_INT, &sc->max_iterations, "Newton iterations per try", 1, 10000 },
        { "--relaxation", EX_STRING, &a->relaxation, "Newton corrections: none | aitken | anderson", 0, 0 },
        { "--max-cuts", EX_INT, &sc->max_cuts, "step halvings before giving up", 0, 30 },
        { "--path-after", EX_INT, &sc->path_after,
          "iterations before an unconverged load step follows the path through its snap-back (0 = never)", 0, 10000 },
        { "--path-arc", EX_DOUBLE, &sc->path_arc, "the path's first sub-step, fraction of the rest of the step", 1e-6, 1 },
        { "--path-jump", EX_DOUBLE, &sc->path_jump, "a path sub-step whose platen moves more than this many times its tangent's share is cut as a jump (0 = never)", 0, 1e6 },
        { "--line-search", EX_INT, &sc->line_search, "halvings of a correction after which the force residual grew, each from the last iterate's cells (0 = never)", 0, 30 },
        { "--path-hopeless", EX_INT, &sc->path_hopeless, "iterations after which a path sub-step whose force residual never came within 10 times the tolerance is cut (0 = never)", 0, 10000 },
        { "--path-stall", EX_INT, &sc->path_stall, "iterations without the force residual halving before a path sub-step is cut (0 = never)", 0, 10000 },
        { "--path-max", EX_INT, &sc->path_max_substeps, "path sub-steps per load step before giving up", 1, 100000 },
        { "--path-easy", EX_INT, &sc->path_easy, "a path sub-step of at most this many iterations grows the next one's arc by path-grow", 0, 10000 },
        { "--path-grow", EX_DOUBLE, &sc->path_grow, "growth of the path's arc after an easy sub-step", 1, 100 },
        { "--path-hard", EX_INT, &sc->path_hard, "a path sub-step of more than this many iterations shrinks the next one's arc by path-shrink", 0, 10000 },
        { "--path-shrink", EX_DOUBLE, &sc->path_shrink, "shrinking of the path's arc after a hard sub-step", 1e-6, 1 },
        { "--accept-unconverged", EX_INT, &a->accept, "1 = keep going past an unconverged step (recorded), 0 = stop", 0, 1 },
        { "--accept-within", EX_DOUBLE, &sc->accept_within,
          "an unconverged step is kept only within this factor of the tolerances, else the run stops (0 = any)", 0, 1e12 },
        { "--snapshots", EX_STRING, &a->snapshots, "comma-separated axial strains of the field snapshots", 0, 0 },
        { "--history", EX_STRING, &a->history, "comma-separated Gauss points for history.csv (-1 = a weak point)", 0, 0 },
        { "--checkpoint-every", EX_INT, &sc->checkpoint_every, "steps between checkpoints, besides the one at step 0 (0 = none)", 0, 100000000 },
        { "--out", EX_STRING, &a->out, "output folder", 0, 0 },
        { "--resume", EX_STRING, &a->resume, "continue the run in this folder with its own flags (its command.txt); "
                                             "only --threads, --quiet and --no-plots may be given with it", 0, 0 },
        { "--threads", EX_INT, &a->threads, "OpenMP threads (0 = default)", 0, 4096 },
        { "--no-plots", EX_FLAG, &a->no_plots, "skip the gnuplot pictures", 0, 0 },
        { "--quiet", EX_FLAG, &a->quiet, "no progress line", 0, 0 },
        { "--progress", EX_DOUBLE, &sc->progress_every, "seconds between the progress lines of a long phase (preparing or "
                                                        "re-confining the packing, the Newton iterations of a long step) (default 5)", 1e-6, 1e6 },
    };
    enum { N_ALL = sizeof all / sizeof all[0], CAP = N_ALL + 8 };
    ex_option opts[CAP];
    int n = 0;
    for (int i = 0; i < N_ALL; i++) {
        int used = 1;
        for (const char *const *u = prog->unused; u && *u; u++) used &= strcmp(*u, all[i].name) != 0;
        if (used) opts[n++] = all[i];
    }
    for (int i = 0; i < prog->n_extra && n < CAP; i++) opts[n++] = prog->extra[i];
    int seen[CAP];
    int r = ex_parse_seen(argc, argv, opts, n, prog->usage, seen);
    if (r) return r;
    a->argc = argc;
    a->argv = argv;
    for (int i = 0; i < n && a->n_given < SCENE_MAX_ARGS; i++)
        if (seen[i]) a->given[a->n_given++] = opts[i].name;
    sc->cell.seed = (uint64_t)seed;
    sc->weak_points = a->weak;
    sc->rve.elastic_shortcut = a->shortcut;
    sc->accept_unconverged = a->accept;
    sc->rve.quasi_static = a->quasi_static;
    sc->rve.warm_start = a->warm_start;
    sc->rve.predict = a->predict;
    sc->log = a->quiet ? NULL : ex_log_stderr;
    int nx, ny;
    char extra;
    if (sscanf(a->mesh, "%dx%d%c", &nx, &ny, &extra) != 2 || nx < 1 || ny < 1 || nx > 1000 || ny > 1000) {
        fprintf(stderr, "--mesh '%s': expected NXxNY, e.g. 12x20\n", a->mesh);
        return -1;
    }
    sc->nx = nx;
    sc->ny = ny;
    if (!strcmp(a->condition, "dry")) sc->condition = FEMDEM_DRY;
    else if (!strcmp(a->condition, "drained")) sc->condition = FEMDEM_DRAINED;
    else if (!strcmp(a->condition, "undrained")) sc->condition = FEMDEM_UNDRAINED;
    else { fprintf(stderr, "--condition '%s': dry, drained or undrained\n", a->condition); return -1; }
    if (!strcmp(a->platens, "smooth")) sc->platens = FEMDEM_SMOOTH;
    else if (!strcmp(a->platens, "rough")) sc->platens = FEMDEM_ROUGH;
    else { fprintf(stderr, "--platens '%s': smooth or rough\n", a->platens); return -1; }
    if (!strcmp(a->tangent, "contact")) sc->rve.tangent = FEMDEM_TANGENT_CONTACT;
    else if (!strcmp(a->tangent, "secant")) sc->rve.tangent = FEMDEM_TANGENT_SECANT;
    else if (!strcmp(a->tangent, "fd")) sc->rve.tangent = FEMDEM_TANGENT_FD;
    else if (!strcmp(a->tangent, "relaxed")) sc->rve.tangent = FEMDEM_TANGENT_RELAXED;
    else { fprintf(stderr, "--tangent '%s': relaxed, contact, secant or fd\n", a->tangent); return -1; }
    if (!strcmp(a->relaxation, "none")) sc->relaxation = UPFEM_RELAX_NONE;
    else if (!strcmp(a->relaxation, "aitken")) sc->relaxation = UPFEM_RELAX_AITKEN;
    else if (!strcmp(a->relaxation, "anderson")) sc->relaxation = UPFEM_RELAX_ANDERSON;
    else { fprintf(stderr, "--relaxation '%s': none, aitken or anderson\n", a->relaxation); return -1; }
    if (scene__list_double("--snapshots", a->snapshots, sc->snapshot_strain, &sc->n_snapshots, FEMDEM_MAX_SNAPSHOTS)) return -1;
    sc->n_history = 0;
    for (const char *s = a->history; *s;) {
        char *end;
        long v = strtol(s, &end, 10);
        if (end == s || v < -1 || v > 4000000 || sc->n_history >= FEMDEM_MAX_HISTORY || (*end && *end != ',')) {
            fprintf(stderr, "--history '%s': comma-separated Gauss points, at most %d\n", a->history, FEMDEM_MAX_HISTORY);
            return -1;
        }
        sc->history_points[sc->n_history++] = (int)v;
        s = *end ? end + 1 : end;
    }
    return 0;
}

/* The flags a run keeps in command.txt: all but those of this process only (--out,
   --threads, --resume, --quiet) and the value-taking flags in drop. */
static inline int scene__kept(const char *flag, const char *const *drop, int *skip_value)
{
    static const char *const with_value[] = { "--out", "--threads", "--resume", NULL };
    static const char *const alone[] = { "--quiet", NULL };
    *skip_value = 0;
    for (const char *const *d = alone; *d; d++)
        if (!strcmp(flag, *d)) return 0;
    for (int pass = 0; pass < 2; pass++)
        for (const char *const *d = pass ? drop : with_value; d && *d; d++)
            if (!strcmp(flag, *d)) { *skip_value = 1; return 0; }
    return 1;
}

/* Writes dir/command.txt, one argument a line: the lines of pre, the flags in effect (a)
   less those of scene__kept, then the lines of post (pre and post: "" or lines ending in
   '\n'; a later flag overrides an earlier one). 0, or -1 with a message. */
static inline int scene_write_command(const char *prog, const char *dir, const args *a, const char *const *drop,
                                      const char *pre, const char *post)
{
    char path[4200];
    snprintf(path, sizeof path, "%s/command.txt", dir);
    ex_output o;
    FILE *f = ex_output_open(&o, path, prog);
    if (!f) return -1;
    fputs(pre, f);
    for (int i = 1; i < a->argc; i++) {
        int skip;
        if (!scene__kept(a->argv[i], drop, &skip)) { i += skip; continue; }
        fprintf(f, "%s\n", a->argv[i]);
    }
    fputs(post, f);
    return ex_output_commit(&o, prog);
}

/* --resume DIR: the flags of the run in DIR (DIR/command.txt) parsed into a in place of
   the command line's, which may add only --threads, --quiet and --no-plots (the run's own
   --no-plots stays); out becomes DIR. 0, 1 (a file problem) or 2 (a flag problem), with a message on stderr. */
static inline int scene_resume(args *a, const scene_program *prog)
{
    static const char *const allowed[] = { "--resume", "--threads", "--quiet", "--no-plots", NULL };
    char refused[1024] = "";
    size_t k = 0;
    for (int i = 0; i < a->n_given; i++) {
        int ok = 0;
        for (const char *const *p = allowed; *p; p++) ok |= !strcmp(*p, a->given[i]);
        if (!ok && k < sizeof refused)
            k += (size_t)snprintf(refused + k, sizeof refused - k, "%s%s", k ? ", " : "", a->given[i]);
    }
    if (k) {
        fprintf(stderr, "%s: --resume continues the run with the flags it was started with (its command.txt): %s cannot "
                        "be given with it, only --threads, --quiet and --no-plots\n", prog->name, refused);
        return 2;
    }
    char path[4200];
    snprintf(path, sizeof path, "%s/command.txt", a->resume);
    FILE *f = fopen(path, "r");
    if (!f) {
        fprintf(stderr, "%s: --resume: cannot read '%s': not the folder of a %s run, or one stopped before it began "
                        "(while preparing its packing): start it again\n", prog->name, path, prog->name);
        return 1;
    }
    size_t n = fread(a->saved, 1, sizeof a->saved - 1, f);
    int long_file = !feof(f) && fgetc(f) != EOF;
    fclose(f);
    if (long_file) { fprintf(stderr, "%s: --resume: '%s' is too long\n", prog->name, path); return 1; }
    a->saved[n] = 0;
    const char *dir = a->resume;
    int threads = a->threads, quiet = a->quiet, no_plots = a->no_plots;
    int ac = 0;
    a->saved_argv[ac++] = a->argv[0];
    for (char *t = strtok(a->saved, "\n"); t && ac < SCENE_MAX_ARGS - 1; t = strtok(NULL, "\n")) a->saved_argv[ac++] = t;
    a->saved_argv[ac] = NULL;
    /* parsed in place: scene_parse leaves saved and saved_argv as they are */
    if (scene_parse(ac, a->saved_argv, a, prog)) { fprintf(stderr, "%s: --resume: bad flags in '%s'\n", prog->name, path); return 1; }
    a->resume = dir;
    a->out = dir;
    a->threads = threads;
    a->quiet = quiet;
    a->no_plots |= no_plots;
    a->sc.log = quiet ? NULL : ex_log_stderr;
    return 0;
}

/* Refuses, before any work, an output folder whose pictures gnuplot could not be given
   (when they are to be drawn). 0, or 2 with a message. */
static inline int scene_check_plot_dir(const char *prog, const char *dir, int no_plots)
{
    char probe[8500];
    if (no_plots || !ex_have_gnuplot() || ex_gp_file(probe, sizeof probe, dir, "plots.gp") == 0) return 0;
    fprintf(stderr, "%s: gnuplot cannot read the folder name '%s' (a line break, or too long): choose another --out, "
                    "or --no-plots\n", prog, dir);
    return 2;
}

/* Removes dir/name+suffix (nothing when the path would not fit). */
static inline void scene__remove(const char *dir, const char *name, const char *suffix)
{
    char path[4400];
    if (snprintf(path, sizeof path, "%s/%s%s", dir, name, suffix) < (int)sizeof path) remove(path);
}

/* Takes back the files a scene writes into dir (femdem_sim_write_step, the pictures,
   command.txt), for a run that failed. */
static inline void scene_remove_outputs(const femdem_scene *sc, const char *dir)
{
    static const char *const names[] = { "command.txt", "global.csv", "steps.csv", "history.csv", "checkpoint.bin",
                                         "cell.rve", "plots.gp", "global.png", "history.png", NULL };
    for (const char *const *n = names; *n; n++) {
        scene__remove(dir, *n, "");
        scene__remove(dir, *n, ".tmp");
        scene__remove(dir, *n, ".part");
    }
    static const char *const snap[] = { "snap_%s.vtk", "snap_%s.csv", "snap_%s.quads", "map_%s.png", "flux_%s.png",
                                        "flux_%s.dat", NULL };
    for (int k = 0; k < sc->n_snapshots; k++) {
        char tag[64], name[128];
        snprintf(tag, sizeof tag, "eps%.4f", 100 * sc->snapshot_strain[k]);
        for (const char *const *n = snap; *n; n++) {
            snprintf(name, sizeof name, *n, tag);
            scene__remove(dir, name, "");
        }
    }
}

/* ---- the scene's pictures ---- */

/* global.png: sigma1', N^g and (wet) the mean p against the axial strain (Figs. 3, 5a, 7a). */
static inline void scene__plot_global(FILE *f, const femdem_sim *sim, const char *dir)
{
    int wet = sim->scene.condition != FEMDEM_DRY;
    char png[8500], csv[8500];
    ex_gp_file(png, sizeof png, dir, "global.png");
    ex_gp_file(csv, sizeof csv, dir, "global.csv");
    fprintf(f, "set terminal pngcairo size 900,%d font ',10'\nset datafile separator ','\n", wet ? 900 : 700);
    fprintf(f, "set output %s\nset multiplot layout %d,1\nset grid\nset key top right\n", png, wet ? 3 : 2);
    fprintf(f, "set xlabel 'axial strain eps_1 (%%)'\n");
    fprintf(f, "set ylabel \"sigma_1' (MPa)\"\nplot %s using ($2*100):($3/1e6) every ::1 with lines lw 2 title \"sigma_1'\"\n", csv);
    fprintf(f, "set ylabel 'N^g'\nplot %s using ($2*100):6 every ::1 with impulses title 'N^g'\n", csv);
    if (wet) fprintf(f, "set ylabel 'p (MPa)'\nplot %s using ($2*100):($5/1e6) every ::1 with lines lw 2 title 'mean p'\n", csv);
    fprintf(f, "unset multiplot\nset datafile separator whitespace\nunset grid\nunset xlabel\nunset ylabel\n");
}

/* history.png: the strain ratio (Figs. 6a, 8a) and the stress path (6b, 8b) of the history
   points; 0 when there is no point to draw. */
static inline int scene__plot_history(FILE *f, const femdem_sim *sim, const char *dir)
{
    int n = 0;
    for (int k = 0; k < sim->scene.n_history; k++) n += femdem_sim_history_point(sim, k) >= 0;
    if (n == 0 || sim->step == 0) return 0;
    char png[8500], csv[8500];
    ex_gp_file(png, sizeof png, dir, "history.png");
    ex_gp_file(csv, sizeof csv, dir, "history.csv");
    fprintf(f, "set output %s\nset terminal pngcairo size 1000,450 font ',10'\n", png);
    fprintf(f, "set datafile separator ','\nset multiplot layout 1,2\nset grid\nset key top left\n");
    for (int panel = 0; panel < 2; panel++) {
        if (panel == 0) fprintf(f, "set logscale y\nset xlabel 'axial strain eps_1 (%%)'\nset ylabel 'eps_q / |eps_v|'\nplot ");
        else fprintf(f, "\nunset logscale y\nset xlabel \"p' (MPa)\"\nset ylabel 'q (MPa)'\nplot ");
        int first = 1;
        for (int k = 0; k < sim->scene.n_history; k++) {
            int g = femdem_sim_history_point(sim, k);
            if (g < 0) continue;
            if (panel == 0)
                fprintf(f, "%s%s every ::1 using ($2*100):($3==%d && $8>0 ? $8 : 1/0) with points pt 7 ps 0.5 title 'point %d'",
                        first ? "" : ", ", csv, g, g);
            else
                fprintf(f, "%s%s every ::1 using ($3==%d ? $10/1e6 : 1/0):($9/1e6) with points pt 7 ps 0.5 title 'point %d'",
                        first ? "" : ", ", csv, g, g);
            first = 0;
        }
    }
    fprintf(f, "\nunset multiplot\nset datafile separator whitespace\nunset grid\nunset xlabel\nunset ylabel\n");
    return 1;
}

/* map_TAG.png: N^l, eps_q, eps_v and theta on the deformed mesh (Figs. 4, 5, 7); wet, also
   flux_TAG.png: dp and the Darcy flux (Fig. 11). */
static inline void scene__plot_maps(FILE *f, const femdem_sim *sim, const char *dir, const char *tag)
{
    static const char *maps[4] = { "N_l", "eps_q", "eps_v", "theta" };
    static const int cols[4] = { 3, 4, 5, 6 };
    char name[128], png[8500], quads[8500];
    double aspect = sim->scene.height / sim->scene.width;
    snprintf(name, sizeof name, "map_%s.png", tag);
    ex_gp_file(png, sizeof png, dir, name);
    snprintf(name, sizeof name, "snap_%s.quads", tag);
    ex_gp_file(quads, sizeof quads, dir, name);
    fprintf(f, "set output %s\nset terminal pngcairo size 1200,%d font ',10'\n", png, (int)(300 * aspect) + 120);
    fprintf(f, "set multiplot layout 1,4 title 'axial strain %s %%'\nset pm3d map corners2color c1\nset size ratio -1\n"
               "unset key\nset palette rgbformulae 33,13,10\nunset xtics\nunset ytics\n", tag + 3);
    for (int j = 0; j < 4; j++) fprintf(f, "set title '%s'\nsplot %s using 1:2:%d with pm3d\n", maps[j], quads, cols[j]);
    fprintf(f, "unset multiplot\nset xtics\nset ytics\nunset pm3d\nset size noratio\n");
    if (sim->scene.condition == FEMDEM_DRY) return;
    char csv[8500], dat[8500];
    snprintf(name, sizeof name, "flux_%s.png", tag);
    ex_gp_file(png, sizeof png, dir, name);
    snprintf(name, sizeof name, "snap_%s.csv", tag);
    ex_gp_file(csv, sizeof csv, dir, name);
    snprintf(name, sizeof name, "flux_%s.dat", tag);
    ex_gp_file(dat, sizeof dat, dir, name);
    fprintf(f, "set output %s\nset terminal pngcairo size 600,%d font ',10'\n", png, (int)(500 * aspect) / 2 + 150);
    fprintf(f, "set title 'dp (colour) and Darcy flux (arrows), axial strain %s %%'\nset size ratio -1\nset pm3d map corners2color c1\n"
               "set palette rgbformulae 33,13,10\nunset key\n", tag + 3);
    /* arrows at the Gauss points, scaled to half an element at the largest flux */
    double vmax = 0;
    for (int g = 0; g < sim->model.n_points; g++) {
        double v[2];
        upfem_model_point_flux(&sim->model, g, v);
        if (hypot(v[0], v[1]) > vmax) vmax = hypot(v[0], v[1]);
    }
    double scale = vmax > 0 ? 0.5 * sim->scene.width / sim->scene.nx / vmax : 0;
    fprintf(f, "set datafile separator ','\nset table %s\nplot %s using 3:4:($12*%.17g):($13*%.17g) every ::1 with vectors\n"
               "unset table\nset datafile separator whitespace\n", dat, csv, scale, scale);
    fprintf(f, "splot %s using 1:2:8 with pm3d, %s using 1:2:(0):3:4:(0) with vectors lc rgb 'black' head filled size screen 0.008,20\n",
            quads, dat);
    fprintf(f, "unset pm3d\nset size noratio\n");
}

/* The pictures of a scene from the files in its folder, with gnuplot when it is installed:
   global.png, history.png, and map_epsX.png (wet: flux_epsX.png) of every snapshot
   written, from one script, plots.gp. A picture without data is left out, and said so.
   Returns 0, or -1 (message on stderr) when the folder's name cannot be given to gnuplot,
   the script cannot be written or gnuplot fails. */
static inline int scene_plot(const femdem_sim *sim, const char *prog)
{
    const char *dir = sim->scene.out_dir;
    if (!dir || !ex_have_gnuplot()) return 0;
    char gp[4200];
    FILE *f = ex_gp_begin(prog, dir, "plots.gp", gp, sizeof gp);
    if (!f) return -1;
    scene__plot_global(f, sim, dir);
    if (!scene__plot_history(f, sim, dir))
        printf("%s: history.png left out: no history point (no weak points and no --history)\n", prog);
    for (int k = 0; k < sim->next_snapshot; k++) {
        char tag[64];
        snprintf(tag, sizeof tag, "eps%.4f", 100 * sim->scene.snapshot_strain[k]);
        scene__plot_maps(f, sim, dir, tag);
    }
    if (sim->next_snapshot == 0) printf("%s: no band maps: no snapshot strain was reached\n", prog);
    return ex_gp_end(prog, f, gp, "the pictures", 1);
}
/* ---- the comparison programs ---- */

/* One run of a comparison program in its own folder, sc->out_dir: after --resume, from
   its checkpoint.bin when it has one (a run that had finished is taken as it is), else
   begun, with a command.txt there for build/biaxial --resume (the flags in effect less
   the program's own in drop, between the lines of pre and post: see scene_write_command);
   then run to its end, with its pictures unless --no-plots. 0, or 1 with a message. */
static inline int scene_run_part(femdem_sim *sim, const femdem_scene *sc, const args *a, const char *prog,
                                 const char *const *drop, const char *pre, const char *post)
{
    const char *dir = sc->out_dir;
    char ckpt[4300];
    if (snprintf(ckpt, sizeof ckpt, "%s/checkpoint.bin", dir) >= (int)sizeof ckpt) {
        fprintf(stderr, "%s: folder name too long: '%s'\n", prog, dir);
        return 1;
    }
    femdem_error err;
    int resumed = a->resume && ex_exists(ckpt);
    if (resumed ? femdem_sim_resume_file(sim, sc, ckpt, &err) : femdem_sim_init(sim, sc, &err)) {
        fprintf(stderr, "%s: %s: %s\n", prog, dir, err.message);
        return 1;
    }
    if (!resumed && (ex_mkdir_p(dir) || scene_write_command(prog, dir, a, drop, pre, post))) {
        fprintf(stderr, "%s: cannot create '%s' and its command.txt\n", prog, dir);
        femdem_sim_free(sim);
        return 1;
    }
    if (resumed) printf("%s: %s: resumed at step %d of %d\n", prog, dir, sim->step, sim->n_steps);
    fflush(stdout);
    if (femdem_sim_run(sim, &err)) {
        fprintf(stderr, "%s: %s: %s\n", prog, dir, err.message);
        femdem_sim_free(sim);
        return 1;
    }
    if (!a->no_plots && scene_plot(sim, prog)) {
        femdem_sim_free(sim);
        return 1;
    }
    return 0;
}

/* A fresh comparison's folder (made as needed; made gets what was made) and its
   command.txt; 0, or 1 with a message (and nothing left). After --resume, nothing to do. */
static inline int scene_begin_comparison(const char *prog, const args *a, const char *out, char *made, size_t cap)
{
    made[0] = 0;
    if (a->resume) return 0;
    if (ex_mkdir_made(out, made, cap) == 0 && scene_write_command(prog, out, a, NULL, "", "") == 0) return 0;
    fprintf(stderr, "%s: cannot create '%s' and its command.txt\n", prog, out);
    ex_rmdir_made(out, made);
    return 1;
}

/* The files of a fresh comparison that failed, taken back: its n runs' (in dirs), its
   command.txt, compare.csv and PROG.gp / PROG.png, and the folders it made. */
static inline void scene_take_back(const char *prog, const femdem_scene *sc, const char *out, char (*dirs)[4200], int n,
                                   const char *made)
{
    for (int k = 0; k < n; k++) {
        scene_remove_outputs(sc, dirs[k]);
        rmdir(dirs[k]);
    }
    char gp[128], png[128];
    snprintf(gp, sizeof gp, "%s.gp", prog);
    snprintf(png, sizeof png, "%s.png", prog);
    const char *names[] = { "command.txt", "compare.csv", "compare.csv.part", gp, png, NULL };
    for (const char *const *nm = names; *nm; nm++) scene__remove(out, *nm, "");
    ex_rmdir_made(out, made);
    fprintf(stderr, "%s: the comparison failed: its files in '%s' are removed\n", prog, out);
}

#endif
