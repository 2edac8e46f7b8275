/* C twin of core.py: the NC playing a planned part program (its path table) at the drives' sample rate.
 *
 * Every expression is core.py's, in the same order of operations; the build keeps IEEE semantics
 * (-ffp-contract=off, no fast-math), and cos/sin are the C library's, as Python's math module's are,
 * so each sample is bit-equal to NcProgram.step() where both use one libm.  The table reader takes
 * the file core.PathTable.text() writes, with its checks and messages.  Knows nothing of FMI.
 */
#include "core.h"

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <string.h>

#define NC_HEADER "dobguard-nc-path 2"
/* core.HEADER_V1: its block rows have no tool and no spiral rate q (both read as 0) */
#define NC_HEADER_V1 "dobguard-nc-path 1"
/* fields of the widest row (B of version 2: 5 words and 13 numbers) */
#define NC_MAX_FIELDS 18

/* A message into msg (n bytes), cut to fit. */
static void nc_say(char *msg, size_t n, const char *fmt, ...)
{
    va_list ap;
    if (n == 0) return;
    va_start(ap, fmt);
    vsnprintf(msg, n, fmt, ap);
    va_end(ap);
}

/* core._unhex: exactly 16 lowercase hex digits, a double's bits */
static int nc_unhex(const char *text, double *out)
{
    uint64_t bits = 0;
    int i;
    for (i = 0; i < 16; ++i) {
        const char c = text[i];
        int d;
        if (c >= '0' && c <= '9') d = c - '0';
        else if (c >= 'a' && c <= 'f') d = c - 'a' + 10;
        else return 0;
        bits = bits << 4 | (uint64_t)d;
    }
    if (text[16] != '\0') return 0;
    memcpy(out, &bits, sizeof *out);
    return 1;
}

/* core._int: digits with a leading '-', at most 10 of them (the value within int32 is the caller's check) */
static int nc_int(const char *text, int64_t *out)
{
    const char *d = text[0] == '-' ? text + 1 : text;
    size_t len = strlen(d), i;
    int64_t x = 0;
    if (len < 1 || len > 10) return 0;
    for (i = 0; i < len; ++i) {
        if (d[i] < '0' || d[i] > '9') return 0;
        x = x * 10 + (d[i] - '0');
    }
    *out = text[0] == '-' ? -x : x;
    return 1;
}

/* str.split(" "): fields between single spaces (empty ones included), in place; the count, or -1 beyond max */
static int nc_split(char *line, char **field, int max)
{
    int count = 0;
    char *p = line;
    for (;;) {
        char *sp = strchr(p, ' ');
        if (count == max) return -1;
        field[count++] = p;
        if (!sp) break;
        *sp = '\0';
        p = sp + 1;
    }
    return count;
}

/* One row (its fields) into the table; 0, 1 for a row that does not belong here, 2 for a malformed
 * number, 3 with the message written (a range), as core.PathTable.parse decides it. */
static int nc_row(ModelState *s, char **f, int count, int v1, int *have_start, int *ended, const char *at, char *msg,
                  size_t n)
{
    double x[13];
    int64_t k, kind, line, cut, tool = 0;
    int i;
    const int first = v1 ? 4 : 5, numbers = v1 ? 12 : 13;
    if (strcmp(f[0], "S") == 0 && count == 4 && !*have_start) {
        for (i = 0; i < 3; ++i)
            if (!nc_unhex(f[1 + i], &s->start[i])) return 2;
        *have_start = 1;
        return 0;
    }
    if (strcmp(f[0], "B") == 0 && count == first + numbers && *have_start && s->n_phases == 0) {
        NcBlock *b;
        if (!nc_int(f[1], &kind) || !nc_int(f[2], &line) || !nc_int(f[3], &cut)) return 2;
        if (!v1 && !nc_int(f[4], &tool)) return 2;
        x[12] = 0.0;
        for (i = 0; i < numbers; ++i)
            if (!nc_unhex(f[first + i], &x[i])) return 2;
        if (kind < 0 || kind > 4 || (cut != 0 && cut != 1) || line < 0 || line > 2147483647) {
            nc_say(msg, n, "%s: kind, line or cutting out of range", at);
            return 3;
        }
        if (tool < 0 || tool > NC_MAX_TOOLS) {
            nc_say(msg, n, "%s: tool %lld is not 0 to %d", at, (long long)tool, NC_MAX_TOOLS);
            return 3;
        }
        if (!(x[11] >= 0.0)) {
            nc_say(msg, n, "%s: a negative spindle speed", at);
            return 3;
        }
        if (s->n_blocks == NC_MAX_BLOCKS) {
            nc_say(msg, n, "%s: more than %d blocks", at, NC_MAX_BLOCKS);
            return 3;
        }
        b = &s->blocks[s->n_blocks++];
        b->kind = (int32_t)kind, b->line = (int32_t)line, b->cutting = (int32_t)cut, b->tool = (int32_t)tool;
        for (i = 0; i < 3; ++i) b->p0[i] = x[i], b->u[i] = x[3 + i];
        b->center[0] = x[6], b->center[1] = x[7], b->radius = x[8], b->theta0 = x[9], b->w = x[10];
        b->spindle_speed = x[11], b->q = x[12];
        return 0;
    }
    if (strcmp(f[0], "P") == 0 && count == 7 && *have_start) {
        double t;
        if (!nc_unhex(f[1], &t) || !nc_int(f[2], &k)) return 2;
        for (i = 0; i < 4; ++i)
            if (!nc_unhex(f[3 + i], &x[i])) return 2;
        if (!(0 <= k && k < s->n_blocks)) {
            nc_say(msg, n, "%s: block %lld is not in the table (%d blocks)", at, (long long)k, (int)s->n_blocks);
            return 3;
        }
        if (s->n_phases && !(t >= s->phase_t[s->n_phases - 1])) {
            nc_say(msg, n, "%s: phase time does not increase", at);
            return 3;
        }
        if (s->n_phases == NC_MAX_PHASES) {
            nc_say(msg, n, "%s: more than %d phases", at, NC_MAX_PHASES);
            return 3;
        }
        i = s->n_phases++;
        s->phase_t[i] = t, s->phase_block[i] = (int32_t)k;
        s->phase_s0[i] = x[0], s->phase_v0[i] = x[1], s->phase_a0[i] = x[2], s->phase_j[i] = x[3];
        return 0;
    }
    if (strcmp(f[0], "E") == 0 && count == 5 && *have_start) {
        if (!nc_unhex(f[1], &s->end_time)) return 2;
        for (i = 0; i < 3; ++i)
            if (!nc_unhex(f[2 + i], &s->end[i])) return 2;
        if (s->n_phases && !(s->end_time >= s->phase_t[s->n_phases - 1])) {
            nc_say(msg, n, "%s: the end time is before the last phase", at);
            return 3;
        }
        *ended = 1;
        return 0;
    }
    return 1;
}

/* Every number of a read table finite (core.PathTable.parse's last check) */
static int nc_table_finite(const ModelState *s)
{
    int32_t i, k;
    for (i = 0; i < 3; ++i)
        if (!(s->start[i] - s->start[i] == 0.0 && s->end[i] - s->end[i] == 0.0)) return 0;
    if (!(s->end_time - s->end_time == 0.0)) return 0;
    for (k = 0; k < s->n_blocks; ++k) {
        const NcBlock *b = &s->blocks[k];
        const double v[13] = {b->p0[0], b->p0[1], b->p0[2], b->u[0], b->u[1], b->u[2], b->center[0], b->center[1],
                              b->radius, b->theta0, b->w, b->spindle_speed, b->q};
        for (i = 0; i < 13; ++i)
            if (!(v[i] - v[i] == 0.0)) return 0;
    }
    for (k = 0; k < s->n_phases; ++k) {
        const double v[5] = {s->phase_t[k], s->phase_s0[k], s->phase_v0[k], s->phase_a0[k], s->phase_j[k]};
        for (i = 0; i < 5; ++i)
            if (!(v[i] - v[i] == 0.0)) return 0;
    }
    return 1;
}

/* core.PathTable.parse over an open file named `where`: 0, or 1 with the message */
static int nc_read_table(ModelState *s, FILE *f, const char *where, char *msg, size_t n)
{
    char line[NC_MAX_LINE + 3], at[1100];
    char *field[NC_MAX_FIELDS];
    int lineno = 0, have_start = 0, ended = 0, v1 = 0;
    for (;;) {
        size_t len;
        int count, r;
        if (!fgets(line, sizeof line, f)) break;
        ++lineno;
        nc_say(at, sizeof at, "%s:%d", where, lineno);
        len = strlen(line);
        if (len > 0 && line[len - 1] == '\n') line[--len] = '\0';
        else if (!feof(f)) len = NC_MAX_LINE + 1; /* cut off by the buffer: longer than a row may be */
        if (lineno == 1) {
            while (len > 0 && len <= NC_MAX_LINE && line[len - 1] == '\r') line[--len] = '\0';
            if (len > NC_MAX_LINE || (strcmp(line, NC_HEADER) != 0 && strcmp(line, NC_HEADER_V1) != 0)) {
                nc_say(msg, n, "%s:1: not a path table (the first line must be '%s')", where, NC_HEADER);
                return 1;
            }
            v1 = strcmp(line, NC_HEADER_V1) == 0;
            continue;
        }
        if (len > NC_MAX_LINE) {
            nc_say(msg, n, "%s: a line longer than %d characters", at, NC_MAX_LINE);
            return 1;
        }
        while (len > 0 && line[len - 1] == '\r') line[--len] = '\0';
        if (ended) {
            nc_say(msg, n, "%s: a row after the end row E", at);
            return 1;
        }
        count = nc_split(line, field, NC_MAX_FIELDS);
        r = count < 0 ? 1 : nc_row(s, field, count, v1, &have_start, &ended, at, msg, n);
        if (r == 1) nc_say(msg, n, "%s: not a row of the table here", at);
        if (r == 2) nc_say(msg, n, "%s: a malformed number", at);
        if (r) return 1;
    }
    if (lineno == 0) {
        nc_say(msg, n, "%s:1: not a path table (the first line must be '%s')", where, NC_HEADER);
        return 1;
    }
    if (!have_start || !ended) {
        nc_say(msg, n, "%s: the table has no %s", where, !have_start ? "start row S" : "end row E");
        return 1;
    }
    if (!nc_table_finite(s)) {
        nc_say(msg, n, "%s: a number of the table is not finite", where);
        return 1;
    }
    return 0;
}

/* dir + "/" + name, bounded */
static void nc_join(const char *dir, const char *name, char *out, size_t n)
{
    size_t len = strlen(dir);
    nc_say(out, n, "%s%s%s", dir, (len && dir[len - 1] == '/') ? "" : "/", name);
}

/* A readable regular file (os.path.isfile: a folder opens on some systems but does not read). */
static FILE *nc_open(const char *path)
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

/* core.PathTable.load(spec, resource_dir): a bare file name in the resources, then resources/programs */
static int nc_load_table(ModelState *s, const char *spec, const char *resource_dir, char *msg, size_t n)
{
    char cand[2][1200];
    int n_cand = 0, i, failed;
    FILE *f = NULL;
    const char *path = NULL;
    if (spec[0] != '/' && !strchr(spec, '/')) {
        if (resource_dir && resource_dir[0] != '\0') {
            char programs[1200];
            nc_join(resource_dir, spec, cand[n_cand++], sizeof cand[0]);
            nc_join(resource_dir, "programs", programs, sizeof programs);
            nc_join(programs, spec, cand[n_cand++], sizeof cand[0]);
        }
    } else {
        nc_say(cand[n_cand++], sizeof cand[0], "%s", spec);
    }
    for (i = 0; i < n_cand && !f; ++i) {
        f = nc_open(cand[i]);
        if (f) path = cand[i];
    }
    if (!f) {
        size_t j;
        nc_say(msg, n, "path_table: file not found: '%s' (looked in: ", spec);
        for (i = 0; i < n_cand; ++i) {
            j = strlen(msg);
            nc_say(msg + j, n - j, "%s%s", i ? ", " : "", cand[i]);
        }
        j = strlen(msg);
        nc_say(msg + j, n - j, ")");
        return 1;
    }
    failed = nc_read_table(s, f, path, msg, n);
    fclose(f);
    return failed;
}

/* NcProgram.point(tau): the axes' position, velocity and acceleration, cutting, line, done at program time tau */
static void nc_point(const ModelState *s, double tau, double out[9], double *speed, int32_t *cutting, int32_t *line,
                     int32_t *done, int32_t *tool)
{
    int32_t lo = 0, hi = s->n_phases, k, i;
    const NcBlock *b;
    double d, sp, sd, sdd;
    *speed = 0.0, *cutting = 0, *line = 0, *done = 0;
    if (s->n_phases == 0 || tau < s->phase_t[0]) {
        /* before the program: its first block's tool */
        for (i = 0; i < 3; ++i) out[i] = s->start[i], out[3 + i] = 0.0, out[6 + i] = 0.0;
        *tool = s->n_blocks ? s->blocks[0].tool : 0;
        return;
    }
    if (tau >= s->end_time) {
        /* after it: its last block's */
        for (i = 0; i < 3; ++i) out[i] = s->end[i], out[3 + i] = 0.0, out[6 + i] = 0.0;
        *done = 1;
        *tool = s->n_blocks ? s->blocks[s->n_blocks - 1].tool : 0;
        return;
    }
    /* bisect_right(times, tau) - 1: the last phase starting at or before tau */
    while (lo < hi) {
        const int32_t mid = (lo + hi) / 2;
        if (tau < s->phase_t[mid]) hi = mid;
        else lo = mid + 1;
    }
    k = lo - 1;
    b = &s->blocks[s->phase_block[k]];
    d = tau - s->phase_t[k];
    /* s = s0 + v0 d + a0 d^2/2 + j d^3/6;  s' = v0 + a0 d + j d^2/2;  s'' = a0 + j d */
    sp = s->phase_s0[k] + s->phase_v0[k] * d + s->phase_a0[k] * d * d / 2.0 + s->phase_j[k] * d * d * d / 6.0;
    sd = s->phase_v0[k] + s->phase_a0[k] * d + s->phase_j[k] * d * d / 2.0;
    sdd = s->phase_a0[k] + s->phase_j[k] * d;
    if (b->kind == 4) {
        /* a dwell: the block's start, at rest */
        for (i = 0; i < 3; ++i) out[i] = b->p0[i], out[3 + i] = 0.0, out[6 + i] = 0.0;
    } else if (b->kind <= 1) {
        /* a line: p = p0 + u s, p' = u s', p'' = u s'' */
        for (i = 0; i < 3; ++i) out[i] = b->p0[i] + b->u[i] * sp;
        for (i = 0; i < 3; ++i) out[3 + i] = b->u[i] * sd;
        for (i = 0; i < 3; ++i) out[6 + i] = b->u[i] * sdd;
    } else if (b->q != 0.0) {
        /* a spiral: r = R + q s, theta = theta0 + w s;  dx/ds = q cos - r w sin, d2x/ds2 = -2 q w sin - r w^2 cos,
         * dy/ds = q sin + r w cos, d2y/ds2 = 2 q w cos - r w^2 sin;  x' = dx/ds s', x'' = d2x/ds2 s'^2 + dx/ds s'' */
        const double q = b->q, w = b->w;
        const double r = b->radius + q * sp;
        const double theta = b->theta0 + w * sp;
        const double c = cos(theta), sn = sin(theta);
        const double dx = q * c - r * w * sn, dy = q * sn + r * w * c;
        const double ddx = -2.0 * q * w * sn - r * w * w * c, ddy = 2.0 * q * w * c - r * w * w * sn;
        out[0] = b->center[0] + r * c;
        out[1] = b->center[1] + r * sn;
        out[2] = b->p0[2] + b->u[2] * sp;
        out[3] = dx * sd;
        out[4] = dy * sd;
        out[5] = b->u[2] * sd;
        out[6] = ddx * sd * sd + dx * sdd;
        out[7] = ddy * sd * sd + dy * sdd;
        out[8] = b->u[2] * sdd;
    } else {
        /* an arc: theta = theta0 + w s;  x = cx + R cos theta, y = cy + R sin theta, z = z0 + u_z s */
        const double r = b->radius, w = b->w;
        const double theta = b->theta0 + w * sp;
        const double c = cos(theta), sn = sin(theta);
        const double ws = w * sd;
        out[0] = b->center[0] + r * c;
        out[1] = b->center[1] + r * sn;
        out[2] = b->p0[2] + b->u[2] * sp;
        out[3] = -r * sn * ws;
        out[4] = r * c * ws;
        out[5] = b->u[2] * sd;
        /* x'' = -R cos (w s')^2 - R sin w s'';  y'' = -R sin (w s')^2 + R cos w s'' */
        out[6] = -r * c * ws * ws - r * sn * w * sdd;
        out[7] = -r * sn * ws * ws + r * c * w * sdd;
        out[8] = b->u[2] * sdd;
    }
    *speed = b->spindle_speed, *cutting = b->cutting, *line = b->line, *tool = b->tool;
}

/* NcProgram._outputs: the point for the next sample, at program time (played + 1) h - start_delay (held: at rest) */
static void nc_outputs(const ModelState *s, ModelVars *v)
{
    double out[9], speed;
    int32_t cutting, line, done, tool, i;
    nc_point(s, (double)(s->played + 1) * s->h - s->start_delay, out, &speed, &cutting, &line, &done, &tool);
    if (s->held)
        for (i = 3; i < 9; ++i) out[i] = 0.0;
    v->spindle_speed = speed;
    v->position_x = out[0], v->position_y = out[1], v->position_z = out[2];
    v->velocity_x = out[3], v->velocity_y = out[4], v->velocity_z = out[5];
    v->acceleration_x = out[6], v->acceleration_y = out[7], v->acceleration_z = out[8];
    v->cutting = cutting, v->line = line, v->tool = tool, v->program_done = done;
    v->stop = s->stop, v->held = s->held;
}

static int model_init(ModelState *s, ModelVars *v, double start_time, const char *resource_dir, char *msg,
                      size_t n)
{
    memset(s, 0, sizeof *s);
    /* table_spec: the shipped program numbered `program` (declared 0..NC_PROGRAMS_COUNT), else path_table */
    if (nc_load_table(s, v->program > 0 ? NC_PROGRAMS[v->program - 1] : v->path_table, resource_dir, msg, n))
        return 1;
    s->h = v->sample_time;
    s->start_delay = v->start_delay;
    s->start_time = start_time;
    s->n = 0;
    s->played = 0;
    s->held = s->stop = 0;
    nc_outputs(s, v);
    return 0;
}

/* NcProgram.step: one sample with the alarms held; stop = their OR, and with feed_hold the program holds */
static void model_step(ModelState *s, ModelVars *v)
{
    s->n += 1;
    s->stop = v->alarm_x || v->alarm_y || v->alarm_z;
    if (s->stop && v->feed_hold) s->held = 1;
    if (!s->held) s->played += 1;
    nc_outputs(s, v);
}

static void model_timing(const ModelState *s, double *h, double *t0, int64_t *n)
{
    *h = s->h;
    *t0 = s->start_time;
    *n = s->n;
}

/* A derived constant of the state is a parameter's value (h, start_delay): model_check_state holds them.
 *
 * NcProgram.set_state's checks (n, start_time), then what only the C state holds: the table as
 * the reader leaves it (counts within the arrays, kinds, lines and flags in range, block indices
 * within the blocks, phase times in order and before the end, numbers finite, zeros after the last
 * rows) and the constants of the parameters. */
static DOB_UNUSED int model_check_state(const ModelState *s, const ModelVars *v, double start_time, char *msg,
                                        size_t n)
{
    int32_t k;
    (void)start_time; /* the layer holds the run's start against it */
    if (dob_check_within(msg, n, "n", s->n, 0, DOB_MAX_SAMPLE_INDEX)) return 1;
    if (dob_check_finite(msg, n, "start_time", s->start_time)) return 1;
    if (dob_check_within(msg, n, "played", s->played, 0, s->n) || dob_check_within(msg, n, "held", s->held, 0, 1)
        || dob_check_within(msg, n, "stop", s->stop, 0, 1))
        return 1;
    if (!(s->h == v->sample_time) || !(s->start_delay == v->start_delay)) {
        nc_say(msg, n, "%s: constant 'h' or 'start_delay' is not the one its parameters give", MODEL_STATE_LABEL);
        return 1;
    }
    if (dob_check_within(msg, n, "n_blocks", s->n_blocks, 0, NC_MAX_BLOCKS)
        || dob_check_within(msg, n, "n_phases", s->n_phases, 0, NC_MAX_PHASES))
        return 1;
    if (dob_check_finite_array(msg, n, "start", s->start, 3) || dob_check_finite_array(msg, n, "end", s->end, 3)
        || dob_check_finite(msg, n, "end_time", s->end_time)
        || dob_check_finite_array(msg, n, "phase_t", s->phase_t, s->n_phases)
        || dob_check_finite_array(msg, n, "phase_s0", s->phase_s0, s->n_phases)
        || dob_check_finite_array(msg, n, "phase_v0", s->phase_v0, s->n_phases)
        || dob_check_finite_array(msg, n, "phase_a0", s->phase_a0, s->n_phases)
        || dob_check_finite_array(msg, n, "phase_j", s->phase_j, s->n_phases))
        return 1;
    for (k = 0; k < s->n_blocks; ++k) {
        const NcBlock *b = &s->blocks[k];
        if (dob_check_finite_array(msg, n, "blocks.p0", b->p0, 3) || dob_check_finite_array(msg, n, "blocks.u", b->u, 3)
            || dob_check_finite_array(msg, n, "blocks.center", b->center, 2)
            || dob_check_finite(msg, n, "blocks.radius", b->radius)
            || dob_check_finite(msg, n, "blocks.theta0", b->theta0) || dob_check_finite(msg, n, "blocks.w", b->w)
            || dob_check_finite(msg, n, "blocks.spindle_speed", b->spindle_speed)
            || dob_check_finite(msg, n, "blocks.q", b->q))
            return 1;
        if (b->spindle_speed < 0.0) {
            nc_say(msg, n, "%s: blocks.spindle_speed is negative", MODEL_STATE_LABEL);
            return 1;
        }
        if (dob_check_within(msg, n, "blocks.kind", b->kind, 0, 4)
            || dob_check_within(msg, n, "blocks.cutting", b->cutting, 0, 1)
            || dob_check_within(msg, n, "blocks.line", b->line, 0, 2147483647)
            || dob_check_within(msg, n, "blocks.tool", b->tool, 0, NC_MAX_TOOLS))
            return 1;
    }
    for (k = 0; k < s->n_phases; ++k) {
        if (dob_check_within(msg, n, "phase_block", s->phase_block[k], 0, s->n_blocks - 1)) return 1;
        if (k > 0 && !(s->phase_t[k] >= s->phase_t[k - 1])) {
            nc_say(msg, n, "%s: phase_t[%d] does not increase", MODEL_STATE_LABEL, (int)k);
            return 1;
        }
    }
    if (s->n_phases > 0 && !(s->end_time >= s->phase_t[s->n_phases - 1])) {
        nc_say(msg, n, "%s: end_time is before the last phase", MODEL_STATE_LABEL);
        return 1;
    }
    {
        /* the rows after the last are as memset leaves them */
        static const NcBlock empty_block;
        for (k = s->n_blocks; k < NC_MAX_BLOCKS; ++k) {
            if (memcmp(&s->blocks[k], &empty_block, sizeof empty_block) != 0) {
                nc_say(msg, n, "%s: block %d is after the last (n_blocks = %d) but not empty", MODEL_STATE_LABEL,
                       (int)k, (int)s->n_blocks);
                return 1;
            }
        }
        for (k = s->n_phases; k < NC_MAX_PHASES; ++k) {
            if (s->phase_t[k] != 0.0 || s->phase_s0[k] != 0.0 || s->phase_v0[k] != 0.0 || s->phase_a0[k] != 0.0
                || s->phase_j[k] != 0.0 || s->phase_block[k] != 0) {
                nc_say(msg, n, "%s: phase %d is after the last (n_phases = %d) but not empty", MODEL_STATE_LABEL,
                       (int)k, (int)s->n_phases);
                return 1;
            }
        }
    }
    return 0;
}
