/* Tests of up_fem.h against closed-form solutions, invariants and independent runs. */

/* ---- the Terzaghi column of up_fem.h's verification problems ---- */
static int column_init(upfem_poro_problem *c, int nz, double E, double nu, double k, double Kf, double n, double q,
                       int drained, upfem_solver solver)
{
    upfem_poro_case pc;
    upfem_terzaghi_default(&pc);
    pc.ny = nz;
    pc.young = E;
    pc.poisson = nu;
    pc.permeability = k;
    pc.fluid_bulk_modulus = Kf;
    pc.porosity = n;
    pc.load = q;
    pc.drained = drained;
    pc.solver = solver;
    upfem_error err;
    if (upfem_terzaghi_init(c, &pc, &err)) { printf("    %s\n", err.message); return 1; }
    return 0;
}

/* Largest |p - closed form| over the pressure nodes on the axis x = 0. */
static double column_error(const upfem_poro_problem *c, double t)
{
    double e = 0, H = c->spec.height;
    for (int i = 0; i < c->mesh.n_nodes; i++) {
        if (fabs(c->mesh.xy[2 * i]) > 1e-12 || !c->model.has_dof[3 * i + 2]) continue;
        double z = H - c->mesh.xy[2 * i + 1];
        double d = fabs(c->model.p[i] - upfem_terzaghi_pressure(z, t, H, c->cv, c->p0, 200));
        if (d > e) e = d;
    }
    return e;
}

static int test_upfem_patch(void)
{
    /* distorted 2x2 mesh: the centre corner and the mid-side nodes moved off the grid;
       straight edges keep the isoparametric map exact for a linear field */
    upfem_mesh mesh = { 0 };
    CHECK(upfem_mesh_rectangle(&mesh, 2.0, 2.0, 2, 2, NULL) == UPFEM_OK);
    int centre = -1;
    for (int i = 0; i < mesh.n_nodes; i++)
        if (fabs(mesh.xy[2 * i] - 1) < 1e-12 && fabs(mesh.xy[2 * i + 1] - 1) < 1e-12) centre = i;
    CHECK(centre >= 0);
    mesh.xy[2 * centre] = 1.23;
    mesh.xy[2 * centre + 1] = 0.81;
    /* put every mid-side node back at the middle of its (now slanted) edge */
    for (int e = 0; e < mesh.n_elems; e++)
        for (int s = 0; s < 4; s++) {
            int a = mesh.conn[8 * e + s], b = mesh.conn[8 * e + (s + 1) % 4], mnode = mesh.conn[8 * e + 4 + s];
            mesh.xy[2 * mnode] = 0.5 * (mesh.xy[2 * a] + mesh.xy[2 * b]);
            mesh.xy[2 * mnode + 1] = 0.5 * (mesh.xy[2 * a + 1] + mesh.xy[2 * b + 1]);
        }
    const double A[4] = { 1.3e-3, -0.4e-3, 0.7e-3, -2.1e-3 }; /* displacement gradient */
    const double s0[4] = { -1e6, 2e5, 2e5, -3e6 };
    upfem_elastic el = { 0 };
    upfem_model m = { 0 };
    upfem_params par;
    upfem_params_default(&par);
    par.dry = 1;
    CHECK(upfem_elastic_init(&el, 4 * mesh.n_elems, 2e9, 0.3, 0.3, s0, NULL) == UPFEM_OK);
    upfem_error err;
    CHECK(upfem_model_init(&m, &mesh, &par, upfem_elastic_material(&el), &err) == UPFEM_OK);
    /* the initial stress needs tractions on the boundary to stay in equilibrium: prescribing
       every boundary node carries them as reactions */
    for (int i = 0; i < mesh.n_nodes; i++) {
        double x = mesh.xy[2 * i], y = mesh.xy[2 * i + 1];
        if (fabs(x) < 1e-12 || fabs(x - 2) < 1e-12 || fabs(y) < 1e-12 || fabs(y - 2) < 1e-12) {
            CHECK(upfem_model_fix(&m, i, 0, A[0] * x + A[1] * y, NULL) == UPFEM_OK);
            CHECK(upfem_model_fix(&m, i, 1, A[2] * x + A[3] * y, NULL) == UPFEM_OK);
        }
    }
    CHECK(upfem_model_step(&m, 1.0, &err) == UPFEM_OK);
    double worst_u = 0, worst_h = 0, worst_s = 0;
    for (int i = 0; i < mesh.n_nodes; i++) {
        double x = mesh.xy[2 * i], y = mesh.xy[2 * i + 1];
        worst_u = fmax(worst_u, fabs(m.u[2 * i] - (A[0] * x + A[1] * y)));
        worst_u = fmax(worst_u, fabs(m.u[2 * i + 1] - (A[2] * x + A[3] * y)));
    }
    double lam = 2e9 * 0.3 / (1.3 * 0.4), mu = 2e9 / 2.6;
    double e12 = 0.5 * (A[1] + A[2]), tr = A[0] + A[3];
    double s_want[4] = { s0[0] + lam * tr + 2 * mu * A[0], s0[1] + 2 * mu * e12, s0[2] + 2 * mu * e12,
                         s0[3] + lam * tr + 2 * mu * A[3] };
    for (int g = 0; g < m.n_points; g++)
        for (int k = 0; k < 4; k++) {
            worst_h = fmax(worst_h, fabs(m.grad_u[4 * g + k] - A[k]));
            worst_s = fmax(worst_s, fabs(m.stress[4 * g + k] - s_want[k]));
        }
    NOTE("patch: max |u - exact| = %.3g m, max |H - A| = %.3g, max |s - exact| = %.3g Pa, iterations %d",
         worst_u, worst_h, worst_s, m.last.iterations);
    CHECK(worst_u <= 1e-15);
    CHECK(worst_h <= 1e-14);
    CHECK(worst_s <= 1e-8 * 3e6);
    upfem_model_free(&m);
    upfem_elastic_free(&el);
    upfem_mesh_free(&mesh);
    return 0;
}

static int test_upfem_terzaghi(void)
{
    upfem_poro_problem c;
    const double q = 1e5;
    CHECK(column_init(&c, 40, 1e7, 0.25, 1e-10, 2.2e9, 0.3, q, 1, UPFEM_SOLVER_BANDED) == 0);
    upfem_error err;
    /* the sudden load: an instantaneous (dt = 0, undrained) step */
    CHECK(upfem_model_step(&c.model, 0.0, &err) == UPFEM_OK);
    double dt = 2e-4 * c.spec.height * c.spec.height / c.cv, worst = 0, worst_T = 0;
    int n_steps = (int)lround(1.0 / 2e-4);
    for (int s = 1; s <= n_steps; s++) {
        if (upfem_model_step(&c.model, dt, &err)) { printf("    %s\n", err.message); return 1; }
        double T = c.cv * c.model.time / (c.spec.height * c.spec.height);
        if (T >= 0.05 - 1e-9) {
            double e = column_error(&c, c.model.time) / c.p0;
            if (e > worst) { worst = e; worst_T = T; }
        }
    }
    NOTE("Terzaghi: p0 = %.6g Pa, cv = %.4g m^2/s, 40 elements, dT = 2e-4: max |p - exact|/p0 = %.4f %% (at T = %.3f) "
         "over 0.05 <= T <= 1, bandwidth %d", c.p0, c.cv, 100 * worst, worst_T, c.model.bandwidth);
    CHECK(worst < 0.02);
    upfem_poro_problem_free(&c);
    return 0;
}

/* Backward Euler is first order: errors against a run with a 16x finer step halve with dt. */
static int test_upfem_terzaghi_time_order(void)
{
    double p_at[4][128];
    int n_nodes = 0;
    const double dts[4] = { 0.04, 0.02, 0.01, 0.0025 };
    for (int r = 0; r < 4; r++) {
        upfem_poro_problem c;
        CHECK(column_init(&c, 20, 1e7, 0.25, 1e-10, 2.2e9, 0.3, 1e5, 1, UPFEM_SOLVER_BANDED) == 0);
        CHECK(upfem_model_step(&c.model, 0.0, NULL) == UPFEM_OK);
        double T_end = 0.2, dt = dts[r] * c.spec.height * c.spec.height / c.cv;
        int n = (int)lround(T_end / dts[r]);
        for (int s = 0; s < n; s++) CHECK(upfem_model_step(&c.model, dt, NULL) == UPFEM_OK);
        n_nodes = 0;
        for (int i = 0; i < c.mesh.n_nodes && n_nodes < 128; i++)
            if (c.model.has_dof[3 * i + 2]) p_at[r][n_nodes++] = c.model.p[i];
        if (r == 2) NOTE("Terzaghi at T = 0.2, dT = 0.01: max error against closed form %.4f %% of p0",
                         100 * column_error(&c, c.model.time) / c.p0);
        upfem_poro_problem_free(&c);
    }
    double e[3];
    for (int r = 0; r < 3; r++) {
        e[r] = 0;
        for (int i = 0; i < n_nodes; i++) e[r] = fmax(e[r], fabs(p_at[r][i] - p_at[3][i]));
    }
    /* first order: e_r = C (dt_r - dt_ref), so the ratios are (0.04-0.0025)/(0.02-0.0025)
       and (0.02-0.0025)/(0.01-0.0025); second order would give about 4 and 5 */
    double r1 = e[0] / e[1], r2 = e[1] / e[2];
    double w1 = (dts[0] - dts[3]) / (dts[1] - dts[3]), w2 = (dts[1] - dts[3]) / (dts[2] - dts[3]);
    NOTE("time-step errors vs the dT = 0.0025 run: %.4g %.4g %.4g Pa, ratios %.3f %.3f (first order predicts %.3f %.3f)",
         e[0], e[1], e[2], r1, r2, w1, w2);
    CHECK_REL(r1, w1, 0.1);
    CHECK_REL(r2, w2, 0.1);
    return 0;
}

static int test_upfem_undrained_exact(void)
{
    /* impervious column, sudden load: uniform p = q / (1 + S M) whatever the time step,
       also when dt kappa / h^2 dwarfs the storage term (dt = 1e6 s) */
    const double dts[3] = { 0.0, 10.0, 1e6 };
    for (int r = 0; r < 3; r++) {
        upfem_poro_problem c;
        CHECK(column_init(&c, 6, 3e9, 0.2, 1e-12, 2.2e9, 0.3, 7e6, 0, UPFEM_SOLVER_BANDED) == 0);
        upfem_error err;
        if (upfem_model_step(&c.model, dts[r], &err)) { printf("    %s\n", err.message); return 1; }
        double worst = 0;
        for (int i = 0; i < c.mesh.n_nodes; i++)
            if (c.model.has_dof[3 * i + 2]) worst = fmax(worst, fabs(c.model.p[i] - c.p0) / c.p0);
        NOTE("undrained, dt = %g s: p0 = %.8g Pa, max rel error %.3g", dts[r], c.p0, worst);
        CHECK(worst < 1e-8);
        upfem_poro_problem_free(&c);
    }
    return 0;
}

static int test_upfem_tiny_dt_no_spurious_mode(void)
{
    upfem_poro_problem c;
    CHECK(column_init(&c, 20, 1e7, 0.25, 1e-10, 2.2e9, 0.3, 1e5, 1, UPFEM_SOLVER_BANDED) == 0);
    upfem_error err;
    CHECK(upfem_model_step(&c.model, 1e-6, &err) == UPFEM_OK);
    /* The diffusion length sqrt(cv dt) ~ 1 mm is far below the 50 mm elements: the
       continuous pressure cannot follow the jump at the drained face and overshoots in the
       first element; that boundary layer must decay geometrically into the specimen, with
       no checkerboard across the width, and leave the interior at the undrained value. */
    double dev[21] = { 0 }, across = 0;
    for (int i = 0; i < c.mesh.n_nodes; i++) {
        if (!c.model.has_dof[3 * i + 2]) continue;
        int row = (int)lround((c.spec.height - c.mesh.xy[2 * i + 1]) / 0.05);
        double d = (c.model.p[i] - c.p0) / c.p0;
        if (row > 0) dev[row] = d;
        for (int j = 0; j < c.mesh.n_nodes; j++)
            if (c.model.has_dof[3 * j + 2] && fabs(c.mesh.xy[2 * j + 1] - c.mesh.xy[2 * i + 1]) < 1e-12)
                across = fmax(across, fabs(c.model.p[j] - c.model.p[i]) / c.p0);
    }
    double worst_ratio = 0, interior = 0;
    for (int r = 2; r <= 10; r++) worst_ratio = fmax(worst_ratio, fabs(dev[r] / dev[r - 1]));
    for (int r = 10; r <= 20; r++) interior = fmax(interior, fabs(dev[r]));
    NOTE("dt = 1e-6 s: (p - p_u)/p0 at depths 1..4 elements %.3g %.3g %.3g %.3g; worst decay ratio per element "
         "%.3f; interior (depth >= H/2) %.2g; across the width %.2g", dev[1], dev[2], dev[3], dev[4], worst_ratio,
         interior, across);
    CHECK(worst_ratio < 0.5);
    CHECK(interior < 1e-5);
    CHECK(across < 1e-12);
    upfem_poro_problem_free(&c);
    return 0;
}

/* ---- Mandel's problem, quarter model, from up_fem.h's verification problems ---- */
static int mandel_init(upfem_poro_problem *md, int nx, int ny, upfem_solver solver)
{
    upfem_poro_case pc;
    upfem_mandel_default(&pc);
    pc.nx = nx;
    pc.ny = ny;
    pc.solver = solver;
    upfem_error err;
    if (upfem_mandel_init(md, &pc, &err)) { printf("    %s\n", err.message); return 1; }
    return 0;
}

static int test_upfem_mandel(void)
{
    upfem_poro_problem md;
    CHECK(mandel_init(&md, 10, 4, UPFEM_SOLVER_BANDED) == 0);
    double G = 1e8 / 2.4;
    double c2 = 2 * 1e-9 * md.skempton_b * md.skempton_b * G * (1 - md.spec.poisson) * (1 + md.nu_undrained) * (1 + md.nu_undrained) /
                (9 * (1 - md.nu_undrained) * (md.nu_undrained - md.spec.poisson));
    NOTE("Mandel: B = %.5f, nu_u = %.5f, c = %.6g m^2/s (other form %.6g), p0 = %.6g Pa", md.skempton_b, md.nu_undrained, md.cv, c2, md.p0);
    CHECK_REL(c2, md.cv, 1e-12);
    CHECK_REL(upfem_mandel_pressure(0, 1e-12, md.spec.width, md.spec.load, md.spec.poisson, md.nu_undrained, md.skempton_b, md.cv, 400), md.p0, 2e-3);
    upfem_error err;
    CHECK(upfem_model_step(&md.model, 0.0, &err) == UPFEM_OK);
    double worst = 0, peak_num = 0, peak_exact = 0;
    double T_end = 1.0, dT = 0.002;
    for (double T = dT; T <= T_end + 1e-12; T += dT) {
        if (upfem_model_step(&md.model, dT * md.spec.width * md.spec.width / md.cv, &err)) { printf("    %s\n", err.message); return 1; }
        double pn = md.model.p[md.centre_node];
        double pe = upfem_mandel_pressure(0, md.model.time, md.spec.width, md.spec.load, md.spec.poisson, md.nu_undrained, md.skempton_b, md.cv, 200);
        if (T >= 0.01) worst = fmax(worst, fabs(pn - pe) / md.p0);
        peak_num = fmax(peak_num, pn);
        peak_exact = fmax(peak_exact, pe);
    }
    NOTE("Mandel centre pressure: max |p - exact|/p0 = %.3f %% for 0.01 <= c t/a^2 <= 1; peak/p0 numeric %.4f, "
         "exact %.4f (Mandel-Cryer rise)", 100 * worst, peak_num / md.p0, peak_exact / md.p0);
    CHECK(worst < 0.03);
    CHECK(peak_num > 1.02 * md.p0);
    CHECK(peak_exact > 1.02 * md.p0);
    /* the platen carries the applied force */
    CHECK_REL(upfem_model_tie_value(&md.model, md.tie) < 0 ? 1.0 : 0.0, 1.0, 0);
    upfem_poro_problem_free(&md);
    return 0;
}

static int test_upfem_dense_vs_banded(void)
{
    upfem_poro_problem a, b;
    CHECK(mandel_init(&a, 4, 3, UPFEM_SOLVER_BANDED) == 0);
    CHECK(mandel_init(&b, 4, 3, UPFEM_SOLVER_DENSE) == 0);
    double worst_u = 0, worst_p = 0, umax = 0, pmax = 0;
    for (int s = 0; s < 5; s++) {
        double dt = s == 0 ? 0.0 : 0.05 * a.spec.width * a.spec.width / a.cv;
        CHECK(upfem_model_step(&a.model, dt, NULL) == UPFEM_OK);
        CHECK(upfem_model_step(&b.model, dt, NULL) == UPFEM_OK);
    }
    for (int i = 0; i < a.mesh.n_nodes; i++) {
        for (int k = 0; k < 2; k++) {
            worst_u = fmax(worst_u, fabs(a.model.u[2 * i + k] - b.model.u[2 * i + k]));
            umax = fmax(umax, fabs(a.model.u[2 * i + k]));
        }
        worst_p = fmax(worst_p, fabs(a.model.p[i] - b.model.p[i]));
        pmax = fmax(pmax, fabs(a.model.p[i]));
    }
    NOTE("dense vs banded: max rel difference u %.3g, p %.3g; bandwidth %d of %d equations", worst_u / umax,
         worst_p / pmax, a.model.bandwidth, a.model.n_eq);
    CHECK(worst_u <= 1e-10 * umax);
    CHECK(worst_p <= 1e-10 * pmax);
    upfem_poro_problem_free(&a);
    upfem_poro_problem_free(&b);
    return 0;
}

static int test_upfem_rigid_platen_stress(void)
{
    /* dry elastic specimen under confining pressure s3 on the sides and a platen force:
       uniform stress sigma_xx = -s3, sigma_yy = -F/width */
    upfem_mesh mesh = { 0 };
    CHECK(upfem_mesh_rectangle(&mesh, 0.05, 0.1, 3, 5, NULL) == UPFEM_OK);
    upfem_params par;
    upfem_params_default(&par);
    par.dry = 1;
    par.thickness = 0.5;
    upfem_elastic el = { 0 };
    upfem_model m = { 0 };
    CHECK(upfem_elastic_init(&el, 4 * mesh.n_elems, 1e10, 0.25, 0.3, NULL, NULL) == UPFEM_OK);
    CHECK(upfem_model_init(&m, &mesh, &par, upfem_elastic_material(&el), NULL) == UPFEM_OK);
    int nodes[64], edges[64], n;
    n = upfem_mesh_nodes_where(&mesh, 1, 0.0, 1e-12, nodes, 64);
    CHECK(upfem_model_fix_nodes(&m, n, nodes, 1, 0.0, NULL) == UPFEM_OK);
    CHECK(upfem_model_fix(&m, nodes[0], 0, 0.0, NULL) == UPFEM_OK);
    n = upfem_mesh_nodes_where(&mesh, 1, 0.1, 1e-12, nodes, 64);
    int tie;
    CHECK(upfem_model_add_tie(&m, n, nodes, 1, &tie, NULL) == UPFEM_OK);
    const double s3 = 3e7, s1 = 7e7;
    CHECK(upfem_model_set_tie_force(&m, tie, -s1 * 0.05 * par.thickness, NULL) == UPFEM_OK);
    n = upfem_mesh_edges_where(&mesh, 0, 0.0, 1e-12, edges, 64);
    CHECK(upfem_model_add_pressure(&m, n, edges, s3, NULL, NULL) == UPFEM_OK);
    n = upfem_mesh_edges_where(&mesh, 0, 0.05, 1e-12, edges, 64);
    CHECK(upfem_model_add_pressure(&m, n, edges, s3, NULL, NULL) == UPFEM_OK);
    upfem_error err;
    CHECK(upfem_model_step(&m, 1.0, &err) == UPFEM_OK);
    double worst = 0;
    for (int g = 0; g < m.n_points; g++) {
        worst = fmax(worst, fabs(m.stress[4 * g] + s3));
        worst = fmax(worst, fabs(m.stress[4 * g + 3] + s1));
        worst = fmax(worst, fabs(m.stress[4 * g + 1]));
    }
    NOTE("rigid platen: max |sigma - exact| = %.3g Pa of %.3g; platen u_y = %.6g m (exact %.6g)", worst, s1,
         upfem_model_tie_value(&m, tie), -0.1 * (s1 * (1 - 0.0625) - s3 * 0.25 * 1.25) / 1e10);
    CHECK(worst < 1e-6 * s1);
    /* plane strain: eps_yy = ((1-nu^2) s_yy - nu (1+nu) s_xx)/E */
    double eyy = ((1 - 0.0625) * -s1 - 0.25 * 1.25 * -s3) / 1e10;
    CHECK_REL(upfem_model_tie_value(&m, tie), 0.1 * eyy, 1e-9);
    upfem_model_free(&m);
    upfem_elastic_free(&el);
    upfem_mesh_free(&mesh);
    return 0;
}

/* A prestressed specimen in equilibrium with its side pressure and platen force. With the
   loads taken as in place, the committed state's reactions are those of a balanced body
   (the platen carries the prestress, the free sides nothing); without, the loads count as
   not yet applied and the side nodes carry the lateral prestress s3 H t. Either way
   the step then ends under the full loads and moves nothing. */
static int test_upfem_loads_in_place(void)
{
    const double s3 = 3e7, s1 = 7e7, W = 0.05, H = 0.1;
    for (int in_place = 0; in_place <= 1; in_place++) {
        upfem_mesh mesh = { 0 };
        CHECK(upfem_mesh_rectangle(&mesh, W, H, 3, 5, NULL) == UPFEM_OK);
        upfem_params par;
        upfem_params_default(&par);
        par.dry = true;
        par.thickness = 0.5;
        upfem_elastic el = { 0 };
        upfem_model m = { 0 };
        const double s0[4] = { -s3, 0, 0, -s1 };
        CHECK(upfem_elastic_init(&el, 4 * mesh.n_elems, 1e10, 0.25, 0.3, s0, NULL) == UPFEM_OK);
        CHECK(upfem_model_init(&m, &mesh, &par, upfem_elastic_material(&el), NULL) == UPFEM_OK);
        int nodes[64], edges[64], n, tie;
        n = upfem_mesh_nodes_where(&mesh, 1, 0.0, 1e-12, nodes, 64);
        CHECK(upfem_model_fix_nodes(&m, n, nodes, 1, 0.0, NULL) == UPFEM_OK);
        CHECK(upfem_model_fix(&m, nodes[0], 0, 0.0, NULL) == UPFEM_OK);
        n = upfem_mesh_nodes_where(&mesh, 1, H, 1e-12, nodes, 64);
        CHECK(upfem_model_add_tie(&m, n, nodes, 1, &tie, NULL) == UPFEM_OK);
        CHECK(upfem_model_set_tie_displacement(&m, tie, 0.0, NULL) == UPFEM_OK);
        for (int side = 0; side < 2; side++) {
            n = upfem_mesh_edges_where(&mesh, 0, side ? W : 0.0, 1e-12, edges, 64);
            CHECK(upfem_model_add_pressure(&m, n, edges, s3, NULL, NULL) == UPFEM_OK);
        }
        if (in_place) CHECK(upfem_model_set_loads_in_place(&m, NULL) == UPFEM_OK);
        upfem_model_update_reactions(&m);
        /* the left side's lateral reactions, corner nodes on the platens excluded */
        double side = 0;
        n = upfem_mesh_nodes_where(&mesh, 0, 0.0, 1e-12, nodes, 64);
        for (int i = 0; i < n; i++) {
            double y = mesh.xy[2 * nodes[i] + 1];
            if (y > 1e-12 && y < H - 1e-12) side += upfem_model_reaction(&m, nodes[i], 0);
        }
        /* a uniform stress's nodal forces are the edge's consistent ones: the two corner
           nodes left out carry 1/6 of an element's edge each (5 elements high) */
        double platen = upfem_model_tie_reaction(&m, tie), want_side = in_place ? 0.0 : s3 * H * par.thickness * (1 - 2.0 / 30);
        upfem_error err;
        CHECK(upfem_model_step(&m, 1.0, &err) == UPFEM_OK);
        double umax = 0;
        for (int k = 0; k < 2 * mesh.n_nodes; k++) umax = fmax(umax, fabs(m.u[k]));
        NOTE("loads %s: left side reaction %.9g N (want about %.9g), platen reaction %.9g N (prestress %.9g), then "
             "max |u| %.3g m", in_place ? "in place" : "not yet applied", side, want_side, platen, -s1 * W * par.thickness,
             umax);
        CHECK_REL(platen, -s1 * W * par.thickness, 1e-9);
        if (in_place) CHECK(fabs(side) < 1e-9 * s3 * H * par.thickness);
        else CHECK_REL(side, want_side, 1e-9);
        CHECK(umax < 1e-15);
        upfem_model_free(&m);
        upfem_elastic_free(&el);
        upfem_mesh_free(&mesh);
    }
    upfem_error err;
    CHECK(upfem_model_set_loads_in_place(NULL, &err) == UPFEM_ERR_BAD_ARG);
    return 0;
}

static int test_upfem_gravity_hydrostatic(void)
{
    /* drained top, gravity: after a long step the pore pressure is hydrostatic, the flux
       vanishes and the bottom reaction carries the whole weight */
    upfem_poro_problem c;
    CHECK(column_init(&c, 8, 1e8, 0.25, 1e-10, 2.2e9, 0.3, 0.0, 1, UPFEM_SOLVER_BANDED) == 0);
    upfem_poro_problem_free(&c);
    memset(&c, 0, sizeof c);
    upfem_mesh mesh = { 0 };
    CHECK(upfem_mesh_rectangle(&mesh, 0.1, 1.0, 1, 8, NULL) == UPFEM_OK);
    upfem_params par;
    upfem_params_default(&par);
    par.gravity[1] = -9.81;
    par.permeability = 1e-10;
    par.fluid_viscosity = 1e-3;
    upfem_elastic el = { 0 };
    upfem_model m = { 0 };
    CHECK(upfem_elastic_init(&el, 32, 1e8, 0.25, 0.3, NULL, NULL) == UPFEM_OK);
    CHECK(upfem_model_init(&m, &mesh, &par, upfem_elastic_material(&el), NULL) == UPFEM_OK);
    for (int i = 0; i < mesh.n_nodes; i++) {
        double x = mesh.xy[2 * i], y = mesh.xy[2 * i + 1];
        if (fabs(x) < 1e-12 || fabs(x - 0.1) < 1e-12) upfem_model_fix(&m, i, 0, 0.0, NULL);
        if (fabs(y) < 1e-12) upfem_model_fix(&m, i, 1, 0.0, NULL);
        if (fabs(y - 1.0) < 1e-12 && m.has_dof[3 * i + 2]) upfem_model_fix(&m, i, 2, 0.0, NULL);
    }
    upfem_error err;
    for (int s = 0; s < 3; s++)
        if (upfem_model_step(&m, 1e3, &err)) { printf("    %s\n", err.message); return 1; }
    double worst = 0, vmax = 0, reaction = 0;
    for (int i = 0; i < mesh.n_nodes; i++) {
        if (m.has_dof[3 * i + 2]) worst = fmax(worst, fabs(m.p[i] - 1000 * 9.81 * (1.0 - mesh.xy[2 * i + 1])));
        if (fabs(mesh.xy[2 * i + 1]) < 1e-12) reaction += upfem_model_reaction(&m, i, 1);
    }
    for (int g = 0; g < m.n_points; g++) {
        double v[2];
        upfem_model_point_flux(&m, g, v);
        vmax = fmax(vmax, hypot(v[0], v[1]));
    }
    double weight = (0.7 * 2650 + 0.3 * 1000) * 9.81 * 0.1 * 1.0;
    NOTE("hydrostatic: max |p - rho_f g d| = %.3g Pa of %.4g, max |v| = %.3g m/s, bottom reaction %.8g N "
         "(weight %.8g N)", worst, 9810.0, vmax, reaction, weight);
    CHECK(worst < 1e-6 * 9810);
    CHECK(vmax < 1e-14);
    CHECK_REL(reaction, weight, 1e-9);
    upfem_model_free(&m);
    upfem_elastic_free(&el);
    upfem_mesh_free(&mesh);
    return 0;
}

/* A material that refuses increments above a limit, to exercise step cutting and
   backtracking; with tangent_scale > 0 it hands over its stiffness times that. */
typedef struct picky {
    upfem_elastic el;
    double limit;
    int calls;
    double tangent_scale;
    int refused;
    double refuse_wait; /* s spent in each refused trial (the step's time_material counts it) */
} picky;

static upfem_status picky_trial(void *user, int n, const double *grad_du, double dt, double *stress, double *tangent,
                                double *porosity, upfem_error *err)
{
    picky *pk = (picky *)user;
    pk->calls++;
    for (int g = 0; g < n; g++)
        for (int k = 0; k < 4; k++)
            if (fabs(grad_du[4 * g + k]) > pk->limit) {
                pk->refused++;
                /* the solver's own clock, which time_material is read off */
                for (double t0 = upfem__now(); upfem__now() - t0 < pk->refuse_wait;)
                    continue;
                if (err) { err->code = UPFEM_ERR_MATERIAL; snprintf(err->message, sizeof err->message, "point %d: increment too large", g); }
                return UPFEM_ERR_MATERIAL;
            }
    upfem_status st = upfem_elastic_material(&pk->el).trial(&pk->el, n, grad_du, dt, stress, tangent, porosity, err);
    for (int k = 0; k < 16 * n && !st && pk->tangent_scale > 0; k++) tangent[k] *= pk->tangent_scale;
    return st;
}

static upfem_status picky_commit(void *user, int n, upfem_error *err)
{
    picky *pk = (picky *)user;
    return upfem_elastic_material(&pk->el).commit(&pk->el, n, err);
}

/* The bottom y = 0 held (one node also sideways); the top nodes (y = height) into top,
   their count returned (-1 when the fixes fail). */
static int hold_bottom_find_top(upfem_model *m, const upfem_mesh *mesh, double height, int *top, int cap)
{
    int n = upfem_mesh_nodes_where(mesh, 1, 0.0, 1e-12, top, cap);
    if (upfem_model_fix_nodes(m, n, top, 1, 0.0, NULL) || upfem_model_fix(m, top[0], 0, 0.0, NULL)) return -1;
    return upfem_mesh_nodes_where(mesh, 1, height, 1e-12, top, cap);
}

/* A dry 1 m x 1 m column of nx x ny elements on rollers, its top nodes tied (tie) in y. */
static int column_with_top_tie(upfem_model *m, upfem_mesh *mesh, int nx, int ny, const upfem_params *par,
                               upfem_material mat, int *tie)
{
    CHECK(upfem_mesh_rectangle(mesh, 1.0, 1.0, nx, ny, NULL) == UPFEM_OK);
    CHECK(upfem_model_init(m, mesh, par, mat, NULL) == UPFEM_OK);
    int nodes[16];
    int n = hold_bottom_find_top(m, mesh, 1.0, nodes, 16);
    CHECK(n > 0);
    CHECK(upfem_model_add_tie(m, n, nodes, 1, tie, NULL) == UPFEM_OK);
    return 0;
}

static int test_upfem_step_cutting(void)
{
    upfem_mesh mesh = { 0 };
    CHECK(upfem_mesh_rectangle(&mesh, 1.0, 1.0, 2, 2, NULL) == UPFEM_OK);
    upfem_params par;
    upfem_params_default(&par);
    par.dry = 1;
    par.max_cuts = 4;
    picky pk = { { 0 }, 1.1e-3, 0, 0, 0, 0 };
    CHECK(upfem_elastic_init(&pk.el, 16, 1e9, 0.2, 0.3, NULL, NULL) == UPFEM_OK);
    upfem_material mat = { .trial = picky_trial, .commit = picky_commit, .user = &pk };
    upfem_model m = { 0 };
    CHECK(upfem_model_init(&m, &mesh, &par, mat, NULL) == UPFEM_OK);
    int nodes[32];
    int n = hold_bottom_find_top(&m, &mesh, 1.0, nodes, 32);
    CHECK(n > 0);
    CHECK(upfem_model_fix_nodes(&m, n, nodes, 1, -4e-3, NULL) == UPFEM_OK); /* strain 4e-3: needs 4 sub-steps */
    upfem_error err;
    CHECK(upfem_model_step(&m, 1.0, &err) == UPFEM_OK);
    NOTE("cutting: %d cuts, %d sub-steps, top u_y = %.6g", m.last.cuts, m.last.substeps, m.u[2 * nodes[0] + 1]);
    CHECK(m.last.cuts == 2 && m.last.substeps == 4);
    CHECK_NEAR(m.u[2 * nodes[0] + 1], -4e-3, 1e-15);
    /* an increment that cannot pass within 4 cuts (needs 1/32): an error naming the step,
       with the model left at its last converged sub-step */
    CHECK(upfem_model_fix_nodes(&m, n, nodes, 1, -4e-3 - 40e-3, NULL) == UPFEM_OK);
    upfem_status st = upfem_model_step(&m, 1.0, &err);
    NOTE("refused: %s: %s", upfem_status_name(st), err.message);
    CHECK(st == UPFEM_ERR_MATERIAL);
    CHECK(strstr(err.message, "step 2") != NULL);
    CHECK(m.last.converged == 0);
    CHECK(m.step_count == 1);
    /* what was committed is a consistent state: the top at a whole number of sub-steps */
    double reached = -m.u[2 * nodes[0] + 1] - 4e-3;
    CHECK(reached >= 0 && fabs(reached / 40e-3 * 16 - lround(reached / 40e-3 * 16)) < 1e-9);
    upfem_model_free(&m);
    upfem_elastic_free(&pk.el);
    upfem_mesh_free(&mesh);
    return 0;
}

/* A column whose middle row softens: isotropic damage sigma = (1 - w) D eps driven by the
   largest axial shortening kappa, with a compressive strength s(kappa) = E kappa up to
   kappa0, then f - Hs (kappa - kappa0) down to s_res, then s_res + Hr (kappa - kappa1).
   Poisson 0, so every row carries the same uniaxial stress s and the top moves by
   d = (L - h) s / E + h kappa: with Hs > h E / (L - h) the path snaps back. */
typedef struct softening {
    double E, kappa0, Hs, s_res, Hr;
    int n, weak_lo, weak_hi;         /* points [weak_lo, weak_hi) soften */
    double *eps, *eps_trial, *kappa, *kappa_trial;
    int secant;                      /* 1: hand over the secant (1 - w) D, blind to softening */
    double jitter_above;             /* > 0: a weak point whose strain moved by more than this
                                        since the commit answers 5 % off, alternately up and
                                        down (a cell whose bonds break differently per trial) */
    int calls;
    double jump_at, jump_ds;         /* > 0: the strength steps up by jump_ds at kappa >= jump_at
                                        (a break: the path jumps at a constant control strain) */
    double last_dt;                  /* the time of the last trial */
    struct sub_times *times;         /* NULL, or where each commit's time is written */
    struct softening_mark *mark;     /* NULL, or the material's mark and restore (below) */
} softening;

/* The softening column's mark and restore (material.mark, restore): the trial state kept and
   put back, and how often each was asked for. */
typedef struct softening_mark {
    double eps[80], kappa[20];
    int marks, restores;
} softening_mark;

/* The time of each committed sub-step (the time of the trial it committed) and its load step. */
typedef struct sub_times {
    int n, step, of_step[512];
    double dt[512];
} sub_times;

/* The strain after the increment grad_du H of a point whose committed strain is eps (4,
   the shear stored twice). */
static void strain_after(const double eps[4], const double H[4], double e[4])
{
    e[0] = eps[0] + H[0];
    e[1] = e[2] = eps[1] + 0.5 * (H[1] + H[2]);
    e[3] = eps[3] + H[3];
}

static double softening_strength(const softening *sm, double k, double *slope)
{
    double f = sm->E * sm->kappa0, k1 = sm->kappa0 + (f - sm->s_res) / sm->Hs;
    if (k <= sm->kappa0) { *slope = sm->E; return sm->E * k; }
    if (k <= k1) { *slope = -sm->Hs; return f - sm->Hs * (k - sm->kappa0); }
    *slope = sm->Hr;
    return sm->s_res + sm->Hr * (k - k1) + (sm->jump_at > 0 && k >= sm->jump_at ? sm->jump_ds : 0);
}

static upfem_status softening_trial(void *user, int n, const double *grad_du, double dt, double *stress,
                                    double *tangent, double *porosity, upfem_error *err)
{
    softening *sm = (softening *)user;
    (void)err;
    sm->last_dt = dt;
    for (int g = 0; g < n; g++) {
        double *e = sm->eps_trial + 4 * g;
        strain_after(sm->eps + 4 * g, grad_du + 4 * g, e);
        /* plane strain, nu = 0: sigma = E eps, D_ijkl = E/2 (d_ik d_jl + d_il d_jk) */
        double De[4] = { sm->E * e[0], sm->E * e[1], sm->E * e[2], sm->E * e[3] };
        double *D = tangent + 16 * g;
        memset(D, 0, 16 * sizeof(double));
        D[0] = D[15] = sm->E;
        D[5] = D[6] = D[9] = D[10] = 0.5 * sm->E;
        double w = 0, dw = 0; /* damage and d w / d kappa while loading */
        if (g >= sm->weak_lo && g < sm->weak_hi) {
            double k = -e[3] > sm->kappa[g] ? -e[3] : sm->kappa[g];
            sm->kappa_trial[g] = k;
            if (k > sm->kappa0) {
                double slope, s = softening_strength(sm, k, &slope);
                w = 1 - s / (sm->E * k);
                if (-e[3] >= sm->kappa[g] && !sm->secant) dw = (s - slope * k) / (sm->E * k * k);
            }
        }
        double jitter = 1;
        if (sm->jitter_above > 0 && g >= sm->weak_lo && g < sm->weak_hi &&
            fabs(e[3] - sm->eps[4 * g + 3]) > sm->jitter_above)
            jitter = sm->calls % 2 ? 1.05 : 0.95;
        for (int a = 0; a < 4; a++) stress[4 * g + a] = jitter * (1 - w) * De[a];
        for (int a = 0; a < 16; a++) D[a] *= 1 - w;
        /* d sigma_a / d H_22 gains -d w / d H_22 De_a = dw De_a (kappa = -eps_22) */
        for (int a = 0; a < 4; a++) D[4 * a + 3] += dw * De[a];
        porosity[g] = 0.3;
    }
    sm->calls++;
    return UPFEM_OK;
}

static upfem_status softening_commit(void *user, int n, upfem_error *err)
{
    softening *sm = (softening *)user;
    (void)err;
    memcpy(sm->eps, sm->eps_trial, sizeof(double) * 4 * (size_t)n);
    for (int g = sm->weak_lo; g < sm->weak_hi; g++) sm->kappa[g] = sm->kappa_trial[g];
    sub_times *t = sm->times;
    if (t && t->n < 512) {
        t->of_step[t->n] = t->step;
        t->dt[t->n++] = sm->last_dt;
    }
    return UPFEM_OK;
}

static upfem_status softening_mark_trial(void *user, upfem_error *err)
{
    softening *sm = (softening *)user;
    (void)err;
    memcpy(sm->mark->eps, sm->eps_trial, sizeof(double) * 4 * (size_t)sm->n);
    memcpy(sm->mark->kappa, sm->kappa_trial, sizeof(double) * (size_t)sm->n);
    sm->mark->marks++;
    return UPFEM_OK;
}

static void softening_restore(void *user)
{
    softening *sm = (softening *)user;
    memcpy(sm->eps_trial, sm->mark->eps, sizeof(double) * 4 * (size_t)sm->n);
    memcpy(sm->kappa_trial, sm->mark->kappa, sizeof(double) * (size_t)sm->n);
    sm->mark->restores++;
}

/* What a run of the softening column varies. */
typedef struct softening_case {
    int path_after;
    upfem_relaxation relax;
    int secant, path_stall, path_hopeless;
    double jitter_above;
    double jump_at, jump_ds; /* softening.jump_at, jump_ds (0: none) */
    const upfem_params *arc_rule; /* NULL: the defaults' path arc rule, else its path_easy .. path_shrink */
    upfem_log_fn log;        /* the model's log (NULL: none) */
    void *log_user;
    sub_times *times;        /* NULL, or where the committed sub-steps' times go */
    softening_mark *mark;    /* NULL: the material has no mark and restore */
} softening_case;

/* The softening column of 5 rows, loaded by its top tie in steps of 1e-4 m to 1.5e-3 m.
   path_after 0: the step past the peak must fail; otherwise the committed states. */
static int softening_run(const softening_case *sc, int *failed_at, double d_out[16], double s_out[16], double k_out[16],
                         upfem_step_info infos[16])
{
    enum { ROWS = 5, NP = 4 * ROWS };
    double eps[4 * NP], eps_t[4 * NP], kap[NP], kap_t[NP];
    memset(eps, 0, sizeof eps);
    memset(kap, 0, sizeof kap);
    softening sm = { 1e9, 0.95e-3, 1e9, 3e5, 2e7, NP, 8, 12, eps, eps_t, kap, kap_t,
                     sc->secant, sc->jitter_above, 0, sc->jump_at, sc->jump_ds, 0, sc->times, sc->mark };
    upfem_mesh mesh = { 0 };
    upfem_params par;
    upfem_params_default(&par);
    par.dry = 1;
    par.tol_force = 1e-10;
    par.max_iterations = 30;
    par.max_cuts = 4;
    par.path_after = sc->path_after;
    par.path_stall = sc->path_stall;
    par.path_hopeless = sc->path_hopeless;
    par.relaxation = sc->relax;
    if (sc->arc_rule) {
        par.path_easy = sc->arc_rule->path_easy;
        par.path_grow = sc->arc_rule->path_grow;
        par.path_hard = sc->arc_rule->path_hard;
        par.path_shrink = sc->arc_rule->path_shrink;
    }
    par.log = sc->log;
    par.log_user = sc->log_user;
    upfem_material mat = { .trial = softening_trial, .commit = softening_commit, .user = &sm };
    if (sc->mark) {
        mat.mark = softening_mark_trial;
        mat.restore = softening_restore;
    }
    upfem_model m = { 0 };
    int tie;
    CHECK(column_with_top_tie(&m, &mesh, 1, ROWS, &par, mat, &tie) == 0);
    *failed_at = 0;
    for (int k = 1; k <= 15; k++) {
        CHECK(upfem_model_set_tie_displacement(&m, tie, -1e-4 * k, NULL) == UPFEM_OK);
        if (sc->times) sc->times->step = k;
        upfem_error err;
        if (upfem_model_step(&m, 1.0, &err)) {
            NOTE("step %d: %s", k, err.message);
            *failed_at = k;
            break;
        }
        upfem_model_update_reactions(&m);
        d_out[k] = -upfem_model_tie_value(&m, tie);
        s_out[k] = -upfem_model_tie_reaction(&m, tie); /* width 1 m, thickness 1 m */
        k_out[k] = kap[8];
        infos[k] = m.last;
    }
    upfem_model_free(&m);
    upfem_mesh_free(&mesh);
    return 0;
}

/* Path following through a snap-back with a closed form: every committed state of the
   softening column lies on d = (L - h) s / E + h kappa with s = s(kappa), each step lands
   on its prescribed displacement, and without path following the step past the peak has no
   equilibrium near the last one. */
static int path_snap_back(const softening_case *sc, int *iterations, int *cuts)
{
    double d[16], s[16], k[16];
    upfem_step_info info[16];
    int failed, secant = sc->secant;
    if (!secant && !(sc->jitter_above > 0)) {
        softening_case fixed = { .path_after = 0, .relax = UPFEM_RELAX_NONE };
        CHECK(softening_run(&fixed, &failed, d, s, k, info) == 0);
        CHECK(failed == 10);
    }
    CHECK(softening_run(sc, &failed, d, s, k, info) == 0);
    CHECK(failed == 0);
    const double E = 1e9, h = 0.2, L = 1.0, kappa0 = 0.95e-3, Hs = 1e9, s_res = 3e5;
    double worst_d = 0, worst_s = 0, retreat = 0;
    int path_steps = 0, its = 0, n_cuts = 0;
    for (int j = 1; j <= 15; j++) {
        softening sm = { E, kappa0, Hs, s_res, 2e7, 0, 0, 0, NULL, NULL, NULL, NULL, 0, 0, 0, 0, 0, 0, NULL, NULL };
        double slope, want_s = j * 1e-4 <= L * kappa0 ? E * j * 1e-4 : softening_strength(&sm, k[j], &slope);
        double want_d = (L - h) * want_s / E + h * (j * 1e-4 <= L * kappa0 ? want_s / E : k[j]);
        worst_d = fmax(worst_d, fabs(d[j] - 1e-4 * j) / 1e-4);
        worst_s = fmax(worst_s, fabs(s[j] - want_s) / (E * kappa0));
        worst_d = fmax(worst_d, fabs(want_d - d[j]) / 1e-4);
        CHECK(info[j].converged);
        path_steps += info[j].path_substeps > 0;
        retreat = fmax(retreat, info[j].path_retreat);
        /* back r behind its furthest and on to the target: at least the step's 1e-4 and 2 r,
           and a turn to come on again; a path that never turned travelled the step's 1e-4
           (one that overshoots the target turns back to it without going back behind its
           furthest); nothing without the path */
        if (info[j].path_substeps) {
            CHECK(info[j].path_travel >= (1e-4 + 2 * info[j].path_retreat) * (1 - 1e-9));
            CHECK(info[j].path_retreat == 0 || info[j].path_turns >= 1);
            CHECK(info[j].path_turns > 0 || fabs(info[j].path_travel - 1e-4) <= 1e-12);
        } else
            CHECK(info[j].path_travel == 0 && info[j].path_turns == 0);
        its += info[j].iterations;
        n_cuts += info[j].cuts;
        if (info[j].path_substeps)
            NOTE("step %d: %d path sub-steps, %d cuts, %d iterations, back %.4g mm, travel %.4g mm, %d turns; lands at s = "
                 "%.6g MPa, kappa %.6g",
                 j, info[j].path_substeps, info[j].cuts, info[j].iterations, 1e3 * info[j].path_retreat,
                 1e3 * info[j].path_travel, info[j].path_turns, s[j] / 1e6, k[j]);
    }
    /* the furthest back the path can go: from the peak to where the residual branch starts */
    double k1 = kappa0 + (E * kappa0 - s_res) / Hs, back = L * kappa0 - ((L - h) * s_res / E + h * k1);
    NOTE("15 steps, %d through the snap, %d iterations in all; worst |d - target| or off the curve %.2g of a step, "
         "stress off %.2g of the peak; retreat %.4g mm (closed form at most %.4g)", path_steps, its, worst_d, worst_s,
         1e3 * retreat, 1e3 * back);
    CHECK(path_steps >= 1);
    /* a softening row blind to its softening may localise within itself, off the uniform
       closed form: only equilibrium (convergence) is asked of it */
    CHECK(secant || (worst_d < 1e-9 && worst_s < 1e-9));
    CHECK(retreat > 0.5 * back && retreat <= back * (1 + 1e-9));
    CHECK(s[15] > s_res && s[10] < 0.5 * E * kappa0); /* past the snap, on the residual branch */
    *iterations = its;
    if (cuts) *cuts = n_cuts;
    return 0;
}

static int test_upfem_path_snap_back(void)
{
    softening_case sc = { .path_after = 6, .relax = UPFEM_RELAX_NONE };
    int its;
    return path_snap_back(&sc, &its, NULL);
}

/* The path's clock: the snap-back column's sub-steps, as its material sees their times.
   In every step the committed sub-steps' times add up to the step's dt, and in a step on
   the path the landing that ends it runs with at least half the time that was left before
   the sub-step preceding it: a sub-step expected to advance to the target that does not
   must not take all the time left, or a drained specimen could not drain while the step
   lands. Plain, with the softening row's secant and with the jittering row: with either of
   the last two the rule before gave a landing no time. */
static int test_upfem_path_clock(void)
{
    static const char *name[3] = { "plain", "secant", "jittering row" };
    const softening_case base[3] = { { .path_after = 6, .relax = UPFEM_RELAX_NONE },
                                     { .path_after = 6, .relax = UPFEM_RELAX_NONE, .secant = 1 },
                                     { .path_after = 6, .relax = UPFEM_RELAX_NONE, .jitter_above = 1.5e-4 } };
    for (int c = 0; c < 3; c++) {
        sub_times t;
        memset(&t, 0, sizeof t);
        softening_case sc = base[c];
        sc.times = &t;
        int failed, path_steps = 0;
        double d[16], s[16], k[16], least = 1;
        upfem_step_info info[16];
        CHECK(softening_run(&sc, &failed, d, s, k, info) == 0);
        CHECK(failed == 0 && t.n < 512);
        for (int j = 1; j <= 15; j++) {
            double sum = 0, last = 0, left_before = 0; /* left before the sub-step before the last */
            int subs = 0;
            for (int i = 0; i < t.n; i++) {
                if (t.of_step[i] != j) continue;
                if (subs > 0) left_before = 1 - (sum - last);
                sum += t.dt[i];
                last = t.dt[i];
                subs++;
            }
            CHECK(subs == info[j].substeps);
            CHECK(fabs(sum - 1.0) <= 1e-12);
            if (info[j].path_substeps == 0) continue;
            path_steps++;
            CHECK(last > 0 && last >= 0.5 * left_before * (1 - 1e-12));
            least = fmin(least, last);
        }
        NOTE("%s: %d steps on the path, the shortest landing %.4g of its step", name[c], path_steps, least);
        CHECK(path_steps >= 1);
    }
    return 0;
}

/* The path's committed sub-steps as the model's log gives them: the control strain of each
   (printed to 3 digits) and its iterations, and whether a cut came between it and the last. */
typedef struct arc_log {
    int n, step[400], its[400], after_cut[400];
    double arc[400];
    int cut_pending;
} arc_log;

static void arc_log_line(void *user, const char *message)
{
    arc_log *a = (arc_log *)user;
    int step, sub, its;
    double arc;
    const char *c = strstr(message, "control strain ");
    if (strstr(message, " cut to arc ")) a->cut_pending = 1;
    if (a->n < 400 && c && sscanf(message, "step %d: path sub-step %d:", &step, &sub) == 2 &&
        sscanf(c, "control strain %lf, %d iterations", &arc, &its) == 2) {
        a->step[a->n] = step;
        a->arc[a->n] = arc;
        a->its[a->n] = its;
        a->after_cut[a->n] = a->cut_pending;
        a->cut_pending = 0;
        a->n++;
    }
}

/* The path's arc rule (params.path_easy, path_grow, path_hard, path_shrink): after a
   committed sub-step of k iterations the next one's arc is grow x (k <= easy), shrink x
   (k > hard) or the same, unless a cut came between or it was shortened to the target
   (then smaller). Checked on the snap-back column's log, plain and with the softening row
   handing over its secant (more iterations a sub-step), for the defaults and the rule
   before it was a knob (1.5 / 0.6 at 3 / 6), and plain for two rules that send this
   column's sub-steps through every branch; every run must stay on the closed form. */
static int test_upfem_path_arc_rule(void)
{
    /* easy, grow, hard, shrink: the defaults, the rule before, and two that take the
       column's sub-steps of 1 to 4 iterations through every branch */
    const double rule[4][4] = { { 5, 2, 12, 0.5 }, { 3, 1.5, 6, 0.6 }, { 1, 3, 1, 0.25 }, { 1, 3, 3, 0.25 } };
    /* rule, secant; the last run's path gives up once and the step lands by displacement
       control from there, whose travel counts as the path's landing (path_snap_back checks
       travel >= the step + twice the retreat) */
    const int runs[7][2] = { { 0, 0 }, { 1, 0 }, { 2, 0 }, { 3, 0 }, { 0, 1 }, { 1, 1 }, { 3, 1 } };
    int substeps[7], kinds[3] = { 0, 0, 0 };
    for (int run = 0; run < 7; run++) {
        const double *q = rule[runs[run][0]];
        upfem_params par;
        upfem_params_default(&par);
        par.path_easy = (int)q[0];
        par.path_grow = q[1];
        par.path_hard = (int)q[2];
        par.path_shrink = q[3];
        arc_log a;
        memset(&a, 0, sizeof a);
        softening_case sc = { .path_after = 6, .relax = UPFEM_RELAX_NONE, .secant = runs[run][1], .arc_rule = &par,
                              .log = arc_log_line, .log_user = &a };
        int its, by_rule[3] = { 0, 0, 0 }, smaller = 0;
        CHECK(path_snap_back(&sc, &its, NULL) == 0);
        for (int k = 1; k < a.n; k++) {
            if (a.step[k] != a.step[k - 1] || a.after_cut[k]) continue;
            int kind = a.its[k - 1] <= par.path_easy ? 0 : a.its[k - 1] > par.path_hard ? 2 : 1;
            double factor = kind == 0 ? par.path_grow : kind == 2 ? par.path_shrink : 1.0;
            double ratio = a.arc[k] / (factor * a.arc[k - 1]);
            CHECK(ratio <= 1.011); /* 3 printed digits on both arcs */
            if (ratio >= 0.989) by_rule[kind]++;
            else smaller++;
        }
        substeps[run] = a.n;
        if (runs[run][0] >= 2)
            for (int k = 0; k < 3; k++) kinds[k] += by_rule[k];
        NOTE("%s, rule %g / %g / %g / %g: %d sub-steps, %d iterations; next arcs by the rule: %d grown, %d kept, %d "
             "shrunk; %d shortened",
             runs[run][1] ? "secant" : "plain", q[0], q[1], q[2], q[3], a.n, its, by_rule[0], by_rule[1], by_rule[2],
             smaller);
        CHECK(by_rule[0] >= 1);
    }
    CHECK(kinds[0] >= 2 && kinds[1] >= 1 && kinds[2] >= 1);
    CHECK(substeps[0] != substeps[1] && substeps[4] != substeps[5]);
    return 0;
}

/* The same snap-back with Anderson-mixed corrections: a mixed correction is an affine
   combination of corrected iterates, so each still meets the path's control strain, and
   every committed state must lie on the closed form as before. */
static int test_upfem_path_snap_back_anderson(void)
{
    int its_plain, its_mixed;
    softening_case exact = { .path_after = 6, .relax = UPFEM_RELAX_ANDERSON };
    CHECK(path_snap_back(&exact, &its_mixed, NULL) == 0);
    /* the softening row handing over its secant, blind to the softening */
    softening_case plain = { .path_after = 6, .relax = UPFEM_RELAX_NONE, .secant = 1 },
                   mixed = { .path_after = 6, .relax = UPFEM_RELAX_ANDERSON, .secant = 1 };
    CHECK(path_snap_back(&plain, &its_plain, NULL) == 0);
    CHECK(path_snap_back(&mixed, &its_mixed, NULL) == 0);
    NOTE("secant tangent in the softening row: %d iterations with plain corrections, %d with Anderson", its_plain,
         its_mixed);
    CHECK(its_mixed < its_plain);
    return 0;
}

/* The snap-back with a weak row that answers 5 % off, alternately up and down, while its
   strain has moved by more than 1.5e-4 within a sub-step: a large path sub-step cannot
   converge and wanders until it is cut, a small one converges. With path_stall the
   wandering sub-step is cut once its residual has not halved for that many iterations
   instead of at max_iterations, with path_hopeless once it has not come within 10 times the
   tolerance in that many; every committed state must still lie on the closed form. */
static int test_upfem_path_stall(void)
{
    int its_limit, its_stall, its_hopeless, cuts_limit, cuts_stall, cuts_hopeless;
    softening_case at_limit = { .path_after = 6, .relax = UPFEM_RELAX_NONE, .jitter_above = 1.5e-4 },
                   stall = { .path_after = 6, .relax = UPFEM_RELAX_NONE, .path_stall = 4, .jitter_above = 1.5e-4 };
    CHECK(path_snap_back(&at_limit, &its_limit, &cuts_limit) == 0);
    CHECK(path_snap_back(&stall, &its_stall, &cuts_stall) == 0);
    softening_case hopeless = { .path_after = 6, .relax = UPFEM_RELAX_NONE, .path_hopeless = 10, .jitter_above = 1.5e-4 };
    CHECK(path_snap_back(&hopeless, &its_hopeless, &cuts_hopeless) == 0);
    NOTE("jittering weak row: %d iterations and %d cuts cut at max_iterations, %d and %d with path_stall 4, %d and %d "
         "with path_hopeless 10",
         its_limit, cuts_limit, its_stall, cuts_stall, its_hopeless, cuts_hopeless);
    CHECK(cuts_limit >= 1 && cuts_stall >= 1 && cuts_hopeless >= 1);
    CHECK(its_stall < its_limit && its_hopeless < its_limit);
    return 0;
}

/* A break past the target: the softening row's strength steps up by 2.5e5 Pa at kappa =
   4.2e-3, so the top jumps from 1.12e-3 to 1.32e-3 m at a constant control strain and no
   state balances step 12's 1.2e-3 m on the loading branch. The path's sub-step across the
   break jumps over the target, which a displacement-controlled machine never does: it is
   not committed (step_info.path_jumps) and the step first lands from the sub-step before
   it. On this column no state before the break balances the target, so that landing fails,
   the path goes on once more with its jumps kept (path_unguarded) past the target, and the
   step lands from there, on the row unloading at the kappa it broke at, d = s (0.8 / E +
   0.2 kappa / s(kappa)); no other step meets a jump. Run with and without the jittering
   row (1.5e-4, as above): with it the landing from past the target fails too, the path
   gives up at once (going on would take the tie further away) and the step lands by
   displacement control from there with cuts of its own; without it that landing succeeds. */
/* Counts the log's lines that contain a string. */
typedef struct log_count {
    const char *what;
    int n;
} log_count;

static void log_count_line(void *user, const char *message)
{
    log_count *c = (log_count *)user;
    if (strstr(message, c->what)) c->n++;
}

/* mark: NULL, or the material's mark and restore; *its: step 12's iterations; *kept: the
   path's log lines saying the jump it kept converged again. */
static int path_break_lands(double jitter_above, softening_mark *mark, int *its, int *kept)
{
    log_count again = { "the path's jump over the target kept: converged again", 0 };
    const softening_case sc = { .path_after = 6, .relax = UPFEM_RELAX_NONE, .jitter_above = jitter_above,
                                .jump_at = 4.2e-3, .jump_ds = 2.5e5, .mark = mark, .log = log_count_line,
                                .log_user = &again };
    int failed;
    double d[16], s[16], k[16];
    upfem_step_info info[16];
    CHECK(softening_run(&sc, &failed, d, s, k, info) == 0);
    CHECK(failed == 0);
    const int j = 12;
    NOTE("jitter %g, step %d: %d path sub-steps, %d refused as jumps, %d cuts, %d iterations, the path's tie travelled "
         "%.4g mm; kappa %.5g, s %.6g Pa at d %.6g mm",
         jitter_above, j, info[j].path_substeps, info[j].path_jumps, info[j].cuts, info[j].iterations,
         1e3 * info[j].path_travel, k[j], s[j], 1e3 * d[j]);
    softening sm = { 1e9, 0.95e-3, 1e9, 3e5, 2e7, 0, 0, 0, NULL, NULL, NULL, NULL, 0, 0, 0, sc.jump_at, sc.jump_ds, 0, NULL,
                     NULL };
    double slope, s_k = softening_strength(&sm, k[j], &slope);
    double want_s = d[j] / (0.8 / sm.E + 0.2 * k[j] / s_k);
    CHECK(info[j].converged && info[j].path_jumps == 1 && info[j].path_unguarded == 1);
    CHECK(info[j].path_substeps >= 1 && info[j].path_substeps < 50);
    CHECK(info[j].path_travel > 1.5e-4); /* past the target in the end */
    CHECK(k[j] >= sc.jump_at && k[j] <= sc.jump_at * 1.01); /* landed from the break */
    CHECK(fabs(d[j] - 1.2e-3) <= 1e-12);
    CHECK(fabs(s[j] - want_s) <= 1e-6 * want_s);
    for (int i = 1; i <= 15; i++) CHECK(i == j || (info[i].converged && info[i].path_jumps == 0));
    if (its) *its = info[j].iterations;
    if (kept) *kept = again.n;
    return 0;
}

static int test_upfem_path_past_target(void)
{
    int kept;
    CHECK(path_break_lands(1.5e-4, NULL, NULL, &kept) == 0 && kept == 0);
    CHECK(path_break_lands(0, NULL, NULL, &kept) == 0 && kept == 0);
    return 0;
}

/* With the material's mark and restore, the path with its jumps kept starts from the jump it
   refused instead of finding it again (a material with a history, such as warm-started DEM
   cells, may not): on the break column above, with and without the jittering row, the jump
   is marked once, put back once and converges again, and the step lands on the same closed
   form (path_break_lands) in fewer iterations than without the hooks. */
static int test_upfem_path_kept_jump(void)
{
    for (int k = 0; k < 2; k++) {
        const double jitter = k ? 0 : 1.5e-4;
        softening_mark mark;
        memset(&mark, 0, sizeof mark);
        int its_kept, its_found, kept, kept_none;
        CHECK(path_break_lands(jitter, &mark, &its_kept, &kept) == 0);
        CHECK(path_break_lands(jitter, NULL, &its_found, &kept_none) == 0);
        NOTE("jitter %g: step 12 in %d iterations from the kept jump, %d finding it again; %d marks, %d restores", jitter,
             its_kept, its_found, mark.marks, mark.restores);
        CHECK(kept == 1 && kept_none == 0);
        CHECK(mark.marks == 1 && mark.restores == 1);
        CHECK(its_kept < its_found);
    }
    return 0;
}

/* A path that gives up leaves displacement control its own max_cuts halvings: the picky
   column of test_upfem_step_cutting (increments up to 1.1e-3, a step of 4e-3 that needs
   two) with the path on. Its first try is refused at once, so no probe has marked control
   points and every path sub-step fails (max_cuts + 3 cuts of the path's own); displacement
   control from there must still halve twice, 4 sub-steps to the closed form (uniaxial
   stress in plane strain, sigma = E eps / (1 - nu^2)). The path's cuts once used up the
   step's budget and the step failed. */
static int test_upfem_path_then_cuts(void)
{
    upfem_mesh mesh = { 0 };
    upfem_params par;
    upfem_params_default(&par);
    par.dry = 1;
    par.max_cuts = 2;
    par.path_after = 4;
    par.accept_unconverged = false;
    picky pk = { { 0 }, 1.1e-3, 0, 0, 0, 0 };
    CHECK(upfem_elastic_init(&pk.el, 16, 1e9, 0.2, 0.3, NULL, NULL) == UPFEM_OK);
    upfem_material mat = { .trial = picky_trial, .commit = picky_commit, .user = &pk };
    upfem_model m = { 0 };
    int tie;
    CHECK(column_with_top_tie(&m, &mesh, 2, 2, &par, mat, &tie) == 0);
    CHECK(upfem_model_set_tie_displacement(&m, tie, -4e-3, NULL) == UPFEM_OK);
    upfem_error err;
    upfem_status st = upfem_model_step(&m, 1.0, &err);
    NOTE("%s: %d cuts, %d sub-steps, %d path sub-steps, tie at %.6g, reaction %.6g N", upfem_status_name(st), m.last.cuts,
         m.last.substeps, m.last.path_substeps, upfem_model_tie_value(&m, tie), upfem_model_tie_reaction(&m, tie));
    CHECK(st == UPFEM_OK);
    CHECK(m.last.converged && m.last.path_substeps == 0);
    CHECK(m.last.cuts == par.max_cuts + 3 + 2 && m.last.substeps == 4);
    CHECK_NEAR(upfem_model_tie_value(&m, tie), -4e-3, 1e-15);
    CHECK_REL(upfem_model_tie_reaction(&m, tie), -1e9 / (1 - 0.2 * 0.2) * 4e-3, 1e-9); /* plane strain */
    upfem_model_free(&m);
    upfem_elastic_free(&pk.el);
    upfem_mesh_free(&mesh);
    return 0;
}

/* A column that stiffens, sigma = E (1 + b eps^2) eps (uniaxial, Poisson 0, eps the axial
   strain), handed to Newton with a fixed tangent twice too stiff: plain corrections then
   converge linearly (by |1 - slope / 2E| per iteration); Anderson's must reach the same
   state, the root of F = E (1 + b eps^2) eps A, in far fewer iterations. */
typedef struct stiffening {
    double E, b;
    double *eps, *eps_trial; /* 4 per point */
    int stiffen_below;       /* > 0: only the points numbered below this stiffen, the others stay linear */
} stiffening;

static upfem_status stiffening_trial(void *user, int n, const double *grad_du, double dt, double *stress,
                                     double *tangent, double *porosity, upfem_error *err)
{
    stiffening *st = (stiffening *)user;
    (void)dt;
    (void)err;
    for (int g = 0; g < n; g++) {
        double *e = st->eps_trial + 4 * g;
        strain_after(st->eps + 4 * g, grad_du + 4 * g, e);
        double b = st->stiffen_below > 0 && g >= st->stiffen_below ? 0 : st->b;
        double f = st->E * (1 + b * e[3] * e[3]), *D = tangent + 16 * g;
        for (int a = 0; a < 4; a++) stress[4 * g + a] = f * e[a];
        memset(D, 0, 16 * sizeof(double));
        D[0] = D[15] = 2 * st->E;
        D[5] = D[6] = D[9] = D[10] = st->E;
        porosity[g] = 0.3;
    }
    return UPFEM_OK;
}

static upfem_status stiffening_commit(void *user, int n, upfem_error *err)
{
    stiffening *st = (stiffening *)user;
    (void)err;
    memcpy(st->eps, st->eps_trial, sizeof(double) * 4 * (size_t)n);
    return UPFEM_OK;
}

/* The relative force residual of the state being committed as displacement control of
   the tie judges it: the tie's dofs prescribed (their residual a reaction), the scale
   without the tie's force. */
static double dc_residual(const upfem_model *m, int tie)
{
    const upfem_tie *t = &m->ties[tie];
    size_t n3 = 3 * (size_t)m->n_nodes;
    double ref = 0, worst = 0;
    for (size_t d = 0; d < n3; d++) {
        if (!m->has_dof[d] || d % 3 == 2) continue;
        bool member = false;
        for (int k = 0; k < t->n_members; k++) member |= (size_t)t->members[k] == d;
        double x = fmax(fabs(m->res_terms[d]), fmax(fabs(m->res_terms[n3 + d]), fabs(m->res_terms[2 * n3 + d])));
        if (!member) x = fmax(x, fabs(m->ext[d]));
        ref = fmax(ref, x);
        if (!member && m->eq[d] >= 0) worst = fmax(worst, fabs(m->res[d] - m->ext[d]));
    }
    return ref > 0 ? worst / ref : 0;
}

/* A material watched at each commit: the committed state's residual as displacement
   control judges it. */
typedef struct dc_watch {
    upfem_material inner;
    const upfem_model *m;
    int tie, commits;
    double worst;
} dc_watch;

static upfem_status dc_watch_trial(void *user, int n, const double *grad_du, double dt, double *stress,
                                   double *tangent, double *porosity, upfem_error *err)
{
    dc_watch *w = (dc_watch *)user;
    return w->inner.trial(w->inner.user, n, grad_du, dt, stress, tangent, porosity, err);
}

static upfem_status dc_watch_commit(void *user, int n, upfem_error *err)
{
    dc_watch *w = (dc_watch *)user;
    if (w->m->res) { /* not the model's own commit of its initial state */
        w->worst = fmax(w->worst, dc_residual(w->m, w->tie));
        w->commits++;
    }
    return w->inner.commit(w->inner.user, n, err);
}

/* A converged path sub-step is as near equilibrium as a converged landing. A column 6
   elements wide (13 nodes on its top tie), its bottom row of the stiffening material
   below and its top row linear, the tangent twice the elastic one, so that Newton closes
   in by about a half an iteration and stops anywhere within the tolerance; path_after = 1
   sends every step of displacement control along the path. Every committed state, path
   sub-steps included, must meet tol_force as displacement control of the tie judges it:
   with the whole tie force in the residual's scale, the worst committed sub-step was 2.2
   times the tolerance. */
static int test_upfem_path_residual_scale(void)
{
    enum { NX = 6, NY = 2, NP = 4 * NX * NY };
    double eps[4 * NP], eps_t[4 * NP];
    memset(eps, 0, sizeof eps);
    stiffening st = { 1e9, 4e4, eps, eps_t, 4 * NX }; /* the bottom row stiffens */
    upfem_model m = { 0 };
    dc_watch w = { { .trial = stiffening_trial, .commit = stiffening_commit, .user = &st }, &m, 0, 0, 0 };
    upfem_mesh mesh = { 0 };
    upfem_params par;
    upfem_params_default(&par);
    par.dry = 1;
    par.tol_force = 1e-4;
    par.max_iterations = 60;
    par.max_cuts = 4;
    par.path_after = 1;
    par.relaxation = UPFEM_RELAX_NONE;
    upfem_material mat = { .trial = dc_watch_trial, .commit = dc_watch_commit, .user = &w };
    CHECK(column_with_top_tie(&m, &mesh, NX, NY, &par, mat, &w.tie) == 0);
    int substeps = 0, its = 0;
    for (int k = 1; k <= 6; k++) {
        CHECK(upfem_model_set_tie_displacement(&m, w.tie, -1e-3 * k, NULL) == UPFEM_OK);
        upfem_error err;
        upfem_status s = upfem_model_step(&m, 1.0, &err);
        if (s) NOTE("step %d: %s", k, err.message);
        CHECK(s == UPFEM_OK && m.last.converged);
        substeps += m.last.path_substeps;
        its += m.last.iterations;
    }
    NOTE("6 steps: %d path sub-steps, %d iterations, %d commits: the worst committed state's force residual under "
         "displacement control %.3g (tol %.3g)", substeps, its, w.commits, w.worst, par.tol_force);
    CHECK(substeps >= 6);
    CHECK(w.worst <= par.tol_force);
    upfem_model_free(&m);
    upfem_mesh_free(&mesh);
    return 0;
}

/* The force-controlled column's Newton: dry, to 1e-10, 200 iterations, no cuts. */
static void tight_column_params(upfem_params *par)
{
    upfem_params_default(par);
    par->dry = 1;
    par->tol_force = 1e-10;
    par->max_iterations = 200;
    par->max_cuts = 0;
}

static int stiffening_run(upfem_relaxation relax, int *iterations, double *eps_top)
{
    enum { NP = 16 };
    double eps[4 * NP], eps_t[4 * NP];
    memset(eps, 0, sizeof eps);
    stiffening st = { 1e9, 4e4, eps, eps_t, 0 };
    upfem_mesh mesh = { 0 };
    upfem_params par;
    tight_column_params(&par);
    par.relaxation = relax;
    upfem_material mat = { .trial = stiffening_trial, .commit = stiffening_commit, .user = &st };
    upfem_model m = { 0 };
    int tie;
    CHECK(column_with_top_tie(&m, &mesh, 2, 2, &par, mat, &tie) == 0);
    *iterations = 0;
    for (int k = 1; k <= 3; k++) {
        CHECK(upfem_model_set_tie_force(&m, tie, -2e6 * k, NULL) == UPFEM_OK); /* width 1 m, thickness 1 m */
        upfem_error err;
        if (upfem_model_step(&m, 1.0, &err)) {
            NOTE("step %d: %s", k, err.message);
            return 1;
        }
        *iterations += m.last.iterations;
    }
    *eps_top = upfem_model_tie_value(&m, tie); /* the column's height is 1 m */
    upfem_model_free(&m);
    upfem_mesh_free(&mesh);
    return 0;
}

static int test_upfem_anderson(void)
{
    int plain_its, mixed_its;
    double plain, mixed;
    CHECK(stiffening_run(UPFEM_RELAX_NONE, &plain_its, &plain) == 0);
    CHECK(stiffening_run(UPFEM_RELAX_ANDERSON, &mixed_its, &mixed) == 0);
    /* the closed form: E (1 + b e^2) e = -6e6 Pa, by Newton on the scalar */
    const double E = 1e9, b = 4e4, sigma = -6e6;
    double e = sigma / E;
    for (int i = 0; i < 50; i++) e -= (E * (1 + b * e * e) * e - sigma) / (E * (1 + 3 * b * e * e));
    NOTE("3 force steps to %.3g MPa: plain corrections %d iterations, Anderson %d; top strain %.10g and %.10g "
         "(closed form %.10g)", sigma / 1e6, plain_its, mixed_its, plain, mixed, e);
    CHECK(fabs(plain - e) < 1e-8 * fabs(e) && fabs(mixed - e) < 1e-8 * fabs(e));
    CHECK(2 * mixed_its <= plain_its);
    return 0;
}

/* The line search, and the material's mark and restore. The stiffening column's material,
   linear here (b = 0), answers with 0.2 times its tangent, so that Newton's corrections are
   2.5 times too long and swing ever wider (the error times -1.5 per iteration), and with a
   scar: a trial whose axial strain swings back past +threshold (the load compresses) marks
   its point for the rest of the try and shifts its axial stress by s0, as a warm-started
   DEM cell keeps the bonds an overshooting trial broke. mark and restore keep the scars
   and put them back. */
typedef struct scarred {
    stiffening st;
    double threshold, s0;
    int scar[16], scar_mark[16], scar_c[16];
    int marks, restores;
} scarred;

static upfem_status scarred_trial(void *user, int n, const double *grad_du, double dt, double *stress,
                                  double *tangent, double *porosity, upfem_error *err)
{
    scarred *sc = (scarred *)user;
    upfem_status s = stiffening_trial(&sc->st, n, grad_du, dt, stress, tangent, porosity, err);
    for (int g = 0; g < n; g++) {
        for (int k = 0; k < 16; k++) tangent[16 * g + k] *= 0.2;
        if (sc->st.eps_trial[4 * g + 3] > sc->threshold) sc->scar[g] = 1;
        if (sc->scar[g]) stress[4 * g + 3] += sc->s0;
    }
    return s;
}

static upfem_status scarred_commit(void *user, int n, upfem_error *err)
{
    scarred *sc = (scarred *)user;
    memcpy(sc->scar_c, sc->scar, sizeof sc->scar);
    return stiffening_commit(&sc->st, n, err);
}

static void scarred_begin(void *user)
{
    scarred *sc = (scarred *)user;
    memcpy(sc->scar, sc->scar_c, sizeof sc->scar);
}

static upfem_status scarred_mark(void *user, upfem_error *err)
{
    scarred *sc = (scarred *)user;
    (void)err;
    memcpy(sc->scar_mark, sc->scar, sizeof sc->scar);
    sc->marks++;
    return UPFEM_OK;
}

static void scarred_restore(void *user)
{
    scarred *sc = (scarred *)user;
    memcpy(sc->scar, sc->scar_mark, sizeof sc->scar);
    sc->restores++;
}

/* One force step of -2 MPa on the 2x2 column; *status of the step, the top's strain, the
   line search's halvings, the points scarred at the end. */
static int scarred_run(int line_search, int restore, upfem_status *status, double *eps_top, int *halvings,
                       int *scarred_points, int *restores)
{
    enum { NP = 16 };
    double eps[4 * NP], eps_t[4 * NP];
    memset(eps, 0, sizeof eps);
    scarred sc;
    memset(&sc, 0, sizeof sc);
    sc.st.E = 1e9;
    sc.st.eps = eps;
    sc.st.eps_trial = eps_t;
    sc.threshold = 1e-3;
    sc.s0 = 5e5;
    upfem_params par;
    tight_column_params(&par);
    par.line_search = line_search;
    upfem_material mat = { .trial = scarred_trial, .commit = scarred_commit, .user = &sc, .begin = scarred_begin };
    if (restore) {
        mat.mark = scarred_mark;
        mat.restore = scarred_restore;
    }
    upfem_mesh mesh = { 0 };
    upfem_model m = { 0 };
    int tie;
    CHECK(column_with_top_tie(&m, &mesh, 2, 2, &par, mat, &tie) == 0);
    CHECK(upfem_model_set_tie_force(&m, tie, -2e6, NULL) == UPFEM_OK);
    upfem_error err;
    *status = upfem_model_step(&m, 1.0, &err);
    if (*status) NOTE("line search %d, restore %d: %s", line_search, restore, err.message);
    *eps_top = upfem_model_tie_value(&m, tie);
    *halvings = m.last.line_searches;
    *scarred_points = 0;
    for (int g = 0; g < NP; g++) *scarred_points += sc.scar_c[g];
    *restores = sc.restores;
    upfem_model_free(&m);
    upfem_mesh_free(&mesh);
    return 0;
}

/* Without the line search the corrections swing out and the step fails. With it, each
   swing past the previous iterate's residual is halved back and the step converges; with
   mark and restore the halved trial no longer carries the scar its overshoot left, and
   the answer is the closed form e = sigma / E; without them it keeps the scar and lands on
   e = (sigma - s0) / E. */
static int test_upfem_line_search(void)
{
    const double E = 1e9, sigma = -2e6, s0 = 5e5;
    upfem_status st[3];
    double e[3];
    int halvings[3], scars[3], restores[3];
    CHECK(scarred_run(0, 1, &st[0], &e[0], &halvings[0], &scars[0], &restores[0]) == 0);
    CHECK(scarred_run(4, 0, &st[1], &e[1], &halvings[1], &scars[1], &restores[1]) == 0);
    CHECK(scarred_run(4, 1, &st[2], &e[2], &halvings[2], &scars[2], &restores[2]) == 0);
    NOTE("tangent 0.2 of the material's: no line search: %s; line search without restore: top strain %.10g, %d "
         "halvings, %d points scarred (the scarred closed form %.10g); with mark and restore: %.10g, %d halvings, %d "
         "restores, %d points scarred (closed form %.10g)", st[0] ? "fails" : "converges", e[1], halvings[1], scars[1],
         (sigma - s0) / E, e[2], halvings[2], restores[2], scars[2], sigma / E);
    CHECK(st[0] != UPFEM_OK);
    CHECK(st[1] == UPFEM_OK && st[2] == UPFEM_OK);
    CHECK(halvings[1] > 0 && halvings[2] > 0 && restores[2] == halvings[2]);
    CHECK(scars[1] == 16 && fabs(e[1] - (sigma - s0) / E) < 1e-8 * fabs(sigma / E));
    CHECK(scars[2] == 0 && fabs(e[2] - sigma / E) < 1e-8 * fabs(sigma / E));
    return 0;
}

static int test_upfem_checkpoint(void)
{
    upfem_poro_problem a;
    CHECK(mandel_init(&a, 3, 3, UPFEM_SOLVER_BANDED) == 0);
    double dt = 0.05 * a.spec.width * a.spec.width / a.cv;
    CHECK(upfem_model_step(&a.model, 0.0, NULL) == UPFEM_OK);
    CHECK(upfem_model_step(&a.model, dt, NULL) == UPFEM_OK);
    size_t size = 0, got = 0;
    CHECK(upfem_model_save(&a.model, NULL, 0, &size, NULL) == UPFEM_OK);
    unsigned char *buf = (unsigned char *)malloc(size), *buf2 = (unsigned char *)malloc(size);
    CHECK(buf && buf2);
    /* a buffer one byte short is refused and left as it was */
    memset(buf, 0x77, size);
    CHECK(upfem_model_save(&a.model, buf, size - 1, &got, NULL) == UPFEM_ERR_BAD_ARG);
    CHECK(got == 0 && buf[0] == 0x77 && buf[size - 2] == 0x77);
    CHECK(upfem_model_save(&a.model, buf, size, &got, NULL) == UPFEM_OK);
    CHECK(got == size);
    double strain_saved[4 * 36];
    memcpy(strain_saved, a.elastic.strain, sizeof(double) * 4 * 36);
    for (int s = 0; s < 3; s++) CHECK(upfem_model_step(&a.model, dt, NULL) == UPFEM_OK);
    double p_first = a.model.p[a.centre_node];
    /* restore the model (and the material, which is the caller's business) and run again */
    CHECK(upfem_model_restore(&a.model, buf, size, NULL) == UPFEM_OK);
    memcpy(a.elastic.strain, strain_saved, sizeof strain_saved);
    for (int s = 0; s < 3; s++) CHECK(upfem_model_step(&a.model, dt, NULL) == UPFEM_OK);
    NOTE("resumed centre pressure %.17g, uninterrupted %.17g", a.model.p[a.centre_node], p_first);
    CHECK(memcmp(&a.model.p[a.centre_node], &p_first, sizeof p_first) == 0);
    /* damaged and foreign buffers are refused, the model untouched */
    CHECK(upfem_model_save(&a.model, buf2, size, NULL, NULL) == UPFEM_OK);
    buf[size / 2] ^= 0x10;
    upfem_error err;
    CHECK(upfem_model_restore(&a.model, buf, size, &err) == UPFEM_ERR_BAD_FILE);
    NOTE("damaged: %s", err.message);
    memset(buf, 'x', size);
    CHECK(upfem_model_restore(&a.model, buf, size, &err) == UPFEM_ERR_BAD_FILE);
    NOTE("foreign: %s", err.message);
    CHECK(upfem_model_save(&a.model, buf, size, NULL, NULL) == UPFEM_OK);
    CHECK(memcmp(buf, buf2, size) == 0);
    free(buf);
    free(buf2);
    upfem_poro_problem_free(&a);
    return 0;
}

/* par is refused by upfem_params_check with a message that names `name`. */
static int params_refused(const upfem_params *par, const char *name)
{
    upfem_error err;
    CHECK(upfem_params_check(par, &err) == UPFEM_ERR_BAD_ARG && strstr(err.message, name));
    NOTE("%s", err.message);
    return 0;
}

static int test_upfem_bad_input(void)
{
    upfem_error err;
    upfem_mesh mesh, keep;
    memset(&mesh, 0x5a, sizeof mesh);
    keep = mesh;
    CHECK(upfem_mesh_rectangle(&mesh, 0.0, 1.0, 2, 2, &err) == UPFEM_ERR_BAD_ARG);
    NOTE("%s", err.message);
    CHECK(upfem_mesh_rectangle(&mesh, NAN, 1.0, 2, 2, &err) == UPFEM_ERR_BAD_ARG);
    CHECK(upfem_mesh_rectangle(&mesh, 1.0, -1.0, 2, 2, &err) == UPFEM_ERR_BAD_ARG);
    CHECK(upfem_mesh_rectangle(&mesh, 1.0, 1.0, 0, 2, &err) == UPFEM_ERR_BAD_ARG);
    NOTE("%s", err.message);
    CHECK(memcmp(&mesh, &keep, sizeof mesh) == 0);
    /* a user mesh with a NaN, an inverted element, a tiny element */
    upfem_mesh good = { 0 };
    CHECK(upfem_mesh_rectangle(&good, 1.0, 1.0, 1, 1, NULL) == UPFEM_OK);
    double xy[16];
    int conn[8];
    memcpy(xy, good.xy, sizeof xy);
    memcpy(conn, good.conn, sizeof conn);
    xy[3] = NAN;
    CHECK(upfem_mesh_from_arrays(&mesh, 8, xy, 1, conn, &err) == UPFEM_ERR_BAD_MESH);
    NOTE("%s", err.message);
    memcpy(xy, good.xy, sizeof xy);
    int inv[8] = { conn[1], conn[0], conn[3], conn[2], conn[4], conn[7], conn[6], conn[5] };
    CHECK(upfem_mesh_from_arrays(&mesh, 8, xy, 1, inv, &err) == UPFEM_ERR_BAD_MESH);
    NOTE("%s", err.message);
    for (int i = 0; i < 8; i++) xy[2 * i + 1] *= 1e-12;
    CHECK(upfem_mesh_from_arrays(&mesh, 8, xy, 1, conn, &err) == UPFEM_ERR_BAD_MESH);
    NOTE("%s", err.message);
    CHECK(memcmp(&mesh, &keep, sizeof mesh) == 0);
    /* bad params */
    upfem_params par;
    upfem_params_default(&par);
    par.fluid_viscosity = NAN;
    CHECK(upfem_params_check(&par, &err) == UPFEM_ERR_BAD_ARG);
    NOTE("%s", err.message);
    upfem_params_default(&par);
    par.permeability = -1;
    CHECK(upfem_params_check(&par, &err) == UPFEM_ERR_BAD_ARG);
    /* one bad field on the defaults, refused with a message that names it */
#define PARAMS_REFUSED(field, value)                                                              \
    do {                                                                                         \
        upfem_params_default(&par);                                                              \
        par.field = value;                                                                       \
        CHECK(params_refused(&par, #field) == 0);                                                \
    } while (0)
    PARAMS_REFUSED(path_stall, -1);
    PARAMS_REFUSED(path_hopeless, -1);
    PARAMS_REFUSED(line_search, -1);
    PARAMS_REFUSED(path_jump, 0.5);
    PARAMS_REFUSED(path_jump, NAN);
    /* the path's arc rule: a hard sub-step must not count as easy, growth >= 1, shrink in (0, 1] */
    PARAMS_REFUSED(path_hard, par.path_easy - 1);
    PARAMS_REFUSED(path_grow, 0.5);
    PARAMS_REFUSED(path_grow, NAN);
    PARAMS_REFUSED(path_shrink, 0);
    PARAMS_REFUSED(path_shrink, NAN);
#undef PARAMS_REFUSED
    /* a pressure condition in a dry model, and a non-corner pressure */
    upfem_params_default(&par);
    par.dry = 1;
    upfem_elastic el = { 0 };
    upfem_model m = { 0 };
    CHECK(upfem_elastic_init(&el, 4, 1e9, 0.2, 0.3, NULL, NULL) == UPFEM_OK);
    CHECK(upfem_model_init(&m, &good, &par, upfem_elastic_material(&el), NULL) == UPFEM_OK);
    CHECK(upfem_model_fix(&m, 0, 2, 0.0, &err) == UPFEM_ERR_BAD_ARG);
    NOTE("%s", err.message);
    CHECK(upfem_model_fix(&m, 0, 0, NAN, &err) == UPFEM_ERR_BAD_ARG);
    CHECK(upfem_model_fix(&m, 99, 0, 0.0, &err) == UPFEM_ERR_BAD_ARG);
    /* singular constraints: nothing fixed but one node, a mechanism is left */
    CHECK(upfem_model_fix(&m, 0, 0, 0.0, NULL) == UPFEM_OK);
    CHECK(upfem_model_fix(&m, 0, 1, 0.0, NULL) == UPFEM_OK);
    double u_before[16];
    memcpy(u_before, m.u, sizeof u_before);
    upfem_status st = upfem_model_step(&m, 1.0, &err);
    NOTE("%s: %s", upfem_status_name(st), err.message);
    CHECK(st == UPFEM_ERR_SINGULAR);
    CHECK(memcmp(u_before, m.u, sizeof u_before) == 0);
    upfem_model_free(&m);
    /* wet model: pressure on a mid-side node has no unknown; NaN step */
    par.dry = 0;
    CHECK(upfem_model_init(&m, &good, &par, upfem_elastic_material(&el), NULL) == UPFEM_OK);
    CHECK(upfem_model_fix(&m, good.conn[4], 2, 0.0, &err) == UPFEM_ERR_BAD_ARG);
    NOTE("%s", err.message);
    CHECK(upfem_model_step(&m, NAN, &err) == UPFEM_ERR_BAD_ARG);
    CHECK(upfem_model_step(&m, -1.0, &err) == UPFEM_ERR_BAD_ARG);
    upfem_model_free(&m);
    /* a material that returns NaN is caught and named */
    upfem_elastic_free(&el);
    CHECK(upfem_elastic_init(&el, 4, 1e9, 0.2, 0.3, NULL, NULL) == UPFEM_OK);
    el.stress0[2] = NAN;
    st = upfem_model_init(&m, &good, &par, upfem_elastic_material(&el), &err);
    NOTE("%s: %s", upfem_status_name(st), err.message);
    CHECK(st == UPFEM_ERR_MATERIAL);
    CHECK(m.u == NULL);
    upfem_elastic_free(&el);
    upfem_mesh_free(&good);
    CHECK(strcmp(upfem_status_name(UPFEM_ERR_SINGULAR), "UPFEM_ERR_SINGULAR") == 0);
    return 0;
}

static int test_upfem_writers(void)
{
    upfem_poro_problem a;
    CHECK(mandel_init(&a, 2, 2, UPFEM_SOLVER_BANDED) == 0);
    CHECK(upfem_model_step(&a.model, 0.0, NULL) == UPFEM_OK);
    double extra[16];
    for (int g = 0; g < 16; g++) extra[g] = g;
    upfem_field f = { "index", 1, extra };
    char vtk[] = "/tmp/upfem_test_XXXXXX";
    int fd = mkstemp(vtk);
    CHECK(fd >= 0);
    close(fd);
    CHECK(upfem_write_vtk(&a.model, vtk, 1, &f, NULL) == UPFEM_OK);
    FILE *in = fopen(vtk, "r");
    CHECK(in != NULL);
    char line[256];
    int n_points = -1, n_cells = -1, n_lines = 0, found_index = 0;
    while (fgets(line, sizeof line, in)) {
        n_lines++;
        sscanf(line, "POINTS %d", &n_points);
        sscanf(line, "CELLS %d", &n_cells);
        if (strncmp(line, "SCALARS index", 13) == 0) found_index = 1;
    }
    fclose(in);
    NOTE("VTK: %d points, %d cells, %d lines", n_points, n_cells, n_lines);
    CHECK(n_points == a.mesh.n_nodes + a.mesh.n_elems);
    CHECK(n_cells == 4 * a.mesh.n_elems);
    CHECK(found_index);
    CHECK(upfem_write_points_csv(&a.model, vtk, 1, &f, NULL) == UPFEM_OK);
    in = fopen(vtk, "r");
    CHECK(in != NULL);
    n_lines = 0;
    double p_sum = 0;
    CHECK(fgets(line, sizeof line, in) != NULL);
    CHECK(strstr(line, "s11") && strstr(line, "index"));
    while (fgets(line, sizeof line, in)) {
        int g, e;
        double x, y, s11, s22, s12, e11, e22, e12, p;
        if (sscanf(line, "%d,%d,%lf,%lf,%lf,%lf,%lf,%lf,%lf,%lf,%lf", &g, &e, &x, &y, &s11, &s22, &s12, &e11, &e22, &e12, &p) == 11) {
            CHECK(g == n_lines);
            p_sum += p;
        }
        n_lines++;
    }
    fclose(in);
    CHECK(n_lines == a.model.n_points);
    double p_want = 0;
    for (int g = 0; g < a.model.n_points; g++) p_want += upfem_model_point_pressure(&a.model, g);
    CHECK_REL(p_sum, p_want, 1e-8);
    upfem_field bad = { "has space", 1, extra };
    upfem_error err;
    CHECK(upfem_write_vtk(&a.model, vtk, 1, &bad, &err) == UPFEM_ERR_BAD_ARG);
    CHECK(upfem_write_vtk(&a.model, "/nonexistent/dir/x.vtk", 0, NULL, &err) == UPFEM_ERR_IO);
    remove(vtk);
    upfem_poro_problem_free(&a);
    return 0;
}


/* One unit-square element held at the bottom (one corner also sideways) and pushed down on
   top by a total force through a tie of the top nodes. */
static int square_under_force(upfem_model *m, const upfem_mesh *mesh, double force)
{
    int nodes[8];
    int n = hold_bottom_find_top(m, mesh, 1.0, nodes, 8);
    CHECK(n > 0);
    int tie;
    CHECK(upfem_model_add_tie(m, n, nodes, 1, &tie, NULL) == UPFEM_OK);
    CHECK(upfem_model_set_tie_force(m, tie, force, NULL) == UPFEM_OK);
    return 0;
}

/* A material whose compressive stress jumps up by 0.5 MPa where the axial strain passes
   -1e-3: a load between E 1e-3 and E 1e-3 + 0.5 MPa has no equilibrium, so Newton cannot
   reach the tolerance. */
typedef struct jumpy {
    upfem_elastic el;
    double threshold;
} jumpy;

static upfem_status jumpy_trial(void *user, int n, const double *grad_du, double dt, double *stress, double *tangent,
                                double *porosity, upfem_error *err)
{
    jumpy *j = (jumpy *)user;
    upfem_status st = upfem_elastic_material(&j->el).trial(&j->el, n, grad_du, dt, stress, tangent, porosity, err);
    for (int g = 0; g < n && !st; g++)
        if (j->el.strain_trial[4 * g + 3] < -j->threshold) stress[4 * g + 3] -= 0.5e6;
    return st;
}

static upfem_status jumpy_commit(void *user, int n, upfem_error *err)
{
    jumpy *j = (jumpy *)user;
    return upfem_elastic_material(&j->el).commit(&j->el, n, err);
}

/* The dry unit square of square_under_force at 1.25 MPa with material mat (user j, whose
   elastic part is made here), 8 iterations a try. */
static int jumpy_square(upfem_model *m, upfem_mesh *mesh, upfem_params *par, int max_cuts, int accept,
                        double accept_within, jumpy *j, upfem_material mat)
{
    CHECK(upfem_mesh_rectangle(mesh, 1.0, 1.0, 1, 1, NULL) == UPFEM_OK);
    upfem_params_default(par);
    par->dry = 1;
    par->max_cuts = max_cuts;
    par->max_iterations = 8;
    par->accept_unconverged = accept;
    par->accept_within = accept_within;
    CHECK(upfem_elastic_init(&j->el, 4, 1e9, 0.0, 0.3, NULL, NULL) == UPFEM_OK);
    CHECK(upfem_model_init(m, mesh, par, mat, NULL) == UPFEM_OK);
    CHECK(square_under_force(m, mesh, -1.25e6) == 0);
    return 0;
}

static int test_upfem_accept_unconverged(void)
{
    for (int accept = 0; accept <= 1; accept++) {
        upfem_mesh mesh = { 0 };
        upfem_params par;
        jumpy j = { { 0 }, 1e-3 };
        upfem_model m = { 0 };
        upfem_material mat = { .trial = jumpy_trial, .commit = jumpy_commit, .user = &j };
        CHECK(jumpy_square(&m, &mesh, &par, 2, accept, 0, &j, mat) == 0);
        upfem_error err;
        upfem_status st = upfem_model_step(&m, 1.0, &err);
        if (!accept) {
            NOTE("without acceptance: %s: %s", upfem_status_name(st), err.message);
            CHECK(st == UPFEM_ERR_NOT_CONVERGED);
            CHECK(m.step_count == 0);
        } else {
            NOTE("with acceptance: %s, converged %d, %d unconverged sub-steps, force residual %.3g", upfem_status_name(st),
                 m.last.converged, m.last.unconverged, m.last.res_force);
            CHECK(st == UPFEM_OK);
            CHECK(m.last.converged == 0 && m.last.unconverged > 0);
            CHECK(m.last.res_force > par.tol_force);
            CHECK(m.step_count == 1);
        }
        upfem_model_free(&m);
        upfem_elastic_free(&j.el);
        upfem_mesh_free(&mesh);
    }
    return 0;
}

/* accept_within: the same jumpy step is committed when its best iterate lies within the
   factor of the tolerance, and fails (nothing committed) when it lies beyond. */
static int test_upfem_accept_within(void)
{
    double best = 0;
    for (int pass = 0; pass < 3; pass++) {
        upfem_mesh mesh = { 0 };
        upfem_params par;
        jumpy j = { { 0 }, 1e-3 };
        upfem_model m = { 0 };
        upfem_material mat = { .trial = jumpy_trial, .commit = jumpy_commit, .user = &j };
        /* pass 0: any residual, to learn the best iterate's; 1: a limit just above it; 2: just below */
        double within = pass == 0 ? 0 : pass == 1 ? 1.01 * best / 1e-8 : 0.99 * best / 1e-8;
        CHECK(jumpy_square(&m, &mesh, &par, 2, 1, within, &j, mat) == 0);
        CHECK(par.tol_force == 1e-8);
        upfem_error err;
        upfem_status st = upfem_model_step(&m, 1.0, &err);
        if (pass == 0) {
            CHECK(st == UPFEM_OK && m.last.unconverged > 0);
            best = m.last.res_force;
            NOTE("best iterate's force residual %.3g, %.3g times the tolerance", best, best / par.tol_force);
            CHECK(best > par.tol_force);
        } else if (pass == 1) {
            CHECK(st == UPFEM_OK && m.step_count == 1 && m.last.unconverged > 0);
            CHECK(m.last.res_force == best);
        } else {
            NOTE("beyond accept_within: %s: %s", upfem_status_name(st), err.message);
            CHECK(st == UPFEM_ERR_NOT_CONVERGED);
            CHECK(m.step_count == 0);
            CHECK(strstr(err.message, "accept_within") != NULL);
            CHECK(m.time < 1.0); /* the sub-steps before the refused one stay, the step is not done */
            /* the residual the try saw beside the one evaluated again: the same for this
               material without a history, and that of the best iterate, not the last */
            double again, seen;
            const char *r = strstr(err.message, "force residual ");
            CHECK(r && sscanf(r, "force residual %lf (%lf when the try reached it)", &again, &seen) == 2);
            CHECK(fabs(again - best) <= 5e-3 * best && fabs(seen - best) <= 5e-3 * best); /* 3 digits */
        }
        upfem_model_free(&m);
        upfem_elastic_free(&j.el);
        upfem_mesh_free(&mesh);
    }
    double bad[] = { 0.5, -1, NAN, INFINITY };
    for (int k = 0; k < 4; k++) {
        upfem_params par;
        upfem_params_default(&par);
        par.accept_within = bad[k];
        upfem_error err;
        CHECK(upfem_params_check(&par, &err) == UPFEM_ERR_BAD_ARG);
        CHECK(strstr(err.message, "accept_within") != NULL);
    }
    return 0;
}

/* The jumpy material with a history: every trial at an increment other than its last one's
   moves its answer on by drift (Pa, on sigma_22), as a cell that settles on from its last
   trial would; asked for the same increment again it answers as before. With keep, it has
   mark and restore. */
typedef struct drifting {
    jumpy j; /* first: the jumpy trial and commit take a drifting as their jumpy */
    double drift, last[16], last_mark[16];
    int count, count_mark, marks, restores;
} drifting;

static upfem_status drifting_trial(void *user, int n, const double *grad_du, double dt, double *stress,
                                   double *tangent, double *porosity, upfem_error *err)
{
    drifting *d = (drifting *)user;
    upfem_status st = jumpy_trial(&d->j, n, grad_du, dt, stress, tangent, porosity, err);
    if (memcmp(d->last, grad_du, sizeof(double) * 4 * (size_t)n)) {
        d->count++;
        memcpy(d->last, grad_du, sizeof(double) * 4 * (size_t)n);
    }
    for (int g = 0; g < n && !st; g++) stress[4 * g + 3] -= d->drift * d->count;
    return st;
}

static upfem_status drifting_commit(void *user, int n, upfem_error *err)
{
    drifting *d = (drifting *)user;
    d->count = 0;
    memset(d->last, 0, sizeof d->last);
    return jumpy_commit(&d->j, n, err);
}

static upfem_status drifting_mark(void *user, upfem_error *err)
{
    drifting *d = (drifting *)user;
    (void)err;
    d->count_mark = d->count;
    memcpy(d->last_mark, d->last, sizeof d->last);
    d->marks++;
    return UPFEM_OK;
}

static void drifting_restore(void *user)
{
    drifting *d = (drifting *)user;
    d->count = d->count_mark;
    memcpy(d->last, d->last_mark, sizeof d->last);
    d->restores++;
}

/* The best iterate committed is the one the try reached: with mark and restore the material
   is put back there before the iterate is evaluated again, and answers it as before; without
   them a material with a history answers it from where the later trials left it. Seen in
   accept_within's message (1: any unconverged best iterate is refused), which gives both. */
static int test_upfem_accept_best_restored(void)
{
    double gap[2];
    for (int keep = 0; keep < 2; keep++) {
        upfem_mesh mesh = { 0 };
        upfem_params par;
        drifting d;
        memset(&d, 0, sizeof d);
        d.j.threshold = 1e-3;
        d.drift = 1e4;
        upfem_model m = { 0 };
        upfem_material mat = { .trial = drifting_trial, .commit = drifting_commit, .user = &d };
        if (keep) {
            mat.mark = drifting_mark;
            mat.restore = drifting_restore;
        }
        CHECK(jumpy_square(&m, &mesh, &par, 0, 1, 1.0, &d.j, mat) == 0);
        upfem_error err;
        CHECK(upfem_model_step(&m, 1.0, &err) == UPFEM_ERR_NOT_CONVERGED);
        double again, seen;
        const char *r = strstr(err.message, "force residual ");
        CHECK(r && sscanf(r, "force residual %lf (%lf when the try reached it)", &again, &seen) == 2);
        gap[keep] = fabs(again - seen) / seen;
        NOTE("%s: the best iterate's force residual %.4g evaluated again, %.4g when the try reached it; %d marks, %d "
             "restores", keep ? "mark and restore" : "without them", again, seen, d.marks, d.restores);
        CHECK(keep ? d.marks >= 1 && d.restores == 1 : d.marks == 0 && d.restores == 0);
        upfem_model_free(&m);
        upfem_elastic_free(&d.j.el);
        upfem_mesh_free(&mesh);
    }
    CHECK(gap[0] > 1e-2 && gap[1] <= 5e-3); /* 3 digits in the message */
    return 0;
}

/* The jumpy material that also refuses the fail_at-th trial of every try and the
   UPFEM__BACKTRACKS after it (a wild correction it cannot take, as a DEM cell driven past
   its overlap limit, and every halving of it). With acceptance the final try ends at its
   best iterate, evaluated again, instead of failing the step. */
typedef struct fragile {
    jumpy j;
    int fail_at, trials, refused;
} fragile;

static upfem_status fragile_trial(void *user, int n, const double *grad_du, double dt, double *stress, double *tangent,
                                  double *porosity, upfem_error *err)
{
    fragile *f = (fragile *)user;
    if (++f->trials >= f->fail_at && f->trials <= f->fail_at + UPFEM__BACKTRACKS) {
        f->refused++;
        if (err) {
            err->code = UPFEM_ERR_MATERIAL;
            snprintf(err->message, sizeof err->message, "trial %d refused", f->trials);
        }
        return UPFEM_ERR_MATERIAL;
    }
    return jumpy_trial(&f->j, n, grad_du, dt, stress, tangent, porosity, err);
}

static upfem_status fragile_commit(void *user, int n, upfem_error *err)
{
    fragile *f = (fragile *)user;
    return jumpy_commit(&f->j, n, err);
}

static void fragile_begin(void *user) { ((fragile *)user)->trials = 0; }

static int test_upfem_accept_material_failure(void)
{
    for (int accept = 0; accept <= 1; accept++) {
        upfem_mesh mesh = { 0 };
        upfem_params par;
        fragile f = { { { 0 }, 1e-3 }, 4, 0, 0 };
        upfem_model m = { 0 };
        upfem_material mat = { .trial = fragile_trial, .commit = fragile_commit, .user = &f, .begin = fragile_begin };
        CHECK(jumpy_square(&m, &mesh, &par, 1, accept, 0, &f.j, mat) == 0);
        f.refused = 0;
        upfem_error err;
        err.message[0] = 0;
        upfem_status st = upfem_model_step(&m, 1.0, &err);
        NOTE("%s acceptance: %s (%s), %d trials refused, converged %d, %d unconverged sub-steps, force residual %.3g",
             accept ? "with" : "without", upfem_status_name(st), err.message, f.refused, m.last.converged,
             m.last.unconverged, m.last.res_force);
        CHECK(f.refused == 2 * (1 + UPFEM__BACKTRACKS)); /* the first try and the cut one */
        CHECK(m.last.backtracks == 2 * UPFEM__BACKTRACKS);
        if (!accept) {
            CHECK(st == UPFEM_ERR_MATERIAL);
            CHECK(m.step_count == 0);
        } else {
            CHECK(st == UPFEM_OK);
            CHECK(m.last.converged == 0 && m.last.unconverged == 1);
            CHECK(isfinite(m.last.res_force) && m.last.res_force > par.tol_force);
            CHECK(m.step_count == 1);
            /* the committed strain is an iterate the material answered: finite, compressive */
            CHECK(isfinite(f.j.el.strain[3]) && f.j.el.strain[3] < 0);
        }
        upfem_model_free(&m);
        upfem_elastic_free(&f.j.el);
        upfem_mesh_free(&mesh);
    }
    return 0;
}

/* An elastic material whose points 4-7 (the second element) lose all their stiffness when
   told (lost): from then on they answer with the last committed stress and a zero tangent,
   as DEM cells that lost every contact. The nodes of that element alone are then held by
   nothing: the system is singular although the constraints were fine. */
typedef struct hollow {
    upfem_elastic el;
    int lost;
    double last[4 * 8], frozen[4 * 8];
} hollow;

static upfem_status hollow_trial(void *user, int n, const double *grad_du, double dt, double *stress, double *tangent,
                                 double *porosity, upfem_error *err)
{
    hollow *h = (hollow *)user;
    upfem_status st = upfem_elastic_material(&h->el).trial(&h->el, n, grad_du, dt, stress, tangent, porosity, err);
    for (int g = 4; g < 8 && g < n && !st && h->lost; g++) {
        for (int k = 0; k < 4; k++) stress[4 * g + k] = h->frozen[4 * g + k];
        for (int k = 0; k < 16; k++) tangent[16 * g + k] = 0;
    }
    if (!st) memcpy(h->last, stress, sizeof(double) * 4 * (size_t)(n < 8 ? n : 8));
    return st;
}

static upfem_status hollow_commit(void *user, int n, upfem_error *err)
{
    hollow *h = (hollow *)user;
    if (!h->lost) memcpy(h->frozen, h->last, sizeof h->frozen);
    return upfem_elastic_material(&h->el).commit(&h->el, n, err);
}

static int test_upfem_singular_material(void)
{
    for (int pass = 0; pass < 2; pass++) {
        upfem_mesh mesh = { 0 };
        upfem_params par;
        upfem_model m = { 0 };
        hollow h;
        memset(&h, 0, sizeof h);
        upfem_params_default(&par);
        par.dry = 1;
        CHECK(upfem_elastic_init(&h.el, 8, 1e9, 0.3, 0.0, NULL, NULL) == UPFEM_OK);
        upfem_material mat = { .trial = hollow_trial, .commit = hollow_commit, .user = &h };
        int tie;
        CHECK(upfem_mesh_rectangle(&mesh, 1.0, 1.0, 2, 1, NULL) == UPFEM_OK);
        CHECK(upfem_model_init(&m, &mesh, &par, mat, NULL) == UPFEM_OK);
        upfem_error err;
        if (pass == 1) {
            /* the top loaded, the bottom not held: singular from the first solve, and refused
               as before */
            int nodes[16];
            int n = upfem_mesh_nodes_where(&mesh, 1, 1.0, 1e-12, nodes, 16);
            CHECK(n > 0);
            CHECK(upfem_model_add_tie(&m, n, nodes, 1, &tie, NULL) == UPFEM_OK);
            CHECK(upfem_model_set_tie_force(&m, tie, -1e6, NULL) == UPFEM_OK);
            upfem_status st = upfem_model_step(&m, 1.0, &err);
            NOTE("unconstrained: %s: %s", upfem_status_name(st), err.message);
            CHECK(st == UPFEM_ERR_SINGULAR && strstr(err.message, "rigid-body mode") && m.n_regularised == 0);
        } else {
            int nodes[16];
            int n = hold_bottom_find_top(&m, &mesh, 1.0, nodes, 16);
            CHECK(n > 0);
            CHECK(upfem_model_add_tie(&m, n, nodes, 1, &tie, NULL) == UPFEM_OK);
            CHECK(upfem_model_set_tie_force(&m, tie, -1e6, NULL) == UPFEM_OK);
            upfem_status st1 = upfem_model_step(&m, 1.0, &err);
            if (st1) NOTE("first step: %s", err.message);
            CHECK(st1 == UPFEM_OK && m.last.converged && m.n_regularised == 0);
            double u1[3 * 32];
            CHECK(3 * m.n_nodes <= 3 * 32);
            memcpy(u1, m.u, sizeof(double) * 2 * (size_t)m.n_nodes);
            /* the second element loses its stiffness: more load goes to the first alone */
            h.lost = 1;
            CHECK(upfem_model_set_tie_force(&m, tie, -1.5e6, NULL) == UPFEM_OK);
            upfem_status st = upfem_model_step(&m, 1.0, &err);
            double moved = 0;
            for (int k = 0; k < 2 * m.n_nodes; k++) moved = fmax(moved, fabs(m.u[k] - u1[k]));
            NOTE("second element without stiffness: %s, %d iterations, force residual %.2g, %lld regularised solves, "
                 "largest displacement change %.3g m", upfem_status_name(st), m.last.iterations, m.last.res_force,
                 m.n_regularised, moved);
            if (st) NOTE("%s", err.message);
            CHECK(st == UPFEM_OK && m.last.converged && m.n_regularised >= 1);
            CHECK(m.last.res_force <= par.tol_force && moved > 0 && moved < 1e-2);
        }
        upfem_model_free(&m);
        upfem_elastic_free(&h.el);
        upfem_mesh_free(&mesh);
    }
    return 0;
}

/* The same loss of stiffness across a resume: the run saved after a step whose system was
   regularised (the committed tangent of the second element is zero), so the first solve
   after the restore is singular. The restored state's constraints were solved before it
   was saved, so that system is the material's and is regularised, as in the run that was not
   stopped; a model that never solved and meets a singular system in its first solve is
   refused. */
static int test_upfem_singular_after_restore(void)
{
    upfem_mesh mesh = { 0 };
    upfem_params par;
    hollow h[3]; /* the material of each model: uninterrupted, restored, never solved */
    upfem_model m[3];
    int tie[3], nodes[16];
    upfem_error err;
    upfem_params_default(&par);
    par.dry = 1;
    CHECK(upfem_mesh_rectangle(&mesh, 1.0, 1.0, 2, 1, NULL) == UPFEM_OK);
    for (int k = 0; k < 3; k++) {
        memset(&h[k], 0, sizeof h[k]);
        memset(&m[k], 0, sizeof m[k]);
        CHECK(upfem_elastic_init(&h[k].el, 8, 1e9, 0.3, 0.0, NULL, NULL) == UPFEM_OK);
        h[k].lost = k == 2; /* before init, which asks the material for its first tangent */
        upfem_material mat = { .trial = hollow_trial, .commit = hollow_commit, .user = &h[k] };
        CHECK(upfem_model_init(&m[k], &mesh, &par, mat, NULL) == UPFEM_OK);
        int n = hold_bottom_find_top(&m[k], &mesh, 1.0, nodes, 16);
        CHECK(n > 0);
        CHECK(upfem_model_add_tie(&m[k], n, nodes, 1, &tie[k], NULL) == UPFEM_OK);
        CHECK(upfem_model_set_tie_force(&m[k], tie[k], -1e6, NULL) == UPFEM_OK);
    }
    CHECK(upfem_model_step(&m[0], 1.0, &err) == UPFEM_OK && m[0].last.converged);
    h[0].lost = 1;
    CHECK(upfem_model_set_tie_force(&m[0], tie[0], -1.5e6, NULL) == UPFEM_OK);
    CHECK(upfem_model_step(&m[0], 1.0, &err) == UPFEM_OK && m[0].last.converged && m[0].n_regularised >= 1);
    /* the resume: the model's committed state through save and restore, the material's copied */
    size_t size = 0;
    CHECK(upfem_model_save(&m[0], NULL, 0, &size, NULL) == UPFEM_OK && size > 0);
    void *buf = malloc(size);
    CHECK(buf != NULL);
    CHECK(upfem_model_save(&m[0], buf, size, &size, NULL) == UPFEM_OK);
    CHECK(upfem_model_restore(&m[1], buf, size, &err) == UPFEM_OK);
    free(buf);
    memcpy(h[1].el.strain, h[0].el.strain, sizeof(double) * 4 * 8);
    memcpy(h[1].frozen, h[0].frozen, sizeof h[1].frozen);
    h[1].lost = 1;
    long long before = m[0].n_regularised;
    for (int k = 0; k < 3; k++) CHECK(upfem_model_set_tie_force(&m[k], tie[k], -2e6, NULL) == UPFEM_OK);
    upfem_status st0 = upfem_model_step(&m[0], 1.0, &err);
    upfem_status st1 = upfem_model_step(&m[1], 1.0, &err);
    if (st1) NOTE("restored: %s", err.message);
    double differ = 0;
    for (int k = 0; k < 2 * m[0].n_nodes; k++) differ = fmax(differ, fabs(m[1].u[k] - m[0].u[k]));
    NOTE("third step: uninterrupted %s, %lld regularised solves; restored %s, %lld regularised solves, %d iterations, "
         "largest difference %.3g m", upfem_status_name(st0), m[0].n_regularised - before, upfem_status_name(st1),
         m[1].n_regularised, m[1].last.iterations, differ);
    CHECK(st0 == UPFEM_OK && st1 == UPFEM_OK && m[1].last.converged && m[1].n_regularised >= 1);
    CHECK(m[1].n_regularised == m[0].n_regularised - before && differ == 0);
    upfem_status st2 = upfem_model_step(&m[2], 1.0, &err);
    NOTE("never solved: %s: %s", upfem_status_name(st2), err.message);
    CHECK(st2 == UPFEM_ERR_SINGULAR && m[2].n_regularised == 0 && m[2].step_count == 0);
    for (int k = 0; k < 3; k++) {
        upfem_model_free(&m[k]);
        upfem_elastic_free(&h[k].el);
    }
    upfem_mesh_free(&mesh);
    return 0;
}

/* The picky material handing over half its stiffness, its limit 1.5 times the answer's
   largest strain, under a force: the predictor overshoots by two, is refused, and the
   halved correction is the answer. Without backtracking the step would need a cut. With
   tol_correction (passes 2 and 3) the halved predictor is the whole correction so far, not
   a small one: one more iteration, whose correction is, ends the step. */
static int test_upfem_backtrack_refused_trial(void)
{
    double u_unbounded[18] = { 0 }, largest = 0;
    int iterations[2] = { 0 };
    for (int pass = 0; pass < 4; pass++) {
        upfem_mesh mesh = { 0 };
        upfem_params par;
        upfem_model m = { 0 };
        picky pk = { { 0 }, pass % 2 == 0 ? INFINITY : 1.5 * largest, 0, 0.5, 0, 0.01 };
        CHECK(upfem_mesh_rectangle(&mesh, 1.0, 1.0, 1, 1, NULL) == UPFEM_OK);
        upfem_params_default(&par);
        par.dry = 1;
        par.relaxation = UPFEM_RELAX_ANDERSON;
        if (pass >= 2) par.tol_correction = 1e-6;
        CHECK(upfem_elastic_init(&pk.el, 4, 1e9, 0.0, 0.3, NULL, NULL) == UPFEM_OK);
        upfem_material mat = { .trial = picky_trial, .commit = picky_commit, .user = &pk };
        CHECK(upfem_model_init(&m, &mesh, &par, mat, NULL) == UPFEM_OK);
        CHECK(square_under_force(&m, &mesh, -1.25e6) == 0);
        upfem_error err;
        upfem_status st = upfem_model_step(&m, 1.0, &err);
        NOTE("bound %.3g, tol_correction %g: %s, %d iterations, %d refused, %d backtracks, converged %d, corrections u %.2g",
             pk.limit, par.tol_correction, upfem_status_name(st), m.last.iterations, pk.refused, m.last.backtracks,
             m.last.converged, m.last.corr_u);
        CHECK(st == UPFEM_OK && m.last.converged && m.last.cuts == 0);
        CHECK(2 * m.n_nodes <= 18);
        if (pass < 2) iterations[pass] = m.last.iterations;
        else {
            CHECK(pass == 2 ? m.last.iterations > iterations[0] : m.last.iterations == iterations[1] + 1);
            CHECK(m.last.corr_u <= par.tol_correction);
        }
        if (pass % 2 == 0) {
            CHECK(pk.refused == 0 && m.last.backtracks == 0);
            for (int k = 0; k < 2 * m.n_nodes && pass == 0; k++) u_unbounded[k] = m.u[k];
            for (int k = 0; k < 4 * m.n_points && pass == 0; k++) largest = fmax(largest, fabs(m.grad_u[k]));
            CHECK(largest > 0);
        } else {
            CHECK(pk.refused >= 1 && m.last.backtracks == pk.refused);
            CHECK(m.last.time_material >= pk.refuse_wait * pk.refused); /* the refused trials' time too */
            for (int k = 0; k < 2 * m.n_nodes; k++) CHECK_NEAR(m.u[k], u_unbounded[k], 1e-6 * fabs(u_unbounded[k]) + 1e-15);
        }
        upfem_model_free(&m);
        upfem_elastic_free(&pk.el);
        upfem_mesh_free(&mesh);
    }
    return 0;
}

/* A material that answers elastically but says its points are still settling for the first
   `settle_after - 1` trials after each begin: Newton must go on iterating until they settle,
   call begin once per try, and give up with a message naming them when they never settle. */
typedef struct settling {
    upfem_elastic el;
    int settle_after, trials, begins;
} settling;

static upfem_status settling_trial(void *user, int n, const double *grad_du, double dt, double *stress,
                                   double *tangent, double *porosity, upfem_error *err)
{
    settling *s = (settling *)user;
    s->trials++;
    return upfem_elastic_material(&s->el).trial(&s->el, n, grad_du, dt, stress, tangent, porosity, err);
}

static upfem_status settling_commit(void *user, int n, upfem_error *err)
{
    settling *s = (settling *)user;
    return upfem_elastic_material(&s->el).commit(&s->el, n, err);
}

static void settling_begin(void *user)
{
    settling *s = (settling *)user;
    s->trials = 0;
    s->begins++;
}

static int settling_unsettled(void *user)
{
    settling *s = (settling *)user;
    return s->settle_after > 0 && s->trials >= s->settle_after ? 0 : 4;
}

static int settling_run(int settle_after, int with_callbacks, upfem_status *st, int *iterations, int *begins,
                        int *unsettled, char *message)
{
    upfem_mesh mesh = { 0 };
    CHECK(upfem_mesh_rectangle(&mesh, 1.0, 1.0, 1, 1, NULL) == UPFEM_OK);
    upfem_params par;
    upfem_params_default(&par);
    par.dry = 1;
    par.max_cuts = 0;
    par.max_iterations = 8;
    settling s = { { 0 }, settle_after, 0, 0 };
    CHECK(upfem_elastic_init(&s.el, 4, 1e9, 0.0, 0.3, NULL, NULL) == UPFEM_OK);
    upfem_material mat = { .trial = settling_trial, .commit = settling_commit, .user = &s };
    if (with_callbacks) {
        mat.begin = settling_begin;
        mat.unsettled = settling_unsettled;
    }
    upfem_model m = { 0 };
    CHECK(upfem_model_init(&m, &mesh, &par, mat, NULL) == UPFEM_OK);
    CHECK(square_under_force(&m, &mesh, -1e6) == 0);
    int begins_at_init = s.begins;
    upfem_error err;
    err.message[0] = 0;
    *st = upfem_model_step(&m, 1.0, &err);
    *iterations = m.last.iterations;
    *begins = s.begins - begins_at_init;
    *unsettled = m.last.unsettled;
    snprintf(message, 512, "%s", err.message);
    if (with_callbacks) CHECK(begins_at_init == 1);
    upfem_model_free(&m);
    upfem_elastic_free(&s.el);
    upfem_mesh_free(&mesh);
    return 0;
}

static int test_upfem_settling_material(void)
{
    upfem_status st;
    int its_plain, its_settling, begins, unsettled;
    char msg[512];
    CHECK(settling_run(0, 0, &st, &its_plain, &begins, &unsettled, msg) == 0);
    CHECK(st == UPFEM_OK && unsettled == 0);
    CHECK(settling_run(3, 1, &st, &its_settling, &begins, &unsettled, msg) == 0);
    NOTE("linear material: %d iterations; settling after 3 trials: %d iterations, %d begin(s)", its_plain,
         its_settling, begins);
    CHECK(st == UPFEM_OK && unsettled == 0 && begins == 1);
    CHECK(its_settling == its_plain + 2);
    CHECK(settling_run(-1, 1, &st, &its_settling, &begins, &unsettled, msg) == 0);
    NOTE("never settling: %s: %s", upfem_status_name(st), msg);
    CHECK(st == UPFEM_ERR_NOT_CONVERGED && unsettled == 4);
    CHECK(strstr(msg, "4 material points still settling") != NULL);
    return 0;
}

/* Extremes of permeability, fluid stiffness and time step on the Terzaghi column: never a
   NaN; the undrained limit (k dt -> 0) gives the undrained pressure below the boundary
   layer (deeper than 0.7 H: 7 of 10 elements), and the drained limit (k dt large) the
   drained solution, p = 0 and the settlement q H / M, to within what one backward-Euler
   step leaves of the slowest mode, 1 / (1 + dt cv (pi/2H)^2). */
static int test_upfem_extremes(void)
{
    const double ks[4] = { 1e-25, 1e-15, 1e-10, 1e-5 }, kfs[3] = { 1e6, 2.2e9, 1e15 }, dts[3] = { 1e-6, 1.0, 1e6 };
    int runs = 0, undrained = 0, drained = 0;
    double worst_u = 0, worst_d = 0;
    for (int a = 0; a < 4; a++)
        for (int b = 0; b < 3; b++)
            for (int c = 0; c < 3; c++) {
                upfem_poro_problem pb;
                CHECK(column_init(&pb, 10, 1e7, 0.25, ks[a], kfs[b], 0.3, 1e5, 1, UPFEM_SOLVER_BANDED) == 0);
                upfem_error err;
                if (upfem_model_step(&pb.model, dts[c], &err)) {
                    printf("    k = %g, Kf = %g, dt = %g: %s\n", ks[a], kfs[b], dts[c], err.message);
                    return 1;
                }
                runs++;
                for (int i = 0; i < pb.mesh.n_nodes; i++)
                    CHECK(isfinite(pb.model.p[i]) && isfinite(pb.model.u[2 * i]) && isfinite(pb.model.u[2 * i + 1]));
                /* diffusion length of the step against the column */
                double len = sqrt(pb.cv * dts[c]), H = pb.spec.height;
                if (len < 0.01 * H) {
                    undrained++;
                    for (int i = 0; i < pb.mesh.n_nodes; i++)
                        if (pb.model.has_dof[3 * i + 2] && H - pb.mesh.xy[2 * i + 1] > 0.7 * H)
                            worst_u = fmax(worst_u, fabs(pb.model.p[i] - pb.p0) / pb.p0);
                }
                if (len > 100 * H) {
                    drained++;
                    double M = 1e7 * 0.75 / (1.25 * 0.5), settle = -1e5 * H / M;
                    double left = 1 / (1 + dts[c] * pb.cv * 2.4674011002723395 / (H * H)); /* (pi/2)^2 */
                    double e = 0;
                    for (int i = 0; i < pb.mesh.n_nodes; i++) {
                        if (pb.model.has_dof[3 * i + 2]) e = fmax(e, fabs(pb.model.p[i]) / 1e5);
                        if (fabs(pb.mesh.xy[2 * i + 1] - H) < 1e-12) e = fmax(e, fabs(pb.model.u[2 * i + 1] - settle) / fabs(settle));
                    }
                    worst_d = fmax(worst_d, e / (left + 1e-9));
                }
                upfem_poro_problem_free(&pb);
            }
    NOTE("%d runs over k 1e-25..1e-5 m^2, Kf 1e6..1e15 Pa, dt 1e-6..1e6 s: no NaN; %d undrained-limit runs within "
         "%.2g of p0 below 0.7 H; %d drained-limit runs: distance to the drained solution %.2f times one step's decay",
         runs, undrained, worst_u, drained, worst_d);
    CHECK(undrained >= 6 && drained >= 3);
    CHECK(worst_u < 1e-4);
    CHECK(worst_d < 2);
    return 0;
}

/* Steps in which nothing flows: impervious (k = 0, k tiny, no drained face), instantaneous
   (dt = 0, repeated), fully drained (dt huge) and held at steady state. Every step must
   converge without a cut, in at most 2 iterations since the problem is linear. Undrained
   cases keep the pressure of the load step (to 1e-10 p0: k = 1e-22 still lets a little
   flow), and that pressure is p0 away from a drained face (the deepest node of the
   column; the centre of Mandel's specimen, within its 10-element mesh's 2 %);
   drained cases reach p = 0 and the drained settlement (q H / M for Terzaghi, platen
   u_y = -(1 - nu^2) F b / (E a) for Mandel) to within what backward Euler leaves of the
   slowest mode, 1 / (1 + dt c (pi/2)^2 / L^2). */
typedef struct still_case {
    const char *name;
    int mandel, drained;  /* problem; Terzaghi: drained top */
    double k;             /* permeability (m^2) */
    double dt;            /* steps after the instantaneous load step (s) */
    int n_steps;
    int expect;           /* 0 = undrained, 1 = drained, 2 = p follows Terzaghi's closed form */
} still_case;

static int still_flow_case(const still_case *sc)
{
    upfem_poro_case pc;
    if (sc->mandel) upfem_mandel_default(&pc); else upfem_terzaghi_default(&pc);
    pc.permeability = sc->k;
    if (!sc->mandel) { pc.ny = 20; pc.drained = sc->drained; }
    upfem_poro_problem pb;
    upfem_error err;
    CHECK((sc->mandel ? upfem_mandel_init(&pb, &pc, &err) : upfem_terzaghi_init(&pb, &pc, &err)) == UPFEM_OK);
    int worst_it = 0, far = pb.centre_node; /* (0, 0): the column's bottom, Mandel's centre */
    double p_load[512];
    CHECK(pb.mesh.n_nodes <= 512);
    for (int s = 0; s <= sc->n_steps; s++) {
        upfem_status st = upfem_model_step(&pb.model, s == 0 ? 0.0 : sc->dt, &err);
        if (st) { printf("    %s: %s\n", sc->name, err.message); upfem_poro_problem_free(&pb); return 1; }
        CHECK(pb.model.last.converged && pb.model.last.cuts == 0);
        if (pb.model.last.iterations > worst_it) worst_it = pb.model.last.iterations;
        if (s == 0) memcpy(p_load, pb.model.p, sizeof(double) * (size_t)pb.mesh.n_nodes);
    }
    double L = sc->mandel ? pc.width : pc.height, t = pb.model.time;
    double left = 1 / (1 + sc->dt * pb.cv * 2.4674011002723395 / (L * L)); /* (pi/2)^2 */
    double e_p = 0, e_u = 0, e_far = fabs(pb.model.p[far] - pb.p0) / pb.p0;
    for (int i = 0; i < pb.mesh.n_nodes; i++) {
        if (!pb.model.has_dof[3 * i + 2]) continue;
        double want = sc->expect == 0 ? p_load[i] : 0.0;
        if (sc->expect == 2)
            want = upfem_terzaghi_pressure(pc.height - pb.mesh.xy[2 * i + 1], t, pc.height, pb.cv, pb.p0, 200);
        e_p = fmax(e_p, fabs(pb.model.p[i] - want) / pb.p0);
    }
    if (sc->expect == 1) {
        double E = pc.young, nu = pc.poisson, got, want;
        if (sc->mandel) {
            got = upfem_model_tie_value(&pb.model, pb.tie);
            want = -(1 - nu * nu) * pc.load * pc.height / (E * pc.width);
        } else {
            int top = -1;
            for (int i = 0; i < pb.mesh.n_nodes; i++)
                if (fabs(pb.mesh.xy[2 * i + 1] - pc.height) < 1e-12) top = i;
            got = pb.model.u[2 * top + 1];
            want = -pc.load * pc.height / (E * (1 - nu) / ((1 + nu) * (1 - 2 * nu)));
        }
        e_u = fabs(got - want) / fabs(want);
    }
    if (sc->expect == 0)
        NOTE("%-40s %2d steps, <= %d iterations; p moved by %.2g p0 after the load step, far node %.2g p0 off p0",
             sc->name, sc->n_steps + 1, worst_it, e_p, e_far);
    else
        NOTE("%-40s %2d steps, <= %d iterations; |p - %s|/p0 = %.2g, settlement error %.2g (one step leaves %.2g)",
             sc->name, sc->n_steps + 1, worst_it, sc->expect == 1 ? "0" : "closed form", e_p, e_u,
             sc->expect == 1 ? left : 0.0);
    upfem_poro_problem_free(&pb);
    CHECK(worst_it <= 2);
    if (sc->expect == 0) { CHECK(e_p < 1e-10); CHECK(e_far < (sc->mandel ? 0.02 : 1e-9)); }
    if (sc->expect == 1) { CHECK(e_p < 2 * left + 1e-12); CHECK(e_u < 2 * left + 1e-12); }
    if (sc->expect == 2) CHECK(e_p < 0.02);
    return 0;
}

static int test_upfem_still_flow(void)
{
    const still_case cases[] = {
        { "terzaghi k = 0", 0, 1, 0.0, 1e-3, 5, 0 },
        { "terzaghi k = 1e-30", 0, 1, 1e-30, 1e-3, 5, 0 },
        { "terzaghi k = 1e-22", 0, 1, 1e-22, 1e-3, 5, 0 },
        { "terzaghi dt = 0, three times", 0, 1, 1e-10, 0.0, 3, 0 },
        { "terzaghi dt = 1e9", 0, 1, 1e-10, 1e9, 3, 1 },
        { "terzaghi impervious, k = 1e-12, held 10 s", 0, 0, 1e-12, 1.0, 10, 0 },
        { "terzaghi to steady state, dt = 100 s", 0, 1, 1e-10, 100.0, 20, 2 },
        { "mandel k = 0", 1, 0, 0.0, 1.0, 5, 0 },
        { "mandel dt = 0, three times", 1, 0, 1e-12, 0.0, 3, 0 },
        { "mandel dt = 1e9", 1, 0, 1e-12, 1e9, 3, 1 },
    };
    int bad = 0;
    for (size_t c = 0; c < sizeof cases / sizeof cases[0]; c++) bad |= still_flow_case(&cases[c]);
    return bad;
}

/* A very permeable drained specimen (k = 65 m^2: the femdem scene with grain diameter
   1 m and tortuosity 1e-3), compressed through its top, drained sides: the pressure is
   1e-14 Pa, the parabola p(x) = alpha (-d eps_v / dt) x (W - x) / (2 kappa) of a uniform
   volumetric strain rate (nodally exact for linear pressure elements), twelve orders of
   magnitude below the 30 MPa stresses. A linear problem must still converge in one
   iteration per step, with that pressure to 1e-6: the coupled solve has to be accurate
   row by row, not only for the system as a whole. */
static int test_upfem_permeable_drained(void)
{
    const double W = 0.05, Hh = 0.1, s3 = 3e7, k = 65, mu = 8.9e-4, dt = 10;
    upfem_mesh mesh = { 0 };
    CHECK(upfem_mesh_rectangle(&mesh, W, Hh, 2, 4, NULL) == UPFEM_OK);
    upfem_params par;
    upfem_params_default(&par);
    par.permeability = k;
    par.fluid_viscosity = mu;
    par.thickness = 0.0067;
    const double s0[4] = { -s3, 0, 0, -s3 };
    upfem_elastic el = { 0 };
    upfem_model m = { 0 };
    CHECK(upfem_elastic_init(&el, 4 * mesh.n_elems, 3e10, 0.25, 0.15, s0, NULL) == UPFEM_OK);
    CHECK(upfem_model_init(&m, &mesh, &par, upfem_elastic_material(&el), NULL) == UPFEM_OK);
    int top[32], n_top = 0;
    for (int i = 0; i < mesh.n_nodes; i++) {
        double x = mesh.xy[2 * i], y = mesh.xy[2 * i + 1];
        if (fabs(x) < 1e-12 && fabs(y) < 1e-12) CHECK(upfem_model_fix(&m, i, 0, 0.0, NULL) == UPFEM_OK);
        if (fabs(y) < 1e-12) CHECK(upfem_model_fix(&m, i, 1, 0.0, NULL) == UPFEM_OK);
        if (fabs(y - Hh) < 1e-12) top[n_top++] = i;
        if ((fabs(x) < 1e-12 || fabs(x - W) < 1e-12) && m.has_dof[3 * i + 2]) CHECK(upfem_model_fix(&m, i, 2, 0.0, NULL) == UPFEM_OK);
    }
    int edges[16], n;
    n = upfem_mesh_edges_where(&mesh, 0, 0.0, 1e-12, edges, 16);
    CHECK(upfem_model_add_pressure(&m, n, edges, s3, NULL, NULL) == UPFEM_OK);
    n = upfem_mesh_edges_where(&mesh, 0, W, 1e-12, edges, 16);
    CHECK(upfem_model_add_pressure(&m, n, edges, s3, NULL, NULL) == UPFEM_OK);
    double worst = 0, p_mid = 0, want_mid = 0;
    int worst_it = 0;
    upfem_error err;
    for (int s = 1; s <= 3; s++) {
        CHECK(upfem_model_fix_nodes(&m, n_top, top, 1, -1e-5 * s, NULL) == UPFEM_OK);
        double ev0 = m.grad_u[0] + m.grad_u[3];
        if (upfem_model_step(&m, dt, &err)) { printf("    %s\n", err.message); return 1; }
        worst_it = m.last.iterations > worst_it ? m.last.iterations : worst_it;
        double rate = (m.grad_u[0] + m.grad_u[3] - ev0) / dt, kap = k / mu, e = 0;
        for (int i = 0; i < mesh.n_nodes; i++) {
            if (!m.has_dof[3 * i + 2]) continue;
            double x = mesh.xy[2 * i], want = -rate * x * (W - x) / (2 * kap);
            if (fabs(x - W / 2) < 1e-12) { p_mid = m.p[i]; want_mid = want; }
            e = fmax(e, fabs(m.p[i] - want));
        }
        worst = fmax(worst, e / fabs(want_mid));
    }
    NOTE("k = 65 m^2, 3 steps: at most %d iteration(s) per step; centre p = %.6g Pa (closed form %.6g), worst "
         "|p - closed form| = %.2g of it", worst_it, p_mid, want_mid, worst);
    CHECK(worst_it == 1);
    CHECK(worst < 1e-6);
    upfem_model_free(&m);
    upfem_elastic_free(&el);
    upfem_mesh_free(&mesh);
    return 0;
}

static const test_case upfem_tests[] = {
    { "upfem_patch", test_upfem_patch },
    { "upfem_terzaghi", test_upfem_terzaghi },
    { "upfem_terzaghi_time_order", test_upfem_terzaghi_time_order },
    { "upfem_undrained_exact", test_upfem_undrained_exact },
    { "upfem_tiny_dt_no_spurious_mode", test_upfem_tiny_dt_no_spurious_mode },
    { "upfem_mandel", test_upfem_mandel },
    { "upfem_dense_vs_banded", test_upfem_dense_vs_banded },
    { "upfem_rigid_platen_stress", test_upfem_rigid_platen_stress },
    { "upfem_gravity_hydrostatic", test_upfem_gravity_hydrostatic },
    { "upfem_step_cutting", test_upfem_step_cutting },
    { "upfem_accept_unconverged", test_upfem_accept_unconverged },
    { "upfem_accept_within", test_upfem_accept_within },
    { "upfem_accept_best_restored", test_upfem_accept_best_restored },
    { "upfem_accept_material_failure", test_upfem_accept_material_failure },
    { "upfem_backtrack_refused_trial", test_upfem_backtrack_refused_trial },
    { "upfem_singular_material", test_upfem_singular_material },
    { "upfem_singular_after_restore", test_upfem_singular_after_restore },
    { "upfem_path_snap_back", test_upfem_path_snap_back },
    { "upfem_path_clock", test_upfem_path_clock },
    { "upfem_path_snap_back_anderson", test_upfem_path_snap_back_anderson },
    { "upfem_path_stall", test_upfem_path_stall },
    { "upfem_path_arc_rule", test_upfem_path_arc_rule },
    { "upfem_path_past_target", test_upfem_path_past_target },
    { "upfem_path_kept_jump", test_upfem_path_kept_jump },
    { "upfem_path_then_cuts", test_upfem_path_then_cuts },
    { "upfem_path_residual_scale", test_upfem_path_residual_scale },
    { "upfem_anderson", test_upfem_anderson },
    { "upfem_line_search", test_upfem_line_search },
    { "upfem_settling_material", test_upfem_settling_material },
    { "upfem_loads_in_place", test_upfem_loads_in_place },
    { "upfem_checkpoint", test_upfem_checkpoint },
    { "upfem_extremes", test_upfem_extremes },
    { "upfem_still_flow", test_upfem_still_flow },
    { "upfem_permeable_drained", test_upfem_permeable_drained },
    { "upfem_bad_input", test_upfem_bad_input },
    { "upfem_writers", test_upfem_writers },
    { 0, 0 }
};
