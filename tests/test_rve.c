/* Tests of rve.h: the contact law against hand values, the cell against closed forms and
   invariants, the tangent against finite differences, images, threads and error paths.
   Small cells only (tens of discs); the 749-disc calibration lives in examples/. */
#include <stdlib.h>
#include <string.h>
#ifdef _OPENMP
#include <omp.h>
#endif

/* ---- helpers ------------------------------------------------------------------------- */

/* Two discs on a horizontal line in a 10 mm cell: i at (5 mm, 5 mm), j at distance d. */
static int rvet_two_discs(rve_cell *c, const rve_params *p, double r1, double r2, double d,
                          int listed, int bonded)
{
    double h[4] = { 10e-3, 0, 0, 10e-3 };
    double x[2] = { 5e-3, 5e-3 + d }, y[2] = { 5e-3, 5e-3 }, r[2] = { r1, r2 };
    int ci[1] = { 0 }, cj[1] = { 1 }, cb[1] = { bonded };
    rve_error e;
    rve_status st = rve_cell_init_discs(c, p, h, 2, x, y, r, listed, ci, cj, cb, &e);
    if (st) NOTE("init_discs: %s", e.message);
    return st != RVE_OK;
}

/* A copy of the pair (i, j) of the cell's list (which keeps one array per field); NULL
   when absent. The copies rotate through four slots, so a test may hold a few at once. */
static const rve_pair *rvet_pair(const rve_cell *c, int i, int j)
{
    static rve_pair slot[4];
    static int next;
    for (int k = 0; k < c->s.n_pairs; k++)
        if (c->pair.i[k] == i && c->pair.j[k] == j) {
            rve_pair *q = &slot[next++ % 4];
            rve__pair_get(&c->pair, k, q);
            return q;
        }
    return NULL;
}

/* Triangular lattice of equal touching discs (spacing 2r), nx by ny sites (ny even), every
   nearest-neighbour pair listed as a bond. */
static int rvet_lattice(rve_cell *c, const rve_params *p, int nx, int ny, double r)
{
    int n = nx * ny;
    double d = 2.0 * r, h[4] = { nx * d, 0, 0, ny * d * sqrt(3.0) / 2.0 };
    double *x = malloc(sizeof(double) * 3 * (size_t)n);
    int *ci = malloc(sizeof(int) * 9 * (size_t)n);
    if (!x || !ci) { free(x); free(ci); return 1; }
    double *y = x + n, *rr = y + n;
    int *cj = ci + 3 * n, *cb = cj + 3 * n, m = 0;
    for (int b = 0; b < ny; b++)
        for (int a = 0; a < nx; a++) {
            int i = b * nx + a;
            x[i] = (a + 0.5 * (b % 2) + 0.25) * d;
            y[i] = (b + 0.5) * d * sqrt(3.0) / 2.0;
            rr[i] = r;
            int up = (b + 1) % ny, ul = b % 2 ? a : (a + nx - 1) % nx, ur = b % 2 ? (a + 1) % nx : a;
            int nb[3] = { b * nx + (a + 1) % nx, up * nx + ul, up * nx + ur };
            for (int k = 0; k < 3; k++) { ci[m] = i; cj[m] = nb[k]; cb[m] = 1; m++; }
        }
    rve_error e;
    rve_status st = rve_cell_init_discs(c, p, h, n, x, y, rr, m, ci, cj, cb, &e);
    if (st) NOTE("lattice: %s", e.message);
    free(x);
    free(ci);
    return st != RVE_OK;
}

/* Closed-form Lame moduli of the bonded hexagonal lattice of discs of radius r. */
static void rvet_lattice_moduli(const rve_params *p, double r, double *lam, double *mu)
{
    double kn = p->contact_modulus * r, ks = p->stiffness_ratio * kn, t = p->thickness;
    *lam = sqrt(3.0) / 4 * (kn - ks) / t;
    *mu = sqrt(3.0) / 4 * (kn + ks) / t;
}

/* One DEM step of the affine strain eps on a stress-free lattice: the cell's stress in s,
   the closed form in want. */
static int rvet_lattice_strain(rve_cell *c, const rve_params *p, double r, const double eps[4], double s[4],
                               double want[4])
{
    if (rve_cell_deform(c, eps, 1, NULL) != RVE_OK) return 1;
    double lam, mu, tr = eps[0] + eps[3];
    rvet_lattice_moduli(p, r, &lam, &mu);
    rve_cell_stress(c, s);
    want[0] = lam * tr + 2 * mu * eps[0];
    want[1] = 2 * mu * eps[1];
    want[2] = 2 * mu * eps[2];
    want[3] = lam * tr + 2 * mu * eps[3];
    return 0;
}

/* A small prepared packing (the paper's recipe at reduced size). */
static int rvet_small_cell(rve_cell *c, uint64_t seed, int n_particles, double confinement)
{
    rve_params p;
    rve_params_default(&p);
    p.seed = seed;
    p.n_particles = n_particles;
    p.n_large = 2;
    p.confinement = confinement;
    rve_error e;
    rve_status st = rve_cell_prepare(c, &p, &e);
    if (st) NOTE("prepare: %s", e.message);
    return st != RVE_OK;
}

static unsigned char *rvet_image(const rve_cell *c, size_t *size)
{
    size_t n = 0;
    if (rve_cell_save(c, NULL, 0, &n, NULL)) return NULL;
    unsigned char *b = malloc(n);
    if (b && rve_cell_save(c, b, n, &n, NULL)) { free(b); return NULL; }
    *size = n;
    return b;
}

/* 1 when the two cells' images are byte-identical. */
static int rvet_same(const rve_cell *a, const rve_cell *b)
{
    size_t na = 0, nb = 0;
    unsigned char *ia = rvet_image(a, &na), *ib = rvet_image(b, &nb);
    int same = ia && ib && na == nb && memcmp(ia, ib, na) == 0;
    free(ia);
    free(ib);
    return same;
}

/* ---- contact law --------------------------------------------------------------------- */

static int test_rve_two_disc_normal(void)
{
    rve_params p;
    rve_params_default(&p);
    rve_cell c = { 0 };
    double r1 = 0.2e-3, r2 = 0.3e-3, ov = 1e-6, d = r1 + r2 - ov;
    CHECK(!rvet_two_discs(&c, &p, r1, r2, d, 0, 0));
    double kn = p.contact_modulus * 2 * r1 * r2 / (r1 + r2); /* Table 1 */
    const rve_pair *q = rvet_pair(&c, 0, 1);
    CHECK(q && q->state == 1);
    CHECK_REL(q->kn, kn, 1e-15);
    CHECK_REL(q->kt, p.stiffness_ratio * kn, 1e-15);
    CHECK_REL(q->fn, kn * ov, 1e-9);
    CHECK_REL(c.fx[1], kn * ov, 1e-9); /* j pushed away along +x */
    CHECK_REL(c.fx[0], -kn * ov, 1e-9);
    CHECK_NEAR(c.fy[0], 0, 1e-12);
    /* Love-Weber, tension positive: sigma11 = -(1/V) f_x l_x with f on j */
    double V = 10e-3 * 10e-3 * p.thickness, s[4];
    rve_cell_stress(&c, s);
    CHECK_REL(s[0], -kn * ov * d / V, 1e-9);
    CHECK_NEAR(s[3], 0, 1e-9 * fabs(s[0]));
    NOTE("k_n = %.6g N/m, F_n = %.6g N, sigma11 = %.6g Pa", kn, q->fn, s[0]);
    /* discs apart: no contact, no force */
    CHECK(!rvet_two_discs(&c, &p, r1, r2, r1 + r2 + 1e-7, 0, 0));
    q = rvet_pair(&c, 0, 1);
    CHECK(!q || q->state == 0);
    CHECK_NEAR(c.fx[1], 0, 0);
    rve_cell_free(&c);
    return 0;
}

/* Pure shear dH = [[0, g/2], [g/2, 0]] over one step on the pair along x moves j by g d / 2
   along t = (0, 1) without spin: F_t = -k_t g d / 2; lever arms to the overlap's middle. */
static int test_rve_two_disc_tangential(void)
{
    rve_params p;
    rve_params_default(&p);
    p.damping = 0;
    rve_cell c = { 0 };
    double r1 = 0.2e-3, r2 = 0.3e-3, ov = 2e-6, d = r1 + r2 - ov, g = 2e-6;
    CHECK(!rvet_two_discs(&c, &p, r1, r2, d, 1, 1));
    double dH[4] = { 0, 0.5 * g, 0.5 * g, 0 };
    CHECK(rve_cell_deform(&c, dH, 1, NULL) == RVE_OK);
    const rve_pair *q = rvet_pair(&c, 0, 1);
    CHECK(q && q->state == 2);
    double want = -q->kt * g * d / 2;
    CHECK_REL(q->fs, want, 1e-6);
    CHECK_REL(c.tq[0], -(r1 - ov / 2) * q->fs, 1e-6);
    CHECK_REL(c.tq[1], -(r2 - ov / 2) * q->fs, 1e-6);
    double lx = d, ly = 0.5 * g * d, ll = sqrt(lx * lx + ly * ly);
    CHECK_REL(c.fy[1], q->fn * ly / ll + q->fs * lx / ll, 1e-9); /* F_n n + F_t t on j */
    CHECK_REL(q->fn, q->kn * ov, 1e-5);
    NOTE("F_t = %.6g N (hand %.6g N)", q->fs, want);
    /* rigid rotation of the pair (discs spin with the cell): no shear at all */
    CHECK(!rvet_two_discs(&c, &p, r1, r2, d, 1, 1));
    double w = 1e-3, dR[4] = { cos(w) - 1, -sin(w), sin(w), cos(w) - 1 };
    CHECK(rve_cell_deform(&c, dR, 1, NULL) == RVE_OK);
    q = rvet_pair(&c, 0, 1);
    CHECK(q);
    CHECK_NEAR(q->fs, 0, 1e-9 * q->fn);
    CHECK_REL(q->fn, q->kn * ov, 1e-7);
    NOTE("after a 1 mrad rigid rotation F_t = %.3g N, F_n = %.6g N", q->fs, q->fn);
    rve_cell_free(&c);
    return 0;
}

static int test_rve_bond_break_tension(void)
{
    rve_params p;
    rve_params_default(&p);
    rve_cell c = { 0 }, c2 = { 0 };
    double r1 = 0.25e-3, r2 = 0.2e-3, R = r1 + r2;
    double fmax = p.cohesion * r2 * r2; /* c min(r)^2 */
    for (int side = -1; side <= 1; side += 2) {
        CHECK(!rvet_two_discs(&c, &p, r1, r2, R, 1, 1));
        const rve_pair *q = rvet_pair(&c, 0, 1);
        CHECK(q && q->state == 2);
        CHECK_REL(q->fmax, fmax, 1e-15);
        /* stretch the pair to a tension of fmax (1 +- 1e-6): d = R + fmax (1+-e) / k_n */
        double dwant = R + fmax * (1 + side * 1e-6) / q->kn, stretch = dwant / R - 1;
        double dH[4] = { stretch, 0, 0, 0 };
        CHECK(rve_cell_deform(&c, dH, 1, NULL) == RVE_OK);
        q = rvet_pair(&c, 0, 1);
        rve_info in;
        rve_cell_info(&c, &in);
        if (side < 0) {
            CHECK(q && q->state == 2);
            CHECK_REL(-q->fn, fmax * (1 - 1e-6), 1e-7);
            CHECK(in.n_broken == 0 && rve_cell_broken_bonds(&c) == 0);
            NOTE("tension %.9g N < %.9g N: bond holds", -q->fn, fmax);
        } else {
            CHECK(!q || q->state == 0);
            CHECK(in.n_broken == 1 && rve_cell_broken_bonds(&c) == 1);
            CHECK(in.n_contacts == 0);
            NOTE("tension 1e-6 above c min(r)^2: bond broken, contact removed");
        }
    }
    /* a weak cell: the threshold scales with the cohesion factor */
    p.cohesion_factor = 0.8;
    CHECK(!rvet_two_discs(&c2, &p, r1, r2, R, 1, 1));
    CHECK_REL(rvet_pair(&c2, 0, 1)->fmax, 0.8 * fmax, 1e-15);
    rve_cell_free(&c);
    rve_cell_free(&c2);
    return 0;
}

/* Hand model of the pure-shear step of a pair along x (see two_disc_tangential), exact
   in the geometry: returns |F_t| - (F_max + F_n tan(phi)) for shear g. */
static double rvet_shear_excess(double g, double d0, double R, double kn, double kt, double fmax,
                                double tanphi, double *fn_out)
{
    double lx = d0, ly = 0.5 * g * d0, d = sqrt(lx * lx + ly * ly);
    double alx = 0.5 * g * ly, aly = 0.5 * g * lx, tx = -ly / d, ty = lx / d;
    double fs = -kt * (tx * alx + ty * aly), fn = kn * (R - d);
    *fn_out = fn;
    return fabs(fs) - (fmax + fn * tanphi);
}

static int test_rve_bond_break_shear(void)
{
    rve_params p;
    rve_params_default(&p);
    rve_cell c = { 0 };
    double r1 = 0.3e-3, r2 = 0.22e-3, R = r1 + r2, ov = 1e-6, d0 = R - ov;
    CHECK(!rvet_two_discs(&c, &p, r1, r2, d0, 1, 1));
    const rve_pair *q = rvet_pair(&c, 0, 1);
    double kn = q->kn, kt = q->kt, fmax = q->fmax, tanphi = tan(p.friction), fn;
    for (int side = -1; side <= 1; side += 2) {
        /* bisection on the hand model for |F_t| = (F_max + F_n tan phi)(1 +- 1e-6) */
        double lo = 0, hi = 0.1;
        for (int it = 0; it < 200; it++) {
            double g = 0.5 * (lo + hi), ex = rvet_shear_excess(g, d0, R, kn, kt, fmax, tanphi, &fn);
            if (ex - side * 1e-6 * (fmax + fn * tanphi) > 0) hi = g; else lo = g;
        }
        double g = 0.5 * (lo + hi);
        rvet_shear_excess(g, d0, R, kn, kt, fmax, tanphi, &fn);
        CHECK(!rvet_two_discs(&c, &p, r1, r2, d0, 1, 1));
        double dH[4] = { 0, 0.5 * g, 0.5 * g, 0 };
        CHECK(rve_cell_deform(&c, dH, 1, NULL) == RVE_OK);
        q = rvet_pair(&c, 0, 1);
        CHECK(q);
        if (side < 0) {
            CHECK(q->state == 2);
            CHECK_REL(fabs(q->fs), (fmax + fn * tanphi) * (1 - 1e-6), 1e-7);
            NOTE("shear %.9g N below F_max + F_n tan(phi) = %.9g N: bond holds", fabs(q->fs), fmax + fn * tanphi);
        } else {
            CHECK(q->state == 1);
            CHECK(rve_cell_broken_bonds(&c) == 1);
            /* broken: what is left is a Coulomb contact at its cap */
            CHECK_REL(fabs(q->fs), q->fn * tanphi, 1e-12);
            NOTE("shear 1e-6 above the limit: bond broken, F_t capped at F_n tan(phi) = %.6g N", q->fn * tanphi);
        }
    }
    rve_cell_free(&c);
    return 0;
}

static int test_rve_friction_cap(void)
{
    rve_params p;
    rve_params_default(&p);
    rve_cell c = { 0 };
    double r = 0.25e-3, ov = 1e-6, d0 = 2 * r - ov, tanphi = tan(p.friction);
    CHECK(!rvet_two_discs(&c, &p, r, r, d0, 1, 0));
    const rve_pair *q = rvet_pair(&c, 0, 1);
    CHECK(q && q->state == 1);
    /* small shear: elastic */
    double g = 1e-7, dH[4] = { 0, 0.5 * g, 0.5 * g, 0 };
    CHECK(rve_cell_deform(&c, dH, 1, NULL) == RVE_OK);
    q = rvet_pair(&c, 0, 1);
    CHECK_REL(q->fs, -q->kt * g * d0 / 2, 1e-6);
    CHECK(fabs(q->fs) < q->fn * tanphi);
    /* large shear: capped at F_n tan(phi) with the sign opposing the motion */
    rve_cell_set_at_rest(&c);
    double dH2[4] = { 0, 5e-3, 5e-3, 0 };
    CHECK(rve_cell_deform(&c, dH2, 1, NULL) == RVE_OK);
    q = rvet_pair(&c, 0, 1);
    CHECK(q && q->state == 1);
    CHECK(q->fs < 0);
    CHECK_REL(fabs(q->fs), q->fn * tanphi, 1e-12);
    NOTE("Coulomb cap |F_t| = %.6g N = F_n tan(phi) = %.6g N", fabs(q->fs), q->fn * tanphi);
    /* pulled apart: the unbonded contact carries no tension and disappears */
    rve_cell_set_at_rest(&c);
    double dH3[4] = { 1e-2, 0, 0, 0 };
    CHECK(rve_cell_deform(&c, dH3, 1, NULL) == RVE_OK);
    q = rvet_pair(&c, 0, 1);
    CHECK(!q || q->state == 0);
    CHECK_NEAR(c.fx[1], 0, 0);
    rve_cell_free(&c);
    return 0;
}

/* ---- dynamics -------------------------------------------------------------------------- */

/* Kinetic energy at the integer time of the positions, from the mean of the half-step
   velocities before (v0) and after the step, plus the spring energy of every contact. */
static double rvet_energy(const rve_cell *c, const double *v0)
{
    int n = c->s.n;
    double e = 0;
    for (int i = 0; i < n; i++) {
        double vx = 0.5 * (v0[i] + c->vx[i]), vy = 0.5 * (v0[n + i] + c->vy[i]), w = 0.5 * (v0[2 * n + i] + c->om[i]);
        e += 0.5 * ((vx * vx + vy * vy) / c->minv[i] + w * w / c->iinv[i]);
    }
    const rve_pair_list *q = &c->pair;
    for (int k = 0; k < c->s.n_pairs; k++) {
        if (!q->state[k]) continue;
        e += 0.5 * q->fn[k] * q->fn[k] / q->kn[k] + (q->kt[k] > 0 ? 0.5 * q->fs[k] * q->fs[k] / q->kt[k] : 0);
    }
    return e;
}

static int rvet_energy_step(rve_cell *c, double *v0, double *e)
{
    int n = c->s.n;
    double zero[4] = { 0, 0, 0, 0 };
    memcpy(v0, c->vx, sizeof(double) * (size_t)n);
    memcpy(v0 + n, c->vy, sizeof(double) * (size_t)n);
    memcpy(v0 + 2 * n, c->om, sizeof(double) * (size_t)n);
    if (rve_cell_deform(c, zero, 1, NULL) != RVE_OK) return 1;
    *e = rvet_energy(c, v0);
    return 0;
}

/* Undamped bonded lattice with random initial velocities: total energy (kinetic + springs)
   oscillates with the leapfrog's O(dt^2) error but must not drift over 1e4 steps. */
static int test_rve_energy_conservation(void)
{
    rve_params p;
    rve_params_default(&p);
    p.damping = 0;
    rve_cell c = { 0 };
    CHECK(!rvet_lattice(&c, &p, 8, 8, 0.25e-3));
    uint64_t s = 12345;
    for (int i = 0; i < c.s.n; i++) {
        double u[3];
        for (int k = 0; k < 3; k++) {
            s = s * 6364136223846793005ull + 1442695040888963407ull;
            u[k] = (double)(s >> 11) / 9007199254740992.0 - 0.5;
        }
        c.vx[i] = 0.02 * u[0];
        c.vy[i] = 0.02 * u[1];
        c.om[i] = 40.0 * u[2];
    }
    double e0 = 0, e1 = 0, e, emax = 0, emin = INFINITY, v0[3 * 64];
    for (int k = 0; k < 1000; k++) {
        CHECK(!rvet_energy_step(&c, v0, &e));
        e0 += e / 1000;
    }
    for (int k = 0; k < 8000; k++) {
        CHECK(!rvet_energy_step(&c, v0, &e));
        if (e > emax) emax = e;
        if (e < emin) emin = e;
    }
    for (int k = 0; k < 1000; k++) {
        CHECK(!rvet_energy_step(&c, v0, &e));
        e1 += e / 1000;
    }
    rve_info in;
    rve_cell_info(&c, &in);
    NOTE("energy mean over steps 1-1000: %.9g J, 9001-10000: %.9g J, drift %.2e, band %.2e, broken %d",
         e0, e1, (e1 - e0) / e0, (emax - emin) / e0, in.n_broken);
    CHECK(in.n_broken == 0);
    CHECK(e0 > 0);
    CHECK(fabs(e1 - e0) < 1e-4 * e0);
    CHECK((emax - emin) < 0.2 * e0); /* the leapfrog's bounded O(dt^2) oscillation */
    rve_cell_free(&c);
    return 0;
}

/* Regular triangular lattice under an affine strain: isotropic with
   lambda = sqrt(3)/4 (k_n - k_s)/t, mu = sqrt(3)/4 (k_n + k_s)/t,
   so that Poisson's ratio is (k_n - k_s)/(3 k_n + k_s). */
static int test_rve_lattice_stress(void)
{
    rve_params p;
    rve_params_default(&p);
    p.stiffness_ratio = 0.4;
    double r = 0.25e-3;
    rve_cell c = { 0 };
    double eps[4] = { 3e-7, 1e-7, 1e-7, -2e-7 };
    CHECK(!rvet_lattice(&c, &p, 8, 8, r));
    double s[4], want[4], lam, mu;
    CHECK(rvet_lattice_strain(&c, &p, r, eps, s, want) == 0);
    for (int a = 0; a < 4; a++) CHECK_NEAR(s[a], want[a], 1e-5 * fabs(want[0]));
    rvet_lattice_moduli(&p, r, &lam, &mu);
    double kn = p.contact_modulus * r, ks = p.stiffness_ratio * kn;
    double nu = lam / (lam + 2 * mu);
    NOTE("sigma = %.6g %.6g %.6g Pa, closed form %.6g %.6g %.6g Pa; nu = %.4f = (kn-ks)/(3kn+ks) = %.4f",
         s[0], s[1], s[3], want[0], want[1], want[3], nu, (kn - ks) / (3 * kn + ks));
    /* the lattice is in equilibrium under the affine strain: no resultant on any disc */
    double fres = 0;
    for (int i = 0; i < c.s.n; i++) fres = fmax(fres, fabs(c.fx[i]) + fabs(c.fy[i]) + fabs(c.tq[i]) / r);
    CHECK(fres < 1e-6 * fabs(s[0]) * c.s.params.thickness * r);
    /* the returned tangent is the same isotropic tensor */
    double D[16];
    rve_cell_tangent(&c, D);
    CHECK_REL(D[0], lam + 2 * mu, 1e-4);
    CHECK_REL(D[3], lam, 1e-4);
    CHECK_REL(D[4 * 1 + 1], mu, 1e-4);
    CHECK_REL(D[4 * 1 + 2], mu, 1e-4);
    rve_cell_free(&c);
    return 0;
}

/* Disc pairs straddling the periodic boundary give the same forces as inside, and a pair
   carried across the boundary keeps its bond and force. */
static int test_rve_periodic_boundary(void)
{
    rve_params p;
    rve_params_default(&p);
    p.damping = 0;
    double L = 10e-3, h[4] = { L, 0.2 * L, 0, L }; /* a sheared cell */
    double r = 0.25e-3, ov = 1e-6, d = 2 * r - ov;
    double x[2] = { 0.1e-3, 0.1e-3 - d + L }, y[2] = { 5e-3, 5e-3 }, rr[2] = { r, r };
    int ci[1] = { 0 }, cj[1] = { 1 }, cb[1] = { 1 };
    rve_cell c = { 0 };
    CHECK(rve_cell_init_discs(&c, &p, h, 2, x, y, rr, 1, ci, cj, cb, NULL) == RVE_OK);
    const rve_pair *q = rvet_pair(&c, 0, 1);
    CHECK(q && q->state == 2);
    CHECK_REL(q->fn, q->kn * ov, 1e-9);
    CHECK_REL(c.fx[0], q->kn * ov, 1e-9); /* disc 0 is pushed to +x by its image neighbour */
    /* the image along the slanted vector a2 = (0.2 L, L) */
    double x2[2] = { 5e-3, 5e-3 + 0.2 * L }, y2[2] = { 0.1e-3, 0.1e-3 - d + L };
    CHECK(rve_cell_init_discs(&c, &p, h, 2, x2, y2, rr, 1, ci, cj, cb, NULL) == RVE_OK);
    q = rvet_pair(&c, 0, 1);
    CHECK(q && q->state == 2);
    CHECK_REL(q->fn, q->kn * ov, 1e-9);
    CHECK_REL(c.fy[0], q->kn * ov, 1e-9);
    /* the same oscillating pair moved across the boundary (A) and inside the cell (B):
       same forces, same relative motion */
    rve_cell b = { 0 };
    double xb[2] = { 5e-3, 5e-3 - d }, yb[2] = { 5e-3, 5e-3 };
    CHECK(rve_cell_init_discs(&c, &p, h, 2, x, y, rr, 1, ci, cj, cb, NULL) == RVE_OK);
    CHECK(rve_cell_init_discs(&b, &p, h, 2, xb, yb, rr, 1, ci, cj, cb, NULL) == RVE_OK);
    rve_cell *cells[2] = { &c, &b };
    for (int k = 0; k < 2; k++) {
        cells[k]->vx[0] = 1.0; cells[k]->vx[1] = 1.2;
        cells[k]->vy[0] = 0.3; cells[k]->vy[1] = 0.1;
    }
    double zero[4] = { 0, 0, 0, 0 };
    int steps = (int)(0.3 * L / c.s.dt);
    CHECK(rve_cell_deform(&c, zero, steps, NULL) == RVE_OK);
    CHECK(rve_cell_deform(&b, zero, steps, NULL) == RVE_OK);
    const rve_pair *qa = rvet_pair(&c, 0, 1), *qb = rvet_pair(&b, 0, 1);
    CHECK(qa && qb && qa->state == 2 && qb->state == 2);
    CHECK_REL(qa->fn, qb->fn, 1e-6);
    CHECK_NEAR(qa->fs, qb->fs, 1e-6 * fabs(qb->fn));
    CHECK_NEAR(c.vx[1] - c.vx[0], b.vx[1] - b.vx[0], 1e-6);
    rve_info in;
    rve_cell_info(&c, &in);
    CHECK(in.n_rebuilds > 1);
    NOTE("pair moved across the boundary in %d steps (%d rebuilds): F_n %.9g N, inside the cell %.9g N",
         steps, in.n_rebuilds, qa->fn, qb->fn);
    rve_cell_free(&c);
    rve_cell_free(&b);
    return 0;
}

/* ---- the prepared cell ------------------------------------------------------------------ */

static int test_rve_prepare_small(void)
{
    rve_cell a = { 0 }, b = { 0 }, c = { 0 };
    CHECK(!rvet_small_cell(&a, 7, 60, 20e6));
    CHECK(!rvet_small_cell(&b, 7, 60, 20e6));
    CHECK(!rvet_small_cell(&c, 8, 60, 20e6));
    CHECK(rvet_same(&a, &b));   /* same seed, same bytes */
    CHECK(!rvet_same(&a, &c));
    CHECK(rve_cell_validate(&a, NULL) == RVE_OK);
    rve_info in;
    rve_cell_info(&a, &in);
    NOTE("%d discs, porosity %.4f, coordination %.3f, %d bonds of %d contacts, stress %.4g %.4g MPa",
         in.n_discs, in.porosity, in.coordination, in.n_bonds, in.n_contacts, in.stress[0] * 1e-6, in.stress[3] * 1e-6);
    CHECK(in.n_discs > 40 && in.n_discs <= 60);
    CHECK_REL(in.stress[0], -20e6, 0.01);
    CHECK_REL(in.stress[3], -20e6, 0.01);
    CHECK(in.n_initial_contacts == in.n_contacts && in.n_broken == 0);
    for (int i = 0; i < a.s.n; i++) CHECK(a.r[i] >= 0.2e-3 && a.r[i] <= 0.3e-3);
    rve_cell_free(&a);
    rve_cell_free(&b);
    rve_cell_free(&c);
    return 0;
}

/* The returned tangent against central differences of the stress, discs held at their
   affinely mapped positions (one step from rest); then the relaxed slope for comparison. */
static int test_rve_tangent_fd(void)
{
    rve_cell c = { 0 }, w = { 0 };
    /* no sliding contact wanted (a sliding contact's finite difference follows
       F_n tan(phi) while the tangent keeps k_t): bonds everywhere after the preparation,
       and a friction angle that new contacts cannot exceed */
    rve_params p;
    rve_params_default(&p);
    p.seed = 3;
    p.n_particles = 60;
    p.n_large = 2;
    p.confinement = 20e6;
    p.friction = 1.5;
    CHECK(rve_cell_prepare(&c, &p, NULL) == RVE_OK);
    /* a loaded, sheared state with a non-trivial F */
    double pre[4] = { 2e-4, 1e-4, -3e-4, -6e-4 };
    CHECK(rve_cell_deform(&c, pre, 200, NULL) == RVE_OK);
    rve_cell_set_at_rest(&c);
    double D[16], Dfd[16], hstep = 1e-8, dmax = 0, emax = 0;
    rve_cell_tangent(&c, D);
    int sliding = 0;
    for (int k = 0; k < c.s.n_pairs; k++)
        if (c.pair.state[k] == 1 && fabs(c.pair.fs[k]) >= c.pair.fn[k] * c.s.tanphi * (1 - 1e-9)) sliding++;
    for (int kl = 0; kl < 4; kl++) {
        double sp[4], sm[4], dH[4] = { 0, 0, 0, 0 };
        dH[kl] = hstep;
        CHECK(rve_cell_copy(&w, &c, NULL) == RVE_OK);
        CHECK(rve_cell_deform(&w, dH, 1, NULL) == RVE_OK);
        rve_cell_stress(&w, sp);
        dH[kl] = -hstep;
        CHECK(rve_cell_copy(&w, &c, NULL) == RVE_OK);
        CHECK(rve_cell_deform(&w, dH, 1, NULL) == RVE_OK);
        rve_cell_stress(&w, sm);
        for (int ab = 0; ab < 4; ab++) Dfd[4 * ab + kl] = (sp[ab] - sm[ab]) / (2 * hstep);
    }
    for (int a = 0; a < 16; a++) dmax = fmax(dmax, fabs(D[a]));
    for (int a = 0; a < 16; a++) emax = fmax(emax, fabs(D[a] - Dfd[a]));
    NOTE("D11 %.5g D12 %.5g D22 %.5g D33 %.5g GPa; max |D - D_fd| / max|D| = %.2e (%d sliding contacts)",
         D[0] * 1e-9, D[3] * 1e-9, D[15] * 1e-9, D[5] * 1e-9, emax / dmax, sliding);
    CHECK(sliding == 0);
    CHECK(emax < 1e-5 * dmax);
    /* minor symmetry of the symmetrised stress, and rotation-free response */
    for (int kl = 0; kl < 4; kl++) CHECK_NEAR(D[4 + kl], D[8 + kl], 1e-12 * dmax);
    /* relaxed slope: from an equilibrium state, the same small strain applied slowly and
       relaxed again, against the affine tangent of that equilibrium state */
    double s0[4], s1[4], de = -2e-5, dH[4] = { 0, 0, 0, de }, Dr[16];
    CHECK(rve_cell_copy(&w, &c, NULL) == RVE_OK);
    CHECK(rve_cell_relax(&w, 1e-3, 100000, NULL) == RVE_OK);
    rve_cell_stress(&w, s0);
    rve_cell_tangent(&w, Dr);
    CHECK(rve_cell_deform(&w, dH, 2000, NULL) == RVE_OK);
    CHECK(rve_cell_relax(&w, 1e-3, 100000, NULL) == RVE_OK);
    rve_cell_stress(&w, s1);
    double relaxed = (s1[3] - s0[3]) / de;
    NOTE("d sigma22 / d H22 (lateral strain held): affine tangent %.5g GPa, relaxed slope %.5g GPa, ratio %.3f",
         Dr[15] * 1e-9, relaxed * 1e-9, Dr[15] / relaxed);
    CHECK(relaxed > 0 && Dr[15] >= relaxed);
    rve_cell_free(&c);
    rve_cell_free(&w);
    return 0;
}

/* Rotate a loaded cell rigidly by 90 degrees in small exact rotations: the invariants
   (p, q) stay, and the stress turns with the cell. */
static int test_rve_rigid_rotation(void)
{
    rve_cell c = { 0 };
    CHECK(!rvet_small_cell(&c, 5, 60, 10e6));
    double pre[4] = { 0, 0, 0, -5e-4 };
    CHECK(rve_cell_deform(&c, pre, 300, NULL) == RVE_OK);
    rve_cell_set_at_rest(&c);
    double s0[4], s1[4], F0[4];
    rve_info in;
    rve_cell_info(&c, &in);
    memcpy(s0, in.stress, sizeof s0);
    memcpy(F0, in.F, sizeof F0);
    int n = 200;
    double theta = 0.5 * 3.14159265358979323846;
    for (int k = 0; k < n; k++) {
        double a0 = theta * k / n, a1 = theta * (k + 1) / n;
        double R0[4] = { cos(a0), -sin(a0), sin(a0), cos(a0) }, R1[4] = { cos(a1), -sin(a1), sin(a1), cos(a1) };
        double Fo[4], Fn[4], dH[4];
        for (int a = 0; a < 2; a++)
            for (int b = 0; b < 2; b++) {
                Fo[2 * a + b] = R0[2 * a] * F0[b] + R0[2 * a + 1] * F0[2 + b];
                Fn[2 * a + b] = R1[2 * a] * F0[b] + R1[2 * a + 1] * F0[2 + b];
            }
        for (int a = 0; a < 4; a++) dH[a] = Fn[a] - Fo[a];
        CHECK(rve_cell_deform(&c, dH, 1, NULL) == RVE_OK);
        rve_cell_set_at_rest(&c);
    }
    rve_cell_stress(&c, s1);
    double p0 = 0.5 * (s0[0] + s0[3]), p1 = 0.5 * (s1[0] + s1[3]);
    double q0 = sqrt((s0[0] - s0[3]) * (s0[0] - s0[3]) + 4 * s0[1] * s0[1]);
    double q1 = sqrt((s1[0] - s1[3]) * (s1[0] - s1[3]) + 4 * s1[1] * s1[1]);
    NOTE("before: p %.6g q %.6g Pa; after 90 deg: p %.6g q %.6g Pa; s11 %.4g -> s22 %.4g",
         p0, q0, p1, q1, s0[0], s1[3]);
    CHECK_REL(p1, p0, 1e-6);
    CHECK_REL(q1, q0, 1e-5);
    CHECK_REL(s1[3], s0[0], 1e-5);  /* a quarter turn swaps the normal components */
    CHECK_REL(s1[0], s0[3], 1e-5);
    rve_cell_free(&c);
    return 0;
}

/* Mixed control: sigma11 held by the servo while H22 is strain-controlled. */
static int test_rve_servo(void)
{
    rve_cell c = { 0 };
    CHECK(!rvet_small_cell(&c, 11, 60, 10e6));
    rve_control ctl;
    memset(&ctl, 0, sizeof ctl);
    ctl.servo[0] = 1;
    ctl.stress[0] = -10e6;
    ctl.dH[3] = -1e-3;
    ctl.max_rate = 1e-5;
    CHECK(rve_cell_deform_mixed(&c, &ctl, 5000, NULL) == RVE_OK);
    rve_info in;
    rve_cell_info(&c, &in);
    NOTE("after 0.1 %% axial strain: sigma11 %.5g MPa (held at -10), sigma22 %.5g MPa, H11 %.3g",
         in.stress[0] * 1e-6, in.stress[3] * 1e-6, in.F[0] - 1);
    CHECK_REL(in.stress[0], -10e6, 0.02);
    CHECK(in.stress[3] < -10.5e6);
    CHECK_NEAR(in.F[3] - 1, -1e-3, 1e-15);
    CHECK(in.F[1] == 0 && in.F[2] == 0);
    rve_cell_free(&c);
    return 0;
}

/* ---- images, copies and threads --------------------------------------------------------- */

static int test_rve_save_restore(void)
{
    rve_cell c = { 0 }, d = { 0 };
    CHECK(!rvet_small_cell(&c, 2, 60, 10e6));
    double dH[4] = { 1e-4, 2e-5, 0, -3e-4 };
    CHECK(rve_cell_deform(&c, dH, 100, NULL) == RVE_OK);
    size_t n = 0, n2 = 0;
    unsigned char *img = rvet_image(&c, &n);
    size_t want = 0;
    CHECK(rve_cell_save(&c, NULL, 0, &want, NULL) == RVE_OK);
    CHECK(img && n == want);
    CHECK(rve_cell_deform(&c, dH, 300, NULL) == RVE_OK);
    unsigned char *after = rvet_image(&c, &n2);
    /* restore into the same cell and into an empty one, then redo the same steps */
    CHECK(rve_cell_restore(&c, img, n, NULL) == RVE_OK);
    CHECK(rve_cell_restore(&d, img, n, NULL) == RVE_OK);
    size_t n3 = 0;
    unsigned char *back = rvet_image(&d, &n3);
    CHECK(back && n3 == n && memcmp(back, img, n) == 0);
    CHECK(rve_cell_deform(&c, dH, 300, NULL) == RVE_OK);
    CHECK(rve_cell_deform(&d, dH, 300, NULL) == RVE_OK);
    /* a copy into a cell of the same size reuses its arrays */
    rve_cell g = { 0 };
    CHECK(rve_cell_copy(&g, &d, NULL) == RVE_OK);
    double *blk = g.block;
    void *pr = g.pair.block;
    CHECK(rve_cell_copy(&g, &c, NULL) == RVE_OK);
    CHECK(g.block == blk && g.pair.block == pr);
    CHECK(rvet_same(&g, &c));
    rve_cell_free(&g);
    unsigned char *again = rvet_image(&c, &n3);
    CHECK(again && n3 == n2 && memcmp(again, after, n2) == 0);
    CHECK(rvet_same(&c, &d));
    free(again);
    /* and through a file */
    const char *path = "build/test_rve_cell.bin";
    rve_error e;
    CHECK(rve_cell_save_file(&c, path, &e) == RVE_OK);
    rve_cell f = { 0 };
    CHECK(rve_cell_load_file(&f, path, &e) == RVE_OK);
    CHECK(rvet_same(&c, &f));
    remove(path);
    NOTE("image of %zu bytes; restore + 300 steps reproduces the run bit for bit", n);
    free(img);
    free(after);
    free(back);
    rve_cell_free(&c);
    rve_cell_free(&d);
    rve_cell_free(&f);
    return 0;
}

/* Several cells stepped on 1 and 2 threads give identical bytes. */
static int test_rve_threads(void)
{
    enum { NC = 4 };
    rve_cell base = { 0 }, a[NC], b[NC];
    memset(a, 0, sizeof a);
    memset(b, 0, sizeof b);
    CHECK(!rvet_small_cell(&base, 9, 60, 10e6));
    for (int k = 0; k < NC; k++) {
        CHECK(rve_cell_copy(&a[k], &base, NULL) == RVE_OK);
        CHECK(rve_cell_copy(&b[k], &base, NULL) == RVE_OK);
    }
    int bad = 0;
    for (int k = 0; k < NC; k++) {
        double dH[4] = { 1e-4 * k, 5e-5, -5e-5, -2e-4 };
        bad |= rve_cell_deform(&a[k], dH, 500, NULL) != RVE_OK;
    }
    int threads = 1;
#ifdef _OPENMP
#pragma omp parallel for schedule(dynamic) num_threads(2)
#endif
    for (int k = 0; k < NC; k++) {
        double dH[4] = { 1e-4 * k, 5e-5, -5e-5, -2e-4 };
        if (rve_cell_deform(&b[k], dH, 500, NULL) != RVE_OK) {
#ifdef _OPENMP
#pragma omp atomic write
#endif
            bad = 1;
        }
#ifdef _OPENMP
        if (omp_get_thread_num() == 1) {
#pragma omp atomic write
            threads = 2;
        }
#endif
    }
    CHECK(!bad);
    for (int k = 0; k < NC; k++) CHECK(rvet_same(&a[k], &b[k]));
    NOTE("%d cells: serial and %d-thread runs byte-identical", NC, threads);
    rve_cell_free(&base);
    for (int k = 0; k < NC; k++) { rve_cell_free(&a[k]); rve_cell_free(&b[k]); }
    return 0;
}

/* A copy starts with a tight pair list; strong compression makes it grow between steps,
   with the same bytes of state as the original's roomier list. */
static int test_rve_pair_growth(void)
{
    /* a square array of separated discs (no pair in range), squeezed until neighbours touch */
    enum { G = 8 };
    double x[G * G], y[G * G], r[G * G], s = 0.8e-3, h[4] = { G * s, 0, 0, G * s };
    for (int k = 0; k < G * G; k++) { x[k] = (k % G + 0.5) * s; y[k] = (k / G + 0.5) * s; r[k] = 0.25e-3; }
    rve_params p;
    rve_params_default(&p);
    rve_cell a = { 0 }, b = { 0 };
    CHECK(rve_cell_init_discs(&a, &p, h, G * G, x, y, r, 0, NULL, NULL, NULL, NULL) == RVE_OK);
    CHECK(a.s.n_pairs == 0);
    CHECK(rve_cell_copy(&b, &a, NULL) == RVE_OK);
    int cap0 = b.pair.cap;
    double dH[4] = { -0.39, 0, 0, -0.39 }; /* spacing 0.49 mm < 2 r: every neighbour touches */
    CHECK(rve_cell_deform(&a, dH, 3000, NULL) == RVE_OK);
    CHECK(rve_cell_deform(&b, dH, 3000, NULL) == RVE_OK);
    rve_info in;
    rve_cell_info(&b, &in);
    NOTE("pair list capacity %d -> %d (%d pairs, high-water %d), %d contacts", cap0, b.pair.cap, in.n_pairs, in.pair_high, in.n_contacts);
    CHECK(in.n_pairs >= 2 * G * G);
    CHECK(b.pair.cap > cap0);
    CHECK(rvet_same(&a, &b));
    rve_cell_free(&a);
    rve_cell_free(&b);
    return 0;
}

/* Stress scales as 1/t and the per-step dynamics do not depend on t (m and dt^2 scale
   together), so sigma t of a deformed cell is the same for two thicknesses. */
static int test_rve_thickness_scaling(void)
{
    rve_cell src = { 0 }, a = { 0 }, b = { 0 };
    CHECK(!rvet_small_cell(&src, 6, 60, 10e6));
    /* the same discs and bonds at thickness t and 2t */
    int np = src.s.n_pairs, m = 0, *ci = malloc(sizeof(int) * 3 * (size_t)np);
    CHECK(ci);
    for (int k = 0; k < np; k++)
        if (src.pair.state[k]) { ci[m] = src.pair.i[k]; ci[np + m] = src.pair.j[k]; ci[2 * np + m] = src.pair.state[k] == 2; m++; }
    rve_params p = src.s.params, p2 = src.s.params;
    p2.thickness = 2 * p.thickness;
    CHECK(rve_cell_init_discs(&a, &p, src.s.h, src.s.n, src.x, src.y, src.r, m, ci, ci + np, ci + 2 * np, NULL) == RVE_OK);
    CHECK(rve_cell_init_discs(&b, &p2, src.s.h, src.s.n, src.x, src.y, src.r, m, ci, ci + np, ci + 2 * np, NULL) == RVE_OK);
    CHECK_REL(b.s.dt, a.s.dt * sqrt(2.0), 1e-14);
    double dH[4] = { 2e-5, 1e-5, 0, -1e-4 }, sa[4], sb[4];
    CHECK(rve_cell_deform(&a, dH, 1000, NULL) == RVE_OK);
    CHECK(rve_cell_deform(&b, dH, 1000, NULL) == RVE_OK);
    rve_cell_stress(&a, sa);
    rve_cell_stress(&b, sb);
    NOTE("sigma22 t after 1000 steps: %.12g N/m (t) and %.12g N/m (2t)", sa[3] * p.thickness, sb[3] * p2.thickness);
    for (int k = 0; k < 4; k++) CHECK_NEAR(sb[k] * p2.thickness, sa[k] * p.thickness, 1e-8 * fabs(sa[3] * p.thickness));
    free(ci);
    rve_cell_free(&src);
    rve_cell_free(&a);
    rve_cell_free(&b);
    return 0;
}

/* Blow-up detection: excessive overlap and non-finite values are a status with a message;
   a weak cell scales its bond strengths; force chains list every contact. */
static int test_rve_diverged_and_queries(void)
{
    rve_params p;
    rve_params_default(&p);
    rve_cell c = { 0 };
    rve_error e;
    rve_info in;
    CHECK(!rvet_two_discs(&c, &p, 0.25e-3, 0.25e-3, 0.49e-3, 1, 1));
    rve_chain ch[4];
    CHECK(rve_cell_force_chains(&c, ch, 4) == 1);
    CHECK_NEAR(ch[0].x1 - ch[0].x0, 0.49e-3, 1e-15);
    CHECK(ch[0].bonded == 1 && ch[0].fn < 0);
    double fmax = c.pair.fmax[0];
    CHECK(rve_cell_scale_cohesion(&c, 0.8, &e) == RVE_OK);
    CHECK_REL(c.pair.fmax[0], 0.8 * fmax, 1e-15);
    CHECK(rve_cell_scale_cohesion(&c, 0.5, &e) == RVE_OK);
    CHECK_REL(c.pair.fmax[0], 0.4 * fmax, 1e-15);
    CHECK_REL(c.s.params.cohesion_factor, 0.4, 1e-15);
    CHECK(rve_cell_scale_cohesion(&c, NAN, &e) == RVE_ERR_BAD_ARG);
    CHECK(rve_cell_validate(&c, &e) == RVE_OK);
    /* squeeze the pair by 30 % in one step: overlap beyond params.overlap_limit */
    double dH[4] = { -0.3, 0, 0, 0 };
    CHECK(rve_cell_deform(&c, dH, 1, &e) == RVE_ERR_DIVERGED);
    NOTE("%s", e.message);
    CHECK(strstr(e.message, "overlap"));
    /* a NaN velocity is caught at the step where it appears */
    CHECK(!rvet_two_discs(&c, &p, 0.25e-3, 0.25e-3, 0.49e-3, 1, 1));
    c.vx[0] = NAN;
    double zero[4] = { 0, 0, 0, 0 };
    CHECK(rve_cell_deform(&c, zero, 5, &e) == RVE_ERR_DIVERGED);
    NOTE("%s", e.message);
    CHECK(rve_cell_validate(&c, &e) != RVE_OK);
    NOTE("validate: %s", e.message);
    /* relax brings a suddenly strained packing back to equilibrium */
    CHECK(!rvet_small_cell(&c, 6, 60, 10e6));
    double jolt[4] = { 0, 0, 0, -2e-4 };
    CHECK(rve_cell_deform(&c, jolt, 2, &e) == RVE_OK);
    rve_cell_info(&c, &in);
    double ub0 = in.unbalanced;
    CHECK(rve_cell_relax(&c, 1e-3, 200000, &e) == RVE_OK);
    rve_cell_info(&c, &in);
    NOTE("relaxed: unbalanced %.2g -> %.2g, kinetic energy %.3g J, %lld steps", ub0, in.unbalanced, in.kinetic_energy, in.steps);
    CHECK(in.unbalanced < 1e-3);
    rve_cell_free(&c);
    return 0;
}

/* ---- errors --------------------------------------------------------------------------- */

static int test_rve_bad_input(void)
{
    rve_params p;
    rve_params_default(&p);
    rve_cell c = { 0 };
    rve_error e;
    CHECK(!rvet_two_discs(&c, &p, 0.25e-3, 0.25e-3, 0.499e-3, 1, 1));
    rve_cell keep = c;
    size_t n = 0;
    unsigned char *img = rvet_image(&c, &n);
    CHECK(img);
#define RVET_UNCHANGED() do { CHECK(memcmp(&keep, &c, sizeof c) == 0); size_t n_ = 0; \
        unsigned char *i_ = rvet_image(&c, &n_); int same_ = i_ && n_ == n && !memcmp(i_, img, n); free(i_); CHECK(same_); } while (0)
    /* NaN parameter */
    rve_params q = p;
    q.contact_modulus = NAN;
    CHECK(rve_params_check(&q, &e) == RVE_ERR_BAD_ARG);
    NOTE("%s", e.message);
    CHECK(strstr(e.message, "contact_modulus"));
    CHECK(rve_cell_prepare(&c, &q, &e) == RVE_ERR_BAD_ARG);
    RVET_UNCHANGED();
    /* radii min > max */
    q = p;
    q.radius_min = 0.4e-3;
    CHECK(rve_cell_prepare(&c, &q, &e) == RVE_ERR_BAD_ARG);
    NOTE("%s", e.message);
    CHECK(strstr(e.message, "radius_max"));
    RVET_UNCHANGED();
    /* zero particles */
    double h[4] = { 1e-2, 0, 0, 1e-2 }, x[1] = { 0 }, r[1] = { 1e-4 };
    CHECK(rve_cell_init_discs(&c, &p, h, 0, x, x, r, 0, NULL, NULL, NULL, &e) == RVE_ERR_BAD_ARG);
    NOTE("%s", e.message);
    q = p;
    q.n_particles = 0;
    CHECK(rve_cell_prepare(&c, &q, &e) == RVE_ERR_BAD_ARG);
    RVET_UNCHANGED();
    /* a cell narrower than twice the contact range of its discs */
    double hs[4] = { 0.8e-3, 0, 0, 0.8e-3 }, xs[1] = { 0.4e-3 }, rs[1] = { 0.25e-3 };
    CHECK(rve_cell_init_discs(&c, &p, hs, 1, xs, xs, rs, 0, NULL, NULL, NULL, &e) == RVE_ERR_BAD_ARG);
    NOTE("%s", e.message);
    RVET_UNCHANGED();
    /* two discs on the same spot (no contact normal), directly and from an exchange file */
    double xc[2] = { 2e-3, 2e-3 }, rc[2] = { 1e-4, 1e-4 };
    CHECK(rve_cell_init_discs(&c, &p, h, 2, xc, xc, rc, 0, NULL, NULL, NULL, &e) == RVE_ERR_BAD_ARG);
    NOTE("%s", e.message);
    CHECK(strstr(e.message, "overlap") != NULL);
    RVET_UNCHANGED();
    const char *cpath = "build/test_rve_coincident.txt";
    FILE *cf = fopen(cpath, "w");
    CHECK(cf);
    fprintf(cf, "cell 69 0 0 2.9e7\nthickness 2\ndiscs 2\n0 0 3\n0 0 3\n");
    fclose(cf);
    CHECK(rve_cell_import(&c, &p, cpath, 0, &e) != RVE_OK);
    NOTE("%s", e.message);
    remove(cpath);
    RVET_UNCHANGED();
    /* an absurdly tall cell (2e96 m): its neighbour grid is capped, no integer overflow */
    {
        rve_cell tall = { 0 };
        double ht[4] = { 69, 0, 0, 2e96 }, xt[1] = { 0 }, yt[1] = { 0.7 }, rt[1] = { 3 };
        CHECK(rve_cell_init_discs(&tall, &p, ht, 1, xt, yt, rt, 0, NULL, NULL, NULL, &e) == RVE_OK);
        CHECK(rve_cell_validate(&tall, &e) == RVE_OK);
        rve_cell_free(&tall);
    }
    /* an exchange file with a contact to a disc that does not exist */
    const char *xpath = "build/test_rve_bad_exchange.txt";
    FILE *xf = fopen(xpath, "w");
    CHECK(xf);
    fprintf(xf, "# two discs\ncell 0.01 0 0 0.01\nthickness 0.01\ndiscs 2\n0.001 0.001 0.0002\n0.0015 0.001 0.0003\ncontacts 1\n0 2 1\n");
    fclose(xf);
    CHECK(rve_cell_import(&c, &p, xpath, 0, &e) == RVE_ERR_BAD_FILE);
    NOTE("%s", e.message);
    remove(xpath);
    RVET_UNCHANGED();
    /* NaN position, NaN increment */
    double xn[1] = { NAN };
    CHECK(rve_cell_init_discs(&c, &p, h, 1, xn, x, r, 0, NULL, NULL, NULL, &e) == RVE_ERR_BAD_ARG);
    double dH[4] = { 0, NAN, 0, 0 };
    CHECK(rve_cell_deform(&c, dH, 10, &e) == RVE_ERR_BAD_ARG);
    NOTE("%s", e.message);
    RVET_UNCHANGED();
    /* mixed control with only one shear component servo-driven */
    rve_control ctl;
    memset(&ctl, 0, sizeof ctl);
    ctl.servo[1] = 1;
    CHECK(rve_cell_deform_mixed(&c, &ctl, 10, &e) == RVE_ERR_BAD_ARG);
    NOTE("%s", e.message);
    RVET_UNCHANGED();
    /* a foreign file, a damaged image, a truncated image */
    const char *path = "build/test_rve_foreign.bin";
    FILE *f = fopen(path, "wb");
    CHECK(f);
    for (int k = 0; k < 4096; k++) fputc("not a cell"[k % 10], f);
    fclose(f);
    CHECK(rve_cell_load_file(&c, path, &e) == RVE_ERR_BAD_FILE);
    NOTE("%s", e.message);
    remove(path);
    CHECK(rve_cell_load_file(&c, "build/does/not/exist.bin", &e) == RVE_ERR_IO);
    RVET_UNCHANGED();
    unsigned char *bad = malloc(n);
    CHECK(bad);
    memcpy(bad, img, n);
    bad[n / 2] ^= 0x10;
    CHECK(rve_cell_restore(&c, bad, n, &e) == RVE_ERR_BAD_FILE);
    NOTE("%s", e.message);
    CHECK(rve_cell_restore(&c, img, n - 8, &e) == RVE_ERR_BAD_FILE);
    NOTE("%s", e.message);
    RVET_UNCHANGED();
    /* a foreign text file is refused by the importer too */
    CHECK(rve_cell_import(&c, &p, "Makefile", 0, &e) == RVE_ERR_BAD_FILE);
    NOTE("%s", e.message);
    RVET_UNCHANGED();
    /* small buffer for save */
    CHECK(rve_cell_save(&c, bad, n - 1, &n, &e) == RVE_ERR_BAD_ARG);
    CHECK(strcmp(rve_status_name(RVE_ERR_BAD_FILE), "RVE_ERR_BAD_FILE") == 0);
    free(bad);
    free(img);
#undef RVET_UNCHANGED
    rve_cell_free(&c);
    rve_cell_free(&c); /* harmless twice */
    return 0;
}

static int test_rve_steps_rule(void)
{
    double a[4] = { 0, 0, 0, 0 }, b[4] = { 1e-4, -3e-4, 0, 2e-5 }, c[4] = { 0, 0, 0, 1.4e-5 }, d[4] = { 0, 0, 2.6e-5, 0 };
    CHECK(rve_steps_for_increment(a) == 2);
    CHECK(rve_steps_for_increment(b) == 30);
    CHECK(rve_steps_for_increment(c) == 2);
    CHECK(rve_steps_for_increment(d) == 3);
    return 0;
}

/* The exchange format: the peer's 751-disc cell shipped in data/. */
static int test_rve_import(void)
{
    rve_params p;
    rve_params_default(&p);
    rve_cell c = { 0 };
    rve_error e;
    rve_status st = rve_cell_import(&c, &p, "data/yade_cell_751.txt", 0, &e);
    if (st) NOTE("%s", e.message);
    CHECK(st == RVE_OK);
    rve_info in;
    rve_cell_info(&c, &in);
    NOTE("imported %d discs, %d contacts (%d bonded), porosity %.4f, coordination %.3f, t = %g m, stress %.4g %.4g MPa",
         in.n_discs, in.n_contacts, in.n_bonds, in.porosity, in.coordination, c.s.params.thickness,
         in.stress[0] * 1e-6, in.stress[3] * 1e-6);
    CHECK(in.n_discs == 751);
    CHECK(in.n_bonds == 1370);
    CHECK_NEAR(in.porosity, 0.3232, 0.0005);
    CHECK_NEAR(c.s.params.thickness, 0.02, 1e-12);
    CHECK(rve_cell_validate(&c, NULL) == RVE_OK);
    CHECK(rve_cell_import(&c, &p, "data/yade_cell_751.txt", 8e-3, &e) == RVE_OK);
    CHECK_NEAR(c.s.params.thickness, 8e-3, 1e-15);
    /* the peer's frictional cell at 100 kPa isotropic (its file's header: E = 6e8 Pa,
       k_t = 0.8 k_n, friction 0.5 rad, no cohesion): the same contact law, Love-Weber
       stress and thickness convention must give back its 100 kPa from the overlaps */
    p.contact_modulus = 6e8;
    p.stiffness_ratio = 0.8;
    p.friction = 0.5;
    p.cohesion = 0;
    CHECK(rve_cell_import(&c, &p, "data/yade_cell_400.txt", 0, &e) == RVE_OK);
    rve_cell_info(&c, &in);
    NOTE("peer cell of 400 discs: %d contacts, stress %.5g %.5g %.5g kPa (peer: -100 kPa isotropic)",
         in.n_contacts, in.stress[0] * 1e-3, in.stress[1] * 1e-3, in.stress[3] * 1e-3);
    CHECK(in.n_discs == 400 && in.n_contacts == 832 && in.n_bonds == 0);
    CHECK_REL(in.stress[0], -100e3, 0.005);
    CHECK_REL(in.stress[3], -100e3, 0.005);
    CHECK_NEAR(in.stress[1], 0, 0.01 * 100e3);
    rve_cell_free(&c);
    return 0;
}


/* An image whose checksum was made to match its damage (as a fuzzer does) is still
   refused by the content check, and the target cell is left as it was. */
static int test_rve_forged_image(void)
{
    rve_cell c = { 0 }, target = { 0 };
    CHECK(rvet_small_cell(&c, 3, 60, 1e6) == 0);
    CHECK(rvet_small_cell(&target, 4, 60, 1e6) == 0);
    size_t n = 0;
    unsigned char *img = rvet_image(&c, &n);
    CHECK(img != NULL);
    size_t tn = 0;
    unsigned char *before = rvet_image(&target, &tn);
    CHECK(before != NULL);
    rve__header hd;
    memcpy(&hd, img, sizeof hd);
    /* the first pair's j index, out of range, then the checksum made to match */
    size_t pair0 = sizeof hd + sizeof(rve_core) + sizeof(double) * RVE__DISC_ARRAYS * (size_t)hd.n;
    rve_pair q, q0;
    memcpy(&q0, img + pair0, sizeof q0);
    q = q0;
    q.j = hd.n + 1000;
    memcpy(img + pair0, &q, sizeof q);
    hd.checksum = rve__checksum(img + sizeof hd, n - sizeof hd);
    memcpy(img, &hd, sizeof hd);
    rve_error e;
    CHECK(rve_cell_restore(&target, img, n, &e) == RVE_ERR_BAD_FILE);
    NOTE("forged image: %s", e.message);
    /* a periodic image beyond the minimum image (the contact loop reads a 3 x 3 table) */
    q = q0;
    q.kx = 2;
    memcpy(img + pair0, &q, sizeof q);
    hd.checksum = rve__checksum(img + sizeof hd, n - sizeof hd);
    memcpy(img, &hd, sizeof hd);
    CHECK(rve_cell_restore(&target, img, n, &e) == RVE_ERR_BAD_FILE);
    CHECK(strstr(e.message, "periodic image") != NULL);
    NOTE("forged image: %s", e.message);
    size_t an = 0;
    unsigned char *after = rvet_image(&target, &an);
    CHECK(after && an == tn && memcmp(before, after, tn) == 0);
    free(img);
    free(before);
    free(after);
    rve_cell_free(&c);
    rve_cell_free(&target);
    return 0;
}

/* Cell sizes at the extremes. The packing recipe with 2 discs cannot make a periodic cell
   wider than twice the contact range and is refused with the widths named, the caller's
   cell untouched (a hand-built 2-disc cell works: rve_two_disc_*). A 5000-disc lattice
   gives the closed-form stress of any lattice size and stays balanced under DEM steps. */
/* rve_cell_confine is the preparation's confinement stage: a cell prepared without one
   (RVE_CONFINEMENT_NONE) and then confined to 0 Pa ends within the stage's tolerance with
   the porosity of the cell prepared at 0 Pa (the same stage from a state the same up to
   rounding), as its reference state; a cell already there is left byte for byte (0 steps);
   a negative pressure and a step budget that runs out are refused with the cell unchanged. */
static int test_rve_confine(void)
{
    rve_params p;
    rve_params_default(&p);
    p.seed = 7;
    p.n_particles = 60;
    p.n_large = 2;
    rve_cell z = { 0 }, c = { 0 };
    rve_error e;
    p.confinement = 0;
    CHECK(rve_cell_prepare(&z, &p, &e) == RVE_OK);
    p.confinement = RVE_CONFINEMENT_NONE;
    CHECK(rve_cell_prepare(&c, &p, &e) == RVE_OK);
    long long steps = -1;
    CHECK(rve_cell_confine(&c, 0, &steps, &e) == RVE_OK);
    rve_info iz, ic;
    rve_cell_info(&z, &iz);
    rve_cell_info(&c, &ic);
    double allowed = 0.005 * p.packing_pressure * 1e-2 / p.thickness;
    NOTE("confined afterwards in %lld steps: stress %.4g %.4g Pa (allowed %.4g), porosity %.6f; prepared at 0 Pa: %.6f",
         steps, ic.stress[0], ic.stress[3], allowed, ic.porosity, iz.porosity);
    CHECK(steps > 0);
    CHECK(fabs(ic.stress[0]) < allowed && fabs(ic.stress[3]) < allowed);
    CHECK_NEAR(ic.porosity, iz.porosity, 1e-4);
    CHECK(ic.F[0] == 1 && ic.F[1] == 0 && ic.F[2] == 0 && ic.F[3] == 1 && ic.n_broken == 0 && ic.steps == 0);
    CHECK(ic.n_discs == iz.n_discs && ic.n_bonds == iz.n_bonds);
    size_t n0 = 0, n1 = 0;
    unsigned char *before = rvet_image(&c, &n0), *after = NULL;
    CHECK(before != NULL);
    CHECK(rve_cell_confine(&c, 0, &steps, &e) == RVE_OK && steps == 0);
    after = rvet_image(&c, &n1);
    CHECK(after && n1 == n0 && memcmp(before, after, n0) == 0);
    free(after);
    CHECK(rve_cell_confine(&c, -1, &steps, &e) == RVE_ERR_BAD_ARG);
    NOTE("%s", e.message);
    c.s.params.max_steps = 1;
    CHECK(rve_cell_confine(&c, 300e6, &steps, &e) == RVE_ERR_NOT_CONVERGED);
    NOTE("%s", e.message);
    c.s.params.max_steps = z.s.params.max_steps;
    after = rvet_image(&c, &n1);
    CHECK(after && n1 == n0 && memcmp(before, after, n0) == 0);
    free(before);
    free(after);
    rve_cell_free(&z);
    rve_cell_free(&c);
    return 0;
}

/* Confinement 0 is a real confinement: the bonded skeleton servoed to zero stress (within
   0.5 % of the compaction's stress level at the final thickness), not the stress it was
   bonded at, which RVE_CONFINEMENT_NONE keeps; other negative values are refused. */
static int test_rve_confinement_zero(void)
{
    rve_params p;
    rve_params_default(&p);
    p.seed = 7;
    p.n_particles = 60;
    p.n_large = 2;
    rve_cell z = { 0 }, none = { 0 };
    rve_error e;
    p.confinement = 0;
    CHECK(rve_cell_prepare(&z, &p, &e) == RVE_OK);
    p.confinement = RVE_CONFINEMENT_NONE;
    CHECK(rve_cell_prepare(&none, &p, &e) == RVE_OK);
    rve_info iz, in;
    rve_cell_info(&z, &iz);
    rve_cell_info(&none, &in);
    double level = p.packing_pressure * 1e-2 / p.thickness; /* the compaction's stress at t */
    NOTE("confinement 0: stress %.4g %.4g Pa (allowed %.4g); none: %.4g %.4g Pa (compaction level %.4g Pa)", iz.stress[0],
         iz.stress[3], 0.005 * level, in.stress[0], in.stress[3], level);
    CHECK(fabs(iz.stress[0]) < 0.005 * level && fabs(iz.stress[3]) < 0.005 * level);
    CHECK(in.stress[0] < -0.1 * level && in.stress[3] < -0.1 * level);
    CHECK(iz.n_broken == 0 && iz.n_bonds == in.n_bonds);
    p.confinement = -2;
    rve_cell x = { 0 };
    CHECK(rve_cell_prepare(&x, &p, &e) == RVE_ERR_BAD_ARG);
    NOTE("%s", e.message);
    CHECK(strstr(e.message, "-2") != NULL && x.block == NULL);
    rve_cell_free(&z);
    rve_cell_free(&none);
    return 0;
}

static int test_rve_size_extremes(void)
{
    rve_params p;
    rve_params_default(&p);
    p.n_particles = 2;
    p.n_large = 0;
    rve_cell c = { 0 };
    rve_error e;
    CHECK(rve_cell_prepare(&c, &p, &e) == RVE_ERR_BAD_ARG);
    NOTE("2 discs: %s", e.message);
    CHECK(strstr(e.message, "cell widths") != NULL);
    CHECK(c.block == NULL && c.s.n == 0);
    /* the size a recipe needs: 8 standard discs compact into a cell too narrow, 9 do not
       (the message says so); 25 with the automatic large disc go without it, 25 with an
       explicit large disc are refused, naming it */
    const int sizes[4][3] = { { 8, -1, 0 }, { 9, -1, 1 }, { 25, -1, 1 }, { 25, 1, 0 } };
    for (int k = 0; k < 4; k++) {
        rve_params_default(&p);
        p.n_particles = sizes[k][0];
        p.n_large = sizes[k][1];
        rve_status st = rve_cell_prepare(&c, &p, &e);
        NOTE("%d particles, n_large %d: %s", sizes[k][0], sizes[k][1], st ? e.message : "prepared");
        CHECK((st == RVE_OK) == sizes[k][2]);
        if (k == 0) CHECK(strstr(e.message, "n_particles = 9 or more") != NULL);
        if (k == 2) CHECK(c.s.n <= 25 && c.s.params.radius_max == p.radius_max);
        if (k == 3) CHECK(strstr(e.message, "1 of them large") != NULL && strstr(e.message, "n_large") != NULL);
        rve_cell_free(&c);
    }
    /* a cell matrix whose area overflows is refused as such, not with NaN widths */
    {
        rve_params_default(&p);
        const double hbig[4] = { 1e300, 0, 0, 1e300 }, x1 = 0, y1 = 0, r1 = 1e-3;
        CHECK(rve_cell_init_discs(&c, &p, hbig, 1, &x1, &y1, &r1, 0, NULL, NULL, NULL, &e) == RVE_ERR_BAD_ARG);
        NOTE("1e300 m cell: %s", e.message);
        CHECK(strstr(e.message, "nan") == NULL && strstr(e.message, "finite") != NULL);
        const double hwide[4] = { 1e150, 0, 0, 1e150 };
        CHECK(rve_cell_init_discs(&c, &p, hwide, 1, &x1, &y1, &r1, 0, NULL, NULL, NULL, &e) == RVE_OK);
        rve_cell_free(&c);
    }
    rve_params_default(&p);
    p.stiffness_ratio = 0.4;
    double r = 0.25e-3;
    CHECK(!rvet_lattice(&c, &p, 50, 100, r));
    CHECK(c.s.n == 5000);
    double eps[4] = { 3e-7, 1e-7, 1e-7, -2e-7 }, s[4], want[4], t = p.thickness;
    CHECK(rvet_lattice_strain(&c, &p, r, eps, s, want) == 0);
    for (int a = 0; a < 4; a++) CHECK_NEAR(s[a], want[a], 1e-5 * fabs(want[0]));
    /* 200 more steps of a growing affine strain: no resultant builds up on any disc */
    double d2[4] = { 1e-5, 0, 0, -1e-5 };
    CHECK(rve_cell_deform(&c, d2, 200, NULL) == RVE_OK);
    rve_cell_stress(&c, s);
    double fres = 0;
    for (int i = 0; i < c.s.n; i++) fres = fmax(fres, fabs(c.fx[i]) + fabs(c.fy[i]));
    NOTE("5000 discs: sigma = %.6g %.6g Pa after 201 steps, largest resultant %.3g N", s[0], s[3], fres);
    CHECK(isfinite(s[0]) && isfinite(s[3]));
    CHECK(fres < 1e-6 * fabs(s[0]) * t * r);
    rve_cell_free(&c);
    return 0;
}

/* The contact loop as first written, one pair at a time with branches: the reference
   that the vector loops (branches as selects, sums in a second pass) must match bit for
   bit. */
static void rvet_forces_reference(rve_cell *c, const double A[4], double wa)
{
    const int n = c->s.n, np = c->s.n_pairs;
    const double *h = c->s.h, dt = c->s.dt, tanphi = c->s.tanphi, olim = c->s.params.overlap_limit;
    const double *x = c->x, *y = c->y, *r = c->r, *vx = c->vx, *vy = c->vy, *om = c->om;
    double *fx = c->fx, *fy = c->fy, *tq = c->tq;
    rve_pair_list *q = &c->pair;
    double s0 = 0, s1 = 0, s2 = 0, s3 = 0, ovmax = -INFINITY, fxi = 0, fyi = 0, tqi = 0;
    int broken = 0, icur = np > 0 ? q->i[0] : 0;
    memset(fx, 0, sizeof(double) * (size_t)n);
    memset(fy, 0, sizeof(double) * (size_t)n);
    memset(tq, 0, sizeof(double) * (size_t)n);
    for (int k = 0; k < np; k++) {
        const int i = q->i[k], j = q->j[k];
        if (i != icur) {
            fx[icur] += fxi; fy[icur] += fyi; tq[icur] += tqi;
            fxi = fyi = tqi = 0;
            icur = i;
        }
        double lx = x[j] - x[i], ly = y[j] - y[i];
        if (q->kx[k] | q->ky[k]) {
            lx += h[0] * q->kx[k] + h[1] * q->ky[k];
            ly += h[2] * q->kx[k] + h[3] * q->ky[k];
        }
        const double d2 = lx * lx + ly * ly, R = r[i] + r[j];
        int st = q->state[k];
        if (st == 0 && d2 >= R * R) continue;
        const double d = sqrt(d2), ov = R - d;
        if (st == 1 && ov <= 0) { q->state[k] = 0; q->fs[k] = 0; q->fn[k] = 0; continue; }
        const double inv = 1.0 / d, nx = lx * inv, ny = ly * inv, tx = -ny, ty = nx;
        const double ai = r[i] - 0.5 * ov, aj = r[j] - 0.5 * ov;
        const double dlx = A[0] * lx + A[1] * ly + dt * (vx[j] - vx[i]);
        const double dly = A[2] * lx + A[3] * ly + dt * (vy[j] - vy[i]);
        const double dut = tx * dlx + ty * dly - (ai * (wa + dt * om[i]) + aj * (wa + dt * om[j]));
        double fs = (st ? q->fs[k] : 0.0) - q->kt[k] * dut, fn = q->kn[k] * ov;
        if (st == 0) st = 1;
        if (st == 2 && (-fn > q->fmax[k] || fabs(fs) > q->fmax[k] + fn * tanphi)) {
            st = 1;
            broken++;
            if (ov <= 0) { q->state[k] = 0; q->fs[k] = 0; q->fn[k] = 0; continue; }
        }
        if (st == 1 && fabs(fs) > fn * tanphi) fs = fs < 0 ? -fn * tanphi : fn * tanphi;
        q->state[k] = st; q->fs[k] = fs; q->fn[k] = fn;
        const double fjx = fn * nx + fs * tx, fjy = fn * ny + fs * ty;
        fxi -= fjx; fyi -= fjy; tqi -= ai * fs;
        fx[j] += fjx; fy[j] += fjy; tq[j] -= aj * fs;
        s0 -= fjx * lx; s1 -= fjx * ly; s2 -= fjy * lx; s3 -= fjy * ly;
        if (ov - olim * R > ovmax) ovmax = ov - olim * R;
    }
    if (np > 0) { fx[icur] += fxi; fy[icur] += fyi; tq[icur] += tqi; }
    const double V = fabs(rve__det2(h)) * c->s.params.thickness;
    c->s.sigma_raw[0] = s0 / V; c->s.sigma_raw[1] = s1 / V;
    c->s.sigma_raw[2] = s2 / V; c->s.sigma_raw[3] = s3 / V;
    c->s.max_overlap = ovmax;
    c->s.n_broken += broken;
}

/* The contacts' part of the tangent as first written (one contact at a time, the 16
   terms in loops); rve_cell_tangent adds the change of volume and the chain rule. */
static void rvet_tangent_reference(const rve_cell *c, double DG[16])
{
    const double *h = c->s.h, V = fabs(rve__det2(h)) * c->s.params.thickness;
    const rve_pair_list *q = &c->pair;
    memset(DG, 0, sizeof(double) * 16);
    for (int k = 0; k < c->s.n_pairs; k++) {
        if (!q->state[k]) continue;
        double ox = h[0] * q->kx[k] + h[1] * q->ky[k], oy = h[2] * q->kx[k] + h[3] * q->ky[k];
        double l[2] = { c->x[q->j[k]] + ox - c->x[q->i[k]], c->y[q->j[k]] + oy - c->y[q->i[k]] };
        double d = sqrt(l[0] * l[0] + l[1] * l[1]);
        if (!(d > 0)) continue;
        const double fn = q->fn[k], fs = q->fs[k], kn = q->kn[k], kt = q->kt[k];
        double n[2] = { l[0] / d, l[1] / d }, t[2] = { -n[1], n[0] };
        double f[2] = { fn * n[0] + fs * t[0], fn * n[1] + fs * t[1] };
        for (int kk = 0; kk < 2; kk++)
            for (int ll = 0; ll < 2; ll++) {
                double w = (kk == 1 && ll == 0) ? 0.5 : ((kk == 0 && ll == 1) ? -0.5 : 0.0);
                double dFn = -kn * d * n[kk] * n[ll], tGn = t[kk] * n[ll], dfs = -kt * d * (tGn - w);
                for (int a = 0; a < 2; a++) {
                    double dfa = dFn * n[a] + fn * t[a] * tGn + dfs * t[a] - fs * n[a] * tGn;
                    for (int b = 0; b < 2; b++) {
                        double v = dfa * l[b] + (b == kk ? f[a] * l[ll] : 0.0);
                        DG[4 * (2 * a + b) + 2 * kk + ll] -= v / V;
                    }
                }
            }
    }
}

/* Forces, pair histories, stress, overlap and broken count of two cells, to the bit. */
static int rvet_same_forces(const rve_cell *a, const rve_cell *b)
{
    size_t nd = sizeof(double) * (size_t)a->s.n, np = (size_t)a->s.n_pairs;
    return a->s.n_pairs == b->s.n_pairs && !memcmp(a->fx, b->fx, nd) && !memcmp(a->fy, b->fy, nd) &&
           !memcmp(a->tq, b->tq, nd) && !memcmp(a->pair.state, b->pair.state, sizeof(int) * np) &&
           !memcmp(a->pair.fs, b->pair.fs, sizeof(double) * np) && !memcmp(a->pair.fn, b->pair.fn, sizeof(double) * np) &&
           !memcmp(a->s.sigma_raw, b->s.sigma_raw, sizeof a->s.sigma_raw) &&
           !memcmp(&a->s.max_overlap, &b->s.max_overlap, sizeof(double)) && a->s.n_broken == b->s.n_broken;
}

/* The contact loop and the tangent in vectors against the one-pair-at-a-time references
   on pairs in every case the law knows: apart and untouched, touching for the first
   time, frictional and opening, bonds holding, breaking in tension, in shear, broken
   while open, sliding, a disc far off (branch vectors of infinite length), zero
   positions of either sign, no pair touching; with the baseline instructions, and AVX2
   and AVX-512 where the processor has them. Then whole runs, baseline against widest. */
static int test_rve_force_kernel(void)
{
    rve_cell c = { 0 }, ref = { 0 }, vec = { 0 };
    CHECK(!rvet_small_cell(&c, 5, 60, 10e6));
    uint64_t rng[4] = { 1, 2, 3, 4 };
    const double A[4] = { 3e-6, -2e-6, 1e-6, -4e-6 }, wa = 1.5e-6;
    int cases[6] = { 0 }, paths = 0;
    for (int round = 0; round < 40; round++) {
        CHECK(rve_cell_copy(&ref, &c, NULL) == RVE_OK);
        rve_pair_list *q = &ref.pair;
        for (int k = 0; k < ref.s.n_pairs; k++) {
            double u = rve__rng_uniform(rng);
            q->state[k] = (int)(3 * rve__rng_uniform(rng));
            q->fs[k] = (u - 0.5) * 4 * q->fmax[k];
            q->fn[k] = rve__rng_uniform(rng) * q->fmax[k];
            if (u < 0.1) q->fmax[k] *= 1e-3; /* bonds that break */
        }
        for (int i = 0; i < ref.s.n; i++) {
            double sc = ref.r[i] * (round % 4 == 0 ? 5e5 : 5e3); /* up to a tenth of r per step */
            ref.vx[i] = sc * (rve__rng_uniform(rng) - 0.5);
            ref.vy[i] = sc * (rve__rng_uniform(rng) - 0.5);
            ref.om[i] = sc / ref.r[i] * (rve__rng_uniform(rng) - 0.5);
            ref.x[i] += 0.2 * ref.r[i] * (rve__rng_uniform(rng) - 0.5);
            ref.y[i] += 0.2 * ref.r[i] * (rve__rng_uniform(rng) - 0.5);
        }
        if (round % 5 == 1) ref.x[round % ref.s.n] = 1e200;
        if (round % 5 == 2) { ref.x[0] = -0.0; ref.y[0] = 0.0; ref.x[1] = 0.0; ref.y[1] = -0.0; }
        if (round % 5 == 3) /* every pair apart: no overlap at all (-inf) */
            for (int i = 0; i < ref.s.n; i++) { ref.x[i] *= 1.5; ref.y[i] *= 1.5; }
        for (int path = 0; path < 3; path++) {
            CHECK(rve_cell_copy(&vec, &ref, NULL) == RVE_OK);
            void (*tangent)(const rve_cell *, double *) = rve__tangent_base;
            bool vok; /* each path's velocities follow its forces (AVX2's and AVX-512's read the resultants from the work array) */
#if RVE__DISPATCH
            if (path == 1 && !__builtin_cpu_supports("avx2")) continue;
            /* AVX-512 only where the step would use it: compiled without contraction */
            if (path == 2 && !(__builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512dq") &&
                               __builtin_cpu_supports("avx512vl") && rve__avx512_unfused()))
                continue;
            if (path == 1) { rve__forces_avx2(&vec, A, wa); vok = rve__velocities_avx2(&vec); tangent = rve__tangent_avx2; }
            else if (path == 2) { rve__forces_avx512(&vec, A, wa); vok = rve__velocities_avx512(&vec); tangent = rve__tangent_avx512; }
            else
#else
            if (path > 0) continue;
#endif
            {
                rve__forces_base(&vec, A, wa);
                vok = rve__velocities_base(&vec);
            }
            paths |= 1 << path;
            rve_cell want = { 0 };
            CHECK(rve_cell_copy(&want, &ref, NULL) == RVE_OK);
            rvet_forces_reference(&want, A, wa);
            int same = rvet_same_forces(&want, &vec);
            if (!same) NOTE("round %d, path %d: vector contact loop differs from the reference", round, path);
            const bool want_ok = rve__velocities_base(&want);
            const size_t nd = sizeof(double) * (size_t)want.s.n;
            if (vok != want_ok || memcmp(&want.s.vmax, &vec.s.vmax, sizeof(double)) || memcmp(want.vx, vec.vx, nd) ||
                memcmp(want.vy, vec.vy, nd) || memcmp(want.om, vec.om, nd)) {
                NOTE("round %d, path %d: vector velocities differ from the baseline's", round, path);
                same = 0;
            }
            double DGv[16], DGw[16];
            tangent(&vec, DGv);
            rvet_tangent_reference(&want, DGw);
            if (memcmp(DGv, DGw, sizeof DGv)) {
                NOTE("round %d, path %d: vector tangent differs from the reference", round, path);
                same = 0;
            }
            if (path == 0)
                for (int k = 0; k < ref.s.n_pairs; k++) {
                    int s0 = ref.pair.state[k], s1 = want.pair.state[k];
                    cases[s0 == 0 ? (s1 ? 1 : 0) : s0 == 1 ? (s1 ? 2 : 3) : (s1 == 2 ? 4 : 5)]++;
                }
            rve_cell_free(&want);
            CHECK(same);
        }
    }
    NOTE("pairs: %d apart, %d new contacts, %d frictional kept, %d opened, %d bonds held, %d broke; instruction sets:%s%s%s",
         cases[0], cases[1], cases[2], cases[3], cases[4], cases[5], paths & 1 ? " baseline" : "", paths & 2 ? " AVX2" : "",
         paths & 4 ? " AVX-512" : "");
    for (int k = 0; k < 6; k++) CHECK(cases[k] > 0);
    CHECK(rve_cell_copy(&ref, &c, NULL) == RVE_OK);
    CHECK(rve_cell_copy(&vec, &c, NULL) == RVE_OK);
    vec.simd = RVE_SIMD_BASELINE;
    const double dH[4] = { 1e-4, 5e-5, -5e-5, -3e-4 };
    /* a rigid drift of every disc (neutral in a periodic cell) by two radii over the run:
       rebuilds that wrap discs back into the cell between a step's positions and its forces */
    for (int i = 0; i < ref.s.n; i++) {
        ref.vx[i] = vec.vx[i] = 2 * ref.r[0] / (3000 * ref.s.dt);
        ref.vy[i] = vec.vy[i] = 0.7 * ref.r[0] / (3000 * ref.s.dt);
    }
    const int rebuilds = ref.s.n_rebuilds;
    CHECK(rve_cell_deform(&ref, dH, 3000, NULL) == RVE_OK);
    CHECK(rve_cell_deform(&vec, dH, 3000, NULL) == RVE_OK);
    NOTE("whole run: %d neighbour-list rebuilds", ref.s.n_rebuilds - rebuilds);
    CHECK(ref.s.n_rebuilds > rebuilds);
    CHECK(rvet_same(&ref, &vec));
    rve_cell_free(&c);
    rve_cell_free(&ref);
    rve_cell_free(&vec);
    return 0;
}


/* ---- settling and the relaxed tangent ------------------------------------------------- */

/* The ~200-disc prepared cell (the paper's recipe at a quarter size, 193 discs at 40 MPa),
   settled tightly. */
static int rvet_settled_cell(rve_cell *c)
{
    rve_params p;
    rve_params_default(&p);
    p.n_particles = 200;
    rve_error e;
    if (rve_cell_prepare(c, &p, &e)) { NOTE("prepare: %s", e.message); return 1; }
    rve_settle tight = { 1000, 2.0, 1000000 };
    bool ok = false;
    if (rve_cell_settle(c, &tight, NULL, &ok, &e)) { NOTE("settle: %s", e.message); return 1; }
    return !ok;
}

static double rvet_stress_diff(const rve_cell *a, const rve_cell *b)
{
    double sa[4], sb[4], m = 0;
    rve_cell_stress(a, sa);
    rve_cell_stress(b, sb);
    for (int k = 0; k < 4; k++) m = fmax(m, fabs(sa[k] - sb[k]));
    return m;
}

/* A trial increment spread over 10 or over 100 DEM steps: the answers differ by the
   dynamics until the cells settle at fixed shape, then agree within a few tol. Bad
   settings are refused by name with the cell untouched; the cap gives settled = false. */
static int test_rve_settle(void)
{
    rve_cell c = { 0 }, a = { 0 }, b = { 0 };
    CHECK(rvet_settled_cell(&c) == 0);
    rve_settle s;
    rve_settle_default(&s);
    CHECK(s.window == 50 && s.tol == 4e3 && s.max_steps == 5000);
    const double dH[3][4] = { { 0, 0, 0, -1e-4 }, { 0, 5e-5, 5e-5, 0 }, { -1e-4, 0, 0, 1e-4 } };
    for (int t = 0; t < 3; t++) {
        CHECK(rve_cell_copy(&a, &c, NULL) == RVE_OK);
        CHECK(rve_cell_copy(&b, &c, NULL) == RVE_OK);
        CHECK(rve_cell_deform(&a, dH[t], 10, NULL) == RVE_OK);
        CHECK(rve_cell_deform(&b, dH[t], 100, NULL) == RVE_OK);
        const double before = rvet_stress_diff(&a, &b);
        int na = -1, nb = -1;
        bool oa = false, ob = false;
        CHECK(rve_cell_settle(&a, &s, &na, &oa, NULL) == RVE_OK);
        CHECK(rve_cell_settle(&b, &s, &nb, &ob, NULL) == RVE_OK);
        const double after = rvet_stress_diff(&a, &b);
        NOTE("dH %d: 10 against 100 steps differ by %.4g Pa unsettled, %.4g Pa settled (%d and %d steps; tol %.3g Pa)",
             t, before, after, na, nb, s.tol);
        CHECK(oa && ob);
        CHECK(na >= s.window && na % s.window == 0 && na <= s.max_steps);
        CHECK(nb >= s.window && nb % s.window == 0 && nb <= s.max_steps);
        CHECK(after <= 3 * s.tol);
        CHECK(before > 30 * after);
    }
    /* the cap: a criterion no window meets; whole windows only, so 120 steps run 100 */
    rve_settle strict = { 50, 1e-9, 120 };
    int n = -1;
    bool ok = true;
    CHECK(rve_cell_copy(&a, &c, NULL) == RVE_OK);
    CHECK(rve_cell_deform(&a, dH[0], 10, NULL) == RVE_OK);
    CHECK(rve_cell_settle(&a, &strict, &n, &ok, NULL) == RVE_OK);
    CHECK(!ok && n == 100);
    CHECK(a.s.steps == c.s.steps + 110);
    CHECK(rve_cell_settle(&a, &strict, NULL, NULL, NULL) == RVE_OK); /* both outputs optional */
    /* bad settings: refused, the field named, the cell and the outputs untouched */
    size_t n0 = 0, n1 = 0;
    unsigned char *img0 = rvet_image(&a, &n0);
    CHECK(img0 != NULL);
    const rve_settle bad[5] = { { 0, 4e3, 5000 }, { 50, 0, 5000 }, { 50, NAN, 5000 }, { 50, INFINITY, 5000 }, { 50, 4e3, 49 } };
    const char *const field[5] = { "settle.window", "settle.tol", "settle.tol", "settle.tol", "settle.max_steps" };
    for (int k = 0; k < 5; k++) {
        rve_error e;
        memset(&e, 0, sizeof e);
        n = -7;
        ok = true;
        CHECK(rve_cell_settle(&a, &bad[k], &n, &ok, &e) == RVE_ERR_BAD_ARG);
        CHECK(e.code == RVE_ERR_BAD_ARG && strstr(e.message, field[k]) != NULL);
        CHECK(n == -7 && ok);
    }
    CHECK(rve_cell_settle(&a, NULL, &n, &ok, NULL) == RVE_ERR_BAD_ARG);
    rve_cell z = { 0 };
    CHECK(rve_cell_settle(&z, &s, &n, &ok, NULL) == RVE_ERR_BAD_ARG);
    unsigned char *img1 = rvet_image(&a, &n1);
    CHECK(img1 != NULL && n0 == n1 && memcmp(img0, img1, n0) == 0);
    free(img0);
    free(img1);
    /* a cell that blows up while settling returns the step's error */
    rve_error e;
    CHECK(rve_cell_copy(&b, &c, NULL) == RVE_OK);
    b.vx[0] = 1e4;
    n = -1;
    ok = true;
    CHECK(rve_cell_settle(&b, &s, &n, &ok, &e) == RVE_ERR_DIVERGED);
    NOTE("blow-up: %s (after %d steps)", e.message, n);
    CHECK(n >= 1 && n == b.s.steps - c.s.steps && !ok);
    rve_cell_free(&a);
    rve_cell_free(&b);
    rve_cell_free(&c);
    return 0;
}

/* Settled finite difference of the stress: +-h on each component of H over 20 steps,
   each side settled tightly. */
static int rvet_settled_fd(const rve_cell *c, double h, double Dfd[16])
{
    rve_cell w = { 0 };
    rve_settle tight = { 1000, 2.0, 1000000 };
    for (int kl = 0; kl < 4; kl++) {
        double sp[4], sm[4];
        for (int sg = -1; sg <= 1; sg += 2) {
            double dH[4] = { 0, 0, 0, 0 };
            bool ok = false;
            dH[kl] = sg * h;
            if (rve_cell_copy(&w, c, NULL) || rve_cell_deform(&w, dH, 20, NULL) ||
                rve_cell_settle(&w, &tight, NULL, &ok, NULL) || !ok || w.s.n_broken != c->s.n_broken) {
                rve_cell_free(&w);
                return 1;
            }
            rve_cell_stress(&w, sg > 0 ? sp : sm);
        }
        for (int ab = 0; ab < 4; ab++) Dfd[4 * ab + kl] = (sp[ab] - sm[ab]) / (2 * h);
    }
    rve_cell_free(&w);
    return 0;
}

/* The relaxed tangent: a lattice against its closed form, the contact stiffness against
   one DEM step's force response, a prepared cell against the finite difference of the
   settled cell, symmetry, softer than the affine tangent, the info, the error paths, and a
   chain whose mechanisms the removal of rattlers does not find. */
static int test_rve_tangent_relaxed(void)
{
    rve_params p;
    rve_params_default(&p);
    rve_cell c = { 0 }, w = { 0 };
    rve_relaxed_info info;
    rve_error e;
    double D[16], Da[16];
    /* triangular lattices, 6 x 6 discs: every disc is a centre of symmetry, so the relaxed
       tangent is the closed form; with k_t = 0 the rotations carry no stiffness and go */
    const double r = 0.25e-3;
    for (int variant = 0; variant < 2; variant++) {
        p.stiffness_ratio = variant ? 0.0 : 1.0;
        CHECK(rvet_lattice(&c, &p, 6, 6, r) == 0);
        double lam, mu;
        rvet_lattice_moduli(&p, r, &lam, &mu);
        CHECK(rve_cell_tangent_relaxed(&c, D, &info, &e) == RVE_OK);
        const double want[16] = { lam + 2 * mu, 0, 0, lam, 0, mu, mu, 0, 0, mu, mu, 0, lam, 0, 0, lam + 2 * mu };
        double emax = 0;
        for (int k = 0; k < 16; k++) emax = fmax(emax, fabs(D[k] - want[k]));
        NOTE("lattice k_t/k_n = %g: lambda + 2 mu %.6g GPa, mu %.6g GPa, max |D - closed form| = %.2e of lambda + 2 mu; "
             "%d unknowns, half band %d", p.stiffness_ratio, D[0] * 1e-9, D[5] * 1e-9, emax / want[0], info.n_unknowns,
             info.half_band);
        CHECK(emax <= 1e-10 * want[0]);
        CHECK(info.n_unknowns == (variant ? 2 * 35 : 3 * 36 - 2));
        CHECK(info.half_band > 0 && info.half_band < info.n_unknowns && info.geometric);
        rve_cell_free(&c);
    }
    rve_params_default(&p);
    /* the prepared cell */
    CHECK(rvet_settled_cell(&c) == 0);
    memset(&info, 0, sizeof info);
    CHECK(rve_cell_tangent_relaxed(&c, D, &info, &e) == RVE_OK);
    rve_cell_tangent(&c, Da);
    int sliding = 0;
    for (int k = 0; k < c.s.n_pairs; k++)
        sliding += c.pair.state[k] == 1 && fabs(c.pair.fs[k]) >= c.pair.fn[k] * c.s.tanphi * (1 - 1e-9);
    NOTE("%d discs, %d pairs (%d sliding): %d unknowns, half band %d, geometric stiffness %s", c.s.n, c.s.n_pairs,
         sliding, info.n_unknowns, info.half_band, info.geometric ? "kept" : "dropped");
    CHECK(info.n_unknowns > 2 * c.s.n && info.n_unknowns <= 3 * c.s.n - 2);
    CHECK(info.half_band >= 2 && info.half_band < info.n_unknowns && info.geometric);
    /* K and B against the step's own forces: the discs moved by the solved fluctuation
       under a small G come out in equilibrium; moved affinely they do not */
    {
        rve__relax_work rw;
        memset(&rw, 0, sizeof rw);
        int nrc, nd, hb;
        CHECK(rve__relax_setup(&c, &rw, &nrc, &nd, &hb, NULL) == RVE_OK);
        double *band = malloc(sizeof(double) * ((size_t)nd * ((size_t)hb + 1) + 5 * (size_t)nd));
        CHECK(band != NULL);
        rw.rhs = band + (size_t)nd * ((size_t)hb + 1);
        rw.diag = rw.rhs + 4 * (size_t)nd;
        rve__relax_assemble(&rw, nrc, nd, hb, true, band);
        for (int j = 0; j < nd; j++) rw.diag[j] = band[((size_t)hb + 1) * (size_t)j];
        int n_fixed = -1;
        CHECK(rve__band_cholesky_base(band, rw.diag, nd, hb, true, &n_fixed) < 0 && n_fixed == 0);
        rve__band_solve_base(band, nd, hb, rw.rhs);
        const double eps = 1e-7;
        for (int ed = 0; ed < 4; ed++) {
            double res[2];
            for (int with = 0; with < 2; with++) {
                CHECK(rve_cell_copy(&w, &c, NULL) == RVE_OK);
                rve_cell_set_at_rest(&w);
                const double dt = w.s.dt;
                for (int i = 0; i < w.s.n && with; i++) {
                    if (rw.dof[i] >= 0) {
                        w.vx[i] = -eps * rw.rhs[4 * rw.dof[i] + ed] / dt;
                        w.vy[i] = -eps * rw.rhs[4 * (rw.dof[i] + 1) + ed] / dt;
                    }
                    if (rw.rdof[i] >= 0) w.om[i] = -eps * rw.rhs[4 * rw.rdof[i] + ed] / dt;
                }
                double G[4] = { 0, 0, 0, 0 };
                G[ed] = eps; /* F = I: the cell's reference state, so dH = G */
                CHECK(rve_cell_deform(&w, G, 1, NULL) == RVE_OK);
                double num = 0;
                for (int i = 0; i < w.s.n; i++) {
                    if (!rw.kept[i]) continue;
                    const double gx = w.fx[i] - c.fx[i], gy = w.fy[i] - c.fy[i], gt = (w.tq[i] - c.tq[i]) / w.r[i];
                    num += gx * gx + gy * gy + gt * gt;
                }
                res[with] = sqrt(num);
            }
            NOTE("G_%d = %g: force change on the kept discs %.3g N moved affinely, %.3g N with the fluctuation (ratio %.2e)",
                 ed, eps, res[0], res[1], res[1] / res[0]);
            /* about 2e-3 (the turning of the shear force and the lever arms' change are
               left out of K to keep it symmetric); without the geometric stiffness 4-5e-3 */
            CHECK(res[1] < 3.5e-3 * res[0]);
        }
        free(band);
        RVE_FREE(rw.block);
    }
    /* against the finite difference of the settled cell */
    double Dfd[16], dmax = 0, emax = 0;
    CHECK(rvet_settled_fd(&c, 1e-5, Dfd) == 0);
    for (int k = 0; k < 16; k++) dmax = fmax(dmax, fabs(Dfd[k]));
    for (int k = 0; k < 16; k++) emax = fmax(emax, fabs(D[k] - Dfd[k]));
    const int main_comp[5] = { 0, 3, 5, 12, 15 };
    double emain = 0;
    for (int k = 0; k < 5; k++) emain = fmax(emain, fabs(D[main_comp[k]] - Dfd[main_comp[k]]) / fabs(Dfd[main_comp[k]]));
    NOTE("relaxed D11 %.5g D1122 %.5g D1212 %.5g D22 %.5g GPa; settled FD %.5g %.5g %.5g %.5g GPa; affine %.5g %.5g %.5g %.5g GPa",
         D[0] * 1e-9, D[3] * 1e-9, D[5] * 1e-9, D[15] * 1e-9, Dfd[0] * 1e-9, Dfd[3] * 1e-9, Dfd[5] * 1e-9,
         Dfd[15] * 1e-9, Da[0] * 1e-9, Da[3] * 1e-9, Da[5] * 1e-9, Da[15] * 1e-9);
    NOTE("relaxed against settled FD: main components within %.3f %%, all within %.3f %% of max |D|", 100 * emain,
         100 * emax / dmax);
    CHECK(emain < 0.01);
    CHECK(emax < 0.005 * dmax);
    /* minor symmetry (symmetrised stress), and major symmetry up to the stress terms */
    double sig[4], smax = 0, asym = 0;
    rve_cell_stress(&c, sig);
    for (int k = 0; k < 4; k++) smax = fmax(smax, fabs(sig[k]));
    for (int kl = 0; kl < 4; kl++) CHECK(D[4 + kl] == D[8 + kl]);
    /* C_ijkl against C_klij: (11, 22), (11, 12), (22, 12); the shear column of H is half of
       the sum of its two columns */
    const double pairs[3][2] = { { D[3], D[12] }, { 0.5 * (D[1] + D[2]), D[4] }, { 0.5 * (D[13] + D[14]), D[7] } };
    for (int k = 0; k < 3; k++) asym = fmax(asym, fabs(pairs[k][0] - pairs[k][1]));
    NOTE("largest asymmetry of the symmetric part %.3g MPa, max |sigma| %.3g MPa", asym * 1e-6, smax * 1e-6);
    CHECK(asym <= 2 * smax);
    /* softer than the affine tangent and positive, along strain modes */
    const double modes[5][4] = { { 1, 0, 0, 0 }, { 0, 0, 0, 1 }, { 0, 1, 1, 0 }, { 1, 0, 0, -1 }, { 0.3, -0.5, -0.5, -1 } };
    for (int k = 0; k < 5; k++) {
        double er = 0, ea = 0;
        for (int ab = 0; ab < 4; ab++)
            for (int kl = 0; kl < 4; kl++) {
                er += modes[k][ab] * D[4 * ab + kl] * modes[k][kl];
                ea += modes[k][ab] * Da[4 * ab + kl] * modes[k][kl];
            }
        NOTE("mode %d: e.D.e relaxed %.4g, affine %.4g GPa (ratio %.3f)", k, er * 1e-9, ea * 1e-9, ea / er);
        CHECK(er > 0 && er < ea);
    }
    /* errors: nothing written */
    double keep[16];
    memcpy(keep, D, sizeof keep);
    rve_cell z = { 0 };
    CHECK(rve_cell_tangent_relaxed(&z, D, &info, &e) == RVE_ERR_BAD_ARG);
    CHECK(rve_cell_tangent_relaxed(&c, NULL, &info, &e) == RVE_ERR_BAD_ARG && strstr(e.message, "D") != NULL);
    CHECK(rve_cell_tangent_relaxed(&c, D, NULL, NULL) == RVE_OK); /* info optional */
    CHECK(memcmp(keep, D, sizeof keep) == 0);
    /* a chain of touching discs along x: every disc has two contacts and the chain wraps,
       but nothing holds it across (zero pivots, held). Its closed form: the axial springs
       in series, D11 = k_n (2r)^2 4 / V = k_n / (5 t); the discs turn so that no tangential
       spring takes the shear, so everything else is 0; the affine tangent has k_t there */
    {
        const double rr = 0.25e-3, hh[4] = { 8 * rr, 0, 0, 10 * rr };
        double x[4], y[4], rad[4];
        int ci[4], cj[4], cb[4];
        for (int k = 0; k < 4; k++) {
            x[k] = (2 * k + 1) * rr; y[k] = 5 * rr; rad[k] = rr;
            ci[k] = k < 3 ? k : 0; cj[k] = k < 3 ? k + 1 : 3; cb[k] = 1;
        }
        rve_cell_free(&w);
        CHECK(rve_cell_init_discs(&w, &p, hh, 4, x, y, rad, 4, ci, cj, cb, &e) == RVE_OK);
        CHECK(rve_cell_tangent_relaxed(&w, D, &info, &e) == RVE_OK);
        rve_cell_tangent(&w, Da);
        const double d11 = p.contact_modulus * rr / (5 * p.thickness);
        double eoff = 0;
        for (int k = 1; k < 16; k++) eoff = fmax(eoff, fabs(D[k]));
        NOTE("chain: D11 %.6g GPa (closed form %.6g), largest other entry %.2e of it (affine D2121 %.4g GPa); %d unknowns, half band %d",
             D[0] * 1e-9, d11 * 1e-9, eoff / d11, Da[10] * 1e-9, info.n_unknowns, info.half_band);
        CHECK_REL(D[0], d11, 1e-12);
        CHECK(eoff <= 1e-12 * d11 && Da[10] > 0.1 * d11);
        CHECK(info.n_unknowns < 3 * 4 - 2);
    }
    rve_cell_free(&c);
    rve_cell_free(&w);
    return 0;
}


/* The predicted fluctuation (rve_cell_tangent_relaxed_modes, rve_cell_deform_predicted):
   zero on a lattice whose discs are centres of symmetry (the affine field is the
   equilibrium); on the prepared cell, the discs' settled non-affine displacement under a
   small G, the unbalanced force after the increment against the affine increment's, the
   settled answers of both within a few tol of each other and of a tight rest, in fewer
   settling steps; bad input refused with the cell untouched. */
static int test_rve_predicted_fluctuation(void)
{
    rve_params p;
    rve_params_default(&p);
    rve_cell c = { 0 }, a = { 0 }, b = { 0 };
    rve_error e;
    double D[16], Dm[16];
    const double r = 0.25e-3;
    CHECK(rvet_lattice(&c, &p, 6, 6, r) == 0);
    double *m = malloc(sizeof(double) * 12 * (size_t)c.s.n);
    CHECK(m != NULL);
    CHECK(rve_cell_tangent_relaxed_modes(&c, Dm, NULL, m, &e) == RVE_OK);
    CHECK(rve_cell_tangent_relaxed(&c, D, NULL, &e) == RVE_OK);
    CHECK(memcmp(D, Dm, sizeof D) == 0);
    double mmax = 0;
    for (int k = 0; k < 12 * c.s.n; k++) mmax = fmax(mmax, fabs(m[k]));
    NOTE("lattice: largest fluctuation per unit strain %.2e r", mmax / r);
    CHECK(mmax <= 1e-9 * r);
    rve_cell_free(&c);
    free(m);

    CHECK(rvet_settled_cell(&c) == 0);
    const int n = c.s.n;
    m = malloc(sizeof(double) * 12 * (size_t)n);
    CHECK(m != NULL);
    CHECK(rve_cell_tangent_relaxed_modes(&c, Dm, NULL, m, &e) == RVE_OK);
    {
        /* the band's factorisation and solve with the baseline instructions: the same bytes */
        double Db[16], *mb = malloc(sizeof(double) * 12 * (size_t)n);
        CHECK(mb != NULL);
        CHECK(rve_cell_copy(&a, &c, NULL) == RVE_OK);
        a.simd = RVE_SIMD_BASELINE;
        CHECK(rve_cell_tangent_relaxed_modes(&a, Db, NULL, mb, &e) == RVE_OK);
        CHECK(memcmp(Db, Dm, sizeof Db) == 0 && memcmp(mb, m, sizeof(double) * 12 * (size_t)n) == 0);
        free(mb);
    }
    /* the settled cell's own fluctuation under G = dH (F = I at the reference state):
       x_after - (I + G) x_before, the mean (a rigid drift) taken off */
    const double dH[4] = { -2e-5, 5e-6, 5e-6, 1e-5 };
    rve_settle tight = { 1000, 2.0, 1000000 };
    bool ok = false;
    CHECK(rve_cell_copy(&a, &c, NULL) == RVE_OK);
    CHECK(rve_cell_deform(&a, dH, 20, NULL) == RVE_OK);
    CHECK(rve_cell_settle(&a, &tight, NULL, &ok, NULL) == RVE_OK && ok);
    CHECK(a.s.n_broken == c.s.n_broken);
    double mean[2] = { 0, 0 }, pmean[2] = { 0, 0 };
    double *q = malloc(sizeof(double) * 4 * (size_t)n);
    CHECK(q != NULL);
    for (int i = 0; i < n; i++) {
        double ux = a.x[i] - ((1 + dH[0]) * c.x[i] + dH[1] * c.y[i]);
        double uy = a.y[i] - (dH[2] * c.x[i] + (1 + dH[3]) * c.y[i]);
        double px = 0, py = 0;
        for (int k = 0; k < 4; k++) {
            px += m[(3 * k + 0) * n + i] * dH[k];
            py += m[(3 * k + 1) * n + i] * dH[k];
        }
        q[4 * i] = ux; q[4 * i + 1] = uy; q[4 * i + 2] = px; q[4 * i + 3] = py;
        mean[0] += ux / n; mean[1] += uy / n; pmean[0] += px / n; pmean[1] += py / n;
    }
    double num = 0, den = 0, aff = 0;
    for (int i = 0; i < n; i++)
        for (int k = 0; k < 2; k++) {
            const double u = q[4 * i + k] - mean[k], pr = q[4 * i + 2 + k] - pmean[k];
            num += (u - pr) * (u - pr);
            den += u * u;
        }
    for (int k = 0; k < 4; k++) aff = fmax(aff, fabs(dH[k]));
    NOTE("settled fluctuation: RMS %.3g r (the affine increment across the cell %.3g r), predicted to %.3g of it", sqrt(den / n) / r,
         aff * c.s.h[0] / r, sqrt(num / den));
    CHECK(den > 0 && sqrt(num / den) < 0.02);
    free(q);
    /* the increment with and without the predictor, then the default rest check */
    rve_settle s;
    rve_settle_default(&s);
    double sr[4], sa[4], sb[4];
    rve_cell_stress(&a, sr);
    CHECK(rve_cell_copy(&a, &c, NULL) == RVE_OK);
    CHECK(rve_cell_copy(&b, &c, NULL) == RVE_OK);
    CHECK(rve_cell_deform(&a, dH, 20, NULL) == RVE_OK);
    CHECK(rve_cell_deform_predicted(&b, dH, 20, m, NULL) == RVE_OK);
    CHECK(a.s.steps == b.s.steps && memcmp(a.s.H, b.s.H, sizeof a.s.H) == 0);
    rve_info ia, ib;
    rve_cell_info(&a, &ia);
    rve_cell_info(&b, &ib);
    int na = 0, nb = 0;
    bool oa = false, ob = false;
    CHECK(rve_cell_settle(&a, &s, &na, &oa, NULL) == RVE_OK && oa);
    CHECK(rve_cell_settle(&b, &s, &nb, &ob, NULL) == RVE_OK && ob);
    rve_cell_stress(&a, sa);
    rve_cell_stress(&b, sb);
    double da = 0, db = 0;
    for (int k = 0; k < 4; k++) {
        da = fmax(da, fabs(sa[k] - sr[k]));
        db = fmax(db, fabs(sb[k] - sr[k]));
    }
    NOTE("after the increment: unbalanced force %.3g affine, %.3g predicted; settled in %d and %d steps, %.4g and %.4g Pa "
         "from the tight rest (tol %.3g Pa)", ia.unbalanced, ib.unbalanced, na, nb, da, db, s.tol);
    CHECK(ib.unbalanced < 0.01 * ia.unbalanced);
    CHECK(nb < na);
    CHECK(da <= 3 * s.tol && db <= 3 * s.tol && db < da);
    CHECK(a.s.n_broken == c.s.n_broken && b.s.n_broken == c.s.n_broken);
    /* bad input: refused by name, the cell untouched */
    size_t n0 = 0, n1 = 0;
    unsigned char *img0 = rvet_image(&b, &n0);
    CHECK(img0 != NULL);
    const double bad_dH[4] = { NAN, 0, 0, 0 };
    memset(&e, 0, sizeof e);
    CHECK(rve_cell_deform_predicted(&b, dH, 20, NULL, &e) == RVE_ERR_BAD_ARG && strstr(e.message, "modes") != NULL);
    CHECK(rve_cell_deform_predicted(&b, dH, 0, m, &e) == RVE_ERR_BAD_ARG && strstr(e.message, "n_steps") != NULL);
    CHECK(rve_cell_deform_predicted(&b, bad_dH, 20, m, &e) == RVE_ERR_BAD_ARG && strstr(e.message, "dH[0]") != NULL);
    CHECK(rve_cell_tangent_relaxed_modes(&b, NULL, NULL, m, &e) == RVE_ERR_BAD_ARG);
    unsigned char *img1 = rvet_image(&b, &n1);
    CHECK(img1 != NULL && n0 == n1 && memcmp(img0, img1, n0) == 0);
    free(img0);
    free(img1);
    free(m);
    rve_cell_free(&a);
    rve_cell_free(&b);
    rve_cell_free(&c);
    return 0;
}

static const test_case rve_tests[] = {
    { "rve_two_disc_normal", test_rve_two_disc_normal },
    { "rve_two_disc_tangential", test_rve_two_disc_tangential },
    { "rve_bond_break_tension", test_rve_bond_break_tension },
    { "rve_bond_break_shear", test_rve_bond_break_shear },
    { "rve_friction_cap", test_rve_friction_cap },
    { "rve_energy_conservation", test_rve_energy_conservation },
    { "rve_lattice_stress", test_rve_lattice_stress },
    { "rve_periodic_boundary", test_rve_periodic_boundary },
    { "rve_prepare_small", test_rve_prepare_small },
    { "rve_tangent_fd", test_rve_tangent_fd },
    { "rve_settle", test_rve_settle },
    { "rve_tangent_relaxed", test_rve_tangent_relaxed },
    { "rve_predicted_fluctuation", test_rve_predicted_fluctuation },
    { "rve_rigid_rotation", test_rve_rigid_rotation },
    { "rve_servo", test_rve_servo },
    { "rve_save_restore", test_rve_save_restore },
    { "rve_threads", test_rve_threads },
    { "rve_force_kernel", test_rve_force_kernel },
    { "rve_pair_growth", test_rve_pair_growth },
    { "rve_thickness_scaling", test_rve_thickness_scaling },
    { "rve_diverged_and_queries", test_rve_diverged_and_queries },
    { "rve_bad_input", test_rve_bad_input },
    { "rve_forged_image", test_rve_forged_image },
    { "rve_steps_rule", test_rve_steps_rule },
    { "rve_import", test_rve_import },
    { "rve_size_extremes", test_rve_size_extremes },
    { "rve_confinement_zero", test_rve_confinement_zero },
    { "rve_confine", test_rve_confine },
    { 0, 0 }
};
