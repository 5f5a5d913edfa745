/* up_fem.h - plane-strain u-p finite elements (Q8 displacement, Q4 pressure). MIT license.
   Version 0.2.0. Single-header library, STB style.

   Solves the quasi-static, small-strain u-p equations of a saturated porous solid
   (Zienkiewicz & Chan), Terzaghi effective stress with Biot coefficient alpha,
   incompressible grains, fluid storage n/K_f and Darcy flow, with any material that
   returns an effective stress and its tangent at the Gauss points:

       momentum:  div(sigma' - alpha p I) + rho g = 0
       mass:      alpha d(div u)/dt + (n/K_f) dp/dt + div v = 0
       Darcy:     v = kappa (-grad p + rho_f g),  kappa = k / mu_f

   with g = params.gravity and rho = (1 - n) rho_s + n rho_f.

   USAGE
     In exactly one C file:   #define UPFEM_IMPLEMENTATION
                              #include "up_fem.h"
     (the older name UP_FEM_IMPLEMENTATION is accepted too). Link with -llapacke -lm.
     Compile with -std=c11 -ffp-contract=off (see THREADS).

   CONVENTIONS
     SI units: m, Pa, s, kg; permeability k in m^2, viscosity in Pa s.
     Stress and strain are TENSION-POSITIVE here (continuum mechanics); the pore pressure
     p is positive in compression (fluid pressure). Total stress sigma = sigma' - alpha p I.
     Tensors are 2x2 row-major: a[0]=a11 a[1]=a12 a[2]=a21 a[3]=a22 (x = 1, y = 2).
     The displacement gradient is H_ij = d u_i / d x_j; a material tangent is
     D[4*(2i+j) + (2k+l)] = d sigma'_ij / d H_kl.
     Plane strain, out-of-plane thickness params.thickness (forces are per that thickness).
     Indices are 0-based. Element nodes: corners 0..3 counter-clockwise, then mid-side
     nodes 4 (edge 0-1), 5 (1-2), 6 (2-3), 7 (3-0). Pressure lives on the corners.
     Gauss point g = 4*element + q, q = 0..3 near corners 0..3 (2x2 rule, +-1/sqrt(3)).
     An element edge is 4*element + side, side s joining corners s and s+1.
     Without gravity, p is the pore pressure in excess of the initial one (starts at 0);
     with gravity it is the full pore pressure (hydrostatic p = rho_f |g| depth).
     Degrees of freedom: comp 0 = u_x, 1 = u_y, 2 = p (corner nodes, wet models only).

   TIME INTEGRATION AND SOLUTION
     Generalised theta (params.theta, 1 = backward Euler) on the flow term, monolithic
     Newton-Raphson on (u, p). Unknowns and equations are scaled per field before the
     LAPACKE solve (banded dgbsv or dense dgesv), and convergence is judged per field,
     each residual (largest over the free equations) against the largest term of its
     field over the dofs, taken at the absolute level of the state so that it cannot
     vanish in a step in which nothing moves or flows:
       force: |sigma'| . |grad N|, alpha |p| |grad N| (the Gauss-point sums before any
              cancellation) and the external force (on the path not its tie's force, an
              unknown as the reaction is under displacement control);
       flow:  the coupling alpha |grad N| . (|u| + |u_start|) plus alpha (|sigma'| +
              alpha |p|) / |D| (the volumetric strain the stress level would cause in the
              skeleton, |D| the largest tangent entry), the storage S (|p| + |p_start|), and
              the flow dt kappa |grad N_p| . (|grad N_p| |p - element mean| + rho_f |g|),
     each weighted by the pressure shape function and the Gauss weight. So a step with
     k = 0, dt = 0, a drained steady state or a held impervious body converges at
     round-off, in one iteration for a linear material. Permeability
     and storage use the porosity committed at the start of the step, which keeps the
     Newton tangent exact. A trial that the material refuses (UPFEM_ERR_MATERIAL, e.g.
     a DEM cell driven past what it can take by a wild correction or predictor) is asked
     again with the free part of that correction halved, up to 4 times (step_info
     .backtracks), before the refusal ends the try. With params.line_search = n > 0 an
     iteration whose force residual grew above the previous iterate's goes back half way
     to that iterate, up to n times while it stays above (step_info.line_searches), the
     material first put back to its state at that iterate (material.mark and restore), so
     that a trial that overshot leaves nothing behind. A step that does not converge is cut
     in halves up to params.max_cuts times; each converged sub-step is committed.

   PATH FOLLOWING
     Under displacement control a softening body can snap back: past a limit point the
     equilibrium path returns to smaller displacements before it goes on, so no state
     near the last one balances the next prescribed displacement and no Newton variant
     converges there. With params.path_after > 0, a step whose prescribed tie
     params.path_tie has not converged after path_after iterations follows the path
     instead: the tie is loaded by its force, a new unknown, and each sub-step fixes the
     growth of a control strain, that of the points that fail (indirect displacement
     control on the band):
         sum_{g in C} w_g n_g : d eps_g / sum_{g in C} w_g = arc,
     where C holds the points whose stress in the failed try's first iteration fell at
     least half as far short of the committed tangent's prediction as the worst one,
     |sigma_trial - sigma - D grad_du| (bonds breaking, a cell softening), and n_g is the
     unit direction of their strain increment there (e11, e22, sqrt(2) e12). The
     constraint is linear, so each iteration takes the one load increment that keeps it:
     no root to choose (a spherical arc length on the whole body's strain picks the wrong
     root where the path turns back by more than 90 degrees, and Newton then cycles
     between loading and unloading of the softening part). The first arc is
     params.path_arc times the control strain the committed tangent gives for the rest
     of the step; it grows by params.path_grow (2) after a sub-step of at most
     params.path_easy (5) iterations, shrinks by params.path_shrink (0.5) after one of more
     than params.path_hard (12), and halves on a failure (max_iterations per sub-step,
     params.path_stall iterations in which the force residual did not halve, or
     params.path_hopeless iterations in which it never came within 10 times the
     tolerance; up to max_cuts + 3 failures in a row); a sub-step that would carry the tie past the target
     is shortened to it. Once the tie has come back and the
     target lies within 1.5 sub-steps' advance, a displacement-controlled sub-step (of
     path_after iterations, once from each sub-step's state) lands on it. Time runs with the tie's furthest advance, as on a test
     machine's displacement-rate clock: a sub-step that takes the tie back (the snap) takes
     no time, one expected to carry it further gets that share of dt (expected from the
     previous sub-step's advance) but at most half the time left, and the landing gets what
     is left. Edge pressures and other ties' forces are held at the step's end values along
     the path. A path that has
     not landed after params.path_max_substeps sub-steps (or whose sub-step failed max_cuts
     + 3 times in a row) is left where it is and the step ends as without path following,
     with max_cuts halvings of its own (the path's arc cuts are counted in step_info.cuts
     but do not use them up), then accept_unconverged. With
     params.path_jump = K > 0, a converged sub-step whose tie moved more than K times what
     the committed tangent gives for its arc (and more than a tenth of the step's own
     increment) is a jump to another branch, not a piece of the path, and is cut like a
     failure (step_info.path_jumps; path_jump_max is the largest ratio of the committed
     sub-steps that moved the tie that far, also with the guard off); a path that cannot
     go on without a jump gives up as above and the step lands under displacement control.
     If that fails too, the jump was the only way on (a break in the path, not a branch
     beside it): the path goes on once more from where it stopped, its jumps kept
     (step_info.path_unguarded). A sub-step that carries the tie past the target by more
     than a tenth of the step's increment even after its shortening jumped over it: with
     or without path_jump it is not committed (a path_jumps count) and the path gives up
     as at a jump, so the step first lands from the sub-step before it, as a machine holds
     its platen at the target through the break, then goes on with its jumps kept, from
     the refused sub-step itself where the material has mark and restore (and the line
     search, which needs the mark, is off) and nothing was committed since (a final try
     then leaves the mark to it, see accept_unconverged): its state is put back and
     evaluated again, since a material with a history (warm-started DEM cells) may not
     find the same jump twice. A landing that fails while the tie is past the target (a
     kept jump) ends the path at
     once: going on would take the tie further off, so the step lands from there under
     displacement control with its full iterations and cuts of its own. step_info reports
     path_substeps, path_retreat (the furthest the tie went back), path_travel (how far
     the tie moved along the path, back and forth, landing included) and path_turns (how
     often it turned): a step whose path travels many of its own increments is a
     saw-tooth of snaps, each of which costs iterations.

   ERRORS
     Every call that can fail returns a upfem_status (UPFEM_OK = 0) and fills the optional
     upfem_error (code + message naming the bad value). On error the caller's data and the
     model are left as they were, except upfem_model_step, which leaves the model at its
     last converged sub-step (model->time says where). Nothing is printed unless
     params.log is set.

   MEMORY
     upfem_mesh and upfem_model allocate once at init (UPFEM_MALLOC/UPFEM_FREE, define
     both or neither); *_free releases and is harmless on a zeroed or half-built struct.
     The model borrows the mesh (it must outlive the model) and the material callbacks.
     upfem_model_save writes the committed state into caller memory: call it with a NULL
     buffer for the size, then with a buffer of that size.

   THREADS
     No global state. One model is used by one thread at a time. The material callback may
     run its Gauss points in parallel. Results are bit-identical between runs with the same
     inputs; compile with -ffp-contract=off (gcc's default gnu mode may fuse multiply-adds).

   OPTIONS (define before including)
     UPFEM_STATIC        make every function static (define wherever up_fem.h is included;
                         UP_FEM_STATIC is accepted too)
     UPFEM_NO_STDIO      leave out the file writers (CSV, VTK): no FILE anywhere
     UPFEM_MALLOC(size) / UPFEM_FREE(ptr)   allocator, define both or neither (default
                         malloc/free; implementation file only)
     UPFEM_ASSERT(x)     internal invariant check (default assert; off under NDEBUG)

   EXAMPLE
     upfem_mesh mesh = {0}; upfem_model model = {0}; upfem_elastic el = {0};
     upfem_mesh_rectangle(&mesh, 0.05, 0.1, 6, 10, NULL);
     upfem_params par; upfem_params_default(&par);
     upfem_elastic_init(&el, 4 * mesh.n_elems, 10e9, 0.25, 0.3, NULL, NULL);
     upfem_model_init(&model, &mesh, &par, upfem_elastic_material(&el), NULL);
     ... upfem_model_fix(&model, node, 1, 0.0, NULL); ...
     upfem_model_step(&model, 10.0, NULL);
*/
#ifndef UPFEM_H_INCLUDED
#define UPFEM_H_INCLUDED

#define UPFEM_VERSION_MAJOR 0
#define UPFEM_VERSION_MINOR 2
#define UPFEM_VERSION_PATCH 0
#define UPFEM_VERSION_STRING "0.2.0"

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#if defined(UP_FEM_STATIC) && !defined(UPFEM_STATIC)
#define UPFEM_STATIC
#endif
#ifdef UPFEM_STATIC
#if defined(__GNUC__) || defined(__clang__)
#define UPFEM_API static __attribute__((unused)) /* a user calls only some of them */
#else
#define UPFEM_API static
#endif
#else
#define UPFEM_API extern
#endif

#ifdef __cplusplus
extern "C" {
#endif

#define UPFEM_STATUS_LIST(X)                                              \
    X(UPFEM_OK, "ok")                                                      \
    X(UPFEM_ERR_BAD_ARG, "bad argument")                                   \
    X(UPFEM_ERR_BAD_MESH, "bad mesh")                                      \
    X(UPFEM_ERR_NO_MEMORY, "out of memory")                                \
    X(UPFEM_ERR_SINGULAR, "singular system")                               \
    X(UPFEM_ERR_NOT_CONVERGED, "not converged")                            \
    X(UPFEM_ERR_MATERIAL, "material failed")                               \
    X(UPFEM_ERR_IO, "input/output error")                                  \
    X(UPFEM_ERR_BAD_FILE, "not a valid up_fem state")

typedef enum upfem_status {
#define UPFEM__ENUM(code, text) code,
    UPFEM_STATUS_LIST(UPFEM__ENUM)
#undef UPFEM__ENUM
    UPFEM_STATUS_COUNT
} upfem_status;

/* Code and a short message naming the bad value; filled on error when not NULL. */
typedef struct upfem_error {
    upfem_status code;
    char message[512];
} upfem_error;

typedef enum upfem_solver {
    UPFEM_SOLVER_BANDED = 0, /* LAPACKE dgbsv on the reordered band (default) */
    UPFEM_SOLVER_DENSE = 1   /* LAPACKE dgesv on the full matrix (verification) */
} upfem_solver;

/* Mesh of 8-node quadrilaterals. Owned by the caller; built by the functions below. */
typedef struct upfem_mesh {
    int n_nodes;
    double *xy;   /* 2*n_nodes coordinates (m) */
    int n_elems;
    int *conn;    /* 8*n_elems node indices, see CONVENTIONS */
} upfem_mesh;

/* Material seen by the solver: a batch of Gauss points with trial/commit semantics.
   trial: from each point's committed state, apply the displacement-gradient increment
     grad_du[4*g..] over the time dt and write the effective stress stress[4*g..]
     (tension-positive, absolute, not an increment), the tangent tangent[16*g..] and the
     porosity porosity[g]. May be called any number of times before a commit.
   commit: the last trial of every point becomes its committed state.
   Both return UPFEM_OK or an error code (then fill err, may name the point). */
typedef struct upfem_material {
    upfem_status (*trial)(void *user, int n_points, const double *grad_du, double dt,
                          double *stress, double *tangent, double *porosity,
                          upfem_error *err);
    upfem_status (*commit)(void *user, int n_points, upfem_error *err);
    void *user;
    /* Optional (NULL = absent). begin: a new try of a (sub)step starts from the committed
       state (before its first trial). unsettled: how many points' last trial answers are not
       yet at rest (a quasi-static material still relaxing); an iteration converges only
       when it is 0, so Newton never stops on an answer that would still move. residual:
       called before each trial with the relative force residual the try's last trial left
       (-1 before a try's first trial, and before the best iterate's evaluation again); a
       material whose answers are approximations may answer less exactly while it is large
       (inexact Newton), and must then count those answers in unsettled. mark and restore,
       for params.line_search, the path's kept jump and a final try's best iterate
       (accept_unconverged): mark, after a trial, keeps the state that trial left as the
       one to come back to; restore puts it back, so that the next
       trial goes on from the marked one as if the trials since had not been made (a
       material whose trials leave state behind, such as a warm-started DEM cell whose bonds
       a trial broke); no commit comes between the two. Without them the line search still
       shortens the correction, from wherever the material is, and the path finds a jump
       again. */
    void (*begin)(void *user);
    int (*unsettled)(void *user);
    void (*residual)(void *user, double res_force);
    upfem_status (*mark)(void *user, upfem_error *err);
    void (*restore)(void *user);
} upfem_material;

typedef enum upfem_relaxation { UPFEM_RELAX_NONE = 0, UPFEM_RELAX_AITKEN = 1, UPFEM_RELAX_ANDERSON = 2 } upfem_relaxation;

/* Corrections that UPFEM_RELAX_ANDERSON mixes. */
#define UPFEM_ANDERSON_DEPTH 5

typedef void (*upfem_log_fn)(void *user, const char *message);
typedef double (*upfem_permeability_fn)(void *user, double porosity);

typedef struct upfem_params {
    bool dry;               /* no pressure unknowns at all (dry skeleton); default false */
    double thickness;       /* out-of-plane thickness (m), > 0; default 1 */
    double biot_alpha;      /* Biot coefficient, [0, 1]; default 1 */
    double fluid_bulk_modulus; /* K_f (Pa), > 0, may be INFINITY; default 2.2e9 (water) */
    double fluid_viscosity; /* mu_f (Pa s), > 0; default 8.9e-4 (water) */
    double permeability;    /* k (m^2) used when permeability_fn is NULL; >= 0; default 4.2e-11 */
    upfem_permeability_fn permeability_fn; /* k(porosity) per Gauss point, or NULL */
    void *permeability_user;
    double gravity[2];      /* body acceleration (m/s^2); default 0 (off) */
    double solid_density;   /* grain density (kg/m^3) for gravity; default 2650 */
    double fluid_density;   /* fluid density (kg/m^3) for gravity; default 1000 */
    double theta;           /* time integration of the flow term, [0.5, 1]; default 1 */
    upfem_solver solver;    /* default UPFEM_SOLVER_BANDED */
    int max_iterations;     /* Newton iterations per (sub)step, >= 1; default 25 */
    double tol_force;       /* relative force residual (see TIME INTEGRATION), > 0; default 1e-8 */
    double tol_flow;        /* relative flow residual (see TIME INTEGRATION), > 0; default 1e-8 */
    double tol_correction;  /* relative last correction per field (the largest correction over
                               the largest increment of the sub-step so far; after the
                               predictor that is the predictor itself), 0 = not checked;
                               default 0 */
    int max_cuts;           /* step halvings before giving up, >= 0; default 6. After a
                               path that gave up they are counted afresh (its arc cuts
                               are its own) */
    upfem_relaxation relaxation; /* UPFEM_RELAX_NONE (default), UPFEM_RELAX_AITKEN: scale each
                               Newton correction by Aitken's dynamic factor, computed from
                               the last two corrections; accelerates an iteration whose
                               tangent is too stiff and damps one that oscillates.
                               UPFEM_RELAX_ANDERSON: mix each correction with the try's last
                               UPFEM_ANDERSON_DEPTH ones (Anderson acceleration, a multisecant
                               update: where a fixed tangent makes the iteration converge
                               linearly, it learns the missing slopes from the residuals) */
    bool accept_unconverged;/* a sub-step still unconverged after max_cuts halvings is
                               committed at its best iterate (smallest residual) and
                               counted in step_info.unconverged, instead of an error, and
                               so is one whose trial the material refuses (UPFEM_ERR_MATERIAL)
                               after a first answer; for materials whose response is not
                               smooth (a DEM cell whose bonds break). A material with mark
                               and restore is marked at each new best iterate of the final
                               try and put back there before the best iterate is evaluated
                               again (not with line_search, nor while the mark holds a jump
                               the path kept, see PATH FOLLOWING). Default false */
    double accept_within;   /* with accept_unconverged, a best iterate is committed only if
                               its force and flow residuals are within this factor of their
                               tolerances; beyond, the step fails (UPFEM_ERR_NOT_CONVERGED)
                               as without acceptance: a state that far from equilibrium is
                               no answer. 0 = any residual (default), else >= 1 */
    int path_after;         /* Newton iterations before a displacement-controlled step turns
                               to path following (see PATH FOLLOWING); 0 = never (default) */
    int path_tie;           /* the tie whose force the path finds; default 0 */
    double path_arc;        /* first sub-step's control strain, fraction of the rest of the
                               step's, (0, 1]; default 0.25 */
    int path_max_substeps;  /* path sub-steps per step, >= 1; default 200 */
    int path_easy;          /* the next path sub-step's arc grows by path_grow after one of at
                               most this many iterations; default 5 */
    double path_grow;       /* >= 1; default 2 */
    int path_hard;          /* ... and shrinks by path_shrink after one of more than this
                               many, >= path_easy; default 12. After the peak of a bonded
                               granular body the path is a saw-tooth of small snap-backs: an
                               arc that spans several of them costs more iterations, but far
                               fewer sub-steps (README, "the path's arc") */
    double path_shrink;     /* in (0, 1]; default 0.5 */
    double path_jump;       /* a path sub-step whose tie moves more than this many times
                               what the committed tangent gives for its arc is cut as a jump
                               off the path (PATH FOLLOWING); 0 = never (default), else >= 1 */
    int path_hopeless;      /* a path sub-step whose force residual has not come within 10
                               times tol_force in this many iterations is cut (as at
                               max_iterations); 0 = never (default) */
    int path_stall;         /* a path sub-step whose force residual has not halved within
                               this many iterations is given up and cut (as at
                               max_iterations); 0 = never (default) */
    int line_search;        /* an iteration whose force residual grew above the previous
                               iterate's goes back half way to that iterate (the material
                               put back to it, material.mark and restore) and is evaluated
                               again, up to this many times while the residual stays above;
                               displacement control and path sub-steps alike, [0, 30];
                               0 = never (default) */
    upfem_log_fn log;       /* progress messages, or NULL for silence */
    bool log_iterations;    /* also one message per Newton iteration; default false */
    void *log_user;
} upfem_params;

/* What one call of upfem_model_step did. Residuals are the relative ones judged. */
typedef struct upfem_step_info {
    bool converged;         /* the whole step converged */
    int iterations;         /* Newton iterations over all tries and sub-steps */
    int substeps;           /* sub-steps committed */
    int cuts;               /* halvings made */
    int unconverged;        /* sub-steps committed unconverged (accept_unconverged) */
    double res_force;       /* last relative force residual */
    double res_flow;        /* last relative flow residual (0 when dry) */
    double corr_u, corr_p;  /* last relative corrections (see tol_correction; after a halving
                               the half that stayed) */
    int unsettled;          /* points not at rest at the last iteration (material.unsettled) */
    int path_substeps;      /* path sub-steps committed (PATH FOLLOWING) */
    double path_retreat;    /* furthest the path tie went back behind its furthest value (m) */
    double path_travel;     /* the tie's travel along the path, back and forth, its landing
                               included (after a path that gave up, the displacement-
                               controlled way on to the target; m; 0 without the path) */
    int path_turns;         /* times the tie turned on the path (0 without the path) */
    int path_jumps;         /* path sub-steps cut as jumps (params.path_jump) or not
                               committed because they jumped over the target */
    int path_unguarded;     /* 1: the path gave up at a jump, displacement control failed
                               from there, and the path went on with its jumps kept */
    double path_jump_max;   /* the largest tie move of a committed path sub-step over what
                               the committed tangent gives for its arc, of the sub-steps that
                               moved it more than a tenth of the step's increment (those the
                               guard judges; 0 without the path) */
    int backtracks;         /* refused trials asked again with the correction halved */
    int line_searches;      /* corrections halved because the force residual grew
                               (params.line_search) */
    double time_material, time_assembly, time_solve; /* wall seconds */
} upfem_step_info;

/* A rigid link: listed dofs (all of one component) share one unknown, e.g. a platen. */
typedef struct upfem_tie {
    int n_members;
    int *members;           /* dof indices 3*node + comp */
    bool fixed;             /* displacement prescribed (else loaded by a total force) */
    double target;          /* prescribed total displacement (m) when fixed */
    double force, force_committed; /* total force (N, per thickness) when free */
    double force_start;     /* committed force at the start of the step being solved */
} upfem_tie;

typedef struct upfem_pressure_load {
    int n_edges;
    int *edges;             /* 4*element + side */
    double target, committed; /* normal pressure (Pa), positive pushes into the body */
    double start;           /* committed pressure at the start of the step being solved */
} upfem_pressure_load;

typedef struct upfem_model {
    const upfem_mesh *mesh; /* borrowed */
    upfem_params par;
    upfem_material mat;     /* copied (the user pointer is borrowed) */
    int n_nodes, n_points;
    double time;            /* s */
    int step_count;         /* calls of upfem_model_step that converged */
    /* nodal unknowns, committed: u[2*node + comp], p[node] (0 where no pressure dof) */
    double *u, *p;
    /* Gauss points, committed */
    double *stress;         /* 4 per point: effective stress (Pa) */
    double *grad_u;         /* 4 per point: total displacement gradient */
    double *porosity;       /* 1 per point */
    double *tangent;        /* 16 per point: tangent of the committed state */
    double *point_xy, *point_w; /* position; detJ * weight (m^2, without thickness) */
    double *point_N, *point_dN; /* Q8 values (8) and x,y derivatives (16) per point */
    double *point_Np, *point_dNp; /* Q4 values (4) and derivatives (8) per point */
    /* degrees of freedom */
    unsigned char *has_dof; /* 3 per node */
    unsigned char *fixed;   /* 3 per node */
    double *target;         /* 3 per node: prescribed total value where fixed */
    int *tie_of;            /* 3 per node: tie index or -1 */
    int n_ties; upfem_tie *ties;
    int n_loads; upfem_pressure_load *loads;
    int *node_order;        /* reverse Cuthill-McKee order of the nodes */
    int *eq;                /* 3 per node: equation or -1 */
    int n_eq, bandwidth;
    bool numbering_dirty;   /* the equations must be numbered again before the next step */
    int ref_skip;           /* a dof whose external force the residual's scale leaves out
                               (the path tie's unknown force), or -1 */
    unsigned char *eq_field;/* 0 = force, 1 = flow, per equation */
    double *f_reaction;     /* 3 per node: internal minus external force after the last step */
    upfem_step_info last;
    /* scratch, sized at init or at renumbering */
    double *u_trial, *p_trial, *u_start, *p_start;
    double *stress_trial, *tangent_trial, *porosity_trial, *grad_du, *presc, *u_best, *p_best, *prev_corr;
    double *u_mark, *p_mark;/* params.line_search: the iterate to come back to; without the
                               line search, a jump over the target the path refused */
    double force_mark, res_mark; /* its path tie force and force residual (every iteration
                               marks its iterate before its solve, so from a try's second
                               iteration on there is one) */
    bool jump_kept;         /* the mark holds a converged sub-step the path refused as a jump
                               over its target, the material marked with it, and nothing was
                               committed since: the path with its jumps kept starts from it */
    double jump_dt, jump_arc; /* that sub-step's time and control strain */
    double col_scale[2];    /* column scales of the last solve (u, p) */
    double row_scale[2];    /* row scales of the last solve (force, flow) */
    double *path_b;         /* n3: the response to a unit tie force (equations) */
    double *path_dir;       /* 4 per point: the probe's strain increment and shortfall; then a
                               control point's strain direction, or 0 */
    double path_weight;     /* the control points' area */
    double path_tie_per_arc; /* the tie's move per unit control strain on the committed
                                tangent, at the path's first sub-step */
    double *path_work;      /* 4 per node: scratch of the path's sub-steps */
    double *mix;            /* UPFEM_RELAX_ANDERSON: (2 + 2 depth) (3 n_nodes + 1): the last
                               correction and step, then the differences of the corrections and
                               of the iterates (scaled unknowns, the tie force last) */
    int mix_count, mix_next; /* differences held, and the slot of the next one; -1 = none yet */
    double mix_res;         /* the force residual the last correction answered */
    double *res, *res_terms, *ext, *sol, *mat_a;
    double *mat_copy;       /* the scaled matrix before factoring, for iterative refinement */
    double *refine;         /* 3 * n3: right-hand side, residual, row magnitudes */
    int *ipiv;
    size_t mat_size;
    uint64_t eq_hash, eq_hash_solved; /* the numbering's hash, and that of the last solved one
                               (equal: a system was solved with the present constraints) */
    bool restored;          /* a committed state was restored: its constraints were solved */
    long long n_regularised; /* solves whose singular displacement block was regularised */
} upfem_model;

/* Isotropic linear elastic material (plane strain), for verification and teaching:
   sigma' = sigma0 + lambda tr(eps) I + 2 mu eps, eps = sym(H), constant porosity. */
typedef struct upfem_elastic {
    double young, poisson, porosity0;
    double stress0[4];
    int n_points;
    double *strain;         /* committed sym(H) per point, 4 each */
    double *strain_trial;
} upfem_elastic;

/* ---- status ---- */
UPFEM_API const char *upfem_status_name(upfem_status code);

/* ---- mesh ---- */
/* Structured width x height rectangle with its lower-left corner at (0,0), nx x ny
   elements. Returns UPFEM_ERR_BAD_ARG for non-finite or non-positive sizes. */
UPFEM_API upfem_status upfem_mesh_rectangle(upfem_mesh *mesh, double width, double height,
                                             int nx, int ny, upfem_error *err);
/* Copies a user mesh after checking indices and the Jacobian (positive and not tiny at
   the corners and Gauss points of every element). */
UPFEM_API upfem_status upfem_mesh_from_arrays(upfem_mesh *mesh, int n_nodes, const double *xy,
                                               int n_elems, const int *conn, upfem_error *err);
UPFEM_API void upfem_mesh_free(upfem_mesh *mesh);
/* Nodes with |coordinate axis - value| <= tol (axis 0 = x, 1 = y), ascending: corner and
   mid-side nodes alike. Writes at most cap indices to out (may be NULL) and returns how
   many there are. Pressure unknowns live on element corners only: before fixing p
   (comp 2), keep the nodes with model->has_dof[3 * node + 2] (a mid-side node is refused). */
UPFEM_API int upfem_mesh_nodes_where(const upfem_mesh *mesh, int axis, double value, double tol,
                                     int *out, int cap);
/* Position (m) of Gauss point g = 4*element + q of the mesh, the one the model uses. */
UPFEM_API void upfem_mesh_point_position(const upfem_mesh *mesh, int g, double xy[2]);
/* Element edges (4*element + side) whose three nodes all lie on that line (axis as above). */
UPFEM_API int upfem_mesh_edges_where(const upfem_mesh *mesh, int axis, double value, double tol,
                                     int *out, int cap);

/* ---- parameters ---- */
UPFEM_API void upfem_params_default(upfem_params *par);
UPFEM_API upfem_status upfem_params_check(const upfem_params *par, upfem_error *err);
/* Kozeny-Carman permeability (m^2), paper eq. 3: d^2 n^3 / (72 tau^2 (1-n)^2). */
UPFEM_API double upfem_kozeny_carman(double porosity, double grain_diameter, double tortuosity);
/* Adapter for params.permeability_fn: user points to double[2] = {diameter, tortuosity}. */
UPFEM_API double upfem_kozeny_carman_fn(void *user, double porosity);

/* ---- built-in elastic material ---- */
UPFEM_API upfem_status upfem_elastic_init(upfem_elastic *el, int n_points, double young,
                                           double poisson, double porosity,
                                           const double stress0[4], upfem_error *err);
UPFEM_API upfem_material upfem_elastic_material(upfem_elastic *el);
UPFEM_API void upfem_elastic_free(upfem_elastic *el);

/* ---- model ---- */
/* Builds the model, evaluates the material once with a zero increment to read the
   initial effective stress and porosity, and commits it. */
UPFEM_API upfem_status upfem_model_init(upfem_model *model, const upfem_mesh *mesh,
                                         const upfem_params *par, upfem_material mat,
                                         upfem_error *err);
UPFEM_API void upfem_model_free(upfem_model *model);

/* ---- boundary conditions (take effect in the next step, reached linearly over it) ---- */
/* Prescribe dof (node, comp) to the total value (m, or Pa for comp 2). */
UPFEM_API upfem_status upfem_model_fix(upfem_model *model, int node, int comp, double value,
                                        upfem_error *err);
UPFEM_API upfem_status upfem_model_fix_nodes(upfem_model *model, int n, const int *nodes,
                                              int comp, double value, upfem_error *err);
/* Release a prescribed dof. */
UPFEM_API upfem_status upfem_model_release(upfem_model *model, int node, int comp,
                                            upfem_error *err);
/* Normal pressure (Pa, positive pushes into the body) on edges; *load_id for later
   changes (may be NULL). */
UPFEM_API upfem_status upfem_model_add_pressure(upfem_model *model, int n_edges,
                                                 const int *edges, double pressure,
                                                 int *load_id, upfem_error *err);
UPFEM_API upfem_status upfem_model_set_pressure(upfem_model *model, int load_id,
                                                 double pressure, upfem_error *err);
/* Rigid link of component comp (0 or 1) of the nodes: one shared unknown, initially
   loaded by zero force. */
UPFEM_API upfem_status upfem_model_add_tie(upfem_model *model, int n_nodes, const int *nodes,
                                            int comp, int *tie_id, upfem_error *err);
UPFEM_API upfem_status upfem_model_set_tie_force(upfem_model *model, int tie_id, double force,
                                                  upfem_error *err);
UPFEM_API upfem_status upfem_model_set_tie_displacement(upfem_model *model, int tie_id,
                                                         double value, upfem_error *err);
/* The present pressures of every edge load and forces of every force-loaded tie count as
   already carried by the committed state: its reactions are taken under them, and the next
   step (and its sub-steps) ramps from them rather than from zero. For a material that
   starts in equilibrium with its loads (e.g. a cell prepared under the confinement the
   edges apply). */
UPFEM_API upfem_status upfem_model_set_loads_in_place(upfem_model *model, upfem_error *err);

/* ---- solution ---- */
/* Advance by dt (s, >= 0; 0 = instantaneous, undrained). On success everything is
   committed; on UPFEM_ERR_NOT_CONVERGED the model holds the last converged sub-step and
   model->last has the norms. */
UPFEM_API upfem_status upfem_model_step(upfem_model *model, double dt, upfem_error *err);

/* ---- results ---- */
/* Pressure at any node (mid-side nodes: mean of their two corners). */
UPFEM_API double upfem_model_node_pressure(const upfem_model *model, int node);
/* Pressure at a Gauss point and Darcy flux v = kappa (-grad p + rho_f g) (m/s). */
UPFEM_API double upfem_model_point_pressure(const upfem_model *model, int point);
UPFEM_API void upfem_model_point_flux(const upfem_model *model, int point, double v[2]);
/* Permeability k (m^2) of a Gauss point from its committed porosity. */
UPFEM_API double upfem_model_point_permeability(const upfem_model *model, int point);
/* Internal minus external force on a dof (the reaction where it is prescribed), N. */
UPFEM_API double upfem_model_reaction(const upfem_model *model, int node, int comp);
/* Recompute the reactions of the committed state under the present loads (they are
   otherwise those of the last Newton iteration); e.g. after changing loads or restoring. */
UPFEM_API void upfem_model_update_reactions(upfem_model *model);
/* Sum of the reactions of a tie's members (N); for a force-loaded tie this is ~0. */
UPFEM_API double upfem_model_tie_reaction(const upfem_model *model, int tie_id);
UPFEM_API double upfem_model_tie_value(const upfem_model *model, int tie_id);

/* ---- writers (left out under UPFEM_NO_STDIO) ---- */
/* A Gauss-point field for the writers: n_comp values per point. */
typedef struct upfem_field {
    const char *name;
    int n_comp;
    const double *values;
} upfem_field;
#ifndef UPFEM_NO_STDIO
/* CSV, one row per node: node,x,y,ux,uy,p */
UPFEM_API upfem_status upfem_write_nodes_csv(const upfem_model *model, const char *path,
                                              upfem_error *err);
/* CSV, one row per Gauss point: point,element,x,y,s11,s22,s12,e11,e22,e12,p,vx,vy,porosity,k
   then the extra fields. */
UPFEM_API upfem_status upfem_write_points_csv(const upfem_model *model, const char *path,
                                               int n_fields, const upfem_field *fields,
                                               upfem_error *err);
/* Legacy VTK unstructured grid for ParaView: each element split into its four Gauss-point
   quadrants (cell data: stress, strain, flux, porosity and the extra fields), nodal
   displacement and pressure as point data. */
UPFEM_API upfem_status upfem_write_vtk(const upfem_model *model, const char *path,
                                        int n_fields, const upfem_field *fields,
                                        upfem_error *err);
#endif

/* ---- checkpoint ---- */
/* Writes the committed state (time, unknowns, Gauss-point state, loads) into buf of cap
   bytes and its byte count to *size (may be NULL); buf == NULL only reports the size. */
UPFEM_API upfem_status upfem_model_save(const upfem_model *model, void *buf, size_t cap,
                                        size_t *size, upfem_error *err);
/* Restores a state saved from a model with the same mesh and options; a buffer that is
   not ours, damaged or from another model is refused and the model is untouched. The
   material's own state is the material's business. */
UPFEM_API upfem_status upfem_model_restore(upfem_model *model, const void *buf, size_t size,
                                            upfem_error *err);

/* ---- closed-form solutions for verification ---- */
/* Terzaghi 1D consolidation: excess pressure at depth z below the drained face of a
   column of height H, consolidation coefficient cv (m^2/s), initial pressure p0. */
UPFEM_API double upfem_terzaghi_pressure(double z, double t, double H, double cv, double p0,
                                          int n_terms);
/* Mandel's problem (plane strain, rigid smooth platens, total force 2F (N/m) on a
   specimen 2a wide, drained sides): pressure at x (0 = centre) and time t, for drained
   Poisson ratio nu, undrained nu_u, Skempton B and consolidation coefficient c. */
UPFEM_API double upfem_mandel_pressure(double x, double t, double a, double F, double nu,
                                        double nu_u, double B, double c, int n_terms);

/* ---- verification problems, built and ready to step ----
   Terzaghi: a column width x height, nx x ny elements, bottom u_y = 0, sides u_x = 0,
     top loaded by the pressure q = load (Pa), drained at the top when drained is set,
     impervious elsewhere. p0 = undrained pressure q/(1 + S M), cv = kappa/(S + 1/M),
     with S = n/K_f and the oedometric modulus M.
   Mandel: the quarter [0, width] x [0, height] of a specimen 2 width wide, symmetry on
     x = 0 and y = 0, drained traction-free side x = width, a rigid smooth platen on top
     carrying the force load = F (N per thickness; 2F on the whole specimen). Biot
     constants from the 3D relations with incompressible grains: B = M/(K + M),
     nu_u, c = kappa M (K + 4G/3)/(K + M + 4G/3), p0 = F B (1 + nu_u)/(3 width).
   The problem struct holds the mesh the model borrows: do not move it after init. */
typedef struct upfem_poro_case {
    double young, poisson;      /* drained skeleton (Pa, -) */
    double permeability;        /* k (m^2) */
    double fluid_viscosity;     /* Pa s */
    double fluid_bulk_modulus;  /* Pa, may be INFINITY */
    double porosity;
    double width, height;       /* m */
    int nx, ny;                 /* elements */
    double load;                /* Terzaghi: q (Pa, compressive); Mandel: F (N) */
    bool drained;               /* Terzaghi only: p = 0 on top */
    upfem_solver solver;
} upfem_poro_case;

typedef struct upfem_poro_problem {
    upfem_mesh mesh;
    upfem_model model;
    upfem_elastic elastic;
    upfem_poro_case spec;
    double p0;                  /* undrained pressure right after the load (Pa) */
    double cv;                  /* consolidation coefficient (m^2/s) */
    double skempton_b, nu_undrained; /* Mandel */
    int centre_node;            /* node at (0, 0) */
    int tie;                    /* Mandel: the platen tie */
    int load_id;                /* Terzaghi: the top pressure load */
} upfem_poro_problem;

/* Defaults: E = 1e7 Pa, nu = 0.25, k = 1e-10 m^2, mu = 1e-3 Pa s, K_f = 2.2e9 Pa,
   n = 0.3, a 0.1 x 1 m column of 1 x 40 elements loaded by 1e5 Pa, drained top. */
UPFEM_API void upfem_terzaghi_default(upfem_poro_case *c);
/* Defaults: E = 1e8 Pa, nu = 0.2, k = 1e-12 m^2, mu = 1e-3 Pa s, K_f = 2e9 Pa, n = 0.3,
   a = b = 1 m on 10 x 4 elements, F = 1e6 N. */
UPFEM_API void upfem_mandel_default(upfem_poro_case *c);
UPFEM_API upfem_status upfem_terzaghi_init(upfem_poro_problem *pb, const upfem_poro_case *c,
                                            upfem_error *err);
UPFEM_API upfem_status upfem_mandel_init(upfem_poro_problem *pb, const upfem_poro_case *c,
                                          upfem_error *err);
UPFEM_API void upfem_poro_problem_free(upfem_poro_problem *pb);

#ifdef __cplusplus
}
#endif
#endif /* UPFEM_H_INCLUDED */

/* ======================================================================== */
#if defined(UP_FEM_IMPLEMENTATION) && !defined(UPFEM_IMPLEMENTATION)
#define UPFEM_IMPLEMENTATION
#endif
#ifdef UPFEM_IMPLEMENTATION
#ifndef UPFEM_IMPLEMENTATION_DONE
#define UPFEM_IMPLEMENTATION_DONE

#include <lapacke.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#if defined(UPFEM_MALLOC) && !defined(UPFEM_FREE) || !defined(UPFEM_MALLOC) && defined(UPFEM_FREE)
#error "define both UPFEM_MALLOC and UPFEM_FREE, or neither"
#endif
#ifndef UPFEM_MALLOC
#define UPFEM_MALLOC(size) malloc(size)
#define UPFEM_FREE(ptr) free(ptr)
#endif
#ifndef UPFEM_ASSERT
#include <assert.h>
#define UPFEM_ASSERT(c) assert(c)
#endif

#define UPFEM__G 0.57735026918962576451 /* 1/sqrt(3) */
#define UPFEM__PI 3.14159265358979323846

static const double upfem__corner_xi[4][2] = { { -1, -1 }, { 1, -1 }, { 1, 1 }, { -1, 1 } };
static const double upfem__node_xi[8][2] = { { -1, -1 }, { 1, -1 }, { 1, 1 }, { -1, 1 },
                                             { 0, -1 },  { 1, 0 },  { 0, 1 }, { -1, 0 } };

static upfem_status upfem__fail(upfem_error *err, upfem_status code, const char *fmt, ...)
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

static double upfem__now(void)
{
    struct timespec ts;
    timespec_get(&ts, TIME_UTC);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static void *upfem__calloc(size_t count, size_t size)
{
    if (size && count > (size_t)-1 / size) return NULL;
    size_t bytes = count * size;
    void *p = UPFEM_MALLOC(bytes ? bytes : 1);
    if (p) memset(p, 0, bytes ? bytes : 1);
    return p;
}

static void upfem__log(const upfem_model *m, const char *fmt, ...)
{
    if (!m->par.log) return;
    char buf[400];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    m->par.log(m->par.log_user, buf);
}

UPFEM_API const char *upfem_status_name(upfem_status code)
{
    static const char *names[] = {
#define UPFEM__NAME(c, text) #c,
        UPFEM_STATUS_LIST(UPFEM__NAME)
#undef UPFEM__NAME
    };
    if ((int)code < 0 || code >= UPFEM_STATUS_COUNT) return "UPFEM_UNKNOWN_STATUS";
    return names[code];
}

/* ---- shape functions ---- */

static void upfem__q8(double xi, double eta, double N[8], double dN[16])
{
    for (int a = 0; a < 8; a++) {
        double xa = upfem__node_xi[a][0], ya = upfem__node_xi[a][1];
        double n, dx, dy;
        if (a < 4) {
            n = 0.25 * (1 + xi * xa) * (1 + eta * ya) * (xi * xa + eta * ya - 1);
            dx = 0.25 * xa * (1 + eta * ya) * (2 * xi * xa + eta * ya);
            dy = 0.25 * ya * (1 + xi * xa) * (xi * xa + 2 * eta * ya);
        } else if (xa == 0) {
            n = 0.5 * (1 - xi * xi) * (1 + eta * ya);
            dx = -xi * (1 + eta * ya);
            dy = 0.5 * ya * (1 - xi * xi);
        } else {
            n = 0.5 * (1 + xi * xa) * (1 - eta * eta);
            dx = 0.5 * xa * (1 - eta * eta);
            dy = -eta * (1 + xi * xa);
        }
        N[a] = n;
        dN[2 * a] = dx;
        dN[2 * a + 1] = dy;
    }
}

static void upfem__q4(double xi, double eta, double N[4], double dN[8])
{
    for (int a = 0; a < 4; a++) {
        double xa = upfem__corner_xi[a][0], ya = upfem__corner_xi[a][1];
        N[a] = 0.25 * (1 + xi * xa) * (1 + eta * ya);
        dN[2 * a] = 0.25 * xa * (1 + eta * ya);
        dN[2 * a + 1] = 0.25 * ya * (1 + xi * xa);
    }
}

/* Jacobian J_ij = d x_i / d xi_j of element e at (xi, eta); returns det J. */
static double upfem__jacobian(const upfem_mesh *mesh, int e, double xi, double eta, double J[4],
                              double N[8], double dN[16])
{
    upfem__q8(xi, eta, N, dN);
    J[0] = J[1] = J[2] = J[3] = 0;
    for (int a = 0; a < 8; a++) {
        const double *x = mesh->xy + 2 * mesh->conn[8 * e + a];
        J[0] += x[0] * dN[2 * a];
        J[1] += x[0] * dN[2 * a + 1];
        J[2] += x[1] * dN[2 * a];
        J[3] += x[1] * dN[2 * a + 1];
    }
    return J[0] * J[3] - J[1] * J[2];
}

/* ---- mesh ---- */

UPFEM_API void upfem_mesh_free(upfem_mesh *mesh)
{
    if (!mesh) return;
    UPFEM_FREE(mesh->xy);
    UPFEM_FREE(mesh->conn);
    memset(mesh, 0, sizeof *mesh);
}

static upfem_status upfem__mesh_check(const upfem_mesh *mesh, upfem_error *err)
{
    for (int i = 0; i < 2 * mesh->n_nodes; i++)
        if (!isfinite(mesh->xy[i]))
            return upfem__fail(err, UPFEM_ERR_BAD_MESH, "node %d coordinate %d = %g: must be finite",
                               i / 2, i % 2, mesh->xy[i]);
    for (int i = 0; i < 8 * mesh->n_elems; i++)
        if (mesh->conn[i] < 0 || mesh->conn[i] >= mesh->n_nodes)
            return upfem__fail(err, UPFEM_ERR_BAD_MESH,
                               "element %d node %d = %d: must be in [0, %d)", i / 8, i % 8,
                               mesh->conn[i], mesh->n_nodes);
    for (int e = 0; e < mesh->n_elems; e++) {
        for (int a = 0; a < 8; a++)
            for (int b = a + 1; b < 8; b++)
                if (mesh->conn[8 * e + a] == mesh->conn[8 * e + b])
                    return upfem__fail(err, UPFEM_ERR_BAD_MESH,
                                       "element %d uses node %d twice", e, mesh->conn[8 * e + a]);
        /* Size scale: the squared diagonal; a Jacobian below 1e-10 of it is degenerate. */
        const double *x0 = mesh->xy + 2 * mesh->conn[8 * e], *x2 = mesh->xy + 2 * mesh->conn[8 * e + 2];
        double d2 = (x2[0] - x0[0]) * (x2[0] - x0[0]) + (x2[1] - x0[1]) * (x2[1] - x0[1]);
        static const double pts[8][2] = { { -1, -1 }, { 1, -1 }, { 1, 1 }, { -1, 1 },
                                          { -UPFEM__G, -UPFEM__G }, { UPFEM__G, -UPFEM__G },
                                          { UPFEM__G, UPFEM__G }, { -UPFEM__G, UPFEM__G } };
        for (int q = 0; q < 8; q++) {
            double J[4], N[8], dN[16];
            double det = upfem__jacobian(mesh, e, pts[q][0], pts[q][1], J, N, dN);
            if (!(det > 1e-10 * 0.25 * d2))
                return upfem__fail(err, UPFEM_ERR_BAD_MESH,
                                   "element %d: Jacobian %g at (%g, %g) is %s (nodes must be "
                                   "counter-clockwise, corners first)",
                                   e, det, pts[q][0], pts[q][1], det <= 0 ? "not positive" : "tiny");
        }
    }
    return UPFEM_OK;
}

UPFEM_API upfem_status upfem_mesh_from_arrays(upfem_mesh *mesh, int n_nodes, const double *xy,
                                               int n_elems, const int *conn, upfem_error *err)
{
    if (!mesh || !xy || !conn) return upfem__fail(err, UPFEM_ERR_BAD_ARG, "mesh, xy and conn must not be NULL");
    if (n_nodes < 8 || n_elems < 1)
        return upfem__fail(err, UPFEM_ERR_BAD_ARG, "n_nodes = %d, n_elems = %d: need >= 8 and >= 1",
                           n_nodes, n_elems);
    if ((size_t)n_elems > ((size_t)1 << 28))
        return upfem__fail(err, UPFEM_ERR_BAD_ARG, "n_elems = %d: too large", n_elems);
    upfem_mesh tmp = { n_nodes, NULL, n_elems, NULL };
    tmp.xy = (double *)upfem__calloc((size_t)n_nodes * 2, sizeof(double));
    tmp.conn = (int *)upfem__calloc((size_t)n_elems * 8, sizeof(int));
    if (!tmp.xy || !tmp.conn) {
        upfem_mesh_free(&tmp);
        return upfem__fail(err, UPFEM_ERR_NO_MEMORY, "mesh of %d nodes, %d elements", n_nodes, n_elems);
    }
    memcpy(tmp.xy, xy, sizeof(double) * 2 * (size_t)n_nodes);
    memcpy(tmp.conn, conn, sizeof(int) * 8 * (size_t)n_elems);
    upfem_status st = upfem__mesh_check(&tmp, err);
    if (st) {
        upfem_mesh_free(&tmp);
        return st;
    }
    *mesh = tmp;
    return UPFEM_OK;
}

UPFEM_API upfem_status upfem_mesh_rectangle(upfem_mesh *mesh, double width, double height,
                                             int nx, int ny, upfem_error *err)
{
    if (!mesh) return upfem__fail(err, UPFEM_ERR_BAD_ARG, "mesh is NULL");
    if (!(isfinite(width) && width > 0) || !(isfinite(height) && height > 0))
        return upfem__fail(err, UPFEM_ERR_BAD_ARG, "width = %g, height = %g: must be finite and > 0",
                           width, height);
    if (nx < 1 || ny < 1 || nx > 4096 || ny > 4096)
        return upfem__fail(err, UPFEM_ERR_BAD_ARG, "nx = %d, ny = %d: must be in [1, 4096]", nx, ny);
    int n_nodes = (2 * nx + 1) * (ny + 1) + (nx + 1) * ny;
    int n_elems = nx * ny;
    double *xy = (double *)upfem__calloc((size_t)n_nodes * 2, sizeof(double));
    int *conn = (int *)upfem__calloc((size_t)n_elems * 8, sizeof(int));
    if (!xy || !conn) {
        UPFEM_FREE(xy);
        UPFEM_FREE(conn);
        return upfem__fail(err, UPFEM_ERR_NO_MEMORY, "rectangle mesh %dx%d", nx, ny);
    }
    /* Rows of nodes bottom to top: full rows (2nx+1 nodes) at element edges, rows of
       nx+1 mid-side nodes in between. */
    int k = 0;
    for (int r = 0; r <= 2 * ny; r++) {
        double y = height * r / (2.0 * ny);
        if (r % 2 == 0)
            for (int i = 0; i <= 2 * nx; i++, k++) { xy[2 * k] = width * i / (2.0 * nx); xy[2 * k + 1] = y; }
        else
            for (int i = 0; i <= nx; i++, k++) { xy[2 * k] = width * i / (double)nx; xy[2 * k + 1] = y; }
    }
    int per2 = 3 * nx + 2; /* nodes in a full row plus a mid row */
    for (int j = 0; j < ny; j++)
        for (int i = 0; i < nx; i++) {
            int *c = conn + 8 * (j * nx + i);
            int b = j * per2, m = b + 2 * nx + 1, t = (j + 1) * per2;
            c[0] = b + 2 * i;
            c[1] = b + 2 * i + 2;
            c[2] = t + 2 * i + 2;
            c[3] = t + 2 * i;
            c[4] = b + 2 * i + 1;
            c[5] = m + i + 1;
            c[6] = t + 2 * i + 1;
            c[7] = m + i;
        }
    mesh->n_nodes = n_nodes;
    mesh->xy = xy;
    mesh->n_elems = n_elems;
    mesh->conn = conn;
    return UPFEM_OK;
}

UPFEM_API int upfem_mesh_nodes_where(const upfem_mesh *mesh, int axis, double value, double tol,
                                      int *out, int cap)
{
    int n = 0;
    if (!mesh || axis < 0 || axis > 1) return 0;
    for (int i = 0; i < mesh->n_nodes; i++)
        if (fabs(mesh->xy[2 * i + axis] - value) <= tol) {
            if (out && n < cap) out[n] = i;
            n++;
        }
    return n;
}

UPFEM_API int upfem_mesh_edges_where(const upfem_mesh *mesh, int axis, double value, double tol,
                                      int *out, int cap)
{
    int n = 0;
    if (!mesh || axis < 0 || axis > 1) return 0;
    for (int e = 0; e < mesh->n_elems; e++)
        for (int s = 0; s < 4; s++) {
            int nodes[3] = { mesh->conn[8 * e + s], mesh->conn[8 * e + 4 + s], mesh->conn[8 * e + (s + 1) % 4] };
            int on = 1;
            for (int a = 0; a < 3; a++)
                if (fabs(mesh->xy[2 * nodes[a] + axis] - value) > tol) on = 0;
            if (on) {
                if (out && n < cap) out[n] = 4 * e + s;
                n++;
            }
        }
    return n;
}

UPFEM_API void upfem_mesh_point_position(const upfem_mesh *mesh, int g, double xy[2])
{
    int e = g / 4, q = g % 4;
    double N[8], dN[16];
    upfem__q8(UPFEM__G * upfem__corner_xi[q][0], UPFEM__G * upfem__corner_xi[q][1], N, dN);
    xy[0] = xy[1] = 0;
    for (int a = 0; a < 8; a++) {
        const double *xa = mesh->xy + 2 * mesh->conn[8 * e + a];
        xy[0] += N[a] * xa[0];
        xy[1] += N[a] * xa[1];
    }
}

/* ---- parameters ---- */

UPFEM_API void upfem_params_default(upfem_params *par)
{
    memset(par, 0, sizeof *par);
    par->thickness = 1.0;
    par->biot_alpha = 1.0;
    par->fluid_bulk_modulus = 2.2e9;
    par->fluid_viscosity = 8.9e-4;
    par->permeability = 4.2e-11;
    par->solid_density = 2650.0;
    par->fluid_density = 1000.0;
    par->theta = 1.0;
    par->solver = UPFEM_SOLVER_BANDED;
    par->max_iterations = 25;
    par->tol_force = 1e-8;
    par->tol_flow = 1e-8;
    par->tol_correction = 0.0;
    par->max_cuts = 6;
    par->path_after = 0;
    par->path_tie = 0;
    par->path_arc = 0.25;
    par->path_max_substeps = 200;
    par->path_easy = 5;
    par->path_grow = 2;
    par->path_hard = 12;
    par->path_shrink = 0.5;
}

UPFEM_API upfem_status upfem_params_check(const upfem_params *par, upfem_error *err)
{
    if (!par) return upfem__fail(err, UPFEM_ERR_BAD_ARG, "params is NULL");
#define UPFEM__REQ(cond, name, val, what)                                                     \
    if (!(cond)) return upfem__fail(err, UPFEM_ERR_BAD_ARG, "params.%s = %g: %s", name, (double)(val), what)
    UPFEM__REQ(isfinite(par->thickness) && par->thickness > 0, "thickness", par->thickness, "must be finite and > 0 (m)");
    UPFEM__REQ(par->biot_alpha >= 0 && par->biot_alpha <= 1, "biot_alpha", par->biot_alpha, "must be in [0, 1]");
    UPFEM__REQ(par->fluid_bulk_modulus > 0 && !isnan(par->fluid_bulk_modulus), "fluid_bulk_modulus",
                par->fluid_bulk_modulus, "must be > 0 (Pa; INFINITY = incompressible fluid)");
    UPFEM__REQ(isfinite(par->fluid_viscosity) && par->fluid_viscosity > 0, "fluid_viscosity",
                par->fluid_viscosity, "must be finite and > 0 (Pa s)");
    UPFEM__REQ(isfinite(par->permeability) && par->permeability >= 0, "permeability", par->permeability,
                "must be finite and >= 0 (m^2)");
    UPFEM__REQ(isfinite(par->gravity[0]) && isfinite(par->gravity[1]), "gravity",
                isfinite(par->gravity[0]) ? par->gravity[1] : par->gravity[0], "must be finite (m/s^2)");
    UPFEM__REQ(isfinite(par->solid_density) && par->solid_density >= 0, "solid_density", par->solid_density,
                "must be finite and >= 0 (kg/m^3)");
    UPFEM__REQ(isfinite(par->fluid_density) && par->fluid_density >= 0, "fluid_density", par->fluid_density,
                "must be finite and >= 0 (kg/m^3)");
    UPFEM__REQ(par->theta >= 0.5 && par->theta <= 1, "theta", par->theta, "must be in [0.5, 1]");
    UPFEM__REQ(par->solver == UPFEM_SOLVER_BANDED || par->solver == UPFEM_SOLVER_DENSE, "solver",
                par->solver, "must be UPFEM_SOLVER_BANDED or UPFEM_SOLVER_DENSE");
    UPFEM__REQ(par->max_iterations >= 1 && par->max_iterations <= 10000, "max_iterations",
                par->max_iterations, "must be in [1, 10000]");
    UPFEM__REQ(isfinite(par->tol_force) && par->tol_force > 0, "tol_force", par->tol_force, "must be > 0");
    UPFEM__REQ(isfinite(par->tol_flow) && par->tol_flow > 0, "tol_flow", par->tol_flow, "must be > 0");
    UPFEM__REQ(isfinite(par->tol_correction) && par->tol_correction >= 0, "tol_correction",
                par->tol_correction, "must be >= 0");
    UPFEM__REQ(par->max_cuts >= 0 && par->max_cuts <= 30, "max_cuts", par->max_cuts, "must be in [0, 30]");
    UPFEM__REQ(par->accept_within == 0 || (isfinite(par->accept_within) && par->accept_within >= 1), "accept_within",
                par->accept_within, "must be 0 (any residual) or finite and >= 1");
    UPFEM__REQ(par->relaxation == UPFEM_RELAX_NONE || par->relaxation == UPFEM_RELAX_AITKEN ||
                   par->relaxation == UPFEM_RELAX_ANDERSON,
               "relaxation", par->relaxation, "must be UPFEM_RELAX_NONE, UPFEM_RELAX_AITKEN or UPFEM_RELAX_ANDERSON");
    UPFEM__REQ(par->path_after >= 0 && par->path_after <= 10000, "path_after", par->path_after,
                "must be in [0, 10000] (0 = no path following)");
    UPFEM__REQ(par->path_tie >= 0, "path_tie", par->path_tie, "must be >= 0");
    UPFEM__REQ(par->path_arc > 0 && par->path_arc <= 1, "path_arc", par->path_arc, "must be in (0, 1]");
    UPFEM__REQ(par->path_max_substeps >= 1 && par->path_max_substeps <= 100000, "path_max_substeps",
                par->path_max_substeps, "must be in [1, 100000]");
    UPFEM__REQ(par->path_easy >= 0 && par->path_easy <= 10000, "path_easy", par->path_easy, "must be in [0, 10000]");
    UPFEM__REQ(par->path_hard >= par->path_easy && par->path_hard <= 10000, "path_hard", par->path_hard,
                "must be in [path_easy, 10000]");
    UPFEM__REQ(isfinite(par->path_grow) && par->path_grow >= 1 && par->path_grow <= 100, "path_grow", par->path_grow,
                "must be in [1, 100]");
    UPFEM__REQ(par->path_shrink > 0 && par->path_shrink <= 1, "path_shrink", par->path_shrink, "must be in (0, 1]");
    UPFEM__REQ(par->path_hopeless >= 0 && par->path_hopeless <= 10000, "path_hopeless", par->path_hopeless,
                "must be in [0, 10000] (0 = never)");
    UPFEM__REQ(par->path_stall >= 0 && par->path_stall <= 10000, "path_stall", par->path_stall,
                "must be in [0, 10000] (0 = never)");
    UPFEM__REQ(par->path_jump == 0 || (isfinite(par->path_jump) && par->path_jump >= 1), "path_jump", par->path_jump,
                "must be 0 (never) or finite and >= 1");
    UPFEM__REQ(par->line_search >= 0 && par->line_search <= 30, "line_search", par->line_search,
                "must be in [0, 30] (0 = never)");
#undef UPFEM__REQ
    return UPFEM_OK;
}

UPFEM_API double upfem_kozeny_carman(double n, double d, double tau)
{
    if (!(n > 0 && n < 1) || !(d > 0) || !(tau > 0)) return NAN;
    return d * d * n * n * n / (72.0 * tau * tau * (1 - n) * (1 - n));
}

UPFEM_API double upfem_kozeny_carman_fn(void *user, double porosity)
{
    const double *dt = (const double *)user;
    return upfem_kozeny_carman(porosity, dt[0], dt[1]);
}

/* ---- elastic material ---- */

static upfem_status upfem__elastic_trial(void *user, int n, const double *grad_du, double dt,
                                         double *stress, double *tangent, double *porosity,
                                         upfem_error *err)
{
    (void)dt;
    upfem_elastic *el = (upfem_elastic *)user;
    if (n != el->n_points)
        return upfem__fail(err, UPFEM_ERR_MATERIAL, "elastic material has %d points, asked for %d",
                           el->n_points, n);
    double lam = el->young * el->poisson / ((1 + el->poisson) * (1 - 2 * el->poisson));
    double mu = el->young / (2 * (1 + el->poisson));
    for (int g = 0; g < n; g++) {
        const double *H = grad_du + 4 * g;
        double *e = el->strain_trial + 4 * g, *s = stress + 4 * g, *D = tangent + 16 * g;
        const double *e0 = el->strain + 4 * g;
        e[0] = e0[0] + H[0];
        e[1] = e0[1] + 0.5 * (H[1] + H[2]);
        e[2] = e[1];
        e[3] = e0[3] + H[3];
        double tr = e[0] + e[3];
        for (int k = 0; k < 4; k++) s[k] = el->stress0[k] + 2 * mu * e[k];
        s[0] += lam * tr;
        s[3] += lam * tr;
        for (int ij = 0; ij < 4; ij++)
            for (int kl = 0; kl < 4; kl++) {
                int i = ij / 2, j = ij % 2, k = kl / 2, l = kl % 2;
                D[4 * ij + kl] = lam * (i == j) * (k == l) + mu * ((i == k) * (j == l) + (i == l) * (j == k));
            }
        porosity[g] = el->porosity0;
    }
    return UPFEM_OK;
}

static upfem_status upfem__elastic_commit(void *user, int n, upfem_error *err)
{
    upfem_elastic *el = (upfem_elastic *)user;
    if (n != el->n_points)
        return upfem__fail(err, UPFEM_ERR_MATERIAL, "elastic material has %d points, asked for %d",
                           el->n_points, n);
    memcpy(el->strain, el->strain_trial, sizeof(double) * 4 * (size_t)n);
    return UPFEM_OK;
}

UPFEM_API upfem_status upfem_elastic_init(upfem_elastic *el, int n_points, double young,
                                           double poisson, double porosity,
                                           const double stress0[4], upfem_error *err)
{
    if (!el) return upfem__fail(err, UPFEM_ERR_BAD_ARG, "elastic material is NULL");
    if (n_points < 1) return upfem__fail(err, UPFEM_ERR_BAD_ARG, "n_points = %d: must be >= 1", n_points);
    if (!(isfinite(young) && young > 0))
        return upfem__fail(err, UPFEM_ERR_BAD_ARG, "young = %g: must be finite and > 0", young);
    if (!(poisson > -1 && poisson < 0.5))
        return upfem__fail(err, UPFEM_ERR_BAD_ARG, "poisson = %g: must be in (-1, 0.5)", poisson);
    if (!(porosity >= 0 && porosity < 1))
        return upfem__fail(err, UPFEM_ERR_BAD_ARG, "porosity = %g: must be in [0, 1)", porosity);
    if (stress0)
        for (int k = 0; k < 4; k++)
            if (!isfinite(stress0[k]))
                return upfem__fail(err, UPFEM_ERR_BAD_ARG, "stress0[%d] = %g: must be finite", k, stress0[k]);
    double *a = (double *)upfem__calloc((size_t)n_points * 8, sizeof(double));
    if (!a) return upfem__fail(err, UPFEM_ERR_NO_MEMORY, "elastic material of %d points", n_points);
    memset(el, 0, sizeof *el);
    el->young = young;
    el->poisson = poisson;
    el->porosity0 = porosity;
    if (stress0) memcpy(el->stress0, stress0, sizeof el->stress0);
    el->n_points = n_points;
    el->strain = a;
    el->strain_trial = a + 4 * (size_t)n_points;
    return UPFEM_OK;
}

UPFEM_API upfem_material upfem_elastic_material(upfem_elastic *el)
{
    upfem_material m = { .trial = upfem__elastic_trial, .commit = upfem__elastic_commit, .user = el };
    return m;
}

UPFEM_API void upfem_elastic_free(upfem_elastic *el)
{
    if (!el) return;
    UPFEM_FREE(el->strain);
    memset(el, 0, sizeof *el);
}

/* ---- model set-up ---- */

UPFEM_API void upfem_model_free(upfem_model *m)
{
    if (!m) return;
    double *dbl[] = { m->u, m->p, m->stress, m->grad_u, m->porosity, m->tangent, m->point_xy,
                      m->point_w, m->point_N, m->point_dN, m->point_Np, m->point_dNp, m->target,
                      m->f_reaction, m->u_trial, m->p_trial, m->u_start, m->p_start,
                      m->stress_trial, m->tangent_trial, m->porosity_trial, m->grad_du, m->presc,
                      m->u_best, m->p_best, m->u_mark, m->p_mark, m->prev_corr, m->path_b, m->path_dir, m->path_work, m->mix,
                      m->res, m->res_terms,
                      m->ext, m->sol, m->mat_a, m->mat_copy, m->refine };
    for (size_t i = 0; i < sizeof dbl / sizeof dbl[0]; i++) UPFEM_FREE(dbl[i]);
    UPFEM_FREE(m->has_dof);
    UPFEM_FREE(m->fixed);
    UPFEM_FREE(m->tie_of);
    UPFEM_FREE(m->node_order);
    UPFEM_FREE(m->eq);
    UPFEM_FREE(m->eq_field);
    UPFEM_FREE(m->ipiv);
    for (int i = 0; i < m->n_ties; i++) UPFEM_FREE(m->ties[i].members);
    UPFEM_FREE(m->ties);
    for (int i = 0; i < m->n_loads; i++) UPFEM_FREE(m->loads[i].edges);
    UPFEM_FREE(m->loads);
    memset(m, 0, sizeof *m);
}

/* Reverse Cuthill-McKee on the node graph (nodes sharing an element), from a
   pseudo-peripheral start node; ties broken by index so the order is deterministic.
   Nodes with the same rep[] (a rigid tie) are one vertex, placed together. */
static upfem_status upfem__rcm(const upfem_mesh *mesh, const int *rep, int *order)
{
    int nn = mesh->n_nodes, ne = mesh->n_elems;
    int *deg = (int *)upfem__calloc((size_t)nn + 1, sizeof(int));
    int *start = (int *)upfem__calloc((size_t)nn + 1, sizeof(int));
    int *adj = (int *)upfem__calloc((size_t)ne * 64, sizeof(int));
    int *level = (int *)upfem__calloc((size_t)nn, sizeof(int));
    int *queue = (int *)upfem__calloc((size_t)nn, sizeof(int));
    upfem_status st = UPFEM_OK;
    if (!deg || !start || !adj || !level || !queue) { st = UPFEM_ERR_NO_MEMORY; goto done; }
    /* adjacency with duplicates removed per node */
    for (int e = 0; e < ne; e++)
        for (int a = 0; a < 8; a++) deg[rep[mesh->conn[8 * e + a]]] += 7;
    for (int i = 0; i < nn; i++) start[i + 1] = start[i] + deg[i];
    memset(deg, 0, sizeof(int) * (size_t)nn);
    for (int e = 0; e < ne; e++)
        for (int a = 0; a < 8; a++) {
            int i = rep[mesh->conn[8 * e + a]];
            for (int b = 0; b < 8; b++) {
                int j = rep[mesh->conn[8 * e + b]];
                if (j == i) continue;
                int dup = 0;
                for (int k = start[i]; k < start[i] + deg[i]; k++)
                    if (adj[k] == j) { dup = 1; break; }
                if (!dup) adj[start[i] + deg[i]++] = j;
            }
        }
    /* sort each neighbour list by (degree, index) */
    for (int i = 0; i < nn; i++) {
        int *l = adj + start[i];
        for (int x = 1; x < deg[i]; x++) {
            int v = l[x], y = x - 1;
            while (y >= 0 && (deg[l[y]] > deg[v] || (deg[l[y]] == deg[v] && l[y] > v))) { l[y + 1] = l[y]; y--; }
            l[y + 1] = v;
        }
    }
    int n_done = 0, n_rep = 0;
    int *mark = (int *)upfem__calloc((size_t)nn, sizeof(int));
    if (!mark) { st = UPFEM_ERR_NO_MEMORY; goto done; }
    for (int i = 0; i < nn; i++) {
        if (rep[i] != i) mark[i] = 1; /* represented by its tie */
        else n_rep++;
    }
    while (n_done < n_rep) {
        /* start: unvisited node of least degree, then two sweeps towards the far end */
        int s = -1;
        for (int i = 0; i < nn; i++)
            if (!mark[i] && (s < 0 || deg[i] < deg[s])) s = i;
        for (int sweep = 0; sweep < 2; sweep++) {
            for (int i = 0; i < nn; i++) level[i] = -1;
            int qh = 0, qt = 0, last = s;
            queue[qt++] = s;
            level[s] = 0;
            while (qh < qt) {
                int v = queue[qh++];
                last = v;
                for (int k = start[v]; k < start[v] + deg[v]; k++)
                    if (level[adj[k]] < 0 && !mark[adj[k]]) { level[adj[k]] = level[v] + 1; queue[qt++] = adj[k]; }
            }
            int best = last;
            for (int k = 0; k < qt; k++) {
                int v = queue[k];
                if (level[v] == level[last] && (deg[v] < deg[best] || (deg[v] == deg[best] && v < best))) best = v;
            }
            s = best;
        }
        int qh = n_done, qt = n_done;
        order[qt++] = s;
        mark[s] = 1;
        while (qh < qt) {
            int v = order[qh++];
            for (int k = start[v]; k < start[v] + deg[v]; k++)
                if (!mark[adj[k]]) { mark[adj[k]] = 1; order[qt++] = adj[k]; }
        }
        n_done = qt;
    }
    /* reverse, then expand each tie vertex into its member nodes */
    for (int i = 0; i < n_rep; i++) queue[i] = order[n_rep - 1 - i];
    int k = 0;
    for (int i = 0; i < n_rep; i++) {
        order[k++] = queue[i];
        for (int j = 0; j < nn; j++)
            if (rep[j] == queue[i] && j != queue[i]) order[k++] = j;
    }
    UPFEM_FREE(mark);
done:
    UPFEM_FREE(deg);
    UPFEM_FREE(start);
    UPFEM_FREE(adj);
    UPFEM_FREE(level);
    UPFEM_FREE(queue);
    return st;
}

static double upfem__point_kappa(const upfem_model *m, int g, double porosity, int *bad)
{
    double k = m->par.permeability_fn ? m->par.permeability_fn(m->par.permeability_user, porosity)
                                      : m->par.permeability;
    if (!(isfinite(k) && k >= 0)) {
        if (bad) *bad = 1;
        (void)g;
        return 0;
    }
    return k / m->par.fluid_viscosity;
}

static upfem_status upfem__check_material_output(const upfem_model *m, const double *stress,
                                                 const double *tangent, const double *porosity,
                                                 upfem_error *err)
{
    for (int g = 0; g < m->n_points; g++) {
        for (int k = 0; k < 4; k++)
            if (!isfinite(stress[4 * g + k]))
                return upfem__fail(err, UPFEM_ERR_MATERIAL, "Gauss point %d: stress[%d] = %g is not finite",
                                   g, k, stress[4 * g + k]);
        for (int k = 0; k < 16; k++)
            if (!isfinite(tangent[16 * g + k]))
                return upfem__fail(err, UPFEM_ERR_MATERIAL, "Gauss point %d: tangent[%d] = %g is not finite",
                                   g, k, tangent[16 * g + k]);
        if (!(porosity[g] >= 0 && porosity[g] < 1))
            return upfem__fail(err, UPFEM_ERR_MATERIAL, "Gauss point %d: porosity %g not in [0, 1)", g,
                               porosity[g]);
        if (!m->par.dry) {
            int bad = 0;
            upfem__point_kappa(m, g, porosity[g], &bad);
            if (bad)
                return upfem__fail(err, UPFEM_ERR_BAD_ARG,
                                   "Gauss point %d: permeability of porosity %g is not finite or < 0", g,
                                   porosity[g]);
        }
    }
    return UPFEM_OK;
}

UPFEM_API upfem_status upfem_model_init(upfem_model *model, const upfem_mesh *mesh,
                                         const upfem_params *par, upfem_material mat,
                                         upfem_error *err)
{
    if (!model || !mesh || !par) return upfem__fail(err, UPFEM_ERR_BAD_ARG, "model, mesh and params must not be NULL");
    if (!mat.trial || !mat.commit) return upfem__fail(err, UPFEM_ERR_BAD_ARG, "material trial and commit must be set");
    if (!mesh->xy || !mesh->conn || mesh->n_nodes < 8 || mesh->n_elems < 1)
        return upfem__fail(err, UPFEM_ERR_BAD_MESH, "mesh is empty (n_nodes = %d, n_elems = %d)",
                           mesh->n_nodes, mesh->n_elems);
    upfem_status st = upfem_params_check(par, err);
    if (st) return st;
    st = upfem__mesh_check(mesh, err);
    if (st) return st;

    upfem_model m;
    memset(&m, 0, sizeof m);
    m.mesh = mesh;
    m.par = *par;
    m.mat = mat;
    int nn = mesh->n_nodes, np = 4 * mesh->n_elems;
    m.n_nodes = nn;
    m.n_points = np;
    size_t n3 = 3 * (size_t)nn;
#define UPFEM__ALLOC(ptr, count, type)                                           \
    do {                                                                          \
        (ptr) = (type *)upfem__calloc((size_t)(count), sizeof(type));             \
        if (!(ptr)) { st = UPFEM_ERR_NO_MEMORY; goto fail; }                      \
    } while (0)
    UPFEM__ALLOC(m.u, 2 * (size_t)nn, double);
    UPFEM__ALLOC(m.p, nn, double);
    UPFEM__ALLOC(m.u_trial, 2 * (size_t)nn, double);
    UPFEM__ALLOC(m.p_trial, nn, double);
    UPFEM__ALLOC(m.u_start, 2 * (size_t)nn, double);
    UPFEM__ALLOC(m.p_start, nn, double);
    UPFEM__ALLOC(m.stress, 4 * (size_t)np, double);
    UPFEM__ALLOC(m.stress_trial, 4 * (size_t)np, double);
    UPFEM__ALLOC(m.grad_u, 4 * (size_t)np, double);
    UPFEM__ALLOC(m.grad_du, 4 * (size_t)np, double);
    UPFEM__ALLOC(m.porosity, np, double);
    UPFEM__ALLOC(m.porosity_trial, np, double);
    UPFEM__ALLOC(m.tangent, 16 * (size_t)np, double);
    UPFEM__ALLOC(m.tangent_trial, 16 * (size_t)np, double);
    UPFEM__ALLOC(m.presc, n3, double);
    UPFEM__ALLOC(m.u_best, 2 * (size_t)nn, double);
    UPFEM__ALLOC(m.p_best, nn, double);
    UPFEM__ALLOC(m.u_mark, 2 * (size_t)nn, double);
    UPFEM__ALLOC(m.p_mark, nn, double);
    UPFEM__ALLOC(m.prev_corr, n3, double);
    UPFEM__ALLOC(m.mix, (2 + 2 * UPFEM_ANDERSON_DEPTH) * (n3 + 1), double);
    UPFEM__ALLOC(m.path_b, n3, double);
    UPFEM__ALLOC(m.path_dir, 4 * (size_t)np, double);
    UPFEM__ALLOC(m.path_work, 4 * (size_t)nn, double);
    UPFEM__ALLOC(m.point_xy, 2 * (size_t)np, double);
    UPFEM__ALLOC(m.point_w, np, double);
    UPFEM__ALLOC(m.point_N, 8 * (size_t)np, double);
    UPFEM__ALLOC(m.point_dN, 16 * (size_t)np, double);
    UPFEM__ALLOC(m.point_Np, 4 * (size_t)np, double);
    UPFEM__ALLOC(m.point_dNp, 8 * (size_t)np, double);
    UPFEM__ALLOC(m.has_dof, n3, unsigned char);
    UPFEM__ALLOC(m.fixed, n3, unsigned char);
    UPFEM__ALLOC(m.target, n3, double);
    UPFEM__ALLOC(m.tie_of, n3, int);
    UPFEM__ALLOC(m.eq, n3, int);
    UPFEM__ALLOC(m.f_reaction, n3, double);
    UPFEM__ALLOC(m.res, n3, double);
    UPFEM__ALLOC(m.res_terms, 3 * n3, double);
    UPFEM__ALLOC(m.ext, n3, double);
    UPFEM__ALLOC(m.sol, n3, double);
    UPFEM__ALLOC(m.refine, 3 * n3, double);
    UPFEM__ALLOC(m.eq_field, n3, unsigned char);
    UPFEM__ALLOC(m.ipiv, n3, int);
    UPFEM__ALLOC(m.node_order, nn, int);
#undef UPFEM__ALLOC
    for (size_t i = 0; i < n3; i++) m.tie_of[i] = -1;
    for (int i = 0; i < nn; i++) m.has_dof[3 * i] = m.has_dof[3 * i + 1] = 1;
    if (!par->dry)
        for (int e = 0; e < mesh->n_elems; e++)
            for (int a = 0; a < 4; a++) m.has_dof[3 * mesh->conn[8 * e + a] + 2] = 1;
    /* A node that is a corner of one element and a mid-side node of another would need a
       pressure value there that the mid-side interpolation does not give. */
    if (!par->dry)
        for (int e = 0; e < mesh->n_elems; e++)
            for (int a = 4; a < 8; a++)
                if (m.has_dof[3 * mesh->conn[8 * e + a] + 2]) {
                    st = upfem__fail(err, UPFEM_ERR_BAD_MESH,
                                     "node %d is a corner of one element and a mid-side node of element %d",
                                     mesh->conn[8 * e + a], e);
                    goto fail_reported;
                }
    /* Gauss-point geometry, computed once (small strain: the mesh does not move). */
    for (int e = 0; e < mesh->n_elems; e++)
        for (int q = 0; q < 4; q++) {
            int g = 4 * e + q;
            double xi = UPFEM__G * upfem__corner_xi[q][0], eta = UPFEM__G * upfem__corner_xi[q][1];
            double J[4], N[8], dNr[16], Np[4], dNpr[8];
            double det = upfem__jacobian(mesh, e, xi, eta, J, N, dNr);
            upfem__q4(xi, eta, Np, dNpr);
            double Ji[4] = { J[3] / det, -J[1] / det, -J[2] / det, J[0] / det };
            for (int a = 0; a < 8; a++) {
                m.point_N[8 * g + a] = N[a];
                /* dN/dx_j = dN/dxi_k (J^-1)_kj */
                m.point_dN[16 * g + 2 * a] = dNr[2 * a] * Ji[0] + dNr[2 * a + 1] * Ji[2];
                m.point_dN[16 * g + 2 * a + 1] = dNr[2 * a] * Ji[1] + dNr[2 * a + 1] * Ji[3];
            }
            for (int a = 0; a < 4; a++) {
                m.point_Np[4 * g + a] = Np[a];
                m.point_dNp[8 * g + 2 * a] = dNpr[2 * a] * Ji[0] + dNpr[2 * a + 1] * Ji[2];
                m.point_dNp[8 * g + 2 * a + 1] = dNpr[2 * a] * Ji[1] + dNpr[2 * a + 1] * Ji[3];
            }
            upfem_mesh_point_position(mesh, g, m.point_xy + 2 * g);
            m.point_w[g] = det;
        }
    /* initial state: the material's committed stress and porosity */
    if (mat.begin) mat.begin(mat.user);
    st = mat.trial(mat.user, np, m.grad_du, 0.0, m.stress, m.tangent, m.porosity, err);
    if (st) goto fail_reported;
    st = upfem__check_material_output(&m, m.stress, m.tangent, m.porosity, err);
    if (st) goto fail_reported;
    st = mat.commit(mat.user, np, err);
    if (st) goto fail_reported;
    m.numbering_dirty = true;
    m.ref_skip = -1;
    m.last.converged = true;
    *model = m;
    return UPFEM_OK;
fail:
    upfem__fail(err, st, "model of %d nodes, %d elements: out of memory", nn, mesh->n_elems);
fail_reported:
    upfem_model_free(&m);
    return st;
}

/* ---- boundary conditions ---- */

static upfem_status upfem__check_dof(const upfem_model *m, int node, int comp, upfem_error *err)
{
    if (!m || !m->u) return upfem__fail(err, UPFEM_ERR_BAD_ARG, "model is not initialised");
    if (node < 0 || node >= m->n_nodes)
        return upfem__fail(err, UPFEM_ERR_BAD_ARG, "node = %d: must be in [0, %d)", node, m->n_nodes);
    if (comp < 0 || comp > 2)
        return upfem__fail(err, UPFEM_ERR_BAD_ARG, "comp = %d: must be 0 (u_x), 1 (u_y) or 2 (p)", comp);
    if (comp == 2 && m->par.dry)
        return upfem__fail(err, UPFEM_ERR_BAD_ARG, "node %d: a pressure condition in a dry model (no pressure unknowns)", node);
    if (!m->has_dof[3 * node + comp])
        return upfem__fail(err, UPFEM_ERR_BAD_ARG, "node %d has no pressure unknown (not an element corner)", node);
    return UPFEM_OK;
}

UPFEM_API upfem_status upfem_model_fix(upfem_model *m, int node, int comp, double value, upfem_error *err)
{
    upfem_status st = upfem__check_dof(m, node, comp, err);
    if (st) return st;
    if (!isfinite(value)) return upfem__fail(err, UPFEM_ERR_BAD_ARG, "node %d comp %d: value %g must be finite", node, comp, value);
    if (m->tie_of[3 * node + comp] >= 0)
        return upfem__fail(err, UPFEM_ERR_BAD_ARG, "node %d comp %d belongs to tie %d: prescribe the tie instead",
                           node, comp, m->tie_of[3 * node + comp]);
    if (!m->fixed[3 * node + comp]) m->numbering_dirty = true;
    m->fixed[3 * node + comp] = 1;
    m->target[3 * node + comp] = value;
    return UPFEM_OK;
}

UPFEM_API upfem_status upfem_model_fix_nodes(upfem_model *m, int n, const int *nodes, int comp, double value,
                                              upfem_error *err)
{
    if (n < 0 || (n > 0 && !nodes)) return upfem__fail(err, UPFEM_ERR_BAD_ARG, "n = %d nodes: bad list", n);
    for (int i = 0; i < n; i++) {
        upfem_status st = upfem__check_dof(m, nodes[i], comp, err);
        if (st) return st;
        if (m->tie_of[3 * nodes[i] + comp] >= 0)
            return upfem__fail(err, UPFEM_ERR_BAD_ARG, "node %d comp %d belongs to a tie", nodes[i], comp);
    }
    for (int i = 0; i < n; i++) {
        upfem_status st = upfem_model_fix(m, nodes[i], comp, value, err);
        if (st) return st;
    }
    return UPFEM_OK;
}

UPFEM_API upfem_status upfem_model_release(upfem_model *m, int node, int comp, upfem_error *err)
{
    upfem_status st = upfem__check_dof(m, node, comp, err);
    if (st) return st;
    if (m->fixed[3 * node + comp]) m->numbering_dirty = true;
    m->fixed[3 * node + comp] = 0;
    return UPFEM_OK;
}

UPFEM_API upfem_status upfem_model_add_pressure(upfem_model *m, int n_edges, const int *edges, double pressure,
                                                 int *load_id, upfem_error *err)
{
    if (!m || !m->u) return upfem__fail(err, UPFEM_ERR_BAD_ARG, "model is not initialised");
    if (n_edges < 1 || !edges) return upfem__fail(err, UPFEM_ERR_BAD_ARG, "n_edges = %d: need a list of edges", n_edges);
    if (!isfinite(pressure)) return upfem__fail(err, UPFEM_ERR_BAD_ARG, "pressure = %g: must be finite", pressure);
    for (int i = 0; i < n_edges; i++)
        if (edges[i] < 0 || edges[i] >= 4 * m->mesh->n_elems)
            return upfem__fail(err, UPFEM_ERR_BAD_ARG, "edge %d = %d: must be in [0, %d)", i, edges[i], 4 * m->mesh->n_elems);
    upfem_pressure_load *grown = (upfem_pressure_load *)upfem__calloc((size_t)m->n_loads + 1, sizeof *grown);
    int *copy = (int *)upfem__calloc((size_t)n_edges, sizeof(int));
    if (!grown || !copy) {
        UPFEM_FREE(grown);
        UPFEM_FREE(copy);
        return upfem__fail(err, UPFEM_ERR_NO_MEMORY, "pressure load of %d edges", n_edges);
    }
    if (m->n_loads) memcpy(grown, m->loads, sizeof *grown * (size_t)m->n_loads);
    memcpy(copy, edges, sizeof(int) * (size_t)n_edges);
    UPFEM_FREE(m->loads);
    m->loads = grown;
    upfem_pressure_load *l = &m->loads[m->n_loads];
    l->n_edges = n_edges;
    l->edges = copy;
    l->target = pressure;
    l->committed = 0;
    if (load_id) *load_id = m->n_loads;
    m->n_loads++;
    return UPFEM_OK;
}

UPFEM_API upfem_status upfem_model_set_pressure(upfem_model *m, int id, double pressure, upfem_error *err)
{
    if (!m || id < 0 || id >= m->n_loads) return upfem__fail(err, UPFEM_ERR_BAD_ARG, "load id %d does not exist", id);
    if (!isfinite(pressure)) return upfem__fail(err, UPFEM_ERR_BAD_ARG, "pressure = %g: must be finite", pressure);
    m->loads[id].target = pressure;
    return UPFEM_OK;
}

UPFEM_API upfem_status upfem_model_add_tie(upfem_model *m, int n, const int *nodes, int comp, int *tie_id,
                                            upfem_error *err)
{
    if (!m || !m->u) return upfem__fail(err, UPFEM_ERR_BAD_ARG, "model is not initialised");
    if (n < 2 || !nodes) return upfem__fail(err, UPFEM_ERR_BAD_ARG, "a tie needs >= 2 nodes, got %d", n);
    if (comp < 0 || comp > 1) return upfem__fail(err, UPFEM_ERR_BAD_ARG, "tie comp = %d: must be 0 or 1", comp);
    for (int i = 0; i < n; i++) {
        upfem_status st = upfem__check_dof(m, nodes[i], comp, err);
        if (st) return st;
        int d = 3 * nodes[i] + comp;
        if (m->fixed[d]) return upfem__fail(err, UPFEM_ERR_BAD_ARG, "node %d comp %d is prescribed and cannot join a tie", nodes[i], comp);
        if (m->tie_of[d] >= 0) return upfem__fail(err, UPFEM_ERR_BAD_ARG, "node %d comp %d already belongs to tie %d", nodes[i], comp, m->tie_of[d]);
        for (int j = 0; j < i; j++)
            if (nodes[j] == nodes[i]) return upfem__fail(err, UPFEM_ERR_BAD_ARG, "node %d listed twice in a tie", nodes[i]);
        if (m->u[2 * nodes[i] + comp] != m->u[2 * nodes[0] + comp])
            return upfem__fail(err, UPFEM_ERR_BAD_ARG, "tie members must have the same current displacement (node %d)", nodes[i]);
    }
    upfem_tie *grown = (upfem_tie *)upfem__calloc((size_t)m->n_ties + 1, sizeof *grown);
    int *mem = (int *)upfem__calloc((size_t)n, sizeof(int));
    if (!grown || !mem) {
        UPFEM_FREE(grown);
        UPFEM_FREE(mem);
        return upfem__fail(err, UPFEM_ERR_NO_MEMORY, "tie of %d nodes", n);
    }
    if (m->n_ties) memcpy(grown, m->ties, sizeof *grown * (size_t)m->n_ties);
    UPFEM_FREE(m->ties);
    m->ties = grown;
    upfem_tie *t = &m->ties[m->n_ties];
    t->n_members = n;
    t->members = mem;
    for (int i = 0; i < n; i++) {
        mem[i] = 3 * nodes[i] + comp;
        m->tie_of[mem[i]] = m->n_ties;
    }
    t->target = m->u[2 * nodes[0] + comp];
    if (tie_id) *tie_id = m->n_ties;
    m->n_ties++;
    m->numbering_dirty = true;
    return UPFEM_OK;
}

UPFEM_API upfem_status upfem_model_set_tie_force(upfem_model *m, int id, double force, upfem_error *err)
{
    if (!m || id < 0 || id >= m->n_ties) return upfem__fail(err, UPFEM_ERR_BAD_ARG, "tie id %d does not exist", id);
    if (!isfinite(force)) return upfem__fail(err, UPFEM_ERR_BAD_ARG, "tie %d force = %g: must be finite", id, force);
    if (m->ties[id].fixed) m->numbering_dirty = true;
    m->ties[id].fixed = false;
    m->ties[id].force = force;
    return UPFEM_OK;
}

UPFEM_API upfem_status upfem_model_set_tie_displacement(upfem_model *m, int id, double value, upfem_error *err)
{
    if (!m || id < 0 || id >= m->n_ties) return upfem__fail(err, UPFEM_ERR_BAD_ARG, "tie id %d does not exist", id);
    if (!isfinite(value)) return upfem__fail(err, UPFEM_ERR_BAD_ARG, "tie %d displacement = %g: must be finite", id, value);
    if (!m->ties[id].fixed) m->numbering_dirty = true;
    m->ties[id].fixed = true;
    m->ties[id].target = value;
    return UPFEM_OK;
}

UPFEM_API upfem_status upfem_model_set_loads_in_place(upfem_model *m, upfem_error *err)
{
    if (!m || !m->u) return upfem__fail(err, UPFEM_ERR_BAD_ARG, "model is not initialised");
    for (int l = 0; l < m->n_loads; l++) m->loads[l].committed = m->loads[l].target;
    for (int t = 0; t < m->n_ties; t++) m->ties[t].force_committed = m->ties[t].force;
    return UPFEM_OK;
}

/* ---- equation numbering ---- */

static int upfem__dof_free(const upfem_model *m, int d)
{
    if (!m->has_dof[d] || m->fixed[d]) return 0;
    if (m->tie_of[d] >= 0 && m->ties[m->tie_of[d]].fixed) return 0;
    return 1;
}

/* Equations follow the RCM node order, so the band is narrow; a tie's shared equation is
   numbered where its first member is met. Allocates the matrix for the new size. */
static int upfem__find(int *parent, int i)
{
    while (parent[i] != i) i = parent[i] = parent[parent[i]];
    return i;
}

static uint64_t upfem__fnv(const unsigned char *p, size_t n);

static upfem_status upfem__number(upfem_model *m, upfem_error *err)
{
    int nn = m->n_nodes;
    int *tie_eq = NULL;
    /* node order: RCM with every tie's nodes merged into one vertex */
    int *rep = (int *)upfem__calloc((size_t)nn, sizeof(int));
    if (!rep) return upfem__fail(err, UPFEM_ERR_NO_MEMORY, "numbering");
    for (int i = 0; i < nn; i++) rep[i] = i;
    for (int t = 0; t < m->n_ties; t++)
        for (int k = 1; k < m->ties[t].n_members; k++) {
            int a = upfem__find(rep, m->ties[t].members[0] / 3), b = upfem__find(rep, m->ties[t].members[k] / 3);
            if (a != b) rep[a > b ? a : b] = a < b ? a : b;
        }
    for (int i = 0; i < nn; i++) rep[i] = upfem__find(rep, i);
    upfem_status st = upfem__rcm(m->mesh, rep, m->node_order);
    UPFEM_FREE(rep);
    if (st) return upfem__fail(err, st, "numbering: out of memory");
    if (m->n_ties) {
        tie_eq = (int *)upfem__calloc((size_t)m->n_ties, sizeof(int));
        if (!tie_eq) return upfem__fail(err, UPFEM_ERR_NO_MEMORY, "numbering");
        for (int t = 0; t < m->n_ties; t++) tie_eq[t] = -1;
    }
    int n = 0;
    for (int k = 0; k < nn; k++) {
        int node = m->node_order[k];
        for (int c = 0; c < 3; c++) {
            int d = 3 * node + c;
            m->eq[d] = -1;
            if (!upfem__dof_free(m, d)) continue;
            int t = m->tie_of[d];
            if (t >= 0) {
                if (tie_eq[t] < 0) { tie_eq[t] = n; m->eq_field[n] = 0; n++; }
                m->eq[d] = tie_eq[t];
            } else {
                m->eq_field[n] = (unsigned char)(c == 2);
                m->eq[d] = n++;
            }
        }
    }
    UPFEM_FREE(tie_eq);
    int bw = 0;
    for (int e = 0; e < m->mesh->n_elems; e++) {
        int lo = n, hi = -1;
        for (int a = 0; a < 8; a++)
            for (int c = 0; c < 3; c++) {
                int q = m->eq[3 * m->mesh->conn[8 * e + a] + c];
                if (q < 0) continue;
                if (q < lo) lo = q;
                if (q > hi) hi = q;
            }
        if (hi - lo > bw) bw = hi - lo;
    }
    if (n == 0) return upfem__fail(err, UPFEM_ERR_BAD_ARG, "no free unknowns: every dof is prescribed");
    size_t need = m->par.solver == UPFEM_SOLVER_DENSE ? (size_t)n * (size_t)n
                                                      : (size_t)(3 * bw + 1) * (size_t)n;
    if (need > m->mat_size) {
        double *a = (double *)upfem__calloc(need, sizeof(double));
        double *c = (double *)upfem__calloc(need, sizeof(double));
        if (!a || !c) {
            UPFEM_FREE(a);
            UPFEM_FREE(c);
            return upfem__fail(err, UPFEM_ERR_NO_MEMORY, "system matrix of 2 x %zu doubles", need);
        }
        UPFEM_FREE(m->mat_a);
        UPFEM_FREE(m->mat_copy);
        m->mat_a = a;
        m->mat_copy = c;
        m->mat_size = need;
    }
    m->n_eq = n;
    m->bandwidth = bw;
    m->numbering_dirty = false;
    /* the same constraints as a system solved before (or as the restored state's) */
    m->eq_hash = upfem__fnv((const unsigned char *)m->eq, sizeof(int) * 3 * (size_t)nn);
    if (m->restored) m->eq_hash_solved = m->eq_hash;
    m->restored = false;
    return UPFEM_OK;
}

static void upfem__mat_add(upfem_model *m, int i, int j, double v)
{
    if (m->par.solver == UPFEM_SOLVER_DENSE) {
        m->mat_a[(size_t)j * (size_t)m->n_eq + (size_t)i] += v;
    } else {
        int kl = m->bandwidth, ldab = 3 * kl + 1;
        m->mat_a[(size_t)(2 * kl + i - j) + (size_t)j * (size_t)ldab] += v;
    }
}

static double *upfem__mat_ref(upfem_model *m, int i, int j)
{
    if (m->par.solver == UPFEM_SOLVER_DENSE) return &m->mat_a[(size_t)j * (size_t)m->n_eq + (size_t)i];
    int kl = m->bandwidth, ldab = 3 * kl + 1;
    return &m->mat_a[(size_t)(2 * kl + i - j) + (size_t)j * (size_t)ldab];
}

/* ---- loads ---- */

/* External force of the edge pressures at the load fraction f of the step, and of gravity. */
static void upfem__external(upfem_model *m, double f, double *ext)
{
    const upfem_mesh *mesh = m->mesh;
    memset(ext, 0, sizeof(double) * 3 * (size_t)m->n_nodes);
    static const double zq[3] = { -0.77459666924148337704, 0.0, 0.77459666924148337704 };
    static const double wq[3] = { 5.0 / 9.0, 8.0 / 9.0, 5.0 / 9.0 };
    for (int l = 0; l < m->n_loads; l++) {
        const upfem_pressure_load *ld = &m->loads[l];
        double pr = ld->committed + f * (ld->target - ld->committed);
        for (int k = 0; k < ld->n_edges; k++) {
            int e = ld->edges[k] / 4, s = ld->edges[k] % 4;
            int nodes[3] = { mesh->conn[8 * e + s], mesh->conn[8 * e + 4 + s], mesh->conn[8 * e + (s + 1) % 4] };
            for (int q = 0; q < 3; q++) {
                double z = zq[q];
                double Nz[3] = { 0.5 * z * (z - 1), 1 - z * z, 0.5 * z * (z + 1) };
                double dNz[3] = { z - 0.5, -2 * z, z + 0.5 };
                double tx = 0, ty = 0;
                for (int a = 0; a < 3; a++) {
                    tx += dNz[a] * mesh->xy[2 * nodes[a]];
                    ty += dNz[a] * mesh->xy[2 * nodes[a] + 1];
                }
                /* outward normal times |t| is (ty, -tx) on a counter-clockwise element */
                for (int a = 0; a < 3; a++) {
                    ext[3 * nodes[a]] += -pr * wq[q] * Nz[a] * ty * m->par.thickness;
                    ext[3 * nodes[a] + 1] += pr * wq[q] * Nz[a] * tx * m->par.thickness;
                }
            }
        }
    }
    if (m->par.gravity[0] != 0 || m->par.gravity[1] != 0) {
        for (int g = 0; g < m->n_points; g++) {
            int e = g / 4;
            double n = m->porosity[g];
            double rho = (1 - n) * m->par.solid_density + (m->par.dry ? 0.0 : n * m->par.fluid_density);
            double w = m->point_w[g] * m->par.thickness * rho;
            for (int a = 0; a < 8; a++) {
                int node = mesh->conn[8 * e + a];
                ext[3 * node] += w * m->point_N[8 * g + a] * m->par.gravity[0];
                ext[3 * node + 1] += w * m->point_N[8 * g + a] * m->par.gravity[1];
            }
        }
    }
}

/* ---- assembly ---- */

/* ---- assembly: one element's arrays (the kernel), then into the model's (the scatter) ---- */

/* The arrays of one element: 16 displacement dofs (node a, comp i at 2 a + i), then in a
   wet model the 4 corner pressures at 16 + a. */
typedef struct upfem__element {
    int nd;                 /* 16 (dry) or 20 */
    int dofs[20], eqs[20];  /* dof 3 node + comp, and its equation or -1 */
    double Ke[20][20];      /* Jacobian */
    double re[20];          /* residual */
    double r1[20], r2[20], r3[20]; /* magnitudes of its terms before cancellation (see below) */
} upfem__element;

/* The pressure at a Gauss point, from the element's corners (wet models). */
typedef struct upfem__point_p {
    double pg, dpg;         /* trial pressure, and its increment over the step */
    double apg, alp;        /* sum |N_a p_a| (trial), sum |N_a| (|p_a| trial + |p_a| start) */
    double pbar;            /* element mean of theta p_trial + (1 - theta) p */
    double gp_th[2];        /* gradient of theta p_trial + (1 - theta) p */
} upfem__point_p;

static void upfem__point_pressures(const upfem_model *m, const int *conn, int g, upfem__point_p *pp)
{
    const double *Np = m->point_Np + 4 * g, *dNp = m->point_dNp + 8 * g;
    double theta = m->par.theta;
    memset(pp, 0, sizeof *pp);
    /* gradients from deviations about the element mean: the same value, without the
       round-off of a large uniform pressure that would hide its absolute level */
    for (int a = 0; a < 4; a++) pp->pbar += 0.25 * (theta * m->p_trial[conn[a]] + (1 - theta) * m->p[conn[a]]);
    for (int a = 0; a < 4; a++) {
        double pt = m->p_trial[conn[a]], pn = m->p[conn[a]];
        pp->pg += Np[a] * pt;
        pp->dpg += Np[a] * (pt - pn);
        pp->apg += fabs(Np[a] * pt);
        pp->alp += fabs(Np[a]) * (fabs(pt) + fabs(pn));
        double pth = theta * pt + (1 - theta) * pn - pp->pbar;
        pp->gp_th[0] += dNp[2 * a] * pth;
        pp->gp_th[1] += dNp[2 * a + 1] * pth;
    }
}

/* Gauss point g's force rows: effective stress and pore pressure (weight w). */
static void upfem__point_force(const upfem_model *m, int g, double w, const double s[4], const upfem__point_p *pp,
                               upfem__element *el)
{
    const double *dN = m->point_dN + 16 * g;
    double alpha = m->par.biot_alpha;
    for (int a = 0; a < 8; a++)
        for (int i = 0; i < 2; i++) {
            double fs = w * (s[2 * i] * dN[2 * a] + s[2 * i + 1] * dN[2 * a + 1]);
            double fp = -w * alpha * pp->pg * dN[2 * a + i];
            el->re[2 * a + i] += fs + fp;
            el->r1[2 * a + i] += w * (fabs(s[2 * i] * dN[2 * a]) + fabs(s[2 * i + 1] * dN[2 * a + 1]));
            el->r2[2 * a + i] += w * alpha * pp->apg * fabs(dN[2 * a + i]);
        }
}

/* Gauss point g's flow rows (the mass balance times -1) and, with matrix, the coupling
   and flow blocks of the Jacobian. */
static void upfem__point_flow(const upfem_model *m, const int *conn, int g, double w, double dt, const double s[4],
                              const double D[16], const upfem__point_p *pp, bool matrix, upfem__element *el)
{
    const upfem_params *par = &m->par;
    const double *dN = m->point_dN + 16 * g, *Np = m->point_Np + 4 * g, *dNp = m->point_dNp + 8 * g;
    double alpha = par->biot_alpha, theta = par->theta;
    double inv_kf = isinf(par->fluid_bulk_modulus) ? 0.0 : 1.0 / par->fluid_bulk_modulus;
    const double *H = m->grad_du + 4 * g;
    double div = H[0] + H[3];
    double S = m->porosity[g] * inv_kf;
    double kap = upfem__point_kappa(m, g, m->porosity[g], NULL);
    double gx = par->fluid_density * par->gravity[0], gy = par->fluid_density * par->gravity[1];
    /* volumetric strain scale: the displacements before and after the step (the
       increment is their difference), and the strain the stress level would
       cause in the skeleton, (|sigma'| + alpha |p|) / |D|, which stays finite
       in a prestressed or pressurised body that does not move */
    double adiv = 0, smax = 0, dmax = 0;
    for (int a = 0; a < 8; a++)
        for (int c = 0; c < 2; c++)
            adiv += fabs(dN[2 * a + c]) * (fabs(m->u_trial[2 * conn[a] + c]) + fabs(m->u[2 * conn[a] + c]));
    for (int k = 0; k < 4; k++) smax = fmax(smax, fabs(s[k]));
    for (int k = 0; k < 16; k++) dmax = fmax(dmax, fabs(D[k]));
    if (dmax > 0) adiv += (smax + alpha * pp->apg) / dmax;
    for (int b = 0; b < 4; b++) {
        double vol = -w * Np[b] * (alpha * div + S * pp->dpg);
        double flow = -w * dt * kap * (dNp[2 * b] * (pp->gp_th[0] - gx) + dNp[2 * b + 1] * (pp->gp_th[1] - gy));
        el->re[16 + b] += vol + flow;
        double aflow = fabs(dNp[2 * b] * gx + dNp[2 * b + 1] * gy);
        for (int a = 0; a < 4; a++)
            aflow += fabs((dNp[2 * b] * dNp[2 * a] + dNp[2 * b + 1] * dNp[2 * a + 1]) *
                          (theta * m->p_trial[conn[a]] + (1 - theta) * m->p[conn[a]] - pp->pbar));
        el->r1[16 + b] += w * Np[b] * alpha * adiv;
        el->r2[16 + b] += w * Np[b] * S * pp->alp;
        el->r3[16 + b] += w * dt * kap * aflow;
    }
    if (!matrix) return;
    for (int a = 0; a < 8; a++)
        for (int i = 0; i < 2; i++)
            for (int b = 0; b < 4; b++) {
                double c = -w * alpha * dN[2 * a + i] * Np[b];
                el->Ke[2 * a + i][16 + b] += c;
                el->Ke[16 + b][2 * a + i] += c;
            }
    for (int b = 0; b < 4; b++)
        for (int c = 0; c < 4; c++)
            el->Ke[16 + b][16 + c] += -w * (S * Np[b] * Np[c] +
                                             theta * dt * kap * (dNp[2 * b] * dNp[2 * c] + dNp[2 * b + 1] * dNp[2 * c + 1]));
}

/* Gauss point g's stiffness block: K[(a,i),(b,k)] = w dN_a,j D[ij,kl] dN_b,l. */
static void upfem__point_stiffness(const upfem_model *m, int g, double w, const double D[16], upfem__element *el)
{
    const double *dN = m->point_dN + 16 * g;
    for (int a = 0; a < 8; a++)
        for (int i = 0; i < 2; i++) {
            double Da[4]; /* sum_j dN_a,j D[ij, kl] for kl = 0..3 */
            for (int kl = 0; kl < 4; kl++) Da[kl] = dN[2 * a] * D[4 * (2 * i) + kl] + dN[2 * a + 1] * D[4 * (2 * i + 1) + kl];
            for (int b = 0; b < 8; b++)
                for (int k = 0; k < 2; k++) el->Ke[2 * a + i][2 * b + k] += w * (Da[2 * k] * dN[2 * b] + Da[2 * k + 1] * dN[2 * b + 1]);
        }
}

/* The element kernel: element e's residual, the magnitudes of its terms and, with matrix,
   its Jacobian, from the given Gauss-point stress and tangent. The magnitudes are the sums
   before cancellation, the round-off scale of each term against which its residual is
   judged: r1 the effective stress (force rows) and the volumetric coupling (flow rows), r2
   the pore pressure and the storage, r3 the flow. The flow terms are taken at the absolute
   level of the state (not of the step's increment), so the scale does not vanish in a step
   in which nothing flows or changes. */
static void upfem__element_kernel(const upfem_model *m, int e, double dt, const double *stress, const double *tangent,
                                  bool matrix, upfem__element *el)
{
    const int *conn = m->mesh->conn + 8 * e;
    bool wet = !m->par.dry;
    for (int a = 0; a < 8; a++)
        for (int c = 0; c < 2; c++) el->dofs[2 * a + c] = 3 * conn[a] + c;
    for (int a = 0; a < 4; a++) el->dofs[16 + a] = 3 * conn[a] + 2;
    el->nd = wet ? 20 : 16;
    for (int k = 0; k < el->nd; k++) el->eqs[k] = m->eq[el->dofs[k]];
    memset(el->re, 0, sizeof el->re);
    memset(el->r1, 0, sizeof el->r1);
    memset(el->r2, 0, sizeof el->r2);
    memset(el->r3, 0, sizeof el->r3);
    memset(el->Ke, 0, sizeof el->Ke);
    for (int q = 0; q < 4; q++) {
        int g = 4 * e + q;
        const double *s = stress + 4 * g, *D = tangent + 16 * g;
        double w = m->point_w[g] * m->par.thickness;
        upfem__point_p pp;
        memset(&pp, 0, sizeof pp);
        if (wet) upfem__point_pressures(m, conn, g, &pp);
        upfem__point_force(m, g, w, s, &pp, el);
        if (wet) upfem__point_flow(m, conn, g, w, dt, s, D, &pp, matrix, el);
        if (matrix) upfem__point_stiffness(m, g, w, D, el);
    }
}

/* The scatter: element arrays into the model's residual, term sums and (want_matrix) the
   system matrix. With presc (prescribed increments per dof) the element residual is first
   linearised to R + K presc: the predictor that spreads a prescribed boundary motion over
   the mesh before any material point sees it. */
static void upfem__element_scatter(upfem_model *m, upfem__element *el, const double *presc, bool want_matrix)
{
    size_t n3 = 3 * (size_t)m->n_nodes;
    double *t1 = m->res_terms, *t2 = m->res_terms + n3, *t3 = m->res_terms + 2 * n3;
    int nd = el->nd;
    if (presc)
        for (int a = 0; a < nd; a++)
            for (int b = 0; b < nd; b++)
                if (el->eqs[b] < 0) el->re[a] += el->Ke[a][b] * presc[el->dofs[b]];
    for (int k = 0; k < nd; k++) {
        m->res[el->dofs[k]] += el->re[k];
        t1[el->dofs[k]] += el->r1[k];
        t2[el->dofs[k]] += el->r2[k];
        t3[el->dofs[k]] += el->r3[k];
    }
    if (want_matrix)
        for (int a = 0; a < nd; a++) {
            if (el->eqs[a] < 0) continue;
            for (int b = 0; b < nd; b++)
                if (el->eqs[b] >= 0 && el->Ke[a][b] != 0) upfem__mat_add(m, el->eqs[a], el->eqs[b], el->Ke[a][b]);
        }
}

/* Residual (internal minus external, and the mass balance times -1 so that the system is
   symmetric for a symmetric tangent) and the Jacobian, from the given Gauss-point stress
   and tangent; res_terms keeps the separate terms per dof, to judge convergence relative
   to them. presc: see upfem__element_scatter. */
static void upfem__assemble(upfem_model *m, double dt, const double *stress, const double *tangent,
                            const double *presc, int want_matrix)
{
    size_t n3 = 3 * (size_t)m->n_nodes;
    memset(m->res, 0, sizeof(double) * n3);
    memset(m->res_terms, 0, sizeof(double) * 3 * n3);
    if (want_matrix) {
        size_t need = m->par.solver == UPFEM_SOLVER_DENSE ? (size_t)m->n_eq * (size_t)m->n_eq
                                                          : (size_t)(3 * m->bandwidth + 1) * (size_t)m->n_eq;
        memset(m->mat_a, 0, sizeof(double) * need);
    }
    upfem__element el;
    for (int e = 0; e < m->mesh->n_elems; e++) {
        upfem__element_kernel(m, e, dt, stress, tangent, want_matrix || presc, &el);
        upfem__element_scatter(m, &el, presc, want_matrix);
    }
}

/* Relative residuals of the free equations per field (ties summed over their members). */
static void upfem__residual_norms(upfem_model *m, double *rel_force, double *rel_flow)
{
    size_t n3 = 3 * (size_t)m->n_nodes;
    double *eqres = m->sol; /* scratch, reused before the solve */
    memset(eqres, 0, sizeof(double) * (size_t)m->n_eq);
    double ref_f = 0, ref_p = 0;
    for (size_t d = 0; d < n3; d++) {
        if (!m->has_dof[d]) continue;
        double a = fabs(m->res_terms[d]), b = fabs(m->res_terms[n3 + d]), c = fabs(m->res_terms[2 * n3 + d]);
        double r = m->res[d] - (d % 3 == 2 ? 0.0 : m->ext[d]);
        m->f_reaction[d] = r;
        if (d % 3 == 2) {
            double x = a > b ? a : b;
            x = x > c ? x : c;
            if (x > ref_p) ref_p = x;
        } else {
            double x = a > b ? a : b;
            double ex = (int)d == m->ref_skip ? 0.0 : fabs(m->ext[d]);
            x = x > ex ? x : ex;
            if (x > ref_f) ref_f = x;
        }
        if (m->eq[d] >= 0) eqres[m->eq[d]] += r;
    }
    double rf = 0, rp = 0;
    for (int i = 0; i < m->n_eq; i++) {
        double v = fabs(eqres[i]);
        if (m->eq_field[i]) { if (v > rp) rp = v; }
        else if (v > rf) rf = v;
    }
    *rel_force = rf == 0 ? 0 : (ref_f > 0 ? rf / ref_f : INFINITY);
    *rel_flow = rp == 0 ? 0 : (ref_p > 0 ? rp / ref_p : INFINITY);
    if (isnan(rf) || isnan(ref_f)) *rel_force = NAN;
    if (isnan(rp) || isnan(ref_p)) *rel_flow = NAN;
}

/* Componentwise backward error of x for the scaled system kept in mat_copy with the
   right-hand side b0, per field: max_i |b0 - A x|_i / (|b0| + |A| |x|)_i. The residual
   goes to r. */
static void upfem__solve_backward_error(upfem_model *m, const double *b0, const double *x, double *r, double *den,
                                        double berr[2])
{
    int n = m->n_eq, kl = m->bandwidth, dense = m->par.solver == UPFEM_SOLVER_DENSE;
    for (int i = 0; i < n; i++) {
        r[i] = b0[i];
        den[i] = fabs(b0[i]);
    }
    for (int j = 0; j < n; j++) {
        int lo = dense ? 0 : (j - kl > 0 ? j - kl : 0), hi = dense ? n - 1 : (j + kl < n - 1 ? j + kl : n - 1);
        const double *col = dense ? m->mat_copy + (size_t)j * (size_t)n : m->mat_copy + (size_t)j * (size_t)(3 * kl + 1) + (size_t)(2 * kl) - (size_t)j;
        for (int i = lo; i <= hi; i++) {
            double t = col[i] * x[j];
            r[i] -= t;
            den[i] += fabs(t);
        }
    }
    berr[0] = berr[1] = 0;
    for (int i = 0; i < n; i++)
        if (den[i] > 0 && fabs(r[i]) / den[i] > berr[m->eq_field[i]]) berr[m->eq_field[i]] = fabs(r[i]) / den[i];
}

/* The regularisation of a displacement block left singular by the material (upfem__solve). */
#define UPFEM__REGULARISE 1e-4

/* Scale the free system per field (column scale of the pressure unknowns, row scale of
   each field's equations), solve it with LAPACKE and write the correction to sol.
   Partial pivoting is backward stable for the whole system but not row by row: where
   the flow term dwarfs the coupling (dt kappa / h^2 huge, a very permeable material),
   pivots taken from force rows carry their round-off into the flow rows, and a pressure
   of 1e-13 Pa comes out with 1e-9 Pa of noise that drives a spurious flux. Iterative
   refinement with the same factors (Skeel) restores row-wise accuracy; it runs only
   while a field's componentwise backward error exceeds 1e-2 of its Newton tolerance. */
static upfem_status upfem__solve(upfem_model *m, upfem_error *err)
{
    int n = m->n_eq, kl = m->bandwidth;
    double *b = m->sol;
    /* right-hand side: minus the residual per equation */
    memset(b, 0, sizeof(double) * (size_t)n);
    size_t n3 = 3 * (size_t)m->n_nodes;
    for (size_t d = 0; d < n3; d++)
        if (m->eq[d] >= 0) b[m->eq[d]] -= m->res[d] - (d % 3 == 2 ? 0.0 : m->ext[d]);
    /* block magnitudes */
    double amax[2][2] = { { 0, 0 }, { 0, 0 } };
    for (int j = 0; j < n; j++) {
        int lo = m->par.solver == UPFEM_SOLVER_DENSE ? 0 : (j - kl > 0 ? j - kl : 0);
        int hi = m->par.solver == UPFEM_SOLVER_DENSE ? n - 1 : (j + kl < n - 1 ? j + kl : n - 1);
        for (int i = lo; i <= hi; i++) {
            double v = fabs(*upfem__mat_ref(m, i, j));
            if (v > amax[m->eq_field[i]][m->eq_field[j]]) amax[m->eq_field[i]][m->eq_field[j]] = v;
        }
    }
    if (!isfinite(amax[0][0] + amax[0][1] + amax[1][0] + amax[1][1]))
        return upfem__fail(err, UPFEM_ERR_MATERIAL, "system matrix has non-finite entries");
    double col[2] = { 1.0, 1.0 }, row[2] = { 1.0, 1.0 };
    if (amax[0][1] > 0 && amax[0][0] > 0) col[1] = amax[0][0] / amax[0][1];
    else if (amax[1][1] > 0 && amax[1][0] > 0) col[1] = amax[1][0] / amax[1][1];
    if (amax[0][0] > 0) row[0] = 1.0 / amax[0][0];
    double r1 = amax[1][0] > amax[1][1] * col[1] ? amax[1][0] : amax[1][1] * col[1];
    if (r1 > 0) row[1] = 1.0 / r1;
    for (int j = 0; j < n; j++) {
        int lo = m->par.solver == UPFEM_SOLVER_DENSE ? 0 : (j - kl > 0 ? j - kl : 0);
        int hi = m->par.solver == UPFEM_SOLVER_DENSE ? n - 1 : (j + kl < n - 1 ? j + kl : n - 1);
        for (int i = lo; i <= hi; i++) *upfem__mat_ref(m, i, j) *= row[m->eq_field[i]] * col[m->eq_field[j]];
    }
    for (int i = 0; i < n; i++) b[i] *= row[m->eq_field[i]];
    double *b0 = m->refine, *r = m->refine + n3, *den = m->refine + 2 * n3;
    memcpy(b0, b, sizeof(double) * (size_t)n);
    const size_t mat_len = m->par.solver == UPFEM_SOLVER_DENSE ? (size_t)n * (size_t)n : (size_t)(3 * kl + 1) * (size_t)n;
    memcpy(m->mat_copy, m->mat_a, sizeof(double) * mat_len);
    lapack_int info;
    lapack_int *ipiv = (lapack_int *)m->ipiv;
    if (sizeof(lapack_int) != sizeof(int)) return upfem__fail(err, UPFEM_ERR_BAD_ARG, "unsupported lapack_int size");
    double dmin = INFINITY, dmax = 0;
    for (int attempt = 0;; attempt++) {
        if (m->par.solver == UPFEM_SOLVER_DENSE) info = LAPACKE_dgesv(LAPACK_COL_MAJOR, n, 1, m->mat_a, n, ipiv, b, n);
        else info = LAPACKE_dgbsv(LAPACK_COL_MAJOR, n, kl, kl, 1, m->mat_a, 3 * kl + 1, ipiv, b, n);
        /* the pivots: the factor's diagonal */
        dmin = INFINITY;
        dmax = 0;
        for (int i = 0; i < n; i++) {
            double v = fabs(*upfem__mat_ref(m, i, i));
            if (v < dmin) dmin = v;
            if (v > dmax) dmax = v;
        }
        if (info < 0 || (info == 0 && dmin > 1e-13 * dmax)) break;
        /* Singular where the same boundary conditions gave a regular system before: the
           material's tangents left a region without stiffness (cells that lost every
           contact), not the constraints. The displacement block's diagonal gets
           UPFEM__REGULARISE of its largest entry (1 after the row scaling) and the system
           is factored again: a correction along the mode is then bounded by the residual
           over that stiffness, a regular direction moves by that fraction, and the
           residual, which judges convergence, is the material's own. */
        if (attempt > 0 || m->eq_hash_solved == 0 || m->eq_hash != m->eq_hash_solved) break;
        memcpy(m->mat_a, m->mat_copy, sizeof(double) * mat_len);
        for (int i = 0; i < n; i++)
            if (m->eq_field[i] == 0) *upfem__mat_ref(m, i, i) += UPFEM__REGULARISE;
        memcpy(m->mat_copy, m->mat_a, sizeof(double) * mat_len); /* the refinement's matrix too */
        memcpy(b, b0, sizeof(double) * (size_t)n);
        m->n_regularised++;
        upfem__log(m, "singular system after a regular one with the same constraints (pivot ratio %.3g): the "
                      "displacement block regularised by %g of its largest entry", dmax > 0 ? dmin / dmax : 0.0,
                   UPFEM__REGULARISE);
    }
    if (info < 0) return upfem__fail(err, UPFEM_ERR_BAD_ARG, "LAPACKE solver: argument %d illegal (info = %d)", (int)-info, (int)info);
    /* A zero pivot, or one 1e-13 below the largest, means constraints leave a mechanism
       or an undetermined pressure, or material tangents a region without stiffness that
       the regularisation above did not fix. */
    if (info > 0 || !(dmin > 1e-13 * dmax)) {
        int bad = info > 0 ? (int)info - 1 : 0;
        if (info == 0) {
            for (int i = 0; i < n; i++)
                if (fabs(*upfem__mat_ref(m, i, i)) == dmin) { bad = i; break; }
        }
        int node = -1, comp = -1;
        for (size_t d = 0; d < n3; d++)
            if (m->eq[d] == bad) { node = (int)(d / 3); comp = (int)(d % 3); break; }
        return upfem__fail(err, UPFEM_ERR_SINGULAR,
                           "singular system (LAPACKE info = %d, pivot ratio %.3g) at equation %d (node %d, comp %d): "
                           "the boundary conditions leave a rigid-body mode or an undetermined pressure, or the "
                           "material's tangents a region without stiffness",
                           (int)info, dmax > 0 ? dmin / dmax : 0.0, bad, node, comp);
    }
    double berr[2], last = INFINITY;
    const double want[2] = { 1e-2 * m->par.tol_force, 1e-2 * m->par.tol_flow };
    for (int pass = 0; pass < 3; pass++) {
        upfem__solve_backward_error(m, b0, b, r, den, berr);
        double worst = fmax(berr[0] / want[0], berr[1] / want[1]);
        if (!(worst > 1) || !(worst < 0.5 * last)) break;
        last = worst;
        if (m->par.solver == UPFEM_SOLVER_DENSE) info = LAPACKE_dgetrs(LAPACK_COL_MAJOR, 'N', n, 1, m->mat_a, n, ipiv, r, n);
        else info = LAPACKE_dgbtrs(LAPACK_COL_MAJOR, 'N', n, kl, kl, 1, m->mat_a, 3 * kl + 1, ipiv, r, n);
        if (info) break;
        for (int i = 0; i < n; i++) b[i] += r[i];
    }
    m->col_scale[0] = col[0];
    m->col_scale[1] = col[1];
    m->row_scale[0] = row[0];
    m->row_scale[1] = row[1];
    for (int i = 0; i < n; i++) {
        b[i] *= col[m->eq_field[i]];
        if (!isfinite(b[i])) return upfem__fail(err, UPFEM_ERR_SINGULAR, "solution not finite at equation %d", i);
    }
    m->eq_hash_solved = m->eq_hash;
    return UPFEM_OK;
}

/* With the factors of the last solve: x = A^-1 e_q, the response to a unit load on
   equation q (the scaling of that solve applied), into x (n_eq values). */
static upfem_status upfem__solve_unit(upfem_model *m, int q, double *x, upfem_error *err)
{
    int n = m->n_eq, kl = m->bandwidth;
    memset(x, 0, sizeof(double) * (size_t)n);
    x[q] = m->row_scale[m->eq_field[q]];
    lapack_int info;
    if (m->par.solver == UPFEM_SOLVER_DENSE)
        info = LAPACKE_dgetrs(LAPACK_COL_MAJOR, 'N', n, 1, m->mat_a, n, (lapack_int *)m->ipiv, x, n);
    else info = LAPACKE_dgbtrs(LAPACK_COL_MAJOR, 'N', n, kl, kl, 1, m->mat_a, 3 * kl + 1, (lapack_int *)m->ipiv, x, n);
    if (info) return upfem__fail(err, UPFEM_ERR_SINGULAR, "unit-load solve: LAPACKE info = %d", (int)info);
    for (int i = 0; i < n; i++) {
        x[i] *= m->col_scale[m->eq_field[i]];
        if (!isfinite(x[i])) return upfem__fail(err, UPFEM_ERR_SINGULAR, "unit-load solution not finite at equation %d", i);
    }
    return UPFEM_OK;
}

/* Gradients of the trial displacement increment at every Gauss point. */
/* The gradient at point g of the displacement field x - minus (2 per node; minus may be
   NULL). */
static void upfem__point_gradient(const upfem_model *m, int g, const double *x, const double *minus, double H[4])
{
    const int *conn = m->mesh->conn + 8 * (g / 4);
    const double *dN = m->point_dN + 16 * g;
    H[0] = H[1] = H[2] = H[3] = 0;
    for (int a = 0; a < 8; a++) {
        double dux = x[2 * conn[a]] - (minus ? minus[2 * conn[a]] : 0.0);
        double duy = x[2 * conn[a] + 1] - (minus ? minus[2 * conn[a] + 1] : 0.0);
        H[0] += dux * dN[2 * a];
        H[1] += dux * dN[2 * a + 1];
        H[2] += duy * dN[2 * a];
        H[3] += duy * dN[2 * a + 1];
    }
}

/* The displacement dof (3 node + comp) in a nodal field (2 per node). */
static double upfem__dof_value(const double *u, int dof)
{
    return u[2 * (dof / 3) + dof % 3];
}

/* Iterations of a displacement-controlled try before path following takes over. */
static int upfem__path_try_iterations(const upfem_params *par)
{
    return par->path_after < par->max_iterations ? par->path_after : par->max_iterations;
}

static void upfem__grad_du(upfem_model *m)
{
    for (int g = 0; g < m->n_points; g++) upfem__point_gradient(m, g, m->u_trial, m->u, m->grad_du + 4 * g);
}

/* Prescribed values at the fraction f of the step. */
static void upfem__apply_prescribed(upfem_model *m, double f)
{
    for (int node = 0; node < m->n_nodes; node++) {
        for (int c = 0; c < 2; c++) {
            int d = 3 * node + c;
            double *u = &m->u_trial[2 * node + c];
            double start = m->u_start[2 * node + c];
            if (m->fixed[d]) *u = start + f * (m->target[d] - start);
            else if (m->tie_of[d] >= 0 && m->ties[m->tie_of[d]].fixed)
                *u = start + f * (m->ties[m->tie_of[d]].target - start);
        }
        if (m->has_dof[3 * node + 2] && m->fixed[3 * node + 2])
            m->p_trial[node] = m->p_start[node] + f * (m->target[3 * node + 2] - m->p_start[node]);
    }
}

/* Add the Newton correction in m->sol to the trial unknowns; returns the largest
   corrections of u and p. */
static void upfem__update(upfem_model *m, double *cu, double *cp)
{
    *cu = *cp = 0;
    for (int node = 0; node < m->n_nodes; node++) {
        for (int c = 0; c < 2; c++) {
            int q = m->eq[3 * node + c];
            if (q >= 0) {
                m->u_trial[2 * node + c] += m->sol[q];
                if (fabs(m->sol[q]) > *cu) *cu = fabs(m->sol[q]);
            }
        }
        int q = m->eq[3 * node + 2];
        if (q >= 0) {
            m->p_trial[node] += m->sol[q];
            if (fabs(m->sol[q]) > *cp) *cp = fabs(m->sol[q]);
        }
    }
}

/* ", N material points still settling" for messages, or "" */
static const char *upfem__settling_note(int unsettled, char note[64])
{
    note[0] = 0;
    if (unsettled > 0) snprintf(note, 64, ", %d material points still settling", unsettled);
    return note;
}

static void upfem__path_probe(upfem_model *m);

/* Anderson's record of the last step taken (scaled unknowns, the tie force last), in
   m->mix after the last correction. */
static double *upfem__mix_last_step(upfem_model *m)
{
    return m->mix + 3 * (size_t)m->n_nodes + 1;
}

/* Anderson mixing of the correction c (n_eq values, the solver's units) and, with
   extra != NULL, one more unknown (*extra, scaled by extra_scale to the solver's scaled
   units): the correction becomes f - (dX + dF) gamma, gamma the least-squares fit of f by
   the last corrections' differences dF, dX those of the iterates, all in scaled unknowns.
   Its result is an affine combination of the try's earlier corrected iterates, so linear
   constraints they all meet (the path's control strain) still hold. The history is
   dropped, and the plain correction taken, when the force residual res has grown since the
   last correction (a jump of the material's response makes old differences lie) or the
   mixed step would be more than twice the plain one, or not finite. */
static void upfem__anderson(upfem_model *m, double *c, double *extra, double extra_scale, double res)
{
    enum { M = UPFEM_ANDERSON_DEPTH };
    int n = m->n_eq, N = n + (extra ? 1 : 0);
    size_t L = 3 * (size_t)m->n_nodes + 1;
    double *f_prev = m->mix, *s_prev = upfem__mix_last_step(m), *dF = m->mix + 2 * L, *dX = m->mix + (2 + M) * L;
    double *f = m->refine; /* scratch: the scaled correction */
    for (int i = 0; i < n; i++) f[i] = c[i] / m->col_scale[m->eq_field[i]];
    if (extra) f[n] = *extra * extra_scale;
    if (m->mix_next >= 0 && !(res <= m->mix_res)) {
        m->mix_count = 0;
        m->mix_next = -1;
    }
    m->mix_res = res;
    if (m->mix_next >= 0) {
        int j = m->mix_next;
        for (int i = 0; i < N; i++) {
            dF[(size_t)j * L + i] = f[i] - f_prev[i];
            dX[(size_t)j * L + i] = s_prev[i];
        }
        if (m->mix_count < M) m->mix_count++;
        m->mix_next = (j + 1) % M;
    } else m->mix_next = 0;
    int k = m->mix_count;
    double A[M * M], g[M], ff = 0;
    for (int i = 0; i < N; i++) ff += f[i] * f[i];
    for (int a = 0; a < k; a++) {
        const double *Fa = dF + (size_t)a * L;
        g[a] = 0;
        for (int i = 0; i < N; i++) g[a] += Fa[i] * f[i];
        for (int b = 0; b <= a; b++) {
            const double *Fb = dF + (size_t)b * L;
            double v = 0;
            for (int i = 0; i < N; i++) v += Fa[i] * Fb[i];
            A[a * M + b] = A[b * M + a] = v;
        }
    }
    /* Cholesky of the normal equations, lifted by 1e-10 of the trace against near-parallel
       differences */
    double tr = 0;
    for (int a = 0; a < k; a++) tr += A[a * M + a];
    for (int a = 0; a < k; a++) A[a * M + a] += 1e-10 * tr;
    int ok = k > 0 && tr > 0;
    for (int a = 0; ok && a < k; a++) {
        for (int b = 0; b < a; b++) {
            double v = A[a * M + b];
            for (int q = 0; q < b; q++) v -= A[a * M + q] * A[b * M + q];
            A[a * M + b] = v / A[b * M + b];
        }
        double v = A[a * M + a];
        for (int q = 0; q < a; q++) v -= A[a * M + q] * A[a * M + q];
        if (!(v > 0)) ok = 0;
        else A[a * M + a] = sqrt(v);
    }
    if (ok) {
        for (int a = 0; a < k; a++) {
            double v = g[a];
            for (int q = 0; q < a; q++) v -= A[a * M + q] * g[q];
            g[a] = v / A[a * M + a];
        }
        for (int a = k - 1; a >= 0; a--) {
            double v = g[a];
            for (int q = a + 1; q < k; q++) v -= A[q * M + a] * g[q];
            g[a] = v / A[a * M + a];
        }
        double ss = 0;
        for (int i = 0; i < N; i++) {
            double v = f[i];
            for (int a = 0; a < k; a++) v -= (dX[(size_t)a * L + i] + dF[(size_t)a * L + i]) * g[a];
            s_prev[i] = v;
            ss += v * v;
        }
        if (!(ss <= 4 * ff)) ok = 0;
    }
    if (!ok) {
        memcpy(s_prev, f, sizeof(double) * (size_t)N);
        m->mix_count = 0;
        m->mix_next = 0;
    }
    memcpy(f_prev, f, sizeof(double) * (size_t)N);
    for (int i = 0; i < n; i++) c[i] = s_prev[i] * m->col_scale[m->eq_field[i]];
    if (extra) *extra = s_prev[n] / extra_scale;
}

/* A try of a (sub)step starts: the material from its committed state, the prescribed
   increments to the fraction f1 of the step (into presc), the trial state at the
   committed one, the external forces at f1. */
static void upfem__substep_begin(upfem_model *m, double f1)
{
    size_t nn = (size_t)m->n_nodes;
    if (m->mat.begin) m->mat.begin(m->mat.user);
    m->mix_count = 0;
    m->mix_next = -1;
    memcpy(m->u_trial, m->u, sizeof(double) * 2 * nn);
    memcpy(m->p_trial, m->p, sizeof(double) * nn);
    upfem__apply_prescribed(m, f1);
    for (size_t node = 0; node < nn; node++) {
        for (int c = 0; c < 2; c++) m->presc[3 * node + c] = m->u_trial[2 * node + c] - m->u[2 * node + c];
        m->presc[3 * node + 2] = m->p_trial[node] - m->p[node];
    }
    memcpy(m->u_trial, m->u, sizeof(double) * 2 * nn);
    memcpy(m->p_trial, m->p, sizeof(double) * nn);
    upfem__external(m, f1, m->ext);
    for (int t = 0; t < m->n_ties; t++) {
        const upfem_tie *tie = &m->ties[t];
        if (tie->fixed) continue;
        double F = tie->force_committed + f1 * (tie->force - tie->force_committed);
        m->ext[tie->members[0]] += F; /* the shared equation sums its members */
    }
}

/* The predictor's solve: the committed stress and tangent with the prescribed increments
   (presc) into m->sol; with unit_eq >= 0 also the response to a unit load there (path_b). */
static upfem_status upfem__predictor(upfem_model *m, double dt_sub, int unit_eq, upfem_step_info *info,
                                     upfem_error *err)
{
    double t0 = upfem__now();
    memset(m->grad_du, 0, sizeof(double) * 4 * (size_t)m->n_points);
    upfem__assemble(m, dt_sub, m->stress, m->tangent, m->presc, 1);
    double t1 = upfem__now();
    info->time_assembly += t1 - t0;
    upfem_status st = upfem__solve(m, err);
    if (!st && unit_eq >= 0) st = upfem__solve_unit(m, unit_eq, m->path_b, err);
    info->time_solve += upfem__now() - t1;
    return st;
}

/* The last corrections relative to the step's increments so far (info->corr_u, corr_p). */
static void upfem__corrections(upfem_model *m, double cu, double cp, upfem_step_info *info)
{
    size_t nn = (size_t)m->n_nodes;
    double du = 0, dp = 0;
    for (size_t k = 0; k < 2 * nn; k++) du = fmax(du, fabs(m->u_trial[k] - m->u[k]));
    for (size_t k = 0; k < nn; k++) dp = fmax(dp, fabs(m->p_trial[k] - m->p[k]));
    info->corr_u = du > 0 ? cu / du : 0;
    info->corr_p = dp > 0 ? cp / dp : 0;
}

/* One iteration's evaluation: the material at the trial state, the residual and its
   norms (into info). done: the iteration has converged. */
static upfem_status upfem__evaluate(upfem_model *m, double dt_sub, int it, int *done, upfem_step_info *info,
                                    upfem_error *err)
{
    const upfem_params *par = &m->par;
    char note[64];
    double t0 = upfem__now();
    upfem__grad_du(m);
    if (m->mat.residual) m->mat.residual(m->mat.user, it > 1 ? info->res_force : -1.0);
    upfem_status st = m->mat.trial(m->mat.user, m->n_points, m->grad_du, dt_sub, m->stress_trial, m->tangent_trial,
                                   m->porosity_trial, err);
    if (!st) st = upfem__check_material_output(m, m->stress_trial, m->tangent_trial, m->porosity_trial, err);
    double t1 = upfem__now();
    info->time_material += t1 - t0; /* a refused trial's time too */
    if (st) return st;
    upfem__assemble(m, dt_sub, m->stress_trial, m->tangent_trial, NULL, 1);
    info->time_assembly += upfem__now() - t1;
    double rf, rp;
    upfem__residual_norms(m, &rf, &rp);
    info->res_force = rf;
    info->res_flow = rp;
    info->unsettled = m->mat.unsettled ? m->mat.unsettled(m->mat.user) : 0;
    if (par->log_iterations)
        upfem__log(m, "  iteration %d: force residual %.3e, flow residual %.3e, corrections u %.2e p %.2e%s", it, rf, rp,
                   info->corr_u, info->corr_p, upfem__settling_note(info->unsettled, note));
    if (isnan(rf) || isnan(rp)) return upfem__fail(err, UPFEM_ERR_NOT_CONVERGED, "residual is NaN");
    int ok = rf <= par->tol_force && rp <= par->tol_flow;
    if (ok && par->tol_correction > 0) ok = info->corr_u <= par->tol_correction && info->corr_p <= par->tol_correction;
    *done = ok && info->unsettled == 0;
    return UPFEM_OK;
}

/* The final try's best iterate as the sub-step's answer, evaluated again so that the
   material holds it; counted as unconverged. seen: its force and flow residuals when the
   try reached it; marked: the material was marked there (material.mark), and is put back
   first, since a material with a history, such as cells that start from their last trial,
   answers the iterate otherwise from where the try's later trials left it. */
static upfem_status upfem__accept_best(upfem_model *m, double dt_sub, const double seen[2], bool marked,
                                       upfem_step_info *info, upfem_error *err)
{
    size_t nn = (size_t)m->n_nodes;
    memcpy(m->u_trial, m->u_best, sizeof(double) * 2 * nn);
    memcpy(m->p_trial, m->p_best, sizeof(double) * nn);
    if (marked) m->mat.restore(m->mat.user);
    upfem__grad_du(m);
    if (m->mat.residual) m->mat.residual(m->mat.user, -1.0);
    double t0 = upfem__now();
    upfem_status st = m->mat.trial(m->mat.user, m->n_points, m->grad_du, dt_sub, m->stress_trial, m->tangent_trial,
                                   m->porosity_trial, err);
    if (!st) st = upfem__check_material_output(m, m->stress_trial, m->tangent_trial, m->porosity_trial, err);
    info->time_material += upfem__now() - t0;
    if (st) return st;
    upfem__assemble(m, dt_sub, m->stress_trial, m->tangent_trial, NULL, 0);
    upfem__residual_norms(m, &info->res_force, &info->res_flow);
    const upfem_params *par = &m->par;
    if (par->accept_within > 0) {
        bool force = !(info->res_force <= par->accept_within * par->tol_force);
        if (force || !(info->res_flow <= par->accept_within * par->tol_flow))
            return upfem__fail(err, UPFEM_ERR_NOT_CONVERGED,
                               "the best iterate's %s residual %.3g (%.3g when the try reached it) is more than "
                               "accept_within = %g times its tolerance %.3g",
                               force ? "force" : "flow", force ? info->res_force : info->res_flow,
                               seen[force ? 0 : 1], par->accept_within, force ? par->tol_force : par->tol_flow);
    }
    info->unconverged++;
    return UPFEM_OK;
}

/* A trial the material refused (UPFEM_ERR_MATERIAL: a correction it cannot take, such as
   a DEM cell driven past its overlap limit) is asked again with the free part of the last
   correction halved, up to this many times, before the refusal counts. */
#define UPFEM__BACKTRACKS 4

/* Halve the free part of the last correction, which m->sol still holds (a refused trial
   returns before the assembly reuses m->sol as scratch): half of it is taken back through
   upfem__update, and m->sol is left holding the half that stays. Anderson's history, whose
   last step was the full one, is dropped. */
static void upfem__halve_correction(upfem_model *m, upfem_step_info *info)
{
    double cu, cp; /* of the half taken back, as large as the half that stays */
    for (int i = 0; i < m->n_eq; i++) m->sol[i] *= -0.5;
    upfem__update(m, &cu, &cp);
    for (int i = 0; i < m->n_eq; i++) m->sol[i] = -m->sol[i];
    upfem__corrections(m, cu, cp, info);
    m->mix_count = 0;
    m->mix_next = -1;
}

/* The evaluated trial state as the iterate a line search comes back to (params.line_search),
   with the path tie's force (tie != NULL) and the material's state (material.mark). */
static upfem_status upfem__mark(upfem_model *m, const upfem_tie *tie, double res_force, upfem_error *err)
{
    size_t nn = (size_t)m->n_nodes;
    memcpy(m->u_mark, m->u_trial, sizeof(double) * 2 * nn);
    memcpy(m->p_mark, m->p_trial, sizeof(double) * nn);
    m->force_mark = tie ? tie->force : 0;
    m->res_mark = res_force;
    return m->mat.mark ? m->mat.mark(m->mat.user, err) : UPFEM_OK;
}

/* Line search (params.line_search): the last evaluation's force residual grew above the
   marked iterate's; go back half way to that iterate (the path tie's force with the
   displacements: both iterates meet the path's linear constraint, so every point between
   does), the material put back to it, and evaluate again, while the residual stays above.
   Anderson's history is kept, its last step halved with the correction. */
static upfem_status upfem__line_search(upfem_model *m, upfem_tie *tie, double dt_sub, int it, int *done,
                                       upfem_step_info *info, upfem_error *err)
{
    size_t nn = (size_t)m->n_nodes;
    for (int h = 0; h < m->par.line_search && !*done && info->res_force > m->res_mark; h++) {
        double cu = 0, cp = 0, grown = info->res_force;
        for (size_t k = 0; k < 2 * nn; k++) {
            m->u_trial[k] = m->u_mark[k] + 0.5 * (m->u_trial[k] - m->u_mark[k]);
            cu = fmax(cu, fabs(m->u_trial[k] - m->u_mark[k]));
        }
        for (size_t k = 0; k < nn; k++) {
            m->p_trial[k] = m->p_mark[k] + 0.5 * (m->p_trial[k] - m->p_mark[k]);
            cp = fmax(cp, fabs(m->p_trial[k] - m->p_mark[k]));
        }
        if (tie) {
            double back = 0.5 * (tie->force - m->force_mark);
            tie->force -= back;
            m->ext[tie->members[0]] -= back;
        }
        upfem__corrections(m, cu, cp, info);
        if (m->mix_next >= 0) {
            /* Anderson's last step, now half as long: its differences stay those of the
               iterates actually taken */
            double *s_prev = upfem__mix_last_step(m);
            for (int i = 0; i <= m->n_eq; i++) s_prev[i] *= 0.5;
        }
        if (m->mat.restore) m->mat.restore(m->mat.user);
        info->res_force = m->res_mark; /* what the material's next answer follows (inexact Newton) */
        info->line_searches++;
        upfem_status st = upfem__evaluate(m, dt_sub, it, done, info, err);
        if (st) return st;
        upfem__log(m, "step %d: iteration %d: force residual %.3e above the last iterate's %.3e: the correction halved, "
                   "%.3e", m->step_count + 1, it, grown, m->res_mark, info->res_force);
    }
    return UPFEM_OK;
}

/* Newton iterations from the committed state to the fraction f1 of the step. The first
   solve is a predictor with the committed tangent and the prescribed increments; every
   later iteration evaluates the material at the trial state. */
static upfem_status upfem__substep(upfem_model *m, double f1, double dt_sub, int final_try, int it_limit, int probe,
                                   upfem_step_info *info, upfem_error *err)
{
    double best = INFINITY, best_seen[2] = { INFINITY, INFINITY }; /* its score; its residuals */
    bool best_marked = false; /* the material marked at the best iterate (no line search) */
    char note[64];
    const upfem_params *par = &m->par;
    size_t nn = (size_t)m->n_nodes;
    double omega = 1.0;
    upfem__substep_begin(m, f1);
    upfem_status st = upfem__predictor(m, dt_sub, -1, info, err);
    if (st) return st;
    double cu, cp;
    upfem__update(m, &cu, &cp);
    upfem__apply_prescribed(m, f1);
    upfem__corrections(m, cu, cp, info); /* the predictor is the whole correction so far */
    info->iterations++;
    for (int it = 1;; it++) {
        int done = 0;
        bool marked = par->line_search > 0 && it > 1; /* the last iterate, before its solve */
        st = upfem__evaluate(m, dt_sub, it, &done, info, err);
        for (int halved = 0; st == UPFEM_ERR_MATERIAL && halved < UPFEM__BACKTRACKS; halved++) {
            upfem__log(m, "step %d: iteration %d: %s; the correction halved", m->step_count + 1, it,
                       err ? err->message : "material failed");
            upfem__halve_correction(m, info);
            info->backtracks++;
            if (marked && m->mat.restore) m->mat.restore(m->mat.user);
            st = upfem__evaluate(m, dt_sub, it, &done, info, err);
        }
        if (!st && marked) st = upfem__line_search(m, NULL, dt_sub, it, &done, info, err);
        if (st == UPFEM_ERR_MATERIAL && final_try && par->accept_unconverged && isfinite(best)) {
            /* a wild correction the material refused (a cell driven past what it can take):
               the try ends at its best iterate, as when it runs out of iterations */
            char why[sizeof err->message];
            snprintf(why, sizeof why, "%s", err ? err->message : "material failed");
            st = upfem__accept_best(m, dt_sub, best_seen, best_marked, info, err);
            if (!st) upfem__log(m, "step %d: iteration %d: %s; the best iterate is kept", m->step_count + 1, it, why);
            return st;
        }
        if (st) return st;
        if (it == 1 && probe) upfem__path_probe(m);
        if (done) return UPFEM_OK;
        double rf = info->res_force, rp = info->res_flow;
        double score = fmax(rf / par->tol_force, rp / par->tol_flow);
        if (final_try && par->accept_unconverged && score < best) {
            best = score;
            best_seen[0] = rf;
            best_seen[1] = rp;
            memcpy(m->u_best, m->u_trial, sizeof(double) * 2 * nn);
            memcpy(m->p_best, m->p_trial, sizeof(double) * nn);
            /* the mark holds a kept jump first: the path with its jumps kept, where this
               try's best iterate is refused, starts from it */
            if (par->line_search == 0 && m->mat.mark && m->mat.restore && !m->jump_kept)
                best_marked = m->mat.mark(m->mat.user, NULL) == UPFEM_OK;
        }
        if (it >= it_limit) {
            if (final_try && par->accept_unconverged && isfinite(best))
                return upfem__accept_best(m, dt_sub, best_seen, best_marked, info, err);
            return upfem__fail(err, UPFEM_ERR_NOT_CONVERGED,
                               "%d iterations: force residual %.3g (tol %.3g), flow residual %.3g (tol %.3g)%s",
                               it, rf, par->tol_force, rp, par->tol_flow, upfem__settling_note(info->unsettled, note));
        }
        if (par->line_search > 0 && (st = upfem__mark(m, NULL, rf, err))) return st;
        double t2 = upfem__now();
        st = upfem__solve(m, err);
        info->time_solve += upfem__now() - t2;
        if (st) return st;
        info->iterations++;
        if (par->relaxation == UPFEM_RELAX_AITKEN) {
            /* omega_k = -omega_{k-1} d_{k-1}.(d_k - d_{k-1}) / |d_k - d_{k-1}|^2 on the
               corrections in the solver's scaled unknowns, bounded to [0.05, 20] */
            int n = m->n_eq;
            double num = 0, den = 0;
            for (int i = 0; i < n; i++) {
                double c = 1.0 / m->col_scale[m->eq_field[i]];
                double d = m->sol[i] * c, e = d - m->prev_corr[i];
                num += m->prev_corr[i] * e;
                den += e * e;
                m->prev_corr[i] = d;
            }
            if (it >= 2 && den > 0) omega = fmin(20.0, fmax(0.05, -omega * num / den));
            else omega = 1.0;
            if (omega != 1.0)
                for (int i = 0; i < n; i++) m->sol[i] *= omega;
        } else if (par->relaxation == UPFEM_RELAX_ANDERSON) upfem__anderson(m, m->sol, NULL, 0, info->res_force);
        upfem__update(m, &cu, &cp);
        upfem__corrections(m, cu, cp, info);
    }
}

static upfem_status upfem__commit(upfem_model *m, double f1, upfem_error *err)
{
    upfem_status st = m->mat.commit(m->mat.user, m->n_points, err);
    if (st) return st;
    m->jump_kept = false; /* a kept jump starts from the state before this commit */
    size_t nn = (size_t)m->n_nodes, np = (size_t)m->n_points;
    for (size_t k = 0; k < 4 * np; k++) m->grad_u[k] += m->grad_du[k];
    memcpy(m->u, m->u_trial, sizeof(double) * 2 * nn);
    memcpy(m->p, m->p_trial, sizeof(double) * nn);
    memcpy(m->stress, m->stress_trial, sizeof(double) * 4 * np);
    memcpy(m->tangent, m->tangent_trial, sizeof(double) * 16 * np);
    memcpy(m->porosity, m->porosity_trial, sizeof(double) * np);
    (void)f1;
    return UPFEM_OK;
}

/* Internal minus external force of the committed state on every dof. */
static void upfem__reactions(upfem_model *m)
{
    size_t nn = (size_t)m->n_nodes, n3 = 3 * nn;
    memcpy(m->u_trial, m->u, sizeof(double) * 2 * nn);
    memcpy(m->p_trial, m->p, sizeof(double) * nn);
    memset(m->grad_du, 0, sizeof(double) * 4 * (size_t)m->n_points);
    upfem__external(m, 0.0, m->ext);
    for (int t = 0; t < m->n_ties; t++)
        if (!m->ties[t].fixed) m->ext[m->ties[t].members[0]] += m->ties[t].force_committed;
    upfem__assemble(m, 0.0, m->stress, m->tangent, NULL, 0);
    for (size_t d = 0; d < n3; d++) m->f_reaction[d] = m->res[d] - (d % 3 == 2 ? 0.0 : m->ext[d]);
}

UPFEM_API void upfem_model_update_reactions(upfem_model *m)
{
    if (m && m->u) upfem__reactions(m);
}

/* Loads committed at the fraction f of the step (from their values at its start). */
static void upfem__commit_loads(upfem_model *m, double f)
{
    for (int l = 0; l < m->n_loads; l++)
        m->loads[l].committed = m->loads[l].start + f * (m->loads[l].target - m->loads[l].start);
    for (int t = 0; t < m->n_ties; t++)
        m->ties[t].force_committed = m->ties[t].force_start + f * (m->ties[t].force - m->ties[t].force_start);
}

/* ---- path following (see PATH FOLLOWING) ---- */

/* The strain of a displacement gradient as (e11, e22, sqrt(2) e12), whose dot product is
   the tensors' double contraction. */
static void upfem__strain_vector(const double H[4], double e[3])
{
    e[0] = H[0];
    e[1] = H[3];
    e[2] = 0.70710678118654752440 * (H[1] + H[2]);
}

/* What the first iteration of a displacement-controlled try shows (path_probe): at every
   point the strain increment and how far the material's stress fell short of the committed
   tangent's prediction, |sigma_trial - sigma - D grad_du|, where it softens or breaks. */
static void upfem__path_probe(upfem_model *m)
{
    for (int g = 0; g < m->n_points; g++) {
        const double *H = m->grad_du + 4 * g, *D = m->tangent + 16 * g;
        double *p = m->path_dir + 4 * g, miss = 0;
        for (int i = 0; i < 4; i++) {
            double pred = m->stress[4 * g + i];
            for (int k = 0; k < 4; k++) pred += D[4 * i + k] * H[k];
            double d = m->stress_trial[4 * g + i] - pred;
            miss += d * d;
        }
        upfem__strain_vector(H, p);
        p[3] = sqrt(miss);
    }
}

/* The control points: where the probe saw at least half the largest shortfall (or, with
   none, at least half the largest strain increment), each with the unit direction of its
   strain increment there, written over the probe's increment (0 elsewhere). */
static void upfem__control_points(upfem_model *m)
{
    double big_miss = 0, big_strain = 0;
    for (int g = 0; g < m->n_points; g++) {
        const double *p = m->path_dir + 4 * g;
        big_miss = fmax(big_miss, p[3]);
        big_strain = fmax(big_strain, sqrt(p[0] * p[0] + p[1] * p[1] + p[2] * p[2]));
    }
    m->path_weight = 0;
    for (int g = 0; g < m->n_points; g++) {
        double *p = m->path_dir + 4 * g, n = sqrt(p[0] * p[0] + p[1] * p[1] + p[2] * p[2]);
        bool in = big_miss > 0 ? p[3] >= 0.5 * big_miss : n >= 0.5 * big_strain;
        for (int k = 0; k < 3; k++) p[k] = in && n > 0 ? p[k] / n : 0.0;
        if (in && n > 0) m->path_weight += m->point_w[g];
    }
}

/* The control strain of a displacement field: the control points' strain along their
   directions, averaged over their area. */
static double upfem__control_strain(const upfem_model *m, const double *x)
{
    double s = 0;
    for (int g = 0; g < m->n_points; g++) {
        const double *d = m->path_dir + 4 * g;
        if (d[0] == 0 && d[1] == 0 && d[2] == 0) continue;
        double H[4], e[3];
        upfem__point_gradient(m, g, x, NULL, H);
        upfem__strain_vector(H, e);
        s += m->point_w[g] * (d[0] * e[0] + d[1] * e[1] + d[2] * e[2]);
    }
    return m->path_weight > 0 ? s / m->path_weight : 0;
}

/* Equation values to nodal displacements (2 per node), plus base (3 per node) or 0. */
static void upfem__eq_to_u(const upfem_model *m, const double *x, const double *base, double *u)
{
    for (int node = 0; node < m->n_nodes; node++)
        for (int c = 0; c < 2; c++) {
            int q = m->eq[3 * node + c];
            u[2 * node + c] = (base ? base[3 * node + c] : 0.0) + (q >= 0 ? x[q] : 0.0);
        }
}

/* The correction a + x b of the path: a the Newton correction in m->sol (plus base, the
   prescribed increments, at the predictor), b the response to a unit tie load (path_b), x
   the tie load that keeps the control strain of the increment at *arc; applied to the trial
   state. *arc < 0 is first sized as -*arc of the control strain that b gives for the tie's
   `remaining` displacement. res: the force residual the correction answers (Anderson). */
static upfem_status upfem__arc_correct(upfem_model *m, upfem_tie *tie, double *arc, double remaining, const double *base,
                                       double res, double *cu, double *cp, upfem_error *err)
{
    size_t nn = (size_t)m->n_nodes;
    int member = tie->members[0];
    double *c = m->path_work, *bu = m->path_work + 2 * nn;
    upfem__eq_to_u(m, m->sol, base, c);
    for (size_t k = 0; k < 2 * nn; k++) c[k] += m->u_trial[k] - m->u[k];
    upfem__eq_to_u(m, m->path_b, NULL, bu);
    double phi_c = upfem__control_strain(m, c), phi_b = upfem__control_strain(m, bu);
    if (*arc < 0) {
        *arc = -*arc * fabs(remaining / m->path_b[m->eq[member]] * phi_b);
        m->path_tie_per_arc = fabs(phi_b) > 0 ? fabs(m->path_b[m->eq[member]] / phi_b) : 0;
    }
    if (!(*arc > 0) || !(fabs(phi_b) > 0))
        return upfem__fail(err, UPFEM_ERR_NOT_CONVERGED, "path: the tie's load does not strain the control points");
    double x = (*arc - phi_c) / phi_b;
    for (int i = 0; i < m->n_eq; i++) m->sol[i] += x * m->path_b[i];
    if (!base && m->par.relaxation == UPFEM_RELAX_ANDERSON) {
        /* the tie force in the units of the displacement it makes at the tie */
        double scale = fabs(m->path_b[m->eq[member]]) / m->col_scale[0];
        if (scale > 0 && isfinite(scale)) upfem__anderson(m, m->sol, &x, scale, res);
    }
    upfem__update(m, cu, cp);
    upfem__apply_prescribed(m, 1.0);
    tie->force += x;
    m->ext[member] += x;
    return UPFEM_OK;
}

/* One sub-step of the path from the committed state over dt_sub: the tie carries its
   committed force plus an unknown increment, found with the displacements so that the
   control strain grows by *arc (*arc < 0: see upfem__arc_correct; the arc used is
   returned). */
static upfem_status upfem__arc_substep(upfem_model *m, int tie_id, double *arc, double remaining, double dt_sub,
                                       upfem_step_info *info, upfem_error *err)
{
    const upfem_params *par = &m->par;
    upfem_tie *tie = &m->ties[tie_id];
    int qt = m->eq[tie->members[0]];
    tie->force = tie->force_committed;
    upfem__substep_begin(m, 1.0);
    upfem_status st = upfem__predictor(m, dt_sub, qt, info, err);
    double cu, cp;
    if (!st) st = upfem__arc_correct(m, tie, arc, remaining, m->presc, 0.0, &cu, &cp, err);
    if (st) return st;
    upfem__corrections(m, cu, cp, info);
    info->iterations++;
    double mark = INFINITY; /* the force residual when it last halved, and the iteration */
    int mark_it = 1;
    double best = INFINITY; /* the lowest force residual of the sub-step (params.path_hopeless) */
    for (int it = 1;; it++) {
        int done = 0;
        st = upfem__evaluate(m, dt_sub, it, &done, info, err);
        if (!st && par->line_search > 0 && it > 1) st = upfem__line_search(m, tie, dt_sub, it, &done, info, err);
        if (st) return st;
        if (done) return UPFEM_OK;
        if (it >= par->max_iterations)
            return upfem__fail(err, UPFEM_ERR_NOT_CONVERGED, "path sub-step: %d iterations, force residual %.3g (tol %.3g)",
                               it, info->res_force, par->tol_force);
        best = fmin(best, info->res_force);
        if (par->path_hopeless > 0 && it >= par->path_hopeless && best > 10 * par->tol_force)
            return upfem__fail(err, UPFEM_ERR_NOT_CONVERGED,
                               "path sub-step: force residual %.3g, never within 10 times the tolerance %.3g in %d "
                               "iterations (best %.3g)",
                               info->res_force, par->tol_force, it, best);
        if (info->res_force <= 0.5 * mark) {
            mark = info->res_force;
            mark_it = it;
        } else if (par->path_stall > 0 && it - mark_it >= par->path_stall)
            return upfem__fail(err, UPFEM_ERR_NOT_CONVERGED,
                               "path sub-step: force residual %.3g, not halved in %d iterations (tol %.3g)",
                               info->res_force, it - mark_it, par->tol_force);
        if (par->line_search > 0 && (st = upfem__mark(m, tie, info->res_force, err))) return st;
        double t2 = upfem__now();
        st = upfem__solve(m, err);
        if (!st) st = upfem__solve_unit(m, qt, m->path_b, err);
        info->time_solve += upfem__now() - t2;
        if (!st) st = upfem__arc_correct(m, tie, arc, remaining, NULL, info->res_force, &cu, &cp, err);
        if (st) return st;
        info->iterations++;
        upfem__corrections(m, cu, cp, info);
    }
}

/* A converged path sub-step refused as a jump over the target (force residual res): kept
   in the mark with the material's state (upfem__mark), for the path with its jumps kept,
   unless the line search needs the mark or the material cannot put a state back. */
static void upfem__keep_jump(upfem_model *m, const upfem_tie *tie, double dt_sub, double arc, double res)
{
    m->jump_kept = false;
    if (m->par.line_search > 0 || !m->mat.mark || !m->mat.restore) return;
    m->jump_dt = dt_sub;
    m->jump_arc = arc;
    m->jump_kept = upfem__mark(m, tie, res, NULL) == UPFEM_OK;
}

/* The kept jump as the path's sub-step: its trial state and the material's put back and
   evaluated again, so that the material answers it (UPFEM_OK only if that converges). */
static upfem_status upfem__kept_jump(upfem_model *m, upfem_tie *tie, double dt_sub, upfem_step_info *info,
                                     upfem_error *err)
{
    size_t nn = (size_t)m->n_nodes;
    m->jump_kept = false;
    tie->force = m->force_mark;
    upfem__substep_begin(m, 1.0);
    memcpy(m->u_trial, m->u_mark, sizeof(double) * 2 * nn);
    memcpy(m->p_trial, m->p_mark, sizeof(double) * nn);
    m->mat.restore(m->mat.user);
    int done = 0;
    upfem_status st = upfem__evaluate(m, dt_sub, 1, &done, info, err);
    info->iterations++;
    if (!st && !done)
        st = upfem__fail(err, UPFEM_ERR_NOT_CONVERGED, "evaluated again, force residual %.3g (tol %.3g)", info->res_force,
                         m->par.tol_force);
    return st;
}

/* The path's tie moved by delta: its travel, and a turn where it moved against its last
   heading (+1 or -1; 0 before it first moved). */
static void upfem__path_travel(upfem_step_info *info, int *heading, double delta)
{
    const int to = delta > 0 ? 1 : delta < 0 ? -1 : 0;
    info->path_travel += fabs(delta);
    if (to && *heading && to != *heading) info->path_turns++;
    if (to) *heading = to;
}

/* Follow the path from the committed state until the prescribed tie par.path_tie lands on
   its target, committing each sub-step; a converged sub-step that moves the tie more than
   jump_limit (> 0) times its tangent's share is cut, and one that jumps over the target
   (jump_limit >= 0) gives the path up; jump_limit < 0 keeps every jump.
   UPFEM_ERR_NOT_CONVERGED: given up, the model at the last committed sub-step and the tie
   prescribed again; *gave_up_on_jump says whether the last sub-step tried was cut or
   refused as a jump. */
static upfem_status upfem__path_run(upfem_model *m, double dt, double jump_limit, double *dt_used,
                                    upfem_step_info *info, int *heading, bool *gave_up_on_jump, upfem_error *err)
{
    const upfem_params *par = &m->par;
    upfem_tie *tie = &m->ties[par->path_tie];
    size_t nn = (size_t)m->n_nodes;
    double target = tie->target, d = upfem__dof_value(m->u, tie->members[0]);
    int dir = target >= d ? 1 : -1;
    upfem__control_points(m);
    /* the force that holds the committed state is the tie's load along the path */
    upfem__reactions(m);
    double F = 0;
    for (int k = 0; k < tie->n_members; k++) F += m->f_reaction[tie->members[k]];
    double force_was = tie->force, committed_was = tie->force_committed; /* the caller's, put back */
    tie->fixed = false;
    tie->force = tie->force_committed = F;
    upfem_status st = upfem__number(m, err);
    if (st) return st;
    double arc = -par->path_arc, furthest = d, advance = 0, span = fabs(target - d), t_left = dt;
    *dt_used = 0;
    int fails = 0, n = 0, landed_from = -1;
    upfem_error sub;
    *gave_up_on_jump = false;
    while (n < par->path_max_substeps) {
        if (n > 0 && landed_from < n && advance > 0 && dir * (target - d) <= 1.5 * advance) {
            landed_from = n;
            /* within reach: land on the target under displacement control */
            tie->fixed = true;
            tie->target = target;
            st = upfem__number(m, err);
            if (st) return st;
            memcpy(m->u_start, m->u, sizeof(double) * 2 * nn);
            memcpy(m->p_start, m->p, sizeof(double) * nn);
            st = upfem__substep(m, 1.0, t_left, 0, upfem__path_try_iterations(par), 0, info, &sub);
            if (!st) st = upfem__commit(m, 1.0, &sub);
            if (!st) {
                upfem__path_travel(info, heading, upfem__dof_value(m->u, tie->members[0]) - d);
                m->time += t_left;
                *dt_used += t_left;
                info->substeps++;
                tie->force = force_was;
                tie->force_committed = committed_was;
                return UPFEM_OK;
            }
            if (st != UPFEM_ERR_NOT_CONVERGED && st != UPFEM_ERR_MATERIAL) return upfem__fail(err, st, "%s", sub.message);
            upfem__log(m, "step %d: landing after path sub-step %d failed (%s)", m->step_count + 1, n, sub.message);
            if (dir * (target - d) < 0) {
                /* the tie is past the target (a sub-step jumped over it): going on takes it
                   further away and every later landing starts further off, so the path
                   gives up here and the step lands from here with its full iterations */
                upfem__fail(&sub, UPFEM_ERR_NOT_CONVERGED, "the tie ran %.3g past its target and did not land from there",
                            fabs(target - d));
                break;
            }
            tie->fixed = false;
            tie->force = tie->force_committed;
            st = upfem__number(m, err);
            if (st) return st;
        }
        double used = arc;
        int its = info->iterations;
        /* time runs with the tie's furthest advance (a displacement-rate clock): this
           sub-step's share from the advance it is expected to make, the last one's, and
           at most half the time left: an expectation the sub-step does not meet would
           otherwise leave the landing none (a drained specimen could not drain in it) */
        double expect = n == 0 ? par->path_arc * span : fmax(0.0, advance);
        double gain = fmax(0.0, dir * (d - furthest) + expect);
        double dt_sub = span > 0 ? fmin(0.5 * t_left, dt * gain / span) : 0.0;
        memcpy(m->u_start, m->u, sizeof(double) * 2 * nn);
        memcpy(m->p_start, m->p, sizeof(double) * nn);
        /* with its jumps kept, the path starts from the jump it refused, where it still
           holds: found again from here, a material with a history may answer otherwise */
        bool from_jump = false;
        if (n == 0 && jump_limit < 0 && m->jump_kept) {
            used = m->jump_arc;
            dt_sub = fmin(t_left, m->jump_dt);
            from_jump = upfem__kept_jump(m, tie, dt_sub, info, &sub) == UPFEM_OK;
            upfem__log(m, "step %d: the path's jump over the target kept: %s", m->step_count + 1,
                       from_jump ? "converged again" : sub.message);
            if (!from_jump) used = arc;
        }
        st = from_jump ? UPFEM_OK : upfem__arc_substep(m, par->path_tie, &used, target - d, dt_sub, info, &sub);
        /* a sub-step that would carry the tie past the target is shortened (its control
           strain scaled to the target, twice at most), so the landing starts close by */
        for (int shorten = 0; !st && !from_jump && shorten < 2; shorten++) {
            double step_adv = dir * (upfem__dof_value(m->u_trial, tie->members[0]) - d), left = dir * (target - d);
            if (!(step_adv > 0 && left > 0 && step_adv > 1.02 * left)) break;
            used *= 0.99 * left / step_adv;
            st = upfem__arc_substep(m, par->path_tie, &used, target - d, dt_sub, info, &sub);
        }
        /* the tie's move against its tangent's share: a jump to another branch is cut */
        const double reached = upfem__dof_value(m->u_trial, tie->members[0]);
        double moved = fabs(reached - d), share = fabs(used) * m->path_tie_per_arc;
        double jump = share > 0 ? moved / share : 0, over = dir * (reached - target);
        *gave_up_on_jump = false;
        if (!st && jump_limit >= 0 && dir * (target - d) > 0 && over > 0.1 * span) {
            /* still past the target after its shortening: the sub-step jumped over it (a
               break in the path between here and the target). Not committed: the step
               lands from here, as a machine holds its platen at the target through the
               break; from past the target the landing must undo the break's run-on */
            info->path_jumps++;
            *gave_up_on_jump = true;
            upfem__keep_jump(m, tie, dt_sub, used, info->res_force);
            upfem__fail(&sub, UPFEM_ERR_NOT_CONVERGED,
                        "path sub-step %d jumped over the target: the tie %.3g past it for a control strain of %.3g", n + 1,
                        over, fabs(used));
            break;
        }
        if (!st && jump_limit > 0 && jump > jump_limit && moved > 0.1 * span) {
            info->path_jumps++;
            *gave_up_on_jump = true;
            st = upfem__fail(&sub, UPFEM_ERR_NOT_CONVERGED,
                             "path sub-step: a jump, the tie moved %.3g, %.3g times the %.3g of its tangent (path_jump %g)",
                             moved, jump, share, jump_limit);
        }
        if (!st) st = upfem__commit(m, 1.0, &sub);
        if (st == UPFEM_OK) {
            if (jump > info->path_jump_max && moved > 0.1 * span) info->path_jump_max = jump;
            tie->force_committed = tie->force;
            m->time += dt_sub;
            t_left -= dt_sub;
            *dt_used += dt_sub;
            double d_new = upfem__dof_value(m->u, tie->members[0]);
            upfem__path_travel(info, heading, d_new - d);
            advance = dir * (d_new - d);
            d = d_new;
            if (dir * (d - furthest) > 0) furthest = d;
            if (dir * (furthest - d) > info->path_retreat) info->path_retreat = dir * (furthest - d);
            n++;
            info->path_substeps++;
            info->substeps++;
            fails = 0;
            its = info->iterations - its;
            upfem__log(m, "step %d: path sub-step %d: tie at %.6g (target %.6g), force %.6g, control strain %.3g, %d iterations",
                       m->step_count + 1, n, d, target, tie->force, used, its);
            arc = its <= par->path_easy ? par->path_grow * used : its > par->path_hard ? par->path_shrink * used : used;
            continue;
        }
        if (st != UPFEM_ERR_NOT_CONVERGED && st != UPFEM_ERR_MATERIAL) return upfem__fail(err, st, "%s", sub.message);
        if (++fails > par->max_cuts + 3) break;
        info->cuts++;
        arc = 0.5 * used; /* a fraction (< 0) while no arc has been sized */
        upfem__log(m, "step %d: path sub-step %d cut to arc %.3g (%s)", m->step_count + 1, n + 1, fabs(arc), sub.message);
    }
    tie->fixed = true;
    tie->target = target;
    tie->force = force_was;
    tie->force_committed = committed_was;
    st = upfem__number(m, err);
    if (st) return st;
    return upfem__fail(err, UPFEM_ERR_NOT_CONVERGED, "path following gave up after %d sub-steps (%s)", n, sub.message);
}

/* The path (upfem__path_run). Its tie's force is an unknown, as the reaction is under
   displacement control, and stays out of the residual's scale: with the whole platen force
   on one equation the scale would be several times the landing's (about five on a
   12-element top), and a converged sub-step as many times further from equilibrium than
   its landing may be. */
static upfem_status upfem__path(upfem_model *m, double dt, double jump_limit, double *dt_used, upfem_step_info *info,
                                int *heading, bool *gave_up_on_jump, upfem_error *err)
{
    m->ref_skip = m->ties[m->par.path_tie].members[0];
    upfem_status st = upfem__path_run(m, dt, jump_limit, dt_used, info, heading, gave_up_on_jump, err);
    m->ref_skip = -1;
    return st;
}

UPFEM_API upfem_status upfem_model_step(upfem_model *m, double dt, upfem_error *err)
{
    if (!m || !m->u) return upfem__fail(err, UPFEM_ERR_BAD_ARG, "model is not initialised");
    if (!(isfinite(dt) && dt >= 0)) return upfem__fail(err, UPFEM_ERR_BAD_ARG, "dt = %g: must be finite and >= 0", dt);
    upfem_status st;
    if (m->numbering_dirty) {
        st = upfem__number(m, err);
        if (st) return st;
    }
    upfem_step_info info;
    memset(&info, 0, sizeof info);
    size_t nn = (size_t)m->n_nodes;
    m->jump_kept = false;
    /* loads at the start of the step, so sub-steps interpolate from them */
    for (int l = 0; l < m->n_loads; l++) m->loads[l].start = m->loads[l].committed;
    for (int t = 0; t < m->n_ties; t++) m->ties[t].force_start = m->ties[t].force_committed;
    if (m->par.path_after > 0 && m->par.path_tie >= m->n_ties)
        return upfem__fail(err, UPFEM_ERR_BAD_ARG, "params.path_tie = %d: the model has %d ties", m->par.path_tie,
                           m->n_ties);
    /* path following is for a step that drives its tie by displacement */
    bool path = m->par.path_after > 0 && m->ties[m->par.path_tie].fixed;
    double f0 = 0, width = 1;
    double path_f = 2, path_t_left = 0; /* after a path that gave up: where, and the time left */
    bool path_jumped = false;           /* ... and whether it gave up at a jump it was denied */
    int path_heading = 0;               /* the path's tie's last heading (upfem__path_travel) */
    int cut_base = 0;                   /* cuts spent before the last landing's own */
    st = UPFEM_OK;
    upfem_error sub_err;
    while (f0 < 1) {
        double f1 = f0 + width >= 1 ? 1 : f0 + width;
        /* sub-steps interpolate between the committed state and the step's targets: express
           the remaining targets relative to the last committed sub-step */
        double frac = (f1 - f0) / (1 - f0);
        upfem__commit_loads(m, f0);
        memcpy(m->u_start, m->u, sizeof(double) * 2 * nn);
        memcpy(m->p_start, m->p, sizeof(double) * nn);
        memset(&sub_err, 0, sizeof sub_err);
        int limit = path ? upfem__path_try_iterations(&m->par) : m->par.max_iterations;
        double dt_sub = f0 >= path_f ? path_t_left * (f1 - f0) / (1 - path_f) : dt * (f1 - f0);
        st = upfem__substep(m, frac, dt_sub, !path && info.cuts - cut_base >= m->par.max_cuts, limit, path, &info,
                            &sub_err);
        if (st == UPFEM_OK) st = upfem__commit(m, f1, &sub_err);
        if (st == UPFEM_OK) {
            /* after a path that gave up, the tie's way on to the target is its landing */
            if (f0 >= path_f) {
                const int dof = m->ties[m->par.path_tie].members[0];
                upfem__path_travel(&info, &path_heading, upfem__dof_value(m->u, dof) - upfem__dof_value(m->u_start, dof));
            }
            m->time += dt_sub;
            info.substeps++;
            f0 = f1;
            continue;
        }
        if (st != UPFEM_ERR_NOT_CONVERGED && st != UPFEM_ERR_MATERIAL) break;
        /* the path from here to the target, once; or, where the path gave up at a jump and
           displacement control failed after it, once more with its jumps kept: the jump was
           the way on (a break in the path, not a branch beside it) */
        const bool again = !path && path_jumped && info.cuts - cut_base >= m->par.max_cuts;
        if (path || again) {
            double used = 0, t_run = path ? dt * (1 - f0) : path_t_left * (1 - f0) / (1 - path_f);
            bool jumped = false;
            if (again) {
                info.path_unguarded = 1;
                upfem__log(m, "step %d: the path again, its jumps kept (%s)", m->step_count + 1, sub_err.message);
            } else
                upfem__log(m, "step %d: following the path (%s)", m->step_count + 1, sub_err.message);
            st = upfem__path(m, t_run, again ? -1.0 : m->par.path_jump, &used, &info, &path_heading, &jumped, &sub_err);
            path_jumped = path && jumped;
            path = false;
            if (st == UPFEM_OK) {
                f0 = 1;
                break;
            }
            if (st != UPFEM_ERR_NOT_CONVERGED && st != UPFEM_ERR_MATERIAL) break;
            /* given up (after the jumps kept, as a rule past the target): the rest of the
               step from where it stopped under displacement control, with cuts of its own
               (the path's arc cuts are not the step's halvings) */
            upfem__log(m, "step %d: %s", m->step_count + 1, sub_err.message);
            path_f = f0;
            path_t_left = t_run - used;
            width = 1 - f0;
            cut_base = info.cuts;
            continue;
        }
        if (info.cuts - cut_base >= m->par.max_cuts) break;
        info.cuts++;
        width = (f1 - f0) / 2;
        upfem__log(m, "step %d: cut to %.4g of the step (%s)", m->step_count + 1, width, sub_err.message);
    }
    /* committed loads: the fraction f0 reached */
    upfem__commit_loads(m, f0);
    info.converged = st == UPFEM_OK && info.unconverged == 0;
    m->last = info;
    if (st) {
        return upfem__fail(err, st, "step %d (t = %g s, reached %.4g of it, %d cuts): %s", m->step_count + 1,
                           m->time, f0, info.cuts, sub_err.message);
    }
    m->step_count++;
    upfem__log(m, "step %d: t = %g s, %d iterations, %d sub-steps, force res %.2e, flow res %.2e%s",
               m->step_count, m->time, info.iterations, info.substeps, info.res_force, info.res_flow,
               info.unconverged ? " (accepted unconverged)" : "");
    return UPFEM_OK;
}

/* ---- results ---- */

UPFEM_API double upfem_model_node_pressure(const upfem_model *m, int node)
{
    if (!m || node < 0 || node >= m->n_nodes || m->par.dry) return 0;
    if (m->has_dof[3 * node + 2]) return m->p[node];
    /* mid-side node: find an element that uses it */
    for (int e = 0; e < m->mesh->n_elems; e++)
        for (int a = 4; a < 8; a++)
            if (m->mesh->conn[8 * e + a] == node)
                return 0.5 * (m->p[m->mesh->conn[8 * e + a - 4]] + m->p[m->mesh->conn[8 * e + (a - 3) % 4]]);
    return 0;
}

UPFEM_API double upfem_model_point_pressure(const upfem_model *m, int g)
{
    if (!m || g < 0 || g >= m->n_points || m->par.dry) return 0;
    const int *conn = m->mesh->conn + 8 * (g / 4);
    double p = 0;
    for (int a = 0; a < 4; a++) p += m->point_Np[4 * g + a] * m->p[conn[a]];
    return p;
}

UPFEM_API double upfem_model_point_permeability(const upfem_model *m, int g)
{
    if (!m || g < 0 || g >= m->n_points) return 0;
    return upfem__point_kappa(m, g, m->porosity[g], NULL) * m->par.fluid_viscosity;
}

UPFEM_API void upfem_model_point_flux(const upfem_model *m, int g, double v[2])
{
    v[0] = v[1] = 0;
    if (!m || g < 0 || g >= m->n_points || m->par.dry) return;
    const int *conn = m->mesh->conn + 8 * (g / 4);
    double gp[2] = { 0, 0 };
    for (int a = 0; a < 4; a++) {
        gp[0] += m->point_dNp[8 * g + 2 * a] * m->p[conn[a]];
        gp[1] += m->point_dNp[8 * g + 2 * a + 1] * m->p[conn[a]];
    }
    double kap = upfem__point_kappa(m, g, m->porosity[g], NULL);
    v[0] = kap * (-gp[0] + m->par.fluid_density * m->par.gravity[0]);
    v[1] = kap * (-gp[1] + m->par.fluid_density * m->par.gravity[1]);
}

UPFEM_API double upfem_model_reaction(const upfem_model *m, int node, int comp)
{
    if (!m || node < 0 || node >= m->n_nodes || comp < 0 || comp > 2) return 0;
    return m->f_reaction[3 * node + comp];
}

UPFEM_API double upfem_model_tie_reaction(const upfem_model *m, int id)
{
    if (!m || id < 0 || id >= m->n_ties) return 0;
    double s = 0;
    for (int k = 0; k < m->ties[id].n_members; k++) s += m->f_reaction[m->ties[id].members[k]];
    return s;
}

UPFEM_API double upfem_model_tie_value(const upfem_model *m, int id)
{
    if (!m || id < 0 || id >= m->n_ties) return 0;
    return upfem__dof_value(m->u, m->ties[id].members[0]);
}

/* ---- writers ---- */
#ifndef UPFEM_NO_STDIO

static upfem_status upfem__check_fields(const upfem_model *m, int n_fields, const upfem_field *fields,
                                        upfem_error *err)
{
    if (n_fields < 0 || (n_fields > 0 && !fields))
        return upfem__fail(err, UPFEM_ERR_BAD_ARG, "n_fields = %d: bad field list", n_fields);
    for (int f = 0; f < n_fields; f++) {
        if (!fields[f].name || !fields[f].values || fields[f].n_comp < 1 || fields[f].n_comp > 9)
            return upfem__fail(err, UPFEM_ERR_BAD_ARG, "field %d: needs a name, values and 1..9 components", f);
        for (const char *c = fields[f].name; *c; c++)
            if (*c == ' ' || *c == ',' || *c == '\n')
                return upfem__fail(err, UPFEM_ERR_BAD_ARG, "field name '%s': no spaces or commas", fields[f].name);
    }
    (void)m;
    return UPFEM_OK;
}

UPFEM_API upfem_status upfem_write_nodes_csv(const upfem_model *m, const char *path, upfem_error *err)
{
    if (!m || !m->u || !path) return upfem__fail(err, UPFEM_ERR_BAD_ARG, "model and path must be set");
    FILE *f = fopen(path, "w");
    if (!f) return upfem__fail(err, UPFEM_ERR_IO, "cannot open '%s' for writing", path);
    fprintf(f, "node,x,y,ux,uy,p\n");
    for (int i = 0; i < m->n_nodes; i++)
        fprintf(f, "%d,%.10g,%.10g,%.10g,%.10g,%.10g\n", i, m->mesh->xy[2 * i], m->mesh->xy[2 * i + 1], m->u[2 * i],
                m->u[2 * i + 1], upfem_model_node_pressure(m, i));
    if (fclose(f) != 0) return upfem__fail(err, UPFEM_ERR_IO, "error writing '%s'", path);
    return UPFEM_OK;
}

UPFEM_API upfem_status upfem_write_points_csv(const upfem_model *m, const char *path, int n_fields,
                                               const upfem_field *fields, upfem_error *err)
{
    if (!m || !m->u || !path) return upfem__fail(err, UPFEM_ERR_BAD_ARG, "model and path must be set");
    upfem_status st = upfem__check_fields(m, n_fields, fields, err);
    if (st) return st;
    FILE *f = fopen(path, "w");
    if (!f) return upfem__fail(err, UPFEM_ERR_IO, "cannot open '%s' for writing", path);
    fprintf(f, "point,element,x,y,s11,s22,s12,e11,e22,e12,p,vx,vy,porosity,k");
    for (int k = 0; k < n_fields; k++) {
        if (fields[k].n_comp == 1) fprintf(f, ",%s", fields[k].name);
        else
            for (int c = 0; c < fields[k].n_comp; c++) fprintf(f, ",%s_%d", fields[k].name, c);
    }
    fprintf(f, "\n");
    for (int g = 0; g < m->n_points; g++) {
        const double *s = m->stress + 4 * g, *H = m->grad_u + 4 * g;
        double v[2];
        upfem_model_point_flux(m, g, v);
        fprintf(f, "%d,%d,%.10g,%.10g,%.10g,%.10g,%.10g,%.10g,%.10g,%.10g,%.10g,%.6g,%.6g,%.8g,%.6g", g, g / 4,
                m->point_xy[2 * g], m->point_xy[2 * g + 1], s[0], s[3], 0.5 * (s[1] + s[2]), H[0], H[3],
                0.5 * (H[1] + H[2]), upfem_model_point_pressure(m, g), v[0], v[1], m->porosity[g],
                upfem_model_point_permeability(m, g));
        for (int k = 0; k < n_fields; k++)
            for (int c = 0; c < fields[k].n_comp; c++) fprintf(f, ",%.10g", fields[k].values[(size_t)g * fields[k].n_comp + c]);
        fprintf(f, "\n");
    }
    if (fclose(f) != 0) return upfem__fail(err, UPFEM_ERR_IO, "error writing '%s'", path);
    return UPFEM_OK;
}

UPFEM_API upfem_status upfem_write_vtk(const upfem_model *m, const char *path, int n_fields,
                                        const upfem_field *fields, upfem_error *err)
{
    if (!m || !m->u || !path) return upfem__fail(err, UPFEM_ERR_BAD_ARG, "model and path must be set");
    upfem_status st = upfem__check_fields(m, n_fields, fields, err);
    if (st) return st;
    FILE *f = fopen(path, "w");
    if (!f) return upfem__fail(err, UPFEM_ERR_IO, "cannot open '%s' for writing", path);
    const upfem_mesh *mesh = m->mesh;
    int nn = m->n_nodes, ne = mesh->n_elems, npts = nn + ne;
    fprintf(f, "# vtk DataFile Version 3.0\nup_fem Gauss-point quadrants, t = %.10g s\nASCII\nDATASET UNSTRUCTURED_GRID\n", m->time);
    fprintf(f, "POINTS %d double\n", npts);
    for (int i = 0; i < nn; i++) fprintf(f, "%.10g %.10g 0\n", mesh->xy[2 * i], mesh->xy[2 * i + 1]);
    /* element centres, Q8 at (0, 0) */
    double Nc[8], dNc[16];
    upfem__q8(0, 0, Nc, dNc);
    for (int e = 0; e < ne; e++) {
        double x = 0, y = 0;
        for (int a = 0; a < 8; a++) {
            x += Nc[a] * mesh->xy[2 * mesh->conn[8 * e + a]];
            y += Nc[a] * mesh->xy[2 * mesh->conn[8 * e + a] + 1];
        }
        fprintf(f, "%.10g %.10g 0\n", x, y);
    }
    fprintf(f, "CELLS %d %d\n", 4 * ne, 20 * ne);
    for (int e = 0; e < ne; e++) {
        const int *c = mesh->conn + 8 * e;
        for (int q = 0; q < 4; q++)
            fprintf(f, "4 %d %d %d %d\n", c[q], c[4 + q], nn + e, c[4 + (q + 3) % 4]);
    }
    fprintf(f, "CELL_TYPES %d\n", 4 * ne);
    for (int k = 0; k < 4 * ne; k++) fprintf(f, "9\n");
    fprintf(f, "POINT_DATA %d\nVECTORS displacement double\n", npts);
    for (int i = 0; i < nn; i++) fprintf(f, "%.10g %.10g 0\n", m->u[2 * i], m->u[2 * i + 1]);
    for (int e = 0; e < ne; e++) {
        double ux = 0, uy = 0;
        for (int a = 0; a < 8; a++) {
            ux += Nc[a] * m->u[2 * mesh->conn[8 * e + a]];
            uy += Nc[a] * m->u[2 * mesh->conn[8 * e + a] + 1];
        }
        fprintf(f, "%.10g %.10g 0\n", ux, uy);
    }
    if (!m->par.dry) {
        fprintf(f, "SCALARS p double 1\nLOOKUP_TABLE default\n");
        for (int i = 0; i < nn; i++) fprintf(f, "%.10g\n", upfem_model_node_pressure(m, i));
        for (int e = 0; e < ne; e++) {
            double p = 0;
            for (int a = 0; a < 4; a++) p += 0.25 * m->p[mesh->conn[8 * e + a]];
            fprintf(f, "%.10g\n", p);
        }
    }
    fprintf(f, "CELL_DATA %d\n", 4 * ne);
    fprintf(f, "TENSORS stress double\n");
    for (int g = 0; g < m->n_points; g++) {
        const double *s = m->stress + 4 * g;
        fprintf(f, "%.10g %.10g 0\n%.10g %.10g 0\n0 0 0\n", s[0], s[1], s[2], s[3]);
    }
    fprintf(f, "TENSORS strain double\n");
    for (int g = 0; g < m->n_points; g++) {
        const double *H = m->grad_u + 4 * g;
        double e12 = 0.5 * (H[1] + H[2]);
        fprintf(f, "%.10g %.10g 0\n%.10g %.10g 0\n0 0 0\n", H[0], e12, e12, H[3]);
    }
    fprintf(f, "SCALARS porosity double 1\nLOOKUP_TABLE default\n");
    for (int g = 0; g < m->n_points; g++) fprintf(f, "%.10g\n", m->porosity[g]);
    if (!m->par.dry) {
        fprintf(f, "VECTORS darcy_flux double\n");
        for (int g = 0; g < m->n_points; g++) {
            double v[2];
            upfem_model_point_flux(m, g, v);
            fprintf(f, "%.6g %.6g 0\n", v[0], v[1]);
        }
    }
    for (int k = 0; k < n_fields; k++) {
        fprintf(f, "SCALARS %s double %d\nLOOKUP_TABLE default\n", fields[k].name, fields[k].n_comp > 4 ? 4 : fields[k].n_comp);
        for (int g = 0; g < m->n_points; g++) {
            for (int c = 0; c < fields[k].n_comp && c < 4; c++)
                fprintf(f, "%s%.10g", c ? " " : "", fields[k].values[(size_t)g * fields[k].n_comp + c]);
            fprintf(f, "\n");
        }
    }
    if (fclose(f) != 0) return upfem__fail(err, UPFEM_ERR_IO, "error writing '%s'", path);
    return UPFEM_OK;
}

#endif /* UPFEM_NO_STDIO */

/* ---- checkpoint ---- */

#define UPFEM__MAGIC 0x4d465055u /* "UPFM" */
#define UPFEM__STATE_VERSION 1u

static uint64_t upfem__fnv(const unsigned char *p, size_t n)
{
    uint64_t h = 1469598103934665603ull;
    for (size_t i = 0; i < n; i++) { h ^= p[i]; h *= 1099511628211ull; }
    return h;
}

/* header: magic, version, n_nodes, n_points, n_ties, n_loads, dry (7 x uint32), then
   payload doubles, then the FNV-1a checksum of everything before it. */
static size_t upfem__payload_doubles(const upfem_model *m)
{
    size_t nn = (size_t)m->n_nodes, np = (size_t)m->n_points;
    return 2 + 2 * nn + nn + 4 * np * 2 + np + 16 * np + 3 * nn + 2 * (size_t)m->n_ties + (size_t)m->n_loads * 2;
}

static size_t upfem__state_size(const upfem_model *m)
{
    if (!m || !m->u) return 0;
    return 7 * sizeof(uint32_t) + sizeof(double) * upfem__payload_doubles(m) + sizeof(uint64_t) + 3 * (size_t)m->n_nodes;
}

UPFEM_API upfem_status upfem_model_save(const upfem_model *m, void *buf, size_t cap, size_t *size, upfem_error *err)
{
    size_t need = upfem__state_size(m);
    if (!need) return upfem__fail(err, UPFEM_ERR_BAD_ARG, "save: model is not initialised");
    if (!buf) {
        if (!size) return upfem__fail(err, UPFEM_ERR_BAD_ARG, "save: buf and size both NULL");
        *size = need;
        return UPFEM_OK;
    }
    if (cap < need) return upfem__fail(err, UPFEM_ERR_BAD_ARG, "save: buffer of %zu bytes, the state needs %zu", cap, need);
    unsigned char *p = (unsigned char *)buf;
    uint32_t hdr[7] = { UPFEM__MAGIC, UPFEM__STATE_VERSION, (uint32_t)m->n_nodes, (uint32_t)m->n_points,
                        (uint32_t)m->n_ties, (uint32_t)m->n_loads, (uint32_t)m->par.dry };
    memcpy(p, hdr, sizeof hdr);
    p += sizeof hdr;
    size_t nn = (size_t)m->n_nodes, np = (size_t)m->n_points;
#define UPFEM__PUT(src, count) do { memcpy(p, (src), sizeof(double) * (count)); p += sizeof(double) * (count); } while (0)
    double tc[2] = { m->time, (double)m->step_count };
    UPFEM__PUT(tc, 2);
    UPFEM__PUT(m->u, 2 * nn);
    UPFEM__PUT(m->p, nn);
    UPFEM__PUT(m->stress, 4 * np);
    UPFEM__PUT(m->grad_u, 4 * np);
    UPFEM__PUT(m->porosity, np);
    UPFEM__PUT(m->tangent, 16 * np);
    UPFEM__PUT(m->target, 3 * nn);
    for (int t = 0; t < m->n_ties; t++) {
        double v[2] = { m->ties[t].target, m->ties[t].force_committed };
        UPFEM__PUT(v, 2);
    }
    for (int l = 0; l < m->n_loads; l++) {
        double v[2] = { m->loads[l].target, m->loads[l].committed };
        UPFEM__PUT(v, 2);
    }
#undef UPFEM__PUT
    memcpy(p, m->fixed, 3 * nn);
    p += 3 * nn;
    uint64_t h = upfem__fnv((const unsigned char *)buf, (size_t)(p - (unsigned char *)buf));
    memcpy(p, &h, sizeof h);
    if (size) *size = need;
    return UPFEM_OK;
}

UPFEM_API upfem_status upfem_model_restore(upfem_model *m, const void *buf, size_t size, upfem_error *err)
{
    size_t need = upfem__state_size(m);
    if (!need || !buf) return upfem__fail(err, UPFEM_ERR_BAD_ARG, "restore: model not initialised or buffer NULL");
    if (size < 7 * sizeof(uint32_t)) return upfem__fail(err, UPFEM_ERR_BAD_FILE, "state of %zu bytes is too short", size);
    const unsigned char *p = (const unsigned char *)buf;
    uint32_t hdr[7];
    memcpy(hdr, p, sizeof hdr);
    if (hdr[0] != UPFEM__MAGIC) return upfem__fail(err, UPFEM_ERR_BAD_FILE, "not an up_fem state (magic 0x%08x)", hdr[0]);
    if (hdr[1] != UPFEM__STATE_VERSION)
        return upfem__fail(err, UPFEM_ERR_BAD_FILE, "up_fem state version %u, this code reads %u", hdr[1], UPFEM__STATE_VERSION);
    if (hdr[2] != (uint32_t)m->n_nodes || hdr[3] != (uint32_t)m->n_points || hdr[4] != (uint32_t)m->n_ties ||
        hdr[5] != (uint32_t)m->n_loads || hdr[6] != (uint32_t)m->par.dry)
        return upfem__fail(err, UPFEM_ERR_BAD_FILE,
                           "state is of another model (%u nodes, %u points, %u ties, %u loads, dry %u)", hdr[2], hdr[3],
                           hdr[4], hdr[5], hdr[6]);
    if (size != need) return upfem__fail(err, UPFEM_ERR_BAD_FILE, "state of %zu bytes, expected %zu", size, need);
    uint64_t h, want = upfem__fnv(p, need - sizeof h);
    memcpy(&h, p + need - sizeof h, sizeof h);
    if (h != want) return upfem__fail(err, UPFEM_ERR_BAD_FILE, "state checksum mismatch (damaged)");
    p += sizeof hdr;
    size_t nn = (size_t)m->n_nodes, np = (size_t)m->n_points;
#define UPFEM__GET(dst, count) do { memcpy((dst), p, sizeof(double) * (count)); p += sizeof(double) * (count); } while (0)
    double tc[2];
    UPFEM__GET(tc, 2);
    m->time = tc[0];
    m->step_count = (int)tc[1];
    UPFEM__GET(m->u, 2 * nn);
    UPFEM__GET(m->p, nn);
    UPFEM__GET(m->stress, 4 * np);
    UPFEM__GET(m->grad_u, 4 * np);
    UPFEM__GET(m->porosity, np);
    UPFEM__GET(m->tangent, 16 * np);
    UPFEM__GET(m->target, 3 * nn);
    for (int t = 0; t < m->n_ties; t++) {
        double v[2];
        UPFEM__GET(v, 2);
        m->ties[t].target = v[0];
        m->ties[t].force_committed = v[1];
    }
    for (int l = 0; l < m->n_loads; l++) {
        double v[2];
        UPFEM__GET(v, 2);
        m->loads[l].target = v[0];
        m->loads[l].committed = v[1];
    }
#undef UPFEM__GET
    memcpy(m->fixed, p, 3 * nn);
    m->numbering_dirty = true;
    m->restored = m->step_count > 0;
    upfem__reactions(m);
    return UPFEM_OK;
}

/* ---- closed-form solutions ---- */

UPFEM_API double upfem_terzaghi_pressure(double z, double t, double H, double cv, double p0, int n_terms)
{
    if (t <= 0) return z > 0 ? p0 : 0;
    double s = 0;
    for (int k = 0; k < n_terms; k++) {
        double m = (2 * k + 1) * UPFEM__PI / 2;
        s += 2.0 / m * sin(m * z / H) * exp(-m * m * cv * t / (H * H));
    }
    return p0 * s;
}

UPFEM_API double upfem_mandel_pressure(double x, double t, double a, double F, double nu, double nu_u, double B,
                                        double c, int n_terms)
{
    /* roots of tan r = k r, k = (1 - nu)/(nu_u - nu) > 1: one in each ((i-1) pi, (i-1/2) pi),
       where f(r) = sin r - k r cos r changes sign */
    double k = (1 - nu) / (nu_u - nu);
    double sum = 0;
    for (int i = 1; i <= n_terms; i++) {
        double lo = (i - 1) * UPFEM__PI + 1e-12, hi = (i - 0.5) * UPFEM__PI - 1e-12;
        double flo = sin(lo) - k * lo * cos(lo);
        for (int it = 0; it < 200; it++) {
            double mid = 0.5 * (lo + hi), fm = sin(mid) - k * mid * cos(mid);
            if ((fm > 0) == (flo > 0)) { lo = mid; flo = fm; } else hi = mid;
        }
        double r = 0.5 * (lo + hi);
        sum += sin(r) / (r - sin(r) * cos(r)) * (cos(r * x / a) - cos(r)) * exp(-r * r * c * t / (a * a));
    }
    return 2.0 * F * B * (1 + nu_u) / (3.0 * a) * sum;
}

/* ---- verification problems ---- */

UPFEM_API void upfem_terzaghi_default(upfem_poro_case *c)
{
    memset(c, 0, sizeof *c);
    c->young = 1e7;
    c->poisson = 0.25;
    c->permeability = 1e-10;
    c->fluid_viscosity = 1e-3;
    c->fluid_bulk_modulus = 2.2e9;
    c->porosity = 0.3;
    c->width = 0.1;
    c->height = 1.0;
    c->nx = 1;
    c->ny = 40;
    c->load = 1e5;
    c->drained = true;
    c->solver = UPFEM_SOLVER_BANDED;
}

UPFEM_API void upfem_mandel_default(upfem_poro_case *c)
{
    memset(c, 0, sizeof *c);
    c->young = 1e8;
    c->poisson = 0.2;
    c->permeability = 1e-12;
    c->fluid_viscosity = 1e-3;
    c->fluid_bulk_modulus = 2e9;
    c->porosity = 0.3;
    c->width = 1.0;
    c->height = 1.0;
    c->nx = 10;
    c->ny = 4;
    c->load = 1e6;
    c->solver = UPFEM_SOLVER_BANDED;
}

UPFEM_API void upfem_poro_problem_free(upfem_poro_problem *pb)
{
    if (!pb) return;
    upfem_model_free(&pb->model);
    upfem_elastic_free(&pb->elastic);
    upfem_mesh_free(&pb->mesh);
}

static upfem_status upfem__poro_common(upfem_poro_problem *pb, const upfem_poro_case *c, upfem_error *err)
{
    memset(pb, 0, sizeof *pb);
    if (!c) return upfem__fail(err, UPFEM_ERR_BAD_ARG, "case is NULL");
    if (!isfinite(c->load)) return upfem__fail(err, UPFEM_ERR_BAD_ARG, "load = %g: must be finite", c->load);
    pb->spec = *c;
    upfem_status st = upfem_mesh_rectangle(&pb->mesh, c->width, c->height, c->nx, c->ny, err);
    if (st) return st;
    upfem_params par;
    upfem_params_default(&par);
    par.permeability = c->permeability;
    par.fluid_viscosity = c->fluid_viscosity;
    par.fluid_bulk_modulus = c->fluid_bulk_modulus;
    par.solver = c->solver;
    st = upfem_elastic_init(&pb->elastic, 4 * pb->mesh.n_elems, c->young, c->poisson, c->porosity, NULL, err);
    if (!st) st = upfem_model_init(&pb->model, &pb->mesh, &par, upfem_elastic_material(&pb->elastic), err);
    if (st) {
        upfem_poro_problem_free(pb);
        return st;
    }
    double tol = 1e-9 * (c->width < c->height ? c->width : c->height);
    for (int i = 0; i < pb->mesh.n_nodes; i++)
        if (fabs(pb->mesh.xy[2 * i]) < tol && fabs(pb->mesh.xy[2 * i + 1]) < tol) pb->centre_node = i;
    return UPFEM_OK;
}

UPFEM_API upfem_status upfem_terzaghi_init(upfem_poro_problem *pb, const upfem_poro_case *c, upfem_error *err)
{
    upfem_status st = upfem__poro_common(pb, c, err);
    if (st) return st;
    upfem_model *m = &pb->model;
    double W = c->width, H = c->height, tol = 1e-9 * (W < H ? W : H);
    for (int i = 0; i < pb->mesh.n_nodes && !st; i++) {
        double x = pb->mesh.xy[2 * i], y = pb->mesh.xy[2 * i + 1];
        if (fabs(x) < tol || fabs(x - W) < tol) st = upfem_model_fix(m, i, 0, 0.0, err);
        if (!st && fabs(y) < tol) st = upfem_model_fix(m, i, 1, 0.0, err);
        if (!st && c->drained && fabs(y - H) < tol && m->has_dof[3 * i + 2]) st = upfem_model_fix(m, i, 2, 0.0, err);
    }
    int n = upfem_mesh_edges_where(&pb->mesh, 1, H, tol, NULL, 0);
    int *edges = (int *)upfem__calloc((size_t)n + 1, sizeof(int));
    if (!st && !edges) st = upfem__fail(err, UPFEM_ERR_NO_MEMORY, "Terzaghi top edges");
    if (!st) {
        upfem_mesh_edges_where(&pb->mesh, 1, H, tol, edges, n);
        st = upfem_model_add_pressure(m, n, edges, c->load, &pb->load_id, err);
    }
    UPFEM_FREE(edges);
    if (st) {
        upfem_poro_problem_free(pb);
        return st;
    }
    double M = c->young * (1 - c->poisson) / ((1 + c->poisson) * (1 - 2 * c->poisson));
    double S = isinf(c->fluid_bulk_modulus) ? 0 : c->porosity / c->fluid_bulk_modulus;
    pb->p0 = c->load / (1 + S * M);
    pb->cv = c->permeability / c->fluid_viscosity / (S + 1 / M);
    return UPFEM_OK;
}

UPFEM_API upfem_status upfem_mandel_init(upfem_poro_problem *pb, const upfem_poro_case *c, upfem_error *err)
{
    upfem_status st = upfem__poro_common(pb, c, err);
    if (st) return st;
    upfem_model *m = &pb->model;
    double a = c->width, b = c->height, tol = 1e-9 * (a < b ? a : b);
    for (int i = 0; i < pb->mesh.n_nodes && !st; i++) {
        double x = pb->mesh.xy[2 * i], y = pb->mesh.xy[2 * i + 1];
        if (fabs(x) < tol) st = upfem_model_fix(m, i, 0, 0.0, err);
        if (!st && fabs(y) < tol) st = upfem_model_fix(m, i, 1, 0.0, err);
        if (!st && fabs(x - a) < tol && m->has_dof[3 * i + 2]) st = upfem_model_fix(m, i, 2, 0.0, err);
    }
    int n = upfem_mesh_nodes_where(&pb->mesh, 1, b, tol, NULL, 0);
    int *top = (int *)upfem__calloc((size_t)n + 1, sizeof(int));
    if (!st && !top) st = upfem__fail(err, UPFEM_ERR_NO_MEMORY, "Mandel top nodes");
    if (!st) {
        upfem_mesh_nodes_where(&pb->mesh, 1, b, tol, top, n);
        st = upfem_model_add_tie(m, n, top, 1, &pb->tie, err);
    }
    if (!st) st = upfem_model_set_tie_force(m, pb->tie, -c->load, err);
    UPFEM_FREE(top);
    if (st) {
        upfem_poro_problem_free(pb);
        return st;
    }
    double E = c->young, nu = c->poisson;
    double G = E / (2 * (1 + nu)), K = E / (3 * (1 - 2 * nu));
    double M = isinf(c->fluid_bulk_modulus) ? INFINITY : c->fluid_bulk_modulus / c->porosity;
    double kappa = c->permeability / c->fluid_viscosity;
    if (isinf(M)) {
        pb->skempton_b = 1;
        pb->nu_undrained = 0.5;
        pb->cv = kappa * (K + 4 * G / 3);
    } else {
        double Ku = K + M;
        pb->skempton_b = M / Ku;
        pb->nu_undrained = (3 * Ku - 2 * G) / (2 * (3 * Ku + G));
        pb->cv = kappa * M * (K + 4 * G / 3) / (Ku + 4 * G / 3);
    }
    pb->p0 = c->load * pb->skempton_b * (1 + pb->nu_undrained) / (3 * a);
    return UPFEM_OK;
}

#endif /* UPFEM_IMPLEMENTATION_DONE */
#endif /* UPFEM_IMPLEMENTATION */

/* MIT License. Copyright (c) 2026 the femdem authors.
   Permission is hereby granted, free of charge, to any person obtaining a copy of this
   software and associated documentation files, to deal in the software without
   restriction, including without limitation the rights to use, copy, modify, merge,
   publish, distribute, sublicense, and/or sell copies, subject to the condition that this
   notice is included in all copies or substantial portions of the software. THE SOFTWARE
   IS PROVIDED "AS IS", WITHOUT WARRANTY OF ANY KIND. */
