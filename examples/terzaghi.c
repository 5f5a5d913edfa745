/* terzaghi: 1D consolidation of a column drained at the top under a sudden surface load q,
   solved with up_fem.h and compared with Terzaghi's closed-form series.

   Build:  cc -O2 -std=c11 -ffp-contract=off -fopenmp -I. examples/terzaghi.c -llapacke -lm -o build/terzaghi
   Run:    build/terzaghi [--csv FILE] [--out DIR] [--nz N] [--dt S] [--steps N] [--k M2] [--Kf PA]
   Time:   about a second with the defaults.
   Writes: --csv FILE: a line "# E=.. nu=.. k=.. mu=.. Kf=.. n=.. H=.. q=.." then columns t,z,p
           (z = depth below the drained face, m; p in Pa) for every pressure node on the axis
           at about 60 times; --out DIR: DIR/terzaghi.csv and, where gnuplot is installed,
           DIR/terzaghi.png (isochrones against the closed form; when the run reaches none of
           T = 0.05 .. 1, as with k = 0 or dt = 0, its first and last profiles in seconds, the
           reason in the title). A folder gnuplot cannot be given (a line break in its name)
           is refused before anything is written.
   Prints: p0, cv, the largest error |p - exact| / p0 over 0.05 <= cv t / H^2 <= 1 (over the
           part of that window the run reaches; none when it ends before T = 0.05). A run
           that fails leaves no CSV behind. */
#define UPFEM_IMPLEMENTATION
#include "up_fem.h"
#include "examples/example_util.h"

int main(int argc, char **argv)
{
    upfem_poro_case pc;
    upfem_terzaghi_default(&pc);
    int nz = pc.ny, steps = 850, dense = 0, quiet = 0;
    double dt = 1e-3, k = pc.permeability, Kf = pc.fluid_bulk_modulus;
    const char *csv = NULL, *out = NULL;
    ex_option opts[] = {
        { "--nz", EX_INT, &nz, "elements over the height", 1, 4000 },
        { "--dt", EX_DOUBLE, &dt, "time step (s)", 0, 1e12 },
        { "--steps", EX_INT, &steps, "time steps after the load step", 1, 10000000 },
        { "--k", EX_DOUBLE, &k, "permeability (m^2)", 0, 1 },
        { "--Kf", EX_DOUBLE, &Kf, "fluid bulk modulus (Pa)", 1e-3, 1e30 },
        { "--csv", EX_STRING, &csv, "write t,z,p to this file", 0, 0 },
        { "--out", EX_STRING, &out, "folder for terzaghi.csv and terzaghi.png", 0, 0 },
        { "--dense", EX_FLAG, &dense, "use the dense LAPACKE solver instead of the banded one", 0, 0 },
        { "--quiet", EX_FLAG, &quiet, "print only the error line", 0, 0 },
    };
    int r = ex_parse(argc, argv, opts, (int)(sizeof opts / sizeof opts[0]),
                     "usage: terzaghi [options]  (1D consolidation against the closed form)");
    if (r) return r > 0 ? 0 : 2;
    pc.ny = nz;
    pc.permeability = k;
    pc.fluid_bulk_modulus = Kf;
    pc.solver = dense ? UPFEM_SOLVER_DENSE : UPFEM_SOLVER_BANDED;

    /* a folder (or --csv file) gnuplot cannot be given is refused before anything is written */
    if ((r = ex_check_picture_paths("terzaghi", out, csv, "choose another --out, or --csv FILE alone"))) return r;

    upfem_poro_problem pb;
    upfem_error err;
    if (upfem_terzaghi_init(&pb, &pc, &err)) {
        fprintf(stderr, "terzaghi: %s\n", err.message);
        return 1;
    }
    char csv_path[4096] = "";
    if (out) {
        if (ex_mkdir_p(out)) { fprintf(stderr, "terzaghi: cannot create folder '%s'\n", out); return 1; }
        snprintf(csv_path, sizeof csv_path, "%s/terzaghi.csv", out);
        if (!csv) csv = csv_path;
    }
    FILE *f = NULL;
    ex_output fo;
    memset(&fo, 0, sizeof fo);
    if (csv) {
        f = ex_output_open(&fo, csv, "terzaghi");
        if (!f) return 1;
        fprintf(f, "# E=%g nu=%g k=%g mu=%g Kf=%g n=%g H=%g q=%g\nt,z,p\n", pc.young, pc.poisson, pc.permeability,
                pc.fluid_viscosity, pc.fluid_bulk_modulus, pc.porosity, pc.height, pc.load);
    }
    const double H = pc.height;
    int stride = steps / 60 > 1 ? steps / 60 : 1;
    /* the times of the profiles in the CSV, for the picture's isochrones */
    int n_stored = 0;
    double *stored = malloc(sizeof(double) * (size_t)(steps / stride + 2));
    if (!stored) {
        fprintf(stderr, "terzaghi: out of memory\n");
        ex_output_discard(&fo);
        upfem_poro_problem_free(&pb);
        return 1;
    }
    double worst = 0, worst_T = 0, T_first = -1, T_last = -1;
    for (int s = 0; s <= steps; s++) {
        /* step 0 applies the load instantly (dt = 0: undrained); then consolidation */
        if (upfem_model_step(&pb.model, s == 0 ? 0.0 : dt, &err)) {
            fprintf(stderr, "terzaghi: %s\n", err.message);
            ex_output_discard(&fo);
            upfem_poro_problem_free(&pb);
            free(stored);
            return 1;
        }
        if (s % stride == 0 || s == steps) stored[n_stored++] = pb.model.time;
        double t = pb.model.time, T = pb.cv * t / (H * H);
        for (int i = 0; i < pb.mesh.n_nodes; i++) {
            if (fabs(pb.mesh.xy[2 * i]) > 1e-12 || !pb.model.has_dof[3 * i + 2]) continue;
            double z = H - pb.mesh.xy[2 * i + 1];
            if (T >= 0.05 - 1e-12 && T <= 1 + 1e-12) {
                double e = fabs(pb.model.p[i] - upfem_terzaghi_pressure(z, t, H, pb.cv, pb.p0, 200)) / pb.p0;
                if (e > worst) { worst = e; worst_T = T; }
                if (T_first < 0) T_first = T;
                T_last = T;
            }
            if (f && (s % stride == 0 || s == steps)) fprintf(f, "%.10g,%.10g,%.10g\n", t, z, pb.model.p[i]);
        }
    }
    if (f && ex_output_commit(&fo, "terzaghi")) { upfem_poro_problem_free(&pb); free(stored); return 1; }
    if (!quiet) {
        printf("terzaghi: H = %g m, %d elements, dt = %g s, %d steps, bandwidth %d of %d equations\n", H, nz, dt, steps,
               pb.model.bandwidth, pb.model.n_eq);
        printf("terzaghi: p0 = %.6g Pa, cv = %.6g m^2/s, final T = cv t/H^2 = %.4g\n", pb.p0, pb.cv,
               pb.cv * pb.model.time / (H * H));
    }
    char at[64];
    snprintf(at, sizeof at, " (at T = %.4f)", worst_T);
    ex_window_report("terzaghi", "max |p - exact| / p0", "T", 0.05, T_first, T_last, pb.cv * pb.model.time / (H * H),
                     pb.cv * dt / (H * H), k, dt, 100 * worst, at);
    if (csv && !quiet) printf("terzaghi: wrote %s\n", csv);
    int bad = 0;
    if (out && ex_have_gnuplot()) {
        /* The isochrones: for each T of Ts that the run reaches, the stored profile nearest
           to it (each once). When there is none (nothing drains, no time passes, or the run
           ends before T = 0.05), the first and the last profile, in seconds, with a note. */
        const double Ts[5] = { 0.05, 0.1, 0.2, 0.5, 1.0 }, t_end = pb.model.time;
        double tj[5];
        int nj = 0;
        for (int j = 0; pb.cv > 0 && t_end > 0 && j < 5; j++) {
            double want = Ts[j] * H * H / pb.cv, best = stored[0];
            for (int i = 1; i < n_stored; i++)
                if (fabs(stored[i] - want) < fabs(best - want)) best = stored[i];
            if (want > t_end * (1 + 1e-9) && fabs(best - want) > 0.1 * want) continue;
            if (nj > 0 && tj[nj - 1] == best) continue;
            tj[nj++] = best;
        }
        char note[160] = "";
        int in_seconds = nj == 0;
        if (in_seconds) {
            tj[nj++] = stored[0];
            if (stored[n_stored - 1] != stored[0]) tj[nj++] = stored[n_stored - 1];
            if (k == 0 || dt == 0) snprintf(note, sizeof note, "\\n(%s)", ex_no_drain_reason(k, dt));
            else snprintf(note, sizeof note, "\\n(the run ends at T = %.3g, before T = 0.05)", pb.cv * t_end / (H * H));
        }
        char gp[4200], png[4200], qpng[8500], qcsv[8500];
        snprintf(png, sizeof png, "%s/terzaghi.png", out);
        ex_gp_quote(qcsv, sizeof qcsv, csv); /* checked before the run */
        FILE *g = ex_gp_begin("terzaghi", out, "terzaghi.gp", gp, sizeof gp);
        bad = !g;
        if (g) {
            ex_gp_file(qpng, sizeof qpng, out, "terzaghi.png");
            fprintf(g, "set terminal pngcairo size 800,600\nset output %s\nset datafile separator ','\n", qpng);
            fprintf(g, "set xlabel 'p / p_0'\nset ylabel 'depth z / H'\nset yrange [1:0]\nset key bottom left\n");
            fprintf(g, "set title \"Terzaghi consolidation: up\\\\_fem (points) and closed form (lines)%s\"\n", note);
            fprintf(g, "H=%.17g; cv=%.17g; p0=%.17g\n", H, pb.cv, pb.p0);
            /* the series, or at small T (where it converges slowly) the semi-infinite column's
               erf, whose reflection from the base is below 1e-11 there; T = 0: undrained */
            fprintf(g, "u(z,T)=T<=0 ? 1 : T<0.01 ? erf(z/(2*sqrt(T))) : "
                       "sum [k=0:100] 4/((2*k+1)*pi)*sin((2*k+1)*pi*z/2)*exp(-((2*k+1)*pi/2)**2*T)\n");
            fprintf(g, "set parametric\nset trange [0:1]\nplot ");
            for (int j = 0; j < nj; j++) {
                char title[96];
                if (in_seconds) snprintf(title, sizeof title, "t = %.4g s (T = %.3g)", tj[j], pb.cv * tj[j] / (H * H));
                else snprintf(title, sizeof title, "T = %.3f", pb.cv * tj[j] / (H * H));
                fprintf(g, "%s using (abs($1-%.17g)<=1e-6*%.17g ? $3/p0 : 1/0):($2/H) "
                           "with points pt 7 ps 0.6 lc %d title '%s', "
                           "u(t,%.17g*cv/H**2), t with lines lc %d notitle%s",
                        qcsv, tj[j], tj[j], j + 1, title, tj[j], j + 1, j < nj - 1 ? ", " : "\n");
            }
            bad = ex_gp_end("terzaghi", g, gp, png, quiet) != 0;
        }
    }
    free(stored);
    upfem_poro_problem_free(&pb);
    return bad;
}
