/* mandel: Mandel's problem in plane strain (rigid smooth platens pressing a total force 2F
   on a specimen 2a wide, drained traction-free sides), on the quarter model, with
   up_fem.h; the centre pressure is compared with the closed form and shows the
   Mandel-Cryer rise above its initial value.

   Build:  cc -O2 -std=c11 -ffp-contract=off -fopenmp -I. examples/mandel.c -llapacke -lm -o build/mandel
   Run:    build/mandel [--csv FILE] [--out DIR] [--nx N] [--ny N] [--dt S] [--steps N] [--k M2] [--Kf PA]
   Time:   about a second with the defaults.
   Writes: --csv FILE: a line "# E=.. nu=.. k=.. mu=.. Kf=.. n=.. a=.. F=.." then columns
           t,p_center (s, Pa); --out DIR: DIR/mandel.csv and, where gnuplot is installed,
           DIR/mandel.png (on a log axis of c t/a^2 from 1e-3 to 1; when no step lies there,
           as with k = 0 or dt = 0, against t in seconds, or against the step when no time
           passes, the reason in the title). A folder gnuplot cannot be given (a line break in
           its name) is refused before anything is written.
   Prints: p0, the largest error |p - exact| / p0 over 0.01 <= c t / a^2 <= 1 (over the part
           of that window the run reaches; none when it ends before 0.01), the peak. A run
           that fails leaves no CSV behind. */
#define UPFEM_IMPLEMENTATION
#include "up_fem.h"
#include "examples/example_util.h"

int main(int argc, char **argv)
{
    upfem_poro_case pc;
    upfem_mandel_default(&pc);
    int nx = pc.nx, ny = pc.ny, steps = 500, dense = 0, quiet = 0;
    double dt = -1, k = pc.permeability, Kf = pc.fluid_bulk_modulus;
    const char *csv = NULL, *out = NULL;
    ex_option opts[] = {
        { "--nx", EX_INT, &nx, "elements across the half width", 1, 2000 },
        { "--ny", EX_INT, &ny, "elements over the half height", 1, 2000 },
        { "--dt", EX_DOUBLE, &dt, "time step (s); -1 = 0.002 a^2/c", -1, 1e12 },
        { "--steps", EX_INT, &steps, "time steps after the load step", 1, 10000000 },
        { "--k", EX_DOUBLE, &k, "permeability (m^2)", 0, 1 },
        { "--Kf", EX_DOUBLE, &Kf, "fluid bulk modulus (Pa)", 1e-3, 1e30 },
        { "--csv", EX_STRING, &csv, "write t,p_center to this file", 0, 0 },
        { "--out", EX_STRING, &out, "folder for mandel.csv and mandel.png", 0, 0 },
        { "--dense", EX_FLAG, &dense, "use the dense LAPACKE solver instead of the banded one", 0, 0 },
        { "--quiet", EX_FLAG, &quiet, "print only the error line", 0, 0 },
    };
    int r = ex_parse(argc, argv, opts, (int)(sizeof opts / sizeof opts[0]),
                     "usage: mandel [options]  (Mandel's problem against the closed form)");
    if (r) return r > 0 ? 0 : 2;
    if (dt < 0 && dt != -1) { fprintf(stderr, "mandel: --dt must be >= 0 or -1\n"); return 2; }
    /* a folder (or --csv file) gnuplot cannot be given is refused before anything is written */
    if ((r = ex_check_picture_paths("mandel", out, csv, "choose another --out, or --csv FILE alone"))) return r;
    pc.nx = nx;
    pc.ny = ny;
    pc.permeability = k;
    pc.fluid_bulk_modulus = Kf;
    pc.solver = dense ? UPFEM_SOLVER_DENSE : UPFEM_SOLVER_BANDED;
    upfem_poro_problem pb;
    upfem_error err;
    if (upfem_mandel_init(&pb, &pc, &err)) {
        fprintf(stderr, "mandel: %s\n", err.message);
        return 1;
    }
    const double a = pc.width;
    if (dt == -1) dt = pb.cv > 0 ? 0.002 * a * a / pb.cv : 1.0;
    char csv_path[4096];
    if (out) {
        if (ex_mkdir_p(out)) { fprintf(stderr, "mandel: cannot create folder '%s'\n", out); return 1; }
        snprintf(csv_path, sizeof csv_path, "%s/mandel.csv", out);
        if (!csv) csv = csv_path;
    }
    FILE *f = NULL;
    ex_output fo;
    memset(&fo, 0, sizeof fo);
    if (csv) {
        f = ex_output_open(&fo, csv, "mandel");
        if (!f) return 1;
        fprintf(f, "# E=%g nu=%g k=%g mu=%g Kf=%g n=%g a=%g F=%g\nt,p_center\n", pc.young, pc.poisson, pc.permeability,
                pc.fluid_viscosity, pc.fluid_bulk_modulus, pc.porosity, a, pc.load);
    }
    double worst = 0, peak = 0, peak_exact = 0, T_first = -1, T_last = -1;
    int n_shown = 0; /* steps inside the picture's range 1e-3 <= c t/a^2 <= 1 */
    for (int s = 0; s <= steps; s++) {
        if (upfem_model_step(&pb.model, s == 0 ? 0.0 : dt, &err)) {
            fprintf(stderr, "mandel: %s\n", err.message);
            ex_output_discard(&fo);
            upfem_poro_problem_free(&pb);
            return 1;
        }
        double t = pb.model.time, T = pb.cv * t / (a * a), p = pb.model.p[pb.centre_node];
        double pe = upfem_mandel_pressure(0, t > 0 ? t : 1e-300, a, pc.load, pc.poisson, pb.nu_undrained,
                                          pb.skempton_b, pb.cv, 300);
        if (T >= 0.01 - 1e-12 && T <= 1 + 1e-12) {
            if (fabs(p - pe) / pb.p0 > worst) worst = fabs(p - pe) / pb.p0;
            if (T_first < 0) T_first = T;
            T_last = T;
        }
        if (T >= 1e-3 && T <= 1) n_shown++;
        if (p > peak) peak = p;
        if (pe > peak_exact) peak_exact = pe;
        if (f) fprintf(f, "%.10g,%.10g\n", t, p);
    }
    if (f && ex_output_commit(&fo, "mandel")) { upfem_poro_problem_free(&pb); return 1; }
    if (!quiet) {
        printf("mandel: a = %g m, %dx%d elements, dt = %g s, %d steps, bandwidth %d of %d equations\n", a, nx, ny, dt,
               steps, pb.model.bandwidth, pb.model.n_eq);
        printf("mandel: B = %.6g, nu_u = %.6g, c = %.6g m^2/s, p0 = %.6g Pa\n", pb.skempton_b, pb.nu_undrained, pb.cv,
               pb.p0);
        printf("mandel: peak centre pressure / p0 = %.4f (closed form %.4f): the Mandel-Cryer rise\n", peak / pb.p0,
               peak_exact / pb.p0);
    }
    ex_window_report("mandel", "max |p_center - exact| / p0", "c t/a^2", 0.01, T_first, T_last, pb.cv * pb.model.time / (a * a),
                     pb.cv * dt / (a * a), pc.permeability, dt, 100 * worst, "");
    if (csv && !quiet) printf("mandel: wrote %s\n", csv);
    int bad = 0;
    if (out && ex_have_gnuplot()) {
        /* On a log axis of c t/a^2 from 1e-3 to 1 when some step lies there; otherwise (nothing
           drains, no time passes, the run ends before 1e-3 or its steps jump over the range)
           against t in seconds, or against the step when no time passes, with a note. */
        const double t_end = pb.model.time, T_end = pb.cv * t_end / (a * a);
        char note[160] = "";
        if (!n_shown) {
            if (pb.cv == 0 || t_end == 0) snprintf(note, sizeof note, "\\n(%s)", ex_no_drain_reason(pc.permeability, dt));
            else if (T_end < 1e-3) snprintf(note, sizeof note, "\\n(the run ends at c t/a^2 = %.3g, before 1e-3)", T_end);
            else snprintf(note, sizeof note, "\\n(steps of %.3g in c t/a^2 jump over 1e-3 to 1)", pb.cv * dt / (a * a));
        }
        /* the closed form as T, p/p0: over the log axis, or over the run's own times */
        int exact = pb.cv > 0 && t_end > 0;
        char gp[4200], png[4200], ex[4200], qpng[8500], qcsv[8500], qex[8500];
        snprintf(png, sizeof png, "%s/mandel.png", out);
        snprintf(ex, sizeof ex, "%s/mandel_exact.csv", out);
        FILE *e = exact ? fopen(ex, "w") : NULL;
        if (exact && !e) { fprintf(stderr, "mandel: cannot write '%s'\n", ex); bad = 1; }
        if (e) {
            fprintf(e, "T,p_over_p0\n");
            for (int i = n_shown ? 1 : 0; i <= 400; i++) {
                double T = n_shown ? pow(10.0, -3 + 3.0 * i / 400) : T_end * i / 400, t = T * a * a / pb.cv;
                fprintf(e, "%.8g,%.8g\n", T, upfem_mandel_pressure(0, t > 0 ? t : 1e-300, a, pc.load, pc.poisson,
                                                                  pb.nu_undrained, pb.skempton_b, pb.cv, 300) / pb.p0);
            }
            if (fclose(e)) { fprintf(stderr, "mandel: error writing '%s'\n", ex); bad = 1; }
        }
        ex_gp_quote(qcsv, sizeof qcsv, csv); /* checked before the run */
        FILE *g = bad ? NULL : ex_gp_begin("mandel", out, "mandel.gp", gp, sizeof gp);
        bad = !g;
        if (g) {
            ex_gp_file(qpng, sizeof qpng, out, "mandel.png");
            ex_gp_file(qex, sizeof qex, out, "mandel_exact.csv");
            fprintf(g, "set terminal pngcairo size 800,600\nset output %s\nset datafile separator ','\n", qpng);
            fprintf(g, "set ylabel 'p_{centre} / p_0'\nset grid\n");
            fprintf(g, "set title \"Mandel's problem: centre pressure (Mandel-Cryer rise)%s\"\n", note);
            if (n_shown) {
                fprintf(g, "set logscale x\nset xrange [1e-3:1]\nset xlabel 'c t / a^2'\n");
                fprintf(g, "plot %s using ($1*%.17g):($2/%.17g) with points pt 7 ps 0.5 title 'up\\_fem', "
                           "%s using 1:2 with lines lw 2 title 'closed form'\n", qcsv, pb.cv / (a * a), pb.p0, qex);
            } else {
                /* one row per step in the CSV: the row's number is the step */
                fprintf(g, "set offsets 0, 0, graph 0.05, graph 0.05\nset key center right\n");
                fprintf(g, "set xlabel '%s'\n", t_end > 0 ? "t (s)" : "step");
                fprintf(g, "plot %s using %s:($2/%.17g) with points pt 7 ps 0.5 title 'up\\_fem', ", qcsv,
                        t_end > 0 ? "1" : "0", pb.p0);
                if (exact) fprintf(g, "%s using ($1*%.17g):2 with lines lw 2 title 'closed form'\n", qex, a * a / pb.cv);
                else fprintf(g, "1 with lines lw 2 title 'closed form: p = p_0 (c t/a^2 = 0)'\n");
            }
            bad = ex_gp_end("mandel", g, gp, png, quiet) != 0;
        }
    }
    upfem_poro_problem_free(&pb);
    return bad;
}
