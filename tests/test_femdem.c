/* Tests of femdem.h: the coupling against elastic and undrained solutions, the dry scene's
   unknowns, thread-count determinism, resume after a kill, bad input. Small meshes and
   small cells, so the whole file runs in seconds. */

/* One small prepared packing for all the tests (prepared once per run, saved to a file
   that is removed at exit). */
static char fdt_cell_path[64];

static void fdt_remove_cell(void)
{
    if (fdt_cell_path[0]) remove(fdt_cell_path);
}

static const char *fdt_cell_file(void)
{
    char *path = fdt_cell_path;
    if (path[0]) return path;
    rve_params p;
    rve_params_default(&p);
    p.n_particles = 120;
    p.n_large = 2;
    p.seed = 11;
    p.confinement = 30e6;
    rve_cell c = { 0 };
    rve_error e;
    if (rve_cell_prepare(&c, &p, &e)) { printf("    prepare: %s\n", e.message); return NULL; }
    snprintf(path, sizeof fdt_cell_path, "/tmp/femdem_test_cell_%d.rve", (int)getpid());
    if (rve_cell_save_file(&c, path, &e)) { printf("    save: %s\n", e.message); path[0] = 0; }
    else atexit(fdt_remove_cell);
    rve_cell_free(&c);
    return path[0] ? path : NULL;
}

/* The tests' cell (fdt_cell_file) loaded into *proto. */
static int fdt_load_cell(rve_cell *proto)
{
    const char *path = fdt_cell_file();
    CHECK(path != NULL);
    CHECK(rve_cell_load_file(proto, path, NULL) == RVE_OK);
    return 0;
}

static void fdt_scene(femdem_scene *sc, const char *cell)
{
    femdem_scene_default(sc);
    sc->nx = 2;
    sc->ny = 3;
    sc->cell_file = cell;
    sc->n_snapshots = 0;
    sc->n_history = 0;
    sc->checkpoint_every = 0;
}

/* One undrained load step of 1e-4 on the uniform (no weak points) 2x3 scene. */
static void fdt_undrained_step(femdem_scene *sc, const char *cell)
{
    fdt_scene(sc, cell);
    sc->condition = FEMDEM_UNDRAINED;
    sc->weak_points = 0;
    sc->final_strain = 1e-4;
}

static int test_femdem_dry_has_no_pressure(void)
{
    const char *cell = fdt_cell_file();
    CHECK(cell != NULL);
    femdem_scene sc;
    fdt_scene(&sc, cell);
    sc.final_strain = 1e-4;
    for (int wet = 0; wet <= 1; wet++) {
        sc.condition = wet ? FEMDEM_UNDRAINED : FEMDEM_DRY;
        femdem_sim sim;
        femdem_error err;
        CHECK(femdem_sim_init(&sim, &sc, &err) == FEMDEM_OK);
        CHECK(femdem_sim_step(&sim, &err) == FEMDEM_OK);
        int n_p = 0, n_u = 0;
        for (int i = 0; i < sim.mesh.n_nodes; i++) {
            n_p += sim.model.has_dof[3 * i + 2];
            n_u += sim.model.eq[3 * i] >= 0;
            n_u += sim.model.eq[3 * i + 1] >= 0;
        }
        NOTE("%s: %d pressure unknowns, %d equations (%d displacement, the tie counted once)", wet ? "undrained" : "dry",
             n_p, sim.model.n_eq, n_u);
        if (!wet) {
            CHECK(n_p == 0);
            CHECK(sim.model.par.dry == 1);
            CHECK(sim.records[1].p_mean == 0);
        } else {
            CHECK(n_p == (sc.nx + 1) * (sc.ny + 1));
        }
        femdem_sim_free(&sim);
    }
    return 0;
}

/* A linear material with the cell's own measured response: sigma = sigma0 + D : sym(H)
   + W sigma0 - sigma0 W, W = skew(H): the cell's prestress turns with it (objectivity),
   which matters here because a small cell's prestress has a deviatoric part. */
typedef struct fdt_linear {
    int n;
    double D[16], s0[4], porosity;
    double *H, *H_trial;
} fdt_linear;

/* Stress and tangent of the linear model at the total displacement gradient H. */
static void fdt_linear_eval(const fdt_linear *l, const double H[4], double stress[4], double tangent[16])
{
    double e[4] = { H[0], 0.5 * (H[1] + H[2]), 0.5 * (H[1] + H[2]), H[3] };
    double W[4] = { 0, 0.5 * (H[1] - H[2]), 0.5 * (H[2] - H[1]), 0 };
    const double *s0 = l->s0;
    for (int ij = 0; ij < 4; ij++) {
        int i = ij / 2, j = ij % 2;
        double s = s0[ij];
        for (int kl = 0; kl < 4; kl++) s += l->D[4 * ij + kl] * e[kl];
        for (int k = 0; k < 2; k++) s += W[2 * i + k] * s0[2 * k + j] - s0[2 * i + k] * W[2 * k + j];
        stress[ij] = s;
        for (int kl = 0; kl < 4; kl++) {
            int k = kl / 2, m = kl % 2;
            tangent[4 * ij + kl] = l->D[4 * ij + kl] + 0.5 * ((i == k) * s0[2 * m + j] - (i == m) * s0[2 * k + j] -
                                                             s0[2 * i + k] * (j == m) + s0[2 * i + m] * (j == k));
        }
    }
}

static upfem_status fdt_linear_trial(void *user, int n, const double *dH, double dt, double *stress, double *tangent,
                                     double *porosity, upfem_error *err)
{
    (void)dt;
    (void)err;
    fdt_linear *l = (fdt_linear *)user;
    for (int g = 0; g < n; g++) {
        double *H = l->H_trial + 4 * g;
        for (int k = 0; k < 4; k++) H[k] = l->H[4 * g + k] + dH[4 * g + k];
        fdt_linear_eval(l, H, stress + 4 * g, tangent + 16 * g);
        porosity[g] = l->porosity;
    }
    return UPFEM_OK;
}

static upfem_status fdt_linear_commit(void *user, int n, upfem_error *err)
{
    (void)err;
    fdt_linear *l = (fdt_linear *)user;
    memcpy(l->H, l->H_trial, sizeof(double) * 4 * (size_t)n);
    return UPFEM_OK;
}

/* The coupled solver with cells that stay elastic reproduces the elastic solution whose
   stiffness is the cell's own quasi-static response (rough platens, so the field is not
   uniform). Both sides relax the cells at fixed shape after each increment: without it a
   cell's answer depends on its velocities, i.e. on the loading history. */
#define FDT_RELAX 1500
static int test_femdem_elastic_solution(void)
{
    const char *cell_path = fdt_cell_file();
    CHECK(cell_path != NULL);
    rve_cell proto = { 0 };
    CHECK(rve_cell_load_file(&proto, cell_path, NULL) == RVE_OK);
    /* the cell's response to increments of 1e-4 (and 3e-4, the range of the run: its own linearity) */
    double D[2][16], s0[4];
    rve_cell_stress(&proto, s0);
    const double amp[2] = { 1e-4, 3e-4 };
    for (int a = 0; a < 2; a++) {
        memset(D[a], 0, sizeof D[a]);
        for (int probe = 0; probe < 3; probe++) {
            double dH[4] = { 0, 0, 0, 0 };
            if (probe == 0) dH[0] = -amp[a];
            if (probe == 1) dH[3] = -amp[a];
            if (probe == 2) dH[1] = dH[2] = -0.5 * amp[a];
            rve_cell c = { 0 };
            CHECK(rve_cell_copy(&c, &proto, NULL) == RVE_OK);
            femdem_rve_options o;
            femdem_rve_options_reference(&o);
            const double zero[4] = { 0, 0, 0, 0 };
            CHECK(rve_cell_deform(&c, dH, femdem_rve_steps(&o, dH), NULL) == RVE_OK);
            CHECK(rve_cell_deform(&c, zero, FDT_RELAX, NULL) == RVE_OK);
            double s[4];
            rve_cell_stress(&c, s);
            rve_info in;
            rve_cell_info(&c, &in);
            CHECK(in.n_broken == 0);
            int kl[3][2] = { { 0, -1 }, { 3, -1 }, { 1, 2 } };
            for (int ij = 0; ij < 4; ij++) {
                double slope = (s[ij] - s0[ij]) / (-amp[a]);
                if (probe < 2) D[a][4 * ij + kl[probe][0]] = slope;
                else D[a][4 * ij + 1] = D[a][4 * ij + 2] = slope; /* d sigma / d e12 = 2 slope, shared by 12 and 21 */
            }
            rve_cell_free(&c);
        }
    }
    double lin = 0, dnorm = 0;
    for (int k = 0; k < 16; k++) {
        lin = fmax(lin, fabs(D[0][k] - D[1][k]));
        dnorm = fmax(dnorm, fabs(D[0][k]));
    }
    lin /= dnorm;
    /* coupled run */
    femdem_scene sc;
    fdt_scene(&sc, cell_path);
    femdem_scene_reference_rule(&sc); /* dynamic cells + relaxation steps, as the probes above */
    sc.weak_points = 0;
    sc.platens = FEMDEM_ROUGH;
    sc.final_strain = 3e-4;
    sc.rve.relax_steps = FDT_RELAX;
    sc.tol_force = 1e-6;
    sc.max_iterations = 40;
    sc.accept_unconverged = 0;
    femdem_sim sim;
    femdem_error err;
    CHECK(femdem_sim_init(&sim, &sc, &err) == FEMDEM_OK);
    if (femdem_sim_run(&sim, &err)) { printf("    %s\n", err.message); return 1; }
    /* the same mesh and boundary conditions with the linear material */
    fdt_linear l;
    memset(&l, 0, sizeof l);
    l.n = sim.model.n_points;
    memcpy(l.D, D[0], sizeof l.D);
    memcpy(l.s0, s0, sizeof s0);
    l.porosity = rve_cell_porosity(&proto);
    l.H = (double *)calloc(8 * (size_t)l.n, sizeof(double));
    l.H_trial = l.H + 4 * l.n;
    upfem_material mat = { .trial = fdt_linear_trial, .commit = fdt_linear_commit, .user = &l };
    upfem_model m = { 0 };
    upfem_params par = sim.model.par;
    par.tol_force = 1e-10;
    CHECK(upfem_model_init(&m, &sim.mesh, &par, mat, NULL) == UPFEM_OK);
    int nodes[64], edges[64], tie;
    int n = upfem_mesh_nodes_where(&sim.mesh, 1, 0.0, 1e-9, nodes, 64);
    CHECK(upfem_model_fix_nodes(&m, n, nodes, 0, 0.0, NULL) == UPFEM_OK);
    CHECK(upfem_model_fix_nodes(&m, n, nodes, 1, 0.0, NULL) == UPFEM_OK);
    n = upfem_mesh_nodes_where(&sim.mesh, 1, sc.height, 1e-9, nodes, 64);
    CHECK(upfem_model_add_tie(&m, n, nodes, 1, &tie, NULL) == UPFEM_OK);
    CHECK(upfem_model_fix_nodes(&m, n, nodes, 0, 0.0, NULL) == UPFEM_OK);
    for (int side = 0; side < 2; side++) {
        int ne = upfem_mesh_edges_where(&sim.mesh, 0, side ? sc.width : 0.0, 1e-9, edges, 64);
        CHECK(upfem_model_add_pressure(&m, ne, edges, sc.sigma3, NULL, NULL) == UPFEM_OK);
    }
    CHECK(upfem_model_set_loads_in_place(&m, NULL) == UPFEM_OK);
    for (int s = 1; s <= sim.n_steps; s++) {
        CHECK(upfem_model_set_tie_displacement(&m, tie, -s * sc.strain_rate * sc.dt * sc.height, NULL) == UPFEM_OK);
        CHECK(upfem_model_step(&m, sc.dt, NULL) == UPFEM_OK);
    }
    double F_dem = upfem_model_tie_reaction(&sim.model, sim.tie), F_lin = upfem_model_tie_reaction(&m, tie);
    double F0 = -sc.sigma3 * sc.width; /* the reaction of the initial state */
    double du = 0, umax = 0, dux = 0, uxmax = 0;
    for (int k = 0; k < 2 * sim.mesh.n_nodes; k++) {
        du = fmax(du, fabs(sim.model.u[k] - m.u[k]));
        umax = fmax(umax, fabs(m.u[k]));
        if (k % 2 == 0) {
            dux = fmax(dux, fabs(sim.model.u[k] - m.u[k]));
            uxmax = fmax(uxmax, fabs(m.u[k]));
        }
    }
    /* how well the linear model stands for the cells at the strains they saw */
    double e_cell = 0, ds_max = 0;
    for (int g = 0; g < sim.model.n_points; g++) {
        double sl[4], tl[16];
        fdt_linear_eval(&l, sim.model.grad_u + 4 * g, sl, tl);
        for (int k = 0; k < 4; k++) {
            e_cell = fmax(e_cell, fabs(sl[k] - sim.model.stress[4 * g + k]));
            ds_max = fmax(ds_max, fabs(sim.model.stress[4 * g + k] - s0[k]));
        }
    }
    double rel_F = fabs((F_dem - F0) - (F_lin - F0)) / fabs(F_lin - F0);
    NOTE("cell linearity (secant at 1e-4 vs 3e-4) %.2f %%; linear model against the cells at the strains they saw: "
         "%.2f %% of the stress change", 100 * lin, 100 * e_cell / ds_max);
    NOTE("axial force increment: cells %.6g N, elastic %.6g N (%.2f %%); displacement field difference %.2f %% of "
         "max |u| (lateral alone %.3g m of %.3g m, %.2f %%)", F_dem - F0, F_lin - F0, 100 * rel_F, 100 * du / umax, dux,
         uxmax, 100 * dux / uxmax);
    CHECK(rel_F < 2 * lin + 2 * e_cell / ds_max + 0.005);
    CHECK(du < (2 * lin + 2 * e_cell / ds_max + 0.005) * umax);
    upfem_model_free(&m);
    free(l.H);
    femdem_sim_free(&sim);
    rve_cell_free(&proto);
    return 0;
}

/* Undrained homogeneous step: the closed-form pore pressure of the volume change the
   cells allowed, p = -(K_f / n) eps_v (tension-positive eps_v, alpha = 1). */
static int test_femdem_undrained_pressure(void)
{
    const char *cell = fdt_cell_file();
    CHECK(cell != NULL);
    femdem_scene sc;
    fdt_undrained_step(&sc, cell);
    femdem_scene_reference_rule(&sc); /* a tolerance far below the quasi-static cells' rest check */
    sc.tol_force = 1e-8;
    sc.tol_flow = 1e-10;
    sc.max_iterations = 60;
    sc.accept_unconverged = 0;
    femdem_sim sim;
    femdem_error err;
    CHECK(femdem_sim_init(&sim, &sc, &err) == FEMDEM_OK);
    double n0 = sim.model.porosity[0];
    if (femdem_sim_step(&sim, &err)) { printf("    %s\n", err.message); return 1; }
    double worst = 0, pm = 0;
    for (int g = 0; g < sim.model.n_points; g++) {
        const double *H = sim.model.grad_u + 4 * g;
        double want = -sc.fluid_bulk_modulus / n0 * (H[0] + H[3]);
        double got = upfem_model_point_pressure(&sim.model, g);
        worst = fmax(worst, fabs(got - want) / fabs(want));
        pm += got / sim.model.n_points;
    }
    NOTE("undrained: mean p = %.6g Pa after eps1 = 1e-4; max |p - Kf/n eps_v| / p = %.3g", pm, worst);
    CHECK(pm > 0);
    CHECK(worst < 1e-6);
    femdem_sim_free(&sim);
    return 0;
}

/* The scene's first `steps` load steps (< 0: all) on that many threads; halvings (may be
   NULL) sums the line search's. */
static int fdt_run_steps(const femdem_scene *sc, int threads, int steps, femdem_sim *sim, int *halvings)
{
#ifdef _OPENMP
    omp_set_num_threads(threads);
#else
    (void)threads;
#endif
    femdem_error err;
    if (halvings) *halvings = 0;
    if (femdem_sim_init(sim, sc, &err)) { printf("    %s\n", err.message); return 1; }
    if (steps < 0) steps = sim->n_steps;
    for (int s = 0; s < steps; s++) {
        if (femdem_sim_step(sim, &err)) { printf("    %s\n", err.message); return 1; }
        if (halvings) *halvings += sim->model.last.line_searches;
    }
    return 0;
}

static int test_femdem_threads_identical(void)
{
    const char *cell = fdt_cell_file();
    CHECK(cell != NULL);
    femdem_scene sc;
    fdt_scene(&sc, cell);
    sc.condition = FEMDEM_UNDRAINED;
    sc.final_strain = 6e-4;
    femdem_sim a, b;
    CHECK(fdt_run_steps(&sc, 1, 6, &a, NULL) == 0);
    CHECK(fdt_run_steps(&sc, 2, 6, &b, NULL) == 0);
#ifdef _OPENMP
    omp_set_num_threads(omp_get_num_procs());
#endif
    size_t nn = (size_t)a.mesh.n_nodes;
    CHECK(memcmp(a.model.u, b.model.u, sizeof(double) * 2 * nn) == 0);
    CHECK(memcmp(a.model.p, b.model.p, sizeof(double) * nn) == 0);
    CHECK(memcmp(a.model.stress, b.model.stress, sizeof(double) * 4 * (size_t)a.model.n_points) == 0);
    for (int k = 0; k <= 6; k++) {
        CHECK(a.records[k].sigma1_eff == b.records[k].sigma1_eff);
        CHECK(a.records[k].newton_iters == b.records[k].newton_iters);
    }
    NOTE("1 and 2 threads: identical bytes after 6 steps (sigma1' = %.9g Pa, p = %.9g Pa)", a.records[6].sigma1_eff,
         a.records[6].p_mean);
    femdem_sim_free(&a);
    femdem_sim_free(&b);
    return 0;
}

/* A run's steps are those of a longer run to the bit: 3e-4 and 6e-4 are whole numbers of
   1e-4 steps, but 3 x 1e-5 x 10 is not 3e-4 in binary (nor 30 s less 20 s is 10 s), and a
   last step computed from final_strain ended a last bit away (after a peak, where a last bit
   can move a step, another answer). A short last step still ends on final_strain. */
static int test_femdem_prefix_run(void)
{
    const char *cell = fdt_cell_file();
    CHECK(cell != NULL);
    femdem_scene sc;
    fdt_scene(&sc, cell);
    sc.condition = FEMDEM_DRAINED;
    CHECK(3 * sc.strain_rate * sc.dt != 3e-4);
    femdem_sim a, b, c;
    sc.final_strain = 3e-4;
    CHECK(fdt_run_steps(&sc, 1, -1, &a, NULL) == 0);
    sc.final_strain = 6e-4;
    CHECK(fdt_run_steps(&sc, 1, 3, &b, NULL) == 0);
    CHECK(a.n_steps == 3 && b.n_steps == 6);
    size_t nn = (size_t)a.mesh.n_nodes;
    CHECK(memcmp(a.model.u, b.model.u, sizeof(double) * 2 * nn) == 0);
    CHECK(memcmp(a.model.p, b.model.p, sizeof(double) * nn) == 0);
    CHECK(memcmp(a.model.stress, b.model.stress, sizeof(double) * 4 * (size_t)a.model.n_points) == 0);
    CHECK(a.model.time == b.model.time);
    for (int k = 0; k <= 3; k++) CHECK(a.records[k].sigma1_eff == b.records[k].sigma1_eff && a.records[k].eps1 == b.records[k].eps1);
    CHECK(fabs(a.records[3].eps1 - 3e-4) <= 1e-15);
    /* 2.5e-4: two whole steps and a half one, ending on the strain in half the time step */
    sc.final_strain = 2.5e-4;
    CHECK(fdt_run_steps(&sc, 1, -1, &c, NULL) == 0);
    CHECK(c.n_steps == 3);
    CHECK(fabs(c.records[3].eps1 - 2.5e-4) <= 1e-15);
    CHECK(fabs(c.model.time - 25.0) <= 1e-12);
    NOTE("the 3-step run and the first 3 steps of the 6-step run: identical bytes (sigma1' = %.9g Pa, t = %.17g s); "
         "the 2.5-step run ends at eps1 = %.17g after %.17g s",
         a.records[3].sigma1_eff, a.model.time, c.records[3].eps1, c.model.time);
    femdem_sim_free(&a);
    femdem_sim_free(&b);
    femdem_sim_free(&c);
    return 0;
}

/* Snapshots asked for by a resume at strains the checkpoint's run passed without them are
   left out (their fields are gone); those still ahead are the uninterrupted run's bytes. */
static int fdt_same_file(const char *a, const char *b)
{
    FILE *fa = fopen(a, "rb"), *fb = fopen(b, "rb");
    int same = fa && fb;
    while (same) {
        int ca = fgetc(fa), cb = fgetc(fb);
        same = ca == cb;
        if (ca == EOF || cb == EOF) break;
    }
    if (fa) fclose(fa);
    if (fb) fclose(fb);
    return same;
}

static int test_femdem_resume_snapshots(void)
{
    const char *cell = fdt_cell_file();
    CHECK(cell != NULL);
    char dir_a[] = "/tmp/femdem_snap_a_XXXXXX", dir_b[] = "/tmp/femdem_snap_b_XXXXXX";
    CHECK(mkdtemp(dir_a) && mkdtemp(dir_b));
    femdem_scene sc;
    fdt_scene(&sc, cell);
    sc.final_strain = 6e-4;
    sc.checkpoint_every = 3;
    sc.n_snapshots = 2;
    sc.snapshot_strain[0] = 2e-4;
    sc.snapshot_strain[1] = 5e-4;
    femdem_sim a, b;
    femdem_error err;
    sc.out_dir = dir_a;
    CHECK(femdem_sim_init(&a, &sc, &err) == FEMDEM_OK);
    CHECK(femdem_sim_run(&a, &err) == FEMDEM_OK);
    /* run without snapshots to step 4 (checkpoint at 3), resumed asking for both */
    sc.out_dir = dir_b;
    sc.n_snapshots = 0;
    CHECK(femdem_sim_init(&b, &sc, &err) == FEMDEM_OK);
    for (int s = 0; s < 4; s++) CHECK(femdem_sim_step(&b, &err) == FEMDEM_OK && femdem_sim_write_step(&b, &err) == FEMDEM_OK);
    femdem_sim_free(&b);
    sc.n_snapshots = 2;
    char ck[128], pa[128], pb[128];
    snprintf(ck, sizeof ck, "%s/checkpoint.bin", dir_b);
    CHECK(femdem_sim_resume_file(&b, &sc, ck, &err) == FEMDEM_OK && b.step == 3);
    CHECK(femdem_sim_run(&b, &err) == FEMDEM_OK);
    const char *ext[] = { "vtk", "csv", "quads" };
    for (int e = 0; e < 3; e++) {
        snprintf(pa, sizeof pa, "%s/snap_eps0.0200.%s", dir_a, ext[e]);
        snprintf(pb, sizeof pb, "%s/snap_eps0.0200.%s", dir_b, ext[e]);
        CHECK(access(pa, F_OK) == 0 && access(pb, F_OK) != 0);
        snprintf(pa, sizeof pa, "%s/snap_eps0.0500.%s", dir_a, ext[e]);
        snprintf(pb, sizeof pb, "%s/snap_eps0.0500.%s", dir_b, ext[e]);
        CHECK(fdt_same_file(pa, pb));
    }
    CHECK(b.next_snapshot == 2);
    NOTE("resumed at step 3 asking for snapshots at 0.02 %% (passed) and 0.05 %%: the first left out, the second "
         "the uninterrupted run's bytes");
    femdem_sim_free(&a);
    femdem_sim_free(&b);
    char cmd[300];
    snprintf(cmd, sizeof cmd, "rm -rf '%s' '%s'", dir_a, dir_b);
    CHECK(system(cmd) == 0);
    return 0;
}

static int test_femdem_resume(void)
{
    const char *cell = fdt_cell_file();
    CHECK(cell != NULL);
    char dir_a[] = "/tmp/femdem_resume_a_XXXXXX", dir_b[] = "/tmp/femdem_resume_b_XXXXXX";
    CHECK(mkdtemp(dir_a) && mkdtemp(dir_b));
    femdem_scene sc;
    fdt_scene(&sc, cell);
    sc.condition = FEMDEM_DRAINED;
    sc.final_strain = 6e-4;
    sc.checkpoint_every = 3;
    sc.n_history = 1;
    sc.history_points[0] = 5;
    femdem_sim a, b;
    femdem_error err;
    char ck[128], pa[128], pb[128];
    /* quasi-static cells (their tangents are in the checkpoint), then the reference rule
       with the elastic shortcut (its per-cell state is in the checkpoint) */
    for (int shortcut = 0; shortcut <= 1; shortcut++) {
    /* a loose check and a carried increment, so that cells are on the shortcut and
       carry pending strain across the checkpoint */
    if (shortcut) femdem_scene_reference_rule(&sc);
    sc.rve.elastic_shortcut = shortcut;
    sc.rve.elastic_tol = shortcut ? 0.5 : 0.05;
    sc.rve.elastic_strain = shortcut ? 2.5e-4 : 0;
    /* uninterrupted */
    sc.out_dir = dir_a;
    CHECK(femdem_sim_init(&a, &sc, &err) == FEMDEM_OK);
    CHECK(femdem_sim_run(&a, &err) == FEMDEM_OK);
    /* killed after step 4 (checkpoint at 3), then resumed */
    sc.out_dir = dir_b;
    CHECK(femdem_sim_init(&b, &sc, &err) == FEMDEM_OK);
    for (int s = 0; s < 4; s++) CHECK(femdem_sim_step(&b, &err) == FEMDEM_OK && femdem_sim_write_step(&b, &err) == FEMDEM_OK);
    femdem_sim_free(&b);
    snprintf(ck, sizeof ck, "%s/checkpoint.bin", dir_b);
    if (femdem_sim_resume_file(&b, &sc, ck, &err)) { printf("    %s\n", err.message); return 1; }
    CHECK(b.step == 3);
    CHECK(femdem_sim_run(&b, &err) == FEMDEM_OK);
    size_t nn = (size_t)a.mesh.n_nodes;
    CHECK(memcmp(a.model.u, b.model.u, sizeof(double) * 2 * nn) == 0);
    CHECK(memcmp(a.model.p, b.model.p, sizeof(double) * nn) == 0);
    for (int k = 0; k <= a.n_steps; k++) {
        CHECK(a.records[k].sigma1_eff == b.records[k].sigma1_eff);
        CHECK(a.records[k].p_mean == b.records[k].p_mean);
    }
    /* the history files agree line by line */
    char la[512], lb[512];
    snprintf(pa, sizeof pa, "%s/history.csv", dir_a);
    snprintf(pb, sizeof pb, "%s/history.csv", dir_b);
    FILE *fa = fopen(pa, "r"), *fb = fopen(pb, "r");
    CHECK(fa && fb);
    int lines = 0;
    while (fgets(la, sizeof la, fa)) {
        CHECK(fgets(lb, sizeof lb, fb) != NULL);
        CHECK(strcmp(la, lb) == 0);
        lines++;
    }
    CHECK(fgets(lb, sizeof lb, fb) == NULL);
    fclose(fa);
    fclose(fb);
    CHECK(a.cells.n_shortcut == b.cells.n_shortcut && a.cells.n_left == b.cells.n_left);
    CHECK(a.cells.n_answers == b.cells.n_answers && a.cells.n_settle_steps == b.cells.n_settle_steps);
    CHECK(a.cells.total_dem_steps == b.cells.total_dem_steps && a.cells.n_relaxed == b.cells.n_relaxed);
    if (!shortcut) CHECK(a.cells.n_answers > 0 && a.cells.n_settle_steps > 0);
    if (shortcut) CHECK(a.cells.n_shortcut > 0);
    NOTE("%s: resumed at step 3 of %d: identical u, p, records and %d history lines; %lld settled answers, %lld "
         "point-steps carried by the shortcut, %lld checks kept, %lld left",
         shortcut ? "reference rule, elastic shortcut" : "quasi-static", a.n_steps, lines, a.cells.n_answers,
         a.cells.n_shortcut, a.cells.n_checks, a.cells.n_left);
    if (!shortcut) {
        femdem_sim_free(&a);
        femdem_sim_free(&b);
    }
    }
    /* the same through caller memory: the size query gives the checkpoint file's size, a
       buffer one byte short is refused and left as it was, and a sim resumed from the
       image has the saved state; a damaged or short image is refused */
    size_t need = 0, got = 0;
    CHECK(femdem_sim_save(&a, NULL, 0, &need, &err) == FEMDEM_OK);
    snprintf(pa, sizeof pa, "%s/checkpoint.bin", dir_a);
    FILE *fs = fopen(pa, "rb");
    CHECK(fs && fseek(fs, 0, SEEK_END) == 0);
    CHECK(ftell(fs) == (long)need);
    fclose(fs);
    unsigned char *img = (unsigned char *)malloc(need);
    CHECK(img != NULL);
    memset(img, 0x5a, need);
    CHECK(femdem_sim_save(&a, img, need - 1, &got, &err) == FEMDEM_ERR_BAD_ARG);
    CHECK(got == 0 && img[0] == 0x5a && img[need - 2] == 0x5a);
    NOTE("image of %zu bytes; one byte short: %s", need, err.message);
    CHECK(femdem_sim_save(&a, img, need, &got, &err) == FEMDEM_OK && got == need);
    femdem_sim m;
    CHECK(femdem_sim_resume(&m, &sc, img, need, &err) == FEMDEM_OK);
    CHECK(m.step == a.step && m.cells.n_shortcut == a.cells.n_shortcut);
    CHECK(memcmp(m.model.u, a.model.u, sizeof(double) * 2 * (size_t)a.mesh.n_nodes) == 0);
    for (int k = 0; k <= a.n_steps; k++) CHECK(m.records[k].sigma1_eff == a.records[k].sigma1_eff);
    femdem_sim_free(&m);
    CHECK(femdem_sim_resume(&m, &sc, img, need - 1, &err) == FEMDEM_ERR_BAD_FILE);
    NOTE("short image: %s", err.message);
    img[need / 2] ^= 0x20;
    CHECK(femdem_sim_resume(&m, &sc, img, need, &err) == FEMDEM_ERR_BAD_FILE);
    NOTE("damaged image: %s", err.message);
    img[need / 2] ^= 0x20;
    {
        /* the image as versions 8 and 7 wrote it (each record ending after path_turns, or
           before path_travel; its own checksum) resumes to the same state with the fields
           it lacks 0; a version this code does not know is refused by name */
        int ints[4];
        double wall;
        long long counters[FEMDEM__N_COUNTERS];
        femdem__block blk[FEMDEM__N_BLOCKS];
        femdem__blocks(&a, ints, &wall, counters, blk);
        size_t off = 4 * sizeof(uint32_t) + sizeof(uint64_t); /* header and scene key */
        for (int k = 0; blk[k].p != (void *)a.records; k++) off += blk[k].n;
        const size_t nrec = (size_t)a.n_steps + 1, after = off + nrec * sizeof(femdem_record);
        unsigned char *old = (unsigned char *)malloc(need);
        CHECK(old != NULL);
        /* the older records' sizes as the compiler lays such a record out */
        struct record_v8 {
            _Alignas(femdem_record) unsigned char head[offsetof(femdem_record, path_turns)];
            int path_turns;
        };
        CHECK(femdem__record_bytes(8) == sizeof(struct record_v8));
        CHECK(femdem__record_bytes(7) == offsetof(femdem_record, path_travel));
        for (uint32_t version = 8; version >= 6; version--) {
            /* version 6 had the records of 7: refused by its number, not by its size */
            const size_t rec = femdem__record_bytes(version == 6 ? 7 : version);
            const size_t kept = version == 8 ? offsetof(femdem_record, path_jumps) : rec;
            const size_t n_old = need - nrec * (sizeof(femdem_record) - rec);
            CHECK(rec < sizeof(femdem_record) && kept <= rec);
            memcpy(old, img, off);
            for (size_t j = 0; j < nrec; j++) memcpy(old + off + j * rec, img + off + j * sizeof(femdem_record), rec);
            memcpy(old + off + nrec * rec, img + after, need - after - sizeof(uint64_t));
            memcpy(old + sizeof(uint32_t), &version, sizeof version);
            uint64_t h = femdem__fnv(FEMDEM__FNV_START, old, n_old - sizeof h);
            memcpy(old + n_old - sizeof h, &h, sizeof h);
            femdem_status rs = femdem_sim_resume(&m, &sc, old, n_old, &err);
            if (version == 6) {
                NOTE("version 6: %s", err.message);
                CHECK(rs == FEMDEM_ERR_BAD_FILE && strstr(err.message, "version 6") != NULL);
                break;
            }
            CHECK(rs == FEMDEM_OK);
            CHECK(m.step == a.step && m.cells.n_answers == a.cells.n_answers);
            CHECK(memcmp(m.model.u, a.model.u, sizeof(double) * 2 * (size_t)a.mesh.n_nodes) == 0);
            for (size_t j = 0; j < nrec; j++) {
                CHECK(memcmp(&m.records[j], &a.records[j], kept) == 0);
                CHECK(m.records[j].path_jumps == 0 && m.records[j].path_unguarded == 0 &&
                      m.records[j].path_jump_max == 0);
                if (version == 7) CHECK(m.records[j].path_travel == 0 && m.records[j].path_turns == 0);
            }
            femdem_sim_free(&m);
        }
        free(old);
    }
    free(img);
    /* a damaged or foreign checkpoint is refused */
    FILE *f = fopen(ck, "r+b");
    CHECK(f != NULL);
    fseek(f, 200, SEEK_SET);
    int c = fgetc(f);
    fseek(f, 200, SEEK_SET);
    fputc(c ^ 0x55, f);
    fclose(f);
    femdem_sim d;
    femdem_status st = femdem_sim_resume_file(&d, &sc, ck, &err);
    NOTE("damaged: %s", err.message);
    CHECK(st == FEMDEM_ERR_BAD_FILE);
    st = femdem_sim_resume_file(&d, &sc, cell, &err);
    NOTE("foreign: %s", err.message);
    CHECK(st == FEMDEM_ERR_BAD_FILE);
    femdem_scene other = sc;
    other.sigma3 = 31e6;
    snprintf(pa, sizeof pa, "%s/checkpoint.bin", dir_a);
    st = femdem_sim_resume_file(&d, &other, pa, &err);
    NOTE("other scene: %s", err.message);
    CHECK(st == FEMDEM_ERR_BAD_FILE);
    femdem_sim_free(&a);
    femdem_sim_free(&b);
    char cmd[300];
    snprintf(cmd, sizeof cmd, "rm -rf '%s' '%s'", dir_a, dir_b);
    CHECK(system(cmd) == 0);
    return 0;
}

/* The log of femdem_resume_at_step0: after step 1 (before its files), whether the
   checkpoint of step 0 is already there (user = its path). */
static int fdt_ckpt_seen = -1;
static void fdt_ckpt_probe(void *user, const char *message)
{
    if (strncmp(message, "step 1/", 7) == 0) {
        FILE *f = fopen((const char *)user, "rb");
        fdt_ckpt_seen = f != NULL;
        if (f) fclose(f);
    }
}

/* A run stopped before its first periodic checkpoint can be resumed: femdem_sim_run writes
   a checkpoint at step 0 before its first step, and a run resumed from it (stopped after
   step 1) ends with the uninterrupted run's displacements and records, bit for bit. */
static int test_femdem_resume_at_step0(void)
{
    const char *cell = fdt_cell_file();
    CHECK(cell != NULL);
    char dir_a[] = "/tmp/femdem_step0_a_XXXXXX", dir_b[] = "/tmp/femdem_step0_b_XXXXXX";
    CHECK(mkdtemp(dir_a) && mkdtemp(dir_b));
    femdem_scene sc;
    fdt_scene(&sc, cell);
    sc.condition = FEMDEM_UNDRAINED;
    sc.final_strain = 3e-4;
    sc.checkpoint_every = 10;
    char ck_a[128], ck_b[128];
    snprintf(ck_a, sizeof ck_a, "%s/checkpoint.bin", dir_a);
    snprintf(ck_b, sizeof ck_b, "%s/checkpoint.bin", dir_b);
    femdem_sim a, b;
    femdem_error err;
    sc.out_dir = dir_a;
    sc.log = fdt_ckpt_probe;
    sc.log_user = ck_a;
    CHECK(femdem_sim_init(&a, &sc, &err) == FEMDEM_OK);
    CHECK(femdem_sim_run(&a, &err) == FEMDEM_OK);
    NOTE("checkpoint.bin there after step 1 of %d (checkpoint_every = 10): %s", a.n_steps, fdt_ckpt_seen == 1 ? "yes" : "no");
    CHECK(fdt_ckpt_seen == 1);
    /* stopped after step 1: only the start's files and step 1's */
    sc.out_dir = dir_b;
    sc.log = NULL;
    CHECK(femdem_sim_init(&b, &sc, &err) == FEMDEM_OK);
    CHECK(femdem_sim_write_step(&b, &err) == FEMDEM_OK);
    CHECK(femdem_sim_step(&b, &err) == FEMDEM_OK && femdem_sim_write_step(&b, &err) == FEMDEM_OK);
    femdem_sim_free(&b);
    if (femdem_sim_resume_file(&b, &sc, ck_b, &err)) { printf("    %s\n", err.message); return 1; }
    CHECK(b.step == 0 && b.start_step == 0);
    CHECK(femdem_sim_run(&b, &err) == FEMDEM_OK);
    CHECK(memcmp(a.model.u, b.model.u, sizeof(double) * 2 * (size_t)a.mesh.n_nodes) == 0);
    CHECK(memcmp(a.model.p, b.model.p, sizeof(double) * (size_t)a.mesh.n_nodes) == 0);
    for (int k = 0; k <= a.n_steps; k++) CHECK(a.records[k].sigma1_eff == b.records[k].sigma1_eff);
    femdem_sim_free(&a);
    femdem_sim_free(&b);
    char cmd[300];
    snprintf(cmd, sizeof cmd, "rm -rf '%s' '%s'", dir_a, dir_b);
    CHECK(system(cmd) == 0);
    return 0;
}

/* sc is refused by femdem_scene_check with a message that names `name`. */
static int fdt_refused(const femdem_scene *sc, const char *name)
{
    femdem_error err;
    CHECK(femdem_scene_check(sc, &err) == FEMDEM_ERR_BAD_ARG && strstr(err.message, name));
    NOTE("%s", err.message);
    return 0;
}

static int test_femdem_bad_input(void)
{
    femdem_scene sc, keep;
    femdem_scene_default(&sc);
    femdem_error err;
    sc.sigma3 = NAN;
    CHECK(femdem_scene_check(&sc, &err) == FEMDEM_ERR_BAD_ARG);
    NOTE("%s", err.message);
    femdem_scene_default(&sc);
    sc.dt = -1;
    CHECK(femdem_scene_check(&sc, &err) == FEMDEM_ERR_BAD_ARG);
    NOTE("%s", err.message);
    femdem_scene_default(&sc);
    sc.nx = 0;
    keep = sc;
    femdem_sim sim;
    memset(&sim, 0x3c, sizeof sim);
    femdem_sim before = sim;
    CHECK(femdem_sim_init(&sim, &sc, &err) == FEMDEM_ERR_BAD_ARG);
    NOTE("%s", err.message);
    CHECK(memcmp(&sim, &before, sizeof sim) == 0);
    CHECK(memcmp(&sc, &keep, sizeof sc) == 0);
    femdem_scene_default(&sc);
    sc.rve.strain_per_step = 0;
    CHECK(femdem_scene_check(&sc, &err) == FEMDEM_ERR_BAD_ARG);
    NOTE("%s", err.message);
    /* one bad field on the defaults, refused with a message that names it */
#define FDT_REFUSED(field, value, name)                                                           \
    do {                                                                                         \
        femdem_scene_default(&sc);                                                               \
        sc.field = value;                                                                        \
        CHECK(fdt_refused(&sc, name) == 0);                                                      \
    } while (0)
    FDT_REFUSED(path_stall, -1, "path_stall");
    FDT_REFUSED(path_hopeless, 10001, "path_hopeless");
    FDT_REFUSED(path_jump, 0.5, "path_jump");
    FDT_REFUSED(path_hard, 2, "path_hard");
    FDT_REFUSED(path_shrink, 1.5, "path_shrink");
    FDT_REFUSED(line_search, 31, "line_search = 31");
    FDT_REFUSED(accept_within, 0.5, "accept_within");
    /* the solver's bounds hold for the scene: refused before a sim is made */
    FDT_REFUSED(max_iterations, 10001, "max_iterations = 10001");
    FDT_REFUSED(fluid_bulk_modulus, NAN, "fluid_bulk_modulus = nan: must be > 0 (Pa");
    FDT_REFUSED(fluid_viscosity, -1, "fluid_viscosity = -1: must be finite and > 0 (Pa s)");
#undef FDT_REFUSED
    femdem_scene_default(&sc);
    sc.cell_file = "/nonexistent/cell.rve";
    CHECK(femdem_sim_init(&sim, &sc, &err) == FEMDEM_ERR_CELL);
    NOTE("%s", err.message);
    CHECK(strcmp(femdem_status_name(FEMDEM_ERR_BAD_FILE), "FEMDEM_ERR_BAD_FILE") == 0);
    return 0;
}

static int test_femdem_decompose(void)
{
    /* F = R(eta) [[v0, gamma], [0, v1]] rebuilt from the parts, and the pure cases */
    const double eta = 0.3, v0 = 1.02, v1 = 0.97, gamma = 0.05;
    double c = cos(eta), s = sin(eta);
    double F[4] = { c * v0, c * gamma - s * v1, s * v0, s * gamma + c * v1 };
    double e, a, b, g;
    femdem_decompose(F, &e, &a, &b, &g);
    NOTE("decomposition: eta %.15g v0 %.15g v1 %.15g gamma %.15g", e, a, b, g);
    CHECK_NEAR(e, eta, 1e-14);
    CHECK_NEAR(a, v0, 1e-14);
    CHECK_NEAR(b, v1, 1e-14);
    CHECK_NEAR(g, gamma, 1e-14);
    double Fs[4] = { 1, 0.1, 0, 1 }; /* simple shear only */
    femdem_decompose(Fs, &e, &a, &b, &g);
    CHECK_NEAR(e, 0, 0);
    CHECK_NEAR(a, 1, 0);
    CHECK_NEAR(b, 1, 0);
    CHECK_NEAR(g, 0.1, 1e-16);
    return 0;
}


/* The reference rule is the reference implementation's solver whatever today's defaults
   are: 10 iterations, Aitken, no path, no halving, any residual committed. The defaults
   halve once after a path that gave up (README, "The drained run's step 37"). */
static int test_femdem_reference_rule_solver(void)
{
    femdem_scene sc;
    femdem_scene_default(&sc);
    CHECK(sc.max_cuts == 1 && sc.path_after > 0 && sc.accept_within > 0);
    femdem_scene_reference_rule(&sc);
    CHECK(sc.max_iterations == 10 && sc.relaxation == UPFEM_RELAX_AITKEN);
    CHECK(sc.path_after == 0 && sc.max_cuts == 0);
    CHECK(sc.accept_unconverged && sc.accept_within == 0);
    femdem_error err;
    CHECK(femdem_scene_check(&sc, &err) == FEMDEM_OK);
    return 0;
}

/* A cell driven far too fast (30 % strain in two DEM steps) blows up: the run stops with
   the load step and the Gauss point named, never a NaN in the results. */
static int test_femdem_blowup_reported(void)
{
    const char *cell = fdt_cell_file();
    CHECK(cell != NULL);
    femdem_scene sc;
    fdt_scene(&sc, cell);
    sc.final_strain = 0.3;
    sc.strain_rate = 0.3 / sc.dt;
    sc.rve.max_steps = 2;
    sc.max_cuts = 0;
    femdem_sim sim;
    femdem_error err;
    CHECK(femdem_sim_init(&sim, &sc, &err) == FEMDEM_OK);
    femdem_status st = femdem_sim_step(&sim, &err);
    NOTE("%s: %s", femdem_status_name(st), err.message);
    CHECK(st == FEMDEM_ERR_CELL);
    CHECK(strstr(err.message, "load step 1") && strstr(err.message, "Gauss point"));
    CHECK(sim.step == 0);
    for (int i = 0; i < 2 * sim.mesh.n_nodes; i++) CHECK(isfinite(sim.model.u[i]));
    femdem_sim_free(&sim);
    return 0;
}

/* Every floating-point input of a scene, NaN or an infinity, is refused by name before
   anything is allocated. A rigid fluid (K_f = +Inf) is the one infinity the scene accepts:
   the undrained step then keeps every Gauss point's volume and stays finite. */
typedef struct fdt_field {
    const char *name;
    size_t offset;
    int inf_ok;
} fdt_field;

#define FDT_F(f) { #f, offsetof(femdem_scene, f), 0 }
static int test_femdem_nonfinite_inputs(void)
{
    const fdt_field fields[] = {
        FDT_F(width), FDT_F(height), FDT_F(sigma3), FDT_F(strain_rate), FDT_F(dt), FDT_F(final_strain),
        FDT_F(weak_factor), FDT_F(weak_at[0]), FDT_F(weak_at[3]),
        { "fluid_bulk_modulus", offsetof(femdem_scene, fluid_bulk_modulus), 1 }, FDT_F(fluid_viscosity),
        FDT_F(grain_diameter), FDT_F(tortuosity), FDT_F(tol_force), FDT_F(tol_flow), FDT_F(snapshot_strain[0]),
        FDT_F(rve.strain_per_step), FDT_F(rve.damping), FDT_F(rve.fd_step), FDT_F(rve.elastic_strain),
        FDT_F(rve.elastic_tol), FDT_F(cell.radius_min), FDT_F(cell.radius_max), FDT_F(cell.density),
        FDT_F(cell.friction), FDT_F(cell.contact_modulus), FDT_F(cell.stiffness_ratio), FDT_F(cell.cohesion),
        FDT_F(cell.cohesion_factor), FDT_F(cell.thickness), FDT_F(cell.damping), FDT_F(cell.dt_safety),
        FDT_F(cell.density_scaling), FDT_F(cell.skin), FDT_F(cell.overlap_limit), FDT_F(cell.large_factor),
        FDT_F(cell.packing_friction), FDT_F(cell.packing_pressure), FDT_F(cell.confinement),
        FDT_F(cell.gas_porosity), FDT_F(progress_every),
    };
    const double bad[3] = { NAN, INFINITY, -INFINITY };
    int n_fields = (int)(sizeof fields / sizeof fields[0]), refused = 0;
    for (int f = 0; f < n_fields; f++)
        for (int b = 0; b < 3; b++) {
            femdem_scene sc;
            femdem_scene_default(&sc);
            sc.n_snapshots = 1;
            *(double *)((char *)&sc + fields[f].offset) = bad[b];
            femdem_error err;
            err.message[0] = 0;
            femdem_status st = femdem_scene_check(&sc, &err);
            if (fields[f].inf_ok && b == 1) {
                CHECK(st == FEMDEM_OK);
                continue;
            }
            /* the message names the field (cell fields without their "cell." prefix) */
            const char *leaf = strncmp(fields[f].name, "cell.", 5) ? fields[f].name : fields[f].name + 5;
            char stem[64];
            snprintf(stem, sizeof stem, "%.*s", (int)strcspn(leaf, "["), leaf);
            if (st != FEMDEM_ERR_BAD_ARG || !strstr(err.message, stem)) {
                printf("    %s = %g: %s, '%s'\n", fields[f].name, bad[b], femdem_status_name(st), err.message);
                return 1;
            }
            refused++;
            if (b == 0 && (f % 8 == 0)) NOTE("%s = nan: %s", fields[f].name, err.message);
        }
    NOTE("%d of %d non-finite values refused, each by name", refused, 3 * n_fields);
    /* rigid fluid */
    const char *cell = fdt_cell_file();
    CHECK(cell != NULL);
    femdem_scene sc;
    fdt_undrained_step(&sc, cell);
    sc.fluid_bulk_modulus = INFINITY;
    femdem_sim sim;
    femdem_error err;
    CHECK(femdem_sim_init(&sim, &sc, &err) == FEMDEM_OK);
    if (femdem_sim_step(&sim, &err)) { printf("    K_f = inf: %s\n", err.message); return 1; }
    double ev = 0;
    for (int g = 0; g < sim.model.n_points; g++) {
        const double *H = sim.model.grad_u + 4 * g;
        ev = fmax(ev, fabs(H[0] + H[3]));
        CHECK(isfinite(upfem_model_point_pressure(&sim.model, g)));
    }
    for (int i = 0; i < 2 * sim.mesh.n_nodes; i++) CHECK(isfinite(sim.model.u[i]));
    NOTE("K_f = inf: p = %.6g Pa, largest |eps_v| %.3g at eps1 = 1e-4", sim.records[1].p_mean, ev);
    CHECK(isfinite(sim.records[1].p_mean) && sim.records[1].p_mean > 0);
    CHECK(ev < 1e-3 * 1e-4);
    femdem_sim_free(&sim);
    return 0;
}
#undef FDT_F

/* The confinement's ends: sigma3 = 0 (a packing prepared at zero stress, dry) and
   200 MPa (undrained): the scene prepares its own small packing at sigma3, starts there, runs, and every
   number that leaves it is finite; the platens hold sigma3 on the sides. A negative
   confinement is refused. */
static int test_femdem_confinement_extremes(void)
{
    const double s3[2] = { 0.0, 200e6 };
    for (int k = 0; k < 2; k++) {
        femdem_scene sc;
        fdt_scene(&sc, NULL);
        sc.cell.n_particles = 120;
        sc.cell.n_large = 2;
        sc.cell.seed = 11;
        sc.sigma3 = s3[k];
        sc.condition = k ? FEMDEM_UNDRAINED : FEMDEM_DRY;
        sc.final_strain = 3e-4;
        sc.accept_unconverged = 1;
        femdem_sim sim;
        femdem_error err;
        if (femdem_sim_init(&sim, &sc, &err) || femdem_sim_run(&sim, &err)) {
            printf("    sigma3 = %g: %s\n", s3[k], err.message);
            return 1;
        }
        for (int i = 0; i < 2 * sim.mesh.n_nodes; i++) CHECK(isfinite(sim.model.u[i]));
        for (int i = 0; i < 4 * sim.model.n_points; i++) CHECK(isfinite(sim.model.stress[i]));
        for (int s = 0; s <= sim.step; s++)
            CHECK(isfinite(sim.records[s].sigma1_eff) && isfinite(sim.records[s].p_mean));
        const femdem_record *r = &sim.records[sim.step], *r0 = &sim.records[0];
        rve_info in;
        rve_cell_info(sim.cells.committed[0], &in);
        NOTE("sigma3 = %g MPa (%s): %d discs; at the start sigma1' = %.6g Pa, sigma3' = %.6g Pa; at eps1 = %.2g "
             "sigma1' = %.6g Pa, sigma3' = %.6g Pa, p = %.6g Pa", s3[k] / 1e6, k ? "undrained" : "dry",
             in.n_discs, r0->sigma1_eff, r0->sigma3_eff, r->eps1, r->sigma1_eff, r->sigma3_eff, r->p_mean);
        /* the packing is prepared at sigma3 (the cell's servo: 0.5 % of sigma3, or of the
           compaction's stress level, 1.5 MPa, at 0) */
        CHECK_NEAR(r0->sigma1_eff, s3[k], 0.005 * fmax(s3[k], 1.5e6));
        CHECK_NEAR(r0->sigma3_eff, s3[k], 0.005 * fmax(s3[k], 1.5e6));
        CHECK(r->sigma1_eff > r->sigma3_eff);
        CHECK_NEAR(r->sigma3_eff + r->p_mean, s3[k], 0.02 * s3[k] + 1e3);
        femdem_sim_free(&sim);
    }
    femdem_scene sc;
    femdem_scene_default(&sc);
    sc.sigma3 = -1e6;
    femdem_error err;
    CHECK(femdem_scene_check(&sc, &err) == FEMDEM_ERR_BAD_ARG);
    NOTE("%s", err.message);
    return 0;
}

/* The scene's log lines, gathered into a buffer (user = fdt_log_buf). */
typedef struct fdt_log_buf {
    char text[8192];
    size_t n;
} fdt_log_buf;

static void fdt_log(void *user, const char *message)
{
    fdt_log_buf *b = (fdt_log_buf *)user;
    int k = snprintf(b->text + b->n, sizeof b->text - b->n, "%s\n", message);
    if (k > 0) b->n += (size_t)k < sizeof b->text - b->n ? (size_t)k : sizeof b->text - 1 - b->n;
}

/* A given packing starts at the scene's sigma3: one prepared at 30 MPa is used bit for bit
   in a 30 MPa scene, and re-confined (the log says from what and how) in a 40 MPa one,
   whose cells and first record then carry 40 MPa within the preparation's tolerance (0.5 %)
   while the caller's packing stays as it was. One that cannot be brought there is refused
   with both pressures named. */
static int test_femdem_packing_fits_sigma3(void)
{
    const char *path = fdt_cell_file();
    CHECK(path != NULL);
    rve_cell c = { 0 };
    rve_error re;
    CHECK(rve_cell_load_file(&c, path, &re) == RVE_OK);
    size_t n = 0, m = 0;
    CHECK(rve_cell_save(&c, NULL, 0, &n, NULL) == RVE_OK);
    unsigned char *img = malloc(n), *got = malloc(n);
    CHECK(img && got);
    CHECK(rve_cell_save(&c, img, n, NULL, NULL) == RVE_OK);
    const double s3[2] = { 30e6, 40e6 };
    for (int k = 0; k < 2; k++) {
        femdem_scene sc;
        fdt_scene(&sc, NULL);
        femdem_scene_reference_rule(&sc); /* the cells are the packing's bytes (no settling) */
        sc.packing = &c;
        sc.sigma3 = s3[k];
        sc.weak_points = 0;
        sc.final_strain = 1e-4;
        fdt_log_buf log = { { 0 }, 0 };
        sc.log = fdt_log;
        sc.log_user = &log;
        femdem_sim sim;
        femdem_error err;
        CHECK(femdem_sim_init(&sim, &sc, &err) == FEMDEM_OK);
        const femdem_record *r0 = &sim.records[0];
        rve_info in;
        rve_cell_info(sim.cells.committed[0], &in);
        NOTE("sigma3 = %g MPa: cells at %.6g %.6g MPa, sigma1' = %.6g MPa at step 0; log: %s", s3[k] / 1e6, -in.stress[0] / 1e6,
             -in.stress[3] / 1e6, r0->sigma1_eff / 1e6, log.n ? log.text : "(none)");
        if (k == 0) {
            CHECK(rve_cell_save(sim.cells.committed[0], NULL, 0, &m, NULL) == RVE_OK);
            CHECK(m == n);
            CHECK(rve_cell_save(sim.cells.committed[0], got, n, NULL, NULL) == RVE_OK);
            CHECK(memcmp(got, img, n) == 0);
            CHECK(strstr(log.text, "re-confined") == NULL);
            CHECK(sim.packing.block == NULL);
        } else {
            CHECK(strstr(log.text, "re-confined") != NULL);
            CHECK(strstr(log.text, "not sigma3 = 40 MPa") != NULL);
            CHECK(sim.packing.block != NULL); /* kept for cell.rve */
        }
        for (int g = 0; g < sim.model.n_points; g++) {
            rve_cell_info(sim.cells.committed[g], &in);
            CHECK_NEAR(-in.stress[0], s3[k], 0.005 * s3[k]);
            CHECK_NEAR(-in.stress[3], s3[k], 0.005 * s3[k]);
        }
        CHECK_NEAR(r0->sigma1_eff, s3[k], 0.005 * s3[k]);
        femdem_sim_free(&sim);
    }
    CHECK(rve_cell_save(&c, got, n, NULL, NULL) == RVE_OK);
    CHECK(memcmp(got, img, n) == 0);
    /* a step budget (one chunk of 500 steps, at most 1 % of strain) too small to get to
       300 MPa: refused, with both pressures */
    c.s.params.max_steps = 1;
    femdem_scene sc;
    fdt_scene(&sc, NULL);
    sc.packing = &c;
    sc.sigma3 = 300e6;
    femdem_sim sim;
    femdem_error err;
    CHECK(femdem_sim_init(&sim, &sc, &err) == FEMDEM_ERR_CELL);
    NOTE("%s", err.message);
    CHECK(strstr(err.message, "from 30") != NULL && strstr(err.message, "sigma3 = 300 MPa") != NULL);
    CHECK(sim.records == NULL);
    free(img);
    free(got);
    rve_cell_free(&c);
    return 0;
}

/* A zero increment. Reference rule: with no time either (the model's first read-out) a
   cell returns its committed stress bit for bit and runs no DEM step; with time it runs
   the minimum steps and stays where it was. Quasi-static cells: the cells start from the
   packing brought to rest, and a zero increment answers with that state bit for bit,
   with or without time, and no DEM step. A scene with no strain rate is refused. */
static int test_femdem_zero_increment(void)
{
    rve_cell proto = { 0 };
    CHECK(fdt_load_cell(&proto) == 0);
    for (int qs = 0; qs <= 1; qs++) {
    femdem_rve_options o;
    if (qs) femdem_rve_options_default(&o);
    else femdem_rve_options_reference(&o);
    femdem_cells fc;
    CHECK(femdem_cells_init(&fc, 2, &proto, NULL, &o, NULL) == FEMDEM_OK);
    long long at_init = fc.total_dem_steps;
    CHECK(qs ? at_init >= o.settle_window : at_init == 0);
    upfem_material mat = femdem_cells_material(&fc);
    double dH[8] = { 0 }, s[8], D[32], por[2], s0[4];
    rve_cell_stress(fc.committed[0], s0);
    if (mat.begin) mat.begin(mat.user);
    CHECK(mat.trial(mat.user, 2, dH, 0.0, s, D, por, NULL) == UPFEM_OK);
    CHECK(memcmp(s, s0, sizeof s0) == 0 && memcmp(s + 4, s0, sizeof s0) == 0);
    CHECK(fc.total_dem_steps == at_init);
    CHECK(por[0] == rve_cell_porosity(fc.committed[0]));
    CHECK(mat.trial(mat.user, 2, dH, 10.0, s, D, por, NULL) == UPFEM_OK);
    CHECK(fc.total_dem_steps == at_init + (qs ? 0 : 2 * o.min_steps));
    double drift = 0;
    for (int k = 0; k < 4; k++) drift = fmax(drift, fabs(s[k] - s0[k]));
    if (qs) {
        double p0[4];
        rve_cell_stress(&proto, p0);
        NOTE("quasi-static: the packing brought to rest in %lld DEM steps (stress moved by %.3g Pa); a zero increment "
             "then runs no DEM, with or without time", at_init, fabs(s0[0] - p0[0]));
        CHECK(drift == 0 && (!mat.unsettled || mat.unsettled(mat.user) == 0));
    } else
        NOTE("reference rule: no DEM without time; %d steps with time, stress drift %.3g Pa of %.3g Pa", o.min_steps,
             drift, fabs(s0[0]));
    for (int k = 0; k < 8; k++) CHECK(isfinite(s[k]));
    CHECK(drift < 1e-3 * fabs(s0[0]));
    CHECK(mat.commit(mat.user, 2, NULL) == UPFEM_OK);
    femdem_cells_free(&fc);
    }
    rve_cell_free(&proto);
    femdem_scene sc;
    femdem_scene_default(&sc);
    sc.strain_rate = 0;
    femdem_error err;
    CHECK(femdem_scene_check(&sc, &err) == FEMDEM_ERR_BAD_ARG);
    CHECK(strstr(err.message, "strain_rate") != NULL);
    NOTE("%s", err.message);
    return 0;
}

/* A trial in which one point's increment is past what a cell takes (|dH| >= 1) is refused
   before any cell runs: no DEM step for the other point, and the cells as before it (the
   next trial answers as on cells that never saw it). */
static int test_femdem_refused_increment(void)
{
    rve_cell proto = { 0 };
    CHECK(fdt_load_cell(&proto) == 0);
    femdem_rve_options o;
    femdem_rve_options_default(&o);
    femdem_cells fc, fresh;
    CHECK(femdem_cells_init(&fc, 2, &proto, NULL, &o, NULL) == FEMDEM_OK);
    CHECK(femdem_cells_init(&fresh, 2, &proto, NULL, &o, NULL) == FEMDEM_OK);
    upfem_material mat = femdem_cells_material(&fc), mat_fresh = femdem_cells_material(&fresh);
    double small[8] = { -1e-4, 0, 0, 3e-5, -1e-4, 0, 0, 3e-5 }, wild[8];
    memcpy(wild, small, sizeof wild);
    wild[4] = -1.5;
    double s[8], D[32], por[2], s_fresh[8], D_fresh[32], por_fresh[2];
    upfem_error err;
    mat.begin(mat.user);
    CHECK(mat.trial(mat.user, 2, small, 10.0, s, D, por, &err) == UPFEM_OK);
    long long before = fc.total_dem_steps;
    CHECK(mat.trial(mat.user, 2, wild, 10.0, s, D, por, &err) == UPFEM_ERR_MATERIAL);
    CHECK(strstr(err.message, "Gauss point 1") != NULL && fc.n_refused == 1);
    CHECK(strstr(err.message, "from its last answer") != NULL);
    CHECK(fc.total_dem_steps == before);
    NOTE("%s", err.message);
    /* the trial after it goes on from the answer before it, as on cells that never saw it */
    small[0] = small[4] = -1.2e-4;
    CHECK(mat.trial(mat.user, 2, small, 10.0, s, D, por, &err) == UPFEM_OK);
    mat_fresh.begin(mat_fresh.user);
    double first[8] = { -1e-4, 0, 0, 3e-5, -1e-4, 0, 0, 3e-5 };
    CHECK(mat_fresh.trial(mat_fresh.user, 2, first, 10.0, s_fresh, D_fresh, por_fresh, &err) == UPFEM_OK);
    long long fresh_before = fresh.total_dem_steps;
    CHECK(mat_fresh.trial(mat_fresh.user, 2, small, 10.0, s_fresh, D_fresh, por_fresh, &err) == UPFEM_OK);
    CHECK(memcmp(s, s_fresh, sizeof s) == 0 && memcmp(por, por_fresh, sizeof por) == 0);
    CHECK(fc.total_dem_steps - before == fresh.total_dem_steps - fresh_before && fc.total_dem_steps > before);
    /* a NaN increment is refused alike */
    wild[4] = -1e-4;
    wild[1] = NAN;
    CHECK(mat.trial(mat.user, 2, wild, 10.0, s, D, por, &err) == UPFEM_ERR_MATERIAL);
    CHECK(strstr(err.message, "Gauss point 0") != NULL && fc.n_refused == 2);
    NOTE("%s", err.message);
    /* a try's first trial applies the whole increment, from the committed cell */
    mat.begin(mat.user);
    wild[1] = 0;
    wild[7] = 2.0;
    CHECK(mat.trial(mat.user, 2, wild, 10.0, s, D, por, &err) == UPFEM_ERR_MATERIAL);
    CHECK(strstr(err.message, "Gauss point 1") != NULL && strstr(err.message, "|dH| 2, from the committed cell") != NULL);
    CHECK(fc.n_refused == 3 && fc.total_dem_steps == before + (fresh.total_dem_steps - fresh_before));
    NOTE("%s", err.message);
    femdem_cells_free(&fc);
    femdem_cells_free(&fresh);
    rve_cell_free(&proto);
    return 0;
}

/* The DEM steps a trial counts are the steps its cells ran: a cell driven past its overlap
   limit stops there, far short of the steps its increment was given (before, the whole of
   them was counted, and a failed trial looked hundreds of times dearer than it was). */
static int test_femdem_failed_trial_steps(void)
{
    rve_cell proto = { 0 };
    CHECK(fdt_load_cell(&proto) == 0);
    femdem_rve_options o;
    femdem_rve_options_default(&o);
    femdem_cells fc;
    CHECK(femdem_cells_init(&fc, 2, &proto, NULL, &o, NULL) == FEMDEM_OK);
    upfem_material mat = femdem_cells_material(&fc);
    double dH[8] = { -1e-4, 0, 0, 3e-5, -0.9, 0, 0, -0.9 }, s[8], D[32], por[2];
    int given = femdem_rve_steps(&o, dH + 4);
    upfem_error err;
    mat.begin(mat.user);
    long long before = fc.total_dem_steps;
    CHECK(mat.trial(mat.user, 2, dH, 10.0, s, D, por, &err) == UPFEM_ERR_MATERIAL);
    CHECK(strstr(err.message, "Gauss point 1") != NULL && strstr(err.message, "overlap") != NULL);
    long long ran1 = fc.trial[1]->s.steps - fc.committed[1]->s.steps, ran0 = fc.trial[0]->s.steps - fc.committed[0]->s.steps;
    CHECK(ran1 > 0 && ran1 < given / 5);
    CHECK(fc.dem_steps[1] == ran1 && fc.dem_steps[0] == ran0 && fc.total_dem_steps - before == ran0 + ran1);
    NOTE("the failing cell ran %lld of the %d DEM steps its increment was given (%s); the other one %lld", ran1, given,
         err.message, ran0);
    femdem_cells_free(&fc);
    rve_cell_free(&proto);
    return 0;
}

/* The answer of a quasi-static cell does not depend on how many DEM steps its increment
   was spread over (beyond the rest check's tolerance), while the reference rule's
   dynamic answer does: one increment of 2e-4 axial compression with 10 and with 100 DEM
   steps, from the same committed cell. */
static int qs_answer(const rve_cell *proto, int quasi_static, double strain_per_step, double s[4], double *tol,
                     long long *steps)
{
    femdem_rve_options o;
    if (quasi_static) femdem_rve_options_default(&o);
    else femdem_rve_options_reference(&o);
    o.strain_per_step = strain_per_step;
    femdem_cells fc;
    CHECK(femdem_cells_init(&fc, 1, proto, NULL, &o, NULL) == FEMDEM_OK);
    upfem_material mat = femdem_cells_material(&fc);
    double dH[4] = { 0, 0, 0, -2e-4 }, D[16], por;
    if (mat.begin) mat.begin(mat.user);
    long long before = fc.total_dem_steps;
    CHECK(mat.trial(mat.user, 1, dH, 1.0, s, D, &por, NULL) == UPFEM_OK);
    CHECK(!mat.unsettled || mat.unsettled(mat.user) == 0);
    *tol = o.settle_tol * fc.qs_scale;
    *steps = fc.total_dem_steps - before;
    for (int k = 0; k < 16; k++) CHECK(isfinite(D[k]));
    femdem_cells_free(&fc);
    return 0;
}

static int test_femdem_quasi_static_answer(void)
{
    rve_cell proto = { 0 };
    CHECK(fdt_load_cell(&proto) == 0);
    double gap[2], tol = 0;
    for (int qs = 0; qs <= 1; qs++) {
        double s10[4], s100[4], t;
        long long n10, n100;
        CHECK(qs_answer(&proto, qs, 2e-5, s10, &t, &n10) == 0);
        CHECK(qs_answer(&proto, qs, 2e-6, s100, &t, &n100) == 0);
        if (qs) tol = t;
        gap[qs] = 0;
        for (int k = 0; k < 4; k++) gap[qs] = fmax(gap[qs], fabs(s10[k] - s100[k]));
        NOTE("%s: 10 and 100 DEM steps for the increment (%lld and %lld steps in all) give sigma_yy %.6g and %.6g MPa: "
             "%.3g Pa apart", qs ? "quasi-static" : "reference rule", n10, n100, -s10[3] / 1e6, -s100[3] / 1e6, gap[qs]);
    }
    NOTE("rest check: %.3g Pa (settle_tol x stress scale)", tol);
    CHECK(gap[1] <= 2 * tol);
    CHECK(gap[0] > 10 * gap[1]);
    rve_cell_free(&proto);
    return 0;
}

/* The cells' mark and restore (the solver's line search): after a trial A, marked, a trial
   B far past the cell's strength breaks bonds; restored, the next trial C must give the
   bytes of A then C, as if B had not been made. Without the restore, C goes on from B's
   cell, and its broken bonds show in C's answer. */
static int marked_sequence(const rve_cell *proto, int with_b, int restore, double s[4], int *broken_by_b)
{
    femdem_rve_options o;
    femdem_rve_options_default(&o);
    femdem_cells fc;
    CHECK(femdem_cells_init(&fc, 1, proto, NULL, &o, NULL) == FEMDEM_OK);
    upfem_material mat = femdem_cells_material(&fc);
    CHECK(mat.mark && mat.restore);
    double A[4] = { 0, 0, 0, -2e-4 }, B[4] = { 2e-3, 0, 0, -6e-3 }, C[4] = { 0, 0, 0, -3e-4 }, D[16], por, t[4];
    mat.begin(mat.user);
    CHECK(mat.trial(mat.user, 1, A, 1.0, t, D, &por, NULL) == UPFEM_OK);
    CHECK(mat.mark(mat.user, NULL) == UPFEM_OK);
    int at_a = rve_cell_broken_bonds(fc.trial[0]);
    *broken_by_b = 0;
    if (with_b) {
        CHECK(mat.trial(mat.user, 1, B, 1.0, t, D, &por, NULL) == UPFEM_OK);
        *broken_by_b = rve_cell_broken_bonds(fc.trial[0]) - at_a;
    }
    if (restore) mat.restore(mat.user);
    CHECK(mat.trial(mat.user, 1, C, 1.0, s, D, &por, NULL) == UPFEM_OK);
    femdem_cells_free(&fc);
    return 0;
}

static int test_femdem_mark_restore(void)
{
    rve_cell proto = { 0 };
    CHECK(fdt_load_cell(&proto) == 0);
    double plain[4], restored[4], kept[4];
    int broken, broken2, none;
    CHECK(marked_sequence(&proto, 0, 0, plain, &none) == 0);
    CHECK(marked_sequence(&proto, 1, 1, restored, &broken) == 0);
    CHECK(marked_sequence(&proto, 1, 0, kept, &broken2) == 0);
    NOTE("trial B broke %d bonds; sigma_yy after C: %.9g MPa from A, %.9g restored after B, %.9g going on from B",
         broken, -plain[3] / 1e6, -restored[3] / 1e6, -kept[3] / 1e6);
    CHECK(broken > 0 && broken2 == broken);
    CHECK(memcmp(plain, restored, sizeof plain) == 0);
    CHECK(fabs(kept[3] - plain[3]) > 1e-3 * fabs(plain[3]));
    rve_cell_free(&proto);
    return 0;
}

/* Inexact Newton (rve.settle_loose): a trial after a large force residual settles its cell
   only loosely, and that answer must count as still settling; the next trial at the same
   increment after a small residual must settle it on (not reuse the loose answer), to the
   answer of a run that settled tightly throughout, within the rest check. */
static int loose_run(const rve_cell *proto, double settle_loose, const double residual[2], double s[4],
                     long long settle_steps[2], int unsettled[2], double *tol)
{
    femdem_rve_options o;
    femdem_rve_options_default(&o);
    o.settle_loose = settle_loose;
    o.predict = false; /* without the predicted fluctuation the cell settles over several windows */
    femdem_cells fc;
    CHECK(femdem_cells_init(&fc, 1, proto, NULL, &o, NULL) == FEMDEM_OK);
    upfem_material mat = femdem_cells_material(&fc);
    CHECK((settle_loose > 0) == (mat.residual != NULL));
    double dH1[4] = { 0, 0, 0, -2e-4 }, dH2[4] = { 1e-5, 0, 0, -3e-4 }, D[16], por;
    mat.begin(mat.user);
    if (mat.residual) mat.residual(mat.user, -1);
    CHECK(mat.trial(mat.user, 1, dH1, 1.0, s, D, &por, NULL) == UPFEM_OK);
    CHECK(mat.unsettled(mat.user) == 0);
    for (int k = 0; k < 2; k++) {
        if (mat.residual) mat.residual(mat.user, residual[k]);
        long long before = fc.n_settle_steps;
        CHECK(mat.trial(mat.user, 1, dH2, 1.0, s, D, &por, NULL) == UPFEM_OK);
        settle_steps[k] = fc.n_settle_steps - before;
        unsettled[k] = mat.unsettled(mat.user);
    }
    *tol = o.settle_tol * fc.qs_scale;
    femdem_cells_free(&fc);
    return 0;
}

static int test_femdem_loose_settling(void)
{
    rve_cell proto = { 0 };
    CHECK(fdt_load_cell(&proto) == 0);
    const double big_then_small[2] = { 0.5, 1e-3 };
    double s_ref[4], s[4], tol;
    long long steps_ref[2], steps[2];
    int uns_ref[2], uns[2];
    CHECK(loose_run(&proto, 0, big_then_small, s_ref, steps_ref, uns_ref, &tol) == 0);
    CHECK(loose_run(&proto, 0.01, big_then_small, s, steps, uns, &tol) == 0);
    double gap = 0;
    for (int k = 0; k < 4; k++) gap = fmax(gap, fabs(s[k] - s_ref[k]));
    NOTE("settled tightly: %lld settling steps (then %lld, reused); loosely after a residual of 0.5: %lld steps, %d point "
         "still settling, then %lld more steps and %d; answers %.3g Pa apart (rest check %.3g Pa)", steps_ref[0],
         steps_ref[1], steps[0], uns[0], steps[1], uns[1], gap, tol);
    CHECK(uns_ref[0] == 0 && uns_ref[1] == 0 && steps_ref[1] == 0);
    CHECK(uns[0] == 1 && uns[1] == 0);     /* the loose answer was not final, the next one is */
    CHECK(steps[0] < steps_ref[0] && steps[1] > 0);
    CHECK(gap <= 2 * tol);
    rve_cell_free(&proto);
    return 0;
}

/* The 2x4 undrained scene on the test cell, 25 load steps of 2e-4 to 0.5 %, well past its
   peak, unconverged steps committed. */
static int fdt_post_peak_scene(femdem_scene *sc)
{
    const char *cell = fdt_cell_file();
    CHECK(cell != NULL);
    fdt_scene(sc, cell);
    sc->ny = 4;
    sc->condition = FEMDEM_UNDRAINED;
    sc->dt = 20;
    sc->final_strain = 0.005;
    sc->accept_unconverged = 1;
    return 0;
}

/* accept_within: the 2x4 undrained scene with two Newton iterations a step and no path
   commits unconverged steps; with a limit just under the first large residual it commits,
   the run stops in that step, naming the limit, and the steps before it are the same. */
/* A step that fails once p has come within 5 % of sigma3 and sigma1' under 5 % of it says
   that the specimen has all but liquefied (the states of the 6x10 undrained run that
   stopped at 1.77 %), and one that fails with effective stress left, or a dry one, does
   not. */
static int test_femdem_liquefied_note(void)
{
    femdem_sim sim;
    memset(&sim, 0, sizeof sim);
    femdem_record rec[2];
    memset(rec, 0, sizeof rec);
    sim.records = rec;
    sim.step = 1;
    sim.scene.sigma3 = 40e6;
    const struct { int condition; double s1, p; int said; } cases[] = {
        { FEMDEM_UNDRAINED, 1.12e6, 39.86e6, 1 }, /* step 177 of that run */
        { FEMDEM_UNDRAINED, 1.12e6, 30e6, 0 },    /* sigma3 - p = 10 MPa */
        { FEMDEM_UNDRAINED, 8e6, 39.86e6, 0 },    /* sigma1' = 8 MPa */
        { FEMDEM_DRAINED, 1.12e6, 39.86e6, 1 },
        { FEMDEM_DRY, 1.12e6, 0, 0 },
        { FEMDEM_DRY, 1.12e6, 39.86e6, 0 },       /* no fluid: no pressure to lose the skeleton to */
    };
    for (size_t k = 0; k < sizeof cases / sizeof cases[0]; k++) {
        sim.scene.condition = cases[k].condition;
        rec[1].sigma1_eff = cases[k].s1;
        rec[1].p_mean = cases[k].p;
        char msg[512] = "load step 2: not converged";
        femdem__liquefied_note(&sim, msg, sizeof msg);
        const int said = strstr(msg, "liquefied") != NULL;
        if (k == 0) NOTE("%s", msg);
        CHECK(said == cases[k].said);
        CHECK(!strncmp(msg, "load step 2: not converged", 26));
        if (said) CHECK(strstr(msg, "sigma1' = 1.12 MPa") && strstr(msg, "sigma3 - p = 0.14 MPa"));
    }
    /* a full message buffer stays terminated */
    char full[32];
    memset(full, 'x', sizeof full - 1);
    full[sizeof full - 1] = 0;
    sim.scene.condition = FEMDEM_UNDRAINED;
    rec[1].sigma1_eff = 1.12e6;
    rec[1].p_mean = 39.86e6;
    femdem__liquefied_note(&sim, full, sizeof full);
    CHECK(strlen(full) == sizeof full - 1);
    return 0;
}

static int test_femdem_accept_within(void)
{
    femdem_scene sc;
    CHECK(fdt_post_peak_scene(&sc) == 0);
    sc.max_iterations = 2;
    sc.path_after = 0;
    sc.accept_within = 0;
    femdem_sim a, b;
    femdem_error err;
    CHECK(femdem_sim_init(&a, &sc, &err) == FEMDEM_OK);
    CHECK(femdem_sim_run(&a, &err) == FEMDEM_OK);
    int first = 0;
    for (int k = 1; k <= a.n_steps && !first; k++)
        if (a.records[k].res_force > 2 * sc.tol_force) first = k;
    CHECK(first > 1);
    double limit = 0.99 * a.records[first].res_force / sc.tol_force;
    for (int k = 1; k < first; k++) CHECK(a.records[k].res_force <= limit * sc.tol_force);
    NOTE("any residual: step %d committed at force residual %.3g; limit %.4g times the tolerance", first,
         a.records[first].res_force, limit);
    sc.accept_within = limit;
    CHECK(femdem_sim_init(&b, &sc, &err) == FEMDEM_OK);
    femdem_status st = femdem_sim_run(&b, &err);
    NOTE("with the limit: %s: %s", femdem_status_name(st), err.message);
    CHECK(st == FEMDEM_ERR_SOLVER && strstr(err.message, "accept_within"));
    CHECK(!strstr(err.message, "liquefied")); /* its effective stresses are tens of MPa */
    CHECK(b.step == first - 1);
    for (int k = 1; k < first; k++)
        CHECK(b.records[k].sigma1_eff == a.records[k].sigma1_eff && b.records[k].p_mean == a.records[k].p_mean &&
              b.records[k].res_force == a.records[k].res_force);
    femdem_sim_free(&a);
    femdem_sim_free(&b);
    return 0;
}

/* After the peak (fdt_post_peak_scene): every load step must converge (force residual
   below the tolerance with every cell at rest; the steps where the band snaps back by
   following the path), and the peak must lie inside the run with a softening after it. */
static int test_femdem_post_peak_converges(void)
{
    femdem_scene sc;
    CHECK(fdt_post_peak_scene(&sc) == 0);
    femdem_sim sim;
    femdem_error err;
    CHECK(femdem_sim_init(&sim, &sc, &err) == FEMDEM_OK);
    if (femdem_sim_run(&sim, &err)) { printf("    %s\n", err.message); return 1; }
    int converged = 0, its = 0, on_path = 0, peak = femdem_sim_peak_step(&sim);
    double back = 0, travel = 0, incr = sim.records[1].eps1 - sim.records[0].eps1;
    int turns = 0;
    for (int k = 1; k <= sim.n_steps; k++) {
        const femdem_record *r = &sim.records[k];
        converged += r->converged;
        its += r->newton_iters;
        on_path += r->path_substeps > 0;
        back = fmax(back, r->path_back);
        travel += r->path_travel;
        turns += r->path_turns;
        /* on the path the platen travels the step's increment and twice its way back at
           least, turning to come on again; off it nothing */
        if (r->path_substeps) {
            CHECK(r->path_travel >= (incr + 2 * r->path_back) * (1 - 1e-9));
            CHECK(r->path_back == 0 || r->path_turns >= 1);
        } else
            CHECK(r->path_travel == 0 && r->path_turns == 0);
    }
    const femdem_record *rp = &sim.records[peak], *rl = &sim.records[sim.n_steps];
    NOTE("%d of %d load steps converged, %.2f iterations each; peak %.4g MPa at %.3f %%, %.4g MPa at %.2f %%; "
         "%lld settled answers, %lld DEM steps (%lld settling), %lld reused, %lld relaxed tangents",
         converged, sim.n_steps, (double)its / sim.n_steps, rp->sigma1_eff / 1e6, 100 * rp->eps1, rl->sigma1_eff / 1e6,
         100 * rl->eps1, sim.cells.n_answers, sim.cells.total_dem_steps, sim.cells.n_settle_steps, sim.cells.n_reused,
         sim.cells.n_relaxed);
    NOTE("%d load steps followed the path through a snap-back, the platen back by up to %.4f %%; on the path it "
         "travelled %.4f %% in all (%.1f increments) and turned %d times",
         on_path, 100 * back, 100 * travel, travel / incr, turns);
    CHECK(converged == sim.n_steps);
    CHECK(peak > 1 && peak < sim.n_steps);
    CHECK(rl->sigma1_eff < 0.95 * rp->sigma1_eff);
    femdem_sim_free(&sim);
    return 0;
}

/* The line search (scene.line_search) on that scene, 2x2 elements, past its peak: the
   halved corrections go back to the marked iterate's cells, every step converges, and the
   bytes do not depend on the thread count (mark and restore work point by point). */
static int test_femdem_line_search(void)
{
    femdem_scene sc;
    CHECK(fdt_post_peak_scene(&sc) == 0);
    sc.line_search = 4;
    sc.ny = 2; /* 2x2 elements, through the peak (0.34 %) and its first halvings */
    sc.final_strain = 0.004;
    femdem_sim a, b;
    int ha, hb;
    CHECK(fdt_run_steps(&sc, 1, -1, &a, &ha) == 0);
    CHECK(fdt_run_steps(&sc, 2, -1, &b, &hb) == 0);
#ifdef _OPENMP
    omp_set_num_threads(omp_get_num_procs());
#endif
    int converged = 0, its = 0, peak = femdem_sim_peak_step(&a);
    for (int k = 1; k <= a.n_steps; k++) {
        converged += a.records[k].converged;
        its += a.records[k].newton_iters;
        CHECK(a.records[k].sigma1_eff == b.records[k].sigma1_eff && a.records[k].p_mean == b.records[k].p_mean);
        CHECK(a.records[k].newton_iters == b.records[k].newton_iters);
    }
    size_t nn = (size_t)a.mesh.n_nodes;
    CHECK(memcmp(a.model.u, b.model.u, sizeof(double) * 2 * nn) == 0);
    CHECK(memcmp(a.model.p, b.model.p, sizeof(double) * nn) == 0);
    NOTE("line search 4: %d of %d load steps converged, %.2f iterations each, %d halvings (the same on 2 threads); "
         "peak %.4g MPa at %.3f %%, %.4g MPa at %.2f %%; %lld DEM steps", converged, a.n_steps,
         (double)its / a.n_steps, ha, a.records[peak].sigma1_eff / 1e6, 100 * a.records[peak].eps1,
         a.records[a.n_steps].sigma1_eff / 1e6, 100 * a.records[a.n_steps].eps1, a.cells.total_dem_steps);
    CHECK(converged == a.n_steps);
    CHECK(ha > 0 && ha == hb);
    femdem_sim_free(&a);
    femdem_sim_free(&b);
    return 0;
}

/* A scene run to its end (or its failure), its path's counts summed over the steps. */
typedef struct fdt_path_counts {
    int steps, converged, jumps, unguarded;
    double jump_max;
    double jump_max_guarded; /* over the steps whose path kept its guard throughout */
    int records_off; /* steps whose record (steps.csv's row) disagrees with the step's info */
} fdt_path_counts;

static femdem_status fdt_run_path(const femdem_scene *sc, fdt_path_counts *c, femdem_error *err)
{
    memset(c, 0, sizeof *c);
    femdem_sim sim;
    femdem_status st = femdem_sim_init(&sim, sc, err);
    if (st) return st;
    while (sim.step < sim.n_steps && !(st = femdem_sim_step(&sim, err))) {
        const upfem_step_info *in = &sim.model.last;
        c->jump_max = fmax(c->jump_max, in->path_jump_max);
        if (!in->path_unguarded) c->jump_max_guarded = fmax(c->jump_max_guarded, in->path_jump_max);
        c->jumps += in->path_jumps;
        c->unguarded += in->path_unguarded;
        c->converged += in->converged;
        c->steps++;
        const femdem_record *r = &sim.records[sim.step];
        c->records_off += r->path_jumps != in->path_jumps || r->path_unguarded != in->path_unguarded ||
                          r->path_jump_max != in->path_jump_max;
    }
    femdem_sim_free(&sim);
    return st;
}

/* path_jump: the 2x4 post-peak scene without the guard has a path sub-step whose platen
   moved many times its tangent's share (a jump to another branch); with the guard set below
   that, such sub-steps are cut (path_jumps > 0) and no committed one moves more, but in a
   step whose path had to go on with its jumps kept (path_unguarded). */
static int test_femdem_path_jump(void)
{
    double k = 0;
    fdt_path_counts c[2]; /* without the guard, with it at k */
    for (int pass = 0; pass < 2; pass++) {
        femdem_scene sc;
        CHECK(fdt_post_peak_scene(&sc) == 0);
        sc.path_jump = k;
        femdem_error err;
        femdem_status st = fdt_run_path(&sc, &c[pass], &err);
        if (st) NOTE("path_jump %g: %s", k, err.message);
        CHECK(st == FEMDEM_OK);
        if (pass == 0) k = fmax(1.0, 0.5 * c[0].jump_max);
    }
    NOTE("without the guard: the largest committed path sub-step moved the platen %.3g times its tangent's share, "
         "%d of %d steps converged; path_jump %.3g: %d sub-steps cut as jumps, the largest committed %.3g, "
         "%d of %d converged; %d steps went on unguarded, the largest committed in the others %.3g", c[0].jump_max,
         c[0].converged, c[0].steps, k, c[1].jumps, c[1].jump_max, c[1].converged, c[1].steps, c[1].unguarded,
         c[1].jump_max_guarded);
    CHECK(c[0].jumps == 0);
    CHECK(c[0].jump_max > 2); /* the scene has a jump to cut */
    CHECK(c[1].jumps >= 1 && c[1].jump_max_guarded <= k);
    CHECK(c[1].unguarded > 0 || c[1].jump_max <= k);
    CHECK(c[0].records_off == 0 && c[1].records_off == 0); /* steps.csv says what the steps did */
    return 0;
}

/* A path that gives up at a jump lands by displacement control; where that fails too
   the jump was the only way on (a break in the path), and the path goes on once more with
   its jumps kept (path_unguarded). On the 2x4 post-peak scene with no more Newton
   iterations after the give-up than the path's tries (8) and no residual accepted above the
   tolerance, a landing fails in at least one step; every step must still converge. */
static int test_femdem_path_break(void)
{
    femdem_scene sc;
    CHECK(fdt_post_peak_scene(&sc) == 0);
    sc.path_jump = 5.41;
    sc.max_iterations = 8;
    sc.accept_within = 1;
    femdem_error err;
    fdt_path_counts c;
    femdem_status st = fdt_run_path(&sc, &c, &err);
    if (st) NOTE("%s", err.message);
    NOTE("%d of %d steps converged, %d sub-steps cut as jumps, %d steps went on with their jumps kept", c.converged,
         c.steps, c.jumps, c.unguarded);
    CHECK(st == FEMDEM_OK && c.converged == c.steps);
    CHECK(c.unguarded >= 1 && c.jumps >= 1);
    CHECK(c.records_off == 0);
    return 0;
}

/* A bonded hexagonal lattice answers any small affine increment with the closed-form
   isotropic stiffness (rve_lattice_stress); the finite-difference tangent of the cells
   must find it, at the cost of four more DEM runs per trial. */
static int test_femdem_fd_tangent(void)
{
    rve_params p;
    rve_params_default(&p);
    p.stiffness_ratio = 0.4;
    double r = 0.25e-3;
    rve_cell proto = { 0 };
    CHECK(!rvet_lattice(&proto, &p, 8, 8, r));
    double lam, mu;
    rvet_lattice_moduli(&p, r, &lam, &mu);
    femdem_rve_options o;
    femdem_rve_options_reference(&o);
    o.tangent = FEMDEM_TANGENT_FD;
    o.fd_step = 1e-7;
    femdem_cells fc;
    CHECK(femdem_cells_init(&fc, 1, &proto, NULL, &o, NULL) == FEMDEM_OK);
    upfem_material mat = femdem_cells_material(&fc);
    double dH[4] = { -2e-6, 5e-7, 5e-7, 1e-6 }, s[4], D[16], por;
    CHECK(mat.trial(mat.user, 1, dH, 1.0, s, D, &por, NULL) == UPFEM_OK);
    const double want[16] = { lam + 2 * mu, 0, 0, lam, 0, mu, mu, 0, 0, mu, mu, 0, lam, 0, 0, lam + 2 * mu };
    double worst = 0;
    for (int k = 0; k < 16; k++) worst = fmax(worst, fabs(D[k] - want[k]) / (lam + 2 * mu));
    NOTE("FD tangent of the lattice: D00 %.6g (closed form %.6g), D03 %.6g (%.6g), D11 %.6g (%.6g); worst %.2g of D00",
         D[0], want[0], D[3], want[3], D[5], want[5], worst);
    CHECK(worst < 1e-3);
    CHECK(fc.total_dem_steps == 5 * femdem_rve_steps(&o, dH));
    femdem_cells_free(&fc);
    rve_cell_free(&proto);
    return 0;
}

/* The elastic shortcut against plain DEM on the same increments, two trials per step as
   Newton would make them. Committed cells are the same bytes after every commit (the
   shortcut only skips DEM inside Newton); while the lattice is elastic its trial answers
   are the DEM's to the lattice's linearity, with fewer DEM steps. With weak bonds the
   lattice breaks in tension and the check takes it off the shortcut. */
static int test_femdem_elastic_shortcut(void)
{
    for (int weak = 0; weak <= 1; weak++) {
        rve_params p;
        rve_params_default(&p);
        p.stiffness_ratio = 0.4;
        if (weak) p.cohesion = 1e9;
        rve_cell proto = { 0 };
        CHECK(!rvet_lattice(&proto, &p, 8, 8, 0.25e-3));
        femdem_rve_options o;
        femdem_rve_options_reference(&o);
        femdem_cells plain, fast;
        CHECK(femdem_cells_init(&plain, 2, &proto, NULL, &o, NULL) == FEMDEM_OK);
        o.elastic_shortcut = 1;
        CHECK(femdem_cells_init(&fast, 2, &proto, NULL, &o, NULL) == FEMDEM_OK);
        upfem_material a = femdem_cells_material(&plain), b = femdem_cells_material(&fast);
        /* point 0 compresses and shears, point 1 stretches */
        double step[8] = { -1e-5, 3e-6, 3e-6, 4e-6, 4e-5, 0, 0, 4e-5 };
        if (weak) for (int k = 4; k < 8; k++) step[k] *= 5;
        double worst = 0, change = 0;
        int n_steps = 12;
        for (int st = 0; st < n_steps; st++) {
            for (int it = 0; it < 2; it++) {
                double dH[8], sa[8], sb[8], Da[32], Db[32], pa[2], pb[2];
                for (int k = 0; k < 8; k++) dH[k] = (it ? 1.0 : 0.9) * step[k];
                CHECK(a.trial(a.user, 2, dH, 1.0, sa, Da, pa, NULL) == UPFEM_OK);
                CHECK(b.trial(b.user, 2, dH, 1.0, sb, Db, pb, NULL) == UPFEM_OK);
                for (int g = 0; g < 2; g++) {
                    double s0[4];
                    rve_cell_stress(plain.committed[g], s0);
                    if (weak && g == 1) continue; /* breaking: the shortcut's answer may miss, the check says so */
                    for (int k = 0; k < 4; k++) {
                        worst = fmax(worst, fabs(sa[4 * g + k] - sb[4 * g + k]));
                        change = fmax(change, fabs(sa[4 * g + k] - s0[k]));
                    }
                }
            }
            CHECK(a.commit(a.user, 2, NULL) == UPFEM_OK);
            CHECK(b.commit(b.user, 2, NULL) == UPFEM_OK);
            for (int g = 0; g < 2; g++) {
                size_t na = 0, nb = 0;
                CHECK(rve_cell_save(plain.committed[g], NULL, 0, &na, NULL) == RVE_OK);
                CHECK(rve_cell_save(fast.committed[g], NULL, 0, &nb, NULL) == RVE_OK);
                CHECK(na == nb);
                unsigned char *ia = malloc(na), *ib = malloc(nb);
                CHECK(ia && ib);
                CHECK(rve_cell_save(plain.committed[g], ia, na, &na, NULL) == RVE_OK);
                CHECK(rve_cell_save(fast.committed[g], ib, nb, &nb, NULL) == RVE_OK);
                int same = memcmp(ia, ib, na) == 0;
                free(ia);
                free(ib);
                if (!same) { printf("    committed cell %d differs after step %d\n", g, st + 1); return 1; }
            }
        }
        rve_info in;
        rve_cell_info(plain.committed[1], &in);
        NOTE("%s bonds: trial answers within %.3g Pa of DEM's (stress change %.3g Pa); DEM steps %lld -> %lld; "
             "%lld point-steps carried, %lld checks kept, %lld left; point 1 broke %d bonds",
             weak ? "weak" : "strong", worst, change, plain.total_dem_steps, fast.total_dem_steps, fast.n_shortcut,
             fast.n_checks, fast.n_left, in.n_broken);
        CHECK(worst < 1e-3 * change);
        CHECK(fast.n_shortcut > 0);
        CHECK(fast.total_dem_steps < plain.total_dem_steps);
        if (weak) {
            CHECK(in.n_broken > 0);
            CHECK(fast.n_left > 0);
        } else {
            CHECK(in.n_broken == 0);
            CHECK(fast.n_left == 0);
            CHECK(fast.n_shortcut == 2 * (n_steps - 2));
        }
        femdem_cells_free(&plain);
        femdem_cells_free(&fast);
        rve_cell_free(&proto);
    }
    return 0;
}

static const test_case femdem_tests[] = {
    { "femdem_decompose", test_femdem_decompose },
    { "femdem_dry_has_no_pressure", test_femdem_dry_has_no_pressure },
    { "femdem_elastic_solution", test_femdem_elastic_solution },
    { "femdem_undrained_pressure", test_femdem_undrained_pressure },
    { "femdem_threads_identical", test_femdem_threads_identical },
    { "femdem_prefix_run", test_femdem_prefix_run },
    { "femdem_resume", test_femdem_resume },
    { "femdem_resume_at_step0", test_femdem_resume_at_step0 },
    { "femdem_reference_rule_solver", test_femdem_reference_rule_solver },
    { "femdem_blowup_reported", test_femdem_blowup_reported },
    { "femdem_bad_input", test_femdem_bad_input },
    { "femdem_nonfinite_inputs", test_femdem_nonfinite_inputs },
    { "femdem_confinement_extremes", test_femdem_confinement_extremes },
    { "femdem_packing_fits_sigma3", test_femdem_packing_fits_sigma3 },
    { "femdem_zero_increment", test_femdem_zero_increment },
    { "femdem_refused_increment", test_femdem_refused_increment },
    { "femdem_failed_trial_steps", test_femdem_failed_trial_steps },
    { "femdem_quasi_static_answer", test_femdem_quasi_static_answer },
    { "femdem_mark_restore", test_femdem_mark_restore },
    { "femdem_loose_settling", test_femdem_loose_settling },
    { "femdem_accept_within", test_femdem_accept_within },
    { "femdem_liquefied_note", test_femdem_liquefied_note },
    { "femdem_resume_snapshots", test_femdem_resume_snapshots },
    { "femdem_post_peak_converges", test_femdem_post_peak_converges },
    { "femdem_line_search", test_femdem_line_search },
    { "femdem_path_jump", test_femdem_path_jump },
    { "femdem_path_break", test_femdem_path_break },
    { "femdem_fd_tangent", test_femdem_fd_tangent },
    { "femdem_elastic_shortcut", test_femdem_elastic_shortcut },
    { 0, 0 }
};
