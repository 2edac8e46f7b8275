/* C twin of core.py: the servo-driven ball-screw axis (drive, mechanics, friction,
 * encoder, noise, impacts, cutting load, stop reaction).
 *
 * Every expression is core.py's, written in the same order of operations, with
 * `**` as pow() and Python's min/max/abs as explicit comparisons, and the noise
 * drawn from a twin of Python's random.Random (MT19937, its integer seeding and
 * its gauss()).  The build keeps IEEE semantics (-ffp-contract=off, no
 * fast-math), so each sample is bit-equal to BallScrewAxis.step().  The physics
 * and its equations are documented in core.py's module docstring; each update
 * below names the line of it that it computes.  Knows nothing of FMI.
 */
#include "core.h"

#include <ctype.h>
#include <locale.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <string.h>

/* math.pi */
#define PLANT_PI 3.141592653589793
/* core.MAX_FEED: the paper's machine, 50 m/min */
#define MAX_FEED (50.0 / 60.0)
#define CSV_LINE 4096
#define CSV_FIELD 256
#define CSV_KEPT 8

/* A message into msg (n bytes), cut to fit: the messages are bounded on purpose. */
static void say(char *msg, size_t n, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(msg, n, fmt, ap);
    va_end(ap);
}

/* ================================================================ random.Random twin */

/* init_genrand(s) of CPython's _randommodule.c */
static void mt_init_genrand(PyRandom *r, uint32_t seed)
{
    int i;
    r->mt[0] = seed;
    for (i = 1; i < MT_N; ++i)
        r->mt[i] = (uint32_t)(1812433253u * (r->mt[i - 1] ^ (r->mt[i - 1] >> 30)) + (uint32_t)i);
    r->index = MT_N;
}

/* random.Random.seed(n) for an integer n: the 32-bit words of |n|, least
 * significant first ([0] for 0), through init_by_array; the gauss cache cleared. */
static void py_random_seed(PyRandom *r, int64_t seed)
{
    uint64_t magnitude = seed < 0 ? (uint64_t)0 - (uint64_t)seed : (uint64_t)seed;
    uint32_t key[2];
    int len = 0, i = 1, j = 0, k;
    key[0] = (uint32_t)(magnitude & 0xffffffffu);
    key[1] = (uint32_t)(magnitude >> 32);
    len = key[1] ? 2 : 1;
    mt_init_genrand(r, 19650218u);
    for (k = MT_N > len ? MT_N : len; k; --k) {
        r->mt[i] = (uint32_t)((r->mt[i] ^ ((r->mt[i - 1] ^ (r->mt[i - 1] >> 30)) * 1664525u)) + key[j] +
                              (uint32_t)j);
        ++i;
        ++j;
        if (i >= MT_N) {
            r->mt[0] = r->mt[MT_N - 1];
            i = 1;
        }
        if (j >= len) j = 0;
    }
    for (k = MT_N - 1; k; --k) {
        r->mt[i] = (uint32_t)((r->mt[i] ^ ((r->mt[i - 1] ^ (r->mt[i - 1] >> 30)) * 1566083941u)) - (uint32_t)i);
        ++i;
        if (i >= MT_N) {
            r->mt[0] = r->mt[MT_N - 1];
            i = 1;
        }
    }
    r->mt[0] = 0x80000000u; /* non-zero initial array */
    r->index = MT_N;
    r->has_gauss_next = 0;
    r->gauss_next = 0.0;
}

/* genrand_uint32 of CPython's _randommodule.c (M = 397, MATRIX_A = 0x9908b0df) */
static uint32_t mt_next(PyRandom *r)
{
    static const uint32_t mag01[2] = {0x0u, 0x9908b0dfu};
    uint32_t y;
    if (r->index >= MT_N) {
        int kk;
        for (kk = 0; kk < MT_N - 397; ++kk) {
            y = (r->mt[kk] & 0x80000000u) | (r->mt[kk + 1] & 0x7fffffffu);
            r->mt[kk] = r->mt[kk + 397] ^ (y >> 1) ^ mag01[y & 0x1u];
        }
        for (; kk < MT_N - 1; ++kk) {
            y = (r->mt[kk] & 0x80000000u) | (r->mt[kk + 1] & 0x7fffffffu);
            r->mt[kk] = r->mt[kk + (397 - MT_N)] ^ (y >> 1) ^ mag01[y & 0x1u];
        }
        y = (r->mt[MT_N - 1] & 0x80000000u) | (r->mt[0] & 0x7fffffffu);
        r->mt[MT_N - 1] = r->mt[396] ^ (y >> 1) ^ mag01[y & 0x1u];
        r->index = 0;
    }
    y = r->mt[r->index++];
    y ^= (y >> 11);
    y ^= (y << 7) & 0x9d2c5680u;
    y ^= (y << 15) & 0xefc60000u;
    y ^= (y >> 18);
    return y;
}

/* random(): 53 random bits, a = next >> 5, b = next >> 6, (a * 2^26 + b) / 2^53 */
static double py_random(PyRandom *r)
{
    uint32_t a = mt_next(r) >> 5, b = mt_next(r) >> 6;
    return ((double)a * 67108864.0 + (double)b) * (1.0 / 9007199254740992.0);
}

/* gauss(mu, sigma), Box-Muller as random.py writes it: z = cos(2 pi u1) sqrt(-2 ln(1 - u2)),
 * the sine twin cached for the next call. */
static double py_gauss(PyRandom *r, double mu, double sigma)
{
    double z;
    if (r->has_gauss_next) {
        z = r->gauss_next;
        r->has_gauss_next = 0;
    } else {
        double x2pi = py_random(r) * (2.0 * PLANT_PI);
        double g2rad = sqrt(-2.0 * log(1.0 - py_random(r)));
        z = cos(x2pi) * g2rad;
        r->gauss_next = sin(x2pi) * g2rad;
        r->has_gauss_next = 1;
    }
    return mu + z * sigma;
}

/* ================================================================ parameters */

/* "parameter '<name>' = <repr(value)> <what>", validate()'s need() message */
static int need_real(int ok, const char *name, double value, const char *what, char *msg, size_t n)
{
    char a[32];
    if (ok) return 0;
    say(msg, n, "parameter '%s' = %s %s", name, dob_repr(value, a), what);
    return 1;
}

static int need_int(int ok, const char *name, int32_t value, const char *what, char *msg, size_t n)
{
    if (ok) return 0;
    say(msg, n, "parameter '%s' = %d %s", name, (int)value, what);
    return 1;
}

/* core.validate() after the layer's finiteness and range checks, in its order,
 * so the first message names the same parameter. */
static int check_parameters(const ModelVars *p, char *msg, size_t n)
{
    const char *positive[] = {"mass_stage", "screw_inertia", "lead", "torque_constant", "feed_rate",
                              "acceleration", "jerk", "noise_velocity", "position_gain", "velocity_bandwidth",
                              "velocity_integral_time", "current_bandwidth", "current_limit", "sample_time",
                              "noise_bandwidth", "ripple_period", "tool_diameter", "tool_overhang",
                              "tool_modulus", "tool_strength", "coupling_stiffness", "obstacle_stiffness",
                              "spindle_speed"};
    const double positive_v[] = {p->mass_stage, p->screw_inertia, p->lead, p->torque_constant, p->feed_rate,
                                 p->acceleration, p->jerk, p->noise_velocity, p->position_gain,
                                 p->velocity_bandwidth, p->velocity_integral_time, p->current_bandwidth,
                                 p->current_limit, p->sample_time, p->noise_bandwidth, p->ripple_period,
                                 p->tool_diameter, p->tool_overhang, p->tool_modulus, p->tool_strength,
                                 p->coupling_stiffness, p->obstacle_stiffness, p->spindle_speed};
    char what[160], a[32];
    double kf, hold, dt, m_s, w;
    size_t i;
    for (i = 0; i < sizeof positive_v / sizeof positive_v[0]; ++i)
        if (need_real(positive_v[i] > 0, positive[i], positive_v[i], "must be > 0", msg, n)) return 1;
    /* The non-negative ones (damping, coulomb, dwell_time, ...) have min 0 in the table: the layer
       refused negatives before this is called. */
    snprintf(what, sizeof what, "exceeds the machine's 50 m/min (%.4f m/s)", MAX_FEED);
    if (need_real(p->feed_rate <= MAX_FEED * (1 + 1e-9), "feed_rate", p->feed_rate, what, msg, n)) return 1;
    if (need_real(p->return_feed_rate <= MAX_FEED * (1 + 1e-9), "return_feed_rate", p->return_feed_rate,
                  "exceeds the machine's 50 m/min", msg, n))
        return 1;
    if (need_real(p->return_feed_rate == 0.0 || p->return_feed_rate >= 1e-6, "return_feed_rate",
                  p->return_feed_rate, "must be 0 (the feed rate) or >= 1e-06 m/s", msg, n))
        return 1;
    snprintf(what, sizeof what, "must be >= coulomb (%s N)", dob_repr(p->coulomb, a));
    if (need_real(p->stiction >= p->coulomb, "stiction", p->stiction, what, msg, n)) return 1;
    if (need_real(p->ripple_amplitude < p->coulomb || (p->coulomb == 0 && p->ripple_amplitude == 0),
                  "ripple_amplitude", p->ripple_amplitude, "must be below coulomb (friction stays positive)", msg,
                  n))
        return 1;
    if (need_real(0.0 <= p->feedforward && p->feedforward <= 1.0, "feedforward", p->feedforward,
                  "must be within 0..1", msg, n))
        return 1;
    if (need_int(p->impact_type >= 0 && p->impact_type <= 7, "impact_type", p->impact_type,
                 "must be one of {'none': 0, 'half_sine': 1, 'triangle': 2, 'trapezoid': 3, 'step': 4, "
                 "'table': 5, 'tool': 6, 'obstacle': 7}", msg, n))
        return 1;
    if (need_int(p->contact_side == -1 || p->contact_side == 1, "contact_side", p->contact_side,
                 "must be +1 or -1", msg, n))
        return 1;
    if (need_int(p->tool_loading == 0 || p->tool_loading == 1, "tool_loading", p->tool_loading,
                 "must be 0 (bending) or 1 (axial)", msg, n))
        return 1;
    if (need_int(p->stop_category == 1 || p->stop_category == 2, "stop_category", p->stop_category,
                 "must be 1 (torque off) or 2 (hold position)", msg, n))
        return 1;
    if (need_real(p->noise_bandwidth < 0.5 / p->sample_time, "noise_bandwidth", p->noise_bandwidth,
                  "must be below the Nyquist frequency", msg, n))
        return 1;
    if (need_real(!(p->impact_type >= 1 && p->impact_type <= 3) || p->impact_duration > 0, "impact_duration",
                  p->impact_duration, "must be > 0", msg, n))
        return 1;
    if (need_real(p->impact_type != 3 || (0 < 2 * p->impact_rise && 2 * p->impact_rise <= p->impact_duration),
                  "impact_rise", p->impact_rise, "must be > 0 and at most half of impact_duration", msg, n))
        return 1;
    if (p->impact_type == 5 && p->impact_table[0] == '\0') {
        say(msg, n, "parameter 'impact_table' = '' must name a CSV file for impact_type 5");
        return 1;
    }
    kf = 2 * PLANT_PI * p->torque_constant / p->lead;
    hold = p->mass_stage * fabs(p->gravity) / kf;
    snprintf(what, sizeof what, "cannot hold the stage against gravity (%.3g A needed)", hold);
    if (need_real(hold < p->current_limit, "current_limit", p->current_limit, what, msg, n)) return 1;
    dt = p->sample_time / p->substeps;
    m_s = p->screw_inertia * pow(2 * PLANT_PI / p->lead, 2.0);
    if (p->two_mass) {
        w = sqrt(p->coupling_stiffness * (1 / m_s + 1 / p->mass_stage));
        snprintf(what, sizeof what, "too few for the coupling resonance %.4g rad/s (omega*dt = %.3g must stay < 0.5)",
                 w, w * dt);
        if (need_int(w * dt < 0.5, "substeps", p->substeps, what, msg, n)) return 1;
    }
    if (p->impact_type == 7) {
        double m = p->two_mass ? p->mass_stage : p->mass_stage + m_s;
        w = sqrt(p->obstacle_stiffness / m);
        snprintf(what, sizeof what, "too few for the obstacle contact %.4g rad/s (omega*dt must stay < 0.5)", w);
        if (need_int(w * dt < 0.5, "substeps", p->substeps, what, msg, n)) return 1;
    }
    return 0;
}

/* ================================================================ impact table (core.load_profile) */

/* s as Python's repr() writes a str: quotes, escapes of \\, the quote and control bytes. */
static void py_str_repr(const char *s, char *out, size_t n)
{
    char quote = (strchr(s, '\'') && !strchr(s, '"')) ? '"' : '\'';
    size_t j = 0;
    if (n < 8) {
        if (n) out[0] = '\0';
        return;
    }
    out[j++] = quote;
    for (; *s != '\0' && j + 6 < n; ++s) {
        unsigned char c = (unsigned char)*s;
        if (c == '\\' || c == (unsigned char)quote) {
            out[j++] = '\\';
            out[j++] = (char)c;
        } else if (c == '\n' || c == '\r' || c == '\t') {
            out[j++] = '\\';
            out[j++] = c == '\n' ? 'n' : c == '\r' ? 'r' : 't';
        } else if (c < 0x20 || c == 0x7f) {
            j += (size_t)snprintf(out + j, n - j, "\\x%02x", c);
        } else {
            out[j++] = (char)c;
        }
    }
    out[j++] = quote;
    out[j] = '\0';
}

/* One CSV record as csv.reader (excel dialect) splits it: fields at commas,
 * "..." quoted with "" for a quote.  Keeps the first CSV_KEPT fields. */
typedef struct {
    int count, truncated;
    char field[CSV_KEPT][CSV_FIELD];
} CsvRow;

static void csv_split(const char *line, CsvRow *row)
{
    const char *c = line;
    row->count = row->truncated = 0;
    if (*c == '\0') return; /* a blank line is the empty record [] */
    for (;;) {
        char buf[CSV_FIELD];
        size_t j = 0;
        int quoted = 0;
        if (*c == '"') {
            quoted = 1;
            ++c;
        }
        for (; *c != '\0'; ++c) {
            if (quoted && *c == '"') {
                if (c[1] == '"') {
                    ++c;
                } else {
                    quoted = 0;
                    continue;
                }
            } else if (!quoted && *c == ',') {
                break;
            }
            if (j + 1 < sizeof buf) buf[j++] = *c;
            else row->truncated = 1;
        }
        buf[j] = '\0';
        if (row->count < CSV_KEPT) memcpy(row->field[row->count], buf, j + 1);
        row->count += 1;
        if (*c != ',') return;
        ++c;
    }
}

/* repr() of the record (a Python list of str) */
static void csv_repr(const CsvRow *row, char *out, size_t n)
{
    int i;
    size_t j = 0;
    snprintf(out, n, "[");
    for (i = 0; i < row->count && i < CSV_KEPT; ++i) {
        char r[2 * CSV_FIELD];
        py_str_repr(row->field[i], r, sizeof r);
        j = strlen(out);
        snprintf(out + j, n - j, "%s%s", i ? ", " : "", r);
    }
    j = strlen(out);
    snprintf(out + j, n - j, "%s]", row->count > CSV_KEPT ? ", ..." : "");
}

static int is_blank(const char *s)
{
    for (; *s != '\0'; ++s)
        if (!isspace((unsigned char)*s)) return 0;
    return 1;
}

/* `not row or all(not c.strip() for c in row)`: a record to skip */
static int row_blank(const CsvRow *row)
{
    int k;
    if (row->count > CSV_KEPT) return 0;
    for (k = 0; k < row->count; ++k)
        if (!is_blank(row->field[k])) return 0;
    return 1;
}

static int same_word(const char *a, const char *b, size_t n)
{
    size_t i;
    if (strlen(b) != n) return 0;
    for (i = 0; i < n; ++i)
        if (tolower((unsigned char)a[i]) != b[i]) return 0;
    return 1;
}

/* Digits with single underscores between them (Python's digitpart), copied without the
 * underscores; sets *any if a digit was read; 0 for a misplaced underscore. */
static int digit_part(const char **sp, const char *e, char *buf, size_t *j, int *any)
{
    const char *s = *sp;
    int prev_digit = 0;
    for (; s < e && (isdigit((unsigned char)*s) || *s == '_'); ++s) {
        if (*s == '_') {
            if (!prev_digit || s + 1 >= e || !isdigit((unsigned char)s[1])) return 0;
            prev_digit = 0;
            continue;
        }
        buf[(*j)++] = *s;
        *any = prev_digit = 1;
    }
    *sp = s;
    return 1;
}

/* float(text) as Python parses a decimal string: surrounding whitespace, a sign,
 * digits with single underscores between them, an optional fraction and
 * exponent, or inf / infinity / nan.  Returns 0 for text float() refuses.  The
 * digits go to strtod with the locale's decimal point (the host may have set
 * LC_NUMERIC), so the value is the correctly rounded one Python computes. */
static int py_float(const char *text, double *out)
{
    char buf[CSV_FIELD];
    const char *s = text, *e;
    size_t j = 0, len;
    int digits = 0;
    char point = '.';
    const struct lconv *lc = localeconv();
    char *end;
    if (lc && lc->decimal_point && lc->decimal_point[0] != '\0' && lc->decimal_point[1] == '\0')
        point = lc->decimal_point[0];
    while (isspace((unsigned char)*s)) ++s;
    e = s + strlen(s);
    while (e > s && isspace((unsigned char)e[-1])) --e;
    len = (size_t)(e - s);
    if (len == 0 || len + 1 > sizeof buf) return 0;
    {
        const char *w = s + ((*s == '+' || *s == '-') ? 1 : 0);
        size_t wl = (size_t)(e - w);
        if (same_word(w, "inf", wl) || same_word(w, "infinity", wl)) {
            *out = *s == '-' ? -HUGE_VAL : HUGE_VAL;
            return 1;
        }
        if (same_word(w, "nan", wl)) {
            *out = NAN;
            return 1;
        }
    }
    if (*s == '+' || *s == '-') buf[j++] = *s++;
    /* digitpart ["." [digitpart]] | "." digitpart, then [eE][+-]digitpart */
    if (!digit_part(&s, e, buf, &j, &digits)) return 0;
    if (s < e && *s == '.') {
        buf[j++] = point;
        ++s;
        if (!digit_part(&s, e, buf, &j, &digits)) return 0;
    }
    if (!digits) return 0;
    if (s < e && (*s == 'e' || *s == 'E')) {
        int exp_digits = 0;
        buf[j++] = *s++;
        if (s < e && (*s == '+' || *s == '-')) buf[j++] = *s++;
        if (!digit_part(&s, e, buf, &j, &exp_digits) || !exp_digits) return 0;
    }
    if (s != e) return 0;
    buf[j] = '\0';
    *out = strtod(buf, &end);
    return *end == '\0';
}

/* dir + "/" + name (no doubled separator), bounded */
static void join_path(const char *dir, const char *name, char *out, size_t n)
{
    size_t len = strlen(dir);
    say(out, n, "%s%s%s", dir, (len && dir[len - 1] == '/') ? "" : "/", name);
}

/* A readable regular file (a folder opens on some systems but does not read). */
static FILE *open_file(const char *path)
{
    FILE *f = fopen(path, "rb");
    int c;
    if (!f) return NULL;
    c = fgetc(f);
    if (ferror(f)) {
        fclose(f);
        return NULL;
    }
    if (c != EOF) ungetc(c, f);
    return f;
}

/* core.load_profile(spec, resource_dir): a bare file name is looked up in the
 * resources, then in resources/profiles (the FMU's copy of the package's
 * profiles), then as given; the same checks and messages as the Python core. */
static int load_profile(ModelState *s, const char *spec, const char *resource_dir, char *msg, size_t n)
{
    char cand[3][1200], path[1200], line[CSV_LINE + 2], text[1100], a[32], b[32];
    int n_cand = 0, i, lineno = 1;
    FILE *f = NULL;
    CsvRow row;
    if (spec[0] != '/' && !strchr(spec, '/')) {
        if (resource_dir && resource_dir[0] != '\0') {
            char profiles[1200];
            join_path(resource_dir, spec, cand[n_cand++], sizeof cand[0]);
            join_path(resource_dir, "profiles", profiles, sizeof profiles);
            join_path(profiles, spec, cand[n_cand++], sizeof cand[0]);
        }
    }
    say(cand[n_cand++], sizeof cand[0], "%s", spec);
    for (i = 0; i < n_cand && !f; ++i) {
        f = open_file(cand[i]);
        if (f) say(path, sizeof path, "%s", cand[i]);
    }
    if (!f) {
        size_t j;
        py_str_repr(spec, text, sizeof text);
        say(msg, n, "impact_table: file not found: %s (looked in: ", text);
        for (i = 0; i < n_cand; ++i) {
            j = strlen(msg);
            say(msg + j, n - j, "%s%s", i ? ", " : "", cand[i]);
        }
        j = strlen(msg);
        say(msg + j, n - j, ")");
        return 1;
    }
    s->n_table = 0;
    for (;;) {
        size_t len;
        double t, force;
        if (!fgets(line, sizeof line, f)) {
            if (lineno == 1) {
                say(msg, n, "%s:1: header must have 2 columns (time [s], force [N]), got None", path);
                fclose(f);
                return 1;
            }
            break;
        }
        len = strlen(line);
        if (len == sizeof line - 1 && line[len - 1] != '\n') {
            say(msg, n, "%s:%d: line longer than %d characters", path, lineno, CSV_LINE);
            fclose(f);
            return 1;
        }
        while (len && (line[len - 1] == '\n' || line[len - 1] == '\r')) line[--len] = '\0';
        csv_split(line, &row);
        if (lineno == 1) {
            if (row.count != 2) {
                csv_repr(&row, text, sizeof text);
                say(msg, n, "%s:1: header must have 2 columns (time [s], force [N]), got %s", path, text);
                fclose(f);
                return 1;
            }
            ++lineno;
            continue;
        }
        if (row_blank(&row)) {
            ++lineno;
            continue;
        }
        if (row.count != 2) {
            say(msg, n, "%s:%d: expected 2 columns, got %d", path, lineno, row.count);
            fclose(f);
            return 1;
        }
        if (row.truncated) {
            say(msg, n, "%s:%d: a cell longer than %d characters", path, lineno, CSV_FIELD - 1);
            fclose(f);
            return 1;
        }
        if (!py_float(row.field[0], &t) || !py_float(row.field[1], &force)) {
            csv_repr(&row, text, sizeof text);
            say(msg, n, "%s:%d: non-numeric cell in %s", path, lineno, text);
            fclose(f);
            return 1;
        }
        if (!(t - t == 0.0 && force - force == 0.0)) {
            csv_repr(&row, text, sizeof text);
            say(msg, n, "%s:%d: non-finite value in %s", path, lineno, text);
            fclose(f);
            return 1;
        }
        if (s->n_table && t <= s->table_time[s->n_table - 1]) {
            say(msg, n, "%s:%d: time %s does not increase (previous %s)", path, lineno, dob_repr(t, a),
                     dob_repr(s->table_time[s->n_table - 1], b));
            fclose(f);
            return 1;
        }
        if (s->n_table == MAX_TABLE_ROWS) {
            say(msg, n, "%s:%d: more than %d data rows", path, lineno, MAX_TABLE_ROWS);
            fclose(f);
            return 1;
        }
        s->table_time[s->n_table] = t;
        s->table_force[s->n_table] = force;
        s->n_table += 1;
        ++lineno;
    }
    fclose(f);
    if (s->n_table < 2) {
        say(msg, n, "%s: needs at least 2 data rows, got %d", path, (int)s->n_table);
        return 1;
    }
    return 0;
}

/* ================================================================ trajectory */

/* s_curve's accel_phase(v): jerk time and constant-acceleration time to reach v */
static void accel_phase(double v, double a_max, double j_max, double *tj, double *ta)
{
    if (v * j_max >= a_max * a_max) {
        *tj = a_max / j_max;
        *ta = v / a_max - *tj;
    } else {
        *tj = sqrt(v / j_max);
        *ta = 0.0;
    }
}

static double accel_time(double v, double a_max, double j_max)
{
    double tj, ta;
    accel_phase(v, a_max, j_max, &tj, &ta);
    return 2 * tj + ta;
}

/* core.s_curve: a jerk-limited rest-to-rest move of a positive distance as seven
 * (duration, jerk) segments (none for distance <= 0); the peak velocity lowered
 * by bisection when the move is too short to reach v_max. */
static int s_curve(double distance, double v_max, double a_max, double j_max, double dur[7], double jerk[7],
                   char *msg, size_t n)
{
    double v = v_max, tj, ta, cruise;
    char a[32], b[32];
    int k;
    if (distance <= 0.0) return 0;
    if (v * accel_time(v, a_max, j_max) > distance) { /* accel + decel distance = v * T_acc */
        double lo = 0.0, hi = v_max, mid;
        for (k = 0; k < 200; ++k) {
            mid = 0.5 * (lo + hi);
            if (mid * accel_time(mid, a_max, j_max) > distance) hi = mid;
            else lo = mid;
        }
        v = lo;
        if (v <= 0.0) {
            say(msg, n, "a move of %s m is too short for the jerk limit %s m/s3 (parameters 'end_position', "
                             "'jerk')", dob_repr(distance, a), dob_repr(j_max, b));
            return -1;
        }
    }
    accel_phase(v, a_max, j_max, &tj, &ta);
    cruise = (distance - v * accel_time(v, a_max, j_max)) / v;
    dur[0] = tj, jerk[0] = j_max;
    dur[1] = ta, jerk[1] = 0.0;
    dur[2] = tj, jerk[2] = -j_max;
    dur[3] = 0.0 > cruise ? 0.0 : cruise, jerk[3] = 0.0;
    dur[4] = tj, jerk[4] = -j_max;
    dur[5] = ta, jerk[5] = 0.0;
    dur[6] = tj, jerk[6] = j_max;
    return 7;
}

/* core._Profile: the segments integrated in closed form from rest at p0 */
static void profile_init(Profile *pr, int n_segments, const double dur[7], const double jerk[7], double p0,
                         double direction)
{
    double p = p0, v = 0.0, a = 0.0, j;
    int k;
    memset(pr, 0, sizeof *pr);
    pr->n_segments = n_segments;
    pr->t[0] = 0.0;
    for (k = 0; k < n_segments; ++k) {
        double d = dur[k];
        j = jerk[k] * direction;
        pr->p[k] = p, pr->v[k] = v, pr->a[k] = a, pr->j[k] = j;
        /* p += v d + a d^2/2 + j d^3/6;  v += a d + j d^2/2;  a += j d */
        p = p + (v * d + a * d * d / 2 + j * pow(d, 3.0) / 6);
        v = v + (a * d + j * d * d / 2);
        a = a + j * d;
        pr->t[k + 1] = pr->t[k] + d;
    }
    pr->end = p;
    pr->duration = pr->t[n_segments];
}

/* _Profile.at(tau): position, velocity, acceleration references */
static void profile_at(const Profile *pr, double tau, double *pos, double *vel, double *acc)
{
    double s;
    int k = 0, i;
    if (tau >= pr->duration || pr->n_segments == 0) {
        *pos = pr->end, *vel = 0.0, *acc = 0.0;
        return;
    }
    /* bisect_right(t, tau) - 1: the last segment start at or before tau */
    for (i = 0; i <= pr->n_segments; ++i)
        if (pr->t[i] <= tau) k = i;
    s = tau - pr->t[k];
    *pos = pr->p[k] + pr->v[k] * s + pr->a[k] * s * s / 2 + pr->j[k] * pow(s, 3.0) / 6;
    *vel = pr->v[k] + pr->a[k] * s + pr->j[k] * s * s / 2;
    *acc = pr->a[k] + pr->j[k] * s;
}

/* BallScrewAxis.reference(t) */
static void reference(const ModelState *s, const ModelVars *p, double t, double *pos, double *vel, double *acc)
{
    double tau, out;
    if (s->stopped) {
        *pos = s->hold_position, *vel = 0.0, *acc = 0.0;
        return;
    }
    if (p->reference_source == 1) {
        /* an NC's commands, held over the step: the reference of the drive's sample at its end; sample 0
         * (initialization): at rest at the start */
        if (s->n == 0) *pos = p->start_position, *vel = 0.0, *acc = 0.0;
        else *pos = p->position_command, *vel = p->velocity_command, *acc = p->acceleration_command;
        return;
    }
    tau = t - s->start_time - p->move_start;
    if (tau <= 0.0) {
        *pos = p->start_position, *vel = 0.0, *acc = 0.0;
        return;
    }
    if (!p->reciprocate) {
        profile_at(&s->fwd, tau, pos, vel, acc);
        return;
    }
    out = s->fwd.duration + p->dwell_time;
    tau = fmod(tau, out + s->back.duration + p->dwell_time);
    if (tau < out) profile_at(&s->fwd, tau, pos, vel, acc);
    else profile_at(&s->back, tau - out, pos, vel, acc);
}

/* ================================================================ the plant */

/* encoder: floor(zs * counts_per_meter) / counts_per_meter */
static double encoder(const ModelState *s, double zs)
{
    return floor(zs * s->counts_per_meter) / s->counts_per_meter;
}

/* BallScrewAxis._control: encoder position -> saturated current reference (cascade P / PI) */
static double control(ModelState *s, const ModelVars *p, double t)
{
    double pos = s->position, v_meas = (pos - s->pos_prev) / s->h;
    double p_ref, v_ref, a_ref, ff, e_v, force, i, lim;
    if (s->stopping && !s->stopped) {
        if (v_meas * s->stop_direction > 0.0) {
            /* torque braking against the motion; gravity stays compensated */
            s->position_reference = pos;
            return -s->stop_direction * s->stop_current + s->force_gravity / s->kf;
        }
        /* no forward encoder count in the last sample: braked to rest */
        s->stopped = 1;
        s->hold_position = pos;
        s->integ = 0.0;
    }
    if (s->stopped && p->stop_category == 1) {
        s->position_reference = pos;
        return s->force_gravity / s->kf; /* torque off; gravity held (the brake's job) */
    }
    reference(s, p, t, &p_ref, &v_ref, &a_ref);
    s->position_reference = p_ref;
    ff = p->feedforward;
    /* e_v = Kv (p_ref - pos) + ff v_ref - v_meas;  F = kp e_v + I + ff Ma a_ref + Mz g */
    e_v = p->position_gain * (p_ref - pos) + ff * v_ref - v_meas;
    force = s->kp_v * e_v + s->integ + ff * s->mass_total * a_ref + s->force_gravity;
    i = force / s->kf;
    lim = p->current_limit;
    if (i > lim) {
        i = lim;
        if (e_v < 0.0) s->integ += s->ki_v * e_v * s->h;
    } else if (i < -lim) {
        i = -lim;
        if (e_v > 0.0) s->integ += s->ki_v * e_v * s->h;
    } else {
        s->integ += s->ki_v * e_v * s->h; /* anti-windup: no integration into saturation */
    }
    return i;
}

/* BallScrewAxis._tool: tool contact force magnitude at penetration pen; advances the break state */
static double tool_force(ModelState *s, const ModelVars *p, double pen)
{
    double k = s->tool_stiffness, f_break = s->tool_break_force, f;
    if (s->phase == 0) { /* intact (first or second hit): F = k (pen - offset) up to the break */
        f = k * (pen - s->offset);
        if (f <= 0.0) return 0.0;
        if (f < f_break) return f;
        if (p->tool_loading == 1 && p->tool_yield_travel > 0.0) {
            s->phase = 1, s->pen_ref = pen;
        } else {
            s->phase = 2, s->pen_break = pen, s->broken = 1;
        }
        return f_break;
    }
    if (s->phase == 1) { /* buckled: carries the buckling load, unloads elastically */
        if (pen - s->pen_ref >= p->tool_yield_travel) {
            s->phase = 2, s->pen_break = pen, s->broken = 1;
            return 0.0;
        }
        f = pen < s->pen_ref ? f_break - k * (s->pen_ref - pen) : f_break;
        return f > 0.0 ? f : 0.0;
    }
    if (s->phase == 2) { /* broken: maybe the broken tool hits again */
        double gap = p->second_hit_gap;
        if (gap > 0.0 && s->hits < 2 && pen >= s->pen_break + gap) {
            s->phase = 0, s->hits = 2, s->offset = s->pen_break + gap;
            return tool_force(s, p, pen);
        }
    }
    return 0.0;
}

/* BallScrewAxis._impact: impact force on the stage (positive against +position motion) */
static double impact(ModelState *s, const ModelVars *p, double t, double z, double v)
{
    int kind = p->impact_type;
    double side, pen;
    if (kind == 0) return 0.0;
    if (kind <= 4) {
        double tau = t - p->impact_onset, peak = p->impact_peak, dur = p->impact_duration, rise, m;
        if (tau < 0.0) return 0.0;
        if (kind == 4) return peak;
        if (tau > dur) return 0.0;
        if (kind == 1) return peak * sin(PLANT_PI * tau / dur);
        if (kind == 2) return peak * (1.0 - fabs(2.0 * tau / dur - 1.0));
        rise = p->impact_rise; /* peak * min(1, tau/rise, (dur - tau)/rise) */
        m = 1.0;
        if (tau / rise < m) m = tau / rise;
        if ((dur - tau) / rise < m) m = (dur - tau) / rise;
        return peak * m;
    }
    if (kind == 5) { /* linear interpolation in the table, zero outside it */
        double tau = t - p->impact_onset, w;
        int32_t lo = 0, hi = s->n_table, k;
        if (tau < s->table_time[0] || tau > s->table_time[s->n_table - 1]) return 0.0;
        while (lo < hi) { /* bisect_right */
            int32_t mid = lo + (hi - lo) / 2;
            if (tau < s->table_time[mid]) hi = mid;
            else lo = mid + 1;
        }
        k = lo - 1;
        if (k > s->n_table - 2) k = s->n_table - 2;
        w = (tau - s->table_time[k]) / (s->table_time[k + 1] - s->table_time[k]);
        return s->table_force[k] + w * (s->table_force[k + 1] - s->table_force[k]);
    }
    side = (double)p->contact_side;
    pen = side * (z - p->contact_position);
    if (kind == 7) { /* obstacle: F = k pen + c side v, pushing only */
        double f;
        if (pen <= 0.0) return 0.0;
        f = p->obstacle_stiffness * pen + p->obstacle_damping * side * v;
        return f > 0.0 ? side * f : 0.0;
    }
    return side * tool_force(s, p, pen);
}

/* BallScrewAxis._cutting: mean + A (sin w + sin 2w / 2 + sin 3w / 3), w = 2 pi f_tooth (t - start) */
static double cutting(const ModelState *s, const ModelVars *p, double t)
{
    double w;
    if (!(p->cutting_start <= t && t < p->cutting_end)) return 0.0;
    w = 2.0 * PLANT_PI * s->f_tooth * (t - p->cutting_start);
    return p->cutting_mean + p->cutting_amplitude * (sin(w) + sin(2 * w) / 2 + sin(3 * w) / 3);
}

/* core._friction_step: one semi-implicit velocity update with Karnopp friction */
static double friction_step(double v, double f_applied, double mass, double dt, double damping, double coulomb,
                            double stiction, double v_band, double ripple)
{
    double f_c, a, v_new;
    if (-v_band < v && v < v_band) {
        if (-stiction <= f_applied && f_applied <= stiction) return 0.0; /* stick */
        f_c = coulomb + ripple;
        a = (f_applied - (f_applied > 0.0 ? f_c : -f_c) - damping * v) / mass;
        return v + a * dt;
    }
    /* M a = F - (Ca + ripple) sgn(v) - Da v */
    f_c = coulomb + ripple;
    a = (f_applied - (v > 0.0 ? f_c : -f_c) - damping * v) / mass;
    v_new = v + a * dt;
    if ((v_new > 0.0) != (v > 0.0) && -stiction <= f_applied && f_applied <= stiction)
        return 0.0; /* friction alone would carry it through zero: it stops */
    return v_new;
}

/* BallScrewAxis._outputs and the output attributes the FMU wrapper publishes */
static void outputs(const ModelState *s, ModelVars *p, double f_col, double f_cut)
{
    p->current_ref = s->i_ref;
    p->position = s->position;
    p->position_true = s->z;
    p->velocity_true = s->v;
    p->force_collision_true = f_col;
    p->force_cutting_true = f_cut;
    p->current_actual = s->i_act;
    p->position_reference = s->position_reference;
    p->contact = s->contact;
    p->tool_broken = s->broken;
    p->stopped = s->stopped;
    /* BallScrewAxis.cutting: a load set and its window holds t = start + n h */
    {
        const double t = s->start_time + (double)s->n * s->h;
        p->cutting = s->cut_on && p->cutting_start <= t && t < p->cutting_end;
    }
}

/* BallScrewAxis.reset(start_time): at rest at start_position, the drive holding it */
static void reset_run(ModelState *s, ModelVars *p, double start_time)
{
    s->start_time = start_time;
    s->n = 0;
    py_random_seed(&s->rng, (int64_t)p->seed);
    s->z = s->zs = p->start_position;
    s->v = s->vs = 0.0;
    s->noise = 0.0;
    s->phase = 0;
    s->hits = 1;
    s->pen_ref = s->pen_break = s->offset = 0.0;
    s->broken = s->stop_prev = s->stopping = s->contact = s->stopped = 0;
    s->stop_t = s->hold_position = s->stop_direction = 0.0;
    s->integ = 0.0;
    s->position = encoder(s, s->zs);
    s->pos_prev = s->position;
    s->i_ref = control(s, p, s->start_time);
    s->i_act = s->i_ref; /* current loop settled at the holding current */
    outputs(s, p, 0.0, 0.0);
}

/* BallScrewAxis.__init__: derived constants, the table (where load_table: model_check_state
 * re-derives the rest without reading files), the trajectory */
static int derive(ModelState *s, const ModelVars *p, const char *resource_dir, int load_table, char *msg, size_t n)
{
    double dur[7], jerk[7], distance, direction, de, inertia, a_stop, limit, wdt, x;
    int n_fwd, n_back;
    memset(s, 0, sizeof *s);
    if (check_parameters(p, msg, n)) return 1;
    s->kf = 2 * PLANT_PI * p->torque_constant / p->lead;
    s->mass_screw = p->screw_inertia * pow(2 * PLANT_PI / p->lead, 2.0);
    s->mass_stage = p->mass_stage;
    s->mass_total = s->mass_stage + s->mass_screw;
    s->h = p->sample_time;
    s->dt = s->h / p->substeps;
    /* tool_properties: de = 0.8 d, I = pi de^4 / 64; bending k = 3 E I / L^3, F = sigma pi de^3 / (32 L);
     * axial k = E A / L, F = pi^2 E I / (0.7 L)^2 */
    de = 0.8 * p->tool_diameter;
    inertia = PLANT_PI * pow(de, 4.0) / 64.0;
    if (p->tool_loading == 0) {
        s->tool_stiffness = 3.0 * p->tool_modulus * inertia / pow(p->tool_overhang, 3.0);
        s->tool_break_force = p->tool_strength * PLANT_PI * pow(de, 3.0) / (32.0 * p->tool_overhang);
    } else {
        double area = PLANT_PI * pow(de, 2.0) / 4.0;
        s->tool_stiffness = p->tool_modulus * area / p->tool_overhang;
        s->tool_break_force = pow(PLANT_PI, 2.0) * p->tool_modulus * inertia / pow(0.7 * p->tool_overhang, 2.0);
    }
    if (load_table && p->impact_type == 5 && load_profile(s, p->impact_table, resource_dir, msg, n)) return 1;
    distance = p->end_position - p->start_position;
    x = fabs(distance);
    n_fwd = s_curve(x, p->feed_rate, p->acceleration, p->jerk, dur, jerk, msg, n);
    if (n_fwd < 0) return 1;
    direction = distance >= 0 ? 1.0 : -1.0;
    profile_init(&s->fwd, n_fwd, dur, jerk, p->start_position, direction);
    n_back = s_curve(x, p->return_feed_rate != 0.0 ? p->return_feed_rate : p->feed_rate, p->acceleration, p->jerk,
                     dur, jerk, msg, n);
    if (n_back < 0) return 1;
    profile_init(&s->back, n_back, dur, jerk, p->end_position, -direction);
    s->counts_per_meter = ldexp(1.0, (int)p->encoder_bits) / p->lead;
    s->kp_v = s->mass_total * p->velocity_bandwidth;
    s->ki_v = s->kp_v / p->velocity_integral_time;
    s->force_gravity = p->mass_stage * p->gravity;
    /* braking current: Ma * stop_deceleration, or the current limit (0 or beyond it) */
    a_stop = p->stop_deceleration;
    limit = p->current_limit - fabs(s->force_gravity) / s->kf;
    if (a_stop == 0) {
        s->stop_current = limit;
    } else {
        double want = s->mass_total * a_stop / s->kf;
        s->stop_current = want < limit ? want : limit;
    }
    s->stop_deceleration = s->stop_current * s->kf / s->mass_total;
    /* noise AR(1): a = exp(-2 pi f_n h), b = std sqrt(1 - a^2) */
    s->noise_a = exp(-2 * PLANT_PI * p->noise_bandwidth * s->h);
    s->noise_b = p->noise_force_std * sqrt(1 - pow(s->noise_a, 2.0));
    /* current lag over a substep, exact: decay exp(-w dt), average factor (1 - exp(-w dt)) / (w dt) */
    wdt = p->current_bandwidth * s->dt;
    s->lag = exp(-wdt);
    s->lag_avg = -expm1(-wdt) / wdt;
    s->f_tooth = p->spindle_speed / 60.0 * p->teeth;
    s->ripple_k = 2.0 * PLANT_PI / p->ripple_period;
    s->impact_on = p->impact_type != 0;
    s->cut_on = p->cutting_mean != 0.0 || p->cutting_amplitude != 0.0;
    return 0;
}

static int model_init(ModelState *s, ModelVars *p, double start_time, const char *resource_dir, char *msg,
                      size_t n)
{
    if (derive(s, p, resource_dir, 1, msg, n)) return 1;
    reset_run(s, p, start_time);
    return 0;
}

/* BallScrewAxis.step(stop): t_k -> t_k+1; afterwards the outputs belong to t_k+1 */
static void model_step(ModelState *s, ModelVars *p)
{
    const int64_t n = s->n;
    const int32_t S = p->substeps;
    const double h = s->h, dt = s->dt, lag = s->lag, lag_avg = s->lag_avg, kf = s->kf;
    const double ripple_a = p->ripple_amplitude, ripple_k = s->ripple_k;
    double t_k = s->start_time + (double)n * h, speed, f_const, z, v, zs, vs, i_act, i_ref, f_col, f_cut, t_sub;
    double t_next, damping;
    const double f_ext = p->force_external;
    const int ext_on = f_ext != 0.0;
    int stop = p->stop && p->stop_enabled;
    int32_t j;
    if (stop && !s->stop_prev && !s->stopping) {
        double v_meas = (s->position - s->pos_prev) / h;
        s->stopping = 1, s->stop_t = t_k;
        s->stop_direction = v_meas > 0.0 ? 1.0 : v_meas < 0.0 ? -1.0 : 0.0;
        if (s->stop_direction == 0.0) /* already at rest: hold at once */
            s->stopped = 1, s->hold_position = s->position, s->integ = 0.0;
        /* current_ref[k] is published with position[k]: the drive brakes from sample k+1 */
    }
    s->stop_prev = stop != 0;
    /* noise[k+1] = a noise[k] + b N(0, 1) */
    s->noise = s->noise_a * s->noise + s->noise_b * py_gauss(&s->rng, 0.0, 1.0);

    /* Da(t) = damping + damping_rate (n h), held at 0 from below (the drift of the viscous friction) */
    damping = p->damping + p->damping_rate * ((double)n * h);
    if (!(damping > 0.0)) damping = 0.0;
    i_ref = s->i_ref;
    /* the random force is friction fluctuation of sliding: it fades out below noise_velocity */
    speed = fabs(s->v); /* abs(): fabs keeps abs(-0.0) == 0.0 */
    f_const = (speed >= p->noise_velocity ? s->noise : s->noise * speed / p->noise_velocity) + s->force_gravity;
    z = s->z, v = s->v, zs = s->zs, vs = s->vs, i_act = s->i_act;
    f_col = f_cut = 0.0;
    t_sub = s->start_time + (double)(n * S) * dt;
    for (j = 0; j < S; ++j) {
        double di, i_mean, f_load;
        /* current lag, exact over the substep: i(t+dt) = i_ref + (i - i_ref) e^(-w dt) */
        di = i_act - i_ref;
        i_mean = i_ref + di * lag_avg;
        i_act = i_ref + di * lag;
        if (s->impact_on || s->cut_on || ext_on) {
            double t = t_sub + (double)j * dt;
            f_col = s->impact_on ? impact(s, p, t, z, v) : 0.0;
            /* F_col = F_impact + F_ext: the workspace's contact adds (an input of 0 changes nothing) */
            if (ext_on) f_col = f_col + f_ext;
            if (s->cut_on) f_cut = cutting(s, p, t);
            f_load = f_col + f_cut + f_const;
        } else {
            f_load = f_const;
        }
        if (p->two_mass) {
            /* F_c = kc (zs - z) + cc (vs - v);  Ms vs' = kf i - F_fric - F_c;  Mz v' = F_c - F_load */
            double f_c = p->coupling_stiffness * (zs - z) + p->coupling_damping * (vs - v);
            vs = friction_step(vs, kf * i_mean - f_c, s->mass_screw, dt, damping, p->coulomb, p->stiction,
                               p->stick_velocity, ripple_a != 0.0 ? ripple_a * sin(ripple_k * zs) : 0.0);
            v += (f_c - f_load) / s->mass_stage * dt;
            zs += vs * dt;
            z += v * dt;
        } else {
            /* Ma z'' = kf i - F_fric(z', z) - F_load (semi-implicit Euler: velocity, then position) */
            v = friction_step(v, kf * i_mean - f_load, s->mass_total, dt, damping, p->coulomb, p->stiction,
                              p->stick_velocity, ripple_a != 0.0 ? ripple_a * sin(ripple_k * z) : 0.0);
            z += v * dt;
        }
    }
    if (!p->two_mass) zs = z, vs = v;
    /* truth outputs belong to t_k+1, like the positions: forces at the final state */
    t_next = s->start_time + (double)(n + 1) * h;
    f_col = s->impact_on ? impact(s, p, t_next, z, v) : 0.0;
    if (ext_on) f_col = f_col + f_ext;
    f_cut = s->cut_on ? cutting(s, p, t_next) : 0.0;
    s->z = z, s->v = v, s->zs = zs, s->vs = vs, s->i_act = i_act;
    s->contact = f_col != 0.0;
    s->n = n + 1;
    /* sample k+1: encoder, then the controller's reference for [t_k+1, t_k+2] */
    s->pos_prev = s->position;
    s->position = encoder(s, zs);
    s->i_ref = control(s, p, s->start_time + (double)(n + 1) * h);
    outputs(s, p, f_col, f_cut);
}

static void model_timing(const ModelState *s, double *h, double *t0, int64_t *n)
{
    *h = s->h;
    *t0 = s->start_time;
    *n = s->n;
}

/* A derived constant of the state, for model_check_state (model.h DobConstant). */
#define PLANT_DOUBLES(f) DOB_REAL(ModelState, f)
#define PLANT_INT(f) DOB_EXACT(ModelState, f)
#define PLANT_PROFILE(f) PLANT_INT(f.n_segments), PLANT_DOUBLES(f.t), PLANT_DOUBLES(f.p), PLANT_DOUBLES(f.v), \
    PLANT_DOUBLES(f.a), PLANT_DOUBLES(f.j), PLANT_DOUBLES(f.end), PLANT_DOUBLES(f.duration)

/* ModelState's constants, in its order, up to the impact table (checked on its own: it comes from a file). */
static const DobConstant PLANT_CONSTANTS[] = {
    PLANT_DOUBLES(kf), PLANT_DOUBLES(mass_screw), PLANT_DOUBLES(mass_stage), PLANT_DOUBLES(mass_total),
    PLANT_DOUBLES(h), PLANT_DOUBLES(dt), PLANT_DOUBLES(tool_stiffness), PLANT_DOUBLES(tool_break_force),
    PLANT_DOUBLES(counts_per_meter), PLANT_DOUBLES(kp_v), PLANT_DOUBLES(ki_v), PLANT_DOUBLES(force_gravity),
    PLANT_DOUBLES(stop_current), PLANT_DOUBLES(stop_deceleration), PLANT_DOUBLES(noise_a), PLANT_DOUBLES(noise_b),
    PLANT_DOUBLES(lag), PLANT_DOUBLES(lag_avg), PLANT_DOUBLES(f_tooth), PLANT_DOUBLES(ripple_k),
    PLANT_INT(impact_on), PLANT_INT(cut_on), PLANT_PROFILE(fwd), PLANT_PROFILE(back),
};

/* Relative difference a constant may have from its re-derivation: exp, pow and sin are the C
 * library's, which may round the last bit otherwise where the state is restored. */
#define PLANT_CONSTANT_RTOL 1e-12

/* The impact table as load_profile leaves it: 2..MAX_TABLE_ROWS rows of finite values at increasing
 * times with impact_type 5, none otherwise, zeros after the last row. */
static int check_table(const ModelState *s, const ModelVars *p, char *msg, size_t n)
{
    const int32_t rows = s->n_table;
    int32_t k;
    if (p->impact_type == 5 ? dob_check_within(msg, n, "n_table", rows, 2, MAX_TABLE_ROWS)
                            : dob_check_within(msg, n, "n_table", rows, 0, 0))
        return 1;
    if (dob_check_finite_array(msg, n, "table_time", s->table_time, rows)
        || dob_check_finite_array(msg, n, "table_force", s->table_force, rows))
        return 1;
    for (k = 1; k < rows; ++k) {
        if (!(s->table_time[k] > s->table_time[k - 1])) {
            snprintf(msg, n, "%s: table_time[%d] does not increase", MODEL_STATE_LABEL, (int)k);
            return 1;
        }
    }
    for (k = rows; k < MAX_TABLE_ROWS; ++k) {
        if (s->table_time[k] != 0.0 || s->table_force[k] != 0.0) {
            snprintf(msg, n, "%s: table row %d is after the last (n_table = %d) but not empty", MODEL_STATE_LABEL,
                     (int)k, (int)rows);
            return 1;
        }
    }
    return 0;
}

/* BallScrewAxis.set_state's checks, in its order and with its messages (n first: the counters are bounded
 * by it); then what only the C state holds: the impact table and the constants. */
static DOB_UNUSED int model_check_state(const ModelState *s, const ModelVars *p, double start_time, char *msg,
                                        size_t n)
{
    const char *name[] = {"z", "v", "zs", "vs", "i_act", "i_ref", "integ", "pos_prev", "noise", "pen_ref",
                          "pen_break", "offset", "stop_t", "stop_direction", "hold_position", "position",
                          "position_reference", "start_time"};
    const double value[] = {s->z, s->v, s->zs, s->vs, s->i_act, s->i_ref, s->integ, s->pos_prev, s->noise,
                            s->pen_ref, s->pen_break, s->offset, s->stop_t, s->stop_direction, s->hold_position,
                            s->position, s->position_reference, s->start_time};
    ModelState *derived;
    size_t i;
    int failed = 0;
    (void)start_time; /* the layer holds the run's start against it */
    if (dob_check_within(msg, n, "n", s->n, 0, DOB_MAX_SAMPLE_INDEX)) return 1;
    for (i = 0; i < sizeof value / sizeof value[0]; ++i)
        if (dob_check_finite(msg, n, name[i], value[i])) return 1;
    if (s->stop_direction != 0.0 && s->stop_direction != 1.0 && s->stop_direction != -1.0) {
        char a[32];
        snprintf(msg, n, "%s: stop_direction = %s is not -1, 0 or 1", MODEL_STATE_LABEL, dob_repr(s->stop_direction, a));
        return 1;
    }
    /* tool_force's phases: intact, buckled, broken; a broken tool's second hit */
    if (dob_check_within(msg, n, "phase", s->phase, 0, 2) || dob_check_within(msg, n, "hits", s->hits, 1, 2)
        || dob_check_within(msg, n, "broken", s->broken, 0, 1)
        || dob_check_within(msg, n, "stop_prev", s->stop_prev, 0, 1)
        || dob_check_within(msg, n, "stopping", s->stopping, 0, 1)
        || dob_check_within(msg, n, "contact", s->contact, 0, 1)
        || dob_check_within(msg, n, "stopped", s->stopped, 0, 1))
        return 1;
    /* random.getstate(): MT19937's position 0..624 (624: regenerate first), gauss()'s cached value */
    if (dob_check_within(msg, n, "rng.index", s->rng.index, 0, MT_N)
        || dob_check_within(msg, n, "rng.has_gauss_next", s->rng.has_gauss_next, 0, 1)
        || (s->rng.has_gauss_next && dob_check_finite(msg, n, "rng.gauss_next", s->rng.gauss_next)))
        return 1;
    if (check_table(s, p, msg, n)) return 1;
    /* the constants: what derive gives for these parameters (the table is not re-read), integers exactly */
    derived = (ModelState *)malloc(sizeof *derived);
    if (!derived) {
        snprintf(msg, n, "%s: out of memory to check it", MODEL_STATE_LABEL);
        return 1;
    }
    if (derive(derived, p, NULL, 0, msg, n)) {
        free(derived);
        return 1;
    }
    failed = dob_check_constants(msg, n, s, derived, PLANT_CONSTANTS, sizeof PLANT_CONSTANTS / sizeof PLANT_CONSTANTS[0],
                                 PLANT_CONSTANT_RTOL);
    free(derived);
    return failed;
}
