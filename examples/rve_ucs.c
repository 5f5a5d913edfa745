/* rve_ucs: unconfined compression of the bonded sandstone cell (paper Table 2: UCS, E).

   Prepares the default 749-disc cell from the paper's recipe (or loads / imports one),
   unloads it from its isotropic confinement, then compresses it axially (H22
   strain-controlled, sigma11 held at 0 by the servo, quasi-static) past the peak.
   Prints UCS, Young's modulus E (least-squares slope of sigma1(eps1) between 10 % and
   50 % of UCS before the peak), porosity, coordination, and E t, UCS t (N/m, which do
   not depend on the thickness t).

   Compile: cc -O2 -std=c11 -ffp-contract=off -fopenmp -I. examples/rve_ucs.c -llapacke -lm -o build/rve_ucs
   Run:     ./build/rve_ucs [--csv FILE] [--seed N] [--thickness T] [--strain-per-step S]
                            [--import FILE] [--load FILE] [--save FILE] [--max-strain E]
                            [--particles N (standard discs inserted before rattler removal)]
                            [--chains FILE (force network of the initial, confined cell)]
            about 4 s with the defaults (2.5 s of it preparing the cell).
   Writes:  FILE of --csv: first line "# particles=N thickness=T seed=S", then the columns
            eps1,sigma1,sigma3,porosity,broken (compression positive, Pa); FILE of --save;
            FILE of --chains: x0,y0,x1,y1,fn,bonded per contact (m, N tension positive), the
            paper's Fig. 2b network.
*/
#define _POSIX_C_SOURCE 200809L
#define RVE_IMPLEMENTATION
#include "rve.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

static double now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static void usage(void)
{
    fprintf(stderr, "usage: rve_ucs [--csv FILE] [--seed N] [--thickness T] [--strain-per-step S]\n"
                    "               [--import FILE] [--load FILE] [--save FILE] [--max-strain E]\n"
                    "               [--particles N] [--chains FILE]\n");
}

/* Servo both normal stresses to -p (shear strain held) until within tol Pa, quietly. */
static int hold_isotropic(rve_cell *c, double p, double tol, double rate)
{
    rve_control u;
    memset(&u, 0, sizeof u);
    u.servo[0] = u.servo[3] = 1;
    u.stress[0] = u.stress[3] = -p;
    u.max_rate = rate;
    for (int k = 0; k < 400; k++) {
        rve_error e;
        if (rve_cell_deform_mixed(c, &u, 500, &e)) { fprintf(stderr, "rve_ucs: %s\n", e.message); return 1; }
        rve_info in;
        rve_cell_info(c, &in);
        if (fabs(in.stress[0] + p) < tol && fabs(in.stress[3] + p) < tol && in.unbalanced < 0.01) return 0;
    }
    fprintf(stderr, "rve_ucs: no isotropic equilibrium at %g Pa\n", p);
    return 1;
}

int main(int argc, char **argv)
{
    const char *csv = NULL, *import = NULL, *load = NULL, *save = NULL, *chains = NULL;
    double thickness = 0, sps = 2e-7, max_strain = 0.02;
    long long seed = -1;
    int particles = 0;
    for (int a = 1; a < argc; a++) {
        const char *o = argv[a], *v = a + 1 < argc ? argv[a + 1] : NULL;
        if (!v) { usage(); return 2; }
        if (!strcmp(o, "--csv")) csv = v;
        else if (!strcmp(o, "--seed")) seed = atoll(v);
        else if (!strcmp(o, "--thickness")) thickness = atof(v);
        else if (!strcmp(o, "--strain-per-step")) sps = atof(v);
        else if (!strcmp(o, "--import")) import = v;
        else if (!strcmp(o, "--load")) load = v;
        else if (!strcmp(o, "--save")) save = v;
        else if (!strcmp(o, "--max-strain")) max_strain = atof(v);
        else if (!strcmp(o, "--particles")) particles = atoi(v);
        else if (!strcmp(o, "--chains")) chains = v;
        else { usage(); return 2; }
        a++;
    }
    if (!(sps > 0 && sps < 1e-3) || !(max_strain > 0 && max_strain < 0.5) || thickness < 0) {
        fprintf(stderr, "rve_ucs: --strain-per-step in (0, 1e-3), --max-strain in (0, 0.5), --thickness > 0\n");
        return 2;
    }
    rve_params p;
    rve_params_default(&p);
    if (seed >= 0) p.seed = (uint64_t)seed;
    if (thickness > 0) p.thickness = thickness;
    if (particles > 0) p.n_particles = particles;
    rve_cell c = { 0 };
    rve_error e;
    double t0 = now();
    rve_status st;
    const char *origin;
    if (import) { st = rve_cell_import(&c, &p, import, thickness, &e); origin = import; }
    else if (load) { st = rve_cell_load_file(&c, load, &e); origin = load; }
    else { st = rve_cell_prepare(&c, &p, &e); origin = "prepared"; }
    if (st) { fprintf(stderr, "rve_ucs: %s\n", e.message); return 1; }
    if (load && thickness > 0) {
        fprintf(stderr, "rve_ucs: --thickness applies to prepared or imported cells, not to --load\n");
        return 2;
    }
    double t_prep = now() - t0;
    if (save && rve_cell_save_file(&c, save, &e)) { fprintf(stderr, "rve_ucs: %s\n", e.message); return 1; }
    rve_info in;
    rve_cell_info(&c, &in);
    double t = c.s.params.thickness;
    printf("cell: %s, %d discs, porosity %.4f, coordination %.3f, thickness %.4g m, stress %.3g %.3g MPa (%.1f s)\n",
           origin, in.n_discs, in.porosity, in.coordination, t, in.stress[0] * 1e-6, in.stress[3] * 1e-6, t_prep);
    double porosity0 = in.porosity, z0 = in.coordination;
    if (chains) {
        int nc = rve_cell_force_chains(&c, NULL, 0);
        rve_chain *ch = malloc(sizeof(rve_chain) * (size_t)(nc > 0 ? nc : 1));
        FILE *g = fopen(chains, "w");
        if (!ch || !g) { fprintf(stderr, "rve_ucs: cannot write %s\n", chains); return 1; }
        rve_cell_force_chains(&c, ch, nc);
        fprintf(g, "x0,y0,x1,y1,fn,bonded\n");
        for (int k = 0; k < nc; k++)
            fprintf(g, "%.8g,%.8g,%.8g,%.8g,%.8g,%d\n", ch[k].x0, ch[k].y0, ch[k].x1, ch[k].y1, ch[k].fn, ch[k].bonded);
        fclose(g);
        free(ch);
    }
    int n0 = in.n_discs;

    /* unload to zero stress, then compress axially with sigma11 = 0 */
    if (hold_isotropic(&c, 0.0, 1e4, 2e-5)) return 1;
    rve_cell_set_reference(&c);
    rve_cell_info(&c, &in);
    printf("unloaded: stress %.3g %.3g kPa, porosity %.4f, coordination %.3f, %d bonds\n",
           in.stress[0] * 1e-3, in.stress[3] * 1e-3, in.porosity, in.coordination, in.n_bonds);

    /* the affine contact tangent's uniaxial-stress modulus, for comparison with the
       relaxed response measured below (sigma11 = 0 eliminates H11) */
    double D[16];
    rve_cell_tangent(&c, D);
    double E_affine = D[15] - D[12] * D[3] / D[0];
    FILE *f = NULL;
    if (csv) {
        f = fopen(csv, "w");
        if (!f) { fprintf(stderr, "rve_ucs: cannot write %s\n", csv); return 1; }
        fprintf(f, "# particles=%d thickness=%.6g seed=%llu\n", in.n_discs, t, import ? 0ull : (unsigned long long)c.s.params.seed);
        fprintf(f, "eps1,sigma1,sigma3,porosity,broken\n");
        fprintf(f, "%.8g,%.8g,%.8g,%.8g,%d\n", 0.0, -in.stress[3], -in.stress[0], in.porosity, in.n_broken);
    }
    int chunk = (int)ceil(1e-5 / sps); /* one record per 1e-5 strain */
    rve_control ctl;
    memset(&ctl, 0, sizeof ctl);
    ctl.servo[0] = 1;
    ctl.stress[0] = 0;
    ctl.dH[3] = -sps * chunk;
    ctl.max_rate = 5 * sps > 1e-6 ? 5 * sps : 1e-6;
    int cap = (int)(max_strain / (sps * chunk)) + 2, m = 0;
    double *e1 = malloc(sizeof(double) * 2 * (size_t)cap), *s1 = e1 + cap;
    if (!e1) return 1;
    double peak = 0, peak_eps = 0, t1 = now();
    int peak_k = 0, peak_broken = 0;
    long long steps = 0;
    e1[m] = 0; s1[m++] = -in.stress[3];
    while (m < cap) {
        if (rve_cell_deform_mixed(&c, &ctl, chunk, &e)) { fprintf(stderr, "rve_ucs: %s\n", e.message); return 1; }
        steps += chunk;
        rve_cell_info(&c, &in);
        double eps = -(in.F[3] - 1) + 0.0, sig = -in.stress[3];
        e1[m] = eps; s1[m] = sig;
        if (sig > peak) { peak = sig; peak_eps = eps; peak_k = m; peak_broken = in.n_broken; }
        m++;
        if (f) fprintf(f, "%.8g,%.8g,%.8g,%.8g,%d\n", eps, sig, -in.stress[0], in.porosity, in.n_broken);
        if (eps > max_strain || (eps > peak_eps + 2e-4 && sig < 0.5 * peak)) break;
    }
    double t_run = now() - t1;
    if (f) fclose(f);
    /* E: least squares over the pre-peak points with 0.1 UCS <= sigma1 <= 0.5 UCS */
    double sx = 0, sy = 0, sxx = 0, sxy = 0;
    int nfit = 0;
    for (int k = 0; k <= peak_k; k++)
        if (s1[k] >= 0.1 * peak && s1[k] <= 0.5 * peak) {
            sx += e1[k]; sy += s1[k]; sxx += e1[k] * e1[k]; sxy += e1[k] * s1[k]; nfit++;
        }
    double E = nfit >= 2 ? (nfit * sxy - sx * sy) / (nfit * sxx - sx * sx) : NAN;
    printf("UCS %.4g MPa at eps1 = %.4f %%, E %.4g GPa (fit over %d points), UCS/E = %.3g\n",
           peak * 1e-6, 100 * peak_eps, E * 1e-9, nfit, peak / E);
    printf("E t = %.4g N/m, UCS t = %.4g N/m; paper: UCS 24.9 MPa, E 11.0 GPa (UCS/E = %.3g)\n",
           E * t, peak * t, 24.9 / 11000.0);
    printf("UCS is a prediction (t was chosen for E only): bonds fail near the contact strain c/(2 E_c) = %.3g,\n"
           "which sets UCS/E whatever t is, so UCS cannot follow 24.9 MPa without another micro-parameter\n",
           c.s.params.cohesion * c.s.params.cohesion_factor / (2 * c.s.params.contact_modulus));
    printf("affine tangent at the start: E %.4g GPa, %.2f times the measured E\n", E_affine * 1e-9, E_affine / E);
    printf("porosity %.4f, coordination %.3f, %d discs, broken bonds at the peak %d of %d\n",
           porosity0, z0, n0, peak_broken, in.n_initial_contacts);
    printf("strain per step %.3g: %lld steps in %.2f s (%.1f us/step); total run %.1f s\n",
           sps, steps, t_run, 1e6 * t_run / (double)steps, now() - t0);
    free(e1);
    rve_cell_free(&c);
    return 0;
}
