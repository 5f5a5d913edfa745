/* Helpers shared by the example programs: a table-driven flag parser that refuses
   malformed or out-of-range values, folder creation, and optional gnuplot pictures
   (gnuplot started without a shell, every path quoted for gnuplot itself).
   Everything is static; include it in one program file. POSIX (mkdir, fork, execvp). */
#ifndef FEMDEM_EXAMPLE_UTIL_H
#define FEMDEM_EXAMPLE_UTIL_H

#include <errno.h>
#include <limits.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/types.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

typedef enum ex_kind { EX_DOUBLE, EX_INT, EX_STRING, EX_FLAG } ex_kind;

typedef struct ex_option {
    const char *name;  /* "--nz" */
    ex_kind kind;
    void *value;       /* double*, int*, const char**, int* (flag set to 1) */
    const char *help;  /* meaning and unit */
    double lo, hi;     /* accepted range for numbers (inclusive) */
} ex_option;

static inline int ex_parse_double(const char *s, double lo, double hi, double *out)
{
    if (!s || !*s) return -1;
    char *end = NULL;
    errno = 0;
    double v = strtod(s, &end);
    if (errno || !end || *end || !isfinite(v) || v < lo || v > hi) return -1;
    *out = v;
    return 0;
}

static inline int ex_parse_int(const char *s, double lo, double hi, int *out)
{
    if (!s || !*s) return -1;
    char *end = NULL;
    errno = 0;
    long v = strtol(s, &end, 10);
    if (errno || !end || *end || v < INT_MIN || v > INT_MAX || (double)v < lo || (double)v > hi) return -1;
    *out = (int)v;
    return 0;
}

/* A help text that names its default itself, "(default ...)" (a value chosen later, or a
   sentinel such as -1 or 0 that stands for something), is printed as it is. */
static inline void ex_usage(FILE *f, const char *usage, const ex_option *opts, int n)
{
    fprintf(f, "%s\noptions:\n", usage);
    for (int i = 0; i < n; i++) {
        const ex_option *o = &opts[i];
        if (o->kind != EX_FLAG && strstr(o->help, "(default")) {
            fprintf(f, "  %-18s %s\n", o->name, o->help);
            continue;
        }
        switch (o->kind) {
        case EX_DOUBLE: fprintf(f, "  %-18s %s (default %g)\n", o->name, o->help, *(const double *)o->value); break;
        case EX_INT: fprintf(f, "  %-18s %s (default %d)\n", o->name, o->help, *(const int *)o->value); break;
        case EX_STRING: {
            const char *v = *(const char *const *)o->value;
            fprintf(f, "  %-18s %s (default %s)\n", o->name, o->help, v ? v : "none");
            break;
        }
        case EX_FLAG: fprintf(f, "  %-18s %s\n", o->name, o->help); break;
        }
    }
    fprintf(f, "  %-18s %s\n", "--help", "this list");
}

/* Returns 0 to go on, 1 when --help was shown, -1 on a bad flag (message on stderr).
   seen (n entries, may be NULL): 1 for each option given. */
static inline int ex_parse_seen(int argc, char **argv, const ex_option *opts, int n, const char *usage, int *seen)
{
    if (seen) memset(seen, 0, sizeof(int) * (size_t)n);
    for (int a = 1; a < argc; a++) {
        const char *arg = argv[a];
        if (strcmp(arg, "--help") == 0 || strcmp(arg, "-h") == 0) {
            ex_usage(stdout, usage, opts, n);
            return 1;
        }
        const ex_option *o = NULL;
        for (int i = 0; i < n; i++)
            if (strcmp(arg, opts[i].name) == 0) o = &opts[i];
        if (!o) {
            fprintf(stderr, "unknown option '%s' (try --help)\n", arg);
            return -1;
        }
        if (seen) seen[o - opts] = 1;
        if (o->kind == EX_FLAG) {
            *(int *)o->value = 1;
            continue;
        }
        if (a + 1 >= argc) {
            fprintf(stderr, "option %s needs a value\n", o->name);
            return -1;
        }
        const char *v = argv[++a];
        int bad = 0;
        if (o->kind == EX_DOUBLE) bad = ex_parse_double(v, o->lo, o->hi, (double *)o->value);
        else if (o->kind == EX_INT) bad = ex_parse_int(v, o->lo, o->hi, (int *)o->value);
        else if (!*v) bad = -1;
        else *(const char **)o->value = v;
        if (bad) {
            if (o->kind == EX_STRING) fprintf(stderr, "option %s: empty value\n", o->name);
            else if (o->kind == EX_INT) fprintf(stderr, "option %s: '%s' is not an integer in [%.0f, %.0f]\n", o->name, v, o->lo, o->hi);
            else fprintf(stderr, "option %s: '%s' is not a number in [%g, %g]\n", o->name, v, o->lo, o->hi);
            return -1;
        }
    }
    return 0;
}

static inline int ex_parse(int argc, char **argv, const ex_option *opts, int n, const char *usage)
{
    return ex_parse_seen(argc, argv, opts, n, usage, NULL);
}

/* A library's progress lines (femdem_scene.log, upfem_params.log), on stderr. */
static inline void ex_log_stderr(void *user, const char *message)
{
    (void)user;
    fprintf(stderr, "%s\n", message);
}

/* mkdir -p; returns 0 on success. */
static inline int ex_mkdir_p(const char *dir)
{
    char buf[4096];
    size_t len = strlen(dir);
    if (len == 0 || len >= sizeof buf) return -1;
    memcpy(buf, dir, len + 1);
    for (size_t i = 1; i <= len; i++) {
        if (buf[i] == '/' || buf[i] == 0) {
            char c = buf[i];
            buf[i] = 0;
            if (mkdir(buf, 0777) != 0 && errno != EEXIST) return -1;
            buf[i] = c;
        }
    }
    return 0;
}

/* mkdir -p that says what it made: made (cap bytes) gets the shallowest folder it created,
   "" when dir was there already, so that a failed run can take back what it made. */
static inline int ex_mkdir_made(const char *dir, char *made, size_t cap)
{
    made[0] = 0;
    size_t len = strlen(dir);
    if (len == 0 || len >= cap) return -1;
    char buf[4096];
    if (len >= sizeof buf) return -1;
    memcpy(buf, dir, len + 1);
    for (size_t i = 1; i <= len; i++) {
        if (buf[i] == '/' || buf[i] == 0) {
            char c = buf[i];
            buf[i] = 0;
            struct stat st;
            if (!made[0] && stat(buf, &st) != 0) memcpy(made, buf, i + 1);
            if (mkdir(buf, 0777) != 0 && errno != EEXIST) return -1;
            buf[i] = c;
        }
    }
    return 0;
}

/* Removes dir and its parents up to made (from ex_mkdir_made), each only when empty. */
static inline void ex_rmdir_made(const char *dir, const char *made)
{
    if (!made || !made[0]) return;
    char buf[4096];
    size_t len = strlen(dir), stop = strlen(made);
    if (len >= sizeof buf || stop > len || strncmp(dir, made, stop)) return;
    memcpy(buf, dir, len + 1);
    while (len >= stop) {
        while (len > stop && buf[len - 1] == '/') buf[--len] = 0;
        if (rmdir(buf) != 0) return;
        while (len > 0 && buf[len - 1] != '/') len--;
        if (len < stop) return;
        buf[len] = 0;
    }
}

static inline int ex_exists(const char *path)
{
    struct stat st;
    return stat(path, &st) == 0;
}

/* 1 when an executable gnuplot is in a folder of PATH. */
static inline int ex_have_gnuplot(void)
{
    const char *path = getenv("PATH");
    char dir[4096], file[4200];
    while (path && *path) {
        size_t n = strcspn(path, ":");
        if (n > 0 && n < sizeof dir) {
            memcpy(dir, path, n);
            dir[n] = 0;
            if (snprintf(file, sizeof file, "%s/gnuplot", dir) < (int)sizeof file && access(file, X_OK) == 0) return 1;
        }
        path += n;
        if (*path == ':') path++;
    }
    return 0;
}

/* path as a gnuplot string literal into out: in single quotes, where gnuplot substitutes
   nothing (no backquote commands, no macros), each ' doubled, and "./" before a relative
   path so that a name beginning with '<' or '|' (gnuplot's pipes) or '-' stays a file.
   Returns -1 for a path gnuplot cannot read (a line break in it) or too long for out. */
static inline int ex_gp_quote(char *out, size_t cap, const char *path)
{
    size_t k = 0;
    const char *pre = path[0] == '/' ? "" : "./";
    if (cap < 3) return -1;
    out[k++] = '\'';
    for (const char *c = pre; *c; c++) {
        if (k + 2 >= cap) return -1;
        out[k++] = *c;
    }
    for (const char *c = path; *c; c++) {
        if (*c == '\n' || *c == '\r') return -1;
        if (k + 3 >= cap) return -1;
        if (*c == '\'') out[k++] = '\'';
        out[k++] = *c;
    }
    out[k++] = '\'';
    out[k] = 0;
    return 0;
}

/* dir/name as a gnuplot string literal (see ex_gp_quote). */
static inline int ex_gp_file(char *out, size_t cap, const char *dir, const char *name)
{
    char path[4200];
    if (snprintf(path, sizeof path, "%s/%s", dir, name) >= (int)sizeof path) return -1;
    return ex_gp_quote(out, cap, path);
}

/* Runs gnuplot on a script file without a shell (fork, execvp); 0 when gnuplot ran and
   exited 0. */
static inline int ex_gnuplot(const char *script)
{
    char arg[4200];
    if (snprintf(arg, sizeof arg, "%s%s", script[0] == '/' ? "" : "./", script) >= (int)sizeof arg) return -1;
    fflush(NULL);
    pid_t pid = fork();
    if (pid < 0) return -1;
    if (pid == 0) {
        char *argv[] = { (char *)"gnuplot", arg, NULL };
        execvp("gnuplot", argv);
        _exit(127);
    }
    int status;
    while (waitpid(pid, &status, 0) < 0)
        if (errno != EINTR) return -1;
    return WIFEXITED(status) && WEXITSTATUS(status) == 0 ? 0 : -1;
}

/* Opens dir/name for a gnuplot script (its path into script, cap bytes); NULL, with a
   message on stderr, when the folder's name cannot be given to gnuplot or the file cannot
   be written. */
static inline FILE *ex_gp_begin(const char *prog, const char *dir, const char *name, char *script, size_t cap)
{
    char probe[8500];
    if (ex_gp_file(probe, sizeof probe, dir, name)) {
        fprintf(stderr, "%s: no picture: gnuplot cannot read the folder name '%s' (a line break, or too long)\n", prog, dir);
        return NULL;
    }
    if (snprintf(script, cap, "%s/%s", dir, name) >= (int)cap) return NULL;
    FILE *g = fopen(script, "w");
    if (!g) fprintf(stderr, "%s: cannot write '%s'\n", prog, script);
    return g;
}

/* Closes a script of ex_gp_begin and runs gnuplot on it; says "wrote picture" unless
   quiet. 0, or -1 with a message on stderr. */
static inline int ex_gp_end(const char *prog, FILE *g, const char *script, const char *picture, int quiet)
{
    if (fclose(g)) {
        fprintf(stderr, "%s: error writing '%s'\n", prog, script);
        return -1;
    }
    if (ex_gnuplot(script)) {
        fprintf(stderr, "%s: gnuplot failed on '%s'\n", prog, script);
        return -1;
    }
    if (!quiet) printf("%s: wrote %s\n", prog, picture);
    return 0;
}

/* An output file written under a temporary name (PATH.part) and renamed to PATH only
   when the run succeeded, so that a failed run leaves no partial file behind. */
typedef struct ex_output {
    FILE *f;
    char path[4096], part[4104];
} ex_output;

/* The temporary name of path in part (at least 4104 bytes); -1 when path is too long. */
static inline int ex_part_name(char *part, size_t size, const char *path)
{
    return snprintf(part, size, "%s.part", path) < (int)size && strlen(path) < 4096 ? 0 : -1;
}

/* Opens PATH.part for writing; NULL (message on stderr, prefixed by who) on failure. */
static inline FILE *ex_output_open(ex_output *o, const char *path, const char *who)
{
    memset(o, 0, sizeof *o);
    if (ex_part_name(o->part, sizeof o->part, path)) { fprintf(stderr, "%s: path too long: '%s'\n", who, path); return NULL; }
    memcpy(o->path, path, strlen(path) + 1);
    o->f = fopen(o->part, "w");
    if (!o->f) fprintf(stderr, "%s: cannot write '%s'\n", who, o->part);
    return o->f;
}

/* Closes and renames PATH.part to PATH; 0 on success (else the part is removed). */
static inline int ex_output_commit(ex_output *o, const char *who)
{
    if (!o->f) return o->part[0] ? -1 : 0;
    int bad = fclose(o->f) != 0;
    o->f = NULL;
    if (!bad && rename(o->part, o->path) == 0) return 0;
    fprintf(stderr, "%s: error writing '%s'\n", who, o->path);
    remove(o->part);
    return -1;
}

/* Drops an output that was not committed (harmless on a zeroed or committed one). */
static inline void ex_output_discard(ex_output *o)
{
    if (o->f) {
        fclose(o->f);
        o->f = NULL;
        remove(o->part);
    }
}

/* Why a run never moves on in dimensionless time when its step dT in it is 0: the time step
   dt is 0 (no time passes), the permeability k is 0 (nothing drains), or both; otherwise dT
   underflowed and the advice is that of a run that ends too early. */
static inline const char *ex_no_drain_reason(double k, double dt)
{
    if (k == 0 && dt == 0) return "k = 0 and dt = 0: nothing drains, and no time passes";
    if (dt == 0) return "dt = 0: no time passes, so nothing drains";
    if (k == 0) return "k = 0: nothing drains";
    return "raise --dt or --steps";
}

/* The closing line of a comparison with a closed form over the window lo <= T <= 1 of a
   dimensionless time T (named tname): the largest error (percent) over the part of the
   window the run reached, first and last being the first and last T compared (< 0: none),
   or why it could not be computed (the run ended at T = end before the window, or its
   steps of dT jumped over it; dT = 0: the reason of ex_no_drain_reason for the run's
   permeability k and time step dt). at: more about the error, or "". */
static inline void ex_window_report(const char *who, const char *what, const char *tname, double lo, double first,
                                    double last, double end, double dT, double k, double dt, double percent,
                                    const char *at)
{
    if (first < 0 && end < lo)
        printf("%s: %s not computed: the run ends at %s = %.4g, before the window %g <= %s <= 1 (%s)\n", who, what, tname,
               end, lo, tname, dT > 0 ? "raise --dt or --steps" : ex_no_drain_reason(k, dt));
    else if (first < 0)
        printf("%s: %s not computed: no step ends inside the window %g <= %s <= 1 (steps of %.4g in %s; lower --dt)\n",
               who, what, lo, tname, dT, tname);
    else if (last < 1 - 1e-3)
        printf("%s: %s over %g <= %s <= %.4f (the run ends there): %.4f %%%s\n", who, what, lo, tname, last, percent, at);
    else
        printf("%s: %s over %g <= %s <= 1: %.4f %%%s\n", who, what, lo, tname, percent, at);
}

/* Refuses, before anything is written, an output folder (and a data file of its picture,
   NULL for none) that gnuplot could not be given, when gnuplot is installed to draw the
   picture: 0, or 2 with a message on stderr that ends with hint (what to do instead). */
static inline int ex_check_picture_paths(const char *prog, const char *dir, const char *data, const char *hint)
{
    char probe[8500];
    if (!dir || !ex_have_gnuplot()) return 0;
    if (ex_gp_file(probe, sizeof probe, dir, "picture.gp")) {
        fprintf(stderr, "%s: gnuplot cannot read the folder name '%s' (a line break, or too long): %s\n", prog, dir, hint);
        return 2;
    }
    if (data && ex_gp_quote(probe, sizeof probe, data)) {
        fprintf(stderr, "%s: gnuplot cannot read the file name '%s' (a line break, or too long): %s\n", prog, data, hint);
        return 2;
    }
    return 0;
}

/* 1 when name is one of the comma-separated names in list */
static inline int ex_listed(const char *list, const char *name)
{
    size_t n = strlen(name);
    for (const char *p = list; *p;) {
        size_t len = strcspn(p, ",");
        if (len == n && !strncmp(p, name, n)) return 1;
        p += len + (p[len] == ',');
    }
    return 0;
}

static inline double ex_now(void)
{
    struct timespec ts;
    timespec_get(&ts, TIME_UTC);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* Progress lines for long phases: ex_progress_due says when one is due, at most every
   `every` seconds (0: never) and not before the phase has run that long, so short runs
   print none.
   ex_progress_log fits rve_params.log (user = the ex_progress). */
typedef struct ex_progress {
    const char *prefix;
    double every, last;
} ex_progress;

static inline void ex_progress_start(ex_progress *p, const char *prefix, double every)
{
    p->prefix = prefix;
    p->every = every;
    p->last = ex_now();
}

static inline int ex_progress_due(ex_progress *p)
{
    if (!(p->every > 0)) return 0;
    double t = ex_now();
    if (t - p->last < p->every) return 0;
    p->last = t;
    return 1;
}

static inline void ex_progress_log(void *user, const char *message)
{
    ex_progress *p = (ex_progress *)user;
    if (!ex_progress_due(p)) return;
    printf("%s: %s\n", p->prefix, message);
    fflush(stdout);
}

#endif
