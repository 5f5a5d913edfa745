/* rve.h - bonded periodic 2D DEM cell of high-porosity sandstone, v0.3.0. MIT license (end of file).

   A periodic cell of bonded discs (the micro scale of a hierarchical FEMxDEM model,
   paper Section 2.2, Tables 1-2) that a caller deforms through its displacement
   gradient and reads back as stress, tangent, porosity and damage measures. One cell
   sits at every Gauss point of femdem.h; it is small (the default 744-disc cell holds
   about 320 kB of memory and saves to a 170 kB image), serial, copyable and deterministic.

   Usage
     In exactly one C file:   #define RVE_IMPLEMENTATION
                              #include "rve.h"
     Everywhere else include "rve.h" without the define. Link with -lm.
     Build with -std=c11 -ffp-contract=off and never -ffast-math: gcc's and clang's
     default gnu modes may fuse multiply-adds, which changes the last bits of every
     result and breaks the bitwise reproducibility promised below.

   Conventions
     SI units (m, kg, s, Pa, N, N/m); angles in radians. 2D, x-y plane; indices 0-based.
     2x2 tensors are row-major: a[0]=a11, a[1]=a12, a[2]=a21, a[3]=a22.
     Stress is TENSION-POSITIVE (continuum mechanics), and so are strain and H. The
     Love-Weber stress is
        sigma_ab = -(1/V) sum_contacts f_a l_b,   then symmetrised,
     with l the branch vector from disc i to disc j (periodic image included), f the
     force that i exerts on j, and V = A t the cell area times the out-of-plane
     thickness t. A compressive contact therefore contributes negative sigma.
     Displacement gradient H_ij = d u_i / d X_j relative to the cell's reference
     configuration (the cell matrix h_ref when the cell was prepared, imported or
     re-referenced): h = (I + H) h_ref, F = I + H. An increment dH is applied linearly
     in H over the chosen number of DEM steps; in each step every disc follows the
     homogeneous map h_new h_old^-1 (its spin turns the discs too) plus its own
     fluctuation velocity. The tangent is
        D[4*(2i+j) + (2k+l)] = d sigma_ij / d H_kl   (16 doubles, sigma symmetrised).
     Thickness t: discs are cylinders of length t. Mass m = rho pi r^2 t, rotational
     inertia m r^2 / 2, and the stress divides the summed contact moments by A t. The
     contact law (Table 1) is per contact and does not involve t, so stresses scale as
     1/t: E t and UCS t (N/m) are properties of the packing, and t is the one knob that
     sets E. The per-step dynamics do not depend on t either (m and dt^2 both scale
     with t), so a run at strain per step s gives sigma t independent of t.

   Contact law (paper Table 1)
     k_n = E_c 2 r1 r2 / (r1 + r2), k_t = nu_c k_n. Normal force from the overlap,
     F_n = k_n (r1 + r2 - d) (compression positive in rve_pair). Incremental shear
     force F_t kept as a scalar along t = perp(n), so it turns with the contact frame;
     its increment is t . (relative displacement of the contact points) with lever arms
     to the middle of the overlap, so a rigid rotation shears nothing.
     Bond (until broken): tension allowed; breaks when -F_n > c min(r)^2 or
     |F_t| > c min(r)^2 + F_n tan(phi). Broken or never-bonded contacts are Coulomb,
     |F_t| <= F_n tan(phi), no tension, removed when the discs part. Contacts appear
     when discs touch (never bonded then). No rolling resistance.

   Dynamics
     Leapfrog (explicit, half-step velocities) of the fluctuation velocities with local
     non-viscous damping (each force component scaled by 1 - damping sign(f v));
     dt = dt_safety sqrt(m_min / k_n,max), k_n,max = E_c r_max (the stiffest possible
     contact), fixed for the cell's life. Default dt_safety 0.3: stable for the
     six-neighbour lattice and the packings (energy test: no drift over 1e4 steps).
     density_scaling multiplies every mass and inertia; with a fixed strain per step
     it changes nothing (see Thickness), it only stretches simulated time.
     Neighbours: a Verlet list (r_i + r_j + skin) built with a cell list in reduced
     coordinates, rebuilt when fluctuation travel or the cell's own strain since the
     last build could close the skin. Pairs are kept sorted by (i, j) and forces are
     summed in that order, so every run is reproducible to the bit (gcc and clang, -O2
     and -O3 -march=native give the same bytes).
     Vectors: the loops over discs, and over the pairs in chunks of 64, run as vector
     loops whose lanes do the same operations in the same order (the contact law's
     branches become selects; the sums into the discs and the stress follow in pair
     order, scalar), so the vector width changes no bit. On x86-64 with gcc or clang the
     step and the tangent are compiled for the baseline (SSE2), AVX2 and AVX-512 and use
     the widest the processor has (AVX-512 only when this file is compiled without
     contraction, which is checked at run time); rve_cell.simd caps the choice. AVX2 and
     AVX-512, whose gathers are slow, read each disc's x, y, vx, vy, om, r from one cache
     line of the cell's work array (written by the step's positions loop) and add a
     pair's force, torques and stress terms as quads: the same operations in the same
     order, so the same bits.
     Blow-up: a non-finite stress or velocity, an overlap above overlap_limit (r1 + r2),
     or an inverted cell returns RVE_ERR_DIVERGED with the step and the quantity.

   Packing (rve_cell_prepare, deterministic from params.seed)
     n_particles discs with radii uniform in [radius_min, radius_max] and n_large discs
     of large_factor times the mean radius, placed at random in a square periodic gas;
     frictionless (packing_friction) compaction by the stress servo to packing_pressure
     until the unbalanced force is below 0.05; bonds on every contact; removal of the
     large discs and of the rattlers (no contact); isotropic confinement to
     params.confinement (0 included: the skeleton at zero stress, within 0.5 % of the
     compaction's stress level; RVE_CONFINEMENT_NONE skips this stage); reference state set. The geometry up to the removal is built at
     a fixed 10 mm thickness so that a seed gives the same packing whatever t is.
     Default (seed 6, 800 + 16 discs; the large ones are 2 % of the standard ones at any
     size): 744 discs, porosity 0.326 at 40 MPa, coordination 3.71, about 2.5 s. With
     t = 6.71 mm its unconfined compression gives E = 11.0 GPa (Table 2: 11.0) and
     UCS = 39.9 MPa (Table 2: 24.9). UCS is a prediction, not tuned:
     a bond fails at a contact strain near c / (2 E_c) = 3.6e-3, which fixes
     UCS / E near 3.6e-3 whatever t is; the paper's 2.3e-3 must come from a detail it
     does not state. Seeds scatter: E t over seeds 1-14 spans about 4.4e7-9.5e7 N/m,
     and some seeds collapse under 40-50 MPa isotropic stress. In a scan of seeds 1-14,
     seed 6 is the one with porosity within 0.001 of 0.326, 749 +- 10 discs and no bond
     broken when held at 50 MPa isotropic (the paper's cell stands 40 MPa, Fig. 2b).
     The packing is chaotic: any change of the arithmetic gives another packing.

   Tangent
     rve_cell_tangent is the affine contact tangent: the exact derivative of the Love-
     Weber stress when all discs follow an affine motion (with its spin) and every
     contact responds with its springs k_n, k_t (bonded, frictional and sliding alike,
     tangential direction perp(n)), including the geometric terms of the present forces
     (turning frame, stretched branch vector, changed volume). It matches a finite
     difference of the stress to 1e-8 when no contact slides. It is stiffer than the
     relaxed response of the cell: about 2.5x for the default cell's Young's modulus.
     rve_cell_tangent_relaxed is the tangent of the cell in quasi-static equilibrium: the
     discs' fluctuations (displacements and rotations) condensed out of the contact
     springs, sliding contacts without k_t, rattlers and floating clusters removed. It
     matches the finite difference of a settled cell (rve_cell_settle) to about 0.03 %
     and costs about 11 ms (some 900 DEM steps) for the default cell. The same solve
     gives the discs' fluctuation per unit strain (rve_cell_tangent_relaxed_modes);
     rve_cell_deform_predicted carries it along an increment, so that an elastic cell
     reaches rest in a fraction of the settling steps.

   Errors
     Every call that can fail returns rve_status (RVE_OK = 0) and fills the optional
     last argument rve_error *err with the code and a message naming the bad value.
     Results are written only on success. Argument and file errors leave the cell and
     the caller's buffers untouched. RVE_ERR_DIVERGED raised while stepping leaves the
     cell at the failing step: restore it from a saved image.

   Memory
     rve_cell is a plain struct the caller owns. rve_cell_prepare / _init_discs /
     _import / _copy / _restore allocate its arrays (RVE_MALLOC) once; stepping
     allocates nothing, except that the pair list grows between two steps when a
     neighbour-list rebuild needs more room (high-water mark in rve_info). rve_cell_free
     releases everything and is harmless on a zeroed struct. Zero the struct
     (rve_cell c = {0};) before its first use, and copy cells with rve_cell_copy (a
     struct assignment would share the arrays). About 320 kB per default (744-disc) cell.
     Pointer arguments are borrowed for the call (arrays are copied into the cell); the
     log callback and its user pointer are kept by the cell but are not part of images.
     Save/restore images (Newton rollback, checkpoints, files) go into caller memory:
     rve_cell_save with a NULL buffer reports the size, then writes into a buffer of that
     size. They carry a magic word, version, sizes and a checksum; anything else is
     RVE_ERR_BAD_FILE.

   Threads
     No global state. One cell is used by one thread at a time; different cells may be
     stepped concurrently and give the same bytes as a serial run.

   Options (define before including)
     RVE_STATIC          make every function static (define wherever rve.h is included)
     RVE_NO_STDIO        leave out the file functions (import, save_file, load_file): no
                         FILE anywhere
     RVE_MALLOC(size) / RVE_FREE(ptr)   allocator, define both or neither (default
                         malloc/free; implementation file only)
     RVE_ASSERT(x)       internal invariant check (default assert; off under NDEBUG)

   Example (femdem's use: a committed and a trial cell per Gauss point)
     rve_params p; rve_params_default(&p);
     rve_cell committed = {0}, trial = {0}; rve_error e;
     if (rve_cell_prepare(&committed, &p, &e)) { fprintf(stderr, "%s\n", e.message); return 1; }
     double dH[4] = {0, 0, 0, -1e-4};                  // 0.01 % axial compression
     rve_cell_copy(&trial, &committed, &e);             // Newton trial (a memcpy once sized)
     if (rve_cell_deform(&trial, dH, rve_steps_for_increment(dH), &e)) { ... }
     double sig[4], D[16]; rve_cell_stress(&trial, sig); rve_cell_tangent(&trial, D);
     rve_cell_copy(&committed, &trial, &e);             // converged: commit
     // checkpoints: rve_cell_save(cell, NULL, 0, &n, &e) for the size n, then into n bytes
     rve_cell_free(&trial); rve_cell_free(&committed);
*/
#ifndef RVE_H_INCLUDED
#define RVE_H_INCLUDED

#define RVE_VERSION_MAJOR 0
#define RVE_VERSION_MINOR 3
#define RVE_VERSION_PATCH 0
#define RVE_VERSION_STRING "0.3.0"

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#ifdef RVE_STATIC
#if defined(__GNUC__) || defined(__clang__)
#define RVE_API static __attribute__((unused)) /* a user calls only some of them */
#else
#define RVE_API static
#endif
#else
#define RVE_API extern
#endif

#ifdef __cplusplus
extern "C" {
#endif

/* Status codes: one list, giving both the enum and rve_status_name(). */
#define RVE_STATUS_LIST(X)                                                        \
    X(RVE_OK, "ok")                                                               \
    X(RVE_ERR_BAD_ARG, "bad argument")                                            \
    X(RVE_ERR_NO_MEMORY, "out of memory")                                         \
    X(RVE_ERR_IO, "file input/output failed")                                     \
    X(RVE_ERR_BAD_FILE, "not a valid rve file or image")                          \
    X(RVE_ERR_DIVERGED, "cell blew up (non-finite value or excessive overlap)")   \
    X(RVE_ERR_NOT_CONVERGED, "equilibrium not reached within the step budget")    \
    X(RVE_ERR_SINGULAR, "contact stiffness matrix not factorisable")

typedef enum rve_status {
#define RVE__ENUM(name, text) name,
    RVE_STATUS_LIST(RVE__ENUM)
#undef RVE__ENUM
    RVE_STATUS_COUNT
} rve_status;

/* Code and a short message naming the bad value; filled on error when not NULL. */
typedef struct rve_error {
    rve_status code;
    char message[512];
} rve_error;

/* Optional progress output of long calls (preparation); default NULL = silence. */
typedef void (*rve_log_fn)(void *user, const char *message);

/* rve_params.confinement: no confinement stage (the skeleton keeps the stress it was bonded at). */
#define RVE_CONFINEMENT_NONE (-1.0)

/* Micro parameters (Table 1), cell control and the packing recipe.
   rve_params_default() fills the paper's values and the recipe's defaults. */
typedef struct rve_params {
    /* contact law, Table 1 */
    double radius_min;        /* m, smallest disc radius (0.2e-3), > 0 */
    double radius_max;        /* m, largest disc radius (0.3e-3), >= radius_min */
    double density;           /* kg/m^3, grain density rho (2650), > 0 */
    double friction;          /* rad, interparticle friction angle phi (35 deg), [0, pi/2) */
    double contact_modulus;   /* Pa, E_c (950e9): k_n = E_c 2 r1 r2 / (r1 + r2), > 0 */
    double stiffness_ratio;   /* nu_c = k_t / k_n (1.0), >= 0 */
    double cohesion;          /* Pa, c (6.8e9): bond limits c min(r)^2, >= 0 (0 = no bonds) */
    double cohesion_factor;   /* multiplies c for a weak cell (1; paper's weak points 0.8), >= 0 */
    double thickness;         /* m, out-of-plane length t of the discs (6.71e-3: gives the default
                                 cell E = 11.0 GPa of Table 2; see Conventions), > 0 */
    /* dynamics */
    double damping;           /* local non-viscous damping coefficient, [0, 1) (0.2; 0 = none) */
    double dt_safety;         /* dt = dt_safety sqrt(m_min / k_n,max), (0, 1] (0.3) */
    double density_scaling;   /* factor >= 1 on all masses and inertias (1 = real inertia) */
    double skin;              /* m, neighbour-list skin (0 = 0.1 radius_max), >= 0 */
    double overlap_limit;     /* overlap / (r1 + r2) above which the cell counts as blown up (0.1) */
    /* packing recipe (rve_cell_prepare) */
    uint64_t seed;            /* random seed: same seed, same bytes (6: porosity 0.326, 744 discs) */
    int n_particles;          /* standard discs inserted before rattler removal, >= 2 (800: about
                                 750 remain) */
    int n_large;              /* pre-inserted large discs, removed after bonding, >= 0; -1 (default)
                                 = n_particles / 50 rounded (16 of 800), so that the holes they
                                 leave keep their share when the cell is made smaller, and none
                                 where they would leave a cell narrower than twice their contact
                                 range (fewer than about 37 standard discs) */
    double large_factor;      /* large radius / mean standard radius, >= 1 (3) */
    double packing_friction;  /* rad, friction while compacting (0: frictionless; with 35 deg the
                                 bonded network comes out nearly floppy) */
    double packing_pressure;  /* Pa, isotropic pressure of the compaction (1e6, at the fixed 10 mm
                                 packing thickness), > 0 */
    double confinement;       /* Pa, final isotropic pressure, compression positive (40e6, Fig. 2b),
                                 >= 0 (0: the bonded skeleton brought to zero stress), or
                                 RVE_CONFINEMENT_NONE (-1): left as bonded after the compaction */
    double gas_porosity;      /* porosity of the random initial gas, (0.45, 0.95) (0.6) */
    int max_steps;            /* step budget of each preparation stage, > 0 (400000) */
    rve_log_fn log;           /* progress messages, may be NULL (borrowed) */
    void *log_user;           /* passed to log (borrowed) */
} rve_params;

/* One neighbour pair; a contact when state != 0. The record of a pair in a saved image
   (the cell keeps its pairs as rve_pair_list). */
typedef struct rve_pair {
    int i, j;                 /* disc indices, i < j */
    int kx, ky;               /* periodic image of j: x_j + h (kx, ky), each -1, 0 or 1 (minimum image) */
    int state;                /* 0 = apart, 1 = frictional contact, 2 = intact bond */
    double kn, kt;            /* N/m, contact stiffnesses */
    double fmax;              /* N, bond strength c min(r)^2 (tension and shear adhesion) */
    double fs;                /* N, shear force on j along t = perp(n) */
    double fn;                /* N, normal force, compression positive */
} rve_pair;

/* Vector instruction sets of the step (rve_cell.simd): x86-64 builds with gcc or clang
   have the three levels, others the baseline only. */
enum { RVE_SIMD_ANY = 0, RVE_SIMD_BASELINE = 1, RVE_SIMD_AVX2 = 2, RVE_SIMD_AVX512 = 3 };

/* Everything scalar that defines the state; no pointers, copied verbatim into images. */
typedef struct rve_core {
    rve_params params;        /* log and log_user are not part of an image */
    int n;                    /* discs */
    int n_pairs;              /* entries of pair[] in use */
    int pair_high;            /* high-water mark of n_pairs */
    int n_initial_contacts;   /* contacts at the reference state (N^l denominator) */
    int n_broken;             /* bonds broken since the reference state */
    int n_rebuilds;           /* neighbour-list rebuilds so far */
    double h[4];              /* m, cell matrix, columns are the cell vectors */
    double h_ref[4];          /* m, cell matrix of the reference configuration */
    double H[4];              /* displacement gradient, h = (I + H) h_ref */
    double h_nb[4];           /* m, cell matrix at the last neighbour rebuild */
    double disp_bound;        /* m, bound on disc fluctuation travel since the rebuild */
    double vmax;              /* m/s, largest fluctuation speed of the last step */
    double dt;                /* s, time step */
    double tanphi;            /* friction coefficient in force */
    double sigma_raw[4];      /* Pa, unsymmetrised Love-Weber stress of the last step */
    double solid_area;        /* m^2, sum of pi r^2 */
    double rmax;              /* m, largest radius present */
    double max_overlap;       /* m, largest overlap beyond overlap_limit (r1 + r2) of the last step; <= 0 when none */
    double kn_max;            /* N/m, stiffest possible contact (time step) */
    double time;              /* s, simulated time since the reference state */
    long long steps;          /* DEM steps since the reference state */
    uint64_t rng[4];          /* generator state (xoshiro256**) */
} rve_core;

/* The neighbour pairs, one array per field of rve_pair (entry k of every array is pair
   k), sorted by (i, j): the contact loop reads each field as a contiguous vector.
   Read-only for the caller. */
typedef struct rve_pair_list {
    int *i, *j;               /* disc indices, i < j */
    int *kx, *ky;             /* periodic image of j: x_j + h (kx, ky), each -1, 0 or 1 */
    int *state;               /* 0 = apart, 1 = frictional contact, 2 = intact bond */
    double *kn, *kt;          /* N/m, contact stiffnesses */
    double *fmax;             /* N, bond strength c min(r)^2 */
    double *fs;               /* N, shear force on j along t = perp(n) */
    double *fn;               /* N, normal force, compression positive */
    int cap;                  /* entries allocated */
    void *block;              /* owner of the arrays */
} rve_pair_list;

typedef struct rve_cell {
    rve_core s;
    /* disc arrays, n each: hot */
    double *x, *y, *th;       /* m, m, rad: position (may leave the cell until a rebuild), rotation */
    double *vx, *vy, *om;     /* m/s, rad/s: fluctuation velocity (total = L x + v) */
    double *fx, *fy, *tq;     /* N, N m: contact resultants of the last step */
    /* cold */
    double *r, *minv, *iinv;  /* m, 1/kg, 1/(kg m^2) */
    rve_pair_list pair;       /* s.n_pairs used, pair.cap allocated, sorted by (i, j) */
    double *work;             /* step scratch, 12 n on a 64-byte line: disc i's x, y, vx, vy,
                                 om, r at 8 i, then its contact resultants at 8 n + 4 i */
    int records_fresh;        /* the records in work were written by the step's positions
                                 loop just before its forces (AVX2, AVX-512); reset by every
                                 forces */
    int resultants_in_work;   /* the last forces (AVX2, AVX-512) left the resultants in work
                                 only: the velocities that follow (or rve__refresh) copy them
                                 out */
    rve_pair_list pair_tmp;   /* rebuild scratch, pair.cap */
    int *bin_head, *bin_next, *bin_of; /* cell-list scratch */
    int bin_cap;
    double *block;            /* owner of the disc arrays */
    int simd;                 /* widest vector instructions the step and the tangent may use:
                                 RVE_SIMD_ANY (0: the widest the processor has), _BASELINE or
                                 _AVX2 (or _AVX512, the same as _ANY); all give the same bits
                                 (tests and benches compare them);
                                 kept by copy and restore, not part of images */
    rve_log_fn log;
    void *log_user;
} rve_cell;

/* Mixed control for element tests: each H component is either strain-controlled
   (its increment dH over the call) or servo-controlled to hold a stress component.
   Component a (0..3) of H drives stress component a; 1 and 2 (shear) act together on
   the symmetric part and hold sigma12. */
typedef struct rve_control {
    double dH[4];             /* increment of H over the call for strain-controlled components */
    bool servo[4];            /* servo-controlled component */
    double stress[4];         /* Pa, tension positive: target for servo components */
    double max_rate;          /* largest |dH| per step of a servo component (0 = 1e-5) */
    double gain;              /* fraction of the stress error corrected per step (0 = 0.2) */
} rve_control;

/* Summary of the cell for the caller (all SI, tension-positive stress). */
typedef struct rve_info {
    double stress[4];         /* Pa, symmetrised Love-Weber stress */
    double F[4];              /* deformation gradient I + H */
    double porosity;          /* areal porosity 1 - sum(pi r^2) / A */
    double coordination;      /* 2 contacts / discs */
    double mean_rotation;     /* rad, mean disc rotation since the reference state (the
                                 continuum spin of the imposed H included) */
    double mean_abs_rotation; /* rad, mean |rotation| */
    double unbalanced;        /* mean |resultant on a disc| / mean |contact force| */
    double kinetic_energy;    /* J, fluctuation kinetic energy (translation + rotation) */
    double dt;                /* s, time step */
    double max_overlap;       /* largest overlap / (r1 + r2) */
    double area;              /* m^2, cell area */
    int n_discs, n_contacts, n_bonds, n_broken, n_initial_contacts;
    int n_pairs, pair_high, n_rebuilds;
    long long steps;
} rve_info;

/* Segment of the force network, for plotting (positions of both centres; j's
   unwrapped image). */
typedef struct rve_chain {
    double x0, y0, x1, y1;    /* m */
    double fn;                /* N, normal force, tension positive */
    bool bonded;              /* intact bond */
} rve_chain;

/* ---- helpers ---------------------------------------------------------------------- */
RVE_API const char *rve_status_name(rve_status code);
/* Paper's Table 1 and the recipe's defaults (see the field comments). */
RVE_API void rve_params_default(rve_params *p);
/* Validate every field; RVE_ERR_BAD_ARG names the first bad one. */
RVE_API rve_status rve_params_check(const rve_params *p, rve_error *err);
/* DEM steps for one increment: max(2, round(max|dH_ij| / 1e-5)). */
RVE_API int rve_steps_for_increment(const double dH[4]);

/* ---- create / destroy -------------------------------------------------------------- */
/* Prepare the paper's packing from p (seed deterministic): random gas, frictionless
   compaction at p->packing_pressure with the large discs, bonds on all contacts,
   removal of the large discs and of rattlers (0 contacts), isotropic confinement at
   p->confinement, then the reference state is set (H = 0, broken = 0). */
RVE_API rve_status rve_cell_prepare(rve_cell *cell, const rve_params *p, rve_error *err);
/* Cell from given discs: cell matrix h (columns = cell vectors), n discs (x, y, r
   copied), and n_contacts listed pairs (ci, cj, bonded; may be NULL when 0) that
   start as contacts, bonded where bonded[k] != 0. Other touching pairs become
   frictional contacts. The current configuration becomes the reference. */
RVE_API rve_status rve_cell_init_discs(rve_cell *cell, const rve_params *p, const double h[4],
                                       int n, const double *x, const double *y,
                                       const double *r, int n_contacts, const int *ci,
                                       const int *cj, const int *bonded, rve_error *err);
#ifndef RVE_NO_STDIO
/* Read a cell in the plain exchange format ("cell a11 a12 a21 a22", "thickness t",
   "discs N" + N lines "x y r", "contacts M" + M lines "i j bonded", '#' comments).
   thickness > 0 overrides the file's thickness. */
RVE_API rve_status rve_cell_import(rve_cell *cell, const rve_params *p, const char *path,
                                   double thickness, rve_error *err);
#endif
/* Deep copy of src into dst. When dst already holds a cell with the same number of discs
   and room for src's pairs, its arrays are reused (no allocation: a Newton trial copied
   from the committed cell costs one memcpy); otherwise dst is reallocated. */
RVE_API rve_status rve_cell_copy(rve_cell *dst, const rve_cell *src, rve_error *err);
RVE_API void rve_cell_free(rve_cell *cell);

/* ---- run --------------------------------------------------------------------------- */
/* Apply the displacement-gradient increment dH (full 2x2, rotation included) linearly
   over n_steps DEM steps; the discs follow the homogeneous field plus their own
   dynamics. Returns RVE_OK, RVE_ERR_BAD_ARG (cell unchanged) or RVE_ERR_DIVERGED. */
RVE_API rve_status rve_cell_deform(rve_cell *cell, const double dH[4], int n_steps,
                                   rve_error *err);
/* rve_cell_deform with the discs' predicted fluctuation (rve_cell_tangent_relaxed_modes,
   computed at this or an earlier state) travelling with the affine field: an elastic cell
   ends the steps close to its equilibrium instead of far from it, so that settling it
   (rve_cell_settle) takes fewer steps. The same physics: the predictor only sets the
   discs' speeds during the steps, and it is taken off after them. n_steps >= 1. */
RVE_API rve_status rve_cell_deform_predicted(rve_cell *cell, const double dH[4], int n_steps, const double *modes,
                                             rve_error *err);
/* Same with servo components (element tests): see rve_control. */
RVE_API rve_status rve_cell_deform_mixed(rve_cell *cell, const rve_control *ctl, int n_steps,
                                         rve_error *err);
/* Zero all fluctuation velocities (a cell at rest; used before affine probes). */
RVE_API void rve_cell_set_at_rest(rve_cell *cell);
/* Make the current configuration the reference: H = 0, rotations, broken count and
   step count zeroed, initial contacts = current contacts. */
RVE_API void rve_cell_set_reference(rve_cell *cell);
/* Change the damping coefficient, [0, 1). */
RVE_API rve_status rve_cell_set_damping(rve_cell *cell, double damping, rve_error *err);
/* Weak cell: multiply the cohesion factor (and every bond strength c min(r)^2) by
   factor, e.g. 0.8 for the paper's weak points. Bonds above their new strength break
   at the next step. */
RVE_API rve_status rve_cell_scale_cohesion(rve_cell *cell, double factor, rve_error *err);
/* Step with H held until the unbalanced-force ratio is below tol (checked every 100
   steps), at most max_steps. RVE_ERR_NOT_CONVERGED when the budget runs out. */
RVE_API rve_status rve_cell_relax(rve_cell *cell, double tol, int max_steps, rve_error *err);
/* Bring the cell to the isotropic stress `pressure` (Pa, compression positive, >= 0) with
   the confinement stage of rve_cell_prepare (both normal stresses within 0.5 % of pressure,
   or of the compaction's stress level when that is larger; the cell's params.max_steps),
   then make that the reference state. A cell already within that tolerance is left bit
   for bit. steps (may be NULL): the DEM steps taken, 0 when it was left. Progress goes to
   the cell's log. On error the cell is unchanged. */
RVE_API rve_status rve_cell_confine(rve_cell *cell, double pressure, long long *steps, rve_error *err);

/* Settling at fixed shape: DEM steps with dH = 0 until the cell is at rest. */
typedef struct rve_settle {
    int window;       /* DEM steps per check, >= 1 (default 50) */
    double tol;       /* Pa: settled when every stress component moved by at most tol over the last window */
    int max_steps;    /* cap, >= window; reaching it is not an error: *settled = false */
} rve_settle;
/* The defaults: window 50, tol 4e3 Pa, max_steps 5000. */
RVE_API void rve_settle_default(rve_settle *s);
/* Step with H held, in whole windows of s->window steps, until the range (largest minus
   smallest value over the window's steps and its start) of every stress component is at
   most s->tol, or until another window would pass s->max_steps. Runs at least one window.
   steps (may be NULL): DEM steps run; settled: whether the criterion was met. Allocates
   nothing. Returns RVE_OK, RVE_ERR_BAD_ARG (cell unchanged, the bad field named, the outputs
   untouched) or the error of a step that blew up (the cell is then left at that step, as
   rve_cell_deform; *steps counts the steps run, that one included, *settled is false). */
RVE_API rve_status rve_cell_settle(rve_cell *cell, const rve_settle *s, int *steps, bool *settled, rve_error *err);

/* What rve_cell_tangent_relaxed kept. */
typedef struct rve_relaxed_info {
    int n_unknowns;   /* free unknowns after removing rattlers/rigid modes */
    int half_band;    /* half-bandwidth after reverse Cuthill-McKee numbering */
    bool geometric;   /* true if the geometric (force-rotation) stiffness was kept; false if it was dropped
                         because it made K indefinite (springs only then) */
} rve_relaxed_info;

/* ---- query ------------------------------------------------------------------------- */
/* Everything femdem reads after a trial (stress, F, porosity, coordination, broken bonds,
   initial contacts, rotation, unbalanced force, kinetic energy), O(discs + pairs). */
RVE_API void rve_cell_info(const rve_cell *cell, rve_info *out);
/* Symmetrised Love-Weber stress of the last step (Pa, tension positive, row-major). */
RVE_API void rve_cell_stress(const rve_cell *cell, double sigma[4]);
/* Affine contact tangent D = d sigma / d H (16 doubles, see Conventions): normal and
   tangential springs of every contact (bonded, frictional and sliding alike; the
   tangential direction is perp(n)), plus the geometric terms of the present forces
   (turning of the contact frame, stretch of the branch vector, change of volume). */
RVE_API void rve_cell_tangent(const rve_cell *cell, double D[16]);
/* Relaxed (condensed) tangent of the cell in quasi-static equilibrium, same layout and
   sign as rve_cell_tangent: D = D_affine - B^T K^-1 B / V plus the stress terms of the
   discs' fluctuations, K the stiffness of the discs' fluctuation displacements and
   rotations (k_n, and k_t where the contact does not slide, plus the geometric stiffness
   -f_n / |l| of the turning normal force unless it makes K indefinite), B its coupling to
   the cell's strain. Rattlers (fewer than 2 contacts, iteratively), rotations without
   tangential stiffness and the rigid translation are removed; their contacts follow the
   discs they touch. Reverse Cuthill-McKee numbering, banded Cholesky; a mechanism that
   this removal does not find (a zero pivot) is held at zero. info may be NULL. Allocates
   its scratch (RVE_MALLOC) and frees it. Returns RVE_OK, RVE_ERR_BAD_ARG,
   RVE_ERR_NO_MEMORY or RVE_ERR_SINGULAR (a non-finite stiffness); D and info are
   written only on success. Thread-safe for distinct cells. */
RVE_API rve_status rve_cell_tangent_relaxed(const rve_cell *cell, double D[16], rve_relaxed_info *info,
                                            rve_error *err);
/* The same, and with modes != NULL (12 n doubles, n = discs) the discs' fluctuation per
   unit strain increment: modes[(3 e + c) n + i] is disc i's displacement (c = 0: x,
   1: y, m) or rotation (c = 2, rad, beyond the affine spin) per unit G_e, G the
   displacement gradient of the current configuration (x -> (I + G) x; e = 2 k + l for
   G_kl). Removed discs and unknowns get 0. Written only on success. */
RVE_API rve_status rve_cell_tangent_relaxed_modes(const rve_cell *cell, double D[16], rve_relaxed_info *info,
                                                  double *modes, rve_error *err);
/* Areal porosity 1 - sum(pi r^2) / |det h|. */
RVE_API double rve_cell_porosity(const rve_cell *cell);
/* Bonds broken since the reference state (rve_info.n_broken without the rest of rve_info). */
RVE_API int rve_cell_broken_bonds(const rve_cell *cell);
/* Up to cap segments of the contact network into out; returns the number of
   contacts (may exceed cap). */
RVE_API int rve_cell_force_chains(const rve_cell *cell, rve_chain *out, int cap);
/* Consistency check: finite values, indices in range, pair keys sorted and unique. */
RVE_API rve_status rve_cell_validate(const rve_cell *cell, rve_error *err);

/* ---- save / restore ---------------------------------------------------------------- */
/* Write the image (magic, version, sizes, checksum, full state) into buf of cap
   bytes; buf == NULL only reports the size in *size. */
RVE_API rve_status rve_cell_save(const rve_cell *cell, void *buf, size_t cap, size_t *size,
                                 rve_error *err);
/* Restore a cell from an image, exact to the bit. The content is checked in a scratch
   cell first (rve_cell_validate), so a damaged image is refused even when its checksum
   was made to match; the arrays are reused when they are large enough. On error the
   cell is untouched. For Newton trials between cells, rve_cell_copy is cheaper. */
RVE_API rve_status rve_cell_restore(rve_cell *cell, const void *buf, size_t size,
                                    rve_error *err);
#ifndef RVE_NO_STDIO
/* The image in a file, and back (rve_cell_restore's checks). */
RVE_API rve_status rve_cell_save_file(const rve_cell *cell, const char *path, rve_error *err);
RVE_API rve_status rve_cell_load_file(rve_cell *cell, const char *path, rve_error *err);
#endif

#ifdef __cplusplus
}
#endif
#endif /* RVE_H_INCLUDED */

/* ===================================================================================== */
#ifdef RVE_IMPLEMENTATION
#ifndef RVE_IMPLEMENTATION_DONE
#define RVE_IMPLEMENTATION_DONE

#include <float.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#if defined(RVE_MALLOC) && !defined(RVE_FREE) || !defined(RVE_MALLOC) && defined(RVE_FREE)
#error "rve.h: define both RVE_MALLOC and RVE_FREE, or neither"
#endif
#ifndef RVE_MALLOC
#define RVE_MALLOC(size) malloc(size)
#define RVE_FREE(ptr) free(ptr)
#endif
#ifndef RVE_ASSERT
#include <assert.h>
#define RVE_ASSERT(x) assert(x)
#endif

/* Loops whose lanes run the same operations in the same order (no reordered sums, so
   the bytes do not depend on the vector width); plain loops without OpenMP. */
#ifdef _OPENMP
#define RVE__PRAGMA(...) _Pragma(#__VA_ARGS__)
#define RVE__SIMD(...) RVE__PRAGMA(omp simd __VA_ARGS__)
#else
#define RVE__SIMD(...)
#endif
#define RVE__RESTRICT restrict
/* The step's loops are compiled three times on x86-64 with gcc or clang: for the
   baseline (SSE2), for AVX2 (four lanes, three-operand instructions) and for AVX-512
   (eight lanes), and the step uses the widest the processor has. They run the same IEEE
   operations in the same order, so they give the same bits: AVX2 brings no fused
   multiply-add; AVX-512 does, and is used only when the file was compiled without
   contraction (-ffp-contract=off, the default of -std=c11), which is checked at run
   time. */
#if (defined(__GNUC__) || defined(__clang__)) && defined(__x86_64__)
#include <immintrin.h>
#define RVE__DISPATCH 1
#define RVE__KERNEL static inline __attribute__((always_inline))
#define RVE__AVX2 __attribute__((target("avx2")))
#define RVE__AVX512 __attribute__((target("avx512f,avx512dq,avx512vl")))
#else
#define RVE__DISPATCH 0
#define RVE__KERNEL static inline
#endif
#define RVE__CHUNK 256     /* discs per vector pass, results kept on the stack */
#define RVE__PAIR_CHUNK 64 /* pairs per vector pass: its 22 arrays stay in the first-level cache */
#if RVE__DISPATCH
/* Four doubles as one value (the compiler's vector types; two halves on SSE2): the step
   adds a pair's results into its discs and into the stress as quads, lane by lane the
   same additions in the same order as one at a time. may_alias: they read double arrays. */
typedef double rve__quad __attribute__((vector_size(32), aligned(8), may_alias));
typedef long long rve__quad_mask __attribute__((vector_size(32)));       /* a comparison's lanes */
typedef int rve__int4 __attribute__((vector_size(16), aligned(4), may_alias)); /* four pair states */
#if defined(__clang__)
#define RVE__SHUFFLE(a, b, i0, i1, i2, i3) __builtin_shufflevector(a, b, i0, i1, i2, i3)
#else
#define RVE__SHUFFLE(a, b, i0, i1, i2, i3) __builtin_shuffle(a, b, (rve__quad_mask){ i0, i1, i2, i3 })
#endif
/* rows a, b, c, d (four entries each) into columns o0..o3: o_k = (a_k, b_k, c_k, d_k) */
#define RVE__TRANSPOSE(a, b, c, d, o0, o1, o2, o3)                                                    \
    do {                                                                                               \
        const rve__quad t0_ = RVE__SHUFFLE(a, b, 0, 4, 2, 6), t1_ = RVE__SHUFFLE(a, b, 1, 5, 3, 7);   \
        const rve__quad t2_ = RVE__SHUFFLE(c, d, 0, 4, 2, 6), t3_ = RVE__SHUFFLE(c, d, 1, 5, 3, 7);   \
        o0 = RVE__SHUFFLE(t0_, t2_, 0, 1, 4, 5);                                                       \
        o1 = RVE__SHUFFLE(t1_, t3_, 0, 1, 4, 5);                                                       \
        o2 = RVE__SHUFFLE(t0_, t2_, 2, 3, 6, 7);                                                       \
        o3 = RVE__SHUFFLE(t1_, t3_, 2, 3, 6, 7);                                                       \
    } while (0)
/* lanes of a where mask is set, of b elsewhere (bitwise: a select without arithmetic) */
#define RVE__PICK(mask, a, b) ((rve__quad)(((rve__quad_mask)(a) & (mask)) | ((rve__quad_mask)(b) & ~(mask))))
#define RVE__QUADS 1
#else
#define RVE__QUADS 0
#endif
#define RVE__TANGENT_CHUNK 64 /* pairs per pass of the tangent (16 kB of terms and inputs; 128 measured 4 % slower) */

#define RVE__PI 3.14159265358979323846
#define RVE__MAGIC 0x3145565244454d46ull /* "FMDERVE1" little-endian */
#define RVE__IMAGE_VERSION 1u
#define RVE__PREP_THICKNESS 1e-2 /* m, thickness of the packing stages of rve_cell_prepare */

static const char *const rve__status_names[] = {
#define RVE__NAME(name, text) #name,
    RVE_STATUS_LIST(RVE__NAME)
#undef RVE__NAME
};

static rve_status rve__fail(rve_error *err, rve_status code, const char *fmt, ...)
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

static void rve__log(const rve_cell *c, const char *fmt, ...)
{
    char buf[256];
    va_list ap;
    if (!c->log) return;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    c->log(c->log_user, buf);
}

/* ---- random numbers: splitmix64 seeding, xoshiro256** ------------------------------ */
static uint64_t rve__splitmix(uint64_t *s)
{
    uint64_t z = (*s += 0x9e3779b97f4a7c15ull);
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ull;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebull;
    return z ^ (z >> 31);
}
static uint64_t rve__rotl(uint64_t x, int k) { return (x << k) | (x >> (64 - k)); }
static uint64_t rve__rng_next(uint64_t s[4])
{
    uint64_t result = rve__rotl(s[1] * 5, 7) * 9, t = s[1] << 17;
    s[2] ^= s[0]; s[3] ^= s[1]; s[1] ^= s[2]; s[0] ^= s[3];
    s[2] ^= t; s[3] = rve__rotl(s[3], 45);
    return result;
}
static double rve__rng_uniform(uint64_t s[4])
{
    return (double)(rve__rng_next(s) >> 11) * (1.0 / 9007199254740992.0);
}

/* ---- small 2x2 algebra ------------------------------------------------------------ */
static double rve__det2(const double a[4]) { return a[0] * a[3] - a[1] * a[2]; }
static void rve__inv2(const double a[4], double b[4])
{
    double d = rve__det2(a);
    b[0] = a[3] / d; b[1] = -a[1] / d; b[2] = -a[2] / d; b[3] = a[0] / d;
}
static void rve__mul2(const double a[4], const double b[4], double c[4])
{
    double c0 = a[0] * b[0] + a[1] * b[2], c1 = a[0] * b[1] + a[1] * b[3];
    double c2 = a[2] * b[0] + a[3] * b[2], c3 = a[2] * b[1] + a[3] * b[3];
    c[0] = c0; c[1] = c1; c[2] = c2; c[3] = c3;
}

/* ---- argument checks --------------------------------------------------------------- */
#define RVE__REQ(cond, ...) do { if (!(cond)) return rve__fail(err, RVE_ERR_BAD_ARG, __VA_ARGS__); } while (0)

/* ---- allocation -------------------------------------------------------------------- */
#define RVE__DISC_ARRAYS 12
#define RVE__WORK_ARRAYS 12 /* the step's scratch after the disc arrays: not copied, not saved */

/* Doubles of a cell's disc block: the disc arrays, the work array and 8 to put the work
   array on a 64-byte line. */
static size_t rve__block_doubles(size_t n) { return (RVE__DISC_ARRAYS + RVE__WORK_ARRAYS) * n + 8; }

static void rve__set_disc_pointers(rve_cell *c, double *block, int n)
{
    double **arr[RVE__DISC_ARRAYS] = { &c->x, &c->y, &c->th, &c->vx, &c->vy, &c->om,
                                       &c->fx, &c->fy, &c->tq, &c->r, &c->minv, &c->iinv };
    for (int k = 0; k < RVE__DISC_ARRAYS; k++) *arr[k] = block + (size_t)k * (size_t)n;
    uintptr_t w = (uintptr_t)(block + (size_t)RVE__DISC_ARRAYS * (size_t)n);
    c->work = (double *)((w + 63) & ~(uintptr_t)63);
    c->block = block;
}

/* ---- the pair list ----------------------------------------------------------------- */
/* Bytes of one array of cap entries, rounded to 64 so that every array starts on a
   cache line of the block. */
static size_t rve__pairs_stride(int cap, size_t elem) { return (elem * (size_t)cap + 63) & ~(size_t)63; }

static size_t rve__pairs_bytes(int cap)
{
    return 5 * rve__pairs_stride(cap, sizeof(int)) + 5 * rve__pairs_stride(cap, sizeof(double));
}

/* Allocate the arrays of cap entries (zeroed); false when out of memory. */
static bool rve__pairs_alloc(rve_pair_list *p, int cap)
{
    unsigned char *b = (unsigned char *)RVE_MALLOC(rve__pairs_bytes(cap));
    if (!b) return false;
    memset(b, 0, rve__pairs_bytes(cap));
    size_t si = rve__pairs_stride(cap, sizeof(int)), sd = rve__pairs_stride(cap, sizeof(double));
    p->block = b;
    p->cap = cap;
    p->kn = (double *)b; b += sd;
    p->kt = (double *)b; b += sd;
    p->fmax = (double *)b; b += sd;
    p->fs = (double *)b; b += sd;
    p->fn = (double *)b; b += sd;
    p->i = (int *)b; b += si;
    p->j = (int *)b; b += si;
    p->kx = (int *)b; b += si;
    p->ky = (int *)b; b += si;
    p->state = (int *)b;
    return true;
}

static void rve__pairs_free(rve_pair_list *p)
{
    if (p->block) RVE_FREE(p->block);
    memset(p, 0, sizeof *p);
}

/* Entries [sk, sk + count) of s into [dk, dk + count) of d. */
static void rve__pairs_copy(rve_pair_list *d, int dk, const rve_pair_list *s, int sk, int count)
{
    size_t ni = sizeof(int) * (size_t)count, nd = sizeof(double) * (size_t)count;
    memcpy(d->i + dk, s->i + sk, ni);
    memcpy(d->j + dk, s->j + sk, ni);
    memcpy(d->kx + dk, s->kx + sk, ni);
    memcpy(d->ky + dk, s->ky + sk, ni);
    memcpy(d->state + dk, s->state + sk, ni);
    memcpy(d->kn + dk, s->kn + sk, nd);
    memcpy(d->kt + dk, s->kt + sk, nd);
    memcpy(d->fmax + dk, s->fmax + sk, nd);
    memcpy(d->fs + dk, s->fs + sk, nd);
    memcpy(d->fn + dk, s->fn + sk, nd);
}

/* One pair as its image record (padding zeroed, so images are deterministic bytes). */
static void rve__pair_get(const rve_pair_list *p, int k, rve_pair *q)
{
    memset(q, 0, sizeof *q);
    q->i = p->i[k]; q->j = p->j[k]; q->kx = p->kx[k]; q->ky = p->ky[k]; q->state = p->state[k];
    q->kn = p->kn[k]; q->kt = p->kt[k]; q->fmax = p->fmax[k]; q->fs = p->fs[k]; q->fn = p->fn[k];
}

static void rve__pair_put(rve_pair_list *p, int k, const rve_pair *q)
{
    p->i[k] = q->i; p->j[k] = q->j; p->kx[k] = q->kx; p->ky[k] = q->ky; p->state[k] = q->state;
    p->kn[k] = q->kn; p->kt[k] = q->kt; p->fmax[k] = q->fmax; p->fs[k] = q->fs; p->fn[k] = q->fn;
}

/* Key order of entries a of p and b of q: negative, zero or positive. */
static int rve__pair_key_cmp(const rve_pair_list *p, int a, const rve_pair_list *q, int b)
{
    if (p->i[a] != q->i[b]) return p->i[a] < q->i[b] ? -1 : 1;
    if (p->j[a] != q->j[b]) return p->j[a] < q->j[b] ? -1 : 1;
    return 0;
}

/* Allocate a cell's arrays into tmp (zeroed before), so failures leave nothing behind. */
static rve_status rve__alloc(rve_cell *t, int n, int pair_cap, rve_error *err)
{
    size_t nd = (size_t)n;
    if (n <= 0 || n > 100000000 || pair_cap <= 0 || pair_cap > 1000000000)
        return rve__fail(err, RVE_ERR_BAD_ARG, "cell size n = %d discs, %d pairs: out of range", n, pair_cap);
    int bin_cap = 4 * n + 64;
    double *block = (double *)RVE_MALLOC(sizeof(double) * rve__block_doubles(nd));
    int *bins = (int *)RVE_MALLOC(sizeof(int) * ((size_t)bin_cap + 2 * nd));
    bool p1 = rve__pairs_alloc(&t->pair, pair_cap), p2 = rve__pairs_alloc(&t->pair_tmp, pair_cap);
    if (!block || !p1 || !p2 || !bins) {
        if (block) RVE_FREE(block);
        if (bins) RVE_FREE(bins);
        rve__pairs_free(&t->pair);
        rve__pairs_free(&t->pair_tmp);
        return rve__fail(err, RVE_ERR_NO_MEMORY, "cell of %d discs and %d pairs: allocation failed", n, pair_cap);
    }
    memset(block, 0, sizeof(double) * rve__block_doubles(nd));
    rve__set_disc_pointers(t, block, n);
    t->bin_head = bins;
    t->bin_next = bins + bin_cap;
    t->bin_of = bins + bin_cap + nd;
    t->bin_cap = bin_cap;
    return RVE_OK;
}

/* Grow the pair arrays between steps, keeping the used entries. */
static rve_status rve__grow_pairs(rve_cell *c, int need, rve_error *err)
{
    int cap = c->pair.cap;
    while (cap < need) cap = cap + cap / 2 + 16;
    rve_pair_list p1 = { 0 }, p2 = { 0 };
    if (!rve__pairs_alloc(&p1, cap) || !rve__pairs_alloc(&p2, cap)) {
        rve__pairs_free(&p1);
        rve__pairs_free(&p2);
        return rve__fail(err, RVE_ERR_NO_MEMORY, "growing the pair list to %d entries failed", cap);
    }
    rve__pairs_copy(&p1, 0, &c->pair, 0, c->s.n_pairs);
    rve__pairs_free(&c->pair);
    rve__pairs_free(&c->pair_tmp);
    c->pair = p1;
    c->pair_tmp = p2;
    return RVE_OK;
}

/* ---- per-pair constants ------------------------------------------------------------ */
static void rve__pair_constants(const rve_cell *c, rve_pair_list *q, int k)
{
    const rve_params *p = &c->s.params;
    double r1 = c->r[q->i[k]], r2 = c->r[q->j[k]], rm = r1 < r2 ? r1 : r2;
    q->kn[k] = p->contact_modulus * 2.0 * r1 * r2 / (r1 + r2);
    q->kt[k] = p->stiffness_ratio * q->kn[k];
    q->fmax[k] = p->cohesion * p->cohesion_factor * rm * rm;
}

static double rve__skin(const rve_cell *c)
{
    const rve_params *p = &c->s.params;
    return p->skin > 0 ? p->skin : 0.1 * p->radius_max;
}

/* Masses, inertias and the time step from the radii (fixed for the cell's life, so
   the step does not depend on the momentary contact network). */
static void rve__masses(rve_cell *c)
{
    const rve_params *p = &c->s.params;
    double mmin = INFINITY, rmax = 0, area = 0;
    for (int i = 0; i < c->s.n; i++) {
        double r = c->r[i];
        double m = p->density * p->density_scaling * RVE__PI * r * r * p->thickness;
        c->minv[i] = 1.0 / m;
        c->iinv[i] = 2.0 / (m * r * r);
        if (m < mmin) mmin = m;
        if (r > rmax) rmax = r;
        area += RVE__PI * r * r;
    }
    c->s.rmax = rmax;
    c->s.solid_area = area;
    /* the stiffest contact is between two of the largest discs: k = E_c r_max */
    c->s.kn_max = p->contact_modulus * rmax;
    c->s.dt = p->dt_safety * sqrt(mmin / c->s.kn_max);
}

/* ---- neighbour list ------------------------------------------------------------------ */
static int rve__pair_cmp(const void *a, const void *b)
{
    const rve_pair *p = (const rve_pair *)a, *q = (const rve_pair *)b;
    if (p->i != q->i) return p->i < q->i ? -1 : 1;
    if (p->j != q->j) return p->j < q->j ? -1 : 1;
    return 0;
}

/* Widths of the cell across its two directions (area / length of the other vector). */
static void rve__widths(const double h[4], double *w1, double *w2)
{
    /* scaled by the largest entry, so that a huge cell gives its width, not inf / inf */
    double m = fmax(fmax(fabs(h[0]), fabs(h[1])), fmax(fabs(h[2]), fabs(h[3])));
    if (!(m > 0) || !isfinite(m)) { *w1 = *w2 = m > 0 ? m : 0; return; }
    double g[4] = { h[0] / m, h[1] / m, h[2] / m, h[3] / m };
    double a = fabs(rve__det2(g));
    *w1 = m * (a / hypot(g[1], g[3]));
    *w2 = m * (a / hypot(g[0], g[2]));
}

/* 1 when the cell is too narrow for its periodic images: a disc could touch two images
   of another (widths must exceed twice the contact range 2 r_max + skin). */
static int rve__too_narrow(const rve_cell *c, double *w1, double *w2, double *range)
{
    *range = 2.0 * c->s.rmax + rve__skin(c);
    rve__widths(c->s.h, w1, w2);
    return !(*w1 > 2.0 * *range && *w2 > 2.0 * *range);
}

/* Add the minimum-image pair (i, j) as entry *m of pair_tmp when closer than
   r_i + r_j + skin (always when force); *m counts on past the capacity, writing nothing. */
static void rve__try_pair(rve_cell *c, const double *sx, const double *sy, int i, int j,
                          double skin, bool force, int *m)
{
    const double *h = c->s.h;
    double dsx = sx[j] - sx[i], dsy = sy[j] - sy[i];
    double kx = -floor(dsx + 0.5), ky = -floor(dsy + 0.5);
    double ux = dsx + kx, uy = dsy + ky;
    double lx = h[0] * ux + h[1] * uy, ly = h[2] * ux + h[3] * uy;
    double cut = c->r[i] + c->r[j] + skin;
    if (!force && lx * lx + ly * ly >= cut * cut) return;
    if (*m < c->pair_tmp.cap) {
        rve_pair_list *q = &c->pair_tmp;
        q->i[*m] = i; q->j[*m] = j; q->kx[*m] = (int)kx; q->ky[*m] = (int)ky;
    }
    (*m)++;
}

/* Sort entries [a, b) of pair_tmp (one disc i, a few entries) by j. */
static void rve__sort_by_j(rve_pair_list *q, int a, int b)
{
    for (int k = a + 1; k < b; k++) {
        int j = q->j[k], kx = q->kx[k], ky = q->ky[k], u = k;
        for (; u > a && q->j[u - 1] > j; u--) {
            q->j[u] = q->j[u - 1]; q->kx[u] = q->kx[u - 1]; q->ky[u] = q->ky[u - 1];
        }
        q->j[u] = j; q->kx[u] = kx; q->ky[u] = ky;
    }
}

/* Rebuild the Verlet list: wrap discs into the cell, find all pairs closer than
   r_i + r_j + skin with a cell list, keep every live contact (a stretched bond may
   be farther), carry the contact history over by pair key. The list is made disc by
   disc in increasing i, each disc's partners sorted by j, so it comes out in key order
   without a global sort. */
static rve_status rve__rebuild(rve_cell *c, rve_error *err)
{
    int n = c->s.n;
    const double *h = c->s.h;
    double hi[4], skin = rve__skin(c), cut, w1, w2;
    rve__inv2(h, hi);
    if (rve__too_narrow(c, &w1, &w2, &cut))
        return rve__fail(err, RVE_ERR_DIVERGED, "cell widths %.3g m, %.3g m: must exceed twice the contact range %.3g m", w1, w2, cut);
    /* reduced coordinates stored temporarily in fx, fy (overwritten by the next force pass) */
    double *sx = c->fx, *sy = c->fy;
    for (int i = 0; i < n; i++) {
        double s1 = hi[0] * c->x[i] + hi[1] * c->y[i], s2 = hi[2] * c->x[i] + hi[3] * c->y[i];
        double k1 = floor(s1), k2 = floor(s2);
        if (k1 != 0 || k2 != 0) {
            c->x[i] -= h[0] * k1 + h[1] * k2;
            c->y[i] -= h[2] * k1 + h[3] * k2;
            s1 = hi[0] * c->x[i] + hi[1] * c->y[i];
            s2 = hi[2] * c->x[i] + hi[3] * c->y[i];
            s1 -= floor(s1);
            s2 -= floor(s2);
        }
        sx[i] = s1; sy[i] = s2;
    }
    /* capped before the conversion: a huge cell would overflow int */
    int nb1 = (int)fmin(w1 / cut, (double)c->bin_cap), nb2 = (int)fmin(w2 / cut, (double)c->bin_cap);
    while ((long)nb1 * nb2 > c->bin_cap) { if (nb1 > nb2) nb1--; else nb2--; }
    const bool binned = nb1 >= 3 && nb2 >= 3;
    if (binned) {
        int nbin = nb1 * nb2;
        for (int b = 0; b < nbin; b++) c->bin_head[b] = -1;
        for (int i = n - 1; i >= 0; i--) {
            int b1 = (int)(sx[i] * nb1), b2 = (int)(sy[i] * nb2);
            if (b1 >= nb1) b1 = nb1 - 1;
            if (b2 >= nb2) b2 = nb2 - 1;
            if (b1 < 0) b1 = 0;
            if (b2 < 0) b2 = 0;
            int b = b1 * nb2 + b2;
            c->bin_next[i] = c->bin_head[b];
            c->bin_head[b] = i;
            c->bin_of[i] = b;
        }
    }
    const rve_pair_list *o = &c->pair;
    rve_pair_list *q = &c->pair_tmp;
    const int cap = q->cap, n_old = c->s.n_pairs;
    /* m counts the entries (candidates and kept contacts), m_cand the candidates alone:
       when they overflow, the list grows as much as a search that first collected every
       candidate and then added the contacts would have asked for */
    int m = 0, m_cand = 0, a = 0;
    for (int i = 0; i < n; i++) {
        const int m0 = m;
        if (binned) {
            const int b1 = c->bin_of[i] / nb2, b2 = c->bin_of[i] % nb2;
            for (int d1 = -1; d1 <= 1; d1++)
                for (int d2 = -1; d2 <= 1; d2++) {
                    int e1 = (b1 + d1 + nb1) % nb1, e2 = (b2 + d2 + nb2) % nb2;
                    for (int j = c->bin_head[e1 * nb2 + e2]; j >= 0; j = c->bin_next[j])
                        if (j > i) rve__try_pair(c, sx, sy, i, j, skin, false, &m);
                }
        } else {
            for (int j = i + 1; j < n; j++) rve__try_pair(c, sx, sy, i, j, skin, false, &m);
        }
        m_cand += m - m0;
        const int a0 = a;
        while (a < n_old && o->i[a] <= i) a++;
        if (m > cap) continue; /* it grows and starts again */
        rve__sort_by_j(q, m0, m);
        /* live contacts of disc i that fell out of range are kept */
        const int m1 = m;
        for (int k = a0, u = m0; k < a; k++) {
            if (o->i[k] != i || !o->state[k]) continue;
            while (u < m1 && q->j[u] < o->j[k]) u++;
            if (u < m1 && q->j[u] == o->j[k]) continue;
            rve__try_pair(c, sx, sy, i, o->j[k], skin, true, &m);
        }
        if (m > cap) continue;
        if (m > m1) rve__sort_by_j(q, m0, m);
        for (int k = m0, u = a0; k < m; k++) {
            q->i[k] = i;
            while (u < a && o->j[u] < q->j[k]) u++;
            if (u < a && o->j[u] == q->j[k] && o->state[u]) {
                q->state[k] = o->state[u]; q->fs[k] = o->fs[u]; q->fn[k] = o->fn[u];
                q->kn[k] = o->kn[u]; q->kt[k] = o->kt[u]; q->fmax[k] = o->fmax[u];
            } else {
                q->state[k] = 0; q->fs[k] = 0; q->fn[k] = 0;
                rve__pair_constants(c, q, k);
            }
        }
    }
    if (m > cap) {
        int need = m_cand > cap ? m_cand + m_cand / 4 + 16 : (cap + 1) + (cap + 1) / 4 + 16;
        rve_status st = rve__grow_pairs(c, need, err);
        if (st) return st;
        return rve__rebuild(c, err);
    }
#ifndef NDEBUG
    for (int k = 1; k < m; k++) RVE_ASSERT(rve__pair_key_cmp(q, k - 1, q, k) < 0);
#endif
    rve_pair_list t = c->pair; c->pair = c->pair_tmp; c->pair_tmp = t;
    c->s.n_pairs = m;
    if (m > c->s.pair_high) c->s.pair_high = m;
    memcpy(c->s.h_nb, h, sizeof c->s.h_nb);
    c->s.disp_bound = 0;
    c->s.n_rebuilds++;
    /* the scratch use of fx, fy: clear so that resultants are never stale coordinates */
    memset(c->fx, 0, sizeof(double) * (size_t)n);
    memset(c->fy, 0, sizeof(double) * (size_t)n);
    return RVE_OK;
}

/* Rebuild when a pair that was beyond r_i + r_j + skin could now touch: fluctuation
   travel of both discs plus the affine change of any branch vector shorter than the
   list's range. */
static int rve__need_rebuild(const rve_cell *c)
{
    double hi[4], M[4];
    rve__inv2(c->s.h_nb, hi);
    rve__mul2(c->s.h, hi, M);
    M[0] -= 1.0; M[3] -= 1.0;
    double strain = sqrt(M[0] * M[0] + M[1] * M[1] + M[2] * M[2] + M[3] * M[3]);
    double skin = rve__skin(c), range = 2.0 * c->s.rmax + skin;
    return 2.0 * c->s.disp_bound + strain * range > skin;
}

/* ---- the DEM step -------------------------------------------------------------------- */
/* out[u] = sqrt(in[u]) for u < len. A compiler vectorises no sqrt while it may have to
   set errno (gcc and clang at their default flags), so on x86 the vector sqrt is called
   by name: the same correctly rounded root, lane by lane (the arguments are sums of
   squares, so errno would never be set anyway). */
static void rve__sqrt_array(double *RVE__RESTRICT out, const double *RVE__RESTRICT in, int len)
{
    int u = 0;
#if RVE__DISPATCH
    for (; u + 2 <= len; u += 2) _mm_storeu_pd(out + u, _mm_sqrt_pd(_mm_loadu_pd(in + u)));
#endif
    for (; u < len; u++) out[u] = sqrt(in[u]);
}
#if RVE__DISPATCH
RVE__AVX2 static void rve__sqrt_array_avx2(double *RVE__RESTRICT out, const double *RVE__RESTRICT in, int len)
{
    int u = 0;
    for (; u + 4 <= len; u += 4) _mm256_storeu_pd(out + u, _mm256_sqrt_pd(_mm256_loadu_pd(in + u)));
    for (; u < len; u++) out[u] = sqrt(in[u]);
}
RVE__AVX512 static void rve__sqrt_array_avx512(double *RVE__RESTRICT out, const double *RVE__RESTRICT in, int len)
{
    int u = 0;
    for (; u + 8 <= len; u += 8) _mm512_storeu_pd(out + u, _mm512_sqrt_pd(_mm512_loadu_pd(in + u)));
    for (; u < len; u++) out[u] = sqrt(in[u]);
}
#endif

/* Instruction sets of the kernels. */
enum { RVE__ISA_BASE, RVE__ISA_AVX2, RVE__ISA_AVX512 };

/* The sqrt of the kernel's instruction set (isa is a constant once inlined). */
RVE__KERNEL void rve__sqrt_isa(int isa, double *RVE__RESTRICT out, const double *RVE__RESTRICT in, int len)
{
#if RVE__DISPATCH
    if (isa == RVE__ISA_AVX512) { rve__sqrt_array_avx512(out, in, len); return; }
    if (isa == RVE__ISA_AVX2) { rve__sqrt_array_avx2(out, in, len); return; }
#else
    (void)isa;
#endif
    rve__sqrt_array(out, in, len);
}

/* One chunk of pairs on its way through the contact law: what is gathered from the
   discs, then what the law gives back. */
typedef struct rve__pair_chunk {
    /* branch vector, its squared length and length; radii; relative velocity; the two
       discs' turns this step (spin included); the state as a double */
    double lx[RVE__PAIR_CHUNK], ly[RVE__PAIR_CHUNK], d2[RVE__PAIR_CHUNK], d[RVE__PAIR_CHUNK];
    double ri[RVE__PAIR_CHUNK], rj[RVE__PAIR_CHUNK], vx[RVE__PAIR_CHUNK], vy[RVE__PAIR_CHUNK];
    double wi[RVE__PAIR_CHUNK], wj[RVE__PAIR_CHUNK], st[RVE__PAIR_CHUNK];
    /* force on j, the lever-arm torques (disc i's, and disc j's with its sign), the four
       stress terms, the overlap beyond its limit (-inf when none), the new state */
    double fx[RVE__PAIR_CHUNK], fy[RVE__PAIR_CHUNK], ti[RVE__PAIR_CHUNK], tj[RVE__PAIR_CHUNK];
    double s0[RVE__PAIR_CHUNK], s1[RVE__PAIR_CHUNK], s2[RVE__PAIR_CHUNK], s3[RVE__PAIR_CHUNK];
    double ov[RVE__PAIR_CHUNK], state[RVE__PAIR_CHUNK];
} rve__pair_chunk;

/* The step's constants of the contact law. */
typedef struct rve__law {
    double A0, A1, A2, A3, dt, tanphi, olim;
} rve__law;

/* Gather pairs [k0, k0 + len) into the chunk (disc indices are ints; the contact law
   then has doubles only, which keeps its vectors two wide and in registers). off holds
   the offsets of j's periodic image, x at [3 kx + ky + 4], y 9 further. */
RVE__KERNEL void rve__pairs_gather(const rve_cell *c, int k0, int len, double wa, const double *RVE__RESTRICT off,
                              rve__pair_chunk *RVE__RESTRICT b)
{
    const double *RVE__RESTRICT x = c->x, *RVE__RESTRICT y = c->y, *RVE__RESTRICT r = c->r;
    const double *RVE__RESTRICT vx = c->vx, *RVE__RESTRICT vy = c->vy, *RVE__RESTRICT om = c->om;
    const int *RVE__RESTRICT pi = c->pair.i + k0, *RVE__RESTRICT pj = c->pair.j + k0;
    const int *RVE__RESTRICT pkx = c->pair.kx + k0, *RVE__RESTRICT pky = c->pair.ky + k0;
    const int *RVE__RESTRICT pst = c->pair.state + k0;
    const double dt = c->s.dt;
    RVE__SIMD()
    for (int u = 0; u < len; u++) {
        const int i = pi[u], j = pj[u], e = 3 * pkx[u] + pky[u] + 4;
        const double lx = (x[j] - x[i]) + off[e], ly = (y[j] - y[i]) + off[9 + e];
        b->lx[u] = lx;
        b->ly[u] = ly;
        b->d2[u] = lx * lx + ly * ly;
        b->ri[u] = r[i];
        b->rj[u] = r[j];
        b->vx[u] = vx[j] - vx[i];
        b->vy[u] = vy[j] - vy[i];
        b->wi[u] = wa + dt * om[i];
        b->wj[u] = wa + dt * om[j];
        b->st[u] = pst[u];
    }
}

#if RVE__QUADS
/* rve__pairs_gather from the discs' records (x, y, vx, vy, om, r at 8 i, one cache line a
   disc): per pair two loads a disc, the differences as quads, then four pairs at a time
   transposed into the chunk's rows. The same operations as rve__pairs_gather. */
RVE__KERNEL void rve__pairs_gather_quads(const rve_cell *c, const double *RVE__RESTRICT rec, int k0, int len, double wa,
                                         const rve__quad *RVE__RESTRICT offq, rve__pair_chunk *RVE__RESTRICT b)
{
    const int *RVE__RESTRICT pi = c->pair.i + k0, *RVE__RESTRICT pj = c->pair.j + k0;
    const int *RVE__RESTRICT pkx = c->pair.kx + k0, *RVE__RESTRICT pky = c->pair.ky + k0;
    const int *RVE__RESTRICT pst = c->pair.state + k0;
    const double dt = c->s.dt;
    /* pair u: (lx, ly, vx, vy) and (om_i, r_i, om_j, r_j) */
#define RVE__PAIR_QUADS(u, g, h)                                                                      \
    do {                                                                                              \
        const double *ri_ = rec + 8 * (size_t)pi[u], *rj_ = rec + 8 * (size_t)pj[u];                  \
        g = (*(const rve__quad *)rj_ - *(const rve__quad *)ri_) + offq[3 * pkx[u] + pky[u] + 4];       \
        h = RVE__SHUFFLE(*(const rve__quad *)(ri_ + 4), *(const rve__quad *)(rj_ + 4), 0, 1, 4, 5);    \
    } while (0)
    int u = 0;
    for (; u + 4 <= len; u += 4) {
        rve__quad g0, g1, g2, g3, h0, h1, h2, h3, lx, ly, vx, vy, omi, ri, omj, rj;
        RVE__PAIR_QUADS(u, g0, h0);
        RVE__PAIR_QUADS(u + 1, g1, h1);
        RVE__PAIR_QUADS(u + 2, g2, h2);
        RVE__PAIR_QUADS(u + 3, g3, h3);
        RVE__TRANSPOSE(g0, g1, g2, g3, lx, ly, vx, vy);
        RVE__TRANSPOSE(h0, h1, h2, h3, omi, ri, omj, rj);
        *(rve__quad *)(b->lx + u) = lx;
        *(rve__quad *)(b->ly + u) = ly;
        *(rve__quad *)(b->d2 + u) = lx * lx + ly * ly;
        *(rve__quad *)(b->ri + u) = ri;
        *(rve__quad *)(b->rj + u) = rj;
        *(rve__quad *)(b->vx + u) = vx;
        *(rve__quad *)(b->vy + u) = vy;
        *(rve__quad *)(b->wi + u) = wa + dt * omi;
        *(rve__quad *)(b->wj + u) = wa + dt * omj;
        for (int k = 0; k < 4; k++) b->st[u + k] = pst[u + k];
    }
    for (; u < len; u++) {
        rve__quad g, h;
        RVE__PAIR_QUADS(u, g, h);
        b->lx[u] = g[0];
        b->ly[u] = g[1];
        b->d2[u] = g[0] * g[0] + g[1] * g[1];
        b->ri[u] = h[1];
        b->rj[u] = h[3];
        b->vx[u] = g[2];
        b->vy[u] = g[3];
        b->wi[u] = wa + dt * h[0];
        b->wj[u] = wa + dt * h[2];
        b->st[u] = pst[u];
    }
#undef RVE__PAIR_QUADS
}
#endif

/* The contact law of len pairs with the same operations in every lane: its branches
   become selects, every condition is evaluated (& and |, not && and ||), and the selects
   pick between loads, constants and values the loop uses anyway (gcc does not turn a
   select whose arm holds arithmetic of its own into a vector select). A pair that adds
   nothing (apart, or removed now) gives exact zeros: its forces are selected to 0 before
   the products, and its geometry too where it is not finite. kn..fn point at the
   chunk's first pair; fs and fn are updated. */
RVE__KERNEL void rve__pairs_law(rve__pair_chunk *RVE__RESTRICT b, int len, const rve__law *RVE__RESTRICT w,
                           const double *RVE__RESTRICT kn, const double *RVE__RESTRICT kt,
                           const double *RVE__RESTRICT fmx, double *RVE__RESTRICT fsk, double *RVE__RESTRICT fnk)
{
    const double A0 = w->A0, A1 = w->A1, A2 = w->A2, A3 = w->A3, dt = w->dt, tanphi = w->tanphi, olim = w->olim;
    RVE__SIMD()
    for (int u = 0; u < len; u++) {
        const double lx = b->lx[u], ly = b->ly[u], d2 = b->d2[u], d = b->d[u], st = b->st[u];
        const double ri = b->ri[u], rj = b->rj[u], R = ri + rj;
        const bool touch = (st != 0) | !(d2 >= R * R); /* else apart and untouched */
        const double ov = R - d;
        const double inv = 1.0 / d, nx = lx * inv, ny = ly * inv, tx = -ny, ty = nx;
        const double ai = ri - 0.5 * ov, aj = rj - 0.5 * ov;
        const double dlx = A0 * lx + A1 * ly + dt * b->vx[u];
        const double dly = A2 * lx + A3 * ly + dt * b->vy[u];
        const double dut = tx * dlx + ty * dly - (ai * b->wi[u] + aj * b->wj[u]);
        const double fs_old = fsk[u], fn_old = fnk[u], fmax = fmx[u];
        const double fs_trial = (st != 0 ? fs_old : 0.0) - kt[u] * dut;
        const double fn = kn[u] * ov;
        const bool breaks = (st == 2) & ((-fn > fmax) | (fabs(fs_trial) > fmax + fn * tanphi));
        /* a frictional contact that opened, or a bond that broke while open, is removed */
        const bool open = ov <= 0;
        const bool live = touch & !((st == 1) & open) & !(breaks & open);
        const bool frictional = (st != 2) | breaks;
        const double lim = fn * tanphi, capped = fs_trial < 0 ? -lim : lim;
        const double fs = (frictional & (fabs(fs_trial) > lim)) ? capped : fs_trial;
        const double kept = frictional ? 1.0 : 2.0;
        b->state[u] = live ? kept : 0.0;
        fsk[u] = live ? fs : (touch ? 0.0 : fs_old);
        fnk[u] = live ? fn : (touch ? 0.0 : fn_old);
        const bool finite = !(d > DBL_MAX);
        const double fnm = live ? fn : 0.0, fsm = live ? fs : 0.0, ovm = live ? ov : -INFINITY;
        const double nxm = finite ? nx : 0.0, nym = finite ? ny : 0.0, lxm = finite ? lx : 0.0;
        const double lym = finite ? ly : 0.0, aim = finite ? ai : 0.0, ajm = finite ? aj : 0.0;
        const double fjx = fnm * nxm + fsm * -nym, fjy = fnm * nym + fsm * nxm; /* F_n n + F_t t */
        b->fx[u] = fjx;
        b->fy[u] = fjy;
        b->ti[u] = aim * fsm;
        b->tj[u] = -(ajm * fsm); /* negated: disc j's torque adds it */
        b->s0[u] = fjx * lxm;
        b->s1[u] = fjx * lym;
        b->s2[u] = fjy * lxm;
        b->s3[u] = fjy * lym;
        b->ov[u] = ovm - olim * R; /* no division in the hot loop */
    }
}

/* Offsets of j's periodic image for (kx, ky) in {-1, 0, 1}^2, x at 3 kx + ky + 4 and y 9
   further; -0 for the pair without image, since x + (-0) is x to the bit. */
RVE__KERNEL void rve__image_offsets(const rve_cell *c, double off[18])
{
    for (int a = -1; a <= 1; a++)
        for (int b = -1; b <= 1; b++) {
            off[3 * a + b + 4] = a || b ? c->s.h[0] * a + c->s.h[1] * b : -0.0;
            off[9 + 3 * a + b + 4] = a || b ? c->s.h[2] * a + c->s.h[3] * b : -0.0;
        }
}

/* The step's stress from the contact sums, its largest overlap and its bonds broken. */
RVE__KERNEL void rve__forces_finish(rve_cell *c, double s0, double s1, double s2, double s3, double ovmax, int broken)
{
    const double V = fabs(rve__det2(c->s.h)) * c->s.params.thickness;
    c->s.sigma_raw[0] = s0 / V; c->s.sigma_raw[1] = s1 / V;
    c->s.sigma_raw[2] = s2 / V; c->s.sigma_raw[3] = s3 / V;
    c->s.max_overlap = ovmax;
    c->s.n_broken += broken;
}

/* Contact forces at the current positions, the baseline's loop (AVX2 and AVX-512 run
   rve__forces_quads_body). A is the affine increment of this step
   (x -> (I + A) x), wa its spin; the tangential displacement increment of a contact
   is t . (A l + dt (v_j - v_i)) - (a_i dth_i + a_j dth_j) with lever arms a to the
   middle of the overlap, a_i + a_j = d, so a rigid rotation shears no contact.
   Per chunk of pairs: gather, the vector sqrt of the squared lengths, the contact law
   in vector loops, then a scalar loop adds the results into the discs and the stress in
   pair order, the order that makes the sums reproducible. The zeros of the pairs that
   add nothing change no sum: a sum that starts at +0 and only adds is never -0. */
RVE__KERNEL void rve__forces_body(rve_cell *c, const double A[4], double wa)
{
    const int n = c->s.n, np = c->s.n_pairs;
    const rve__law law = { A[0], A[1], A[2], A[3], c->s.dt, c->s.tanphi, c->s.params.overlap_limit };
    double *RVE__RESTRICT fx = c->fx, *RVE__RESTRICT fy = c->fy, *RVE__RESTRICT tq = c->tq;
    rve_pair_list *q = &c->pair;
    double off[18];
    rve__image_offsets(c, off);
    double s0 = 0, s1 = 0, s2 = 0, s3 = 0, ovmax = -INFINITY;
    int broken = 0;
    memset(fx, 0, sizeof(double) * (size_t)n);
    memset(fy, 0, sizeof(double) * (size_t)n);
    memset(tq, 0, sizeof(double) * (size_t)n);
    /* pairs are sorted by i: disc i's share is summed in registers and stored once */
    int icur = np > 0 ? q->i[0] : 0;
    double fxi = 0, fyi = 0, tqi = 0;
    rve__pair_chunk b;
    for (int k0 = 0; k0 < np; k0 += RVE__PAIR_CHUNK) {
        const int len = np - k0 < RVE__PAIR_CHUNK ? np - k0 : RVE__PAIR_CHUNK;
        rve__pairs_gather(c, k0, len, wa, off, &b);
        rve__sqrt_isa(RVE__ISA_BASE, b.d, b.d2, len);
        rve__pairs_law(&b, len, &law, q->kn + k0, q->kt + k0, q->fmax + k0, q->fs + k0, q->fn + k0);
        const int *pi = q->i + k0, *pj = q->j + k0;
        int *pst = q->state + k0;
        for (int u = 0; u < len; u++) {
            const int i = pi[u], j = pj[u], st = (int)b.state[u];
            if (i != icur) {
                fx[icur] += fxi; fy[icur] += fyi; tq[icur] += tqi;
                fxi = fyi = tqi = 0;
                icur = i;
            }
            fxi -= b.fx[u]; fyi -= b.fy[u]; tqi -= b.ti[u];
            fx[j] += b.fx[u]; fy[j] += b.fy[u]; tq[j] += b.tj[u];
            s0 -= b.s0[u]; s1 -= b.s1[u]; s2 -= b.s2[u]; s3 -= b.s3[u];
            ovmax = b.ov[u] > ovmax ? b.ov[u] : ovmax;
            broken += (pst[u] == 2) & (st != 2); /* a bond leaves state 2 only by breaking */
            pst[u] = st;
        }
    }
    if (np > 0) { fx[icur] += fxi; fy[icur] += fyi; tq[icur] += tqi; }
    rve__forces_finish(c, s0, s1, s2, s3, ovmax, broken);
}

#if RVE__QUADS
/* Disc i's record in the work array: x, y, vx, vy, om, r at 8 i. */
RVE__KERNEL void rve__write_record(rve_cell *c, int i)
{
    double *o = c->work + 8 * (size_t)i;
    o[0] = c->x[i]; o[1] = c->y[i]; o[2] = c->vx[i]; o[3] = c->vy[i]; o[4] = c->om[i]; o[5] = c->r[i];
}

/* rve__forces_body with quads, for AVX2 and AVX-512, whose gathers are slow: the discs
   gathered from their records in the work array (x, y, vx, vy, om, r at 8 i, one cache
   line a disc, written by the positions loop just before, or here after a rebuild or
   when called alone), and a pair's force and torques added as one quad (fx, fy, torque,
   -) into disc j's entry of the work array and into disc i's sum (the velocities that
   follow copy them out), its stress terms as one quad, the quads built four pairs at a
   time by transposes.
   Lane by lane the same operations in the same order: the same bits. */
RVE__KERNEL void rve__forces_quads_body(rve_cell *c, const double A[4], double wa, int isa)
{
    const int n = c->s.n, np = c->s.n_pairs;
    const rve__law law = { A[0], A[1], A[2], A[3], c->s.dt, c->s.tanphi, c->s.params.overlap_limit };
    rve_pair_list *q = &c->pair;
    double off[18];
    rve__image_offsets(c, off);
    /* the offsets as quads (x, y, -0, -0): the speeds' lanes add -0, which changes no bit */
    rve__quad offq[9];
    for (int e = 0; e < 9; e++) offq[e] = (rve__quad){ off[e], off[9 + e], -0.0, -0.0 };
    double *RVE__RESTRICT rec = c->work;
    if (!c->records_fresh)
        for (int i = 0; i < n; i++) rve__write_record(c, i);
    c->records_fresh = 0;
    double *RVE__RESTRICT w = c->work + 8 * (size_t)n; /* disc i's resultants at 4 i; the fourth lane is scratch */
    memset(w, 0, sizeof(double) * 4 * (size_t)n);
    const rve__quad zero = { 0, 0, 0, 0 };
    rve__quad sum_i = zero, stress = zero, ovmax4 = { -INFINITY, -INFINITY, -INFINITY, -INFINITY };
    double ovmax = -INFINITY;
    int broken = 0;
    int icur = np > 0 ? q->i[0] : 0;
    rve__pair_chunk b;
    /* one pair: f = (fx, fy, ti, -tj) of the force on j, s = its four stress terms */
#define RVE__ADD_PAIR(u, f, s)                                                                   \
    do {                                                                                         \
        const int i_ = pi[u], j_ = pj[u];                                                        \
        if (i_ != icur) {                                                                        \
            *(rve__quad *)(w + 4 * (size_t)icur) += sum_i;                                       \
            sum_i = zero;                                                                        \
            icur = i_;                                                                           \
        }                                                                                        \
        sum_i -= (f);                                                                            \
        *(rve__quad *)(w + 4 * (size_t)j_) += RVE__SHUFFLE((f), zero, 0, 1, 3, 4);               \
        stress -= (s);                                                                           \
    } while (0)
    for (int k0 = 0; k0 < np; k0 += RVE__PAIR_CHUNK) {
        const int len = np - k0 < RVE__PAIR_CHUNK ? np - k0 : RVE__PAIR_CHUNK;
        rve__pairs_gather_quads(c, rec, k0, len, wa, offq, &b);
        rve__sqrt_isa(isa, b.d, b.d2, len);
        rve__pairs_law(&b, len, &law, q->kn + k0, q->kt + k0, q->fmax + k0, q->fs + k0, q->fn + k0);
        const int *pi = q->i + k0, *pj = q->j + k0;
        int *pst = q->state + k0;
        int u = 0;
        for (; u + 4 <= len; u += 4) {
            rve__quad f0, f1, f2, f3, s0, s1, s2, s3;
            RVE__TRANSPOSE(*(const rve__quad *)(b.fx + u), *(const rve__quad *)(b.fy + u),
                           *(const rve__quad *)(b.ti + u), *(const rve__quad *)(b.tj + u), f0, f1, f2, f3);
            RVE__TRANSPOSE(*(const rve__quad *)(b.s0 + u), *(const rve__quad *)(b.s1 + u),
                           *(const rve__quad *)(b.s2 + u), *(const rve__quad *)(b.s3 + u), s0, s1, s2, s3);
            RVE__ADD_PAIR(u, f0, s0);
            RVE__ADD_PAIR(u + 1, f1, s1);
            RVE__ADD_PAIR(u + 2, f2, s2);
            RVE__ADD_PAIR(u + 3, f3, s3);
            /* the largest overlap (a max, exact in any order) and the states, four at a time */
            const rve__quad ov = *(const rve__quad *)(b.ov + u);
            ovmax4 = RVE__PICK(ov > ovmax4, ov, ovmax4);
            const rve__int4 st = __builtin_convertvector(*(const rve__quad *)(b.state + u), rve__int4);
            const rve__int4 was = *(const rve__int4 *)(pst + u), lost = (was == 2) & (st != 2);
            broken -= lost[0] + lost[1] + lost[2] + lost[3]; /* a bond leaves state 2 only by breaking */
            *(rve__int4 *)(pst + u) = st;
        }
        for (; u < len; u++) {
            const rve__quad f = { b.fx[u], b.fy[u], b.ti[u], b.tj[u] }, s = { b.s0[u], b.s1[u], b.s2[u], b.s3[u] };
            const int st = (int)b.state[u];
            RVE__ADD_PAIR(u, f, s);
            ovmax = b.ov[u] > ovmax ? b.ov[u] : ovmax;
            broken += (pst[u] == 2) & (st != 2);
            pst[u] = st;
        }
    }
#undef RVE__ADD_PAIR
    if (np > 0) *(rve__quad *)(w + 4 * (size_t)icur) += sum_i;
    c->resultants_in_work = 1; /* fx, fy, tq are written by the velocities (or rve__refresh) */
    for (int k = 0; k < 4; k++) ovmax = ovmax4[k] > ovmax ? ovmax4[k] : ovmax;
    rve__forces_finish(c, stress[0], stress[1], stress[2], stress[3], ovmax, broken);
}
#endif

/* One disc's leapfrog update with local damping (see below); returns its v^2, or +inf when
   v^2 + omega^2 is not finite. */
RVE__KERNEL double rve__disc_velocity(double fx, double fy, double tq, double minv, double iinv, double dt, double f_pos,
                                      double f_neg, double *RVE__RESTRICT vx, double *RVE__RESTRICT vy,
                                      double *RVE__RESTRICT om)
{
    const double hdt = 0.5 * dt;
    double ax = fx * minv, ay = fy * minv, aw = tq * iinv;
    double sx = ax * (*vx + hdt * ax), sy = ay * (*vy + hdt * ay), sw = aw * (*om + hdt * aw);
    double gx = sx < 0 ? f_neg : 1.0, gy = sy < 0 ? f_neg : 1.0, gw = sw < 0 ? f_neg : 1.0;
    ax *= sx > 0 ? f_pos : gx;
    ay *= sy > 0 ? f_pos : gy;
    aw *= sw > 0 ? f_pos : gw;
    double ux = *vx + dt * ax, uy = *vy + dt * ay, uw = *om + dt * aw;
    *vx = ux; *vy = uy; *om = uw;
    double v2 = ux * ux + uy * uy;
    return v2 + uw * uw <= DBL_MAX ? v2 : INFINITY;
}

/* Leapfrog update of the fluctuation velocities with local (non-viscous) damping:
   each force component is reduced by damping * |f| when it drives the motion and
   increased when it opposes it. The factor 1 - damping sign(s) is one of three
   constants picked by comparison (1 - al * (+-1 or 0) gives the same bits), so that the
   discs of a chunk go through one vector loop; the largest speed is taken after it
   (a max is exact in any order). Returns false when a speed is not finite. */
RVE__KERNEL bool rve__velocities_body(rve_cell *c)
{
    const int n = c->s.n;
    const double dt = c->s.dt, al = c->s.params.damping;
    const double f_pos = 1.0 - al, f_neg = 1.0 + al;
    double *RVE__RESTRICT vx = c->vx, *RVE__RESTRICT vy = c->vy, *RVE__RESTRICT om = c->om;
    const double *RVE__RESTRICT fx = c->fx, *RVE__RESTRICT fy = c->fy, *RVE__RESTRICT tq = c->tq;
    const double *RVE__RESTRICT minv = c->minv, *RVE__RESTRICT iinv = c->iinv;
    double m0 = 0, m1 = 0;
    for (int i0 = 0; i0 < n; i0 += RVE__CHUNK) {
        const int len = n - i0 < RVE__CHUNK ? n - i0 : RVE__CHUNK;
        double v2s[RVE__CHUNK]; /* v^2, or +inf when v^2 + omega^2 is not finite */
        RVE__SIMD()
        for (int u = 0; u < len; u++) {
            const int i = i0 + u;
            v2s[u] = rve__disc_velocity(fx[i], fy[i], tq[i], minv[i], iinv[i], dt, f_pos, f_neg, vx + i, vy + i, om + i);
        }
        int u = 0;
        for (; u + 1 < len; u += 2) {
            m0 = v2s[u] > m0 ? v2s[u] : m0;
            m1 = v2s[u + 1] > m1 ? v2s[u + 1] : m1;
        }
        if (u < len) m0 = v2s[u] > m0 ? v2s[u] : m0;
    }
    const double vmax2 = m0 > m1 ? m0 : m1;
    c->s.vmax = sqrt(vmax2);
    return vmax2 <= DBL_MAX;
}

#if RVE__QUADS
/* The resultants the quad forces left in the work array into fx, fy, tq. */
static void rve__resultants_out(rve_cell *c)
{
    const int n = c->s.n;
    const double *w = c->work + 8 * (size_t)n;
    for (int i = 0; i < n; i++) {
        c->fx[i] = w[4 * i];
        c->fy[i] = w[4 * i + 1];
        c->tq[i] = w[4 * i + 2];
    }
    c->resultants_in_work = 0;
}

/* The velocities of the AVX2 and AVX-512 step, four discs at a time: the forces'
   resultants are read from the work array (and written to fx, fy, tq on the way), then the
   same operations in the same order as rve__velocities_body; the selections as masks. */
RVE__KERNEL bool rve__velocities_quads_body(rve_cell *c)
{
    if (!c->resultants_in_work) return rve__velocities_body(c);
    const int n = c->s.n;
    const double dt = c->s.dt, al = c->s.params.damping, hdt = 0.5 * dt;
    const double f_pos = 1.0 - al, f_neg = 1.0 + al;
    double *RVE__RESTRICT vx = c->vx, *RVE__RESTRICT vy = c->vy, *RVE__RESTRICT om = c->om;
    double *RVE__RESTRICT fx = c->fx, *RVE__RESTRICT fy = c->fy, *RVE__RESTRICT tq = c->tq;
    const double *RVE__RESTRICT minv = c->minv, *RVE__RESTRICT iinv = c->iinv;
    const double *RVE__RESTRICT w = c->work + 8 * (size_t)n;
    const rve__quad one = { 1, 1, 1, 1 }, inf = { INFINITY, INFINITY, INFINITY, INFINITY };
    const rve__quad pos = { f_pos, f_pos, f_pos, f_pos }, neg = { f_neg, f_neg, f_neg, f_neg };
    const rve__quad big = { DBL_MAX, DBL_MAX, DBL_MAX, DBL_MAX };
    rve__quad m4 = { 0, 0, 0, 0 };
    int i = 0;
    for (; i + 4 <= n; i += 4) {
        rve__quad gx, gy, gw, unused;
        RVE__TRANSPOSE(*(const rve__quad *)(w + 4 * i), *(const rve__quad *)(w + 4 * i + 4),
                       *(const rve__quad *)(w + 4 * i + 8), *(const rve__quad *)(w + 4 * i + 12), gx, gy, gw, unused);
        (void)unused;
        *(rve__quad *)(fx + i) = gx;
        *(rve__quad *)(fy + i) = gy;
        *(rve__quad *)(tq + i) = gw;
        const rve__quad v0 = *(const rve__quad *)(vx + i), v1 = *(const rve__quad *)(vy + i), v2 = *(const rve__quad *)(om + i);
        rve__quad ax = gx * *(const rve__quad *)(minv + i), ay = gy * *(const rve__quad *)(minv + i);
        rve__quad aw = gw * *(const rve__quad *)(iinv + i);
        const rve__quad sx = ax * (v0 + hdt * ax), sy = ay * (v1 + hdt * ay), sw = aw * (v2 + hdt * aw);
        ax *= RVE__PICK(sx > 0, pos, RVE__PICK(sx < 0, neg, one));
        ay *= RVE__PICK(sy > 0, pos, RVE__PICK(sy < 0, neg, one));
        aw *= RVE__PICK(sw > 0, pos, RVE__PICK(sw < 0, neg, one));
        const rve__quad ux = v0 + dt * ax, uy = v1 + dt * ay, uw = v2 + dt * aw;
        *(rve__quad *)(vx + i) = ux;
        *(rve__quad *)(vy + i) = uy;
        *(rve__quad *)(om + i) = uw;
        const rve__quad q2 = ux * ux + uy * uy, v2s = RVE__PICK(q2 + uw * uw <= big, q2, inf);
        m4 = RVE__PICK(v2s > m4, v2s, m4);
    }
    double m = 0;
    for (int k = 0; k < 4; k++) m = m4[k] > m ? m4[k] : m;
    for (; i < n; i++) {
        fx[i] = w[4 * i];
        fy[i] = w[4 * i + 1];
        tq[i] = w[4 * i + 2];
        const double v2 = rve__disc_velocity(fx[i], fy[i], tq[i], minv[i], iinv[i], dt, f_pos, f_neg, vx + i, vy + i, om + i);
        m = v2 > m ? v2 : m;
    }
    c->resultants_in_work = 0;
    c->s.vmax = sqrt(m);
    return m <= DBL_MAX;
}
#endif

/* Positions: the affine map of the step plus the fluctuation travel; rotations. */
RVE__KERNEL void rve__positions_body(rve_cell *c, const double A[4], double wa)
{
    const int n = c->s.n;
    const double dt = c->s.dt, A0 = A[0], A1 = A[1], A2 = A[2], A3 = A[3];
    double *RVE__RESTRICT x = c->x, *RVE__RESTRICT y = c->y, *RVE__RESTRICT th = c->th;
    const double *RVE__RESTRICT vx = c->vx, *RVE__RESTRICT vy = c->vy, *RVE__RESTRICT om = c->om;
    RVE__SIMD()
    for (int i = 0; i < n; i++) {
        double xi = x[i], yi = y[i];
        x[i] = xi + A0 * xi + A1 * yi + dt * vx[i];
        y[i] = yi + A2 * xi + A3 * yi + dt * vy[i];
        th[i] += wa + dt * om[i];
    }
}

#if RVE__QUADS
/* The positions loop of the AVX2 and AVX-512 step, which also writes each disc's record
   (x, y, vx, vy, om, r at 8 i of work) for the forces that follow: the same operations in
   the same order as rve__positions_body, four discs at a time, so the forces need not read
   six arrays again. */
RVE__KERNEL void rve__positions_records_body(rve_cell *c, const double A[4], double wa)
{
    const int n = c->s.n;
    const double dt = c->s.dt, A0 = A[0], A1 = A[1], A2 = A[2], A3 = A[3];
    double *RVE__RESTRICT x = c->x, *RVE__RESTRICT y = c->y, *RVE__RESTRICT th = c->th;
    const double *RVE__RESTRICT vx = c->vx, *RVE__RESTRICT vy = c->vy, *RVE__RESTRICT om = c->om;
    const double *RVE__RESTRICT r = c->r;
    double *RVE__RESTRICT rec = c->work;
    const rve__quad zero = { 0, 0, 0, 0 };
    int i = 0;
    for (; i + 4 <= n; i += 4) {
        const rve__quad xi = *(const rve__quad *)(x + i), yi = *(const rve__quad *)(y + i);
        const rve__quad ui = *(const rve__quad *)(vx + i), vi = *(const rve__quad *)(vy + i);
        const rve__quad wi = *(const rve__quad *)(om + i), ri = *(const rve__quad *)(r + i);
        const rve__quad xn = xi + A0 * xi + A1 * yi + dt * ui, yn = yi + A2 * xi + A3 * yi + dt * vi;
        *(rve__quad *)(x + i) = xn;
        *(rve__quad *)(y + i) = yn;
        *(rve__quad *)(th + i) += wa + dt * wi;
        rve__quad p0, p1, p2, p3, q0, q1, q2, q3;
        RVE__TRANSPOSE(xn, yn, ui, vi, p0, p1, p2, p3);
        RVE__TRANSPOSE(wi, ri, zero, zero, q0, q1, q2, q3);
        double *o = rec + 8 * (size_t)i;
        *(rve__quad *)o = p0;
        *(rve__quad *)(o + 4) = q0;
        *(rve__quad *)(o + 8) = p1;
        *(rve__quad *)(o + 12) = q1;
        *(rve__quad *)(o + 16) = p2;
        *(rve__quad *)(o + 20) = q2;
        *(rve__quad *)(o + 24) = p3;
        *(rve__quad *)(o + 28) = q3;
    }
    for (; i < n; i++) {
        const double xi = x[i], yi = y[i];
        x[i] = xi + A0 * xi + A1 * yi + dt * vx[i];
        y[i] = yi + A2 * xi + A3 * yi + dt * vy[i];
        th[i] += wa + dt * om[i];
        rve__write_record(c, i);
    }
    c->records_fresh = 1;
}
#endif

/* ---- the contact tangent --------------------------------------------------------------- */
/* A chunk of pairs on its way through the tangent: branch vector, its squared length
   and length (0, 1 and 1 where the pair is no contact); normal, force vector, the
   products of the forces with n and t, -k_n d and -k_t d; the 16 terms. */
typedef struct rve__tangent_chunk {
    double l0[RVE__TANGENT_CHUNK], l1[RVE__TANGENT_CHUNK], d2[RVE__TANGENT_CHUNK], d[RVE__TANGENT_CHUNK];
    double n0[RVE__TANGENT_CHUNK], n1[RVE__TANGENT_CHUNK], f0[RVE__TANGENT_CHUNK], f1[RVE__TANGENT_CHUNK];
    double fnt0[RVE__TANGENT_CHUNK], fnt1[RVE__TANGENT_CHUNK], fsn0[RVE__TANGENT_CHUNK], fsn1[RVE__TANGENT_CHUNK];
    double mknd[RVE__TANGENT_CHUNK], mktd[RVE__TANGENT_CHUNK];
    double term[16][RVE__TANGENT_CHUNK]; /* [4 (2a + b) + 2k + l][pair] */
} rve__tangent_chunk;

/* The four terms (a, b) of d sigma_ab / d G_kl of len pairs, -1/V times each contact's
   part (the spin w of G turns the tangential spring); one loop per (k, l) keeps the
   vectors in registers. The first form added f_a l_l where b = k and +0 elsewhere;
   +0 only turns -0 into +0, which the sums treat alike (they are never -0). */
RVE__KERNEL void rve__tangent_terms(rve__tangent_chunk *RVE__RESTRICT b, int len, int kk, int ll, double V)
{
    const double w = (kk == 1 && ll == 0) ? 0.5 : ((kk == 0 && ll == 1) ? -0.5 : 0.0);
    const int e = 2 * kk + ll;
    double *RVE__RESTRICT o00 = b->term[e], *RVE__RESTRICT o01 = b->term[4 + e];
    double *RVE__RESTRICT o10 = b->term[8 + e], *RVE__RESTRICT o11 = b->term[12 + e];
    RVE__SIMD()
    for (int u = 0; u < len; u++) {
        /* components by index (kk, ll are constants once inlined); t = (-n1, n0) */
        const double n0 = b->n0[u], n1 = b->n1[u], l0 = b->l0[u], l1 = b->l1[u];
        const double nk = kk ? n1 : n0, nl = ll ? n1 : n0, tk = kk ? n0 : -n1, lll = ll ? l1 : l0;
        const double dFn = b->mknd[u] * nk * nl;
        const double tGn = tk * nl;
        const double dfs = b->mktd[u] * (tGn - w);
        /* dF_a = dFn n_a + F_n t_a tGn + dfs t_a - F_s n_a tGn, for a = 0 and 1 */
        const double dfa0 = dFn * n0 + b->fnt0[u] * tGn + dfs * -n1 - b->fsn0[u] * tGn;
        const double dfa1 = dFn * n1 + b->fnt1[u] * tGn + dfs * n0 - b->fsn1[u] * tGn;
        const double g0 = b->f0[u] * lll, g1 = b->f1[u] * lll; /* f_a l_l */
        o00[u] = (kk == 0 ? dfa0 * l0 + g0 : dfa0 * l0) / V;
        o01[u] = (kk == 1 ? dfa0 * l1 + g0 : dfa0 * l1) / V;
        o10[u] = (kk == 0 ? dfa1 * l0 + g1 : dfa1 * l0) / V;
        o11[u] = (kk == 1 ? dfa1 * l1 + g1 : dfa1 * l1) / V;
    }
}

/* The contacts' sum of the affine tangent, DG[4 (2a + b) + 2k + l] = d sigma_ab / d G_kl
   without the change of volume. Per chunk of pairs: branch vectors and their lengths,
   the 16 terms in vector loops, then the sums in pair order. A pair that is no contact
   (state 0 or length 0) gets the branch vector 0 and length 1: its n, t and f are 0,
   so its terms are +-0 and change no sum. The divisions (16 per contact) set much of
   the pace. */
RVE__KERNEL void rve__tangent_body(const rve_cell *c, double DG[16], int isa)
{
    const double *h = c->s.h, V = fabs(rve__det2(h)) * c->s.params.thickness;
    const rve_pair_list *q = &c->pair;
    const int np = c->s.n_pairs;
    /* j's image is offset by h (kx, ky), computed per pair: cheaper than a table's gather */
    const double h0 = h[0], h1 = h[1], h2 = h[2], h3 = h[3];
    /* the 16 sums, entries 4g..4g+3 in acc[g]: four vectors of four in registers where
       the compiler has vector types (lane by lane, the same subtractions; sixteen scalars
       would be packed into vectors by the compiler anyway, but kept in memory) */
#if defined(__GNUC__) || defined(__clang__)
    typedef double rve__v4 __attribute__((vector_size(32)));
    rve__v4 acc[4] = { { 0, 0, 0, 0 }, { 0, 0, 0, 0 }, { 0, 0, 0, 0 }, { 0, 0, 0, 0 } };
#define RVE__ACC(g, u) (acc[g] -= (rve__v4){ b.term[4 * (g)][u], b.term[4 * (g) + 1][u], b.term[4 * (g) + 2][u], b.term[4 * (g) + 3][u] })
#else
    double acc[4][4] = { { 0 } };
#define RVE__ACC(g, u) (acc[g][0] -= b.term[4 * (g)][u], acc[g][1] -= b.term[4 * (g) + 1][u], acc[g][2] -= b.term[4 * (g) + 2][u], acc[g][3] -= b.term[4 * (g) + 3][u])
#endif
    rve__tangent_chunk b;
    for (int k0 = 0; k0 < np; k0 += RVE__TANGENT_CHUNK) {
        const int len = np - k0 < RVE__TANGENT_CHUNK ? np - k0 : RVE__TANGENT_CHUNK;
        const int *RVE__RESTRICT pi = q->i + k0, *RVE__RESTRICT pj = q->j + k0;
        const int *RVE__RESTRICT pkx = q->kx + k0, *RVE__RESTRICT pky = q->ky + k0, *RVE__RESTRICT pst = q->state + k0;
        const double *RVE__RESTRICT x = c->x, *RVE__RESTRICT y = c->y;
        const double *RVE__RESTRICT kn = q->kn + k0, *RVE__RESTRICT kt = q->kt + k0;
        const double *RVE__RESTRICT pfn = q->fn + k0, *RVE__RESTRICT pfs = q->fs + k0;
        RVE__SIMD()
        for (int u = 0; u < len; u++) {
            const int i = pi[u], j = pj[u], kx = pkx[u], ky = pky[u];
            const double st = pst[u];
            const double ofx = h0 * kx + h1 * ky, ofy = h2 * kx + h3 * ky;
            const double l0 = x[j] + ofx - x[i], l1 = y[j] + ofy - y[i], d2 = l0 * l0 + l1 * l1;
            const bool contact = (st != 0) & (d2 > 0); /* d > 0 */
            b.l0[u] = contact ? l0 : 0.0;
            b.l1[u] = contact ? l1 : 0.0;
            b.d2[u] = contact ? d2 : 1.0;
        }
        rve__sqrt_isa(isa, b.d, b.d2, len);
        RVE__SIMD()
        for (int u = 0; u < len; u++) {
            const double d = b.d[u], fn = pfn[u], fs = pfs[u];
            const double n0 = b.l0[u] / d, n1 = b.l1[u] / d;
            b.n0[u] = n0;
            b.n1[u] = n1;
            b.f0[u] = fn * n0 + fs * -n1; /* F_n n + F_t t */
            b.f1[u] = fn * n1 + fs * n0;
            b.fnt0[u] = fn * -n1;
            b.fnt1[u] = fn * n0;
            b.fsn0[u] = fs * n0;
            b.fsn1[u] = fs * n1;
            b.mknd[u] = -kn[u] * d;
            b.mktd[u] = -kt[u] * d;
        }
        rve__tangent_terms(&b, len, 0, 0, V);
        rve__tangent_terms(&b, len, 0, 1, V);
        rve__tangent_terms(&b, len, 1, 0, V);
        rve__tangent_terms(&b, len, 1, 1, V);
        int u = 0;
#if RVE__QUADS
        /* AVX2, AVX-512: a group's four terms of four pairs as quads, transposed into one quad
           a pair; each group's sum still takes the pairs in order */
        if (isa != RVE__ISA_BASE)
            for (; u + 4 <= len; u += 4) {
#define RVE__ACC4(g)                                                                                       \
    do {                                                                                                   \
        rve__quad q0, q1, q2, q3;                                                                          \
        RVE__TRANSPOSE(*(const rve__quad *)(b.term[4 * (g)] + u), *(const rve__quad *)(b.term[4 * (g) + 1] + u), \
                       *(const rve__quad *)(b.term[4 * (g) + 2] + u), *(const rve__quad *)(b.term[4 * (g) + 3] + u), \
                       q0, q1, q2, q3);                                                                    \
        acc[g] -= q0;                                                                                      \
        acc[g] -= q1;                                                                                      \
        acc[g] -= q2;                                                                                      \
        acc[g] -= q3;                                                                                      \
    } while (0)
                RVE__ACC4(0);
                RVE__ACC4(1);
                RVE__ACC4(2);
                RVE__ACC4(3);
#undef RVE__ACC4
            }
#endif
        for (; u < len; u++) {
            RVE__ACC(0, u);
            RVE__ACC(1, u);
            RVE__ACC(2, u);
            RVE__ACC(3, u);
        }
    }
#undef RVE__ACC
    for (int g = 0; g < 4; g++)
        for (int k = 0; k < 4; k++) DG[4 * g + k] = acc[g][k];
}

/* The step's loops for each instruction set. */
static void rve__positions_base(rve_cell *c, const double A[4], double wa) { rve__positions_body(c, A, wa); }
static void rve__forces_base(rve_cell *c, const double A[4], double wa) { rve__forces_body(c, A, wa); }
static bool rve__velocities_base(rve_cell *c) { return rve__velocities_body(c); }
static void rve__tangent_base(const rve_cell *c, double DG[16]) { rve__tangent_body(c, DG, RVE__ISA_BASE); }
#if RVE__DISPATCH
RVE__AVX2 static void rve__positions_avx2(rve_cell *c, const double A[4], double wa) { rve__positions_records_body(c, A, wa); }
RVE__AVX2 static void rve__forces_avx2(rve_cell *c, const double A[4], double wa) { rve__forces_quads_body(c, A, wa, RVE__ISA_AVX2); }
RVE__AVX2 static bool rve__velocities_avx2(rve_cell *c) { return rve__velocities_quads_body(c); }
RVE__AVX2 static void rve__tangent_avx2(const rve_cell *c, double DG[16]) { rve__tangent_body(c, DG, RVE__ISA_AVX2); }
/* AVX-512 runs the AVX2 step's record and quad loops (its own 8-lane loops of the baseline
   form took about 1.45x as long), the contact law's vector loops eight pairs wide */
RVE__AVX512 static void rve__positions_avx512(rve_cell *c, const double A[4], double wa) { rve__positions_records_body(c, A, wa); }
RVE__AVX512 static void rve__forces_avx512(rve_cell *c, const double A[4], double wa) { rve__forces_quads_body(c, A, wa, RVE__ISA_AVX512); }
RVE__AVX512 static bool rve__velocities_avx512(rve_cell *c) { return rve__velocities_quads_body(c); }
RVE__AVX512 static void rve__tangent_avx512(const rve_cell *c, double DG[16]) { rve__tangent_body(c, DG, RVE__ISA_AVX512); }

/* True when a * b + c is rounded twice in AVX-512 code of this file (no contraction into
   a fused multiply-add, which would change the bits): (1 + 2^-30)(1 - 2^-30) - 1 is
   -2^-60 fused and 0 rounded twice. */
RVE__AVX512 static bool rve__avx512_unfused(void)
{
    volatile double va = 1 + 0x1p-30, vb = 1 - 0x1p-30, vc = -1;
    double a = va, b = vb, c = vc;
    return a * b + c == 0.0;
}
#endif

typedef struct rve__kernels {
    void (*positions)(rve_cell *, const double *, double);
    void (*forces)(rve_cell *, const double *, double);
    bool (*velocities)(rve_cell *);
    void (*tangent)(const rve_cell *, double *);
    int (*band_cholesky)(double *, const double *, int, int, bool, int *);
    void (*band_solve)(const double *, int, int, double *);
} rve__kernels;

/* The relaxed tangent's banded Cholesky factorisation and solve, per instruction set
   (below, with the relaxed tangent). */
static int rve__band_cholesky_base(double *band, const double *diag, int nd, int hb, bool geometric, int *n_fixed);
static void rve__band_solve_base(const double *band, int nd, int hb, double *x);
#if RVE__DISPATCH
RVE__AVX2 static int rve__band_cholesky_avx2(double *band, const double *diag, int nd, int hb, bool geometric, int *n_fixed);
RVE__AVX2 static void rve__band_solve_avx2(const double *band, int nd, int hb, double *x);
RVE__AVX512 static int rve__band_cholesky_avx512(double *band, const double *diag, int nd, int hb, bool geometric, int *n_fixed);
RVE__AVX512 static void rve__band_solve_avx512(const double *band, int nd, int hb, double *x);
#endif

/* The widest instruction set the processor runs, within c->simd: RVE_SIMD_BASELINE,
   _AVX2 or _AVX512. */
static int rve__simd_level(const rve_cell *c)
{
#if RVE__DISPATCH
    if (c->simd != RVE_SIMD_BASELINE && c->simd != RVE_SIMD_AVX2 && __builtin_cpu_supports("avx512f") &&
        __builtin_cpu_supports("avx512dq") && __builtin_cpu_supports("avx512vl") && rve__avx512_unfused())
        return RVE_SIMD_AVX512;
    if (c->simd != RVE_SIMD_BASELINE && __builtin_cpu_supports("avx2")) return RVE_SIMD_AVX2;
#else
    (void)c;
#endif
    return RVE_SIMD_BASELINE;
}

static rve__kernels rve__kernels_for(const rve_cell *c)
{
    rve__kernels k = { rve__positions_base, rve__forces_base, rve__velocities_base, rve__tangent_base,
                       rve__band_cholesky_base, rve__band_solve_base };
#if RVE__DISPATCH
    const int level = rve__simd_level(c);
    if (level == RVE_SIMD_AVX512) {
        rve__kernels w = { rve__positions_avx512, rve__forces_avx512, rve__velocities_avx512, rve__tangent_avx512,
                           rve__band_cholesky_avx512, rve__band_solve_avx512 };
        return w;
    }
    if (level == RVE_SIMD_AVX2) {
        rve__kernels w = { rve__positions_avx2, rve__forces_avx2, rve__velocities_avx2, rve__tangent_avx2,
                           rve__band_cholesky_avx2, rve__band_solve_avx2 };
        return w;
    }
#else
    (void)c;
#endif
    return k;
}

/* Servo stiffness estimate d sigma_aa / d H_aa from the contact springs. */
static void rve__servo_stiffness(const rve_cell *c, double K[4])
{
    const double *h = c->s.h;
    const rve_pair_list *q = &c->pair;
    double k0 = 0, k3 = 0, k1 = 0;
    for (int k = 0; k < c->s.n_pairs; k++) {
        if (!q->state[k]) continue;
        double ox = h[0] * q->kx[k] + h[1] * q->ky[k], oy = h[2] * q->kx[k] + h[3] * q->ky[k];
        double lx = c->x[q->j[k]] + ox - c->x[q->i[k]], ly = c->y[q->j[k]] + oy - c->y[q->i[k]];
        double d2 = lx * lx + ly * ly;
        if (d2 <= 0) continue;
        double nx2 = lx * lx / d2, ny2 = ly * ly / d2, kn = q->kn[k], kt = q->kt[k];
        k0 += lx * lx * (kn * nx2 + kt * ny2);
        k3 += ly * ly * (kn * ny2 + kt * nx2);
        k1 += (kn * nx2 * ny2 + 0.25 * kt * (nx2 - ny2) * (nx2 - ny2)) * d2;
    }
    double V = fabs(rve__det2(h)) * c->s.params.thickness;
    K[0] = k0 / V; K[3] = k3 / V; K[1] = K[2] = 2.0 * k1 / V;
}

/* Largest overlap / (r1 + r2) over the contacts (from F_n = k_n overlap). */
static double rve__max_overlap(const rve_cell *c)
{
    const rve_pair_list *q = &c->pair;
    double m = 0;
    for (int k = 0; k < c->s.n_pairs; k++) {
        if (!q->state[k] || !(q->kn[k] > 0)) continue;
        double o = q->fn[k] / q->kn[k] / (c->r[q->i[k]] + c->r[q->j[k]]);
        if (o > m) m = o;
    }
    return m;
}

typedef struct rve__drive {
    double dH[4];
    int servo[4];
    double target[4];
    double max_rate, gain;
} rve__drive;

static rve_status rve__run(rve_cell *c, const rve__drive *dv, int n_steps, rve_error *err)
{
    double H0[4], Hs[4], K[4] = { 0, 0, 0, 0 };
    int any_servo = dv->servo[0] || dv->servo[1] || dv->servo[2] || dv->servo[3];
    const rve__kernels kern = rve__kernels_for(c);
    memcpy(H0, c->s.H, sizeof H0);
    memcpy(Hs, c->s.H, sizeof Hs);
    for (int k = 0; k < n_steps; k++) {
        double Hn[4], hn[4], hi[4], A[4];
        if (any_servo && k % 50 == 0) rve__servo_stiffness(c, K);
        for (int a = 0; a < 4; a++) {
            if (!dv->servo[a]) Hn[a] = H0[a] + dv->dH[a] * ((double)(k + 1) / (double)n_steps);
            else Hn[a] = Hs[a];
        }
        if (any_servo) {
            double sig[4];
            rve_cell_stress(c, sig);
            for (int a = 0; a < 4; a += 3) {
                if (!dv->servo[a]) continue;
                double rate = K[a] > 0 ? dv->gain * (dv->target[a] - sig[a]) / K[a]
                                       : (dv->target[a] - sig[a] > 0 ? dv->max_rate : -dv->max_rate);
                if (rate > dv->max_rate) rate = dv->max_rate;
                if (rate < -dv->max_rate) rate = -dv->max_rate;
                Hn[a] = Hs[a] + rate;
            }
            if (dv->servo[1] || dv->servo[2]) {
                double e = dv->target[1] - 0.5 * (sig[1] + sig[2]);
                double rate = K[1] > 0 ? dv->gain * e / K[1] : (e > 0 ? dv->max_rate : -dv->max_rate);
                if (rate > dv->max_rate) rate = dv->max_rate;
                if (rate < -dv->max_rate) rate = -dv->max_rate;
                Hn[1] = Hs[1] + 0.5 * rate;
                Hn[2] = Hs[2] + 0.5 * rate;
            }
        }
        memcpy(Hs, Hn, sizeof Hs);
        double F[4] = { 1 + Hn[0], Hn[1], Hn[2], 1 + Hn[3] };
        rve__mul2(F, c->s.h_ref, hn);
        rve__inv2(c->s.h, hi);
        rve__mul2(hn, hi, A);
        A[0] -= 1.0; A[3] -= 1.0;
        const double wa = 0.5 * (A[2] - A[1]), dt = c->s.dt;
        if (!(rve__det2(hn) > 0))
            return rve__fail(err, RVE_ERR_DIVERGED, "step %lld: cell matrix det = %g m^2: the cell inverted", c->s.steps, rve__det2(hn));
        kern.positions(c, A, wa);
        memcpy(c->s.h, hn, sizeof hn);
        memcpy(c->s.H, Hn, sizeof Hn);
        c->s.disp_bound += dt * c->s.vmax;
        if (rve__need_rebuild(c)) {
            c->records_fresh = 0; /* a rebuild may move and renumber discs */
            rve_status st = rve__rebuild(c, err);
            if (st) return st;
        }
        kern.forces(c, A, wa);
        bool vok = kern.velocities(c);
        c->s.steps++;
        c->s.time += dt;
        const double *sg = c->s.sigma_raw;
        if (!vok || !isfinite(sg[0] + sg[1] + sg[2] + sg[3]))
            return rve__fail(err, RVE_ERR_DIVERGED, "step %lld: non-finite %s", c->s.steps, vok ? "stress" : "disc velocity");
        if (c->s.max_overlap > 0)
            return rve__fail(err, RVE_ERR_DIVERGED, "step %lld: overlap %.3g of r1 + r2 exceeds params.overlap_limit = %.3g", c->s.steps, rve__max_overlap(c), c->s.params.overlap_limit);
    }
    return RVE_OK;
}

static rve_status rve__check_cell(const rve_cell *c, rve_error *err)
{
    if (!c || !c->block || c->s.n <= 0) return rve__fail(err, RVE_ERR_BAD_ARG, "cell: not initialised");
    return RVE_OK;
}

static int rve__count_contacts(const rve_cell *c, int *bonds)
{
    int nc = 0, nb = 0;
    for (int k = 0; k < c->s.n_pairs; k++) {
        nc += c->pair.state[k] != 0;
        nb += c->pair.state[k] == 2;
    }
    if (bonds) *bonds = nb;
    return nc;
}

/* ---- construction -------------------------------------------------------------------- */
static void rve__commit(rve_cell *cell, rve_cell *tmp)
{
    rve_log_fn lg = tmp->log;
    void *lu = tmp->log_user;
    rve_cell_free(cell);
    *cell = *tmp;
    cell->log = lg;
    cell->log_user = lu;
    memset(tmp, 0, sizeof *tmp);
}

/* Forces at the present positions without motion (history unchanged for pairs at rest). */
static void rve__refresh(rve_cell *c)
{
    const double A0[4] = { 0, 0, 0, 0 };
    rve__kernels_for(c).forces(c, A0, 0.0);
#if RVE__QUADS
    if (c->resultants_in_work) rve__resultants_out(c);
#endif
}

/* Fill a freshly allocated cell t (arrays for n discs) from discs and listed contacts. */
static rve_status rve__setup(rve_cell *t, const rve_params *p, const double h[4], int n,
                             const double *x, const double *y, const double *r,
                             int n_contacts, const int *ci, const int *cj, const int *bonded,
                             double tanphi, rve_error *err)
{
    t->s.params = *p;
    t->s.params.log = NULL;
    t->s.params.log_user = NULL;
    t->log = p->log;
    t->log_user = p->log_user;
    t->s.n = n;
    memcpy(t->s.h, h, sizeof t->s.h);
    memcpy(t->s.h_ref, h, sizeof t->s.h);
    memcpy(t->s.h_nb, h, sizeof t->s.h);
    t->s.tanphi = tanphi;
    memcpy(t->x, x, sizeof(double) * (size_t)n);
    memcpy(t->y, y, sizeof(double) * (size_t)n);
    memcpy(t->r, r, sizeof(double) * (size_t)n);
    rve__masses(t);
    /* listed contacts enter as the "old" list so that the rebuild keeps them */
    rve_pair *rec = n_contacts > 0 ? (rve_pair *)RVE_MALLOC(sizeof(rve_pair) * (size_t)n_contacts) : NULL;
    if (n_contacts > 0 && !rec) return rve__fail(err, RVE_ERR_NO_MEMORY, "%d listed contacts", n_contacts);
    for (int k = 0; k < n_contacts; k++) {
        rve_pair *q = &rec[k];
        memset(q, 0, sizeof *q);
        q->i = ci[k] < cj[k] ? ci[k] : cj[k];
        q->j = ci[k] < cj[k] ? cj[k] : ci[k];
        q->state = (bonded && bonded[k]) ? 2 : 1;
    }
    if (n_contacts > 0) qsort(rec, (size_t)n_contacts, sizeof(rve_pair), rve__pair_cmp);
    int u = 0;
    for (int k = 0; k < n_contacts; k++) {
        if (u > 0 && rve__pair_cmp(&rec[u - 1], &rec[k]) == 0) {
            if (rec[k].state > rec[u - 1].state) rec[u - 1].state = rec[k].state;
            continue;
        }
        rec[u++] = rec[k];
    }
    for (int k = 0; k < u; k++) {
        rve__pair_put(&t->pair, k, &rec[k]);
        rve__pair_constants(t, &t->pair, k);
    }
    if (rec) RVE_FREE(rec);
    t->s.n_pairs = u;
    rve_status st = rve__rebuild(t, err);
    if (st == RVE_ERR_DIVERGED) {
        /* at construction a too-small cell is the caller's argument, not a blow-up */
        if (err) err->code = RVE_ERR_BAD_ARG;
        return RVE_ERR_BAD_ARG;
    }
    if (st) return st;
    rve__refresh(t);
    rve_cell_set_reference(t);
    return RVE_OK;
}

static rve_status rve__check_h(const double h[4], rve_error *err)
{
    RVE__REQ(h, "h: NULL pointer");
    for (int a = 0; a < 4; a++) RVE__REQ(isfinite(h[a]), "h[%d] = %g m: must be finite", a, h[a]);
    RVE__REQ(rve__det2(h) > 0 && isfinite(rve__det2(h)), "cell matrix det = %g m^2: must be finite and > 0 (columns are the cell vectors, right-handed)", rve__det2(h));
    return RVE_OK;
}

/* ---- images ---------------------------------------------------------------------------- */
typedef struct rve__header {
    uint64_t magic;
    uint32_t version, header_bytes, core_bytes, pair_bytes;
    int32_t n, n_pairs;
    uint64_t total;
    uint64_t checksum;
} rve__header;

/* 64-bit checksum over bytes, word at a time (fast enough for every Newton restore). */
static uint64_t rve__checksum(const unsigned char *p, size_t len)
{
    uint64_t h = 0x84222325cbf29ce4ull;
    size_t k = 0;
    for (; k + 8 <= len; k += 8) {
        uint64_t w;
        memcpy(&w, p + k, 8);
        h = (h ^ w) * 0x100000001b3ull;
        h ^= h >> 29;
    }
    for (; k < len; k++) h = (h ^ p[k]) * 0x100000001b3ull;
    return h ^ (h >> 32);
}

/* ---- packing preparation --------------------------------------------------------------- */
/* Keep the discs with keep[i] != 0: a new cell with exact-sized arrays, pairs remapped
   (the index map is monotonic, so the pair order stays sorted). */
static rve_status rve__keep(rve_cell *c, const unsigned char *keep, rve_error *err)
{
    int n = c->s.n, m = 0;
    int *map = (int *)RVE_MALLOC(sizeof(int) * (size_t)n);
    if (!map) return rve__fail(err, RVE_ERR_NO_MEMORY, "remove discs: %d indices", n);
    for (int i = 0; i < n; i++) map[i] = keep[i] ? m++ : -1;
    if (m < 1) { RVE_FREE(map); return rve__fail(err, RVE_ERR_NOT_CONVERGED, "remove discs: no disc left"); }
    rve_cell t;
    memset(&t, 0, sizeof t);
    rve_status st = rve__alloc(&t, m, c->pair.cap, err);
    if (st) { RVE_FREE(map); return st; }
    t.s = c->s;
    t.s.n = m;
    t.log = c->log;
    t.log_user = c->log_user;
    double *src[RVE__DISC_ARRAYS] = { c->x, c->y, c->th, c->vx, c->vy, c->om, c->fx, c->fy, c->tq, c->r, c->minv, c->iinv };
    double *dst[RVE__DISC_ARRAYS] = { t.x, t.y, t.th, t.vx, t.vy, t.om, t.fx, t.fy, t.tq, t.r, t.minv, t.iinv };
    for (int a = 0; a < RVE__DISC_ARRAYS; a++)
        for (int i = 0; i < n; i++)
            if (map[i] >= 0) dst[a][map[i]] = src[a][i];
    int np = 0;
    for (int k = 0; k < c->s.n_pairs; k++) {
        if (map[c->pair.i[k]] < 0 || map[c->pair.j[k]] < 0) continue;
        rve__pairs_copy(&t.pair, np, &c->pair, k, 1);
        t.pair.i[np] = map[c->pair.i[k]];
        t.pair.j[np] = map[c->pair.j[k]];
        np++;
    }
    t.s.n_pairs = np;
    RVE_FREE(map);
    rve__masses(&t);
    rve__commit(c, &t);
    return RVE_OK;
}

/* Servo both normal stresses to -pressure (shear strain held) until the stress is
   within tol * max(pressure, scale) and the unbalanced-force ratio below ub; steps in
   chunks. scale (Pa) is the absolute stress level that makes a zero pressure reachable:
   a bonded skeleton can sit at 0 Pa, and a tolerance relative to 0 would be 0. */
static rve_status rve__iso_servo(rve_cell *c, double pressure, double scale, double max_rate, double tol,
                                 double ub, int max_steps, const char *stage, rve_error *err)
{
    rve_control ctl;
    memset(&ctl, 0, sizeof ctl);
    ctl.servo[0] = ctl.servo[3] = 1;
    ctl.stress[0] = ctl.stress[3] = -pressure;
    ctl.max_rate = max_rate;
    ctl.gain = 0.2;
    const int chunk = 500;
    for (int done = 0; done < max_steps; done += chunk) {
        rve_status st = rve_cell_deform_mixed(c, &ctl, chunk, err);
        if (st) return st;
        rve_info in;
        rve_cell_info(c, &in);
        double e0 = fabs(in.stress[0] + pressure), e3 = fabs(in.stress[3] + pressure);
        if ((done / chunk) % 20 == 0)
            rve__log(c, "%s: step %d, stress %.4g %.4g MPa, porosity %.4f, unbalanced %.3g, z %.3f",
                     stage, done + chunk, in.stress[0] * 1e-6, in.stress[3] * 1e-6, in.porosity, in.unbalanced, in.coordination);
        double allowed = tol * fmax(pressure, scale);
        if (e0 < allowed && e3 < allowed && in.unbalanced < ub && in.n_contacts > 0) {
            rve__log(c, "%s: converged after %d steps, stress %.4g %.4g MPa, porosity %.4f, unbalanced %.3g, z %.3f",
                     stage, done + chunk, in.stress[0] * 1e-6, in.stress[3] * 1e-6, in.porosity, in.unbalanced, in.coordination);
            return RVE_OK;
        }
    }
    return rve__fail(err, RVE_ERR_NOT_CONVERGED, "%s: no equilibrium at %g Pa within params.max_steps = %d steps", stage, pressure, max_steps);
}

/* The confinement stage of the preparation: both normal stresses within 0.5 % of the
   pressure, or, at a small or zero pressure, of the compaction's stress level at the
   cell's thickness (rve__confine_scale). */
static double rve__confine_scale(const rve_cell *c)
{
    return c->s.params.packing_pressure * RVE__PREP_THICKNESS / c->s.params.thickness;
}

static rve_status rve__confine_stage(rve_cell *c, double pressure, rve_error *err)
{
    return rve__iso_servo(c, pressure, rve__confine_scale(c), 2e-5, 0.005, 0.01, c->s.params.max_steps, "confinement", err);
}

/* ===== public definitions, in declaration order ===================================== */
/* ---- helpers ------------------------------------------------------------------- */
RVE_API const char *rve_status_name(rve_status code)
{
    if ((int)code < 0 || code >= RVE_STATUS_COUNT) return "RVE_UNKNOWN_STATUS";
    return rve__status_names[code];
}

RVE_API void rve_params_default(rve_params *p)
{
    memset(p, 0, sizeof *p);
    p->radius_min = 0.2e-3;
    p->radius_max = 0.3e-3;
    p->density = 2650.0;
    p->friction = 35.0 * RVE__PI / 180.0;
    p->contact_modulus = 950e9;
    p->stiffness_ratio = 1.0;
    p->cohesion = 6.8e9;
    p->cohesion_factor = 1.0;
    p->thickness = 6.71e-3;
    p->damping = 0.2;
    p->dt_safety = 0.3;
    p->density_scaling = 1.0;
    p->skin = 0.0;
    p->overlap_limit = 0.1;
    p->seed = 6;
    p->n_particles = 800;
    p->n_large = -1;
    p->large_factor = 3.0;
    p->packing_friction = 0.0;
    p->packing_pressure = 1e6;
    p->confinement = 40e6;
    p->gas_porosity = 0.6;
    p->max_steps = 400000;
}

RVE_API rve_status rve_params_check(const rve_params *p, rve_error *err)
{
    RVE__REQ(p, "params: NULL pointer");
    RVE__REQ(isfinite(p->radius_min) && p->radius_min > 0, "params.radius_min = %g m: must be finite and > 0", p->radius_min);
    RVE__REQ(isfinite(p->radius_max) && p->radius_max >= p->radius_min, "params.radius_max = %g m: must be finite and >= radius_min = %g m", p->radius_max, p->radius_min);
    RVE__REQ(isfinite(p->density) && p->density > 0, "params.density = %g kg/m^3: must be finite and > 0", p->density);
    RVE__REQ(isfinite(p->friction) && p->friction >= 0 && p->friction < 0.5 * RVE__PI, "params.friction = %g rad: must be in [0, pi/2)", p->friction);
    RVE__REQ(isfinite(p->contact_modulus) && p->contact_modulus > 0, "params.contact_modulus = %g Pa: must be finite and > 0", p->contact_modulus);
    RVE__REQ(isfinite(p->stiffness_ratio) && p->stiffness_ratio >= 0, "params.stiffness_ratio = %g: must be finite and >= 0", p->stiffness_ratio);
    RVE__REQ(isfinite(p->cohesion) && p->cohesion >= 0, "params.cohesion = %g Pa: must be finite and >= 0", p->cohesion);
    RVE__REQ(isfinite(p->cohesion_factor) && p->cohesion_factor >= 0, "params.cohesion_factor = %g: must be finite and >= 0", p->cohesion_factor);
    RVE__REQ(isfinite(p->thickness) && p->thickness > 0, "params.thickness = %g m: must be finite and > 0", p->thickness);
    RVE__REQ(isfinite(p->damping) && p->damping >= 0 && p->damping < 1, "params.damping = %g: must be in [0, 1)", p->damping);
    RVE__REQ(isfinite(p->dt_safety) && p->dt_safety > 0 && p->dt_safety <= 1, "params.dt_safety = %g: must be in (0, 1]", p->dt_safety);
    RVE__REQ(isfinite(p->density_scaling) && p->density_scaling >= 1, "params.density_scaling = %g: must be finite and >= 1", p->density_scaling);
    RVE__REQ(isfinite(p->skin) && p->skin >= 0, "params.skin = %g m: must be finite and >= 0", p->skin);
    RVE__REQ(isfinite(p->overlap_limit) && p->overlap_limit > 0 && p->overlap_limit < 1, "params.overlap_limit = %g: must be in (0, 1)", p->overlap_limit);
    RVE__REQ(p->n_particles >= 2 && p->n_particles <= 10000000, "params.n_particles = %d: must be in [2, 1e7]", p->n_particles);
    RVE__REQ(p->n_large >= -1 && p->n_large <= 10000000, "params.n_large = %d: must be in [0, 1e7] or -1 (n_particles / 50)", p->n_large);
    RVE__REQ(isfinite(p->large_factor) && p->large_factor >= 1 && p->large_factor <= 100, "params.large_factor = %g: must be in [1, 100]", p->large_factor);
    RVE__REQ(isfinite(p->packing_friction) && p->packing_friction >= 0 && p->packing_friction < 0.5 * RVE__PI, "params.packing_friction = %g rad: must be in [0, pi/2)", p->packing_friction);
    RVE__REQ(isfinite(p->packing_pressure) && p->packing_pressure > 0, "params.packing_pressure = %g Pa: must be finite and > 0", p->packing_pressure);
    RVE__REQ(isfinite(p->confinement) && (p->confinement >= 0 || p->confinement == RVE_CONFINEMENT_NONE),
             "params.confinement = %g Pa: must be finite and >= 0, or RVE_CONFINEMENT_NONE (-1)", p->confinement);
    RVE__REQ(isfinite(p->gas_porosity) && p->gas_porosity > 0.45 && p->gas_porosity < 0.95, "params.gas_porosity = %g: must be in (0.45, 0.95)", p->gas_porosity);
    RVE__REQ(p->max_steps > 0, "params.max_steps = %d: must be > 0", p->max_steps);
    return RVE_OK;
}

RVE_API int rve_steps_for_increment(const double dH[4])
{
    double m = 0;
    for (int k = 0; k < 4; k++) {
        double a = fabs(dH[k]);
        if (a > m) m = a; /* NaN never wins, so it falls back to the minimum */
    }
    double s = floor(m / 1e-5 + 0.5);
    if (!(s < 1e9)) s = 1e9;
    return s < 2 ? 2 : (int)s;
}

/* ---- create / destroy ---------------------------------------------------------- */
/* rve_cell_prepare with nl large discs. *narrow (when not NULL on return) holds the
   width, range and disc count of a cell that came out too narrow for its images. */
static rve_status rve__prepare(rve_cell *cell, const rve_params *p, int nl, double narrow[3], rve_error *err)
{
    rve_status st;
    const int ns = p->n_particles, n = ns + nl;
    narrow[0] = 0;
    double *buf = (double *)RVE_MALLOC(sizeof(double) * 3 * (size_t)n);
    if (!buf) return rve__fail(err, RVE_ERR_NO_MEMORY, "prepare: %d discs", n);
    double *x = buf, *y = buf + n, *r = buf + 2 * n;
    uint64_t seed = p->seed, rng[4];
    for (int k = 0; k < 4; k++) rng[k] = rve__splitmix(&seed);
    /* radii: large discs first (placed first, into the emptiest gas), then standard */
    double rl = p->large_factor * 0.5 * (p->radius_min + p->radius_max), area = 0;
    for (int i = 0; i < n; i++) {
        r[i] = i < nl ? rl : p->radius_min + (p->radius_max - p->radius_min) * rve__rng_uniform(rng);
        area += RVE__PI * r[i] * r[i];
    }
    double L = sqrt(area / (1.0 - p->gas_porosity));
    double h[4] = { L, 0, 0, L };
    for (int i = 0; i < n; i++) {
        int tries = 0, ok = 0;
        while (!ok && tries < 100000) {
            tries++;
            x[i] = L * rve__rng_uniform(rng);
            y[i] = L * rve__rng_uniform(rng);
            ok = 1;
            for (int j = 0; j < i && ok; j++) {
                double dx = x[j] - x[i], dy = y[j] - y[i];
                dx -= L * floor(dx / L + 0.5);
                dy -= L * floor(dy / L + 0.5);
                double rr = r[i] + r[j];
                if (dx * dx + dy * dy < rr * rr) ok = 0;
            }
        }
        if (!ok) {
            RVE_FREE(buf);
            return rve__fail(err, RVE_ERR_NOT_CONVERGED, "prepare: no room for disc %d in the gas (params.gas_porosity = %g too low)", i, p->gas_porosity);
        }
    }
    rve_cell t;
    memset(&t, 0, sizeof t);
    st = rve__alloc(&t, n, 10 * n + 64, err);
    if (st) { RVE_FREE(buf); return st; }
    rve_params q = *p;
    q.radius_max = rl > p->radius_max ? rl : p->radius_max;
    q.damping = p->damping > 0.5 ? p->damping : 0.5; /* faster settling while preparing */
    /* the geometry (gas, compaction, bonding, removal) is built at a fixed thickness so
       that a seed gives the same packing whatever t is; t enters at the confinement */
    q.thickness = RVE__PREP_THICKNESS;
    st = rve__setup(&t, &q, h, n, x, y, r, 0, NULL, NULL, NULL, tan(p->packing_friction), err);
    RVE_FREE(buf);
    double w1, w2, range;
    if (st && t.block && rve__too_narrow(&t, &w1, &w2, &range)) { narrow[0] = fmin(w1, w2); narrow[1] = range; narrow[2] = n; }
    if (st) { rve_cell_free(&t); return st; }
    memcpy(t.s.rng, rng, sizeof rng);
    rve__log(&t, "prepare: gas of %d discs (%d large, r = %.3g m), cell %.4g m, dt %.3g s", n, nl, rl, L, t.s.dt);
    /* 1. frictionless (packing_friction) compaction of the gas */
    st = rve__iso_servo(&t, p->packing_pressure, 0.0, 2e-4, 0.02, 0.05, p->max_steps, "compaction", err);
    if (st && rve__too_narrow(&t, &w1, &w2, &range)) { narrow[0] = fmin(w1, w2); narrow[1] = range; narrow[2] = n; }
    if (st) { rve_cell_free(&t); return st; }
    /* 2. bonds on every contact, interparticle friction on */
    for (int k = 0; k < t.s.n_pairs; k++)
        if (t.pair.state[k]) t.pair.state[k] = p->cohesion > 0 ? 2 : 1;
    t.s.tanphi = tan(p->friction);
    /* 3. remove the large discs, then the rattlers (no contact) */
    unsigned char *keep = (unsigned char *)RVE_MALLOC((size_t)n);
    int *cnt = (int *)RVE_MALLOC(sizeof(int) * (size_t)n);
    if (!keep || !cnt) {
        if (keep) RVE_FREE(keep);
        if (cnt) RVE_FREE(cnt);
        rve_cell_free(&t);
        return rve__fail(err, RVE_ERR_NO_MEMORY, "prepare: %d flags", n);
    }
    memset(cnt, 0, sizeof(int) * (size_t)n);
    for (int k = 0; k < t.s.n_pairs; k++) {
        const int pi = t.pair.i[k], pj = t.pair.j[k];
        if (!t.pair.state[k] || pi < nl || pj < nl) continue;
        cnt[pi]++;
        cnt[pj]++;
    }
    int n_rattlers = 0;
    for (int i = 0; i < n; i++) {
        keep[i] = i >= nl && cnt[i] > 0;
        if (i >= nl && !cnt[i]) n_rattlers++;
    }
    st = rve__keep(&t, keep, err);
    RVE_FREE(keep);
    RVE_FREE(cnt);
    if (st) { rve_cell_free(&t); return st; }
    t.s.params.radius_max = p->radius_max;
    t.s.params.thickness = p->thickness;
    rve__masses(&t);
    rve__log(&t, "prepare: removed %d large discs and %d rattlers, %d discs left, porosity %.4f", nl, n_rattlers, t.s.n, rve_cell_porosity(&t));
    /* 4. isotropic confinement of the bonded skeleton */
    rve__refresh(&t);
    if (p->confinement != RVE_CONFINEMENT_NONE) st = rve__confine_stage(&t, p->confinement, err);
    if (st) { rve_cell_free(&t); return st; }
    t.s.params.damping = p->damping;
    rve_cell_set_reference(&t);
    rve_cell out;
    memset(&out, 0, sizeof out);
    st = rve_cell_copy(&out, &t, err); /* compact arrays for the final size */
    rve_cell_free(&t);
    if (st) return st;
    rve__commit(cell, &out);
    return RVE_OK;
}

RVE_API rve_status rve_cell_prepare(rve_cell *cell, const rve_params *p, rve_error *err)
{
    rve_status st;
    RVE__REQ(cell, "cell: NULL pointer");
    if ((st = rve_params_check(p, err))) return st;
    int nl = p->n_large >= 0 ? p->n_large : (p->n_particles + 25) / 50;
    double narrow[3];
    rve_error e;
    st = rve__prepare(cell, p, nl, narrow, &e);
    if (st && narrow[0] > 0 && p->n_large < 0 && nl > 0) {
        /* the automatic large discs do not fit a cell this small: go without them */
        if (p->log) {
            char m[160];
            snprintf(m, sizeof m, "prepare: %d large disc(s) leave the cell too narrow for its images; preparing without", nl);
            p->log(p->log_user, m);
        }
        nl = 0;
        st = rve__prepare(cell, p, nl, narrow, &e);
    }
    if (st && narrow[0] > 0) {
        /* standard discs that fill a square twice the contact range wide at the densest
           packing (porosity 0.09): fewer always compact into a cell too narrow */
        double rl = p->large_factor * 0.5 * (p->radius_min + p->radius_max);
        double r2 = (p->radius_min * p->radius_min + p->radius_min * p->radius_max + p->radius_max * p->radius_max) / 3;
        double need = (4 * narrow[1] * narrow[1] * 0.91 - nl * RVE__PI * rl * rl) / (RVE__PI * r2);
        char large[96] = "";
        if (nl) snprintf(large, sizeof large, " (%d of them large, radius %.3g m)", nl, rl);
        return rve__fail(err, RVE_ERR_BAD_ARG,
                         "prepare: %d discs%s compact into a cell %.3g m wide: the cell widths must exceed twice the "
                         "contact range %.3g m; use params.n_particles = %.0f or more%s", (int)narrow[2], large, narrow[0],
                         narrow[1], fmax(ceil(need), p->n_particles + 1.0), nl ? ", or fewer large discs (params.n_large)" : "");
    }
    if (st && err) *err = e;
    return st;
}

RVE_API rve_status rve_cell_init_discs(rve_cell *cell, const rve_params *p, const double h[4],
                                       int n, const double *x, const double *y,
                                       const double *r, int n_contacts, const int *ci,
                                       const int *cj, const int *bonded, rve_error *err)
{
    rve_status st;
    RVE__REQ(cell, "cell: NULL pointer");
    if ((st = rve_params_check(p, err))) return st;
    if ((st = rve__check_h(h, err))) return st;
    RVE__REQ(n > 0 && n <= 10000000, "n = %d discs: must be in [1, 1e7]", n);
    RVE__REQ(x && y && r, "x, y, r: NULL pointer");
    for (int i = 0; i < n; i++) {
        RVE__REQ(isfinite(x[i]) && isfinite(y[i]), "disc %d: position (%g, %g) m is not finite", i, x[i], y[i]);
        RVE__REQ(isfinite(r[i]) && r[i] > 0, "disc %d: radius %g m: must be finite and > 0", i, r[i]);
    }
    RVE__REQ(n_contacts >= 0 && n_contacts <= 100000000, "n_contacts = %d: must be >= 0", n_contacts);
    RVE__REQ(n_contacts == 0 || (ci && cj), "contacts: NULL index arrays");
    for (int k = 0; k < n_contacts; k++)
        RVE__REQ(ci[k] >= 0 && ci[k] < n && cj[k] >= 0 && cj[k] < n && ci[k] != cj[k], "contact %d: discs (%d, %d) must be distinct and in [0, %d)", k, ci[k], cj[k], n);
    rve_cell t;
    memset(&t, 0, sizeof t);
    if ((st = rve__alloc(&t, n, 8 * n + 64 + n_contacts, err))) return st;
    st = rve__setup(&t, p, h, n, x, y, r, n_contacts, ci, cj, bonded, tan(p->friction), err);
    /* discs on top of each other give no contact normal: refused, not a NaN stress later */
    if (!st && t.s.max_overlap > 0)
        st = rve__fail(err, RVE_ERR_BAD_ARG, "discs overlap by %.3g of r1 + r2, beyond params.overlap_limit = %.3g (coincident or misplaced discs)", rve__max_overlap(&t), p->overlap_limit);
    if (!st) {
        rve_error ve;
        if (rve_cell_validate(&t, &ve)) st = rve__fail(err, RVE_ERR_BAD_ARG, "discs: %s", ve.message);
    }
    if (st) { rve_cell_free(&t); return st; }
    rve__commit(cell, &t);
    return RVE_OK;
}

#ifndef RVE_NO_STDIO
RVE_API rve_status rve_cell_import(rve_cell *cell, const rve_params *p, const char *path,
                                   double thickness, rve_error *err)
{
    rve_status st;
    RVE__REQ(cell && path, "import: NULL pointer");
    if ((st = rve_params_check(p, err))) return st;
    RVE__REQ(isfinite(thickness), "import: thickness = %g m: must be finite (<= 0 keeps the file's)", thickness);
    FILE *f = fopen(path, "r");
    if (!f) return rve__fail(err, RVE_ERR_IO, "import: cannot open %s", path);
    char line[1024];
    double h[4] = { 0, 0, 0, 0 }, tfile = 0;
    int have_cell = 0, n = -1, m = 0, lineno = 0;
    double *x = NULL, *y = NULL, *r = NULL;
    int *ci = NULL, *cj = NULL, *cb = NULL;
    st = RVE_OK;
    while (!st && fgets(line, sizeof line, f)) {
        lineno++;
        char *s = line;
        while (*s == ' ' || *s == '\t') s++;
        if (*s == '#' || *s == '\n' || *s == '\r' || *s == 0) continue;
        if (!strncmp(s, "cell", 4)) {
            if (sscanf(s + 4, "%lf %lf %lf %lf", &h[0], &h[1], &h[2], &h[3]) != 4)
                st = rve__fail(err, RVE_ERR_BAD_FILE, "%s:%d: expected 'cell a11 a12 a21 a22'", path, lineno);
            have_cell = 1;
        } else if (!strncmp(s, "thickness", 9)) {
            if (sscanf(s + 9, "%lf", &tfile) != 1 || !(tfile > 0) || !isfinite(tfile))
                st = rve__fail(err, RVE_ERR_BAD_FILE, "%s:%d: expected 'thickness t' with t > 0", path, lineno);
        } else if (!strncmp(s, "discs", 5)) {
            if (sscanf(s + 5, "%d", &n) != 1 || n <= 0 || n > 10000000 || x) {
                st = rve__fail(err, RVE_ERR_BAD_FILE, "%s:%d: expected one 'discs N' with N in [1, 1e7]", path, lineno);
                break;
            }
            x = (double *)RVE_MALLOC(sizeof(double) * 3 * (size_t)n);
            if (!x) { st = rve__fail(err, RVE_ERR_NO_MEMORY, "import: %d discs", n); break; }
            y = x + n; r = y + n;
            for (int i = 0; i < n && !st; i++) {
                lineno++;
                if (!fgets(line, sizeof line, f) || sscanf(line, "%lf %lf %lf", &x[i], &y[i], &r[i]) != 3 ||
                    !isfinite(x[i]) || !isfinite(y[i]) || !isfinite(r[i]) || !(r[i] > 0))
                    st = rve__fail(err, RVE_ERR_BAD_FILE, "%s:%d: disc %d: expected finite 'x y r' with r > 0", path, lineno, i);
            }
        } else if (!strncmp(s, "contacts", 8)) {
            if (sscanf(s + 8, "%d", &m) != 1 || m < 0 || m > 100000000 || ci || n < 0) {
                st = rve__fail(err, RVE_ERR_BAD_FILE, "%s:%d: expected one 'contacts M' after the discs", path, lineno);
                break;
            }
            ci = (int *)RVE_MALLOC(sizeof(int) * 3 * (size_t)(m > 0 ? m : 1));
            if (!ci) { st = rve__fail(err, RVE_ERR_NO_MEMORY, "import: %d contacts", m); break; }
            cj = ci + m; cb = cj + m;
            for (int k = 0; k < m && !st; k++) {
                lineno++;
                if (!fgets(line, sizeof line, f) || sscanf(line, "%d %d %d", &ci[k], &cj[k], &cb[k]) != 3 ||
                    ci[k] < 0 || ci[k] >= n || cj[k] < 0 || cj[k] >= n || ci[k] == cj[k])
                    st = rve__fail(err, RVE_ERR_BAD_FILE, "%s:%d: contact %d: expected 'i j bonded' with distinct i, j in [0, %d)", path, lineno, k, n);
            }
        } else {
            st = rve__fail(err, RVE_ERR_BAD_FILE, "%s:%d: unknown keyword (not the plain exchange format)", path, lineno);
        }
    }
    fclose(f);
    if (!st && (!have_cell || n <= 0))
        st = rve__fail(err, RVE_ERR_BAD_FILE, "%s: missing 'cell' or 'discs' section", path);
    if (!st && !(thickness > 0) && !(tfile > 0))
        st = rve__fail(err, RVE_ERR_BAD_FILE, "%s: no 'thickness' line and no thickness given", path);
    if (!st) {
        rve_params q = *p;
        q.thickness = thickness > 0 ? thickness : tfile;
        /* the file's radii define the cell; widen the nominal range to contain them */
        double rmin = INFINITY, rmax = 0;
        for (int i = 0; i < n; i++) { if (r[i] < rmin) rmin = r[i]; if (r[i] > rmax) rmax = r[i]; }
        q.radius_min = rmin;
        q.radius_max = rmax;
        st = rve_cell_init_discs(cell, &q, h, n, x, y, r, m, ci, cj, cb, err);
    }
    if (x) RVE_FREE(x);
    if (ci) RVE_FREE(ci);
    return st;
}
#endif

RVE_API rve_status rve_cell_copy(rve_cell *dst, const rve_cell *src, rve_error *err)
{
    rve_status st;
    RVE__REQ(dst && src, "copy: NULL pointer");
    if (dst == src) return RVE_OK;
    if ((st = rve__check_cell(src, err))) return st;
    if (dst->block && dst->s.n == src->s.n && dst->pair.cap >= src->s.n_pairs) {
        dst->s = src->s;
        memcpy(dst->block, src->block, sizeof(double) * RVE__DISC_ARRAYS * (size_t)src->s.n);
        rve__pairs_copy(&dst->pair, 0, &src->pair, 0, src->s.n_pairs);
        dst->log = src->log;
        dst->log_user = src->log_user;
        dst->simd = src->simd;
        return RVE_OK;
    }
    rve_cell t;
    memset(&t, 0, sizeof t);
    /* room for a quarter more pairs; the list grows between steps if it needs more */
    int cap = src->s.n_pairs + src->s.n_pairs / 4 + 16;
    if ((st = rve__alloc(&t, src->s.n, cap, err))) return st;
    t.s = src->s;
    memcpy(t.block, src->block, sizeof(double) * RVE__DISC_ARRAYS * (size_t)src->s.n);
    rve__pairs_copy(&t.pair, 0, &src->pair, 0, src->s.n_pairs);
    t.log = src->log;
    t.log_user = src->log_user;
    t.simd = src->simd;
    rve__commit(dst, &t);
    return RVE_OK;
}

RVE_API void rve_cell_free(rve_cell *cell)
{
    if (!cell) return;
    if (cell->block) RVE_FREE(cell->block);
    rve__pairs_free(&cell->pair);
    rve__pairs_free(&cell->pair_tmp);
    if (cell->bin_head) RVE_FREE(cell->bin_head);
    memset(cell, 0, sizeof *cell);
}

/* ---- run ----------------------------------------------------------------------- */
/* The checks of an increment dH over at least min_steps DEM steps (cell unchanged on failure). */
static rve_status rve__check_increment(const rve_cell *cell, const double dH[4], int n_steps, int min_steps,
                                       rve_error *err)
{
    rve_status st = rve__check_cell(cell, err);
    if (st) return st;
    RVE__REQ(dH, "dH: NULL pointer");
    for (int a = 0; a < 4; a++)
        RVE__REQ(isfinite(dH[a]) && fabs(dH[a]) < 1.0, "dH[%d] = %g: must be finite and |dH| < 1", a, dH[a]);
    RVE__REQ(n_steps >= min_steps, "n_steps = %d: must be >= %d", n_steps, min_steps);
    return RVE_OK;
}

/* dH applied linearly over n_steps DEM steps. */
static rve_status rve__deform_run(rve_cell *cell, const double dH[4], int n_steps, rve_error *err)
{
    rve__drive dv;
    memset(&dv, 0, sizeof dv);
    memcpy(dv.dH, dH, sizeof dv.dH);
    return rve__run(cell, &dv, n_steps, err);
}

RVE_API rve_status rve_cell_deform(rve_cell *cell, const double dH[4], int n_steps, rve_error *err)
{
    rve_status st = rve__check_increment(cell, dH, n_steps, 0, err);
    return st ? st : rve__deform_run(cell, dH, n_steps, err);
}

/* Adds rate x (modes . G) to the discs' speeds and rotation rates; the largest speed after. */
static void rve__drift(rve_cell *c, const double *modes, const double G[4], double rate)
{
    const size_t n = (size_t)c->s.n;
    double v2max = 0;
    for (size_t i = 0; i < n; i++) {
        double q[3] = { 0, 0, 0 };
        for (size_t e = 0; e < 4; e++)
            for (size_t k = 0; k < 3; k++) q[k] += modes[(3 * e + k) * n + i] * G[e];
        c->vx[i] += rate * q[0];
        c->vy[i] += rate * q[1];
        c->om[i] += rate * q[2];
        const double v2 = c->vx[i] * c->vx[i] + c->vy[i] * c->vy[i];
        v2max = v2 > v2max ? v2 : v2max;
    }
    c->s.vmax = sqrt(v2max);
}

RVE_API rve_status rve_cell_deform_predicted(rve_cell *cell, const double dH[4], int n_steps, const double *modes,
                                             rve_error *err)
{
    rve_status st = rve__check_increment(cell, dH, n_steps, 1, err);
    if (st) return st;
    RVE__REQ(modes, "modes: NULL pointer");
    /* G = dH F^-1, the increment in the current configuration */
    const double *H = cell->s.H;
    double F[4] = { 1 + H[0], H[1], H[2], 1 + H[3] }, Fi[4], G[4];
    rve__inv2(F, Fi);
    rve__mul2(dH, Fi, G);
    /* the predicted fluctuation travels with the steps as a drift of the discs' speeds:
       added before them, taken off after, so the forces in between see it */
    const double rate = 1.0 / ((double)n_steps * cell->s.dt);
    rve__drift(cell, modes, G, rate);
    if ((st = rve__deform_run(cell, dH, n_steps, err))) return st;
    rve__drift(cell, modes, G, -rate);
    return RVE_OK;
}

RVE_API rve_status rve_cell_deform_mixed(rve_cell *cell, const rve_control *ctl, int n_steps, rve_error *err)
{
    rve_status st = rve__check_cell(cell, err);
    if (st) return st;
    RVE__REQ(ctl, "control: NULL pointer");
    RVE__REQ(n_steps >= 0, "n_steps = %d: must be >= 0", n_steps);
    rve__drive dv;
    memset(&dv, 0, sizeof dv);
    for (int a = 0; a < 4; a++) {
        RVE__REQ(isfinite(ctl->dH[a]) && fabs(ctl->dH[a]) < 1.0, "control.dH[%d] = %g: must be finite and |dH| < 1", a, ctl->dH[a]);
        RVE__REQ(isfinite(ctl->stress[a]), "control.stress[%d] = %g: must be finite", a, ctl->stress[a]);
        dv.dH[a] = ctl->dH[a];
        dv.servo[a] = ctl->servo[a] != 0;
        dv.target[a] = ctl->stress[a];
    }
    RVE__REQ(dv.servo[1] == dv.servo[2], "control.servo[1] = %d, servo[2] = %d: shear components are servo-controlled together", ctl->servo[1], ctl->servo[2]);
    RVE__REQ(isfinite(ctl->max_rate) && ctl->max_rate >= 0 && ctl->max_rate < 0.1, "control.max_rate = %g: must be in [0, 0.1)", ctl->max_rate);
    RVE__REQ(isfinite(ctl->gain) && ctl->gain >= 0 && ctl->gain <= 1, "control.gain = %g: must be in [0, 1]", ctl->gain);
    dv.max_rate = ctl->max_rate > 0 ? ctl->max_rate : 1e-5;
    dv.gain = ctl->gain > 0 ? ctl->gain : 0.2;
    return rve__run(cell, &dv, n_steps, err);
}

RVE_API void rve_cell_set_at_rest(rve_cell *cell)
{
    int n = cell->s.n;
    memset(cell->vx, 0, sizeof(double) * (size_t)n);
    memset(cell->vy, 0, sizeof(double) * (size_t)n);
    memset(cell->om, 0, sizeof(double) * (size_t)n);
    cell->s.vmax = 0;
}

RVE_API void rve_cell_set_reference(rve_cell *cell)
{
    memcpy(cell->s.h_ref, cell->s.h, sizeof cell->s.h);
    memset(cell->s.H, 0, sizeof cell->s.H);
    memset(cell->th, 0, sizeof(double) * (size_t)cell->s.n);
    cell->s.n_broken = 0;
    cell->s.steps = 0;
    cell->s.time = 0;
    cell->s.n_initial_contacts = rve__count_contacts(cell, NULL);
}

RVE_API rve_status rve_cell_set_damping(rve_cell *cell, double damping, rve_error *err)
{
    rve_status st = rve__check_cell(cell, err);
    if (st) return st;
    RVE__REQ(isfinite(damping) && damping >= 0 && damping < 1, "damping = %g: must be in [0, 1)", damping);
    cell->s.params.damping = damping;
    return RVE_OK;
}

RVE_API rve_status rve_cell_scale_cohesion(rve_cell *cell, double factor, rve_error *err)
{
    rve_status st = rve__check_cell(cell, err);
    if (st) return st;
    RVE__REQ(isfinite(factor) && factor >= 0, "cohesion scale factor = %g: must be finite and >= 0", factor);
    cell->s.params.cohesion_factor *= factor;
    for (int k = 0; k < cell->s.n_pairs; k++) rve__pair_constants(cell, &cell->pair, k);
    return RVE_OK;
}

RVE_API rve_status rve_cell_relax(rve_cell *cell, double tol, int max_steps, rve_error *err)
{
    rve_status st = rve__check_cell(cell, err);
    if (st) return st;
    RVE__REQ(isfinite(tol) && tol > 0, "relax: tol = %g: must be finite and > 0", tol);
    RVE__REQ(max_steps >= 0, "relax: max_steps = %d: must be >= 0", max_steps);
    const double zero[4] = { 0, 0, 0, 0 };
    for (int done = 0; done < max_steps; done += 100) {
        int m = max_steps - done < 100 ? max_steps - done : 100;
        if ((st = rve_cell_deform(cell, zero, m, err))) return st;
        rve_info in;
        rve_cell_info(cell, &in);
        if (in.unbalanced < tol) return RVE_OK;
    }
    return rve__fail(err, RVE_ERR_NOT_CONVERGED, "relax: unbalanced force above %g after %d steps", tol, max_steps);
}

RVE_API rve_status rve_cell_confine(rve_cell *cell, double pressure, long long *steps, rve_error *err)
{
    rve_status st = rve__check_cell(cell, err);
    if (st) return st;
    RVE__REQ(isfinite(pressure) && pressure >= 0, "confine: pressure = %g Pa: must be finite and >= 0", pressure);
    if (steps) *steps = 0;
    double s[4];
    rve_cell_stress(cell, s);
    double allowed = 0.005 * fmax(pressure, rve__confine_scale(cell));
    if (fabs(s[0] + pressure) < allowed && fabs(s[3] + pressure) < allowed) return RVE_OK;
    rve_cell t;
    memset(&t, 0, sizeof t);
    if ((st = rve_cell_copy(&t, cell, err))) return st;
    /* the preparation's damping for the servo (faster settling), the cell's own after */
    double damping = t.s.params.damping;
    t.s.params.damping = fmax(damping, 0.5);
    long long s0 = t.s.steps;
    st = rve__confine_stage(&t, pressure, err);
    if (st) { rve_cell_free(&t); return st; }
    t.s.params.damping = damping;
    if (steps) *steps = t.s.steps - s0;
    rve_cell_set_reference(&t);
    rve__commit(cell, &t);
    return RVE_OK;
}

RVE_API void rve_settle_default(rve_settle *s)
{
    s->window = 50;
    s->tol = 4e3;
    s->max_steps = 5000;
}

/* The stress after a trial increment is partly dynamic (the discs still move); at fixed
   shape it settles to the quasi-static answer, which no longer depends on how many steps
   the increment was spread over. The range over a window, not its two ends, so that an
   oscillation whose period fits the window is not taken for rest. */
RVE_API rve_status rve_cell_settle(rve_cell *cell, const rve_settle *s, int *steps, bool *settled, rve_error *err)
{
    rve_status st = rve__check_cell(cell, err);
    if (st) return st;
    RVE__REQ(s, "settle: NULL pointer");
    RVE__REQ(s->window >= 1, "settle.window = %d: must be >= 1", s->window);
    RVE__REQ(isfinite(s->tol) && s->tol > 0, "settle.tol = %g Pa: must be finite and > 0", s->tol);
    RVE__REQ(s->max_steps >= s->window, "settle.max_steps = %d: must be >= settle.window = %d", s->max_steps, s->window);
    rve__drive dv;
    memset(&dv, 0, sizeof dv);
    const long long start = cell->s.steps;
    int done = 0;
    bool rest = false;
    while (!rest && s->max_steps - done >= s->window) {
        double lo[4], hi[4], sg[4];
        rve_cell_stress(cell, lo);
        memcpy(hi, lo, sizeof hi);
        for (int k = 0; k < s->window; k++) {
            if ((st = rve__run(cell, &dv, 1, err))) {
                /* the steps it ran count for a caller's cost, also when one blew up */
                if (steps) *steps = (int)(cell->s.steps - start);
                if (settled) *settled = false;
                return st;
            }
            rve_cell_stress(cell, sg);
            for (int a = 0; a < 4; a++) {
                lo[a] = sg[a] < lo[a] ? sg[a] : lo[a];
                hi[a] = sg[a] > hi[a] ? sg[a] : hi[a];
            }
        }
        done += s->window;
        rest = hi[0] - lo[0] <= s->tol && hi[1] - lo[1] <= s->tol && hi[3] - lo[3] <= s->tol;
    }
    if (steps) *steps = done;
    if (settled) *settled = rest;
    return RVE_OK;
}

/* ---- query --------------------------------------------------------------------- */
RVE_API void rve_cell_info(const rve_cell *cell, rve_info *out)
{
    const rve_cell *c = cell;
    memset(out, 0, sizeof *out);
    rve_cell_stress(c, out->stress);
    out->F[0] = 1 + c->s.H[0]; out->F[1] = c->s.H[1]; out->F[2] = c->s.H[2]; out->F[3] = 1 + c->s.H[3];
    out->area = fabs(rve__det2(c->s.h));
    out->porosity = rve_cell_porosity(c);
    out->n_discs = c->s.n;
    out->n_contacts = rve__count_contacts(c, &out->n_bonds);
    out->coordination = c->s.n > 0 ? 2.0 * out->n_contacts / c->s.n : 0;
    double th = 0, ath = 0, ke = 0, fres = 0, fcon = 0;
    for (int i = 0; i < c->s.n; i++) {
        th += c->th[i];
        ath += fabs(c->th[i]);
        ke += 0.5 * ((c->vx[i] * c->vx[i] + c->vy[i] * c->vy[i]) / c->minv[i] + c->om[i] * c->om[i] / c->iinv[i]);
        fres += sqrt(c->fx[i] * c->fx[i] + c->fy[i] * c->fy[i]);
    }
    for (int k = 0; k < c->s.n_pairs; k++)
        if (c->pair.state[k]) fcon += sqrt(c->pair.fn[k] * c->pair.fn[k] + c->pair.fs[k] * c->pair.fs[k]);
    if (c->s.n > 0) { out->mean_rotation = th / c->s.n; out->mean_abs_rotation = ath / c->s.n; }
    out->kinetic_energy = ke;
    out->unbalanced = (fcon > 0 && out->n_contacts > 0) ? (fres / c->s.n) / (fcon / out->n_contacts) : 0;
    out->dt = c->s.dt;
    out->max_overlap = rve__max_overlap(c);
    out->n_broken = c->s.n_broken;
    out->n_initial_contacts = c->s.n_initial_contacts;
    out->n_pairs = c->s.n_pairs;
    out->pair_high = c->s.pair_high;
    out->n_rebuilds = c->s.n_rebuilds;
    out->steps = c->s.steps;
}

RVE_API void rve_cell_stress(const rve_cell *cell, double sigma[4])
{
    const double *s = cell->s.sigma_raw;
    double sh = 0.5 * (s[1] + s[2]);
    sigma[0] = s[0]; sigma[1] = sh; sigma[2] = sh; sigma[3] = s[3];
}

/* Derivative of the symmetrised Love-Weber stress under an affine motion
   dl = G l (discs turning with the spin of G) with elastic springs; G = dH F^-1. */
static void rve__tangent_finish(const rve_cell *c, double DG[16], double D[16]);

RVE_API void rve_cell_tangent(const rve_cell *cell, double D[16])
{
    double DG[16];
    rve__kernels_for(cell).tangent(cell, DG);
    rve__tangent_finish(cell, DG, D);
}

/* From the contacts' sum DG = d sigma_raw / d G to D = d sigma / d H: the change of
   volume, the symmetrisation and the chain G = dH F^-1 (DG is overwritten). */
static void rve__tangent_finish(const rve_cell *c, double DG[16], double D[16])
{
    /* change of volume: d(1/V) = -(1/V) tr G */
    for (int ab = 0; ab < 4; ab++) {
        DG[4 * ab + 0] -= c->s.sigma_raw[ab];
        DG[4 * ab + 3] -= c->s.sigma_raw[ab];
    }
    /* symmetrise in (a, b) and chain G = dH F^-1: d/dH_km = sum_l d/dG_kl Finv_ml */
    double F[4] = { 1 + c->s.H[0], c->s.H[1], c->s.H[2], 1 + c->s.H[3] }, Fi[4];
    rve__inv2(F, Fi);
    for (int kl = 0; kl < 4; kl++) {
        double s12 = 0.5 * (DG[4 * 1 + kl] + DG[4 * 2 + kl]);
        DG[4 * 1 + kl] = s12;
        DG[4 * 2 + kl] = s12;
    }
    for (int ab = 0; ab < 4; ab++)
        for (int kk = 0; kk < 2; kk++)
            for (int m = 0; m < 2; m++) {
                double s = 0;
                for (int ll = 0; ll < 2; ll++) s += DG[4 * ab + 2 * kk + ll] * Fi[2 * m + ll];
                D[4 * ab + 2 * kk + m] = s;
            }
}

/* ---- the relaxed tangent ------------------------------------------------------------- */
/* One contact of the relaxed problem. */
typedef struct rve__rc {
    double l0, l1, d, n0, n1; /* m: branch vector i -> j's image, its length; normal */
    double ai, aj;            /* m: lever arms to the middle of the overlap (the step's) */
    double kn, kt;            /* N/m: springs of the relaxed response (0 when not touching; k_t 0 when sliding) */
    double kn_full, kt_full;  /* N/m: the pair's springs, those of the affine tangent */
    double fn, fs;            /* N: normal (compression positive) and shear force on j */
    int i, j, kx, ky;         /* discs and j's image */
    int touch;                /* carries a spring: a bond, or a frictional contact with f_n > 0 */
} rve__rc;

/* Scratch of the relaxed tangent (one allocation; the band another). */
typedef struct rve__relax_work {
    rve__rc *rc;
    int *adj_start, *adj;     /* touching contacts of each disc (contact indices), CSR */
    int *deg, *kept, *mark, *order, *queue, *imgx, *imgy, *dof, *rdof, *comp_pin;
    double *rhs, *diag;       /* nd x 4 right-hand sides (row-major), K's diagonal */
    void *block;
} rve__relax_work;

/* The six local unknowns of contact c (u_i, theta_i, u_j, theta_j) as global indices, -1 when fixed. */
static void rve__rc_dofs(const rve__relax_work *w, const rve__rc *c, int g[6])
{
    int di = w->dof[c->i], dj = w->dof[c->j];
    g[0] = di >= 0 ? di : -1;
    g[1] = di >= 0 ? di + 1 : -1;
    g[2] = w->rdof[c->i];
    g[3] = dj >= 0 ? dj : -1;
    g[4] = dj >= 0 ? dj + 1 : -1;
    g[5] = w->rdof[c->j];
}

/* Rows of contact c on its local unknowns: normal and tangential relative displacement
   of the contact points (Delta = u_j - u_i - (a_i theta_i + a_j theta_j) t), and the
   tangential relative displacement of the centres (the turning of the normal force). */
static void rve__rc_rows(const rve__rc *c, double rn[6], double rt[6], double rg[6])
{
    const double n0 = c->n0, n1 = c->n1, t0 = -n1, t1 = n0;
    rn[0] = -n0; rn[1] = -n1; rn[2] = 0; rn[3] = n0; rn[4] = n1; rn[5] = 0;
    rt[0] = -t0; rt[1] = -t1; rt[2] = -c->ai; rt[3] = t0; rt[4] = t1; rt[5] = -c->aj;
    rg[0] = -t0; rg[1] = -t1; rg[2] = 0; rg[3] = t0; rg[4] = t1; rg[5] = 0;
}

/* Affine relative displacement of contact c under G = e_k e_l^T (e = 2k + l; the discs
   turn with the spin w of G): normal and tangential parts at the contact point, and the
   tangential part of the centres' relative displacement. */
static void rve__rc_affine(const rve__rc *c, int e, double *dn, double *dt, double *dtc)
{
    const int k = e >> 1, l = e & 1;
    const double ll = l ? c->l1 : c->l0, nk = k ? c->n1 : c->n0, tk = k ? c->n0 : -c->n1;
    const double w = e == 2 ? 0.5 : (e == 1 ? -0.5 : 0.0);
    *dn = nk * ll;
    *dtc = tk * ll;
    *dt = tk * ll - c->d * w;
}

/* Assemble K (lower band, column-major: entry (r, q), r >= q, at (hb + 1) q + r - q) and
   the right-hand sides B (K q + B G = 0) of the kept contacts; g_on: with the geometric
   stiffness -f_n / d of the turning normal force. */
static void rve__relax_assemble(const rve__relax_work *w, int nrc, int nd, int hb, bool g_on, double *band)
{
    memset(band, 0, sizeof(double) * (size_t)nd * (size_t)(hb + 1));
    memset(w->rhs, 0, sizeof(double) * 4 * (size_t)nd);
    for (int m = 0; m < nrc; m++) {
        const rve__rc *c = &w->rc[m];
        if (!c->touch || !w->kept[c->i] || !w->kept[c->j]) continue;
        int g[6];
        double rn[6], rt[6], rg[6];
        rve__rc_dofs(w, c, g);
        rve__rc_rows(c, rn, rt, rg);
        const double kg = g_on ? -c->fn / c->d : 0.0;
        for (int p = 0; p < 6; p++) {
            if (g[p] < 0) continue;
            for (int q = 0; q < 6; q++) {
                if (g[q] < 0 || g[p] < g[q]) continue;
                band[(size_t)(hb + 1) * (size_t)g[q] + (size_t)(g[p] - g[q])] +=
                    c->kn * rn[p] * rn[q] + c->kt * rt[p] * rt[q] + kg * rg[p] * rg[q];
            }
            for (int e = 0; e < 4; e++) {
                double an, at, atc;
                rve__rc_affine(c, e, &an, &at, &atc);
                w->rhs[4 * (size_t)g[p] + (size_t)e] += c->kn * rn[p] * an + c->kt * rt[p] * at + kg * rg[p] * atc;
            }
        }
    }
}

/* Banded Cholesky K = L L^T in place (right-looking: each column updates the triangle
   below it, the inner loop runs down a column). A pivot within 1e-9 of its diagonal entry
   (at or below it without the geometric stiffness, which leaves K semi-definite) is a
   mechanism that the removal of rattlers did not find (discs held by nearly aligned
   contacts, clusters that turn together): its unknown is held at zero (L_jj = 0 marks it,
   its column is cleared) and counted in *n_fixed. Returns the index of a pivot below
   -1e-9 of its diagonal entry (with geometric) or not finite, else -1. The column updates
   are vector loops (each entry its own multiply and subtract, the same bits on every
   instruction set). */
RVE__KERNEL int rve__band_cholesky_body(double *band, const double *diag, int nd, int hb, bool geometric, int *n_fixed)
{
    const size_t ld = (size_t)hb + 1;
    *n_fixed = 0;
    for (int j = 0; j < nd; j++) {
        double *cj = band + ld * (size_t)j;
        const int m = hb < nd - 1 - j ? hb : nd - 1 - j;
        const double p = cj[0], thr = 1e-9 * diag[j];
        if (!isfinite(p) || (geometric && p < -thr)) return j;
        if (p <= thr) {
            for (int i = 0; i <= m; i++) cj[i] = 0;
            ++*n_fixed;
            continue;
        }
        const double ljj = sqrt(p), inv = 1.0 / ljj;
        cj[0] = ljj;
        for (int i = 1; i <= m; i++) cj[i] *= inv;
        for (int q = 1; q <= m; q++) {
            const double lq = cj[q];
            if (lq == 0) continue;
            double *RVE__RESTRICT cq = band + ld * (size_t)(j + q) - q;
            const double *RVE__RESTRICT cjr = cj; /* column j, which column j + q does not overlap */
            RVE__SIMD()
            for (int i = q; i <= m; i++) cq[i] -= cjr[i] * lq;
        }
    }
    return -1;
}

/* Solve L L^T X = B in place (B in x) for the four right-hand sides of x (row-major
   nd x 4); a held unknown (L_jj = 0) gets 0. */
RVE__KERNEL void rve__band_solve_body(const double *band, int nd, int hb, double *x)
{
    const size_t ld = (size_t)hb + 1;
    for (int j = 0; j < nd; j++) {
        const double *cj = band + ld * (size_t)j;
        double *xj = x + 4 * (size_t)j;
        if (cj[0] == 0) { xj[0] = xj[1] = xj[2] = xj[3] = 0; continue; }
        for (int e = 0; e < 4; e++) xj[e] /= cj[0];
        const int m = hb < nd - 1 - j ? hb : nd - 1 - j;
        const double u0 = xj[0], u1 = xj[1], u2 = xj[2], u3 = xj[3]; /* held apart from the rows below */
        for (int i = 1; i <= m; i++) {
            double *RVE__RESTRICT xi = xj + 4 * (size_t)i;
            const double l = cj[i];
            xi[0] -= l * u0;
            xi[1] -= l * u1;
            xi[2] -= l * u2;
            xi[3] -= l * u3;
        }
    }
    for (int j = nd - 1; j >= 0; j--) {
        const double *cj = band + ld * (size_t)j;
        double *xj = x + 4 * (size_t)j, s[4] = { xj[0], xj[1], xj[2], xj[3] };
        if (cj[0] == 0) { xj[0] = xj[1] = xj[2] = xj[3] = 0; continue; }
        const int m = hb < nd - 1 - j ? hb : nd - 1 - j;
        for (int i = 1; i <= m; i++) {
            const double *xi = xj + 4 * (size_t)i;
            for (int e = 0; e < 4; e++) s[e] -= cj[i] * xi[e];
        }
        for (int e = 0; e < 4; e++) xj[e] = s[e] / cj[0];
    }
}

static int rve__band_cholesky_base(double *band, const double *diag, int nd, int hb, bool geometric, int *n_fixed)
{
    return rve__band_cholesky_body(band, diag, nd, hb, geometric, n_fixed);
}
static void rve__band_solve_base(const double *band, int nd, int hb, double *x) { rve__band_solve_body(band, nd, hb, x); }
#if RVE__DISPATCH
RVE__AVX2 static int rve__band_cholesky_avx2(double *band, const double *diag, int nd, int hb, bool geometric, int *n_fixed)
{
    return rve__band_cholesky_body(band, diag, nd, hb, geometric, n_fixed);
}
RVE__AVX2 static void rve__band_solve_avx2(const double *band, int nd, int hb, double *x) { rve__band_solve_body(band, nd, hb, x); }
RVE__AVX512 static int rve__band_cholesky_avx512(double *band, const double *diag, int nd, int hb, bool geometric, int *n_fixed)
{
    return rve__band_cholesky_body(band, diag, nd, hb, geometric, n_fixed);
}
RVE__AVX512 static void rve__band_solve_avx512(const double *band, int nd, int hb, double *x)
{
    rve__band_solve_body(band, nd, hb, x);
}
#endif

/* Breadth-first search of the kept discs' contact graph from disc s, marking the discs
   it reaches with tag (a disc counts as reached when its mark equals tag); neighbours in
   increasing order of degree, then index, when cm (Cuthill-McKee). Appends the discs to
   w->order from *len; *last: index in w->order of the last level's first disc. Sets
   *wraps when the component wraps around the cell (two paths to a disc cross different
   periodic images). Returns the number of levels. */
static int rve__relax_bfs(rve__relax_work *w, int s, int tag, bool cm, int *len, int *last, bool *wraps)
{
    int head = *len, levels = 0;
    w->order[(*len)++] = s;
    w->mark[s] = tag;
    w->imgx[s] = 0;
    w->imgy[s] = 0;
    while (head < *len) {
        const int level_end = *len;
        *last = head;
        levels++;
        for (; head < level_end; head++) {
            const int i = w->order[head], first = *len;
            for (int a = w->adj_start[i]; a < w->adj_start[i + 1]; a++) {
                const rve__rc *c = &w->rc[w->adj[a]];
                const int o = c->i == i ? c->j : c->i;
                if (!w->kept[o]) continue;
                const int sx = c->i == i ? c->kx : -c->kx, sy = c->i == i ? c->ky : -c->ky;
                if (w->mark[o] == tag) {
                    if (w->imgx[o] != w->imgx[i] + sx || w->imgy[o] != w->imgy[i] + sy) *wraps = true;
                    continue;
                }
                w->mark[o] = tag;
                w->imgx[o] = w->imgx[i] + sx;
                w->imgy[o] = w->imgy[i] + sy;
                w->order[(*len)++] = o;
            }
            if (cm)
                for (int p = first + 1; p < *len; p++) {
                    const int v = w->order[p];
                    int u = p - 1;
                    while (u >= first && (w->deg[w->order[u]] > w->deg[v] ||
                                          (w->deg[w->order[u]] == w->deg[v] && w->order[u] > v))) {
                        w->order[u + 1] = w->order[u];
                        u--;
                    }
                    w->order[u + 1] = v;
                }
        }
    }
    return levels;
}

/* The unknowns, their numbering and the band (everything but the numbers of K): the
   contacts as the step sees them, rattlers and floating clusters removed, reverse
   Cuthill-McKee. Returns the scratch's status; *nd and *hb the unknowns and half band. */
static rve_status rve__relax_setup(const rve_cell *c, rve__relax_work *w, int *nrc_out, int *nd_out, int *hb_out,
                                   rve_error *err)
{
    const int n = c->s.n, np = c->s.n_pairs;
    const rve_pair_list *q = &c->pair;
    const double *h = c->s.h, tanphi = c->s.tanphi;
    int nrc = 0;
    for (int k = 0; k < np; k++) nrc += q->state[k] != 0;
    size_t bytes = sizeof(rve__rc) * (size_t)nrc + sizeof(int) * (12 * (size_t)n + 1 + 2 * (size_t)nrc);
    w->block = RVE_MALLOC(bytes);
    if (!w->block) return rve__fail(err, RVE_ERR_NO_MEMORY, "relaxed tangent: no memory for %zu bytes of scratch", bytes);
    w->rc = (rve__rc *)w->block;
    int *ip = (int *)(void *)(w->rc + nrc);
    w->adj_start = ip; ip += n + 1;
    w->adj = ip; ip += 2 * nrc;
    w->deg = ip; ip += n;
    w->kept = ip; ip += n;
    w->mark = ip; ip += n;
    w->order = ip; ip += n;
    w->queue = ip; ip += n;
    w->imgx = ip; ip += n;
    w->imgy = ip; ip += n;
    w->dof = ip; ip += n;
    w->rdof = ip; ip += n;
    w->comp_pin = ip; ip += n;
    int *rot = ip;
    /* the contacts */
    int m = 0;
    for (int k = 0; k < np; k++) {
        if (!q->state[k]) continue;
        rve__rc *rc = &w->rc[m++];
        const int i = q->i[k], j = q->j[k];
        const double ox = h[0] * q->kx[k] + h[1] * q->ky[k], oy = h[2] * q->kx[k] + h[3] * q->ky[k];
        rc->i = i; rc->j = j; rc->kx = q->kx[k]; rc->ky = q->ky[k];
        rc->l0 = c->x[j] + ox - c->x[i];
        rc->l1 = c->y[j] + oy - c->y[i];
        rc->d = sqrt(rc->l0 * rc->l0 + rc->l1 * rc->l1);
        const double d = rc->d > 0 ? rc->d : 1.0, ov = c->r[i] + c->r[j] - rc->d;
        rc->n0 = rc->l0 / d;
        rc->n1 = rc->l1 / d;
        rc->ai = c->r[i] - 0.5 * ov;
        rc->aj = c->r[j] - 0.5 * ov;
        rc->fn = q->fn[k];
        rc->fs = q->fs[k];
        rc->kn = q->kn[k];
        rc->kn_full = q->kn[k];
        rc->kt_full = q->kt[k];
        /* a frictional contact at the Coulomb limit slides on: no tangential spring */
        const bool sliding = q->state[k] == 1 && fabs(rc->fs) >= rc->fn * tanphi * (1 - 1e-9);
        rc->kt = sliding ? 0.0 : q->kt[k];
        rc->touch = rc->d > 0 && (q->state[k] == 2 || rc->fn > 0);
        if (!rc->touch) rc->kn = rc->kt = 0;
    }
    /* adjacency of the touching contacts */
    memset(w->deg, 0, sizeof(int) * (size_t)n);
    for (m = 0; m < nrc; m++)
        if (w->rc[m].touch) { w->deg[w->rc[m].i]++; w->deg[w->rc[m].j]++; }
    w->adj_start[0] = 0;
    for (int i = 0; i < n; i++) w->adj_start[i + 1] = w->adj_start[i] + w->deg[i];
    for (int i = 0; i < n; i++) w->mark[i] = w->adj_start[i];
    for (m = 0; m < nrc; m++)
        if (w->rc[m].touch) { w->adj[w->mark[w->rc[m].i]++] = m; w->adj[w->mark[w->rc[m].j]++] = m; }
    /* rattlers: discs with fewer than two contacts, removed until none is left */
    int nq = 0;
    for (int i = 0; i < n; i++) {
        w->kept[i] = w->deg[i] >= 2;
        if (!w->kept[i]) w->queue[nq++] = i;
    }
    while (nq > 0) {
        const int i = w->queue[--nq];
        for (int a = w->adj_start[i]; a < w->adj_start[i + 1]; a++) {
            const rve__rc *rc = &w->rc[w->adj[a]];
            const int o = rc->i == i ? rc->j : rc->i;
            if (w->kept[o] && --w->deg[o] < 2) { w->kept[o] = 0; w->queue[nq++] = o; }
        }
    }
    /* clusters that do not wrap around the cell float in their pore (their rigid motion
       costs nothing) and go like rattlers */
    int len = 0, last = 0;
    for (int i = 0; i < n; i++) w->mark[i] = -1;
    for (int s0 = 0; s0 < n; s0++) {
        if (!w->kept[s0] || w->mark[s0] >= 0) continue;
        bool wraps = false;
        const int from = len;
        rve__relax_bfs(w, s0, 0, false, &len, &last, &wraps);
        if (!wraps)
            for (int p = from; p < len; p++) w->kept[w->order[p]] = 0;
    }
    /* degrees among the kept discs; rotations that a tangential spring holds */
    for (int i = 0; i < n; i++) { w->deg[i] = 0; rot[i] = 0; }
    for (m = 0; m < nrc; m++) {
        const rve__rc *rc = &w->rc[m];
        if (!rc->touch || !w->kept[rc->i] || !w->kept[rc->j]) continue;
        w->deg[rc->i]++;
        w->deg[rc->j]++;
        if (rc->kt > 0) rot[rc->i] = rot[rc->j] = 1;
    }
    /* reverse Cuthill-McKee, per component from a pseudo-peripheral disc: from the
       lowest-degree disc, move to the last level's lowest-degree disc while that adds
       levels (probes use tags 2, 3, ...; the numbering tag 1) */
    for (int i = 0; i < n; i++) w->mark[i] = -1;
    int ncomp = 0, tag = 1;
    len = 0;
    for (;;) {
        int s0 = -1;
        for (int i = 0; i < n; i++)
            if (w->kept[i] && w->mark[i] != 1 && (s0 < 0 || w->deg[i] < w->deg[s0])) s0 = i;
        if (s0 < 0) break;
        int levels = 0;
        for (int it = 0; it < 8; it++) {
            int l2 = len;
            bool wr = false;
            const int lv = rve__relax_bfs(w, s0, ++tag, false, &l2, &last, &wr);
            int best = w->order[last];
            for (int p = last; p < l2; p++)
                if (w->deg[w->order[p]] < w->deg[best]) best = w->order[p];
            if (lv <= levels) break;
            levels = lv;
            if (best == s0) break;
            s0 = best;
        }
        bool wr = false;
        const int from = len;
        rve__relax_bfs(w, s0, 1, true, &len, &last, &wr);
        w->comp_pin[ncomp++] = w->order[from];
    }
    /* unknowns in reverse order, u_x, u_y, theta of each disc; the first disc searched in
       each component keeps its place (the rigid translation) */
    for (int i = 0; i < n; i++) { w->dof[i] = -1; w->rdof[i] = -1; w->mark[i] = 0; }
    for (int k = 0; k < ncomp; k++) w->mark[w->comp_pin[k]] = 1;
    int nd = 0;
    for (int p = len - 1; p >= 0; p--) {
        const int i = w->order[p];
        if (!w->mark[i]) { w->dof[i] = nd; nd += 2; }
        if (rot[i]) w->rdof[i] = nd++;
    }
    int hb = 0;
    for (m = 0; m < nrc; m++) {
        const rve__rc *rc = &w->rc[m];
        if (!rc->touch || !w->kept[rc->i] || !w->kept[rc->j]) continue;
        int g[6], lo = INT32_MAX, hi = -1;
        rve__rc_dofs(w, rc, g);
        for (int p = 0; p < 6; p++)
            if (g[p] >= 0) { lo = g[p] < lo ? g[p] : lo; hi = g[p] > hi ? g[p] : hi; }
        if (hi >= 0 && hi - lo > hb) hb = hi - lo;
    }
    *nrc_out = nrc;
    *nd_out = nd;
    *hb_out = hb;
    return RVE_OK;
}

/* Stress change of the fluctuations x (row-major nd x 4: the unknowns under G = e_k e_l^T,
   e = 2k + l) and of the relaxed springs against the affine tangent's, added to DG: per
   contact, the springs k_n, k_t (k_t = 0 when sliding, none for a contact of a removed
   disc) on the fluctuation's relative displacement, the turning of the present forces
   and the stretched branch vector, minus the affine tangent's springs where they differ. */
static void rve__relax_stress(const rve_cell *c, const rve__relax_work *w, int nrc, const double *x, double DG[16])
{
    const double V = fabs(rve__det2(c->s.h)) * c->s.params.thickness;
    for (int m = 0; m < nrc; m++) {
        const rve__rc *rc = &w->rc[m];
        const bool live = rc->touch && w->kept[rc->i] && w->kept[rc->j];
        const double n0 = rc->n0, n1 = rc->n1, t0 = -n1, t1 = n0, d = rc->d > 0 ? rc->d : 1.0;
        const double kn = live ? rc->kn : 0.0, kt = live ? rc->kt : 0.0;
        const double F0 = rc->fn * n0 + rc->fs * t0, F1 = rc->fn * n1 + rc->fs * t1;
        int g[6];
        rve__rc_dofs(w, rc, g);
        for (int e = 0; e < 4; e++) {
            double v[6];
            for (int p = 0; p < 6; p++) v[p] = live && g[p] >= 0 ? -x[4 * (size_t)g[p] + (size_t)e] : 0.0;
            const double du0 = v[3] - v[0], du1 = v[4] - v[1];
            const double qn = n0 * du0 + n1 * du1, qtc = t0 * du0 + t1 * du1;
            const double qt = qtc - rc->ai * v[2] - rc->aj * v[5];
            double an, at, atc;
            rve__rc_affine(rc, e, &an, &at, &atc);
            /* force on j: the relaxed springs minus the affine tangent's (all of them on a
               contact that carries none, k_t where it slides), the fluctuation's springs,
               and the turning of f_n n and f_s t with the centres' relative displacement */
            const double dfn = -(kn - rc->kn_full) * an - kn * qn - rc->fs / d * qtc;
            const double dft = -(kt - rc->kt_full) * at - kt * qt + rc->fn / d * qtc;
            const double dF0 = dfn * n0 + dft * t0, dF1 = dfn * n1 + dft * t1;
            DG[4 * 0 + e] -= (dF0 * rc->l0 + F0 * du0) / V;
            DG[4 * 1 + e] -= (dF0 * rc->l1 + F0 * du1) / V;
            DG[4 * 2 + e] -= (dF1 * rc->l0 + F1 * du0) / V;
            DG[4 * 3 + e] -= (dF1 * rc->l1 + F1 * du1) / V;
        }
    }
}

RVE_API rve_status rve_cell_tangent_relaxed(const rve_cell *cell, double D[16], rve_relaxed_info *info, rve_error *err)
{
    return rve_cell_tangent_relaxed_modes(cell, D, info, NULL, err);
}

RVE_API rve_status rve_cell_tangent_relaxed_modes(const rve_cell *cell, double D[16], rve_relaxed_info *info,
                                                  double *modes, rve_error *err)
{
    rve_status st = rve__check_cell(cell, err);
    if (st) return st;
    RVE__REQ(D, "D: NULL pointer");
    rve__relax_work w;
    memset(&w, 0, sizeof w);
    int nrc = 0, nd = 0, hb = 0;
    if ((st = rve__relax_setup(cell, &w, &nrc, &nd, &hb, err))) return st;
    const size_t nband = (size_t)nd * ((size_t)hb + 1);
    double *band = NULL;
    if (nd > 0) {
        const size_t bytes = sizeof(double) * (nband + 5 * (size_t)nd);
        band = (double *)RVE_MALLOC(bytes);
        if (!band) {
            RVE_FREE(w.block);
            return rve__fail(err, RVE_ERR_NO_MEMORY, "relaxed tangent: no memory for %zu bytes (%d unknowns, half band %d)",
                             bytes, nd, hb);
        }
        w.rhs = band + nband;
        w.diag = w.rhs + 4 * (size_t)nd;
    }
    /* with the geometric stiffness first; without it when that leaves K indefinite */
    bool geometric = true;
    int bad = -1, n_fixed = 0;
    for (int pass = 0; pass < 2 && nd > 0; pass++) {
        geometric = pass == 0;
        rve__relax_assemble(&w, nrc, nd, hb, geometric, band);
        for (int j = 0; j < nd; j++) w.diag[j] = band[((size_t)hb + 1) * (size_t)j];
        bad = rve__kernels_for(cell).band_cholesky(band, w.diag, nd, hb, geometric, &n_fixed);
        if (bad < 0) break;
    }
    if (bad >= 0) {
        int disc = -1;
        for (int i = 0; i < cell->s.n && disc < 0; i++)
            if ((w.dof[i] >= 0 && (w.dof[i] == bad || w.dof[i] + 1 == bad)) || w.rdof[i] == bad) disc = i;
        RVE_FREE(band);
        RVE_FREE(w.block);
        return rve__fail(err, RVE_ERR_SINGULAR,
                         "relaxed tangent: non-finite pivot at unknown %d of %d (disc %d) of the contact stiffness",
                         bad, nd, disc);
    }
    double DG[16];
    rve__kernels_for(cell).tangent(cell, DG);
    if (nd > 0) rve__kernels_for(cell).band_solve(band, nd, hb, w.rhs);
    rve__relax_stress(cell, &w, nrc, nd > 0 ? w.rhs : NULL, DG);
    rve__tangent_finish(cell, DG, D);
    if (modes) {
        /* K q + B G = 0: the fluctuation per unit G_e is -x_e; removed unknowns stay */
        const size_t n = (size_t)cell->s.n;
        memset(modes, 0, sizeof(double) * 12 * n);
        for (size_t i = 0; i < n; i++)
            for (int e = 0; e < 4; e++) {
                const int du = w.dof[i], dr = w.rdof[i];
                if (du >= 0) {
                    modes[(3 * (size_t)e + 0) * n + i] = -w.rhs[4 * (size_t)du + (size_t)e];
                    modes[(3 * (size_t)e + 1) * n + i] = -w.rhs[4 * ((size_t)du + 1) + (size_t)e];
                }
                if (dr >= 0) modes[(3 * (size_t)e + 2) * n + i] = -w.rhs[4 * (size_t)dr + (size_t)e];
            }
    }
    if (info) {
        info->n_unknowns = nd - n_fixed;
        info->half_band = hb;
        info->geometric = geometric;
    }
    RVE_FREE(band);
    RVE_FREE(w.block);
    return RVE_OK;
}

RVE_API double rve_cell_porosity(const rve_cell *cell)
{
    return 1.0 - cell->s.solid_area / fabs(rve__det2(cell->s.h));
}

RVE_API int rve_cell_broken_bonds(const rve_cell *cell)
{
    return cell->s.n_broken;
}

RVE_API int rve_cell_force_chains(const rve_cell *cell, rve_chain *out, int cap)
{
    const rve_cell *c = cell;
    const double *h = c->s.h;
    const rve_pair_list *q = &c->pair;
    int m = 0;
    for (int k = 0; k < c->s.n_pairs; k++) {
        if (!q->state[k]) continue;
        if (out && m < cap) {
            double ox = h[0] * q->kx[k] + h[1] * q->ky[k], oy = h[2] * q->kx[k] + h[3] * q->ky[k];
            out[m].x0 = c->x[q->i[k]]; out[m].y0 = c->y[q->i[k]];
            out[m].x1 = c->x[q->j[k]] + ox; out[m].y1 = c->y[q->j[k]] + oy;
            out[m].fn = -q->fn[k];
            out[m].bonded = q->state[k] == 2;
        }
        m++;
    }
    return m;
}

RVE_API rve_status rve_cell_validate(const rve_cell *cell, rve_error *err)
{
    rve_status st = rve__check_cell(cell, err);
    if (st) return st;
    const rve_cell *c = cell;
    for (int a = 0; a < 4; a++)
        if (!isfinite(c->s.h[a]) || !isfinite(c->s.H[a]) || !isfinite(c->s.sigma_raw[a]) || !isfinite(c->s.h_ref[a]) ||
            !isfinite(c->s.h_nb[a]))
            return rve__fail(err, RVE_ERR_DIVERGED, "cell matrix, H or stress component %d is not finite", a);
    /* scalars an image carries: checked so that a forged one cannot steer the stepping */
    double det = c->s.h[0] * c->s.h[3] - c->s.h[1] * c->s.h[2];
    if (!(det > 0) || !(c->s.dt > 0 && isfinite(c->s.dt)) || !(c->s.rmax > 0 && isfinite(c->s.rmax)) ||
        !(c->s.kn_max > 0 && isfinite(c->s.kn_max)) || !(c->s.solid_area > 0 && isfinite(c->s.solid_area)) ||
        !isfinite(c->s.tanphi) || c->s.tanphi < 0 || !isfinite(c->s.disp_bound) || c->s.disp_bound < 0 ||
        !isfinite(c->s.time) || c->s.n_initial_contacts < 0 || c->s.n_broken < 0 || c->s.n_pairs < 0 ||
        c->s.pair_high < 0 || c->s.steps < 0)
        return rve__fail(err, RVE_ERR_BAD_ARG, "cell scalars out of range (area %g, dt %g s, rmax %g m, counts %d %d)", det,
                         c->s.dt, c->s.rmax, c->s.n_initial_contacts, c->s.n_broken);
    for (int i = 0; i < c->s.n; i++) {
        double v[9] = { c->x[i], c->y[i], c->th[i], c->vx[i], c->vy[i], c->om[i], c->r[i], c->minv[i], c->iinv[i] };
        for (int a = 0; a < 9; a++)
            if (!isfinite(v[a])) return rve__fail(err, RVE_ERR_DIVERGED, "disc %d: field %d = %g is not finite", i, a, v[a]);
        if (!(c->r[i] > 0)) return rve__fail(err, RVE_ERR_BAD_ARG, "disc %d: radius %g m", i, c->r[i]);
    }
    for (int k = 0; k < c->s.n_pairs; k++) {
        rve_pair pk;
        const rve_pair *q = &pk;
        rve__pair_get(&c->pair, k, &pk);
        if (q->i < 0 || q->j >= c->s.n || q->i >= q->j)
            return rve__fail(err, RVE_ERR_BAD_ARG, "pair %d: indices (%d, %d) out of range or unordered", k, q->i, q->j);
        if (k > 0 && rve__pair_key_cmp(&c->pair, k - 1, &c->pair, k) >= 0)
            return rve__fail(err, RVE_ERR_BAD_ARG, "pair %d: key (%d, %d) not after (%d, %d)", k, q->i, q->j, c->pair.i[k - 1], c->pair.j[k - 1]);
        if (q->state < 0 || q->state > 2 || !isfinite(q->fs) || !isfinite(q->fn) || !isfinite(q->kn))
            return rve__fail(err, RVE_ERR_DIVERGED, "pair %d (%d, %d): bad state %d or non-finite force", k, q->i, q->j, q->state);
        if (!(q->kn >= 0) || !(q->kt >= 0 && isfinite(q->kt)) || !(q->fmax >= 0 && isfinite(q->fmax)) || q->kx < -1 ||
            q->kx > 1 || q->ky < -1 || q->ky > 1)
            return rve__fail(err, RVE_ERR_BAD_ARG, "pair %d (%d, %d): stiffness, strength or periodic image out of range", k, q->i,
                             q->j);
    }
    return RVE_OK;
}

/* ---- save / restore ------------------------------------------------------------ */
static size_t rve__image_size(const rve_cell *cell)
{
    if (!cell || !cell->block) return 0;
    return sizeof(rve__header) + sizeof(rve_core) + sizeof(double) * RVE__DISC_ARRAYS * (size_t)cell->s.n +
           sizeof(rve_pair) * (size_t)cell->s.n_pairs;
}

RVE_API rve_status rve_cell_save(const rve_cell *cell, void *buf, size_t cap, size_t *size, rve_error *err)
{
    rve_status st = rve__check_cell(cell, err);
    if (st) return st;
    size_t need = rve__image_size(cell);
    if (!buf) {
        RVE__REQ(size, "save: buf and size both NULL");
        *size = need;
        return RVE_OK;
    }
    RVE__REQ(cap >= need, "save: buffer of %zu bytes, the image needs %zu", cap, need);
    unsigned char *b = (unsigned char *)buf;
    rve__header hd;
    memset(&hd, 0, sizeof hd);
    hd.magic = RVE__MAGIC;
    hd.version = RVE__IMAGE_VERSION;
    hd.header_bytes = (uint32_t)sizeof(rve__header);
    hd.core_bytes = (uint32_t)sizeof(rve_core);
    hd.pair_bytes = (uint32_t)sizeof(rve_pair);
    hd.n = cell->s.n;
    hd.n_pairs = cell->s.n_pairs;
    hd.total = need;
    rve_core core = cell->s;
    core.params.log = NULL;
    core.params.log_user = NULL;
    size_t off = sizeof hd;
    memcpy(b + off, &core, sizeof core);
    off += sizeof core;
    memcpy(b + off, cell->block, sizeof(double) * RVE__DISC_ARRAYS * (size_t)cell->s.n);
    off += sizeof(double) * RVE__DISC_ARRAYS * (size_t)cell->s.n;
    for (int k = 0; k < cell->s.n_pairs; k++, off += sizeof(rve_pair)) {
        rve_pair q;
        rve__pair_get(&cell->pair, k, &q);
        memcpy(b + off, &q, sizeof q);
    }
    hd.checksum = rve__checksum(b + sizeof hd, need - sizeof hd);
    memcpy(b, &hd, sizeof hd);
    if (size) *size = need;
    return RVE_OK;
}

RVE_API rve_status rve_cell_restore(rve_cell *cell, const void *buf, size_t size, rve_error *err)
{
    RVE__REQ(cell && buf, "restore: NULL pointer");
    rve__header hd;
    if (size < sizeof hd) return rve__fail(err, RVE_ERR_BAD_FILE, "image of %zu bytes: shorter than the %zu-byte header", size, sizeof hd);
    memcpy(&hd, buf, sizeof hd);
    if (hd.magic != RVE__MAGIC) return rve__fail(err, RVE_ERR_BAD_FILE, "image: magic word 0x%016llx is not an rve cell's", (unsigned long long)hd.magic);
    if (hd.version != RVE__IMAGE_VERSION) return rve__fail(err, RVE_ERR_BAD_FILE, "image: version %u, this build reads version %u", hd.version, RVE__IMAGE_VERSION);
    if (hd.header_bytes != sizeof hd || hd.core_bytes != sizeof(rve_core) || hd.pair_bytes != sizeof(rve_pair))
        return rve__fail(err, RVE_ERR_BAD_FILE, "image: record sizes %u/%u/%u differ from this build's %zu/%zu/%zu", hd.header_bytes, hd.core_bytes, hd.pair_bytes, sizeof hd, sizeof(rve_core), sizeof(rve_pair));
    if (hd.n <= 0 || hd.n > 100000000 || hd.n_pairs < 0 || hd.n_pairs > 1000000000)
        return rve__fail(err, RVE_ERR_BAD_FILE, "image: %d discs and %d pairs out of range", hd.n, hd.n_pairs);
    size_t need = sizeof hd + sizeof(rve_core) + sizeof(double) * RVE__DISC_ARRAYS * (size_t)hd.n + sizeof(rve_pair) * (size_t)hd.n_pairs;
    if (hd.total != need || size < need) return rve__fail(err, RVE_ERR_BAD_FILE, "image: %zu bytes given, header says %llu, sizes need %zu (truncated or damaged)", size, (unsigned long long)hd.total, need);
    const unsigned char *b = (const unsigned char *)buf;
    if (rve__checksum(b + sizeof hd, need - sizeof hd) != hd.checksum) return rve__fail(err, RVE_ERR_BAD_FILE, "image: checksum mismatch (damaged)");
    rve_core core;
    memcpy(&core, b + sizeof hd, sizeof core);
    if (core.n != hd.n || core.n_pairs != hd.n_pairs) return rve__fail(err, RVE_ERR_BAD_FILE, "image: core sizes disagree with the header");
    rve_status st;
    if ((st = rve_params_check(&core.params, err))) {
        if (err) {
            char m[sizeof err->message];
            memcpy(m, err->message, sizeof m);
            rve__fail(err, RVE_ERR_BAD_FILE, "image: stored parameters invalid (%.400s)", m);
        }
        return RVE_ERR_BAD_FILE;
    }
    const unsigned char *disc = b + sizeof hd + sizeof core;
    const unsigned char *pairs = disc + sizeof(double) * RVE__DISC_ARRAYS * (size_t)hd.n;
    /* the content is checked in a scratch cell first: a checksum can be forged, and a
       damaged image must leave the target untouched */
    rve_cell t;
    memset(&t, 0, sizeof t);
    int cap = hd.n_pairs + hd.n_pairs / 4 + 64;
    if ((st = rve__alloc(&t, hd.n, cap, err))) return st;
    t.s = core;
    memcpy(t.block, disc, sizeof(double) * RVE__DISC_ARRAYS * (size_t)hd.n);
    for (int k = 0; k < hd.n_pairs; k++) {
        rve_pair q;
        memcpy(&q, pairs + sizeof(rve_pair) * (size_t)k, sizeof q);
        rve__pair_put(&t.pair, k, &q);
    }
    rve_error ve;
    if (rve_cell_validate(&t, &ve)) {
        rve_cell_free(&t);
        return rve__fail(err, RVE_ERR_BAD_FILE, "image: content invalid (%.400s)", ve.message);
    }
    if (cell->block && cell->s.n == hd.n && cell->pair.cap >= hd.n_pairs) {
        cell->s = core;
        memcpy(cell->block, t.block, sizeof(double) * RVE__DISC_ARRAYS * (size_t)hd.n);
        rve__pairs_copy(&cell->pair, 0, &t.pair, 0, hd.n_pairs);
        rve_cell_free(&t);
        return RVE_OK;
    }
    t.log = cell->block ? cell->log : NULL;
    t.log_user = cell->block ? cell->log_user : NULL;
    t.simd = cell->simd;
    rve__commit(cell, &t);
    return RVE_OK;
}

#ifndef RVE_NO_STDIO
RVE_API rve_status rve_cell_save_file(const rve_cell *cell, const char *path, rve_error *err)
{
    rve_status st = rve__check_cell(cell, err);
    if (st) return st;
    RVE__REQ(path, "path: NULL pointer");
    size_t size = rve__image_size(cell);
    void *buf = RVE_MALLOC(size);
    if (!buf) return rve__fail(err, RVE_ERR_NO_MEMORY, "save %s: %zu bytes", path, size);
    st = rve_cell_save(cell, buf, size, &size, err);
    if (!st) {
        FILE *f = fopen(path, "wb");
        if (!f) st = rve__fail(err, RVE_ERR_IO, "save: cannot open %s for writing", path);
        else {
            size_t w = fwrite(buf, 1, size, f);
            if (fclose(f) != 0 || w != size) st = rve__fail(err, RVE_ERR_IO, "save: writing %s failed", path);
        }
    }
    RVE_FREE(buf);
    return st;
}

RVE_API rve_status rve_cell_load_file(rve_cell *cell, const char *path, rve_error *err)
{
    RVE__REQ(cell && path, "load: NULL pointer");
    FILE *f = fopen(path, "rb");
    if (!f) return rve__fail(err, RVE_ERR_IO, "load: cannot open %s", path);
    /* a folder opens but cannot be read (and ftell says LONG_MAX bytes) */
    if (fgetc(f) == EOF && ferror(f)) { fclose(f); return rve__fail(err, RVE_ERR_IO, "load: cannot read %s (a folder?)", path); }
    long len = -1;
    if (fseek(f, 0, SEEK_END) == 0) len = ftell(f);
    if (len < 0 || fseek(f, 0, SEEK_SET) != 0) { fclose(f); return rve__fail(err, RVE_ERR_IO, "load: cannot size %s", path); }
    if ((size_t)len < sizeof(rve__header) || len > (1L << 30)) {
        fclose(f);
        return rve__fail(err, RVE_ERR_BAD_FILE, "load %s: %ld bytes, not an rve cell image", path, len);
    }
    void *buf = RVE_MALLOC((size_t)len);
    if (!buf) { fclose(f); return rve__fail(err, RVE_ERR_NO_MEMORY, "load %s: %ld bytes", path, len); }
    size_t got = fread(buf, 1, (size_t)len, f);
    fclose(f);
    rve_status st;
    if (got != (size_t)len) st = rve__fail(err, RVE_ERR_IO, "load: reading %s failed", path);
    else {
        st = rve_cell_restore(cell, buf, (size_t)len, err);
        if (st && err) {
            char m[sizeof err->message];
            memcpy(m, err->message, sizeof m);
            snprintf(err->message, sizeof err->message, "%.200s: %.300s", path, m);
        }
    }
    RVE_FREE(buf);
    return st;
}
#endif /* RVE_NO_STDIO */

#endif /* RVE_IMPLEMENTATION_DONE */
#endif /* RVE_IMPLEMENTATION */

/*
MIT License

Copyright (c) 2026 the femdem authors

Permission is hereby granted, free of charge, to any person obtaining a copy of this
software and associated documentation files (the "Software"), to deal in the Software
without restriction, including without limitation the rights to use, copy, modify, merge,
publish, distribute, sublicense, and/or sell copies of the Software, and to permit persons
to whom the Software is furnished to do so, subject to the following conditions:

The above copyright notice and this permission notice shall be included in all copies or
substantial portions of the Software.

THE SOFTWARE IS PROVIDED "AS IS", WITHOUT WARRANTY OF ANY KIND, EXPRESS OR IMPLIED,
INCLUDING BUT NOT LIMITED TO THE WARRANTIES OF MERCHANTABILITY, FITNESS FOR A PARTICULAR
PURPOSE AND NONINFRINGEMENT. IN NO EVENT SHALL THE AUTHORS OR COPYRIGHT HOLDERS BE LIABLE
FOR ANY CLAIM, DAMAGES OR OTHER LIABILITY, WHETHER IN AN ACTION OF CONTRACT, TORT OR
OTHERWISE, ARISING FROM, OUT OF OR IN CONNECTION WITH THE SOFTWARE OR THE USE OR OTHER
DEALINGS IN THE SOFTWARE.
*/
