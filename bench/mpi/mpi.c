/* bench_mpi: what the MPI build (FEMDEM_MPI) costs. (1) The exchange alone: the gather of
   every point's trial answer (once per Newton iteration) and of the committed cells'
   summaries (once per load step), for 960 points, bytes and microseconds per call.
   (2) A short undrained scene (default 6x10, 3 load steps, a 120-disc cell) on all the
   ranks with one thread each, against the same scene on rank 0 alone with as many threads
   as there are ranks (the OpenMP path: the cells of one process, no gather) on the same
   cores: seconds per load step and per Newton iteration, and the overhead.
   Build:  make mpi   (mpicc -O2 -std=c11 -ffp-contract=off -fopenmp -DFEMDEM_MPI -I.
           bench/mpi/mpi.c -llapacke -lm -o build/mpi/bench_mpi)
   Run:    mpirun -np 2 build/mpi/bench_mpi [--mesh 6x10] [--steps 3] [--cell FILE]
           (make bench runs it with -np 2 when Open MPI is installed; about a minute) */
#define _POSIX_C_SOURCE 200809L
#include <mpi.h>
static MPI_Comm bench_comm; /* the library's communicator: the world, or rank 0 alone */
#define FEMDEM_MPI_COMM bench_comm
#define RVE_IMPLEMENTATION
#define UPFEM_IMPLEMENTATION
#define FEMDEM_IMPLEMENTATION
#include "femdem.h"
#include "examples/example_util.h"
#include <omp.h>

static double now(void)
{
    struct timespec ts;
    timespec_get(&ts, TIME_UTC);
    return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

/* Waits for the other ranks without spinning (a spinning rank would take a core from the
   run being timed). */
static void idle_barrier(MPI_Comm comm)
{
    MPI_Request rq;
    int done = 0;
    MPI_Ibarrier(comm, &rq);
    while (!done) {
        MPI_Test(&rq, &done, MPI_STATUS_IGNORE);
        if (!done) {
            struct timespec ts = { 0, 2000000 };
            nanosleep(&ts, NULL);
        }
    }
}

/* The scene: seconds, load steps, Newton iterations; 0 or 1 with a message. */
static int run_scene(const femdem_scene *sc, int steps, double *wall, int *iters, double *t_exchange)
{
    femdem_sim sim;
    femdem_error err;
    if (femdem_sim_init(&sim, sc, &err)) {
        fprintf(stderr, "bench_mpi: %s\n", err.message);
        return 1;
    }
    *iters = 0;
    double t0 = now();
    for (int k = 0; k < steps && sim.step < sim.n_steps; k++) {
        if (femdem_sim_step(&sim, &err)) {
            fprintf(stderr, "bench_mpi: %s\n", err.message);
            femdem_sim_free(&sim);
            return 1;
        }
        *iters += sim.records[sim.step].newton_iters;
    }
    *wall = now() - t0;
    *t_exchange = sim.cells.time_exchange;
    femdem_sim_free(&sim);
    return 0;
}

int main(int argc, char **argv)
{
    int provided = 0;
    MPI_Init_thread(&argc, &argv, MPI_THREAD_FUNNELED, &provided);
    bench_comm = MPI_COMM_WORLD;
    int rank = 0, n_ranks = 1;
    MPI_Comm_rank(MPI_COMM_WORLD, &rank);
    MPI_Comm_size(MPI_COMM_WORLD, &n_ranks);
    if (rank != 0 && !freopen("/dev/null", "w", stdout)) return 1;
    int steps = 3;
    const char *mesh = "6x10", *cell = NULL;
    ex_option opts[] = {
        { "--steps", EX_INT, &steps, "load steps of the scene", 1, 1000 },
        { "--mesh", EX_STRING, &mesh, "elements NXxNY", 0, 0 },
        { "--cell", EX_STRING, &cell, "prepared cell file (default: a 120-disc cell)", 0, 0 },
    };
    int r = ex_parse(argc, argv, opts, (int)(sizeof opts / sizeof opts[0]), "usage: bench_mpi [options]");
    if (r) {
        MPI_Finalize();
        return r > 0 ? 0 : 2;
    }
    femdem_scene sc;
    femdem_scene_default(&sc);
    if (sscanf(mesh, "%dx%d", &sc.nx, &sc.ny) != 2) {
        fprintf(stderr, "bench_mpi: --mesh NXxNY\n");
        MPI_Finalize();
        return 2;
    }
    sc.condition = FEMDEM_UNDRAINED;
    sc.sigma3 = 40e6;
    sc.dt = 20;
    sc.cell_file = cell;
    if (!cell) {
        sc.cell.n_particles = 120;
        sc.cell.n_large = 2;
        sc.cell.seed = 11;
    }
    /* the packing once, shared by every run below */
    femdem_sim first;
    femdem_error err;
    omp_set_num_threads(1);
    if (femdem_sim_init(&first, &sc, &err)) {
        fprintf(stderr, "bench_mpi: %s\n", err.message);
        MPI_Finalize();
        return 1;
    }
    rve_cell packing;
    memset(&packing, 0, sizeof packing);
    rve_cell_copy(&packing, first.cells.committed[first.cells.point_begin], NULL);
    femdem_sim_free(&first);
    sc.packing = &packing;
    sc.cell_file = NULL;

    /* (1) the exchange alone, 960 points */
    femdem_cells fc;
    if (femdem_cells_init(&fc, 960, &packing, NULL, &sc.rve, &err)) {
        fprintf(stderr, "bench_mpi: %s\n", err.message);
        MPI_Finalize();
        return 1;
    }
    double *stress = calloc(960 * 21, sizeof(double)), *tangent = stress + 960 * 4, *porosity = stress + 960 * 20;
    int reps = 2000;
    double best = 1e9, total = 0, best_s = 1e9;
    for (int k = 0; k < reps; k++) {
        MPI_Barrier(MPI_COMM_WORLD);
        double t0 = now();
        femdem__exchange(&fc, stress, tangent, porosity);
        double t = now() - t0;
        MPI_Allreduce(MPI_IN_PLACE, &t, 1, MPI_DOUBLE, MPI_MAX, MPI_COMM_WORLD);
        best = fmin(best, t);
        total += t;
        MPI_Barrier(MPI_COMM_WORLD);
        t0 = now();
        femdem__allgather(&fc, fc.summary, sizeof *fc.summary);
        t = now() - t0;
        MPI_Allreduce(MPI_IN_PLACE, &t, 1, MPI_DOUBLE, MPI_MAX, MPI_COMM_WORLD);
        best_s = fmin(best_s, t);
    }
    printf("bench_mpi: %d ranks; exchange of the trial answers, 960 points: %zu bytes a point, %.0f bytes gathered "
           "(each rank receives %.0f), %.1f us per Newton iteration (mean of %d; best %.1f us)\n",
           n_ranks, sizeof(femdem__answer), 960.0 * sizeof(femdem__answer),
           960.0 * sizeof(femdem__answer) * (n_ranks - 1) / n_ranks, 1e6 * total / reps, reps, 1e6 * best);
    printf("bench_mpi: summaries of the committed cells, 960 points: %zu bytes a point, %.1f us per load step (best)\n",
           sizeof(femdem_cell_summary), 1e6 * best_s);
    free(stress);
    femdem_cells_free(&fc);

    /* (2) the scene: every rank with one thread, then rank 0 alone with n_ranks threads */
    double wall_mpi = 0, wall_omp = 0, tx = 0, tx0 = 0;
    int it_mpi = 0, it_omp = 0, bad = 0;
    omp_set_num_threads(1);
    MPI_Barrier(MPI_COMM_WORLD);
    bad |= run_scene(&sc, steps, &wall_mpi, &it_mpi, &tx);
    int np = 4 * sc.nx * sc.ny;
    if (rank == 0) {
        bench_comm = MPI_COMM_SELF;
        omp_set_num_threads(n_ranks);
        bad |= run_scene(&sc, steps, &wall_omp, &it_omp, &tx0);
        bench_comm = MPI_COMM_WORLD;
    }
    idle_barrier(MPI_COMM_WORLD);
    if (!bad) {
        printf("bench_mpi: %dx%d undrained, %d cells, %d load steps: -np %d x 1 thread %.2f s (%.3f s per Newton iteration, "
               "%d iterations; %.3f s in the gathers, waiting included), 1 rank x %d threads %.2f s (%.3f s per iteration, "
               "%d iterations): MPI overhead %+.1f %%\n",
               sc.nx, sc.ny, np, steps, n_ranks, wall_mpi, wall_mpi / it_mpi, it_mpi, tx, n_ranks, wall_omp,
               wall_omp / it_omp, it_omp, 100 * (wall_mpi / wall_omp - 1));
    }
    rve_cell_free(&packing);
    MPI_Finalize();
    return bad;
}
