/* femdem.h - hierarchical FEMxDEM coupling for saturated granular rock. MIT license.
   Version 0.3.0. Single-header library, STB style.

   The specimen is solved by up_fem.h (u-p finite elements, Terzaghi effective stress,
   Darcy flow); every Gauss point owns a periodic DEM cell of rve.h that receives the
   displacement-gradient increment of the step and returns the effective stress, the
   tangent and the porosity; the porosity sets the Kozeny-Carman permeability of that
   point (paper eq. 3). No phenomenological constitutive law stands in between.

   USAGE
     #define RVE_IMPLEMENTATION
     #define UPFEM_IMPLEMENTATION
     #define FEMDEM_IMPLEMENTATION
     #include "femdem.h"
     Link with -llapacke -lm, compile with -fopenmp -std=c11 -ffp-contract=off.

   TWO PARTS
     The coupling: femdem_cells, the DEM cells of all Gauss points as an up_fem material
       (trial and commit, evaluated in parallel with OpenMP, schedule(dynamic)). Use it
       with any up_fem model; it needs no file and no POSIX call.
     The scene: femdem_scene (a struct of data) and femdem_sim, the paper's biaxial test
       (boundary conditions, records, measures, save/resume into memory). Its files are
       explicit calls (femdem_sim_write_step and the writers below it: global.csv,
       steps.csv, history.csv, VTK/CSV/quads snapshots, checkpoint files), left out under
       FEMDEM_NO_STDIO. Pictures and folders belong to the program (see examples/).

   CONVENTIONS
     SI units. The library's API (up_fem, rve) is tension-positive; the scene's OUTPUTS
     follow the paper (compression positive for strains and stresses: eps1, sigma1_eff,
     sigma3_eff, eps_v, p'), converted in one place (femdem_sim_measures). p is the
     excess pore pressure, positive in compression. The specimen is width x height with
     its lower-left corner at (0, 0); y is the axial (loading) direction.
     eps_q = sqrt((e11 - e22)^2 + 4 e12^2), eps_v = e11 + e22, q = sqrt((s11 - s22)^2 +
     4 s12^2), p' = (s11 + s22)/2 (paper's definitions, compression positive).

   ERRORS
     Functions return femdem_status (FEMDEM_OK = 0) and fill an optional femdem_error.
     A failing Gauss point is named (the lowest index when several fail). Nothing is
     printed: progress goes to femdem_scene.log when it is set.

   THREADS AND DETERMINISM
     The cells of different Gauss points are independent: the same inputs give the same
     bytes for any number of OpenMP threads. All sums over Gauss points run in index
     order after the parallel loop.

   MEMORY
     Two DEM cells per Gauss point (the committed one and the trial one); for the paper's
     12 x 20 mesh (960 points) and the default 744-disc cell (about 330 kB each) that is
     the dominant cost. Arrays come from FEMDEM_MALLOC/FEMDEM_FREE (the cells' own from
     RVE_MALLOC, the model's from UPFEM_MALLOC). A femdem_sim points into itself (its
     model borrows its mesh and cells): initialise it where it stays, never copy it.
     femdem_sim_save writes into caller memory: a NULL buffer reports the size.

   OPTIONS (define before including)
     FEMDEM_STATIC       make every function static (define wherever femdem.h is included)
     FEMDEM_NO_STDIO     leave out every file function (and those of up_fem.h and rve.h):
                         no FILE anywhere; out_dir and cell_file are then refused
     FEMDEM_MALLOC(size) / FEMDEM_FREE(ptr)   allocator, define both or neither (default
                         malloc/free; implementation file only)
     FEMDEM_MPI          the cells distributed over MPI ranks (build with mpicc; the program
                         calls MPI_Init before femdem_cells_init or femdem_sim_init and
                         MPI_Finalize after femdem_sim_free); define wherever femdem.h is
                         included. Every rank builds the same mesh, model and packing and
                         solves the same FEM (same inputs, same bytes); rank r holds and
                         steps only the cells of its contiguous block of Gauss points
                         (femdem_cells.point_begin .. point_end - 1), and each trial
                         gathers the points' answers (stress, tangent, porosity, status,
                         counters) to every rank, so the results are the plain build's bytes
                         for any rank and thread count. femdem_cells_init, femdem_sim_init,
                         femdem_sim_resume(_file), femdem_sim_step and _run, femdem_sim_save
                         (_file) and femdem_sim_write_step are collective (every rank calls
                         them, in the same order) and return the same status and message on
                         every rank; a failing Gauss point's message names its rank. Only
                         rank 0 writes files, logs, and gets femdem_sim_save's image (the
                         other ranks' cells are sent to it for the save; their *size is 0);
                         every rank reads the checkpoint it resumes from. The files are the
                         plain build's, so a run resumes with any rank count or without MPI.
     FEMDEM_MPI_COMM     the communicator (default MPI_COMM_WORLD; implementation file only)
*/
#ifndef FEMDEM_H_INCLUDED
#define FEMDEM_H_INCLUDED

#define FEMDEM_VERSION_MAJOR 0
#define FEMDEM_VERSION_MINOR 3
#define FEMDEM_VERSION_PATCH 0
#define FEMDEM_VERSION_STRING "0.3.0"

#ifdef FEMDEM_NO_STDIO
#ifndef UPFEM_NO_STDIO
#define UPFEM_NO_STDIO
#endif
#ifndef RVE_NO_STDIO
#define RVE_NO_STDIO
#endif
#endif

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>
#include "rve.h"
#include "up_fem.h"

#ifdef FEMDEM_STATIC
#if defined(__GNUC__) || defined(__clang__)
#define FEMDEM_API static __attribute__((unused)) /* a user calls only some of them */
#else
#define FEMDEM_API static
#endif
#else
#define FEMDEM_API extern
#endif

#ifdef __cplusplus
extern "C" {
#endif

#define FEMDEM_STATUS_LIST(X)                                  \
    X(FEMDEM_OK, "ok")                                         \
    X(FEMDEM_ERR_BAD_ARG, "bad argument")                      \
    X(FEMDEM_ERR_NO_MEMORY, "out of memory")                   \
    X(FEMDEM_ERR_IO, "input/output error")                     \
    X(FEMDEM_ERR_BAD_FILE, "not a valid femdem checkpoint")    \
    X(FEMDEM_ERR_CELL, "a DEM cell failed")                    \
    X(FEMDEM_ERR_SOLVER, "the finite-element solver failed")

typedef enum femdem_status {
#define FEMDEM__ENUM(code, text) code,
    FEMDEM_STATUS_LIST(FEMDEM__ENUM)
#undef FEMDEM__ENUM
    FEMDEM_STATUS_COUNT
} femdem_status;

/* Code and a short message naming the bad value; filled on error when not NULL. */
typedef struct femdem_error {
    femdem_status code;
    char message[512];
} femdem_error;

/* ======================================================================== */
/* The coupling                                                             */
/* ======================================================================== */

/* The tangent a cell hands to Newton. CONTACT: the affine contact tangent of rve.h (the
   springs of every contact; about 2.5x stiffer than the cell's relaxed response, and
   blind to softening). SECANT: starts from the contact tangent and corrects it with a
   rank-one (Broyden) update from every pair of trials of the step, all from the same
   committed state: it follows the cell's actual response, a softening one included, but
   it also follows the noise of the dynamic response and can hand Newton a tangent that
   throws a cell far enough off to blow it up. FD: forward differences of the cell's own
   response: for each of the four components of dH the committed cell is run again with
   that component raised by fd_step (the same DEM steps), so the tangent is the relaxed,
   damage-aware slope of the actual increment; it costs four more DEM runs per
   evaluation. RELAXED (quasi-static cells only, the default): the cell's relaxed tangent
   (rve_cell_tangent_relaxed: the contact stiffness condensed over the discs' own motions,
   about 3000 DEM steps' work), computed once for the packing and again for a cell only
   when tangent_refresh more of its bonds have broken; between those, every first trial
   of a step corrects it (rank one) so that it maps that trial's increment onto the
   stress change the settled cell gave, as long as no bond broke in it. */
typedef enum femdem_tangent {
    FEMDEM_TANGENT_CONTACT = 0,
    FEMDEM_TANGENT_SECANT = 1,
    FEMDEM_TANGENT_FD = 2,
    FEMDEM_TANGENT_RELAXED = 3
} femdem_tangent;

/* DEM work per evaluation of a cell.

   Quasi-static cells (quasi_static = true, the default). A trial deforms the cell by its
   increment (strain_per_step per DEM step) and then lets it settle at fixed shape until
   its stress is at rest: every component moved by at most settle_tol x the stress scale
   (the largest |stress| component of the committed cells, at least 1 kPa) over the last
   settle_window DEM steps, or settle_max steps were spent; such a point is reported as
   still settling and Newton does not converge on it. The answer is then the cell's
   equilibrium for that increment, whatever the number of DEM steps it was spread over.
   The first trial of each try of a step starts from the committed cell; later trials go
   on from the previous trial's settled state by the difference of the increments (warm
   start), and a trial whose increment moved by at most reuse_strain since the last
   settled answer reuses that answer. With settle_loose > 0 (inexact Newton) a trial that
   follows a large force residual r settles only to settle_loose x r (at most 100 settle_tol,
   never below settle_tol): far from equilibrium an exact answer buys nothing. Such an answer
   counts as still settling, is never reused where a tighter one is due, and the next trial
   goes on settling the same cell, so Newton converges only on answers at settle_tol and a
   committed cell is settled as before. Before the cells are copied, the packing itself is
   brought to rest, to the tighter packing_tol (at most 10 settle_max steps): a packing at
   rest only to settle_tol still creeps, and every later answer would wait for that creep.
   With predict, each increment carries the discs' fluctuation predicted from the
   packing's relaxed response (rve_cell_deform_predicted): an elastic cell then starts its
   settling next to rest, and the rest check decides the answer as before. The reference rule
   (femdem_rve_options_reference) is the reference implementation's: no settling, 1e-5
   per DEM step, the contact tangent; its answers are partly dynamic and depend on the
   DEM steps per increment.

   The elastic shortcut (elastic_shortcut = true). Without it every Newton iteration runs
   DEM in every cell. With it, a cell whose step broke no bond gets a path secant: the
   contact tangent corrected so that it maps the step's increment onto the stress change
   DEM gave. When the next step confirms it (its DEM stress within elastic_tol of the
   secant's prediction, no bond broken), the cell is carried: Newton's trials get
   sigma_c + D P (P the increment since the cell last ran) without DEM, and at the commit
   DEM runs P once from the cell's last state (the same steps as running it piecewise)
   and checks the prediction again. A miss or a broken bond puts the cell back to DEM
   until a new secant is confirmed (cells that unload elastically after the peak come
   back). With elastic_strain > 0 the catch-up waits until max|P_ij| exceeds it, and the
   measures of a carried cell (broken bonds, rotations) lag by at most that much. The
   committed stress of a carried step is the prediction, off the DEM answer by at most
   elastic_tol of its change; the next step starts from DEM. */
typedef struct femdem_rve_options {
    bool quasi_static;        /* cells answer at rest (see above); default true */
    int settle_window;        /* DEM steps per rest check, >= 1; default 50 */
    double settle_tol;        /* rest: stress moved by at most this fraction of the stress
                                 scale over a window, > 0; default 1e-4 */
    int settle_max;           /* DEM steps of settling per answer before the point is
                                 reported as still settling, >= settle_window; default 5000 */
    double settle_loose;      /* inexact Newton: while the force residual r left by Newton's
                                 last trial is large, a trial settles its cell only to
                                 max(settle_tol, min(settle_loose r, 100 settle_tol)); such an
                                 answer counts as still settling, so Newton converges only on
                                 answers at settle_tol. 0 = always settle_tol; default 0.01
                                 (0 in the reference options) */
    double reuse_strain;      /* a trial whose increment moved by at most this (max |dH_ij|)
                                 since the cell's last settled answer reuses it, >= 0;
                                 default 1e-6 */
    bool warm_start;          /* later trials of a try go on from the previous trial's settled
                                 cell (true) or start again from the committed one (false);
                                 default true */
    double packing_tol;       /* the packing is brought to rest once, before it is copied to
                                 the points: its stress moved by at most this fraction of the
                                 stress scale over a window, in (0, 1); default 1e-6 (1e-4 in
                                 the reference options); at most 10 settle_max steps */
    bool predict;             /* a trial's increment carries the discs' predicted fluctuation
                                 (the packing's relaxed response, rve_cell_deform_predicted),
                                 so that an elastic cell settles in fewer steps; the rest check
                                 still decides the answer; default true (false in the reference
                                 options) */
    int tangent_refresh;      /* FEMDEM_TANGENT_RELAXED: new relaxed tangent of a cell after
                                 this many more broken bonds, >= 1; default 10 */
    double strain_per_step;   /* largest |dH_ij| per DEM step; steps = max(min_steps,
                                 round(max|dH| / strain_per_step)); default 2.5e-6 (1e-5,
                                 the reference implementation's rule, in the reference
                                 options) */
    int min_steps;            /* default 2 */
    int max_steps;            /* cap per evaluation, default 1000000 */
    int relax_steps;          /* extra DEM steps at fixed cell shape after the increment
                                 (relaxation towards equilibrium), default 0 */
    double damping;           /* local damping of every cell, [0, 1); < 0 = keep the
                                 cell's own (default -1) */
    femdem_tangent tangent;   /* default FEMDEM_TANGENT_RELAXED (reference: _CONTACT); _SECANT
                                 and _FD need quasi_static = false, _RELAXED needs it true */
    double fd_step;           /* perturbation of each dH component for FEMDEM_TANGENT_FD;
                                 default 1e-5 */
    bool elastic_shortcut;    /* a cell that is still elastic answers Newton's trials from
                                 its path secant and runs DEM once per step (see above);
                                 default false */
    double elastic_strain;    /* largest |dH_ij| a cell may be carried before DEM catches it up
                                 at a commit; default 0 (DEM once every step) */
    double elastic_tol;       /* the check: |DEM stress - predicted stress| must stay below this
                                 fraction of the stress change, and no bond may break;
                                 default 0.05 */
} femdem_rve_options;

/* What the scene reads of a committed cell (femdem_sim_measures, the records, the rest
   check's scale), kept for every point; under FEMDEM_MPI gathered from the cells' owners
   at every commit. */
typedef struct femdem_cell_summary {
    double stress_max;        /* Pa, largest |stress| component */
    double mean_rotation;     /* rad, rve_info.mean_rotation */
    double F[4];              /* the cell's deformation gradient I + H */
    int n_broken, n_initial_contacts;
} femdem_cell_summary;

/* The DEM cells of all Gauss points, as an up_fem material. */
typedef struct femdem_cells {
    int n_points;
    rve_cell **committed;     /* n_points cells: the converged state */
    rve_cell **trial;         /* n_points cells: the last trial */
    rve_cell *storage;        /* 2 n_points cells owned here */
    femdem_rve_options opt;
    int *status;              /* per point: rve_status of the last trial */
    char (*message)[512];     /* per point: rve message of a failure */
    long long *dem_steps;     /* per point: DEM steps in the last trial */
    long long total_dem_steps;/* over all trials */
    double time_dem;          /* wall seconds in trials */
    bool trial_valid;         /* trial[] holds the last trial of every point */
    int n_trials;             /* trials since the last commit */
    double *last_dH;          /* per point: increment of the last trial (4 each) */
    double *last_stress;      /* per point: stress of the last trial (4 each) */
    double *secant;           /* per point: the secant tangent (16 each) */
    /* finite differences and the elastic shortcut */
    rve_cell *scratch;        /* FEMDEM_TANGENT_FD: one work cell per thread (n_scratch), else NULL */
    int n_scratch;
    int *ran;                 /* per point: 1 when the last trial ran DEM, 2 when it was still
                                 (no time, no deformation: nothing to commit), 0 when the
                                 shortcut answered */
    int *elastic;             /* per point, elastic shortcut: 0 = no secant yet, 1 = on the
                                 shortcut, 2 = candidate (a secant the next step must confirm) */
    double *pending;          /* per point: dH carried since the cell last ran (4) */
    double *trial_dH;         /* per point: dH of the last trial, pending included (4) */
    double *elastic_D;        /* per point: the path secant of the shortcut (16) */
    long long n_shortcut;     /* point-steps answered by the shortcut (DEM once, at commit) */
    long long n_checks;       /* checks at commit that kept a cell on the shortcut */
    long long n_left;         /* checks that took a cell off it */
    /* quasi-static cells (NULL arrays otherwise) */
    double qs_scale;          /* Pa, the stress scale of settle_tol */
    double *qs_D, *qs_Dc;     /* per point: tangent (16), this try's and the committed one */
    int *qs_tangent_at, *qs_tangent_at_c; /* broken bonds at the last relaxed tangent */
    double *qs_H;             /* per point: the increment the trial cell stands at (4) */
    double *qs_s;             /* per point: its settled stress (4) and porosity (1) */
    double *qs_modes;         /* the packing's fluctuation per unit strain (12 per disc, see
                                 rve_cell_tangent_relaxed_modes), NULL without rve.predict */
    int *qs_state;            /* per point: 0 = nothing run in this try, 1 = the trial cell
                                 holds this try's answer, 2 = still (answer = committed) */
    int *qs_moving;           /* per point: 1 when the last answer hit settle_max */
    double *qs_tol;           /* per point: the rest tolerance its answer was settled to */
    double qs_tol_now;        /* the rest tolerance of this trial (rve.settle_loose) */
    long long (*qs_count)[8]; /* per point, last trial: deform steps, settle steps, answers,
                                 reuses, relaxed tangents, and of the answers those that
                                 broke bonds (failing cells) with their settle steps; 1 when
                                 the answer is settled looser than settle_tol */
    long long n_answers;      /* settled answers (DEM runs) since the start */
    long long n_reused;       /* trials that reused an answer */
    long long n_settle_steps; /* DEM steps spent settling the answers (the packing's are in
                                 total_dem_steps only) */
    long long n_capped;       /* answers that hit settle_max */
    long long n_failing;      /* answers that broke bonds (against the committed cell) */
    long long n_failing_settle; /* their DEM steps of settling */
    long long n_refused;        /* trials refused before any cell ran: a point's increment
                                   past what its cell takes */
    long long n_relaxed;      /* relaxed tangents computed after the packing's */
    /* the solver's mark (material.mark and restore: its line search, its path's kept jump
       and a final try's best iterate), quasi-static cells only */
    rve_cell *marked;         /* n_points cells: the trial cells at the mark, each allocated
                                 at its first mark (nothing in a run whose steps converge
                                 without a line search, a kept jump or a final try) */
    double *mark_d;           /* per point at the mark: qs_D (16), qs_H (4), qs_s (5), qs_tol */
    int *mark_i;              /* per point at the mark: qs_state, qs_moving, qs_tangent_at, ran */
    int *qs_dirty;            /* per point: its trial cell changed since the last mark or restore */
    /* the distribution: this rank holds and steps the cells of points point_begin ..
       point_end - 1 only (every point without FEMDEM_MPI; the other cells stay empty);
       every per-point array above is whole on every rank after each trial and commit */
    int rank, n_ranks;
    int point_begin, point_end;
    femdem_cell_summary *summary; /* per point: its committed cell */
    int *rank_points;         /* FEMDEM_MPI: rank r owns points rank_points[r] .. rank_points[r+1]-1 */
    unsigned char *exchange;  /* FEMDEM_MPI: the packed answers of one trial */
    long long n_exchanges;    /* FEMDEM_MPI: trials whose answers were gathered */
    double exchange_bytes;    /* FEMDEM_MPI: bytes each gather delivers to each rank */
    double time_exchange;     /* FEMDEM_MPI: wall seconds in the gathers of the trials */
} femdem_cells;

FEMDEM_API const char *femdem_status_name(femdem_status code);
FEMDEM_API void femdem_rve_options_default(femdem_rve_options *opt);
/* The reference implementation's rule: dynamic cells (no settling), 1e-5 per DEM step,
   the contact tangent. */
FEMDEM_API void femdem_rve_options_reference(femdem_rve_options *opt);
/* DEM steps the options give for an increment. */
FEMDEM_API int femdem_rve_steps(const femdem_rve_options *opt, const double dH[4]);

/* n_points copies of prototype (borrowed for the call); cohesion_factor[g] (may be NULL:
   all 1) weakens point g. On error *fc is untouched. */
FEMDEM_API femdem_status femdem_cells_init(femdem_cells *fc, int n_points, const rve_cell *prototype,
                                           const double *cohesion_factor, const femdem_rve_options *opt,
                                           femdem_error *err);
/* The material for upfem_model_init; fc is borrowed and must outlive the model. */
FEMDEM_API upfem_material femdem_cells_material(femdem_cells *fc);
FEMDEM_API void femdem_cells_free(femdem_cells *fc);

/* Orientation of a band: the principal axis of the points whose value is in the top
   `fraction` (e.g. 0.1), weighted by how far they exceed that threshold. Returns the
   angle from the x axis in degrees, in (-90, 90], or NAN when too few points stand out
   (or memory runs out); *elongation (may be NULL) is the ratio of the two principal
   spreads (>> 1: a band). */
FEMDEM_API double femdem_band_dip(int n, const double *xy, const double *value, double fraction, double *elongation);
/* D = R(eta) (C + S) of a deformation gradient F (row-major), paper eq. 4. */
FEMDEM_API void femdem_decompose(const double F[4], double *eta, double *v0, double *v1, double *gamma);

/* ======================================================================== */
/* The scene                                                                */
/* ======================================================================== */

typedef enum femdem_condition { FEMDEM_DRY = 0, FEMDEM_DRAINED = 1, FEMDEM_UNDRAINED = 2 } femdem_condition;
typedef enum femdem_platens { FEMDEM_SMOOTH = 0, FEMDEM_ROUGH = 1 } femdem_platens;

#define FEMDEM_MAX_SNAPSHOTS 32
#define FEMDEM_MAX_HISTORY 32

typedef void (*femdem_log_fn)(void *user, const char *message);

/* A biaxial scene (paper Section 2.1, Fig. 2a). femdem_scene_default() fills the paper's
   values where it states them and says what it chose where it does not. */
typedef struct femdem_scene {
    double width, height;     /* m; default 0.05 x 0.10 (the reference implementation's
                                 biaxial specimen; the paper gives no size) */
    int nx, ny;               /* elements; default 12 x 20 */
    double sigma3;            /* Pa, confining pressure on the sides (compression positive);
                                 default 30e6 */
    femdem_condition condition; /* dry: no pressure unknowns; drained: p = 0 on top and
                                 bottom; undrained: all faces impervious. Sides always
                                 impervious. Default FEMDEM_DRY */
    femdem_platens platens;   /* smooth: free lateral slip, bottom centre fixed; rough: no
                                 lateral displacement on top and bottom. Default smooth */
    double strain_rate;       /* 1/s, nominal axial compression rate; default 1e-5 */
    double dt;                /* s, time step; default 10 */
    double final_strain;      /* axial strain to reach; default 0.02 */
    bool weak_points;         /* two weak Gauss points (cohesion x weak_factor); default true */
    double weak_factor;       /* default 0.8 */
    double weak_at[4];        /* the two weak points as fractions of the specimen, [0, 1]:
                                 the Gauss points nearest to (x0 W, y0 H) and (x1 W, y1 H).
                                 Default (1/3, 1/2) and (2/3, 1/2) */
    /* fluid and permeability (paper Section 2) */
    double fluid_bulk_modulus;/* Pa, default 2.2e9 */
    double fluid_viscosity;   /* Pa s, default 8.9e-4 */
    double grain_diameter;    /* m, Kozeny-Carman d, default 0.5e-3 */
    double tortuosity;        /* Kozeny-Carman tau, default 2.5 */
    /* the cells */
    rve_params cell;          /* micro-parameters and packing recipe; its confinement is
                                 set to sigma3 when the scene prepares the packing */
    const rve_cell *packing;  /* a prepared packing instead of preparing one, re-confined to
                                 sigma3 when it carries another stress (femdem_sim_init;
                                 borrowed for the init call, left as it is); default NULL */
    const char *cell_file;    /* the same from a saved cell image, rve_cell_save_file
                                 (borrowed; not with FEMDEM_NO_STDIO); default NULL */
    femdem_rve_options rve;
    /* the solver */
    double tol_force;         /* relative force residual (against the largest force term,
                                 i.e. the confinement scale); default 1e-3 */
    double tol_flow;          /* relative flow residual; default 1e-5 */
    int max_iterations;       /* Newton iterations per try; default 120: after the peak a
                                 path sub-step may wander near the tolerance for more than
                                 60 iterations before it converges, and cutting it there
                                 makes the path give up (README, "120 iterations per try").
                                 10 in the reference rule (femdem_scene_reference_rule) */
    int max_cuts;             /* step halvings under displacement control, which with the
                                 path on come only after a path that gave up; default 1:
                                 one carried the drained 30 MPa scene's step 37 before the
                                 path's landing always had time (README), and each costs up
                                 to max_iterations again in a step that does not converge.
                                 0 in the reference rule, which never cuts */
    upfem_relaxation relaxation; /* Newton corrections: UPFEM_RELAX_NONE, _AITKEN or _ANDERSON
                                 (default Anderson: the band's cells hand over a relaxed tangent
                                 blind to their breaking bonds, and the mixing learns the slope
                                 they miss; Aitken in the reference rule; see up_fem.h) */
    int path_after;           /* a load step not converged after this many iterations follows
                                 the equilibrium path through its snap-back, on the strain of
                                 the points that fail, to the platen's target (up_fem.h, PATH
                                 FOLLOWING); 0 = never. Default 8 (0 in the reference rule) */
    double path_arc;          /* the path's first sub-step, as a fraction of what the rest
                                 of the step would strain the failing points; default 0.25 */
    int path_max_substeps;    /* sub-steps before the path is given up; default 200 */
    int path_easy;            /* the next sub-step's arc grows by path_grow after a sub-step
                                 of at most path_easy iterations and shrinks by path_shrink
                                 after one of more than path_hard (up_fem.h); defaults 5, 2,
                                 12, 0.5 (3, 1.5, 6, 0.6 before: the README's "the path's
                                 arc" measures both) */
    double path_grow;
    int path_hard;
    double path_shrink;
    double path_jump;         /* a path sub-step whose platen moves more than this many
                                 times what the committed tangent gives for its arc is cut as
                                 a jump to another branch (up_fem.h; a step that can go on
                                 neither without the jump nor by displacement control keeps
                                 it); 0 = never (default). One that jumps over the platen's
                                 target is refused whatever this is (up_fem.h) */
    int path_hopeless;        /* a path sub-step whose force residual has not come within 10
                                 times tol_force in this many iterations is cut (up_fem.h);
                                 0 = only at max_iterations (default) */
    int path_stall;           /* a path sub-step whose force residual has not halved within
                                 this many iterations is cut (up_fem.h); 0 = only at
                                 max_iterations. Default 0: on the cells' snap a sub-step
                                 wanders for tens of iterations before it converges past
                                 the snap, and cutting it there keeps the band from snapping */
    int line_search;          /* an iteration whose force residual grew goes back half way
                                 to the last iterate, its cells put back to that iterate's
                                 state first, up to this many times (up_fem.h); keeps one
                                 more cell per point once used. 0 = never (default) */
    bool accept_unconverged;  /* a sub-step still unconverged after max_cuts halvings is
                                 committed at its best iterate and recorded (converged = 0
                                 in global.csv, its residual in steps.csv); false: the run
                                 stops with an error. Default true: after the peak single
                                 bond breaks make the cells' response discontinuous, and
                                 Newton cannot always reach the tolerance */
    double accept_within;     /* with accept_unconverged, a sub-step is committed at its best
                                 iterate only if its residuals are within this factor of
                                 tol_force and tol_flow; beyond, the run stops with an error
                                 (FEMDEM_ERR_SOLVER) and the steps before stay committed: a
                                 state that far from equilibrium is no answer, and every
                                 later step would start from it. 0 = any residual. Default
                                 10 (0 in the reference rule, which commits what its
                                 iteration limit leaves) */
    /* files (femdem_sim_write_step; not with FEMDEM_NO_STDIO) */
    const char *out_dir;      /* existing folder for every file; NULL = no files (borrowed,
                                 must outlive the sim) */
    int n_snapshots;          /* field snapshots at these axial strains */
    double snapshot_strain[FEMDEM_MAX_SNAPSHOTS];
    int n_history;            /* Gauss points whose histories go to history.csv; -1 entries
                                 = the weak points */
    int history_points[FEMDEM_MAX_HISTORY];
    int checkpoint_every;     /* steps between checkpoints (0 = none); default 10 */
    /* progress: a line at the start and after every step, and during long phases (the
       packing's preparation or re-confinement, Newton iterations of a long step) one at
       most every progress_every seconds; NULL (default) = silence */
    femdem_log_fn log;
    void *log_user;
    double progress_every;    /* s, 0 = FEMDEM_PROGRESS_SECONDS (5) */
} femdem_scene;

/* One row of global.csv (compression positive). */
typedef struct femdem_record {
    int step;
    double eps1, sigma1_eff, sigma3_eff, p_mean, N_g;
    int newton_iters;
    bool converged;
    double wall_s;
    double res_force, res_flow;
    int cuts;
    double time_dem, time_assembly, time_solve;
    /* the cells' work since the start (steps.csv shows each step's share): DEM steps,
       of them settling, settled answers, reused answers, relaxed tangents; and the
       points still settling at the step's last iteration */
    long long dem_steps, settle_steps, dem_answers, reused, relaxed_tangents;
    int unsettled;
    int path_substeps;        /* the step's sub-steps on the path (0: none needed) */
    double path_back;         /* how far the platen went back on it, as axial strain */
    double dip_active;        /* deg, orientation of the band active in this step (top 10 %
                                 of the eps_q increment), from horizontal, signed */
    double dip_total;         /* deg, the same for the accumulated eps_q */
    /* last, so that a record of an older checkpoint version is this one's beginning (the
       fields it lacks are 0 in the steps of such a checkpoint); from here on version 7 lacks */
    double path_travel;       /* how far the platen moved on the path, back and forth, as
                                 axial strain (a step's own increment when it never turned) */
    int path_turns;           /* how often the platen turned on the path */
    /* from here on version 8 lacks */
    int path_jumps;           /* path sub-steps cut as jumps (scene path_jump) or refused for a jump over the target */
    int path_unguarded;       /* 1: the path gave up at a jump, landing failed, and it went on
                                 with its jumps kept */
    double path_jump_max;     /* the largest committed sub-step's platen move over what the
                                 committed tangent gives for its arc, of those that moved it
                                 more than a tenth of the step's (0 without the path) */
} femdem_record;

/* A running scene. It points into itself: initialise it in place, never copy it. */
typedef struct femdem_sim {
    femdem_scene scene;
    upfem_mesh mesh;
    upfem_model model;        /* borrows mesh, cells and kc */
    femdem_cells cells;
    double kc[2];             /* Kozeny-Carman diameter and tortuosity */
    int tie;                  /* the top platen */
    int weak[2];              /* weak Gauss points, -1 = none */
    int step, n_steps;
    int start_step;           /* the step this run started from: 0, or its checkpoint's */
    int total_initial_contacts;
    int *broken_prev;         /* per point: broken bonds at the last step */
    double *grad_u_prev;      /* per point: displacement gradient at the last step (4 each) */
    double *deps_v, *deps_q;  /* per point: increments of eps_v and eps_q in the last step */
    double *work;             /* per point: scratch of the measures */
    int next_snapshot;        /* snapshots written so far */
    femdem_record *records;   /* n_steps + 1 rows (row 0: the initial state) */
    double wall_start, wall_used; /* wall seconds of this process, and before a resume */
    rve_cell packing;         /* the packing init prepared (empty when it was given, loaded
                                 or resumed): the files' cell.rve */
    bool files_started;       /* the start's files (cell.rve, or history.csv cut back after a
                                 resume) are written */
    double log_last;          /* wall time of the last progress line (the long phases'
                                 lines come at most every scene.progress_every) */
} femdem_sim;

/* Per-Gauss-point measures of the paper's plots (compression positive). */
typedef struct femdem_point_measures {
    double x, y;              /* m, position */
    double N_l;               /* broken bonds / initial contacts of the cell */
    double eps_q, eps_v;      /* accumulated deviatoric and volumetric strain */
    double theta;             /* rad, mean disc rotation */
    double q, p_eff;          /* Pa, effective stress invariants */
    double p, dp;             /* Pa, pore pressure and its deviation from the mean */
    double vx, vy;            /* m/s, Darcy flux */
    double deps_v, deps_q;    /* eps_v and eps_q increments of the last step */
    double porosity;
    double eta, v0, v1, gamma;/* D = R(eta) (C(v0, v1) + S(gamma)), paper eq. 4 */
} femdem_point_measures;

/* Seconds between the progress lines of a long phase, by default. */
#define FEMDEM_PROGRESS_SECONDS 5.0

FEMDEM_API void femdem_scene_default(femdem_scene *sc);
/* The reference implementation's rule on a scene: femdem_rve_options_reference, 10
   Newton iterations, Aitken relaxation, no path, no cuts, any residual accepted. */
FEMDEM_API void femdem_scene_reference_rule(femdem_scene *sc);
/* FEMDEM_ERR_BAD_ARG with a message naming the first bad field; the solver's knobs get
   upfem_params_check's bounds. */
FEMDEM_API femdem_status femdem_scene_check(const femdem_scene *sc, femdem_error *err);
/* Builds, in *sim, the mesh, the model, the boundary conditions and the cells from the
   scene (copied): the packing is scene->packing, or loaded from scene->cell_file, or
   prepared at sigma3. A given or loaded packing whose normal stresses are not sigma3
   (within the preparation's tolerance, rve_cell_confine) is re-confined to sigma3 first,
   and the log says from what stress and in how many DEM steps; one within it is used bit
   for bit. A bad scene leaves *sim untouched; a later failure leaves it zeroed. */
FEMDEM_API femdem_status femdem_sim_init(femdem_sim *sim, const femdem_scene *sc, femdem_error *err);
/* The same from an image of femdem_sim_save: the scene must be the one that wrote it
   (its numbers are checked; file names, outputs and the log may differ). Images of this
   version (9) and of versions 7 and 8 are read (the record fields a version lacks are 0:
   version 8 has no path_jumps, path_unguarded and path_jump_max, version 7 nothing from
   path_travel on). A damaged or foreign image, or another version, is FEMDEM_ERR_BAD_FILE. */
FEMDEM_API femdem_status femdem_sim_resume(femdem_sim *sim, const femdem_scene *sc, const void *image, size_t size,
                                           femdem_error *err);
/* One load step (dt, strain_rate * dt of axial strain; a last step short of a whole one:
   what is left to final_strain, in its share of dt) and its record. Writes nothing. */
FEMDEM_API femdem_status femdem_sim_step(femdem_sim *sim, femdem_error *err);
/* Steps until final_strain; with scene.out_dir, femdem_sim_write_step at the start and
   after each step. */
FEMDEM_API femdem_status femdem_sim_run(femdem_sim *sim, femdem_error *err);
FEMDEM_API void femdem_sim_measures(const femdem_sim *sim, int point, femdem_point_measures *out);
/* The step of the largest sigma1_eff recorded so far (the first one when it repeats). */
FEMDEM_API int femdem_sim_peak_step(const femdem_sim *sim);
/* The Gauss point of history entry k (-1 entries name the weak points in turn), or -1
   when there is none (no weak points, or k out of range). */
FEMDEM_API int femdem_sim_history_point(const femdem_sim *sim, int k);
/* Everything the run needs to continue (records, per-point state, the model's state, every
   committed cell) into buf of cap bytes, its byte count to *size (may be NULL); buf ==
   NULL only reports the size. */
FEMDEM_API femdem_status femdem_sim_save(const femdem_sim *sim, void *buf, size_t cap, size_t *size,
                                         femdem_error *err);
FEMDEM_API void femdem_sim_free(femdem_sim *sim);

#ifndef FEMDEM_NO_STDIO
/* ---- the scene's files ---- */
/* femdem_sim_resume from a checkpoint file (read piece by piece, not whole). */
FEMDEM_API femdem_status femdem_sim_resume_file(femdem_sim *sim, const femdem_scene *sc, const char *path,
                                                femdem_error *err);
/* femdem_sim_save into a file, atomically (written to path.tmp, then renamed). */
FEMDEM_API femdem_status femdem_sim_save_file(const femdem_sim *sim, const char *path, femdem_error *err);
/* The files due after the last step, in scene.out_dir: the first time, the start's
   (cell.rve of a prepared or re-confined packing; after a resume, history.csv cut back to
   the checkpoint's step), and called at the start itself (femdem_sim_run does) a fresh
   run's checkpoint.bin at step 0 when checkpoint_every > 0; then the snapshots whose
   strain was reached (snap_epsX.vtk, .csv, .quads: X is the strain in percent, 4
   decimals; after a resume, one at a strain passed before the checkpoint, which the run
   that wrote it did not make, is left out), global.csv and steps.csv (rewritten whole), this step's rows of history.csv,
   and checkpoint.bin every checkpoint_every steps and at the last. Nothing without
   out_dir. */
FEMDEM_API femdem_status femdem_sim_write_step(femdem_sim *sim, femdem_error *err);
/* global.csv and steps.csv from the records so far. */
FEMDEM_API femdem_status femdem_sim_write_global(const femdem_sim *sim, femdem_error *err);
/* The fields of every Gauss point now, as snap_TAG.vtk, snap_TAG.csv and snap_TAG.quads. */
FEMDEM_API femdem_status femdem_sim_write_snapshot(const femdem_sim *sim, const char *tag, femdem_error *err);
#endif

#ifdef __cplusplus
}
#endif
#endif /* FEMDEM_H_INCLUDED */

/* ======================================================================== */
#ifdef FEMDEM_IMPLEMENTATION
#ifndef FEMDEM_IMPLEMENTATION_DONE
#define FEMDEM_IMPLEMENTATION_DONE

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#ifdef _OPENMP
#include <omp.h>
#endif
#ifdef FEMDEM_MPI
#include <mpi.h>
#ifndef FEMDEM_MPI_COMM
#define FEMDEM_MPI_COMM MPI_COMM_WORLD
#endif
#endif

#if defined(FEMDEM_MALLOC) && !defined(FEMDEM_FREE) || !defined(FEMDEM_MALLOC) && defined(FEMDEM_FREE)
#error "femdem.h: define both FEMDEM_MALLOC and FEMDEM_FREE, or neither"
#endif
#ifndef FEMDEM_MALLOC
#define FEMDEM_MALLOC(size) malloc(size)
#define FEMDEM_FREE(ptr) free(ptr)
#endif

/* states of femdem_cells.ran and .elastic (see the struct) */
enum { FEMDEM__CARRIED = 0, FEMDEM__RAN = 1, FEMDEM__STILL = 2 };
enum { FEMDEM__NO_SECANT = 0, FEMDEM__ON_SHORTCUT = 1, FEMDEM__CANDIDATE = 2 };

static femdem_status femdem__fail(femdem_error *err, femdem_status code, const char *fmt, ...)
{
    if (err) {
        va_list ap;
        va_start(ap, fmt);
        err->code = code;
        vsnprintf(err->message, sizeof err->message, fmt, ap);
        va_end(ap);
    }
    return code;
}

/* Zeroed memory of count * size bytes from FEMDEM_MALLOC, NULL on overflow or failure. */
static void *femdem__calloc(size_t count, size_t size)
{
    if (size && count > (size_t)-1 / size) return NULL;
    size_t bytes = count * size;
    if (bytes == 0) bytes = 1;
    void *p = FEMDEM_MALLOC(bytes);
    if (p) memset(p, 0, bytes);
    return p;
}

static void femdem__free(void *p)
{
    if (p) FEMDEM_FREE(p);
}

static double femdem__now(void)
{
    struct timespec ts;
    timespec_get(&ts, TIME_UTC);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

FEMDEM_API const char *femdem_status_name(femdem_status code)
{
    static const char *names[] = {
#define FEMDEM__NAME(c, text) #c,
        FEMDEM_STATUS_LIST(FEMDEM__NAME)
#undef FEMDEM__NAME
    };
    if ((int)code < 0 || code >= FEMDEM_STATUS_COUNT) return "FEMDEM_UNKNOWN_STATUS";
    return names[code];
}

/* ---- the distribution over MPI ranks (FEMDEM_MPI) ---- */

/* This process's rank and the number of ranks: 0 and 1 without FEMDEM_MPI, or outside
   MPI_Init .. MPI_Finalize. */
static void femdem__world(int *rank, int *n_ranks)
{
    *rank = 0;
    *n_ranks = 1;
#ifdef FEMDEM_MPI
    int on = 0, off = 0;
    MPI_Initialized(&on);
    MPI_Finalized(&off);
    if (on && !off) {
        MPI_Comm_rank(FEMDEM_MPI_COMM, rank);
        MPI_Comm_size(FEMDEM_MPI_COMM, n_ranks);
    }
#endif
}

static int femdem__rank(void)
{
    int rank, n;
    femdem__world(&rank, &n);
    return rank;
}

/* Collective under FEMDEM_MPI: every rank ends with the status of the lowest rank that
   failed, and its message ("rank R: ..." when R is not 0); FEMDEM_OK when none did. Without
   MPI it returns fs. */
static femdem_status femdem__agree(femdem_status fs, femdem_error *err)
{
#ifdef FEMDEM_MPI
    int rank, n;
    femdem__world(&rank, &n);
    if (n == 1) return fs;
    int mine = fs ? rank : n, first = n;
    MPI_Allreduce(&mine, &first, 1, MPI_INT, MPI_MIN, FEMDEM_MPI_COMM);
    if (first == n) return FEMDEM_OK;
    int code = (int)fs;
    char msg[512] = "";
    if (rank == first) snprintf(msg, sizeof msg, "%s", err ? err->message : femdem_status_name(fs));
    MPI_Bcast(&code, 1, MPI_INT, first, FEMDEM_MPI_COMM);
    MPI_Bcast(msg, (int)sizeof msg, MPI_CHAR, first, FEMDEM_MPI_COMM);
    if (first == 0) return femdem__fail(err, (femdem_status)code, "%s", msg);
    return femdem__fail(err, (femdem_status)code, "rank %d: %.480s", first, msg);
#else
    (void)err;
    return fs;
#endif
}

/* The rank that holds point g's cell. */
static int femdem__owner(const femdem_cells *fc, int g)
{
    int r = 0;
    if (fc->rank_points)
        while (r + 1 < fc->n_ranks && g >= fc->rank_points[r + 1]) r++;
    return r;
}

#ifdef FEMDEM_MPI
/* One point's answer to a trial as it travels between the ranks. */
typedef struct femdem__answer {
    double stress[4], tangent[16], porosity;
    long long dem_steps, count[8];
    int status, ran, qs_state, qs_moving;
} femdem__answer;

/* The counts and offsets (in bytes) of an array of `size`-byte items per point, rank by
   rank, into counts[0 .. R-1] and counts[R .. 2R-1]. */
static void femdem__counts(const femdem_cells *fc, size_t size, int *counts)
{
    for (int r = 0; r < fc->n_ranks; r++) {
        counts[r] = (int)(size * (size_t)(fc->rank_points[r + 1] - fc->rank_points[r]));
        counts[fc->n_ranks + r] = (int)(size * (size_t)fc->rank_points[r]);
    }
}

/* Every rank gets every point's entries of a per-point array (size bytes a point) from
   the points' owners. Collective. */
static void femdem__allgather(const femdem_cells *fc, void *array, size_t size)
{
    int *counts = fc->rank_points + fc->n_ranks + 1;
    femdem__counts(fc, size, counts);
    MPI_Allgatherv(MPI_IN_PLACE, 0, MPI_DATATYPE_NULL, array, counts, counts + fc->n_ranks, MPI_BYTE, FEMDEM_MPI_COMM);
}
#endif

/* The answers of a trial (stress, tangent, porosity, status and the counters of every
   point) from their owners to every rank. Collective under FEMDEM_MPI. */
static void femdem__exchange(femdem_cells *fc, double *stress, double *tangent, double *porosity)
{
#ifdef FEMDEM_MPI
    if (!fc->rank_points) return;
    double t0 = femdem__now();
    femdem__answer *a = (femdem__answer *)fc->exchange;
    bool qs = fc->opt.quasi_static;
    for (int g = fc->point_begin; g < fc->point_end; g++) {
        femdem__answer *x = &a[g];
        memcpy(x->stress, stress + 4 * (size_t)g, sizeof x->stress);
        memcpy(x->tangent, tangent + 16 * (size_t)g, sizeof x->tangent);
        x->porosity = porosity[g];
        x->dem_steps = fc->dem_steps[g];
        x->status = fc->status[g];
        x->ran = fc->ran[g];
        if (qs) {
            memcpy(x->count, fc->qs_count[g], sizeof x->count);
            x->qs_state = fc->qs_state[g];
            x->qs_moving = fc->qs_moving[g];
        }
    }
    femdem__allgather(fc, a, sizeof *a);
    for (int g = 0; g < fc->n_points; g++) {
        if (g == fc->point_begin) g = fc->point_end;
        if (g >= fc->n_points) break;
        const femdem__answer *x = &a[g];
        memcpy(stress + 4 * (size_t)g, x->stress, sizeof x->stress);
        memcpy(tangent + 16 * (size_t)g, x->tangent, sizeof x->tangent);
        porosity[g] = x->porosity;
        fc->dem_steps[g] = x->dem_steps;
        fc->status[g] = x->status;
        fc->ran[g] = x->ran;
        if (qs) {
            memcpy(fc->qs_count[g], x->count, sizeof x->count);
            fc->qs_state[g] = x->qs_state;
            fc->qs_moving[g] = x->qs_moving;
        }
    }
    fc->n_exchanges++;
    fc->exchange_bytes = (double)sizeof *a * fc->n_points;
    fc->time_exchange += femdem__now() - t0;
#else
    (void)fc;
    (void)stress;
    (void)tangent;
    (void)porosity;
#endif
}

FEMDEM_API void femdem_rve_options_reference(femdem_rve_options *opt)
{
    memset(opt, 0, sizeof *opt);
    opt->quasi_static = false;
    opt->settle_window = 50;
    opt->settle_tol = 1e-4;
    opt->settle_max = 5000;
    opt->reuse_strain = 1e-6;
    opt->tangent_refresh = 10;
    opt->warm_start = true;
    opt->packing_tol = 1e-4;
    opt->predict = false;
    opt->strain_per_step = 1e-5;
    opt->min_steps = 2;
    opt->max_steps = 1000000;
    opt->relax_steps = 0;
    opt->damping = -1;
    opt->tangent = FEMDEM_TANGENT_CONTACT;
    opt->fd_step = 1e-5;
    opt->elastic_shortcut = false;
    opt->elastic_strain = 0;
    opt->elastic_tol = 0.05;
}

FEMDEM_API void femdem_rve_options_default(femdem_rve_options *opt)
{
    femdem_rve_options_reference(opt);
    opt->quasi_static = true;
    opt->packing_tol = 1e-6;
    opt->predict = true;
    opt->settle_loose = 0.01;
    opt->strain_per_step = 2.5e-6;
    opt->tangent = FEMDEM_TANGENT_RELAXED;
}

FEMDEM_API int femdem_rve_steps(const femdem_rve_options *opt, const double dH[4])
{
    double m = 0;
    for (int k = 0; k < 4; k++)
        if (fabs(dH[k]) > m) m = fabs(dH[k]);
    double n = floor(m / opt->strain_per_step + 0.5);
    if (!(n >= opt->min_steps)) n = opt->min_steps;
    if (n > opt->max_steps) n = opt->max_steps;
    return (int)n;
}

static femdem_status femdem__check_options(const femdem_rve_options *o, femdem_error *err)
{
    if (!(isfinite(o->strain_per_step) && o->strain_per_step > 0))
        return femdem__fail(err, FEMDEM_ERR_BAD_ARG, "rve.strain_per_step = %g: must be finite and > 0", o->strain_per_step);
    if (o->min_steps < 1 || o->max_steps < o->min_steps)
        return femdem__fail(err, FEMDEM_ERR_BAD_ARG, "rve.min_steps = %d, max_steps = %d: need 1 <= min <= max",
                            o->min_steps, o->max_steps);
    if (o->relax_steps < 0) return femdem__fail(err, FEMDEM_ERR_BAD_ARG, "rve.relax_steps = %d: must be >= 0", o->relax_steps);
    if (!(isfinite(o->damping) && o->damping < 1))
        return femdem__fail(err, FEMDEM_ERR_BAD_ARG, "rve.damping = %g: must be < 1 (negative keeps the cell's)", o->damping);
    if (o->tangent != FEMDEM_TANGENT_CONTACT && o->tangent != FEMDEM_TANGENT_SECANT && o->tangent != FEMDEM_TANGENT_FD &&
        o->tangent != FEMDEM_TANGENT_RELAXED)
        return femdem__fail(err, FEMDEM_ERR_BAD_ARG, "rve.tangent = %d: FEMDEM_TANGENT_CONTACT, _SECANT, _FD or _RELAXED",
                            (int)o->tangent);
    if (o->quasi_static && (o->tangent == FEMDEM_TANGENT_SECANT || o->tangent == FEMDEM_TANGENT_FD))
        return femdem__fail(err, FEMDEM_ERR_BAD_ARG, "rve.tangent = %s needs rve.quasi_static = false",
                            o->tangent == FEMDEM_TANGENT_FD ? "FEMDEM_TANGENT_FD" : "FEMDEM_TANGENT_SECANT");
    if (!o->quasi_static && o->tangent == FEMDEM_TANGENT_RELAXED)
        return femdem__fail(err, FEMDEM_ERR_BAD_ARG, "rve.tangent = FEMDEM_TANGENT_RELAXED needs rve.quasi_static = true");
    if (o->quasi_static && o->relax_steps > 0)
        return femdem__fail(err, FEMDEM_ERR_BAD_ARG, "rve.relax_steps = %d needs rve.quasi_static = false (quasi-static "
                            "cells settle instead)", o->relax_steps);
    if (o->quasi_static && o->elastic_shortcut)
        return femdem__fail(err, FEMDEM_ERR_BAD_ARG, "rve.elastic_shortcut needs rve.quasi_static = false");
    if (o->settle_window < 1 || o->settle_max < o->settle_window)
        return femdem__fail(err, FEMDEM_ERR_BAD_ARG, "rve.settle_window = %d, settle_max = %d: need 1 <= window <= max",
                            o->settle_window, o->settle_max);
    if (!(isfinite(o->settle_tol) && o->settle_tol > 0 && o->settle_tol < 1))
        return femdem__fail(err, FEMDEM_ERR_BAD_ARG, "rve.settle_tol = %g: must be in (0, 1)", o->settle_tol);
    if (!(isfinite(o->settle_loose) && o->settle_loose >= 0 && o->settle_loose <= 1))
        return femdem__fail(err, FEMDEM_ERR_BAD_ARG, "rve.settle_loose = %g: must be in [0, 1]", o->settle_loose);
    if (!(isfinite(o->packing_tol) && o->packing_tol > 0 && o->packing_tol < 1))
        return femdem__fail(err, FEMDEM_ERR_BAD_ARG, "rve.packing_tol = %g: must be in (0, 1)", o->packing_tol);
    if (!(isfinite(o->reuse_strain) && o->reuse_strain >= 0 && o->reuse_strain < 0.01))
        return femdem__fail(err, FEMDEM_ERR_BAD_ARG, "rve.reuse_strain = %g: must be in [0, 0.01)", o->reuse_strain);
    if (o->tangent_refresh < 1)
        return femdem__fail(err, FEMDEM_ERR_BAD_ARG, "rve.tangent_refresh = %d: must be >= 1", o->tangent_refresh);
    if (!(isfinite(o->fd_step) && o->fd_step > 0 && o->fd_step < 0.01))
        return femdem__fail(err, FEMDEM_ERR_BAD_ARG, "rve.fd_step = %g: must be in (0, 0.01)", o->fd_step);
    if (!(isfinite(o->elastic_strain) && o->elastic_strain >= 0 && o->elastic_strain < 0.1))
        return femdem__fail(err, FEMDEM_ERR_BAD_ARG, "rve.elastic_strain = %g: must be in [0, 0.1)", o->elastic_strain);
    if (!(isfinite(o->elastic_tol) && o->elastic_tol > 0))
        return femdem__fail(err, FEMDEM_ERR_BAD_ARG, "rve.elastic_tol = %g: must be finite and > 0", o->elastic_tol);
    return FEMDEM_OK;
}

/* ---- the cells as a material ---- */

FEMDEM_API void femdem_cells_free(femdem_cells *fc)
{
    if (!fc) return;
    if (fc->storage)
        for (int k = 0; k < 2 * fc->n_points; k++) rve_cell_free(&fc->storage[k]);
    if (fc->scratch)
        for (int k = 0; k < fc->n_scratch; k++) rve_cell_free(&fc->scratch[k]);
    if (fc->marked)
        for (int k = 0; k < fc->n_points; k++) rve_cell_free(&fc->marked[k]);
    femdem__free(fc->scratch);
    femdem__free(fc->marked);
    femdem__free(fc->mark_d);
    femdem__free(fc->mark_i);
    femdem__free(fc->storage);
    femdem__free(fc->committed);
    femdem__free(fc->trial);
    femdem__free(fc->status);
    femdem__free(fc->message);
    femdem__free(fc->dem_steps);
    femdem__free(fc->last_dH);
    femdem__free(fc->qs_D);
    femdem__free(fc->qs_tangent_at);
    femdem__free(fc->qs_count);
    femdem__free(fc->qs_modes);
    femdem__free(fc->summary);
    femdem__free(fc->rank_points);
    femdem__free(fc->exchange);
    memset(fc, 0, sizeof *fc);
}

static int femdem__max_threads(void)
{
#ifdef _OPENMP
    return omp_get_max_threads();
#else
    return 1;
#endif
}

/* The work cells sized like the committed ones, so that the trials allocate nothing. */
static femdem_status femdem__fill_scratch(femdem_cells *fc, femdem_error *err)
{
    for (int k = 0; k < fc->n_scratch; k++) {
        rve_error re;
        if (rve_cell_copy(&fc->scratch[k], fc->committed[fc->point_begin], &re))
            return femdem__fail(err, FEMDEM_ERR_NO_MEMORY, "work cell %d: %s", k, re.message);
    }
    return FEMDEM_OK;
}

/* The arrays of n_points cells (the cells themselves still empty). */
static femdem_status femdem__cells_alloc(femdem_cells *t, int n_points, const femdem_rve_options *opt, femdem_error *err)
{
    memset(t, 0, sizeof *t);
    t->n_points = n_points;
    t->opt = *opt;
    size_t np = (size_t)n_points;
    femdem__world(&t->rank, &t->n_ranks);
    t->point_begin = 0;
    t->point_end = n_points;
#ifdef FEMDEM_MPI
    int mpi_on = 0;
    MPI_Initialized(&mpi_on);
    if (!mpi_on) return femdem__fail(err, FEMDEM_ERR_BAD_ARG, "FEMDEM_MPI build: MPI_Init has not been called");
    if (t->n_ranks > n_points)
        return femdem__fail(err, FEMDEM_ERR_BAD_ARG, "%d MPI ranks for %d Gauss points: at most one rank per point",
                            t->n_ranks, n_points);
    /* fixed contiguous blocks, as even as they can be, for the whole run */
    t->rank_points = (int *)femdem__calloc(3 * (size_t)t->n_ranks + 1, sizeof(int));
    t->exchange = (unsigned char *)femdem__calloc(np, sizeof(femdem__answer));
    if (!t->rank_points || !t->exchange) {
        femdem__free(t->rank_points);
        femdem__free(t->exchange);
        return femdem__fail(err, FEMDEM_ERR_NO_MEMORY, "exchange buffers for %d points", n_points);
    }
    for (int r = 0; r <= t->n_ranks; r++) t->rank_points[r] = (int)((long long)n_points * r / t->n_ranks);
    t->point_begin = t->rank_points[t->rank];
    t->point_end = t->rank_points[t->rank + 1];
#endif
    t->storage = (rve_cell *)femdem__calloc(2 * np, sizeof(rve_cell));
    t->committed = (rve_cell **)femdem__calloc(np, sizeof(rve_cell *));
    t->trial = (rve_cell **)femdem__calloc(np, sizeof(rve_cell *));
    t->status = (int *)femdem__calloc(3 * np, sizeof(int));
    t->message = (char (*)[512])femdem__calloc(np, sizeof *t->message);
    t->dem_steps = (long long *)femdem__calloc(np, sizeof(long long));
    t->last_dH = (double *)femdem__calloc(48 * np, sizeof(double));
    t->summary = (femdem_cell_summary *)femdem__calloc(np, sizeof *t->summary);
    if (opt->tangent == FEMDEM_TANGENT_FD) {
        t->n_scratch = femdem__max_threads();
        t->scratch = (rve_cell *)femdem__calloc((size_t)t->n_scratch, sizeof(rve_cell));
    }
    if (opt->quasi_static) {
        t->qs_D = (double *)femdem__calloc(42 * np, sizeof(double));
        t->qs_tangent_at = (int *)femdem__calloc(4 * np, sizeof(int));
        t->qs_count = (long long (*)[8])femdem__calloc(np, sizeof *t->qs_count);
        t->marked = (rve_cell *)femdem__calloc(np, sizeof(rve_cell));
        t->mark_d = (double *)femdem__calloc(26 * np, sizeof(double));
        t->mark_i = (int *)femdem__calloc(5 * np, sizeof(int));
    }
    if (!t->storage || !t->committed || !t->trial || !t->status || !t->message || !t->dem_steps || !t->last_dH || !t->summary ||
        (t->n_scratch && !t->scratch) ||
        (opt->quasi_static && (!t->qs_D || !t->qs_tangent_at || !t->qs_count || !t->marked || !t->mark_d || !t->mark_i))) {
        femdem_cells_free(t);
        return femdem__fail(err, FEMDEM_ERR_NO_MEMORY, "cells for %d points", n_points);
    }
    t->ran = t->status + np;
    t->elastic = t->status + 2 * np;
    t->last_stress = t->last_dH + 4 * np;
    t->secant = t->last_dH + 8 * np;
    t->pending = t->last_dH + 24 * np;
    t->trial_dH = t->last_dH + 28 * np;
    t->elastic_D = t->last_dH + 32 * np;
    if (opt->quasi_static) {
        t->qs_Dc = t->qs_D + 16 * np;
        t->qs_H = t->qs_D + 32 * np;
        t->qs_s = t->qs_D + 36 * np;
        t->qs_tol = t->qs_D + 41 * np;
        t->qs_tol_now = opt->settle_tol;
        t->qs_tangent_at_c = t->qs_tangent_at + np;
        t->qs_state = t->qs_tangent_at + 2 * np;
        t->qs_moving = t->qs_tangent_at + 3 * np;
        t->qs_dirty = t->mark_i + 4 * np;
    }
    for (int g = 0; g < n_points; g++) {
        t->committed[g] = &t->storage[2 * g];
        t->trial[g] = &t->storage[2 * g + 1];
    }
    return FEMDEM_OK;
}

/* The largest |component| of a stress: what the rest check's stress scale is made of. */
static double femdem__stress_max(const double s[4])
{
    double m = 0;
    for (int i = 0; i < 4; i++) m = fmax(m, fabs(s[i]));
    return m;
}

/* The stress scale of the rest check: the largest |stress| component of the committed
   cells, at least 1 kPa. */
static void femdem__qs_rescale(femdem_cells *fc)
{
    if (!fc->opt.quasi_static) return;
    double scale = 1e3;
    for (int g = 0; g < fc->n_points; g++) scale = fmax(scale, fc->summary[g].stress_max);
    fc->qs_scale = scale;
}

/* The summaries of this rank's committed cells, then (FEMDEM_MPI) every rank's, and the
   stress scale from them. Collective under FEMDEM_MPI. */
static void femdem__summarize(femdem_cells *fc)
{
#ifdef _OPENMP
#pragma omp parallel for schedule(dynamic)
#endif
    for (int g = fc->point_begin; g < fc->point_end; g++) {
        rve_info in;
        rve_cell_info(fc->committed[g], &in);
        femdem_cell_summary *y = &fc->summary[g];
        y->stress_max = femdem__stress_max(in.stress);
        y->mean_rotation = in.mean_rotation;
        memcpy(y->F, in.F, sizeof y->F);
        y->n_broken = in.n_broken;
        y->n_initial_contacts = in.n_initial_contacts;
    }
#ifdef FEMDEM_MPI
    if (fc->rank_points) femdem__allgather(fc, fc->summary, sizeof *fc->summary);
#endif
    femdem__qs_rescale(fc);
}

static rve_settle femdem__qs_rule(const femdem_cells *fc, double tol, int max_steps)
{
    rve_settle rule = { fc->opt.settle_window, tol * fc->qs_scale, max_steps };
    return rule;
}

/* The tangent a quasi-static cell starts from: the relaxed one (the contact tangent if
   the condensation fails), or the contact tangent when the options ask for it. With
   modes != NULL the same condensation gives the predictor's fluctuation (12 per disc);
   *modes_ok says whether it did. */
static bool femdem__qs_start_tangent(const femdem_rve_options *opt, const rve_cell *cell, double D[16], double *modes,
                                     bool *modes_ok)
{
    bool relaxed = opt->tangent == FEMDEM_TANGENT_RELAXED, ok = false;
    if (relaxed || modes) {
        rve_error re;
        double Dr[16];
        ok = rve_cell_tangent_relaxed_modes(cell, Dr, NULL, modes, &re) == RVE_OK;
        for (int k = 0; k < 16 && ok; k++) ok = isfinite(Dr[k]);
        for (int k = 0; k < 12 * cell->s.n && ok && modes; k++) ok = isfinite(modes[k]);
        if (ok && relaxed) memcpy(D, Dr, sizeof Dr);
    }
    if (modes_ok) *modes_ok = ok && modes;
    if (ok && relaxed) return true;
    rve_cell_tangent(cell, D);
    return false;
}

/* Quasi-static cells: the prototype copied to base and brought to rest (at most 10
   settle_max steps; a packing still moving then is used as it is, and its first trials
   settle it further), every point's starting tangent and the stress scale. */
static femdem_status femdem__qs_packing(femdem_cells *t, const rve_cell *prototype, rve_cell *base, femdem_error *err)
{
    rve_error re;
    rve_status st = rve_cell_copy(base, prototype, &re);
    if (!st && t->opt.damping >= 0) st = rve_cell_set_damping(base, t->opt.damping, &re);
    if (st) return femdem__fail(err, st == RVE_ERR_NO_MEMORY ? FEMDEM_ERR_NO_MEMORY : FEMDEM_ERR_CELL, "packing: %s", re.message);
    double s[4];
    rve_cell_stress(base, s);
    t->qs_scale = fmax(1e3, femdem__stress_max(s));
    rve_settle rule = femdem__qs_rule(t, t->opt.packing_tol, 10 * t->opt.settle_max);
    int steps = 0;
    bool settled = false;
    if ((st = rve_cell_settle(base, &rule, &steps, &settled, &re)))
        return femdem__fail(err, FEMDEM_ERR_CELL, "packing, brought to rest: %s", re.message);
    t->total_dem_steps += steps; /* not in n_settle_steps: that is the answers' settling */
    double D[16];
    if (t->opt.predict) {
        t->qs_modes = (double *)femdem__calloc(12 * (size_t)base->s.n + 1, sizeof(double));
        if (!t->qs_modes) return femdem__fail(err, FEMDEM_ERR_NO_MEMORY, "packing: the predictor of %d discs", base->s.n);
    }
    bool modes_ok = false;
    femdem__qs_start_tangent(&t->opt, base, D, t->qs_modes, &modes_ok);
    if (!modes_ok) { /* a packing whose condensation fails runs without the predictor */
        femdem__free(t->qs_modes);
        t->qs_modes = NULL;
    }
    int broken = rve_cell_broken_bonds(base);
    for (int g = 0; g < t->n_points; g++) {
        memcpy(t->qs_Dc + 16 * (size_t)g, D, sizeof D);
        t->qs_tangent_at_c[g] = broken;
    }
    return FEMDEM_OK;
}

FEMDEM_API femdem_status femdem_cells_init(femdem_cells *fc, int n_points, const rve_cell *prototype,
                                           const double *cohesion_factor, const femdem_rve_options *opt,
                                           femdem_error *err)
{
    if (!fc || !prototype || !opt) return femdem__fail(err, FEMDEM_ERR_BAD_ARG, "cells, prototype and options must be set");
    if (n_points < 1) return femdem__fail(err, FEMDEM_ERR_BAD_ARG, "n_points = %d: must be >= 1", n_points);
    femdem_status fs = femdem__check_options(opt, err);
    if (fs) return fs;
    if (cohesion_factor)
        for (int g = 0; g < n_points; g++)
            if (!(isfinite(cohesion_factor[g]) && cohesion_factor[g] >= 0))
                return femdem__fail(err, FEMDEM_ERR_BAD_ARG, "cohesion_factor[%d] = %g: must be finite and >= 0", g,
                                    cohesion_factor[g]);
    /* built aside and moved in at the end: the struct holds no pointer into itself */
    femdem_cells t;
    fs = femdem__cells_alloc(&t, n_points, opt, err);
    if (fs) return femdem__agree(fs, err);
    const rve_cell *source = prototype;
    int last = t.point_end - 1;
    if (opt->quasi_static) {
        /* the packing at rest once (on every rank alike), in this rank's last trial cell
           (copied over below) */
        if ((fs = femdem__qs_packing(&t, prototype, t.trial[last], err))) {
            femdem_cells_free(&t);
            return femdem__agree(fs, err);
        }
        source = t.trial[last];
    }
    for (int g = t.point_begin; g < t.point_end && !fs; g++) {
        rve_error re;
        /* the trial cell of the last point is written last: the settled source until then */
        rve_status st = rve_cell_copy(t.committed[g], source, &re);
        if (!st && cohesion_factor && cohesion_factor[g] != 1.0)
            st = rve_cell_scale_cohesion(t.committed[g], cohesion_factor[g], &re);
        if (!st && opt->damping >= 0) st = rve_cell_set_damping(t.committed[g], opt->damping, &re);
        if (!st) st = rve_cell_copy(t.trial[g], t.committed[g], &re);
        if (st)
            fs = femdem__fail(err, st == RVE_ERR_NO_MEMORY ? FEMDEM_ERR_NO_MEMORY : FEMDEM_ERR_CELL,
                              "cell of Gauss point %d: %s", g, re.message);
    }
    if (!fs) fs = femdem__fill_scratch(&t, err);
    if ((fs = femdem__agree(fs, err))) {
        femdem_cells_free(&t);
        return fs;
    }
    femdem__summarize(&t);
    *fc = t;
    return FEMDEM_OK;
}

/* Runs cell by dH in `steps` DEM steps, then the options' relaxation; adds the steps run
   to *ran (read off the cell's clock: a refused increment runs none, a run that fails
   stops where it failed). */
static rve_status femdem__run_cell(rve_cell *cell, const double dH[4], int steps, const femdem_rve_options *opt,
                                   long long *ran, rve_error *re)
{
    long long at = cell->s.steps;
    rve_status st = rve_cell_deform(cell, dH, steps, re);
    if (!st && opt->relax_steps > 0) {
        const double zero[4] = { 0, 0, 0, 0 };
        st = rve_cell_deform(cell, zero, opt->relax_steps, re);
    }
    *ran += cell->s.steps - at;
    return st;
}

/* Forward-difference tangent D[4 i + k] = d sigma_i / d dH_k of the run from `from` by dH
   (stress s of that run), each column from a rerun in the work cell. */
static rve_status femdem__fd_tangent(const rve_cell *from, const double dH[4], const double s[4], int steps,
                                     const femdem_rve_options *opt, rve_cell *work, double D[16], long long *cost,
                                     rve_error *re)
{
    for (int k = 0; k < 4; k++) {
        double d[4] = { dH[0], dH[1], dH[2], dH[3] }, sk[4];
        d[k] += opt->fd_step;
        rve_status st = rve_cell_copy(work, from, re);
        if (!st) st = femdem__run_cell(work, d, steps, opt, cost, re);
        if (st) return st;
        rve_cell_stress(work, sk);
        for (int i = 0; i < 4; i++) D[4 * i + k] = (sk[i] - s[i]) / opt->fd_step;
    }
    return RVE_OK;
}

/* The shortcut's answer for point g and increment dH: stress sigma_c + D (pending + dH)
   from the committed cell's stress; porosity with the solid area kept and the cell area
   scaled by det(I + P). */
static void femdem__carry(const femdem_cells *fc, int g, const double dH[4], double s[4], double *porosity)
{
    const double *D = fc->elastic_D + 16 * (size_t)g;
    double P[4], s0[4];
    for (int k = 0; k < 4; k++) P[k] = fc->pending[4 * g + k] + dH[k];
    rve_cell_stress(fc->committed[g], s0);
    for (int i = 0; i < 4; i++) {
        s[i] = s0[i];
        for (int k = 0; k < 4; k++) s[i] += D[4 * i + k] * P[k];
    }
    double J = (1 + P[0]) * (1 + P[3]) - P[1] * P[2];
    if (porosity) *porosity = 1 - (1 - rve_cell_porosity(fc->committed[g])) / J;
}

/* The rank-one (secant) correction D += (dy - D dx) dx^T / dxdx, so that D maps the
   increment dx onto the stress change dy; dxdx = dx . dx > 0. */
static void femdem__secant_update(double D[16], const double dx[4], const double dy[4], double dxdx)
{
    for (int i = 0; i < 4; i++) {
        double r = dy[i];
        for (int k = 0; k < 4; k++) r -= D[4 * i + k] * dx[k];
        for (int k = 0; k < 4; k++) D[4 * i + k] += r * dx[k] / dxdx;
    }
}

/* Path secant: the contact tangent of `cell` corrected (rank one) so that it maps the
   increment P onto the stress change ds the cell actually gave. */
static void femdem__path_secant(const rve_cell *cell, const double P[4], const double ds[4], double D[16])
{
    rve_cell_tangent(cell, D);
    double pp = 0;
    for (int k = 0; k < 4; k++) pp += P[k] * P[k];
    if (pp > 0) femdem__secant_update(D, P, ds, pp);
}

/* A trial of point g answered by the shortcut: the path secant's stress and tangent, no
   DEM. */
static void femdem__trial_carried(femdem_cells *fc, int g, const double dH[4], bool still, double s[4], double D[16],
                                  double *porosity)
{
    femdem__carry(fc, g, dH, s, porosity);
    memcpy(D, fc->elastic_D + 16 * (size_t)g, sizeof(double) * 16);
    memcpy(fc->trial_dH + 4 * g, dH, sizeof(double) * 4);
    fc->ran[g] = still ? FEMDEM__STILL : FEMDEM__CARRIED;
    fc->status[g] = 0;
    fc->dem_steps[g] = 0;
}

/* A trial of point g by DEM: the committed cell copied to the trial one and run by dH
   (nothing to run when still), its stress and porosity, and for FEMDEM_TANGENT_FD the
   forward differences into Dfd. Counts the DEM steps spent in *cost. */
static rve_status femdem__trial_dem(femdem_cells *fc, int g, const double dH[4], bool still, rve_cell *work, double s[4],
                                    double *porosity, double Dfd[16], long long *cost, rve_error *re)
{
    const femdem_rve_options *opt = &fc->opt;
    rve_status st = rve_cell_copy(fc->trial[g], fc->committed[g], re);
    int steps = still ? 0 : femdem_rve_steps(opt, dH);
    *cost = 0;
    if (!st && !still) st = femdem__run_cell(fc->trial[g], dH, steps, opt, cost, re);
    fc->ran[g] = still ? FEMDEM__STILL : FEMDEM__RAN;
    if (!st) {
        rve_cell_stress(fc->trial[g], s);
        *porosity = rve_cell_porosity(fc->trial[g]);
    }
    if (!st && !still && opt->tangent == FEMDEM_TANGENT_FD) {
        st = femdem__fd_tangent(fc->committed[g], dH, s, steps, opt, work, Dfd, cost, re);
    }
    return st;
}

/* Broyden: D += (y - D s) s^T / (s^T s) for the pair (previous trial, this one) of point
   g; the first trial of a step pairs with the committed state (dH = 0). */
static void femdem__broyden(femdem_cells *fc, int g, const double dH[4], const double s[4], double D[16])
{
    double *Ds = fc->secant + 16 * g, *pdH = fc->last_dH + 4 * g, *ps = fc->last_stress + 4 * g;
    if (fc->n_trials == 0) {
        rve_cell_tangent(fc->trial[g], Ds);
        memset(pdH, 0, sizeof(double) * 4);
        rve_cell_stress(fc->committed[g], ps);
    }
    double sv[4], y[4], ss = 0, hh = 0;
    for (int k = 0; k < 4; k++) {
        sv[k] = dH[k] - pdH[k];
        y[k] = s[k] - ps[k];
        ss += sv[k] * sv[k];
        hh += dH[k] * dH[k];
    }
    /* pairs closer than round-off of the increments carry no slope */
    if (ss > 1e-12 * hh && ss > 0) femdem__secant_update(Ds, sv, y, ss);
    memcpy(D, Ds, sizeof(double) * 16);
    memcpy(pdH, dH, sizeof(double) * 4);
    memcpy(ps, s, sizeof(double) * 4);
}

/* The tangent of point g's DEM trial, as the options ask (see femdem_tangent); a still
   trial hands over the contact tangent. */
static void femdem__trial_tangent(femdem_cells *fc, int g, const double dH[4], const double s[4], bool still,
                                  const double Dfd[16], double D[16])
{
    femdem_tangent kind = still ? FEMDEM_TANGENT_CONTACT : fc->opt.tangent;
    if (kind == FEMDEM_TANGENT_FD) memcpy(D, Dfd, sizeof(double) * 16);
    else if (kind == FEMDEM_TANGENT_SECANT) femdem__broyden(fc, g, dH, s, D);
    else rve_cell_tangent(fc->trial[g], D);
}

/* One point's trial: the shortcut's answer when it carries the cell, else DEM and the
   tangent. Writes only the point's own slots. */
static void femdem__point_trial(femdem_cells *fc, int g, const double dH[4], double dt, rve_cell *work, double s[4],
                                double D[16], double *porosity)
{
    /* no time and no deformation (the model's initial read-out): nothing to step, and
       nothing for a commit to change */
    bool still = dt == 0 && dH[0] == 0 && dH[1] == 0 && dH[2] == 0 && dH[3] == 0;
    if (fc->opt.elastic_shortcut && fc->elastic[g] == FEMDEM__ON_SHORTCUT) {
        femdem__trial_carried(fc, g, dH, still, s, D, porosity);
        return;
    }
    rve_error re;
    re.message[0] = 0;
    double Dfd[16];
    long long cost = 0;
    rve_status st = femdem__trial_dem(fc, g, dH, still, work, s, porosity, Dfd, &cost, &re);
    fc->status[g] = (int)st;
    fc->dem_steps[g] = cost;
    if (st) {
        snprintf(fc->message[g], sizeof fc->message[g], "%s", re.message);
        return;
    }
    memcpy(fc->trial_dH + 4 * g, dH, sizeof(double) * 4);
    femdem__trial_tangent(fc, g, dH, s, still, Dfd, D);
}

/* ---- quasi-static cells ---- */

/* Point g's trial cell deformed by inc and brought to rest; the DEM steps, the answer and
   whether it settled go to the point's counters. */
static rve_status femdem__qs_run(femdem_cells *fc, int g, const double inc[4], rve_error *re)
{
    long long *count = fc->qs_count[g];
    int steps = femdem_rve_steps(&fc->opt, inc);
    /* the steps run, read off the cell's clock: an increment the cell refuses runs none, a
       run that fails stops where it failed */
    long long at = fc->trial[g]->s.steps;
    rve_status st = fc->qs_modes ? rve_cell_deform_predicted(fc->trial[g], inc, steps, fc->qs_modes, re)
                                 : rve_cell_deform(fc->trial[g], inc, steps, re);
    count[0] += fc->trial[g]->s.steps - at;
    if (st) return st;
    rve_settle rule = femdem__qs_rule(fc, fc->qs_tol_now, fc->opt.settle_max);
    int settle_steps = 0; /* the steps run, also when one blew up */
    bool settled = false;
    st = rve_cell_settle(fc->trial[g], &rule, &settle_steps, &settled, re);
    count[1] += settle_steps;
    count[2]++;
    fc->qs_moving[g] = !settled;
    fc->qs_tol[g] = fc->qs_tol_now;
    return st;
}

/* Point g's tangent after a settled answer s to the increment dH (see FEMDEM_TANGENT_RELAXED). */
static void femdem__qs_tangent(femdem_cells *fc, int g, const double dH[4], const double s[4], bool first)
{
    rve_cell *t = fc->trial[g], *c = fc->committed[g];
    double *D = fc->qs_D + 16 * (size_t)g;
    if (fc->opt.tangent != FEMDEM_TANGENT_RELAXED) {
        rve_cell_tangent(t, D);
        return;
    }
    int broken = rve_cell_broken_bonds(t);
    if (broken - fc->qs_tangent_at[g] >= fc->opt.tangent_refresh) {
        double Dn[16];
        fc->qs_tangent_at[g] = broken;
        if (femdem__qs_start_tangent(&fc->opt, t, Dn, NULL, NULL)) {
            memcpy(D, Dn, sizeof Dn);
            fc->qs_count[g][4]++;
        }
        return;
    }
    /* rank-one correction along the step's first increment, unless bonds broke in it
       (a jump is no slope) or it is too small to be measured against the rest check */
    double m = 0, hh = 0, ds[4];
    for (int k = 0; k < 4; k++) {
        m = fmax(m, fabs(dH[k]));
        hh += dH[k] * dH[k];
    }
    if (!first || m < 1e-5 || broken != rve_cell_broken_bonds(c)) return;
    rve_cell_stress(c, ds);
    for (int i = 0; i < 4; i++) ds[i] = s[i] - ds[i];
    femdem__secant_update(D, dH, ds, hh);
}

/* What point g's quasi-static trial by dH does: run from the committed cell (the whole dH),
   go on from the trial cell's last answer (inc = dH less that answer's increment), or
   reuse that answer. The trial and the refusal before it (femdem__increment_refused) ask
   this one rule. */
enum { FEMDEM__QS_FROM_COMMITTED, FEMDEM__QS_FROM_ANSWER, FEMDEM__QS_REUSE };
static int femdem__qs_plan(const femdem_cells *fc, int g, const double dH[4], double inc[4])
{
    if (fc->qs_state[g] != 1) return FEMDEM__QS_FROM_COMMITTED;
    const double *H = fc->qs_H + 4 * (size_t)g;
    double moved = 0;
    for (int k = 0; k < 4; k++) {
        inc[k] = dH[k] - H[k];
        moved = fmax(moved, fabs(inc[k]));
    }
    /* cold trials start again from the committed cell; one still settling goes on */
    if (!fc->opt.warm_start && moved > fc->opt.reuse_strain) return FEMDEM__QS_FROM_COMMITTED;
    if (moved <= fc->opt.reuse_strain && !fc->qs_moving[g] && fc->qs_tol[g] <= fc->qs_tol_now) return FEMDEM__QS_REUSE;
    return FEMDEM__QS_FROM_ANSWER;
}

/* One point's quasi-static trial (see femdem_rve_options). Writes only the point's slots. */
static void femdem__qs_point_trial(femdem_cells *fc, int g, const double dH[4], double s[4], double D[16],
                                   double *porosity)
{
    long long *count = fc->qs_count[g];
    double *H = fc->qs_H + 4 * (size_t)g, *answer = fc->qs_s + 5 * (size_t)g;
    const double *Dg = fc->qs_D + 16 * (size_t)g;
    memset(count, 0, sizeof fc->qs_count[g]);
    fc->status[g] = 0;
    fc->dem_steps[g] = 0;
    rve_error re;
    re.message[0] = 0;
    rve_status st;
    double inc[4] = { 0, 0, 0, 0 }; /* since the trial cell's last answer */
    int plan = femdem__qs_plan(fc, g, dH, inc);
    bool first = plan == FEMDEM__QS_FROM_COMMITTED;
    if (first) {
        if (dH[0] == 0 && dH[1] == 0 && dH[2] == 0 && dH[3] == 0) {
            /* no deformation: the committed cell at rest is the answer, nothing to commit */
            rve_cell_stress(fc->committed[g], s);
            *porosity = rve_cell_porosity(fc->committed[g]);
            memcpy(D, Dg, sizeof(double) * 16);
            fc->qs_state[g] = 2;
            fc->qs_moving[g] = 0;
            fc->ran[g] = FEMDEM__STILL;
            return;
        }
        fc->qs_dirty[g] = 1;
        st = rve_cell_copy(fc->trial[g], fc->committed[g], &re);
        if (!st) st = femdem__qs_run(fc, g, dH, &re);
    } else {
        if (plan == FEMDEM__QS_REUSE) {
            memcpy(s, answer, sizeof(double) * 4);
            *porosity = answer[4];
            memcpy(D, Dg, sizeof(double) * 16);
            count[3] = 1;
            count[7] = fc->qs_tol[g] > fc->opt.settle_tol;
            fc->ran[g] = FEMDEM__RAN;
            return;
        }
        fc->qs_dirty[g] = 1;
        st = femdem__qs_run(fc, g, inc, &re);
    }
    fc->ran[g] = FEMDEM__RAN;
    fc->qs_state[g] = 1;
    fc->dem_steps[g] = count[0] + count[1];
    if (st) {
        fc->status[g] = (int)st;
        fc->qs_state[g] = 0;
        snprintf(fc->message[g], sizeof fc->message[g], "%s", re.message);
        return;
    }
    memcpy(H, dH, sizeof(double) * 4);
    count[7] = fc->qs_tol[g] > fc->opt.settle_tol;
    if (rve_cell_broken_bonds(fc->trial[g]) > rve_cell_broken_bonds(fc->committed[g])) {
        count[5] = 1;
        count[6] = count[1];
    }
    rve_cell_stress(fc->trial[g], s);
    *porosity = rve_cell_porosity(fc->trial[g]);
    memcpy(answer, s, sizeof(double) * 4);
    answer[4] = *porosity;
    femdem__qs_tangent(fc, g, dH, s, first);
    memcpy(D, Dg, sizeof(double) * 16);
}

/* A new try of a step: every trial cell starts again from its committed state, with the
   committed tangent. */
static void femdem__cells_begin(void *user)
{
    femdem_cells *fc = (femdem_cells *)user;
    if (!fc->opt.quasi_static) return;
    size_t np = (size_t)fc->n_points;
    memset(fc->qs_state, 0, sizeof(int) * np);
    memset(fc->qs_moving, 0, sizeof(int) * np);
    memcpy(fc->qs_D, fc->qs_Dc, sizeof(double) * 16 * np);
    memcpy(fc->qs_tangent_at, fc->qs_tangent_at_c, sizeof(int) * np);
}

static int femdem__cells_unsettled(void *user)
{
    const femdem_cells *fc = (const femdem_cells *)user;
    int n = 0;
    if (fc->opt.quasi_static)
        for (int g = 0; g < fc->n_points; g++) n += fc->qs_state[g] == 1 && (fc->qs_moving[g] || fc->qs_count[g][7]);
    return n;
}

/* The rest tolerance of the next trial from the force residual Newton's last trial left
   (rve.settle_loose; r < 0: none, the try's first trial). */
static void femdem__cells_residual(void *user, double r)
{
    femdem_cells *fc = (femdem_cells *)user;
    double tight = fc->opt.settle_tol, loose = fc->opt.settle_loose * r;
    fc->qs_tol_now = r < 0 || !(loose > tight) ? tight : fmin(loose, 100 * tight);
}

/* material.mark: the trial cells and what the next trial reads of them, kept as they are
   (the cells copied where a trial changed them since; a cell that holds no answer of this
   try is never read back). */
static upfem_status femdem__cells_mark(void *user, upfem_error *err)
{
    femdem_cells *fc = (femdem_cells *)user;
    if (!fc->opt.quasi_static) return UPFEM_OK;
    size_t np = (size_t)fc->n_points;
    int failed = -1;
#ifdef _OPENMP
#pragma omp parallel for schedule(dynamic) reduction(max : failed)
#endif
    for (int g = fc->point_begin; g < fc->point_end; g++)
        if (fc->qs_dirty[g] && fc->qs_state[g] == 1) {
            rve_error re;
            if (rve_cell_copy(&fc->marked[g], fc->trial[g], &re)) failed = g > failed ? g : failed;
            else fc->qs_dirty[g] = 0;
        }
#ifdef FEMDEM_MPI
    if (fc->rank_points) MPI_Allreduce(MPI_IN_PLACE, &failed, 1, MPI_INT, MPI_MAX, FEMDEM_MPI_COMM);
#endif
    if (failed >= 0) {
        if (err) {
            err->code = UPFEM_ERR_MATERIAL;
            snprintf(err->message, sizeof err->message, "Gauss point %d: no memory to keep its cell at the solver's mark",
                     failed);
        }
        return UPFEM_ERR_MATERIAL;
    }
    for (size_t g = 0; g < np; g++) {
        double *d = fc->mark_d + 26 * g;
        int *i = fc->mark_i + 4 * g;
        memcpy(d, fc->qs_D + 16 * g, sizeof(double) * 16);
        memcpy(d + 16, fc->qs_H + 4 * g, sizeof(double) * 4);
        memcpy(d + 20, fc->qs_s + 5 * g, sizeof(double) * 5);
        d[25] = fc->qs_tol[g];
        i[0] = fc->qs_state[g];
        i[1] = fc->qs_moving[g];
        i[2] = fc->qs_tangent_at[g];
        i[3] = fc->ran[g];
    }
    return UPFEM_OK;
}

/* material.restore: the trial cells as they were at the mark. */
static void femdem__cells_restore(void *user)
{
    femdem_cells *fc = (femdem_cells *)user;
    if (!fc->opt.quasi_static) return;
    size_t np = (size_t)fc->n_points;
    for (size_t g = 0; g < np; g++) {
        const double *d = fc->mark_d + 26 * g;
        const int *i = fc->mark_i + 4 * g;
        memcpy(fc->qs_D + 16 * g, d, sizeof(double) * 16);
        memcpy(fc->qs_H + 4 * g, d + 16, sizeof(double) * 4);
        memcpy(fc->qs_s + 5 * g, d + 20, sizeof(double) * 5);
        fc->qs_tol[g] = d[25];
        fc->qs_state[g] = i[0];
        fc->qs_moving[g] = i[1];
        fc->qs_tangent_at[g] = i[2];
        fc->ran[g] = i[3];
    }
    /* a cell that held the mark's answer and changed since is copied back; any other one is
       started again from its committed cell by its next trial (its state is not 1) */
#ifdef _OPENMP
#pragma omp parallel for schedule(dynamic)
#endif
    for (int g = fc->point_begin; g < fc->point_end; g++) {
        if (fc->qs_dirty[g] && fc->qs_state[g] == 1) {
            rve_error re;
            /* should the copy find no memory, the point starts again from its committed cell */
            if (rve_cell_copy(fc->trial[g], &fc->marked[g], &re)) fc->qs_state[g] = 0;
        }
        fc->qs_dirty[g] = 0;
    }
#ifdef FEMDEM_MPI
    if (fc->rank_points) femdem__allgather(fc, fc->qs_state, sizeof(int));
#endif
}

/* The lowest failing point of the last evaluation as the solver's error. */
static upfem_status femdem__report(const femdem_cells *fc, const char *stage, upfem_error *err)
{
    for (int g = 0; g < fc->n_points; g++)
        if (fc->status[g]) {
            int owner = femdem__owner(fc, g);
            char where[32] = "";
#ifdef FEMDEM_MPI
            /* the statuses are every rank's alike: each takes the message from the owner */
            if (fc->rank_points) MPI_Bcast(fc->message[g], (int)sizeof fc->message[g], MPI_CHAR, owner, FEMDEM_MPI_COMM);
#endif
            if (fc->n_ranks > 1) snprintf(where, sizeof where, ", rank %d", owner);
            if (err) {
                err->code = UPFEM_ERR_MATERIAL;
                snprintf(err->message, sizeof err->message, "Gauss point %d (element %d%s)%s: %s: %s", g, g / 4, where,
                         stage, rve_status_name((rve_status)fc->status[g]), fc->message[g]);
            }
            return UPFEM_ERR_MATERIAL;
        }
    return UPFEM_OK;
}

/* Whether point g's cell would refuse the trial increment dH before running a DEM step
   (the cells take increments with every |component| < 1): the increment it would apply,
   the whole dH from the committed cell or, going on from its last answer, the difference;
   a reused answer and a cell carried by the elastic shortcut apply none. *largest: that
   increment's largest |component| (not finite when one is not); *from_answer: whether it is
   the difference. */
static bool femdem__increment_refused(const femdem_cells *fc, int g, const double dH[4], double *largest,
                                      bool *from_answer)
{
    double inc[4];
    bool first = true;
    *largest = 0;
    *from_answer = false;
    if (fc->opt.quasi_static) {
        int plan = femdem__qs_plan(fc, g, dH, inc);
        if (plan == FEMDEM__QS_REUSE) return false;
        first = plan == FEMDEM__QS_FROM_COMMITTED;
    } else if (fc->opt.elastic_shortcut && fc->elastic[g] == FEMDEM__ON_SHORTCUT)
        return false;
    const double *a = first ? dH : inc;
    *from_answer = !first;
    for (int k = 0; k < 4; k++) {
        if (!isfinite(a[k])) {
            *largest = fabs(a[k]);
            return true;
        }
        *largest = fmax(*largest, fabs(a[k]));
    }
    return !(*largest < 1.0);
}

static upfem_status femdem__cells_trial(void *user, int n, const double *grad_du, double dt, double *stress,
                                        double *tangent, double *porosity, upfem_error *err)
{
    femdem_cells *fc = (femdem_cells *)user;
    if (n != fc->n_points) {
        if (err) {
            err->code = UPFEM_ERR_MATERIAL;
            snprintf(err->message, sizeof err->message, "cells: %d points, asked for %d", fc->n_points, n);
        }
        return UPFEM_ERR_MATERIAL;
    }
    /* A point whose cell refuses its increment fails the trial whatever the others answer:
       the trial is refused before any cell runs (the others would run until they answer
       or fail too: millions of cell-steps for a trial that cannot succeed). Each rank looks
       at its own points; all take the lowest. */
    int refused = fc->n_points;
    double largest = 0;
    bool from_answer = false;
    for (int g = fc->point_begin; g < fc->point_end && refused == fc->n_points; g++)
        if (femdem__increment_refused(fc, g, grad_du + 4 * g, &largest, &from_answer)) refused = g;
#ifdef FEMDEM_MPI
    if (fc->rank_points) MPI_Allreduce(MPI_IN_PLACE, &refused, 1, MPI_INT, MPI_MIN, FEMDEM_MPI_COMM);
#endif
    if (refused < fc->n_points) {
#ifdef FEMDEM_MPI
        /* the owner's words (qs_H and qs_tol are whole on the owner only): its lowest
           refused point is the lowest of all */
        if (fc->rank_points) {
            double word[2] = { largest, from_answer };
            MPI_Bcast(word, 2, MPI_DOUBLE, femdem__owner(fc, refused), FEMDEM_MPI_COMM);
            largest = word[0];
            from_answer = word[1] != 0;
        }
#endif
        if (err) {
            err->code = UPFEM_ERR_MATERIAL;
            snprintf(err->message, sizeof err->message,
                     "Gauss point %d (element %d): its cell's increment (largest |dH| %g, %s) is past what a cell takes "
                     "(|dH| < 1): the trial refused before any cell ran",
                     refused, refused / 4, largest, from_answer ? "from its last answer" : "from the committed cell");
        }
        fc->n_trials++;
        fc->n_refused++;
        fc->trial_valid = false;
        return UPFEM_ERR_MATERIAL;
    }
    double t0 = femdem__now();
    int n_threads = femdem__max_threads();
    if (fc->n_scratch && n_threads > fc->n_scratch) n_threads = fc->n_scratch;
    /* each point writes only its own slots; the order of evaluation cannot change a bit */
#ifdef _OPENMP
#pragma omp parallel for schedule(dynamic) num_threads(n_threads)
#endif
    for (int g = fc->point_begin; g < fc->point_end; g++) {
        int tid = 0;
#ifdef _OPENMP
        tid = omp_get_thread_num();
#endif
        rve_cell *work = fc->scratch ? &fc->scratch[tid] : NULL;
        if (fc->opt.quasi_static) femdem__qs_point_trial(fc, g, grad_du + 4 * g, stress + 4 * g, tangent + 16 * g, porosity + g);
        else femdem__point_trial(fc, g, grad_du + 4 * g, dt, work, stress + 4 * g, tangent + 16 * g, porosity + g);
    }
    femdem__exchange(fc, stress, tangent, porosity);
    fc->n_trials++;
    fc->time_dem += femdem__now() - t0;
    for (int g = 0; g < n; g++) fc->total_dem_steps += fc->dem_steps[g];
    if (fc->opt.quasi_static)
        for (int g = 0; g < n; g++) {
            const long long *c = fc->qs_count[g];
            fc->n_settle_steps += c[1];
            fc->n_answers += c[2];
            fc->n_capped += c[2] ? fc->qs_moving[g] : 0;
            fc->n_reused += c[3];
            fc->n_relaxed += c[4];
            fc->n_failing += c[5];
            fc->n_failing_settle += c[6];
        }
    upfem_status st = femdem__report(fc, "", err);
    fc->trial_valid = st == UPFEM_OK;
    return st;
}

/* The elastic shortcut at the end of a step, for point g whose last trial is in place:
   a carried cell runs DEM over its accumulated increment (once) when it is due, and the
   prediction is checked; a cell that ran DEM gets a new path secant, which the next step
   must confirm before the cell is carried. counts: carried, kept, left, DEM steps. */
static rve_status femdem__shortcut_commit(femdem_cells *fc, int g, rve_error *re, long long counts[4])
{
    const femdem_rve_options *opt = &fc->opt;
    double *pend = fc->pending + 4 * g, *D = fc->elastic_D + 16 * (size_t)g;
    const double *dH = fc->trial_dH + 4 * g;
    rve_cell *c = fc->committed[g], *t = fc->trial[g];
    if (fc->ran[g] == FEMDEM__STILL) return RVE_OK; /* the cell and its shortcut state stay */
    double s0[4], s1[4], pred[4], P[4], m = 0;
    rve_cell_stress(c, s0);
    for (int k = 0; k < 4; k++) {
        P[k] = (fc->ran[g] ? 0 : pend[k]) + dH[k];
        if (fabs(P[k]) > m) m = fabs(P[k]);
    }
    int el = fc->elastic[g];
    if (fc->ran[g] == FEMDEM__CARRIED) {
        counts[0]++;
        if (m <= opt->elastic_strain) {
            memcpy(pend, P, sizeof P);
            return RVE_OK;
        }
        femdem__carry(fc, g, dH, pred, NULL);
        int steps = femdem_rve_steps(opt, P);
        rve_status st = rve_cell_copy(t, c, re);
        if (!st) st = femdem__run_cell(t, P, steps, opt, &counts[3], re);
        if (st) return st;
        fc->ran[g] = FEMDEM__RAN;
    } else if (el == FEMDEM__CANDIDATE) {
        for (int i = 0; i < 4; i++) {
            pred[i] = s0[i];
            for (int k = 0; k < 4; k++) pred[i] += D[4 * i + k] * P[k];
        }
    }
    memset(pend, 0, sizeof(double) * 4);
    rve_cell_stress(t, s1);
    bool good = false;
    if (el != FEMDEM__NO_SECANT && rve_cell_broken_bonds(t) == rve_cell_broken_bonds(c)) {
        double miss = 0, change = 0;
        for (int i = 0; i < 4; i++) {
            miss += (s1[i] - pred[i]) * (s1[i] - pred[i]);
            change += (s1[i] - s0[i]) * (s1[i] - s0[i]);
        }
        good = sqrt(miss) <= opt->elastic_tol * sqrt(change);
    }
    if (el == FEMDEM__ON_SHORTCUT) counts[good ? 1 : 2]++;
    fc->elastic[g] = good ? FEMDEM__ON_SHORTCUT : FEMDEM__CANDIDATE;
    double ds[4];
    for (int i = 0; i < 4; i++) ds[i] = s1[i] - s0[i];
    femdem__path_secant(t, P, ds, D);
    return RVE_OK;
}

static upfem_status femdem__cells_commit(void *user, int n, upfem_error *err)
{
    femdem_cells *fc = (femdem_cells *)user;
    if (n != fc->n_points || !fc->trial_valid) {
        if (err) {
            err->code = UPFEM_ERR_MATERIAL;
            snprintf(err->message, sizeof err->message, "cells: commit without a complete trial");
        }
        return UPFEM_ERR_MATERIAL;
    }
    if (fc->opt.elastic_shortcut) {
        double t0 = femdem__now();
        long long carried = 0, kept = 0, left = 0, steps = 0;
#ifdef _OPENMP
#pragma omp parallel for schedule(dynamic) reduction(+ : carried, kept, left, steps)
#endif
        for (int g = fc->point_begin; g < fc->point_end; g++) {
            rve_error re;
            long long counts[4] = { 0, 0, 0, 0 };
            fc->status[g] = (int)femdem__shortcut_commit(fc, g, &re, counts);
            if (fc->status[g]) snprintf(fc->message[g], sizeof fc->message[g], "%s", re.message);
            carried += counts[0];
            kept += counts[1];
            left += counts[2];
            steps += counts[3];
        }
#ifdef FEMDEM_MPI
        if (fc->rank_points) {
            long long sums[4] = { carried, kept, left, steps }, all[4];
            MPI_Allreduce(sums, all, 4, MPI_LONG_LONG, MPI_SUM, FEMDEM_MPI_COMM);
            carried = all[0];
            kept = all[1];
            left = all[2];
            steps = all[3];
            femdem__allgather(fc, fc->status, sizeof(int));
        }
#endif
        fc->total_dem_steps += steps;
        fc->time_dem += femdem__now() - t0;
        upfem_status st = femdem__report(fc, ", elastic shortcut", err);
        if (st) return st;
        fc->n_shortcut += carried;
        fc->n_checks += kept;
        fc->n_left += left;
    }
    /* the last trial becomes the committed state: swap, no copy (a cell carried by the
       shortcut keeps its state and the accumulated increment) */
    for (int g = fc->point_begin; g < fc->point_end; g++) {
        if (fc->ran[g] == FEMDEM__RAN) {
            rve_cell *c = fc->committed[g];
            fc->committed[g] = fc->trial[g];
            fc->trial[g] = c;
            if (fc->opt.quasi_static) {
                memcpy(fc->qs_Dc + 16 * (size_t)g, fc->qs_D + 16 * (size_t)g, sizeof(double) * 16);
                fc->qs_tangent_at_c[g] = fc->qs_tangent_at[g];
                fc->qs_state[g] = 0; /* the trial cell is the old committed one now */
            }
        }
    }
    femdem__summarize(fc);
    fc->trial_valid = false;
    fc->n_trials = 0;
    return UPFEM_OK;
}

FEMDEM_API upfem_material femdem_cells_material(femdem_cells *fc)
{
    upfem_material m = { .trial = femdem__cells_trial,
                         .commit = femdem__cells_commit,
                         .user = fc,
                         .begin = femdem__cells_begin,
                         .unsettled = femdem__cells_unsettled,
                         .residual = fc->opt.settle_loose > 0 ? femdem__cells_residual : NULL,
                         .mark = femdem__cells_mark,
                         .restore = femdem__cells_restore };
    return m;
}

static int femdem__cmp_double(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

FEMDEM_API double femdem_band_dip(int n, const double *xy, const double *value, double fraction, double *elongation)
{
    if (elongation) *elongation = 0;
    if (n < 4 || !(fraction > 0 && fraction < 1)) return NAN;
    double *sorted = (double *)femdem__calloc((size_t)n, sizeof(double));
    if (!sorted) return NAN;
    memcpy(sorted, value, sizeof(double) * (size_t)n);
    qsort(sorted, (size_t)n, sizeof(double), femdem__cmp_double);
    double thr = sorted[(int)((1 - fraction) * (n - 1))], top = sorted[n - 1];
    femdem__free(sorted);
    if (!(top > thr) || !isfinite(top)) return NAN;
    double sw = 0, mx = 0, my = 0;
    for (int g = 0; g < n; g++)
        if (value[g] > thr) {
            double w = value[g] - thr;
            sw += w;
            mx += w * xy[2 * g];
            my += w * xy[2 * g + 1];
        }
    mx /= sw;
    my /= sw;
    double cxx = 0, cyy = 0, cxy = 0;
    for (int g = 0; g < n; g++)
        if (value[g] > thr) {
            double w = value[g] - thr, dx = xy[2 * g] - mx, dy = xy[2 * g + 1] - my;
            cxx += w * dx * dx;
            cyy += w * dy * dy;
            cxy += w * dx * dy;
        }
    double a = 0.5 * atan2(2 * cxy, cxx - cyy);
    double tr = cxx + cyy, det = cxx * cyy - cxy * cxy, disc = sqrt(fmax(0, 0.25 * tr * tr - det));
    double l1 = 0.5 * tr + disc, l2 = 0.5 * tr - disc;
    if (elongation) *elongation = l2 > 0 ? sqrt(l1 / l2) : INFINITY;
    double deg = a * 180 / 3.14159265358979323846;
    if (deg <= -90) deg += 180;
    return deg;
}

FEMDEM_API void femdem_decompose(const double F[4], double *eta, double *v0, double *v1, double *gamma)
{
    /* F = R (C + S) with C + S = [[v0, gamma], [0, v1]] upper triangular: a QR
       factorisation whose first column keeps the lateral (x) fibre's direction */
    double a = atan2(F[2], F[0]);
    double c = cos(a), s = sin(a);
    *eta = a;
    *v0 = c * F[0] + s * F[2];
    *gamma = c * F[1] + s * F[3];
    *v1 = -s * F[1] + c * F[3];
}

/* ---- the scene ---- */

FEMDEM_API void femdem_scene_default(femdem_scene *sc)
{
    memset(sc, 0, sizeof *sc);
    sc->width = 0.05;
    sc->height = 0.10;
    sc->nx = 12;
    sc->ny = 20;
    sc->sigma3 = 30e6;
    sc->condition = FEMDEM_DRY;
    sc->platens = FEMDEM_SMOOTH;
    sc->strain_rate = 1e-5;
    sc->dt = 10.0;
    sc->final_strain = 0.02;
    sc->weak_points = true;
    sc->weak_factor = 0.8;
    sc->weak_at[0] = 1.0 / 3;
    sc->weak_at[1] = 0.5;
    sc->weak_at[2] = 2.0 / 3;
    sc->weak_at[3] = 0.5;
    sc->fluid_bulk_modulus = 2.2e9;
    sc->fluid_viscosity = 8.9e-4;
    sc->grain_diameter = 0.5e-3;
    sc->tortuosity = 2.5;
    rve_params_default(&sc->cell);
    femdem_rve_options_default(&sc->rve);
    sc->tol_force = 1e-3;
    sc->tol_flow = 1e-5;
    sc->max_iterations = 120;
    sc->max_cuts = 1;
    sc->accept_unconverged = true;
    sc->accept_within = 10;
    sc->relaxation = UPFEM_RELAX_ANDERSON;
    sc->path_after = 8;
    /* the path's arc, its rule and its cuts, and the line search: the model's defaults */
    upfem_params par;
    upfem_params_default(&par);
    sc->path_arc = par.path_arc;
    sc->path_max_substeps = par.path_max_substeps;
    sc->path_easy = par.path_easy;
    sc->path_grow = par.path_grow;
    sc->path_hard = par.path_hard;
    sc->path_shrink = par.path_shrink;
    sc->path_stall = par.path_stall;
    sc->path_hopeless = par.path_hopeless;
    sc->path_jump = par.path_jump;
    sc->line_search = par.line_search;
    sc->checkpoint_every = 10;
    sc->n_history = 2;
    sc->history_points[0] = -1;
    sc->history_points[1] = -1;
}

FEMDEM_API void femdem_scene_reference_rule(femdem_scene *sc)
{
    femdem_rve_options_reference(&sc->rve);
    sc->max_iterations = 10;
    sc->max_cuts = 0;
    sc->relaxation = UPFEM_RELAX_AITKEN;
    sc->path_after = 0;
    sc->accept_within = 0;
}

/* The model's parameters a scene sets; the others keep the model's defaults (the
   permeability's law and the log need the sim, and are set by its init). */
static void femdem__model_params(const femdem_scene *sc, upfem_params *par)
{
    upfem_params_default(par);
    par->dry = sc->condition == FEMDEM_DRY;
    par->fluid_bulk_modulus = sc->fluid_bulk_modulus;
    par->fluid_viscosity = sc->fluid_viscosity;
    par->tol_force = sc->tol_force;
    par->tol_flow = sc->tol_flow;
    par->max_iterations = sc->max_iterations;
    par->max_cuts = sc->max_cuts;
    par->accept_unconverged = sc->accept_unconverged;
    par->accept_within = sc->accept_within;
    par->relaxation = sc->relaxation;
    par->path_after = sc->path_after;
    par->path_arc = sc->path_arc;
    par->path_max_substeps = sc->path_max_substeps;
    par->path_easy = sc->path_easy;
    par->path_grow = sc->path_grow;
    par->path_hard = sc->path_hard;
    par->path_shrink = sc->path_shrink;
    par->path_stall = sc->path_stall;
    par->path_hopeless = sc->path_hopeless;
    par->path_jump = sc->path_jump;
    par->line_search = sc->line_search;
}

FEMDEM_API femdem_status femdem_scene_check(const femdem_scene *sc, femdem_error *err)
{
    if (!sc) return femdem__fail(err, FEMDEM_ERR_BAD_ARG, "scene is NULL");
#define FEMDEM__REQ(cond, ...) if (!(cond)) return femdem__fail(err, FEMDEM_ERR_BAD_ARG, __VA_ARGS__)
    FEMDEM__REQ(isfinite(sc->width) && sc->width > 0 && isfinite(sc->height) && sc->height > 0,
                "width = %g, height = %g m: must be finite and > 0", sc->width, sc->height);
    FEMDEM__REQ(sc->nx >= 1 && sc->ny >= 1 && sc->nx <= 1000 && sc->ny <= 1000, "mesh %dx%d: each in [1, 1000]", sc->nx, sc->ny);
    FEMDEM__REQ(isfinite(sc->sigma3) && sc->sigma3 >= 0, "sigma3 = %g Pa: must be finite and >= 0", sc->sigma3);
    FEMDEM__REQ(sc->condition >= FEMDEM_DRY && sc->condition <= FEMDEM_UNDRAINED, "condition = %d: dry, drained or undrained",
                (int)sc->condition);
    FEMDEM__REQ(sc->platens == FEMDEM_SMOOTH || sc->platens == FEMDEM_ROUGH, "platens = %d: smooth or rough", (int)sc->platens);
    FEMDEM__REQ(isfinite(sc->strain_rate) && sc->strain_rate > 0, "strain_rate = %g 1/s: must be finite and > 0", sc->strain_rate);
    FEMDEM__REQ(isfinite(sc->dt) && sc->dt > 0, "dt = %g s: must be finite and > 0", sc->dt);
    FEMDEM__REQ(isfinite(sc->final_strain) && sc->final_strain > 0 && sc->final_strain < 0.5,
                "final_strain = %g: must be in (0, 0.5)", sc->final_strain);
    FEMDEM__REQ(sc->final_strain / (sc->strain_rate * sc->dt) < 1e7, "final_strain / (strain_rate dt) = %g steps: too many",
                sc->final_strain / (sc->strain_rate * sc->dt));
    FEMDEM__REQ(isfinite(sc->weak_factor) && sc->weak_factor >= 0, "weak_factor = %g: must be finite and >= 0", sc->weak_factor);
    for (int k = 0; k < 4; k++)
        FEMDEM__REQ(sc->weak_at[k] >= 0 && sc->weak_at[k] <= 1, "weak_at[%d] = %g: a fraction of the specimen, in [0, 1]", k,
                    sc->weak_at[k]);
    FEMDEM__REQ(isfinite(sc->grain_diameter) && sc->grain_diameter > 0, "grain_diameter = %g m: must be > 0", sc->grain_diameter);
    FEMDEM__REQ(isfinite(sc->tortuosity) && sc->tortuosity > 0, "tortuosity = %g: must be > 0", sc->tortuosity);
    FEMDEM__REQ(sc->n_snapshots >= 0 && sc->n_snapshots <= FEMDEM_MAX_SNAPSHOTS, "n_snapshots = %d: in [0, %d]", sc->n_snapshots,
                FEMDEM_MAX_SNAPSHOTS);
    for (int k = 0; k < sc->n_snapshots; k++)
        FEMDEM__REQ(isfinite(sc->snapshot_strain[k]) && sc->snapshot_strain[k] >= 0, "snapshot_strain[%d] = %g", k,
                    sc->snapshot_strain[k]);
    FEMDEM__REQ(sc->n_history >= 0 && sc->n_history <= FEMDEM_MAX_HISTORY, "n_history = %d: in [0, %d]", sc->n_history,
                FEMDEM_MAX_HISTORY);
    for (int k = 0; k < sc->n_history; k++)
        FEMDEM__REQ(sc->history_points[k] >= -1 && sc->history_points[k] < 4 * sc->nx * sc->ny,
                    "history_points[%d] = %d: not a Gauss point", k, sc->history_points[k]);
    FEMDEM__REQ(sc->checkpoint_every >= 0, "checkpoint_every = %d: must be >= 0", sc->checkpoint_every);
    FEMDEM__REQ(isfinite(sc->progress_every) && sc->progress_every >= 0, "progress_every = %g s: must be finite and >= 0",
                sc->progress_every);
    FEMDEM__REQ(!(sc->packing && sc->cell_file), "packing and cell_file are both set: give one");
#ifdef FEMDEM_NO_STDIO
    FEMDEM__REQ(!sc->out_dir && !sc->cell_file, "out_dir and cell_file need files: femdem.h was built with FEMDEM_NO_STDIO");
#endif
    femdem_status st = femdem__check_options(&sc->rve, err);
    if (st) return st;
    rve_error re;
    if (!sc->cell_file && !sc->packing && rve_params_check(&sc->cell, &re))
        return femdem__fail(err, FEMDEM_ERR_BAD_ARG, "cell: %s", re.message);
    /* the solver's knobs are checked where they are used; its message names the scene's
       field, which has the params' name */
    upfem_params par;
    femdem__model_params(sc, &par);
    upfem_error ue;
    if (upfem_params_check(&par, &ue)) {
        const char *what = strncmp(ue.message, "params.", 7) ? ue.message : ue.message + 7;
        return femdem__fail(err, FEMDEM_ERR_BAD_ARG, "%s", what);
    }
#undef FEMDEM__REQ
    return FEMDEM_OK;
}

static void femdem__say(femdem_sim *sim, const char *fmt, ...)
{
    if (!sim->scene.log) return;
    char buf[800];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    sim->log_last = femdem__now();
    sim->scene.log(sim->scene.log_user, buf);
}

/* Whether a long phase's next progress line is due (scene.progress_every after the last). */
static bool femdem__progress_due(const femdem_sim *sim)
{
    double every = sim->scene.progress_every > 0 ? sim->scene.progress_every : FEMDEM_PROGRESS_SECONDS;
    return sim->scene.log && femdem__now() - sim->log_last >= every;
}

/* A long phase's messages (user = the sim): passed on when due, so that short phases stay
   quiet. */
static void femdem__phase_log(void *user, const char *message)
{
    femdem_sim *sim = (femdem_sim *)user;
    if (femdem__progress_due(sim)) femdem__say(sim, "femdem: packing: %s", message);
}

/* The model's messages (user = the sim): its Newton iterations as progress of a long step
   (when due), its step cuts, its path's sub-steps and a refused trial; its end-of-step line
   is left to the scene's own. */
static void femdem__model_log(void *user, const char *message)
{
    femdem_sim *sim = (femdem_sim *)user;
    if (!sim->scene.log) return;
    if (strstr(message, ": cut to ") || strstr(message, "path") || strstr(message, "best iterate is kept") ||
        strstr(message, "correction halved"))
        femdem__say(sim, "femdem: %s", message);
    else if (!strncmp(message, "  iteration", 11) && femdem__progress_due(sim))
        femdem__say(sim, "femdem: step %d/%d still running:%s", sim->step + 1, sim->n_steps, message + 1);
}

FEMDEM_API void femdem_sim_free(femdem_sim *sim)
{
    if (!sim) return;
    femdem_cells_free(&sim->cells);
    upfem_model_free(&sim->model);
    upfem_mesh_free(&sim->mesh);
    rve_cell_free(&sim->packing);
    femdem__free(sim->broken_prev);
    femdem__free(sim->grad_u_prev);
    femdem__free(sim->deps_v);
    femdem__free(sim->deps_q);
    femdem__free(sim->work);
    femdem__free(sim->records);
    memset(sim, 0, sizeof *sim);
}

static int femdem__nearest_point(const upfem_mesh *mesh, double x, double y)
{
    int best = 0;
    double bd = INFINITY;
    for (int g = 0; g < 4 * mesh->n_elems; g++) {
        double p[2];
        upfem_mesh_point_position(mesh, g, p);
        double d = hypot(p[0] - x, p[1] - y);
        if (d < bd) { bd = d; best = g; }
    }
    return best;
}

/* Boundary conditions of the biaxial test (paper Fig. 2a). */
static femdem_status femdem__boundary(femdem_sim *sim, femdem_error *err)
{
    const femdem_scene *sc = &sim->scene;
    upfem_model *m = &sim->model;
    const upfem_mesh *mesh = &sim->mesh;
    double W = sc->width, H = sc->height, tol = 1e-9 * (W < H ? W : H);
    upfem_error ue;
    upfem_status st = UPFEM_OK;
    int *nodes = (int *)femdem__calloc((size_t)mesh->n_nodes, sizeof(int));
    int *edges = (int *)femdem__calloc(4 * (size_t)mesh->n_elems, sizeof(int));
    if (!nodes || !edges) {
        femdem__free(nodes);
        femdem__free(edges);
        return femdem__fail(err, FEMDEM_ERR_NO_MEMORY, "boundary conditions");
    }
    /* bottom: u_y = 0; smooth: the bottom centre also u_x = 0; rough: u_x = 0 */
    int n = upfem_mesh_nodes_where(mesh, 1, 0.0, tol, nodes, mesh->n_nodes);
    if (!st) st = upfem_model_fix_nodes(m, n, nodes, 1, 0.0, &ue);
    for (int i = 0; i < n && !st; i++) {
        double x = mesh->xy[2 * nodes[i]];
        if (sc->platens == FEMDEM_ROUGH || fabs(x - W / 2) < tol) st = upfem_model_fix(m, nodes[i], 0, 0.0, &ue);
        if (!st && sc->condition == FEMDEM_DRAINED && m->has_dof[3 * nodes[i] + 2]) st = upfem_model_fix(m, nodes[i], 2, 0.0, &ue);
    }
    /* top: a rigid platen moved down; rough: no lateral displacement */
    n = upfem_mesh_nodes_where(mesh, 1, H, tol, nodes, mesh->n_nodes);
    if (!st) st = upfem_model_add_tie(m, n, nodes, 1, &sim->tie, &ue);
    if (!st) m->par.path_tie = sim->tie;
    if (!st) st = upfem_model_set_tie_displacement(m, sim->tie, 0.0, &ue);
    for (int i = 0; i < n && !st; i++) {
        if (sc->platens == FEMDEM_ROUGH) st = upfem_model_fix(m, nodes[i], 0, 0.0, &ue);
        if (!st && sc->condition == FEMDEM_DRAINED && m->has_dof[3 * nodes[i] + 2]) st = upfem_model_fix(m, nodes[i], 2, 0.0, &ue);
    }
    /* sides: confining pressure, impervious */
    for (int side = 0; side < 2 && !st; side++) {
        int ne = upfem_mesh_edges_where(mesh, 0, side ? W : 0.0, tol, edges, 4 * mesh->n_elems);
        if (sc->sigma3 > 0) st = upfem_model_add_pressure(m, ne, edges, sc->sigma3, NULL, &ue);
    }
    femdem__free(nodes);
    femdem__free(edges);
    /* the initial side pressure is in place from the start: the cells carry it already */
    if (!st) st = upfem_model_set_loads_in_place(m, &ue);
    if (st) return femdem__fail(err, FEMDEM_ERR_SOLVER, "boundary conditions: %s", ue.message);
    return FEMDEM_OK;
}

FEMDEM_API void femdem_sim_measures(const femdem_sim *sim, int g, femdem_point_measures *o)
{
    const upfem_model *m = &sim->model;
    memset(o, 0, sizeof *o);
    if (g < 0 || g >= m->n_points) return;
    /* the cell's part from its summary: under FEMDEM_MPI the cell is on one rank only */
    const femdem_cell_summary *in = &sim->cells.summary[g];
    o->x = m->point_xy[2 * g];
    o->y = m->point_xy[2 * g + 1];
    o->N_l = in->n_initial_contacts > 0 ? (double)in->n_broken / in->n_initial_contacts : 0;
    /* the one place where signs turn to the paper's compression-positive convention */
    const double *Hg = m->grad_u + 4 * g, *s = m->stress + 4 * g;
    double e11 = -Hg[0], e22 = -Hg[3], e12 = -0.5 * (Hg[1] + Hg[2]);
    o->eps_v = e11 + e22;
    o->eps_q = sqrt((e11 - e22) * (e11 - e22) + 4 * e12 * e12);
    o->theta = in->mean_rotation;
    double s11 = -s[0], s22 = -s[3], s12 = -0.5 * (s[1] + s[2]);
    o->q = sqrt((s11 - s22) * (s11 - s22) + 4 * s12 * s12);
    o->p_eff = 0.5 * (s11 + s22);
    o->p = upfem_model_point_pressure(m, g);
    o->dp = o->p - sim->records[sim->step].p_mean;
    double v[2];
    upfem_model_point_flux(m, g, v);
    o->vx = v[0];
    o->vy = v[1];
    o->deps_v = sim->deps_v[g];
    o->deps_q = sim->deps_q[g];
    o->porosity = m->porosity[g];
    femdem_decompose(in->F, &o->eta, &o->v0, &o->v1, &o->gamma);
}

/* Mean pore pressure on the top platen and on the two sides (edge integrals), for the
   effective stresses of the record. */
static void femdem__face_pressures(const femdem_sim *sim, double *p_top, double *p_side)
{
    const femdem_scene *sc = &sim->scene;
    const upfem_model *m = &sim->model;
    const upfem_mesh *mesh = &sim->mesh;
    double W = sc->width, H = sc->height, tol = 1e-9 * (W < H ? W : H);
    double pt = 0, ps = 0, l_top = 0, l_side = 0;
    if (!m->par.dry)
        for (int e = 0; e < mesh->n_elems; e++)
            for (int s = 0; s < 4; s++) {
                int a = mesh->conn[8 * e + s], b = mesh->conn[8 * e + (s + 1) % 4];
                double ya = mesh->xy[2 * a + 1], yb = mesh->xy[2 * b + 1], xa = mesh->xy[2 * a], xb = mesh->xy[2 * b];
                double len = hypot(xb - xa, yb - ya), pm = 0.5 * (m->p[a] + m->p[b]);
                if (fabs(ya - H) < tol && fabs(yb - H) < tol) { pt += pm * len; l_top += len; }
                if ((fabs(xa) < tol && fabs(xb) < tol) || (fabs(xa - W) < tol && fabs(xb - W) < tol)) {
                    ps += pm * len;
                    l_side += len;
                }
            }
    *p_top = l_top > 0 ? pt / l_top : 0;
    *p_side = l_side > 0 ? ps / l_side : 0;
}

/* Global measures of the committed state into records[step]. */
static void femdem__record(femdem_sim *sim, int step)
{
    const femdem_scene *sc = &sim->scene;
    const upfem_model *m = &sim->model;
    femdem_record *r = &sim->records[step];
    double W = sc->width, H = sc->height;
    r->step = step;
    r->eps1 = 0.0 - upfem_model_tie_value(m, sim->tie) / H; /* 0.0 - x: no "-0" in the files */
    /* mean pressure over the specimen and over the loaded faces */
    double pa = 0, area = 0;
    for (int g = 0; g < m->n_points; g++) {
        pa += m->point_w[g] * upfem_model_point_pressure(m, g);
        area += m->point_w[g];
    }
    r->p_mean = m->par.dry ? 0 : pa / area;
    double p_top, p_side;
    femdem__face_pressures(sim, &p_top, &p_side);
    double sigma1_total = -upfem_model_tie_reaction(m, sim->tie) / (W * m->par.thickness);
    r->sigma1_eff = sigma1_total - p_top;
    r->sigma3_eff = sc->sigma3 - p_side;
    long long broken = 0;
    for (int g = 0; g < m->n_points; g++) {
        int nb = sim->cells.summary[g].n_broken;
        broken += nb - sim->broken_prev[g];
        sim->broken_prev[g] = nb;
        /* increments of the step, compression positive */
        double *Hp = sim->grad_u_prev + 4 * g;
        const double *Hg = m->grad_u + 4 * g;
        double d11 = -(Hg[0] - Hp[0]), d22 = -(Hg[3] - Hp[3]), d12 = -0.5 * (Hg[1] - Hp[1] + Hg[2] - Hp[2]);
        sim->deps_v[g] = d11 + d22;
        sim->deps_q[g] = sqrt((d11 - d22) * (d11 - d22) + 4 * d12 * d12);
        memcpy(Hp, Hg, sizeof(double) * 4);
    }
    r->dip_active = step ? femdem_band_dip(m->n_points, m->point_xy, sim->deps_q, 0.1, NULL) : NAN;
    double *eq = sim->work;
    for (int g = 0; g < m->n_points; g++) {
        const double *Hg = m->grad_u + 4 * g;
        double e11 = Hg[0], e22 = Hg[3], e12 = 0.5 * (Hg[1] + Hg[2]);
        eq[g] = sqrt((e11 - e22) * (e11 - e22) + 4 * e12 * e12);
    }
    r->dip_total = step ? femdem_band_dip(m->n_points, m->point_xy, eq, 0.1, NULL) : NAN;
    r->N_g = sim->total_initial_contacts > 0 ? (double)broken / sim->total_initial_contacts : 0;
    r->newton_iters = step ? m->last.iterations : 0;
    r->converged = m->last.converged;
    r->res_force = m->last.res_force;
    r->res_flow = m->last.res_flow;
    r->cuts = m->last.cuts;
    r->time_dem = m->last.time_material;
    r->time_assembly = m->last.time_assembly;
    r->time_solve = m->last.time_solve;
    const femdem_cells *fc = &sim->cells;
    r->dem_steps = fc->total_dem_steps;
    r->settle_steps = fc->n_settle_steps;
    r->dem_answers = fc->n_answers;
    r->reused = fc->n_reused;
    r->relaxed_tangents = fc->n_relaxed;
    r->unsettled = m->last.unsettled;
    r->path_substeps = step > 0 ? m->last.path_substeps : 0;
    r->path_back = step > 0 ? m->last.path_retreat / H : 0;
    r->path_travel = step > 0 ? m->last.path_travel / H : 0;
    r->path_turns = step > 0 ? m->last.path_turns : 0;
    r->path_jumps = step > 0 ? m->last.path_jumps : 0;
    r->path_unguarded = step > 0 ? m->last.path_unguarded : 0;
    r->path_jump_max = step > 0 ? m->last.path_jump_max : 0;
    r->wall_s = sim->wall_used + (femdem__now() - sim->wall_start);
}

/* The model of the scene, built in place (it borrows sim's mesh, cells and kc), with the
   biaxial test's boundary conditions. */
static femdem_status femdem__sim_model(femdem_sim *sim, femdem_error *err)
{
    const femdem_scene *sc = &sim->scene;
    upfem_params par;
    femdem__model_params(sc, &par);
    sim->kc[0] = sc->grain_diameter;
    sim->kc[1] = sc->tortuosity;
    par.permeability_fn = upfem_kozeny_carman_fn;
    par.permeability_user = sim->kc;
    if (sc->log) {
        par.log = femdem__model_log;
        par.log_user = sim;
        par.log_iterations = true;
    }
    upfem_error ue;
    if (upfem_model_init(&sim->model, &sim->mesh, &par, femdem_cells_material(&sim->cells), &ue))
        return femdem__fail(err, FEMDEM_ERR_SOLVER, "model: %s", ue.message);
    return femdem__boundary(sim, err);
}

/* What a fresh and a resumed sim share: *sim zeroed, the scene copied, the mesh, the
   per-point arrays, the records and the weak points. */
static femdem_status femdem__sim_begin(femdem_sim *sim, const femdem_scene *sc, femdem_error *err)
{
    memset(sim, 0, sizeof *sim);
    sim->scene = *sc;
    sim->scene.packing = NULL; /* borrowed for the init call only */
    if (femdem__rank() != 0) sim->scene.log = NULL; /* one log, rank 0's */
    sim->wall_start = femdem__now();
    sim->log_last = sim->wall_start;
    sim->weak[0] = sim->weak[1] = -1;
    double n_steps = sc->final_strain / (sc->strain_rate * sc->dt);
    sim->n_steps = (int)ceil(n_steps - 1e-9);
    upfem_error ue;
    if (upfem_mesh_rectangle(&sim->mesh, sc->width, sc->height, sc->nx, sc->ny, &ue))
        return femdem__fail(err, FEMDEM_ERR_BAD_ARG, "mesh: %s", ue.message);
    size_t np = 4 * (size_t)sim->mesh.n_elems;
    sim->broken_prev = (int *)femdem__calloc(np, sizeof(int));
    sim->grad_u_prev = (double *)femdem__calloc(4 * np, sizeof(double));
    sim->deps_v = (double *)femdem__calloc(np, sizeof(double));
    sim->deps_q = (double *)femdem__calloc(np, sizeof(double));
    sim->work = (double *)femdem__calloc(np, sizeof(double));
    sim->records = (femdem_record *)femdem__calloc((size_t)sim->n_steps + 1, sizeof(femdem_record));
    if (!sim->broken_prev || !sim->grad_u_prev || !sim->deps_v || !sim->deps_q || !sim->work || !sim->records)
        return femdem__fail(err, FEMDEM_ERR_NO_MEMORY, "scene arrays for %zu points, %d steps", np, sim->n_steps);
    /* weak points: the Gauss points nearest to the two chosen places */
    if (sc->weak_points)
        for (int k = 0; k < 2; k++)
            sim->weak[k] = femdem__nearest_point(&sim->mesh, sc->weak_at[2 * k] * sc->width, sc->weak_at[2 * k + 1] * sc->height);
    return FEMDEM_OK;
}

/* A given or loaded packing brought to sigma3 (rve_cell_confine; left as it is when it
   is there already), and what was done said in the log. */
static femdem_status femdem__fit_packing(femdem_sim *sim, rve_cell *cell, long long *steps, femdem_error *err)
{
    double s3 = sim->scene.sigma3;
    rve_info before, after;
    rve_cell_info(cell, &before);
    cell->log = femdem__phase_log;
    cell->log_user = sim;
    rve_error re;
    rve_status rs = rve_cell_confine(cell, s3, steps, &re);
    cell->log = NULL;
    cell->log_user = NULL;
    double m1 = -before.stress[0] / 1e6, m2 = -before.stress[3] / 1e6;
    if (rs)
        return femdem__fail(err, rs == RVE_ERR_NO_MEMORY ? FEMDEM_ERR_NO_MEMORY : FEMDEM_ERR_CELL,
                            "packing: re-confining it from %.4g and %.4g MPa to sigma3 = %.4g MPa: %s", m1, m2, s3 / 1e6,
                            re.message);
    if (*steps == 0) return FEMDEM_OK;
    rve_cell_info(cell, &after);
    femdem__say(sim, "femdem: the packing carried %.4g and %.4g MPa, not sigma3 = %.4g MPa: re-confined to %.4g and %.4g MPa "
                     "in %lld DEM steps (%d of %d bonds broke; porosity %.4f -> %.4f)",
                m1, m2, s3 / 1e6, -after.stress[0] / 1e6, -after.stress[3] / 1e6, *steps, before.n_bonds - after.n_bonds,
                before.n_bonds, before.porosity, after.porosity);
    /* a factor of ten or more is seldom a confinement chosen on purpose */
    double mean = 0.5 * (m1 + m2) * 1e6;
    if (s3 > 0 && (!(mean > 0.1 * s3) || mean > 10 * s3))
        femdem__say(sim, "femdem: warning: the packing's mean stress %.4g Pa is %s sigma3 = %.4g Pa: a cell prepared under "
                         "another confinement or contact law?", mean, mean > s3 ? "more than 10 times" : "less than 1/10 of", s3);
    return FEMDEM_OK;
}

/* The packing every Gauss point starts from, into *cell: the scene's, loaded from its
   cell_file, or prepared at sigma3; the scene's or the loaded one brought to sigma3. A
   prepared or re-confined packing is also kept in sim->packing (cell.rve). */
static femdem_status femdem__packing(femdem_sim *sim, const femdem_scene *sc, rve_cell *cell, femdem_error *err)
{
    rve_error re;
    rve_status rs;
    bool given = sc->packing != NULL;
    if (sc->packing) {
        rs = rve_cell_copy(cell, sc->packing, &re);
#ifndef FEMDEM_NO_STDIO
    } else if (sc->cell_file) {
        given = true;
        rs = rve_cell_load_file(cell, sc->cell_file, &re);
#endif
    } else {
        rve_params p = sc->cell;
        p.confinement = sc->sigma3;
        p.log = femdem__phase_log;
        p.log_user = sim;
        femdem__say(sim, "femdem: preparing the packing at %g MPa", sc->sigma3 / 1e6);
        rs = rve_cell_prepare(cell, &p, &re);
        cell->log = NULL;
        cell->log_user = NULL;
    }
    if (rs == RVE_ERR_BAD_FILE && !sc->packing)
        return femdem__fail(err, FEMDEM_ERR_CELL, "packing: %s (cell_file must be an rve image, from rve_cell_save_file; "
                                                  "a cell in the plain exchange format is read with rve_cell_import)", re.message);
    if (rs) return femdem__fail(err, rs == RVE_ERR_NO_MEMORY ? FEMDEM_ERR_NO_MEMORY : FEMDEM_ERR_CELL, "packing: %s", re.message);
    if (given) {
        long long steps = 0;
        femdem_status fs = femdem__fit_packing(sim, cell, &steps, err);
        if (fs || steps == 0) return fs;
    }
    if (rve_cell_copy(&sim->packing, cell, &re))
        return femdem__fail(err, FEMDEM_ERR_NO_MEMORY, "packing: a copy for cell.rve: %s", re.message);
    return FEMDEM_OK;
}

/* The cells of a fresh sim: copies of the packing, the weak points' cohesion scaled. */
static femdem_status femdem__sim_cells(femdem_sim *sim, const rve_cell *packing, femdem_error *err)
{
    int np = 4 * sim->mesh.n_elems;
    double *factor = (double *)femdem__calloc((size_t)np, sizeof(double));
    if (!factor) return femdem__fail(err, FEMDEM_ERR_NO_MEMORY, "cohesion factors of %d points", np);
    for (int g = 0; g < np; g++) factor[g] = 1.0;
    for (int k = 0; k < 2; k++)
        if (sim->weak[k] >= 0) factor[sim->weak[k]] = sim->scene.weak_factor;
    femdem_status fs = femdem_cells_init(&sim->cells, np, packing, factor, &sim->scene.rve, err);
    femdem__free(factor);
    return fs;
}

FEMDEM_API femdem_status femdem_sim_init(femdem_sim *sim, const femdem_scene *sc, femdem_error *err)
{
    if (!sim) return femdem__fail(err, FEMDEM_ERR_BAD_ARG, "sim is NULL");
    femdem_status fs = femdem_scene_check(sc, err);
    if (fs) return fs;
    rve_cell packing;
    memset(&packing, 0, sizeof packing);
    fs = femdem__sim_begin(sim, sc, err);
    if (!fs) fs = femdem__packing(sim, sc, &packing, err);
    fs = femdem__agree(fs, err);
    if (!fs) fs = femdem__sim_cells(sim, &packing, err);
    rve_cell_free(&packing);
    if (!fs) fs = femdem__sim_model(sim, err);
    if (fs) {
        femdem_sim_free(sim);
        return fs;
    }
    for (int g = 0; g < sim->model.n_points; g++) {
        sim->total_initial_contacts += sim->cells.summary[g].n_initial_contacts;
        sim->broken_prev[g] = sim->cells.summary[g].n_broken;
    }
    upfem_model_update_reactions(&sim->model);
    femdem__record(sim, 0);
    sim->records[0].converged = true;
    return FEMDEM_OK;
}

FEMDEM_API int femdem_sim_peak_step(const femdem_sim *sim)
{
    int at = 0;
    for (int k = 1; k <= sim->step; k++)
        if (sim->records[k].sigma1_eff > sim->records[at].sigma1_eff) at = k;
    return at;
}

FEMDEM_API int femdem_sim_history_point(const femdem_sim *sim, int k)
{
    if (k < 0 || k >= sim->scene.n_history) return -1;
    int g = sim->scene.history_points[k];
    if (g == -1) {
        /* the -1 entries name the weak points in turn */
        int n_before = 0;
        for (int j = 0; j < k; j++) n_before += sim->scene.history_points[j] == -1;
        g = n_before < 2 ? sim->weak[n_before] : -1;
    }
    return g;
}

static void femdem__progress(femdem_sim *sim)
{
    const femdem_record *r = &sim->records[sim->step];
    const char *stage = femdem_sim_peak_step(sim) == sim->step ? "rising" : "post-peak";
    double per = sim->step > 0 ? r->wall_s / sim->step : 0;
    double eta = per * (sim->n_steps - sim->step);
    char note[96] = "";
    if (!r->converged && r->unsettled)
        snprintf(note, sizeof note, " NOT CONVERGED (force res %.1e, %d points settling)", r->res_force, r->unsettled);
    else if (!r->converged) snprintf(note, sizeof note, " NOT CONVERGED (force res %.1e)", r->res_force);
    else if (r->path_substeps)
        snprintf(note, sizeof note, " (path: %d sub-steps, back %.3f %%, travel %.3f %%, %d turns)", r->path_substeps,
                 100 * r->path_back, 100 * r->path_travel, r->path_turns);
    else if (r->cuts) snprintf(note, sizeof note, " (%d cuts)", r->cuts);
    femdem__say(sim, "step %d/%d  eps1 %.3f %%  sigma1' %.2f MPa  p %.3f MPa  N_g %.2e  %s  iters %d%s  ETA %.0f s",
                sim->step, sim->n_steps, 100 * r->eps1, r->sigma1_eff / 1e6, r->p_mean / 1e6, r->N_g, stage,
                r->newton_iters, note, eta);
}

/* Effective stresses under this fraction of sigma3: the specimen has all but liquefied. */
#define FEMDEM__LIQUEFIED 0.05

/* A step that fails after undrained compaction has raised p almost to sigma3: the message
   says so, for the residual alone does not say why. With hardly any effective stress the
   skeleton has hardly any stiffness, the platen's displacement no longer fixes a unique
   equilibrium, and Newton's residual wanders. Appends to msg (of cap bytes); nothing when
   the last committed state carries effective stress, or the scene is dry. */
static void femdem__liquefied_note(const femdem_sim *sim, char *msg, size_t cap)
{
    const femdem_scene *sc = &sim->scene;
    const femdem_record *r = &sim->records[sim->step];
    const double s1 = r->sigma1_eff, s3 = sc->sigma3 - r->p_mean, lim = FEMDEM__LIQUEFIED * sc->sigma3;
    if (sc->condition == FEMDEM_DRY || !(sc->sigma3 > 0) || !(fabs(s1) < lim && fabs(s3) < lim)) return;
    size_t n = strlen(msg);
    if (n + 1 >= cap) return;
    snprintf(msg + n, cap - n,
             "; the specimen has all but liquefied (step %d: sigma1' = %.3g MPa, sigma3 - p = %.3g MPa, sigma3 = %.3g MPa): "
             "without effective stress the skeleton has no stiffness and the quasi-static answer is not unique",
             sim->step, s1 / 1e6, s3 / 1e6, sc->sigma3 / 1e6);
}

FEMDEM_API femdem_status femdem_sim_step(femdem_sim *sim, femdem_error *err)
{
    if (!sim || !sim->records) return femdem__fail(err, FEMDEM_ERR_BAD_ARG, "sim not initialised");
    if (sim->step >= sim->n_steps) return femdem__fail(err, FEMDEM_ERR_BAD_ARG, "the scene is complete (%d steps)", sim->n_steps);
    const femdem_scene *sc = &sim->scene;
    int k = sim->step + 1;
    double eps = k * sc->strain_rate * sc->dt, dt = sc->dt;
    /* a short last step ends on final_strain; a whole one (final_strain a whole number of
       steps up to rounding, as n_steps counts them) is computed as every other step, so that
       a run's steps are those of a longer run to the bit */
    double whole = sc->final_strain / (sc->strain_rate * sc->dt);
    if (k == sim->n_steps && !(fabs(whole - sim->n_steps) <= 1e-9)) {
        eps = sc->final_strain;
        dt = sc->final_strain / sc->strain_rate - (k - 1) * sc->dt;
    }
    upfem_error ue;
    if (upfem_model_set_tie_displacement(&sim->model, sim->tie, -eps * sc->height, &ue))
        return femdem__fail(err, FEMDEM_ERR_SOLVER, "%s", ue.message);
    if (upfem_model_step(&sim->model, dt, &ue)) {
        femdem_status fs = femdem__fail(err, ue.code == UPFEM_ERR_MATERIAL ? FEMDEM_ERR_CELL : FEMDEM_ERR_SOLVER,
                                        "load step %d (eps1 = %.4f %%): %s", k, 100 * eps, ue.message);
        if (err) femdem__liquefied_note(sim, err->message, sizeof err->message);
        return fs;
    }
    sim->step = k;
    femdem__record(sim, k);
    femdem__progress(sim);
    return FEMDEM_OK;
}

FEMDEM_API femdem_status femdem_sim_run(femdem_sim *sim, femdem_error *err)
{
    if (!sim || !sim->records) return femdem__fail(err, FEMDEM_ERR_BAD_ARG, "sim not initialised");
#ifndef FEMDEM_NO_STDIO
    /* the start's files first, the step-0 checkpoint among them */
    if (!sim->files_started && sim->step == sim->start_step) {
        femdem_status fs = femdem_sim_write_step(sim, err);
        if (fs) return fs;
    }
#endif
    while (sim->step < sim->n_steps) {
        femdem_status fs = femdem_sim_step(sim, err);
#ifndef FEMDEM_NO_STDIO
        if (!fs) fs = femdem_sim_write_step(sim, err);
#endif
        if (fs) return fs;
    }
    return FEMDEM_OK;
}

/* ---- save and resume ---- */

#define FEMDEM__MAGIC 0x4b434446u /* "FDCK" */
#define FEMDEM__CKPT_VERSION 9u
#define FEMDEM__CKPT_VERSION_OLDEST 7u /* 7 and 8 are still read: their records are shorter */
#define FEMDEM__FNV_START 1469598103934665603ull

/* A record of that version: the bytes of its fields (version 7 ends before path_travel,
   version 8 before path_jumps) and its size in the image, the struct's padding included. */
static size_t femdem__record_fields(uint32_t version)
{
    if (version == 7u) return offsetof(femdem_record, path_travel);
    if (version == 8u) return offsetof(femdem_record, path_jumps);
    return sizeof(femdem_record);
}

static size_t femdem__record_bytes(uint32_t version)
{
    const size_t align = _Alignof(femdem_record);
    return (femdem__record_fields(version) + align - 1) / align * align;
}

static uint64_t femdem__fnv(uint64_t h, const void *data, size_t n)
{
    const unsigned char *p = (const unsigned char *)data;
    for (size_t i = 0; i < n; i++) { h ^= p[i]; h *= 1099511628211ull; }
    return h;
}

/* The scene's numbers that must match between the run that wrote an image and the one
   that resumes it (file names, outputs and the log may differ). */
static uint64_t femdem__scene_key(const femdem_scene *sc)
{
    double v[] = { sc->width, sc->height, (double)sc->nx, (double)sc->ny, sc->sigma3, (double)sc->condition,
                   (double)sc->platens, sc->strain_rate, sc->dt, sc->final_strain, (double)sc->weak_points, sc->weak_factor,
                   sc->weak_at[0], sc->weak_at[1], sc->weak_at[2], sc->weak_at[3], sc->fluid_bulk_modulus,
                   sc->fluid_viscosity, sc->grain_diameter, sc->tortuosity, sc->rve.strain_per_step,
                   (double)sc->rve.min_steps, (double)sc->rve.max_steps, (double)sc->rve.relax_steps, sc->rve.damping,
                   (double)sc->rve.tangent, sc->rve.fd_step, (double)sc->rve.elastic_shortcut,
                   sc->rve.elastic_strain, sc->rve.elastic_tol, sc->tol_force, sc->tol_flow, (double)sc->max_iterations,
                   (double)sc->max_cuts, (double)sc->accept_unconverged, (double)sc->relaxation,
                   (double)sc->rve.quasi_static, (double)sc->rve.settle_window, sc->rve.settle_tol,
                   (double)sc->rve.settle_max, sc->rve.reuse_strain, (double)sc->rve.tangent_refresh,
                   (double)sc->rve.warm_start, (double)sc->path_after, sc->path_arc,
                   (double)sc->path_max_substeps, sc->rve.packing_tol, (double)sc->rve.predict, (double)sc->path_stall,
                   sc->rve.settle_loose, sc->accept_within };
    uint64_t h = femdem__fnv(FEMDEM__FNV_START, v, sizeof v);
    /* knobs added since, in the key only when set: images written before them resume */
    if (sc->path_jump != 0) h = femdem__fnv(h, &sc->path_jump, sizeof sc->path_jump);
    if (sc->line_search != 0) h = femdem__fnv(h, &sc->line_search, sizeof sc->line_search);
    if (sc->path_hopeless != 0) h = femdem__fnv(h, &sc->path_hopeless, sizeof sc->path_hopeless);
    /* the path's arc rule, in the key unless it is the one images had before it was a knob */
    double arc_rule[] = { (double)sc->path_easy, sc->path_grow, (double)sc->path_hard, sc->path_shrink };
    if (!(arc_rule[0] == 3 && arc_rule[1] == 1.5 && arc_rule[2] == 6 && arc_rule[3] == 0.6))
        h = femdem__fnv(h, arc_rule, sizeof arc_rule);
    return h;
}

/* The image as a stream of bytes: only counted (a size query), written to or read from
   memory, or (stdio build) a file, piece by piece; the bytes moved go through the running
   FNV-1a checksum. */
typedef struct femdem__stream {
    unsigned char *out;       /* memory being written, or NULL */
    const unsigned char *in;  /* memory being read, or NULL */
    void *file;               /* the FILE being written or read, or NULL */
    size_t cap, pos;          /* bytes there are, bytes done */
    uint64_t hash;
    bool bad;
} femdem__stream;

static void femdem__put(femdem__stream *w, const void *p, size_t n)
{
    if (w->bad || n == 0) return;
    if (w->out) {
        if (n > w->cap - w->pos) { w->bad = true; return; }
        memcpy(w->out + w->pos, p, n);
    }
#ifndef FEMDEM_NO_STDIO
    if (w->file && n && fwrite(p, 1, n, (FILE *)w->file) != n) { w->bad = true; return; }
#endif
    if (w->out || w->file) w->hash = femdem__fnv(w->hash, p, n);
    w->pos += n;
}

static bool femdem__get(femdem__stream *r, void *p, size_t n)
{
    if (r->bad || n > r->cap - r->pos) { r->bad = true; return false; }
    if (n == 0) return true; /* p may be NULL then */
    if (r->in) memcpy(p, r->in + r->pos, n);
#ifndef FEMDEM_NO_STDIO
    else if (n && fread(p, 1, n, (FILE *)r->file) != n) { r->bad = true; return false; }
#endif
    r->hash = femdem__fnv(r->hash, p, n);
    r->pos += n;
    return true;
}

/* A run of bytes of the image. */
typedef struct femdem__block {
    void *p;
    size_t n;
} femdem__block;

#define FEMDEM__N_BLOCKS 13
#define FEMDEM__N_COUNTERS 11

/* The image's blocks after its header and scene key, in their order: the one list the
   writer and the reader both walk. ints (step, next snapshot, initial contacts, 0), wall
   and counters (the shortcut's) are the caller's. */
static void femdem__blocks(const femdem_sim *s, int ints[4], double *wall, long long counters[FEMDEM__N_COUNTERS],
                           femdem__block b[FEMDEM__N_BLOCKS])
{
    const femdem_cells *fc = &s->cells;
    size_t np = 4 * (size_t)s->mesh.n_elems, nq = s->scene.rve.quasi_static ? np : 0;
    const femdem__block list[FEMDEM__N_BLOCKS] = {
        { ints, sizeof(int) * 4 },
        { wall, sizeof *wall },
        { s->broken_prev, sizeof(int) * np },
        { s->grad_u_prev, sizeof(double) * 4 * np },
        { s->deps_v, sizeof(double) * np },
        { s->deps_q, sizeof(double) * np },
        { s->records, sizeof(femdem_record) * ((size_t)s->n_steps + 1) },
        { fc->elastic, sizeof(int) * np },
        { fc->pending, sizeof(double) * 4 * np },
        { fc->elastic_D, sizeof(double) * 16 * np },
        { counters, sizeof(long long) * FEMDEM__N_COUNTERS },
        { fc->qs_Dc, sizeof(double) * 16 * nq },
        { fc->qs_tangent_at_c, sizeof(int) * nq },
    };
    memcpy(b, list, sizeof list);
}

/* The image: header, scene key, counters, per-point arrays, records and the shortcut's
   state, then the model's state and every committed cell, each behind its byte count, and
   last the checksum of everything before it. */
static femdem_status femdem__save_to(const femdem_sim *sim, femdem__stream *w, femdem_error *err)
{
    const femdem_cells *fc = &sim->cells;
    size_t np = (size_t)sim->model.n_points;
    uint32_t hdr[4] = { FEMDEM__MAGIC, FEMDEM__CKPT_VERSION, (uint32_t)np, (uint32_t)sim->n_steps };
    uint64_t key = femdem__scene_key(&sim->scene);
    int ints[4] = { sim->step, sim->next_snapshot, sim->total_initial_contacts, 0 };
    double wall = sim->wall_used + (femdem__now() - sim->wall_start);
    long long counters[FEMDEM__N_COUNTERS] = { fc->n_shortcut, fc->n_checks,      fc->n_left,
                                               fc->total_dem_steps, fc->n_settle_steps, fc->n_answers,
                                               fc->n_reused,        fc->n_capped,      fc->n_relaxed,
                                               fc->n_failing,       fc->n_failing_settle };
    femdem__block b[FEMDEM__N_BLOCKS];
    femdem__blocks(sim, ints, &wall, counters, b);
    femdem__put(w, hdr, sizeof hdr);
    femdem__put(w, &key, sizeof key);
    for (int k = 0; k < FEMDEM__N_BLOCKS; k++) femdem__put(w, b[k].p, b[k].n);
    /* the predictor's fluctuation (from the packing, which a resume does not prepare) */
    uint64_t modes_bytes = fc->qs_modes ? sizeof(double) * 12 * (uint64_t)fc->committed[fc->point_begin]->s.n : 0;
    femdem__put(w, &modes_bytes, sizeof modes_bytes);
    if (modes_bytes) femdem__put(w, fc->qs_modes, (size_t)modes_bytes);
    /* the model's and the cells' own images through one scratch buffer; counting needs
       only their sizes (a NULL buffer asks for them) */
    size_t cap = 0, n = 0;
    upfem_model_save(&sim->model, NULL, 0, &cap, NULL);
    for (size_t g = 0; g < np; g++) {
        rve_cell_save(fc->committed[g], NULL, 0, &n, NULL);
        if (n > cap) cap = n;
    }
    unsigned char *buf = NULL;
    if (w->out || w->file) {
        buf = (unsigned char *)femdem__calloc(cap, 1);
        if (!buf) return femdem__fail(err, FEMDEM_ERR_NO_MEMORY, "save: %zu bytes of scratch", cap);
    }
    bool failed = false;
    for (long g = -1; g < (long)np && !w->bad && !failed; g++) {
        size_t got = 0;
        failed = g < 0 ? upfem_model_save(&sim->model, buf, cap, &got, NULL) != UPFEM_OK
                       : rve_cell_save(fc->committed[g], buf, cap, &got, NULL) != RVE_OK;
        uint64_t size = got;
        femdem__put(w, &size, sizeof size);
        femdem__put(w, buf, got);
    }
    femdem__free(buf);
    if (failed) return femdem__fail(err, FEMDEM_ERR_BAD_ARG, "save: a cell or the model could not be saved");
    uint64_t h = w->hash;
    femdem__put(w, &h, sizeof h);
    return FEMDEM_OK;
}

/* FEMDEM_MPI, before a save (collective): every point's saved per-point state to every
   rank, and rank 0 gets every other rank's committed cells (their images, restored into
   its empty cells: the image is the plain build's, so that a run resumes with any rank
   count). femdem__save_release frees them again. */
static femdem_status femdem__save_gather(const femdem_sim *sim, femdem_error *err)
{
    femdem_status fs = FEMDEM_OK;
#ifdef FEMDEM_MPI
    const femdem_cells *fc = &sim->cells;
    if (!fc->rank_points) return FEMDEM_OK;
    femdem__allgather(fc, fc->elastic, sizeof(int));
    femdem__allgather(fc, fc->pending, 4 * sizeof(double));
    femdem__allgather(fc, fc->elastic_D, 16 * sizeof(double));
    if (fc->opt.quasi_static) {
        femdem__allgather(fc, fc->qs_Dc, 16 * sizeof(double));
        femdem__allgather(fc, fc->qs_tangent_at_c, sizeof(int));
    }
    unsigned char *buf = NULL;
    size_t cap = 0;
    if (fc->rank == 0) {
        for (int g = fc->point_end; g < fc->n_points; g++) {
            int owner = femdem__owner(fc, g);
            uint64_t n = 0;
            MPI_Recv(&n, 1, MPI_UINT64_T, owner, 1, FEMDEM_MPI_COMM, MPI_STATUS_IGNORE);
            if (n == 0) {
                if (!fs) fs = femdem__fail(err, FEMDEM_ERR_NO_MEMORY, "save: rank %d could not send cell %d", owner, g);
                continue;
            }
            if (n > cap) {
                femdem__free(buf);
                cap = (size_t)n;
                buf = (unsigned char *)femdem__calloc(cap, 1);
                if (!buf) cap = 0;
            }
            /* the bytes come whatever happens here, and are read */
            unsigned char one;
            MPI_Recv(buf ? buf : &one, buf ? (int)n : 0, MPI_BYTE, owner, 2, FEMDEM_MPI_COMM, MPI_STATUS_IGNORE);
            rve_error re;
            if (!buf) {
                if (!fs) fs = femdem__fail(err, FEMDEM_ERR_NO_MEMORY, "save: %zu bytes for cell %d", (size_t)n, g);
            } else if (rve_cell_restore(fc->committed[g], buf, (size_t)n, &re) && !fs)
                fs = femdem__fail(err, FEMDEM_ERR_CELL, "save: cell %d from rank %d: %s", g, owner, re.message);
        }
    } else {
        for (int g = fc->point_begin; g < fc->point_end; g++) {
            size_t n = 0;
            rve_cell_save(fc->committed[g], NULL, 0, &n, NULL);
            if (n > cap) {
                femdem__free(buf);
                cap = n;
                buf = (unsigned char *)femdem__calloc(cap, 1);
                if (!buf) cap = 0;
            }
            uint64_t sent = buf && rve_cell_save(fc->committed[g], buf, cap, &n, NULL) == RVE_OK ? n : 0;
            MPI_Send(&sent, 1, MPI_UINT64_T, 0, 1, FEMDEM_MPI_COMM);
            if (sent) MPI_Send(buf, (int)sent, MPI_BYTE, 0, 2, FEMDEM_MPI_COMM);
        }
    }
    femdem__free(buf);
#else
    (void)sim;
    (void)err;
#endif
    return fs;
}

static void femdem__save_release(const femdem_sim *sim)
{
    const femdem_cells *fc = &sim->cells;
    if (!fc->rank_points || fc->rank != 0) return;
    for (int g = fc->point_end; g < fc->n_points; g++) rve_cell_free(fc->committed[g]);
}

static femdem_status femdem__sim_save_here(const femdem_sim *sim, void *buf, size_t cap, size_t *size, femdem_error *err)
{
    femdem__stream count;
    memset(&count, 0, sizeof count);
    femdem_status fs = femdem__save_to(sim, &count, err);
    if (fs) return fs;
    if (!buf) {
        if (!size) return femdem__fail(err, FEMDEM_ERR_BAD_ARG, "save: buf and size both NULL");
        *size = count.pos;
        return FEMDEM_OK;
    }
    if (cap < count.pos) return femdem__fail(err, FEMDEM_ERR_BAD_ARG, "save: buffer of %zu bytes, the image needs %zu", cap, count.pos);
    femdem__stream w;
    memset(&w, 0, sizeof w);
    w.out = (unsigned char *)buf;
    w.cap = cap;
    w.hash = FEMDEM__FNV_START;
    fs = femdem__save_to(sim, &w, err);
    if (!fs && w.bad) fs = femdem__fail(err, FEMDEM_ERR_BAD_ARG, "save: the image outgrew its %zu bytes", cap);
    if (!fs && size) *size = w.pos;
    return fs;
}

FEMDEM_API femdem_status femdem_sim_save(const femdem_sim *sim, void *buf, size_t cap, size_t *size, femdem_error *err)
{
    if (!sim || !sim->records) return femdem__fail(err, FEMDEM_ERR_BAD_ARG, "save: sim not initialised");
    if (!sim->cells.rank_points) return femdem__sim_save_here(sim, buf, cap, size, err);
    /* FEMDEM_MPI: the image is rank 0's */
    femdem_status fs = femdem__save_gather(sim, err);
    if (!fs && sim->cells.rank == 0) fs = femdem__sim_save_here(sim, buf, cap, size, err);
    else if (!fs && size) *size = 0;
    femdem__save_release(sim);
    return femdem__agree(fs, err);
}

/* The shortcut's state, the step counters and the records' flags read back: anything a
   run could not have written is refused before it is used. */
static femdem_status femdem__check_resumed(const femdem_sim *s, const int ints[4], const char *name, femdem_error *err)
{
    const femdem_cells *fc = &s->cells;
    for (int g = 0; g < fc->n_points; g++) {
        bool bad = fc->elastic[g] < 0 || fc->elastic[g] > 2;
        for (int k = 0; k < 4; k++) bad |= !(fabs(fc->pending[4 * g + k]) <= s->scene.rve.elastic_strain);
        for (int k = 0; k < 16; k++) bad |= !isfinite(fc->elastic_D[16 * g + k]);
        if (bad) return femdem__fail(err, FEMDEM_ERR_BAD_FILE, "'%s': bad shortcut state of Gauss point %d", name, g);
        if (fc->opt.quasi_static) {
            bad = fc->qs_tangent_at_c[g] < 0;
            for (int k = 0; k < 16; k++) bad |= !isfinite(fc->qs_Dc[16 * g + k]);
            if (bad) return femdem__fail(err, FEMDEM_ERR_BAD_FILE, "'%s': bad tangent of Gauss point %d", name, g);
        }
    }
    if (ints[0] < 0 || ints[0] > s->n_steps || ints[1] < 0 || ints[1] > FEMDEM_MAX_SNAPSHOTS)
        return femdem__fail(err, FEMDEM_ERR_BAD_FILE, "'%s': bad step counters", name);
    for (int k = 0; k <= s->n_steps; k++) {
        /* the flag's byte as stored: only 0 or 1 may be read as a bool */
        unsigned char flag = ((const unsigned char *)&s->records[k])[offsetof(femdem_record, converged)];
        if (flag > 1) return femdem__fail(err, FEMDEM_ERR_BAD_FILE, "'%s': bad record %d", name, k);
    }
    return FEMDEM_OK;
}

/* The next image in the stream (its byte count, then its bytes) into *buf, grown as it
   needs; a count beyond what is left is refused. */
static femdem_status femdem__get_image(femdem__stream *r, unsigned char **buf, size_t *cap, size_t *size, const char *name,
                                       femdem_error *err)
{
    uint64_t n;
    if (!femdem__get(r, &n, sizeof n) || n > (uint64_t)(r->cap - r->pos))
        return femdem__fail(err, FEMDEM_ERR_BAD_FILE, "'%s' is truncated", name);
    if (n > *cap) {
        femdem__free(*buf);
        *cap = (size_t)n;
        *buf = (unsigned char *)femdem__calloc(*cap, 1);
        if (!*buf) {
            *cap = 0;
            return femdem__fail(err, FEMDEM_ERR_NO_MEMORY, "'%s': %zu bytes", name, (size_t)n);
        }
    }
    *size = (size_t)n;
    if (!femdem__get(r, *buf, *size)) return femdem__fail(err, FEMDEM_ERR_BAD_FILE, "'%s' is truncated", name);
    return FEMDEM_OK;
}

/* Reads an image (see femdem__save_to) into s, begun from its scene: cells, records,
   per-point arrays, then the model built from the scene and its saved state restored. */
static femdem_status femdem__resume_cells(femdem_sim *s, femdem__stream *r, const char *name, unsigned char **model_image,
                                          size_t *model_size, femdem_error *err)
{
    femdem_cells *fc = &s->cells;
    int np = 4 * s->mesh.n_elems;
    uint32_t hdr[4];
    uint64_t key;
    if (!femdem__get(r, hdr, sizeof hdr) || hdr[0] != FEMDEM__MAGIC)
        return femdem__fail(err, FEMDEM_ERR_BAD_FILE, "'%s' is not a femdem checkpoint", name);
    if (hdr[1] < FEMDEM__CKPT_VERSION_OLDEST || hdr[1] > FEMDEM__CKPT_VERSION)
        return femdem__fail(err, FEMDEM_ERR_BAD_FILE, "'%s': checkpoint version %u, this code reads %u to %u", name,
                            hdr[1], FEMDEM__CKPT_VERSION_OLDEST, FEMDEM__CKPT_VERSION);
    if (!femdem__get(r, &key, sizeof key) || key != femdem__scene_key(&s->scene) || hdr[2] != (uint32_t)np ||
        hdr[3] != (uint32_t)s->n_steps)
        return femdem__fail(err, FEMDEM_ERR_BAD_FILE,
                            "'%s' was written by another scene (its scene or solver numbers differ from these: other "
                            "flags, or a build with other defaults or settings)",
                            name);
    femdem_status fs = femdem__cells_alloc(fc, np, &s->scene.rve, err);
    if (fs) return fs;
    int ints[4];
    double wall;
    long long counters[FEMDEM__N_COUNTERS];
    femdem__block b[FEMDEM__N_BLOCKS];
    femdem__blocks(s, ints, &wall, counters, b);
    for (int k = 0; k < FEMDEM__N_BLOCKS; k++) {
        if (b[k].p == (void *)s->records && hdr[1] != FEMDEM__CKPT_VERSION) {
            /* an older version: each record without the fields it did not have (its
               padding, read with it, falls on them too) */
            const size_t fields = femdem__record_fields(hdr[1]), bytes = femdem__record_bytes(hdr[1]);
            for (int j = 0; j <= s->n_steps; j++) {
                femdem__get(r, &s->records[j], bytes);
                memset((char *)&s->records[j] + fields, 0, sizeof(femdem_record) - fields);
            }
        } else
            femdem__get(r, b[k].p, b[k].n);
    }
    if (r->bad) return femdem__fail(err, FEMDEM_ERR_BAD_FILE, "'%s' is truncated", name);
    if ((fs = femdem__check_resumed(s, ints, name, err))) return fs;
    fc->n_shortcut = counters[0];
    fc->n_checks = counters[1];
    fc->n_left = counters[2];
    fc->total_dem_steps = counters[3];
    fc->n_settle_steps = counters[4];
    fc->n_answers = counters[5];
    fc->n_reused = counters[6];
    fc->n_capped = counters[7];
    fc->n_relaxed = counters[8];
    fc->n_failing = counters[9];
    fc->n_failing_settle = counters[10];
    s->step = ints[0];
    s->next_snapshot = ints[1];
    s->total_initial_contacts = ints[2];
    s->wall_used = wall;
    /* the model's image is kept for after the model is built; the cells' go in now (the
       trial cell of each point starts as its committed one) */
    unsigned char *buf = NULL;
    size_t mcap = 0, cap = 0, size = 0;
    size_t modes_cap = 0, modes_bytes = 0;
    unsigned char *modes = NULL;
    fs = femdem__get_image(r, &modes, &modes_cap, &modes_bytes, name, err);
    /* none when the packing's condensation failed */
    if (!fs && modes_bytes > 0 && !(s->scene.rve.quasi_static && s->scene.rve.predict))
        fs = femdem__fail(err, FEMDEM_ERR_BAD_FILE, "'%s' holds a predictor this scene does not use", name);
    fc->qs_modes = (double *)(void *)modes; /* freed with the cells from here on */
    if (!fs) fs = femdem__get_image(r, model_image, &mcap, model_size, name, err);
    for (int g = 0; g < np && !fs; g++) {
        rve_error re;
        fs = femdem__get_image(r, &buf, &cap, &size, name, err);
        /* every rank reads every image (the checksum covers them all) and keeps its own */
        if (!fs && g >= fc->point_begin && g < fc->point_end &&
            (rve_cell_restore(fc->committed[g], buf, size, &re) || rve_cell_copy(fc->trial[g], fc->committed[g], &re)))
            fs = femdem__fail(err, FEMDEM_ERR_BAD_FILE, "'%s': cell %d: %s", name, g, re.message);
    }
    femdem__free(buf);
    if (!fs && modes_bytes && modes_bytes != sizeof(double) * 12 * (size_t)fc->committed[fc->point_begin]->s.n)
        fs = femdem__fail(err, FEMDEM_ERR_BAD_FILE, "'%s': the predictor's fluctuation has %zu bytes for cells of %d discs",
                          name, modes_bytes, fc->committed[fc->point_begin]->s.n);
    if (!fs) fs = femdem__fill_scratch(fc, err);
    uint64_t want = r->hash, got;
    if (!fs && !femdem__get(r, &got, sizeof got)) fs = femdem__fail(err, FEMDEM_ERR_BAD_FILE, "'%s' is truncated", name);
    if (!fs && got != want) fs = femdem__fail(err, FEMDEM_ERR_BAD_FILE, "'%s': checksum mismatch (damaged)", name);
    return fs;
}

/* The image read into s (after fs, the status so far: FEMDEM_OK to read), then the model
   built from the scene and its saved state restored. Under FEMDEM_MPI every rank agrees on
   the reading's status once, here, before the model's first (collective) trial. */
static femdem_status femdem__resume_from(femdem_sim *s, femdem__stream *r, const char *name, femdem_status fs,
                                         femdem_error *err)
{
    unsigned char *mbuf = NULL;
    size_t msize = 0;
    if (!fs) fs = femdem__resume_cells(s, r, name, &mbuf, &msize, err);
    fs = femdem__agree(fs, err);
    if (!fs) fs = femdem__sim_model(s, err);
    upfem_error ue;
    if (!fs && upfem_model_restore(&s->model, mbuf, msize, &ue))
        fs = femdem__fail(err, FEMDEM_ERR_BAD_FILE, "'%s': %s", name, ue.message);
    femdem__free(mbuf);
    return fs;
}

FEMDEM_API femdem_status femdem_sim_resume(femdem_sim *sim, const femdem_scene *sc, const void *image, size_t size,
                                           femdem_error *err)
{
    if (!sim || !image) return femdem__fail(err, FEMDEM_ERR_BAD_ARG, "resume: sim and image must be set");
    femdem_status fs = femdem_scene_check(sc, err);
    if (fs) return fs;
    femdem__stream r;
    memset(&r, 0, sizeof r);
    r.in = (const unsigned char *)image;
    r.cap = size;
    r.hash = FEMDEM__FNV_START;
    fs = femdem__sim_begin(sim, sc, err);
    fs = femdem__resume_from(sim, &r, "checkpoint image", fs, err);
    if (fs) {
        femdem_sim_free(sim);
        return fs;
    }
    sim->start_step = sim->step;
    return FEMDEM_OK;
}

#ifndef FEMDEM_NO_STDIO
/* ---- the scene's files ---- */

static int femdem__path(char *out, size_t cap, const femdem_sim *sim, const char *name)
{
    return snprintf(out, cap, "%s/%s", sim->scene.out_dir, name) >= (int)cap ? -1 : 0;
}

FEMDEM_API femdem_status femdem_sim_resume_file(femdem_sim *sim, const femdem_scene *sc, const char *path,
                                                femdem_error *err)
{
    if (!sim || !path) return femdem__fail(err, FEMDEM_ERR_BAD_ARG, "resume: sim and path must be set");
    femdem_status fs = femdem_scene_check(sc, err);
    if (fs) return fs;
    FILE *f = fopen(path, "rb");
    if (!f) return femdem__agree(femdem__fail(err, FEMDEM_ERR_IO, "cannot open checkpoint '%s'", path), err);
    /* every size read from the file must fit in what is left of it */
    long file_size = -1;
    if (fseek(f, 0, SEEK_END) == 0) file_size = ftell(f);
    rewind(f);
    if (file_size < 0) {
        fclose(f);
        return femdem__agree(femdem__fail(err, FEMDEM_ERR_IO, "cannot size checkpoint '%s'", path), err);
    }
    femdem__stream r;
    memset(&r, 0, sizeof r);
    r.file = f;
    r.cap = (size_t)file_size;
    r.hash = FEMDEM__FNV_START;
    fs = femdem__sim_begin(sim, sc, err);
    fs = femdem__resume_from(sim, &r, path, fs, err);
    fclose(f);
    if (fs) {
        femdem_sim_free(sim);
        return fs;
    }
    sim->start_step = sim->step;
    return FEMDEM_OK;
}

static femdem_status femdem__sim_save_file_here(const femdem_sim *sim, const char *path, femdem_error *err)
{
    char tmp[4300];
    if (snprintf(tmp, sizeof tmp, "%s.tmp", path) >= (int)sizeof tmp) return femdem__fail(err, FEMDEM_ERR_IO, "path too long");
    FILE *f = fopen(tmp, "wb");
    if (!f) return femdem__fail(err, FEMDEM_ERR_IO, "cannot write '%s'", tmp);
    femdem__stream w;
    memset(&w, 0, sizeof w);
    w.file = f;
    w.hash = FEMDEM__FNV_START;
    femdem_status fs = femdem__save_to(sim, &w, err);
    if (fclose(f) && !fs) w.bad = true;
    if (!fs && (w.bad || rename(tmp, path))) fs = femdem__fail(err, FEMDEM_ERR_IO, "error writing checkpoint '%s'", path);
    if (fs) remove(tmp);
    return fs;
}

FEMDEM_API femdem_status femdem_sim_save_file(const femdem_sim *sim, const char *path, femdem_error *err)
{
    if (!sim || !sim->records || !path) return femdem__fail(err, FEMDEM_ERR_BAD_ARG, "save: sim and path must be set");
    if (!sim->cells.rank_points) return femdem__sim_save_file_here(sim, path, err);
    /* FEMDEM_MPI: rank 0 writes the file, with every rank's cells */
    femdem_status fs = femdem__save_gather(sim, err);
    if (!fs && sim->cells.rank == 0) fs = femdem__sim_save_file_here(sim, path, err);
    femdem__save_release(sim);
    return femdem__agree(fs, err);
}

/* After a resume: drop the history rows that the killed run wrote past its checkpoint. */
static femdem_status femdem__trim_history(const femdem_sim *sim, femdem_error *err)
{
    if (sim->scene.n_history == 0) return FEMDEM_OK;
    char path[4200], tmp[4300], line[1024];
    if (femdem__path(path, sizeof path, sim, "history.csv")) return femdem__fail(err, FEMDEM_ERR_IO, "path too long");
    snprintf(tmp, sizeof tmp, "%s.tmp", path);
    FILE *in = fopen(path, "r");
    if (!in) return FEMDEM_OK;
    FILE *out = fopen(tmp, "w");
    if (!out) {
        fclose(in);
        return femdem__fail(err, FEMDEM_ERR_IO, "cannot write '%s'", tmp);
    }
    bool first = true;
    while (fgets(line, sizeof line, in)) {
        if (first || atoi(line) <= sim->start_step) fputs(line, out);
        first = false;
    }
    fclose(in);
    if (fclose(out) || rename(tmp, path)) return femdem__fail(err, FEMDEM_ERR_IO, "error writing '%s'", path);
    return FEMDEM_OK;
}

/* The files of a run's start: the prepared packing, or after a resume the history cut
   back to the checkpoint. */
static femdem_status femdem__files_start(femdem_sim *sim, femdem_error *err)
{
    femdem_status fs = FEMDEM_OK;
    if (sim->start_step > 0) fs = femdem__trim_history(sim, err);
    else if (sim->packing.block) {
        char path[4200];
        rve_error re;
        if (femdem__path(path, sizeof path, sim, "cell.rve")) return femdem__fail(err, FEMDEM_ERR_IO, "path too long");
        if (rve_cell_save_file(&sim->packing, path, &re)) fs = femdem__fail(err, FEMDEM_ERR_IO, "%s", re.message);
    }
    if (!fs) sim->files_started = true;
    return fs;
}

/* Appends this step's rows for the chosen points (the file is begun at step 1). */
static femdem_status femdem__write_history(const femdem_sim *sim, femdem_error *err)
{
    if (sim->scene.n_history == 0) return FEMDEM_OK;
    char path[4200];
    if (femdem__path(path, sizeof path, sim, "history.csv")) return femdem__fail(err, FEMDEM_ERR_IO, "path too long");
    FILE *f = fopen(path, sim->step <= 1 ? "w" : "a");
    if (!f) return femdem__fail(err, FEMDEM_ERR_IO, "cannot write '%s'", path);
    if (sim->step <= 1) fprintf(f, "step,eps1,point,x,y,eps_q,eps_v,ratio,q,p_eff,p,N_l,theta,eta,v0,v1,gamma\n");
    for (int k = 0; k < sim->scene.n_history; k++) {
        int g = femdem_sim_history_point(sim, k);
        if (g < 0) continue;
        femdem_point_measures o;
        femdem_sim_measures(sim, g, &o);
        fprintf(f, "%d,%.8g,%d,%.6g,%.6g,%.6g,%.6g,%.6g,%.6g,%.6g,%.6g,%.6g,%.6g,%.6g,%.8g,%.8g,%.6g\n", sim->step,
                sim->records[sim->step].eps1, g, o.x, o.y, o.eps_q, o.eps_v, fabs(o.eps_v) > 0 ? o.eps_q / fabs(o.eps_v) : 0,
                o.q, o.p_eff, o.p, o.N_l, o.theta, o.eta, o.v0, o.v1, o.gamma);
    }
    if (fclose(f)) return femdem__fail(err, FEMDEM_ERR_IO, "error writing '%s'", path);
    return FEMDEM_OK;
}

FEMDEM_API femdem_status femdem_sim_write_step(femdem_sim *sim, femdem_error *err)
{
    if (!sim || !sim->records) return femdem__fail(err, FEMDEM_ERR_BAD_ARG, "sim not initialised");
    const femdem_scene *sc = &sim->scene;
    if (!sc->out_dir) return FEMDEM_OK;
    bool root = sim->cells.rank == 0; /* FEMDEM_MPI: rank 0 writes, every rank takes part in the checkpoint */
    bool starting = !sim->files_started, checkpoint = false;
    femdem_status fs = FEMDEM_OK;
    if (starting) {
        if (root) fs = femdem__files_start(sim, err);
        else sim->files_started = true;
    }
    int k = sim->step;
    if (starting && k == sim->start_step) {
        /* a fresh run's checkpoint at step 0, so that a run stopped before its first
           periodic one can be resumed; a resumed run has its checkpoint already */
        checkpoint = k == 0 && sc->checkpoint_every > 0;
    } else if (k > 0) {
        while (!fs && sim->next_snapshot < sc->n_snapshots &&
               sim->records[k].eps1 >= sc->snapshot_strain[sim->next_snapshot] - 1e-12) {
            /* one passed before this run resumed (asked for by the resume, not by the run that
               wrote the checkpoint) cannot be made now: the fields of its strain are gone */
            const double at = sc->snapshot_strain[sim->next_snapshot];
            bool gone = at < sim->records[sim->start_step].eps1 - 1e-12;
            char tag[64];
            snprintf(tag, sizeof tag, "eps%.4f", 100 * at);
            if (root && !gone) fs = femdem_sim_write_snapshot(sim, tag, err);
            if (!fs) sim->next_snapshot++;
        }
        if (!fs && root) fs = femdem_sim_write_global(sim, err);
        if (!fs && root) fs = femdem__write_history(sim, err);
        checkpoint = sc->checkpoint_every > 0 && (k % sc->checkpoint_every == 0 || k == sim->n_steps);
    }
    fs = femdem__agree(fs, err);
    if (!fs && checkpoint) {
        char path[4200];
        if (femdem__path(path, sizeof path, sim, "checkpoint.bin")) return femdem__fail(err, FEMDEM_ERR_IO, "path too long");
        fs = femdem_sim_save_file(sim, path, err);
    }
    return fs;
}

FEMDEM_API femdem_status femdem_sim_write_global(const femdem_sim *sim, femdem_error *err)
{
    if (!sim || !sim->records) return femdem__fail(err, FEMDEM_ERR_BAD_ARG, "sim not initialised");
    if (!sim->scene.out_dir || sim->cells.rank != 0) return FEMDEM_OK;
    char path[4200], tmp[4300];
    if (femdem__path(path, sizeof path, sim, "global.csv")) return femdem__fail(err, FEMDEM_ERR_IO, "path too long");
    snprintf(tmp, sizeof tmp, "%s.tmp", path);
    FILE *f = fopen(tmp, "w");
    if (!f) return femdem__fail(err, FEMDEM_ERR_IO, "cannot write '%s'", tmp);
    fprintf(f, "step,eps1,sigma1_eff,sigma3_eff,p_mean,N_g,newton_iters,converged,wall_s\n");
    for (int k = 0; k <= sim->step; k++) {
        const femdem_record *r = &sim->records[k];
        fprintf(f, "%d,%.8g,%.8g,%.8g,%.8g,%.6g,%d,%d,%.3f\n", r->step, r->eps1, r->sigma1_eff, r->sigma3_eff, r->p_mean,
                r->N_g, r->newton_iters, r->converged, r->wall_s);
    }
    if (fclose(f) || rename(tmp, path)) return femdem__fail(err, FEMDEM_ERR_IO, "error writing '%s'", path);
    femdem__path(path, sizeof path, sim, "steps.csv");
    snprintf(tmp, sizeof tmp, "%s.tmp", path);
    f = fopen(tmp, "w");
    if (!f) return femdem__fail(err, FEMDEM_ERR_IO, "cannot write '%s'", tmp);
    fprintf(f, "step,eps1,res_force,res_flow,cuts,dem_s,assembly_s,solve_s,band_dip_active,band_dip_total,"
               "dem_steps,settle_steps,dem_answers,reused,relaxed_tangents,unsettled,path_substeps,path_back,path_travel,"
               "path_turns,path_jumps,path_unguarded,path_jump_max\n");
    for (int k = 1; k <= sim->step; k++) {
        const femdem_record *r = &sim->records[k], *q = &sim->records[k - 1];
        fprintf(f, "%d,%.8g,%.3g,%.3g,%d,%.4f,%.4f,%.4f,%.1f,%.1f,%lld,%lld,%lld,%lld,%lld,%d,%d,%.4g,%.4g,%d,%d,%d,%.4g\n",
                r->step,
                r->eps1, r->res_force, r->res_flow, r->cuts, r->time_dem, r->time_assembly, r->time_solve, r->dip_active,
                r->dip_total, r->dem_steps - q->dem_steps, r->settle_steps - q->settle_steps,
                r->dem_answers - q->dem_answers, r->reused - q->reused, r->relaxed_tangents - q->relaxed_tangents,
                r->unsettled, r->path_substeps, r->path_back, r->path_travel, r->path_turns, r->path_jumps,
                r->path_unguarded, r->path_jump_max);
    }
    if (fclose(f) || rename(tmp, path)) return femdem__fail(err, FEMDEM_ERR_IO, "error writing '%s'", path);
    return FEMDEM_OK;
}

#define FEMDEM__N_FIELDS 16
static const char *femdem__field_names[FEMDEM__N_FIELDS] = { "N_l", "eps_q", "eps_v", "theta", "p", "dp", "vx", "vy",
                                                             "deps_v", "q", "p_eff", "eta", "v0", "v1", "gamma", "deps_q" };

/* Quadrant polygons on the deformed mesh, for contour maps: each Gauss point's quadrant
   of its element as a 2x2 block of corners (gnuplot's pm3d), then the fields' values
   (vals: FEMDEM__N_FIELDS arrays of n_points). */
static femdem_status femdem__write_quads(const femdem_sim *sim, const char *path, const double *vals, femdem_error *err)
{
    FILE *f = fopen(path, "w");
    if (!f) return femdem__fail(err, FEMDEM_ERR_IO, "cannot write '%s'", path);
    const upfem_mesh *mesh = &sim->mesh;
    const double *u = sim->model.u;
    size_t np = (size_t)sim->model.n_points;
    fprintf(f, "# x y then the fields %s", femdem__field_names[0]);
    for (int k = 1; k < FEMDEM__N_FIELDS; k++) fprintf(f, " %s", femdem__field_names[k]);
    fprintf(f, "; each Gauss-point quadrant is a 2x2 block for gnuplot's pm3d\n");
    for (int e = 0; e < mesh->n_elems; e++) {
        const int *c = mesh->conn + 8 * e;
        double cx = 0, cy = 0;
        /* element centre of the Q8 map: -1/4 of the corners + 1/2 of the mid-sides */
        for (int a = 0; a < 8; a++) {
            double w = a < 4 ? -0.25 : 0.5;
            cx += w * (mesh->xy[2 * c[a]] + u[2 * c[a]]);
            cy += w * (mesh->xy[2 * c[a] + 1] + u[2 * c[a] + 1]);
        }
        for (int q = 0; q < 4; q++) {
            int g = 4 * e + q;
            int ids[4] = { c[q], c[4 + q], -1, c[4 + (q + 3) % 4] };
            double px[4], py[4];
            for (int k = 0; k < 4; k++) {
                if (ids[k] < 0) { px[k] = cx; py[k] = cy; }
                else { px[k] = mesh->xy[2 * ids[k]] + u[2 * ids[k]]; py[k] = mesh->xy[2 * ids[k] + 1] + u[2 * ids[k] + 1]; }
            }
            /* rows: (0, 1) then (3, 2) so the block is a grid */
            const int order[2][2] = { { 0, 1 }, { 3, 2 } };
            for (int r = 0; r < 2; r++) {
                for (int cc = 0; cc < 2; cc++) {
                    int k = order[r][cc];
                    fprintf(f, "%.8g %.8g", px[k], py[k]);
                    for (int j = 0; j < FEMDEM__N_FIELDS; j++) fprintf(f, " %.6g", vals[(size_t)j * np + g]);
                    fprintf(f, "\n");
                }
                fprintf(f, "\n");
            }
            fprintf(f, "\n");
        }
    }
    if (fclose(f)) return femdem__fail(err, FEMDEM_ERR_IO, "error writing '%s'", path);
    return FEMDEM_OK;
}

FEMDEM_API femdem_status femdem_sim_write_snapshot(const femdem_sim *sim, const char *tag, femdem_error *err)
{
    if (!sim || !sim->records || !tag) return femdem__fail(err, FEMDEM_ERR_BAD_ARG, "sim and tag must be set");
    if (!sim->scene.out_dir || sim->cells.rank != 0) return FEMDEM_OK;
    int np = sim->model.n_points;
    double *vals = (double *)femdem__calloc((size_t)np * FEMDEM__N_FIELDS, sizeof(double));
    if (!vals) return femdem__fail(err, FEMDEM_ERR_NO_MEMORY, "snapshot");
    for (int g = 0; g < np; g++) {
        femdem_point_measures o;
        femdem_sim_measures(sim, g, &o);
        double v[FEMDEM__N_FIELDS] = { o.N_l, o.eps_q, o.eps_v, o.theta, o.p, o.dp, o.vx, o.vy, o.deps_v, o.q, o.p_eff,
                                       o.eta, o.v0, o.v1, o.gamma, o.deps_q };
        for (int k = 0; k < FEMDEM__N_FIELDS; k++) vals[(size_t)k * np + g] = v[k];
    }
    upfem_field fields[FEMDEM__N_FIELDS];
    for (int k = 0; k < FEMDEM__N_FIELDS; k++) {
        fields[k].name = femdem__field_names[k];
        fields[k].n_comp = 1;
        fields[k].values = vals + (size_t)k * np;
    }
    char name[128], path[4200];
    upfem_error ue;
    femdem_status fs = FEMDEM_OK;
    snprintf(name, sizeof name, "snap_%s.vtk", tag);
    if (femdem__path(path, sizeof path, sim, name)) fs = femdem__fail(err, FEMDEM_ERR_IO, "path too long");
    if (!fs && upfem_write_vtk(&sim->model, path, FEMDEM__N_FIELDS, fields, &ue)) fs = femdem__fail(err, FEMDEM_ERR_IO, "%s", ue.message);
    snprintf(name, sizeof name, "snap_%s.csv", tag);
    femdem__path(path, sizeof path, sim, name);
    if (!fs && upfem_write_points_csv(&sim->model, path, FEMDEM__N_FIELDS, fields, &ue))
        fs = femdem__fail(err, FEMDEM_ERR_IO, "%s", ue.message);
    snprintf(name, sizeof name, "snap_%s.quads", tag);
    femdem__path(path, sizeof path, sim, name);
    if (!fs) fs = femdem__write_quads(sim, path, vals, err);
    femdem__free(vals);
    return fs;
}
#endif /* FEMDEM_NO_STDIO */

#endif /* FEMDEM_IMPLEMENTATION_DONE */
#endif /* FEMDEM_IMPLEMENTATION */

/* MIT License. Copyright (c) 2026 the femdem authors. See up_fem.h for the full text. */
