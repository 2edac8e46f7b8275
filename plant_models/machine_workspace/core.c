/* C twin of core.py: the machine's workspace, the tool and the holder against the workpiece, the
 * fixture and the table.
 *
 * Every expression is core.py's, in the same order of operations (`**` as pow()); the build keeps
 * IEEE semantics (-ffp-contract=off, no fast-math), so each sample is bit-equal to Workspace.step().
 * The model and its equations are in core.py's module docstring.  Knows nothing of FMI.
 */
#include "core.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

/* math.pi */
#define WS_PI 3.141592653589793

/* variables.BODIES: their numbers and which one is cut */
static const int32_t WS_BODY_NUMBER[WS_BODIES] = {1, 2, 3};
static const int32_t WS_BODY_CUT[WS_BODIES] = {1, 0, 0};

/* core.tool_constants: tool k's constants from its length and diameter, the shared overhang, modulus and
 * strength */
static void ws_tool_constants(ModelState *s, const ModelVars *p, int k, double length, double diameter)
{
    const double de = 0.8 * diameter;
    const double inertia = WS_PI * pow(de, 4.0) / 64.0;
    const double lo = p->tool_overhang;
    s->tool_length[k] = length;
    s->tool_diameter[k] = diameter;
    /* side-on: k = 3 E I / L^3, F = sigma pi de^3 / (32 L);  end-on: k = E A / L, F = pi^2 E I / (0.7 L)^2 */
    s->k_side[k] = 3.0 * p->tool_modulus * inertia / pow(lo, 3.0);
    s->f_side[k] = p->tool_strength * WS_PI * pow(de, 3.0) / (32.0 * lo);
    s->k_end[k] = p->tool_modulus * (WS_PI * pow(de, 2.0) / 4.0) / lo;
    s->f_end[k] = pow(WS_PI, 2.0) * p->tool_modulus * inertia / pow(0.7 * lo, 2.0);
    /* torsion: T = F d / 2 up to (sigma / sqrt 3) pi de^3 / 16 */
    s->f_torque[k] = p->tool_strength / sqrt(3.0) * WS_PI * pow(de, 3.0) / 16.0 / (diameter / 2.0);
}

/* Workspace.__init__'s constants (the parameters were checked) */
static void ws_derive(ModelState *s, const ModelVars *p)
{
    /* tool 0: the tool parameters; 1..8: the magazine's */
    const double length[WS_TOOLS] = {p->tool_length, p->tool_1_length, p->tool_2_length, p->tool_3_length,
                                     p->tool_4_length, p->tool_5_length, p->tool_6_length, p->tool_7_length,
                                     p->tool_8_length};
    const double diameter[WS_TOOLS] = {p->tool_diameter, p->tool_1_diameter, p->tool_2_diameter, p->tool_3_diameter,
                                       p->tool_4_diameter, p->tool_5_diameter, p->tool_6_diameter,
                                       p->tool_7_diameter, p->tool_8_diameter};
    int k;
    const double box[WS_BODIES][6] = {
        {p->workpiece_x_min, p->workpiece_x_max, p->workpiece_y_min, p->workpiece_y_max, p->workpiece_z_min,
         p->workpiece_z_max},
        {p->fixture_x_min, p->fixture_x_max, p->fixture_y_min, p->fixture_y_max, p->fixture_z_min, p->fixture_z_max},
        {p->table_x_min, p->table_x_max, p->table_y_min, p->table_y_max, p->table_z_min, p->table_z_max}};
    s->h = p->sample_time;
    for (k = 0; k < WS_TOOLS; ++k) ws_tool_constants(s, p, k, length[k], diameter[k]);
    memcpy(s->boxes, box, sizeof box);
}

/* Workspace._change: the tool leaving keeps its state in the magazine; the new one comes as it was left
 * (intact, or broken), and a touch starts anew */
static void ws_change(ModelState *s, int32_t tool)
{
    if (s->phase == 2) s->broken |= (int32_t)1 << s->active;
    s->active = tool;
    s->phase = (s->broken >> tool & 1) ? 2 : 0;
    s->pen_ref = 0.0;
    s->entry_face = -1;
    s->entry_body = 0;
}

/* Workspace._tool: the touching tool's force magnitude at penetration pen; advances its break state */
static double ws_tool(ModelState *s, const ModelVars *p, double pen, int end_on)
{
    const int32_t t = s->active;
    const double k = end_on ? s->k_end[t] : s->k_side[t], f_break = end_on ? s->f_end[t] : s->f_side[t];
    if (s->phase == 0) {
        const double f = k * pen;
        if (f < f_break) return f;
        if (end_on && p->tool_yield_travel > 0.0) {
            s->phase = 1;
            s->pen_ref = pen;
        } else {
            s->phase = 2;
        }
        return f_break;
    }
    if (s->phase == 1) {
        double f;
        /* buckled: carries the buckling load, unloads elastically */
        if (pen - s->pen_ref >= p->tool_yield_travel) {
            s->phase = 2;
            return 0.0;
        }
        f = pen < s->pen_ref ? f_break - k * (s->pen_ref - pen) : f_break;
        return f > 0.0 ? f : 0.0;
    }
    return 0.0;
}

/* Workspace._contact: the force of the inputs held into the outputs */
static void ws_contact(ModelState *s, ModelVars *p)
{
    const double gx = p->position_x, gy = p->position_y, gz = p->position_z;
    const double vx = p->velocity_x, vy = p->velocity_y, vz = p->velocity_z;
    double tz, fx = 0.0, fy = 0.0, fz = 0.0, magnitude;
    int32_t body = 0, holder = 0, cutting = 0, touching = 0, t;
    int i;
    /* a tool change (the input tool, within its declared range: the layer's check) */
    if (p->tool != s->active) ws_change(s, p->tool);
    t = s->active;
    tz = gz - s->tool_length[t];
    if (s->phase != 2) {
        for (i = 0; i < WS_BODIES; ++i) {
            const double *b = s->boxes[i];
            const double x0 = b[0], x1 = b[1], y0 = b[2], y1 = b[3], z0 = b[4], z1 = b[5];
            const double speed = p->spindle_speed;
            const int32_t cut = WS_BODY_CUT[i];
            if (!(x0 < gx && gx < x1 && y0 < gy && gy < y1 && z0 < tz && tz < z1)) continue;
            if (speed > 0.0 && cut) {
                /* cutting: k_c h (60 / S) v against the motion into the material */
                const double per_rev = 60.0 / speed;
                const double c_side = p->cutting_coefficient * (z1 - tz) * per_rev;
                double side, total, scale = 1.0;
                /* the floor follows the deepest cut */
                body = WS_BODY_NUMBER[i];
                cutting = 1;
                if (tz < s->cut_floor) s->cut_floor = tz;
                fx = -c_side * vx;
                fy = -c_side * vy;
                fz = vz < 0.0 ? p->cutting_coefficient * (s->tool_diameter[t] / 2.0) * per_rev * -vz : 0.0;
                side = sqrt(fx * fx + fy * fy);
                total = sqrt(side * side + fz * fz);
                /* beyond what the tool carries: it breaks, carrying the first limit reached this sample */
                if (side >= s->f_side[t]) scale = s->f_side[t] / side;
                if (fz >= s->f_end[t] && s->f_end[t] / fz < scale) scale = s->f_end[t] / fz;
                if (total >= s->f_torque[t] && s->f_torque[t] / total < scale) scale = s->f_torque[t] / total;
                if (side >= s->f_side[t] || fz >= s->f_end[t] || total >= s->f_torque[t]) {
                    fx = fx * scale;
                    fy = fy * scale;
                    fz = fz * scale;
                    s->phase = 2;
                }
            } else {
                /* touching: along the normal of the nearest face (the first on ties; the workpiece's top:
                 * its cut floor) */
                const double top = cut ? s->cut_floor : z1;
                double depths[6];
                int face = 0, k;
                double f, sign;
                if (!(tz < top)) continue; /* the tip in its own cut */
                body = WS_BODY_NUMBER[i];
                touching = 1;
                depths[0] = gx - x0, depths[1] = x1 - gx, depths[2] = gy - y0, depths[3] = y1 - gy;
                depths[4] = tz - z0, depths[5] = top - tz;
                if (s->entry_body != body) {
                    /* a new touch: the face it comes in by, kept while it lasts */
                    for (k = 1; k < 6; ++k)
                        if (depths[k] < depths[face]) face = k;
                    s->entry_face = face;
                    s->entry_body = body;
                }
                face = s->entry_face;
                f = ws_tool(s, p, depths[face], face == 5);
                sign = face % 2 ? 1.0 : -1.0;
                if (face < 2) fx = sign * f;
                else if (face < 4) fy = sign * f;
                else fz = sign * f;
            }
            break;
        }
    }
    if (!touching) {
        s->entry_face = -1;
        s->entry_body = 0;
    }
    for (i = 0; i < WS_BODIES; ++i) {
        const double *b = s->boxes[i];
        const double x0 = b[0], x1 = b[1], y0 = b[2], y1 = b[3], z0 = b[4], z1 = b[5];
        const double r = p->holder_radius;
        const double ox = (gx + r < x1 ? gx + r : x1) - (gx - r > x0 ? gx - r : x0);
        const double oy = (gy + r < y1 ? gy + r : y1) - (gy - r > y0 ? gy - r : y0);
        const double oz = (gz + p->holder_height < z1 ? gz + p->holder_height : z1) - (gz > z0 ? gz : z0);
        double f, sign;
        if (!(ox > 0.0 && oy > 0.0 && oz > 0.0)) continue;
        /* along the axis of least overlap, away from the body's centre: F = k_h p + c_h p' */
        if (ox <= oy && ox <= oz) {
            sign = gx > (x0 + x1) / 2.0 ? 1.0 : -1.0;
            f = p->holder_stiffness * ox + p->holder_damping * (-sign * vx);
            if (f > 0.0) fx = fx + sign * f;
        } else if (oy <= oz) {
            sign = gy > (y0 + y1) / 2.0 ? 1.0 : -1.0;
            f = p->holder_stiffness * oy + p->holder_damping * (-sign * vy);
            if (f > 0.0) fy = fy + sign * f;
        } else {
            sign = gz + p->holder_height / 2.0 > (z0 + z1) / 2.0 ? 1.0 : -1.0;
            f = p->holder_stiffness * oz + p->holder_damping * (-sign * vz);
            if (f > 0.0) fz = fz + sign * f;
        }
        if (f > 0.0) {
            holder = 1;
            body = WS_BODY_NUMBER[i];
        }
    }
    magnitude = sqrt(fx * fx + fy * fy + fz * fz);
    if (magnitude > s->force_peak) s->force_peak = magnitude;
    /* on the axes: the force on the spindle, positive against +position motion */
    p->force_x = -fx;
    p->force_y = -fy;
    p->force_z = -fz;
    p->force_peak = s->force_peak;
    p->tool_tip_z = tz;
    p->contact = body != 0;
    p->cutting = cutting;
    p->holder_contact = holder;
    p->tool_broken = s->phase == 2;
    p->body = body;
}

static int model_init(ModelState *s, ModelVars *v, double start_time, const char *resource_dir, char *msg,
                      size_t n)
{
    static const char *axis_max[WS_BODIES][3] = {
        {"workpiece_x_max", "workpiece_y_max", "workpiece_z_max"},
        {"fixture_x_max", "fixture_y_max", "fixture_z_max"},
        {"table_x_max", "table_y_max", "table_z_max"}};
    static const char *axis_min[WS_BODIES][3] = {
        {"workpiece_x_min", "workpiece_y_min", "workpiece_z_min"},
        {"fixture_x_min", "fixture_y_min", "fixture_z_min"},
        {"table_x_min", "table_y_min", "table_z_min"}};
    int i, a;
    (void)resource_dir;
    memset(s, 0, sizeof *s);
    ws_derive(s, v);
    /* validate: each box's max above its min */
    for (i = 0; i < WS_BODIES; ++i) {
        for (a = 0; a < 3; ++a) {
            if (!(s->boxes[i][2 * a] < s->boxes[i][2 * a + 1])) {
                snprintf(msg, n, "parameter '%s' must be > %s", axis_max[i][a], axis_min[i][a]);
                return 1;
            }
        }
    }
    /* Workspace.reset */
    s->start_time = start_time;
    s->n = 0;
    s->phase = 0;
    s->pen_ref = 0.0;
    s->force_peak = 0.0;
    s->cut_floor = s->boxes[0][5]; /* nothing cut: the floor is the workpiece's top */
    s->entry_face = -1;
    s->entry_body = 0;
    s->active = 0;
    s->broken = 0;
    ws_contact(s, v);
    return 0;
}

/* Workspace.step: one sample with the inputs held */
static void model_step(ModelState *s, ModelVars *v)
{
    s->n += 1;
    ws_contact(s, v);
}

static void model_timing(const ModelState *s, double *h, double *t0, int64_t *n)
{
    *h = s->h;
    *t0 = s->start_time;
    *n = s->n;
}

/* A derived constant of the state, for model_check_state (model.h DobConstant). */
static const DobConstant WS_CONSTANTS[] = {
    DOB_REAL(ModelState, h), DOB_REAL(ModelState, tool_length), DOB_REAL(ModelState, tool_diameter),
    DOB_REAL(ModelState, k_side), DOB_REAL(ModelState, f_side), DOB_REAL(ModelState, k_end),
    DOB_REAL(ModelState, f_end), DOB_REAL(ModelState, f_torque), DOB_REAL(ModelState, boxes),
};

/* Workspace.set_state's checks, in its order and with its words (n, phase; then the doubles), then the
 * constants re-derived from the parameters. */
static DOB_UNUSED int model_check_state(const ModelState *s, const ModelVars *p, double start_time, char *msg,
                                        size_t n)
{
    ModelState derived;
    (void)start_time; /* the layer holds the run's start against it */
    if (dob_check_within(msg, n, "n", s->n, 0, DOB_MAX_SAMPLE_INDEX)
        || dob_check_within(msg, n, "phase", s->phase, 0, 2)
        || dob_check_within(msg, n, "body", p->body, 0, 3)
        || dob_check_within(msg, n, "entry_face", s->entry_face, -1, 5)
        || dob_check_within(msg, n, "entry_body", s->entry_body, 0, 3)
        || dob_check_finite(msg, n, "start_time", s->start_time) || dob_check_finite(msg, n, "pen_ref", s->pen_ref)
        || dob_check_finite(msg, n, "force_peak", s->force_peak) || dob_check_finite(msg, n, "cut_floor", s->cut_floor)
        || dob_check_within(msg, n, "active", s->active, 0, WS_MAX_TOOLS)
        || dob_check_within(msg, n, "broken", s->broken, 0, ((int64_t)1 << WS_TOOLS) - 1))
        return 1;
    if ((s->broken >> s->active & 1) && s->phase != 2) {
        snprintf(msg, n, "%s: tool %d in the spindle broke before (broken) but its phase %d is not 2",
                 MODEL_STATE_LABEL, (int)s->active, (int)s->phase);
        return 1;
    }
    if (s->force_peak < 0.0) {
        char a[32];
        snprintf(msg, n, "%s: force_peak = %s is negative", MODEL_STATE_LABEL, dob_repr(s->force_peak, a));
        return 1;
    }
    if (s->cut_floor > s->boxes[0][5]) {
        char a[32];
        snprintf(msg, n, "%s: cut_floor = %s is above the workpiece's top", MODEL_STATE_LABEL,
                 dob_repr(s->cut_floor, a));
        return 1;
    }
    memset(&derived, 0, sizeof derived);
    ws_derive(&derived, p);
    return dob_check_constants(msg, n, s, &derived, WS_CONSTANTS, sizeof WS_CONSTANTS / sizeof WS_CONSTANTS[0],
                               1e-12);
}
