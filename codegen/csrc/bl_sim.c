/* bondleg: a standalone simulator for one generated model, with the options of
 * `bondleg simulate` and the same CSV.
 *
 *   <model>_sim --t-end T --out traj.csv [options]
 *
 *   --t-end T            end time (s); the run starts at t = 0
 *   --dt DT              output interval (default t_end / 1000); rows at 0, DT, 2 DT, ..., T
 *   --set NAME=VALUE     a parameter (repeatable); derived defaults follow, as in bondleg
 *   --x0 NAME=VALUE      initial value of a state (repeatable; others start at the model's
 *                        default initial state)
 *   --u NAME=VALUE       a constant input (repeatable; others are 0)
 *   --u-table FILE       piecewise-linear inputs: rows "t u_1 ... u_m" (commas or blanks;
 *                        '#' starts a comment), held constant outside the table
 *   --outputs            also write the outputs y (every bond's effort, flow and power)
 *   --rtol R --atol A    tolerances (default: the model's, those of `bondleg simulate`;
 *                        1e-6 and 1e-9 for a model that declares none)
 *   --max-steps N        cap on accepted steps (default 1000000)
 *   --no-events          switch every compiled event off
 *   --event NAME=SPEC    SPEC: comma-separated on, off, terminal, continue, down, up, both
 *   --file FILE          read options from FILE, one per line, without the leading dashes
 *                        ("set m1=0.7", "t-end 2"; '#' starts a comment); later options win
 *   --out FILE           the CSV ('-' for standard output)
 *
 * The CSV has a header "t,<states>[,<outputs>]" and one row per output time, each value
 * printed with %.17g, as `bondleg simulate` writes it. Exit status: 0 success (or a
 * terminal event), 1 a numerical failure (the rows up to it are written), 2 bad input.
 * This file is part of bondleg (MIT licence).
 */
#include "bl_sim.h"

#include <errno.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "bl_dopri5.h"

#define MAX_ROWS 100000000L
#define MAX_EVENT_RECORDS 10000L

typedef struct {
    const bl_model *m;
    const char *prog;
    double t_end, dt, rtol, atol;
    int have_t_end, have_dt, outputs, n_set;
    long max_steps;
    double *p, *x0, *u;
    int *given, *ev_act, *ev_term, *ev_dir;
    const char *out, *u_table;
    int failed;
} Opts;

#ifdef __GNUC__
static int bad(Opts *o, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
#endif

static int bad(Opts *o, const char *fmt, ...)
{
    va_list ap;
    fprintf(stderr, "%s: error: ", o->prog);
    va_start(ap, fmt);
    vfprintf(stderr, fmt, ap);
    va_end(ap);
    fputc('\n', stderr);
    o->failed = 1;
    return 2;
}

static int number(Opts *o, const char *what, const char *text, double *v)
{
    char *end;
    errno = 0;
    double d = strtod(text, &end);
    if (end == text || *end != '\0' || errno == ERANGE || !isfinite(d))
        return bad(o, "`%s %s`: not a finite number", what, text);
    *v = d;
    return 0;
}

static int find(const char *const *names, int n, const char *name)
{
    for (int i = 0; i < n; ++i)
        if (strcmp(names[i], name) == 0) return i;
    return -1;
}

static void list_names(const char *const *names, int n)
{
    for (int i = 0; i < n; ++i) fprintf(stderr, "%s%s", i ? ", " : "", names[i]);
    if (n == 0) fprintf(stderr, "(none)");
    fputc('\n', stderr);
}

/* NAME=VALUE into one of the name lists; the index and the value */
static int pair(Opts *o, const char *flag, const char *arg, const char *const *names, int n,
                const char *kind, int *idx, double *v)
{
    const char *eq = strchr(arg, '=');
    char name[256];
    if (!eq || eq == arg || (size_t)(eq - arg) >= sizeof name)
        return bad(o, "`%s %s`: expected NAME=VALUE", flag, arg);
    memcpy(name, arg, (size_t)(eq - arg));
    name[eq - arg] = '\0';
    int i = find(names, n, name);
    if (i < 0) {
        fprintf(stderr, "%s: error: `%s %s`: unknown %s `%s`; %ss of %s: ", o->prog, flag, arg,
                kind, name, kind, o->m->name);
        list_names(names, n);
        o->failed = 1;
        return 2;
    }
    char *end;
    errno = 0;
    *v = strtod(eq + 1, &end);
    if (end == eq + 1 || *end != '\0' || errno == ERANGE || !isfinite(*v))
        return bad(o, "`%s %s`: `%s` is not a finite number", flag, arg, eq + 1);
    *idx = i;
    return 0;
}

static int event_spec(Opts *o, const char *arg)
{
    const bl_model *m = o->m;
    const char *eq = strchr(arg, '=');
    char name[256], spec[256];
    if (!eq || eq == arg || (size_t)(eq - arg) >= sizeof name || strlen(eq + 1) >= sizeof spec)
        return bad(o, "`--event %s`: expected NAME=SPEC, e.g. --event %s=terminal,down", arg,
                   m->n_events ? m->event_names[0] : "NAME");
    memcpy(name, arg, (size_t)(eq - arg));
    name[eq - arg] = '\0';
    int k = find(m->event_names, m->n_events, name);
    if (k < 0) {
        fprintf(stderr, "%s: error: `--event %s`: unknown event `%s`; events compiled into %s: ",
                o->prog, arg, name, m->name);
        list_names(m->event_names, m->n_events);
        o->failed = 1;
        return 2;
    }
    strcpy(spec, eq + 1);
    o->ev_act[k] = 1;
    for (char *tok = strtok(spec, ","); tok; tok = strtok(NULL, ",")) {
        if (strcmp(tok, "on") == 0) o->ev_act[k] = 1;
        else if (strcmp(tok, "off") == 0) o->ev_act[k] = 0;
        else if (strcmp(tok, "terminal") == 0) o->ev_term[k] = 1;
        else if (strcmp(tok, "continue") == 0) o->ev_term[k] = 0;
        else if (strcmp(tok, "down") == 0) o->ev_dir[k] = -1;
        else if (strcmp(tok, "up") == 0) o->ev_dir[k] = 1;
        else if (strcmp(tok, "both") == 0) o->ev_dir[k] = 0;
        else
            return bad(o, "`--event %s`: unknown setting `%s`; use on, off, terminal, continue, "
                       "down, up, both", arg, tok);
    }
    return 0;
}

static int read_file(Opts *o, const char *path, int depth);

static char *dupstr(const char *s)
{
    size_t n = strlen(s) + 1;
    char *d = (char *)malloc(n);
    if (d) memcpy(d, s, n);
    return d;
}

/* one option: key without dashes, value (NULL for flags) */
static int option(Opts *o, const char *key, const char *val, int *used_val, int depth)
{
    const bl_model *m = o->m;
    int i;
    double v;
    *used_val = 1;
#define NEED                                                                               \
    if (!val) return bad(o, "`--%s` needs a value", key)
    if (strcmp(key, "t-end") == 0) {
        NEED;
        if (number(o, "--t-end", val, &o->t_end)) return 2;
        o->have_t_end = 1;
    } else if (strcmp(key, "dt") == 0) {
        NEED;
        if (number(o, "--dt", val, &o->dt)) return 2;
        o->have_dt = 1;
    } else if (strcmp(key, "rtol") == 0) {
        NEED;
        if (number(o, "--rtol", val, &o->rtol)) return 2;
    } else if (strcmp(key, "atol") == 0) {
        NEED;
        if (number(o, "--atol", val, &o->atol)) return 2;
    } else if (strcmp(key, "max-steps") == 0) {
        NEED;
        if (number(o, "--max-steps", val, &v)) return 2;
        if (v < 1 || v > 1e15 || v != floor(v))
            return bad(o, "`--max-steps %s`: must be a whole number >= 1", val);
        o->max_steps = (long)v;
    } else if (strcmp(key, "set") == 0) {
        NEED;
        if (pair(o, "--set", val, m->param_names, m->n_params, "parameter", &i, &v)) return 2;
        o->p[i] = v;
        o->given[i] = 1;
    } else if (strcmp(key, "x0") == 0) {
        NEED;
        if (pair(o, "--x0", val, m->state_names, m->n_states, "state", &i, &v)) return 2;
        o->x0[i] = v;
    } else if (strcmp(key, "u") == 0) {
        NEED;
        if (pair(o, "--u", val, m->input_names, m->n_inputs, "input", &i, &v)) return 2;
        o->u[i] = v;
    } else if (strcmp(key, "u-table") == 0) {
        NEED;
        o->u_table = val;
    } else if (strcmp(key, "out") == 0) {
        NEED;
        o->out = val;
    } else if (strcmp(key, "event") == 0) {
        NEED;
        if (event_spec(o, val)) return 2;
    } else if (strcmp(key, "file") == 0) {
        NEED;
        if (read_file(o, val, depth + 1)) return 2;
    } else if (strcmp(key, "outputs") == 0) {
        o->outputs = 1;
        *used_val = 0;
    } else if (strcmp(key, "no-events") == 0) {
        for (int k = 0; k < m->n_events; ++k) o->ev_act[k] = 0;
        *used_val = 0;
    } else if (strcmp(key, "method") == 0) {
        NEED;
        if (strcmp(val, "dopri5") != 0)
            return bad(o, "`--method %s`: the C simulator has only dopri5", val);
    } else {
        return bad(o, "unknown option `--%s`; see the comment at the top of bl_sim.c", key);
    }
#undef NEED
    return 0;
}

static int read_file(Opts *o, const char *path, int depth)
{
    if (depth > 4) return bad(o, "`--file %s`: files nest too deeply", path);
    FILE *fh = fopen(path, "r");
    if (!fh) return bad(o, "cannot read `--file %s`: %s", path, strerror(errno));
    char line[4096];
    long lineno = 0;
    int rc = 0;
    /* keep the strings: options may point into them */
    while (fgets(line, sizeof line, fh)) {
        lineno++;
        char *hash = strchr(line, '#');
        if (hash) *hash = '\0';
        char *k = line;
        while (*k == ' ' || *k == '\t') k++;
        char *e = k + strlen(k);
        while (e > k && (e[-1] == '\n' || e[-1] == '\r' || e[-1] == ' ' || e[-1] == '\t')) *--e = 0;
        if (!*k) continue;
        char *v = k;
        while (*v && *v != ' ' && *v != '\t') v++;
        if (*v) {
            *v++ = '\0';
            while (*v == ' ' || *v == '\t') v++;
        }
        char *kc = dupstr(k), *vc = *v ? dupstr(v) : NULL;
        int used;
        if (!kc) { rc = 2; break; }
        if (option(o, kc, vc, &used, depth)) {
            fprintf(stderr, "%s: (in %s, line %ld)\n", o->prog, path, lineno);
            rc = 2;
            break;
        }
        if (!used && vc)
            { rc = bad(o, "`%s` takes no value (in the options file %s)", kc, path); break; }
    }
    fclose(fh);
    return rc;
}

typedef struct {
    FILE *fh;
    int nx, ny;
} Writer;

static int write_row(void *ctx, double t, const double *x, const double *y)
{
    Writer *w = (Writer *)ctx;
    fprintf(w->fh, "%.17g", t);
    for (int i = 0; i < w->nx; ++i) fprintf(w->fh, ",%.17g", x[i]);
    if (y)
        for (int i = 0; i < w->ny; ++i) fprintf(w->fh, ",%.17g", y[i]);
    fputc('\n', w->fh);
    return ferror(w->fh) ? 1 : 0;
}

static double *read_table(Opts *o, long *n_rows)
{
    int nc = o->m->n_inputs + 1;
    FILE *fh = fopen(o->u_table, "r");
    if (!fh) {
        bad(o, "cannot read `--u-table %s`: %s", o->u_table, strerror(errno));
        return NULL;
    }
    size_t cap = 64, n = 0;
    double *tab = (double *)malloc(cap * sizeof(double));
    char line[65536];
    long lineno = 0;
    while (tab && fgets(line, sizeof line, fh)) {
        lineno++;
        char *hash = strchr(line, '#');
        if (hash) *hash = '\0';
        char *sp = line;
        int col = 0;
        while (*sp) {
            while (*sp == ' ' || *sp == '\t' || *sp == ',' || *sp == '\n' || *sp == '\r') sp++;
            if (!*sp) break;
            char *end;
            double v = strtod(sp, &end);
            if (end == sp || !isfinite(v)) {
                bad(o, "`--u-table %s`: line %ld holds something that is not a finite number",
                    o->u_table, lineno);
                free(tab);
                fclose(fh);
                return NULL;
            }
            if (n + 1 > cap) {
                cap *= 2;
                double *nt = (double *)realloc(tab, cap * sizeof(double));
                if (!nt) { free(tab); tab = NULL; break; }
                tab = nt;
            }
            tab[n++] = v;
            col++;
            sp = end;
        }
        if (tab && col != 0 && col != nc) {
            bad(o, "`--u-table %s`: line %ld has %d columns; expected %d (t and each input)",
                o->u_table, lineno, col, nc);
            free(tab);
            fclose(fh);
            return NULL;
        }
    }
    fclose(fh);
    if (!tab) {
        bad(o, "`--u-table %s`: out of memory", o->u_table);
        return NULL;
    }
    if (n == 0) {
        bad(o, "`--u-table %s`: no rows", o->u_table);
        free(tab);
        return NULL;
    }
    *n_rows = (long)(n / (size_t)nc);
    for (long r = 1; r < *n_rows; ++r)
        if (tab[r * nc] < tab[(r - 1) * nc]) {
            bad(o, "`--u-table %s`: times must be non-decreasing", o->u_table);
            free(tab);
            return NULL;
        }
    return tab;
}

int bl_sim_main(const bl_model *m, int argc, char **argv)
{
    return bl_sim_main_tol(m, BL_SIM_DEFAULT_RTOL, BL_SIM_DEFAULT_ATOL, argc, argv);
}

/* the model's own events, without the closed loops' singularity indicators (singular_<k>) */
static int own_events(const bl_model *m)
{
    int k, c = 0;
    for (k = 0; k < m->n_events; ++k)
        if (strncmp(m->event_names[k], "singular_", 9) != 0) ++c;
    return c;
}

int bl_sim_main_tol(const bl_model *m, double rtol, double atol, int argc, char **argv)
{
    Opts o;
    memset(&o, 0, sizeof o);
    o.m = m;
    o.prog = argc > 0 ? argv[0] : "sim";
    o.rtol = rtol;
    o.atol = atol;
    o.max_steps = 1000000;
    int n = m->n_states, np_ = m->n_params, ne = m->n_events > 0 ? m->n_events : 1;
    int nu = m->n_inputs > 0 ? m->n_inputs : 1, ny = m->n_outputs > 0 ? m->n_outputs : 1;
    o.p = (double *)calloc((size_t)(np_ > 0 ? np_ : 1), sizeof(double));
    o.x0 = (double *)calloc((size_t)n, sizeof(double));
    o.u = (double *)calloc((size_t)nu, sizeof(double));
    o.given = (int *)calloc((size_t)(np_ > 0 ? np_ : 1), sizeof(int));
    o.ev_act = (int *)calloc((size_t)(3 * ne), sizeof(int));
    if (!o.p || !o.x0 || !o.u || !o.given || !o.ev_act) {
        fprintf(stderr, "%s: out of memory\n", o.prog);
        return 1;
    }
    o.ev_term = o.ev_act + ne;
    for (int i = 0; i < n; ++i) o.x0[i] = m->state_defaults ? m->state_defaults[i] : 0.0;
    o.ev_dir = o.ev_term + ne;
    for (int i = 0; i < np_; ++i) o.p[i] = m->param_defaults[i];
    for (int k = 0; k < m->n_events; ++k) {
        o.ev_act[k] = 1;
        o.ev_term[k] = m->event_terminal[k];
        o.ev_dir[k] = m->event_direction[k];
    }
    for (int a = 1; a < argc; ++a) {
        const char *arg = argv[a];
        if (strcmp(arg, "-h") == 0 || strcmp(arg, "--help") == 0) {
            printf("usage: %s --t-end T --out FILE.csv [--dt DT] [--set NAME=VALUE] "
                   "[--x0 NAME=VALUE] [--u NAME=VALUE] [--u-table FILE] [--outputs] "
                   "[--rtol R] [--atol A] [--max-steps N] [--no-events] [--event NAME=SPEC] "
                   "[--file FILE]\nmodel %s: %d states, %d parameters, %d inputs, %d outputs, "
                   "%d events", o.prog, m->name, n, np_, m->n_inputs, m->n_outputs,
                   own_events(m));
            if (m->n_events > own_events(m))
                printf(" (and %d singularity indicators of its closed loops, always on)",
                       m->n_events - own_events(m));
            printf("\ndefault tolerances: --rtol %g --atol %g\n", o.rtol, o.atol);
            return 0;
        }
        if (strncmp(arg, "--", 2) != 0)
            return bad(&o, "unexpected argument `%s`; options start with --", arg);
        char key[64];
        const char *k = arg + 2, *eq = strchr(k, '=');
        const char *val = NULL;
        size_t kl = eq ? (size_t)(eq - k) : strlen(k);
        if (kl >= sizeof key) return bad(&o, "unknown option `%s`", arg);
        memcpy(key, k, kl);
        key[kl] = '\0';
        int is_flag = strcmp(key, "outputs") == 0 || strcmp(key, "no-events") == 0;
        if (eq)
            val = eq + 1;  /* --dt=0.1, --set=m=2 */
        else if (!is_flag && a + 1 < argc)
            val = argv[++a];
        int used;
        if (option(&o, key, val, &used, 0)) return 2;
    }
    if (!o.have_t_end) return bad(&o, "`--t-end` is required");
    if (!(o.t_end > 0)) return bad(&o, "`--t-end` must be positive");
    if (!o.out) return bad(&o, "`--out FILE.csv` is required");
    double dt = o.have_dt ? o.dt : o.t_end / 1000;
    if (!(dt > 0)) return bad(&o, "`--dt` must be positive");
    if (!(o.rtol > 0)) return bad(&o, "`--rtol` must be positive");
    if (o.rtol < 100 * 2.220446049250313e-16) {
        fprintf(stderr, "%s: warning: `rtol` = %g is below 100 eps; using 100 eps\n", o.prog,
                o.rtol);
        o.rtol = 100 * 2.220446049250313e-16;
    }
    if (!(o.atol >= 0)) return bad(&o, "`--atol` must be non-negative");
    if (m->derived_defaults) m->derived_defaults(o.p, o.given);
    for (int i = 0; i < np_; ++i)
        if (!isfinite(o.p[i]))
            return bad(&o, "parameter `%s` has no value; pass it: --set %s=...",
                       m->param_names[i], m->param_names[i]);
    /* the grid of `bondleg simulate`: k dt, and t_end if the last point falls short */
    double nf = floor(o.t_end / dt + 1e-9) + 1;
    if (nf > (double)MAX_ROWS) {
        return bad(&o, "the output grid has %.0f rows (t_end / dt); the limit is 1e8: raise --dt",
                   nf);
    }
    long nt = (long)nf;
    double *t_eval = (double *)malloc((size_t)(nt + 1) * sizeof(double));
    if (!t_eval) {
        fprintf(stderr, "%s: out of memory\n", o.prog);
        return 1;
    }
    for (long k = 0; k < nt; ++k) t_eval[k] = (double)k * dt;
    if (t_eval[nt - 1] < o.t_end * (1 - 1e-12)) t_eval[nt++] = o.t_end;
    bl_table table;
    double *tab = NULL;
    memset(&table, 0, sizeof table);
    table.n_inputs = m->n_inputs;
    if (o.u_table) {
        if (m->n_inputs == 0) return bad(&o, "`--u-table`: %s has no inputs", m->name);
        tab = read_table(&o, &table.n);
        if (!tab) return 2;
        table.times = NULL;
        /* split into times and values */
        double *tt = (double *)malloc((size_t)table.n * sizeof(double));
        double *vv = (double *)malloc((size_t)table.n * (size_t)m->n_inputs * sizeof(double));
        if (!tt || !vv) {
            fprintf(stderr, "%s: out of memory\n", o.prog);
            return 1;
        }
        for (long r = 0; r < table.n; ++r) {
            tt[r] = tab[r * (m->n_inputs + 1)];
            for (int j = 0; j < m->n_inputs; ++j)
                vv[r * m->n_inputs + j] = tab[r * (m->n_inputs + 1) + 1 + j];
        }
        table.times = tt;
        table.values = vv;
    } else {
        static const double zero_t[1] = {0.0};
        table.times = zero_t;
        table.values = o.u;
        table.n = 1;
    }
    FILE *fh = strcmp(o.out, "-") == 0 ? stdout : fopen(o.out, "w");
    if (!fh) return bad(&o, "cannot write `--out %s`: %s", o.out, strerror(errno));
    fprintf(fh, "t");
    for (int i = 0; i < n; ++i) fprintf(fh, ",%s", m->state_names[i]);
    int n_write = o.outputs ? m->n_outputs : m->n_named_outputs;
    for (int i = 0; i < n_write; ++i) fprintf(fh, ",%s", m->output_names[i]);
    fputc('\n', fh);
    void *work = malloc(bl_dp_work_size(m));
    double *y_row = (double *)malloc((size_t)ny * sizeof(double));
    double *ev_t = (double *)malloc((size_t)MAX_EVENT_RECORDS * sizeof(double));
    int *ev_k = (int *)malloc((size_t)MAX_EVENT_RECORDS * sizeof(int));
    double *ev_x = (double *)malloc((size_t)MAX_EVENT_RECORDS * (size_t)n * sizeof(double));
    if (!work || !y_row || !ev_t || !ev_k || !ev_x) {
        fprintf(stderr, "%s: out of memory\n", o.prog);
        return 1;
    }
    bl_dopri5 s;
    bl_dp_setup(&s, m, work);
    s.p = o.p;
    s.input = bl_table_input;
    s.input_ctx = &table;
    if (m->n_inputs > 0 && table.n > 1) {  /* steps end at the table's knots, as in numba */
        s.knots = table.times;
        s.n_knots = table.n;
    }
    s.rtol = o.rtol;
    for (int i = 0; i < n; ++i) s.atol[i] = o.atol;
    s.max_steps = o.max_steps;
    for (int k = 0; k < m->n_events; ++k) {
        s.ev_act[k] = o.ev_act[k];
        s.ev_term[k] = o.ev_term[k];
        s.ev_dir[k] = o.ev_dir[k];
    }
    s.ev_t = ev_t;
    s.ev_k = ev_k;
    s.ev_x = ev_x;
    s.max_ev = MAX_EVENT_RECORDS;
    Writer w = {fh, n, n_write};
    long n_out = 0;
    int status = bl_integrate(&s, o.x0, t_eval, nt, n_write > 0, y_row, write_row, &w, &n_out);
    int io_error = ferror(fh) != 0;
    if (fh != stdout) io_error |= fclose(fh) != 0;
    else fflush(stdout);
    if (io_error) {
        fprintf(stderr, "%s: error: writing `%s` failed\n", o.prog, o.out);
        return 1;
    }
    char msg[512];
    if (status == BL_SINGULAR && s.detail >= n)  /* a closed chain's guard: 1 + n + loop */
        snprintf(msg, sizeof msg, "Singular configuration: closed loop %d lost rank at t = %.9g "
                 "(its determinant reached zero): the mechanism reached a singular "
                 "configuration, such as a four-bar folding flat; the run stops there",
                 s.detail - n, s.t);
    else if (status == BL_SINGULAR)
        snprintf(msg, sizeof msg, "%s: the pivot of the row of state `%s` (index %d) is below "
                 "1e-12 times the largest diagonal entry at t = %.9g; a parameter that zeroes "
                 "that row's inertia (mass, inductance, ...) makes M singular, and so do inertias "
                 "more than 12 orders of magnitude apart (an extreme value)",
                 bl_status_message(status), s.detail >= 0 && s.detail < n ?
                 m->state_names[s.detail] : "?", s.detail, s.t);
    else if (status == BL_NONFINITE)
        snprintf(msg, sizeof msg, "%s (state `%s`) near t = %.9g.", bl_status_message(status),
                 s.detail >= 0 && s.detail < n ? m->state_names[s.detail] : "?", s.t);
    else if (status == BL_STEP_COLLAPSE || status == BL_MAX_STEPS)
        snprintf(msg, sizeof msg, "%s Reached t = %.9g.", bl_status_message(status), s.t);
    else
        snprintf(msg, sizeof msg, "%s", bl_status_message(status));
    FILE *info = fh == stdout ? stderr : stdout;
    fprintf(info, "%s: %s %ld rows -> %s (%ld steps, %ld rhs evaluations, dopri5)\n", m->name, msg, n_out,
            o.out, s.nstep, s.nfev);
    long nrec = s.n_events < s.max_ev ? s.n_events : s.max_ev;
    for (long j = 0; j < nrec; ++j)
        fprintf(info, "event %s at t = %.17g\n", m->event_names[ev_k[j]], ev_t[j]);
    if (status < 0) {
        fprintf(stderr, "%s: %s\n", o.prog, msg);
        return 1;
    }
    return 0;
}
