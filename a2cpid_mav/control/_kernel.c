/*
 * The A2CPID learner's per-step arithmetic in C: the self-tuning net's forward pass, the loss and its
 * hand-derived gradient, and Adam (or AMSGrad). The maths, its notation and the reasons for each
 * choice are documented once, in learner.py; this file follows it line by line, per axis.
 *
 * Every array is a C-contiguous float64 (bool for masks, int64 for counters) buffer owned by the
 * Python caller, which passes the same buffers every step; nothing here allocates or keeps a pointer
 * between calls. Network sizes and the positions of the layers in a parameter row come in `layout`
 * (int64, see LAYOUT_* below); the per-axis hyper-parameters in `constants` (see CONST_*).
 *
 * A layer's weight is stored (in, out) row-major at weight_offset, its bias (out) at bias_offset.
 * Hidden layers are sigmoid, the last layer is linear (the caller squashes it).
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <stdbool.h>
#include <stdint.h>
#include <string.h>

/* layout: axes, params, tuner hidden, identifier hidden (both halves), then per layer of the tuner (3)
 * and of the identifier (3) its weight offset and bias offset. */
enum {
    LAYOUT_AXES,
    LAYOUT_PARAMS,
    LAYOUT_TUNER_HIDDEN,
    LAYOUT_IDENTIFIER_HIDDEN,
    LAYOUT_TUNER_LAYERS,                         /* 3 x (weight offset, bias offset) */
    LAYOUT_IDENTIFIER_LAYERS = LAYOUT_TUNER_LAYERS + 6,
    LAYOUT_SIZE = LAYOUT_IDENTIFIER_LAYERS + 6,
};

/* constants, one row per axis (see A2CPIDLearner._kernel_constants). */
enum {
    CONST_STATE_SCALE,
    CONST_COMMAND_SCALE,
    CONST_SIGMA_DOMAIN_SCALED,
    CONST_GAMMA,
    CONST_ETA,
    CONST_W_ESTIMATE,
    CONST_W_CRITIC,
    CONST_SPREAD_WEIGHT,      /* w_spread sqrt(2 pi e) */
    CONST_R_ESTIMATE,
    CONST_R_ESTIMATE_RATE,
    CONST_R_EFFORT,
    CONST_R_TRACKING,
    CONST_SIGMA_MATCH_WEIGHT, /* c of the reference_code actor loss */
    CONST_LEARNING_RATE,
    CONST_DYNAMIC_DOMAIN,     /* 3: P, I, D */
    CONST_SIZE = CONST_DYNAMIC_DOMAIN + 3,
};

enum { TUNER_INPUTS = 7, GAINS = 3, IDENTIFIER_INPUTS = 3, IDENTIFIER_OUTPUTS = 3, STATS = 7 };

/* Largest hidden width (LearnerConfig allows 256 per half; the identifier holds two halves), and
 * bounds on the axes and the parameters per axis that keep every size product far from overflow. */
#define MAX_HIDDEN 512
#define MAX_AXES 1024
#define MAX_PARAMS (1 << 22)

typedef struct {
    Py_ssize_t n_in, n_out, weight, bias;
} Layer;

typedef struct {
    Py_ssize_t axes, params, tuner_hidden, identifier_width, trace_width;
    Layer tuner[3];
    Layer identifier[3];
} Shape;

/* -- buffers ---------------------------------------------------------------------------------- */

typedef struct {
    Py_buffer view;
    bool held;
    const char *name; /* the argument's name, for errors */
    bool written;     /* an output */
} Buffer;

static int take_buffer(PyObject *obj, Buffer *buffer, const char *name, char format, Py_ssize_t count,
                       bool writable) {
    int flags = PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | (writable ? PyBUF_WRITABLE : 0);
    if (PyObject_GetBuffer(obj, &buffer->view, flags) < 0) {
        return -1;
    }
    buffer->held = true;
    buffer->name = name;
    buffer->written = writable;
    const char *f = buffer->view.format;
    if (f[0] == '<' || f[0] == '=' || f[0] == '@') {
        f++;
    }
    bool format_ok = (format == 'q') ? (f[0] == 'q' || f[0] == 'l') && f[1] == '\0' && buffer->view.itemsize == 8
                                     : f[0] == format && f[1] == '\0';
    if (!format_ok) {
        PyErr_Format(PyExc_TypeError, "%s: buffer of format '%s', expected '%c'", name, buffer->view.format,
                     format);
        return -1;
    }
    if (buffer->view.len != count * buffer->view.itemsize) {
        PyErr_Format(PyExc_ValueError, "%s: %zd items, expected %zd", name,
                     buffer->view.len / buffer->view.itemsize, count);
        return -1;
    }
    return 0;
}

static void release_buffers(Buffer *buffers, size_t count) {
    for (size_t i = 0; i < count; i++) {
        if (buffers[i].held) {
            PyBuffer_Release(&buffers[i].view);
            buffers[i].held = false;
        }
    }
}

/* An output that shares memory with another argument would be read after it is written (or two
 * outputs would overwrite each other): refused, naming both. */
static int refuse_overlaps(const Buffer *buffers, size_t count) {
    for (size_t i = 0; i < count; i++) {
        if (!buffers[i].written || !buffers[i].held) {
            continue;
        }
        const char *a = buffers[i].view.buf;
        for (size_t j = 0; j < count; j++) {
            if (j == i || !buffers[j].held || buffers[j].view.len == 0 || buffers[i].view.len == 0) {
                continue;
            }
            const char *b = buffers[j].view.buf;
            if (a < b + buffers[j].view.len && b < a + buffers[i].view.len) {
                PyErr_Format(PyExc_ValueError, "%s shares memory with %s", buffers[i].name, buffers[j].name);
                return -1;
            }
        }
    }
    return 0;
}

static int read_shape(PyObject *obj, Shape *shape) {
    Buffer layout;
    memset(&layout, 0, sizeof layout);
    if (take_buffer(obj, &layout, "layout", 'q', LAYOUT_SIZE, false) < 0) {
        release_buffers(&layout, 1);
        return -1;
    }
    const int64_t *l = layout.view.buf;
    for (int i = 0; i < LAYOUT_SIZE; i++) {
        if (l[i] < 0 || l[i] > MAX_PARAMS) { /* every entry is a count or an offset into a row */
            release_buffers(&layout, 1);
            PyErr_Format(PyExc_ValueError, "layout: entry %d is %lld, outside 0..%d", i, (long long)l[i], MAX_PARAMS);
            return -1;
        }
    }
    shape->axes = (Py_ssize_t)l[LAYOUT_AXES];
    shape->params = (Py_ssize_t)l[LAYOUT_PARAMS];
    Py_ssize_t h = (Py_ssize_t)l[LAYOUT_TUNER_HIDDEN];
    Py_ssize_t g = 2 * (Py_ssize_t)l[LAYOUT_IDENTIFIER_HIDDEN];
    shape->tuner_hidden = h;
    shape->identifier_width = g;
    shape->trace_width = TUNER_INPUTS + 2 * h + GAINS;
    const Py_ssize_t tuner_widths[4] = {TUNER_INPUTS, h, h, GAINS};
    const Py_ssize_t identifier_widths[4] = {IDENTIFIER_INPUTS, g, g, IDENTIFIER_OUTPUTS};
    for (int i = 0; i < 3; i++) {
        shape->tuner[i] = (Layer){tuner_widths[i], tuner_widths[i + 1], (Py_ssize_t)l[LAYOUT_TUNER_LAYERS + 2 * i],
                                  (Py_ssize_t)l[LAYOUT_TUNER_LAYERS + 2 * i + 1]};
        shape->identifier[i] =
            (Layer){identifier_widths[i], identifier_widths[i + 1], (Py_ssize_t)l[LAYOUT_IDENTIFIER_LAYERS + 2 * i],
                    (Py_ssize_t)l[LAYOUT_IDENTIFIER_LAYERS + 2 * i + 1]};
    }
    release_buffers(&layout, 1);
    bool ok = shape->axes > 0 && shape->axes <= MAX_AXES && h > 0 && g > 0 && h <= MAX_HIDDEN && g <= MAX_HIDDEN;
    for (int i = 0; ok && i < 3; i++) {
        const Layer *layers[2] = {&shape->tuner[i], &shape->identifier[i]};
        for (int k = 0; k < 2; k++) {
            const Layer *a = layers[k];
            ok = ok && a->weight >= 0 && a->bias == a->weight + a->n_in * a->n_out &&
                 a->bias + a->n_out <= shape->params;
        }
    }
    if (!ok) {
        PyErr_SetString(PyExc_ValueError, "layout: inconsistent network sizes or offsets");
        return -1;
    }
    return 0;
}

static int check_arity(const char *function, Py_ssize_t nargs, Py_ssize_t expected) {
    if (nargs != expected) {
        PyErr_Format(PyExc_TypeError, "%s() takes %zd arguments (%zd given)", function, expected, nargs);
        return -1;
    }
    return 0;
}

/* -- network arithmetic (one axis) ------------------------------------------------------------ */

static inline double sigmoid(double x) {
    if (x >= 0.0) {
        return 1.0 / (1.0 + exp(-x));
    }
    double e = exp(x);
    return e / (1.0 + e);
}

/* out = in @ W + b, then the sigmoid unless this is the last layer. */
static void dense(const double *row, const Layer *layer, const double *in, double *out, bool squash) {
    const double *w = row + layer->weight;
    const double *b = row + layer->bias;
    for (Py_ssize_t j = 0; j < layer->n_out; j++) {
        out[j] = 0.0;
    }
    for (Py_ssize_t i = 0; i < layer->n_in; i++) {
        const double x = in[i];
        const double *wi = w + i * layer->n_out;
        for (Py_ssize_t j = 0; j < layer->n_out; j++) {
            out[j] += x * wi[j];
        }
    }
    for (Py_ssize_t j = 0; j < layer->n_out; j++) {
        out[j] += b[j];
        if (squash) {
            out[j] = sigmoid(out[j]);
        }
    }
}

/* Three layers: h1, h2 (sigmoid) and the linear output, from `in`. */
static void mlp_forward(const double *row, const Layer *layers, const double *in, double *h1, double *h2,
                        double *out) {
    dense(row, &layers[0], in, h1, true);
    dense(row, &layers[1], h1, h2, true);
    dense(row, &layers[2], h2, out, false);
}

/* One layer's gradients from its input `in` and dL/d(pre-activation) `delta`. */
static void dense_gradient(double *grad_row, const Layer *layer, const double *in, const double *delta) {
    double *gw = grad_row + layer->weight;
    for (Py_ssize_t i = 0; i < layer->n_in; i++) {
        for (Py_ssize_t j = 0; j < layer->n_out; j++) {
            gw[i * layer->n_out + j] = in[i] * delta[j];
        }
    }
    memcpy(grad_row + layer->bias, delta, (size_t)layer->n_out * sizeof(double));
}

/* dL/d(input) = W delta, times the sigmoid's slope h (1 - h) of that input when `h` is given. */
static void back_through(const double *row, const Layer *layer, const double *delta, const double *h,
                         double *out) {
    const double *w = row + layer->weight;
    for (Py_ssize_t i = 0; i < layer->n_in; i++) {
        const double *wi = w + i * layer->n_out;
        double s = 0.0;
        for (Py_ssize_t j = 0; j < layer->n_out; j++) {
            s += delta[j] * wi[j];
        }
        out[i] = h ? s * h[i] * (1.0 - h[i]) : s;
    }
}

/* Backward through a three-layer MLP; returns dL/d(input 0) when want_input, else 0. */
static double mlp_backward(const double *row, double *grad_row, const Layer *layers, const double *in,
                           const double *h1, const double *h2, const double *d_out, bool want_input) {
    double delta2[MAX_HIDDEN], delta1[MAX_HIDDEN];
    dense_gradient(grad_row, &layers[2], h2, d_out);
    back_through(row, &layers[2], d_out, h2, delta2);
    dense_gradient(grad_row, &layers[1], h1, delta2);
    back_through(row, &layers[1], delta2, h1, delta1);
    dense_gradient(grad_row, &layers[0], in, delta1);
    if (!want_input) {
        return 0.0;
    }
    const double *w = row + layers[0].weight; /* row 0 of the first weight: input 0 (the command) */
    double s = 0.0;
    for (Py_ssize_t j = 0; j < layers[0].n_out; j++) {
        s += delta1[j] * w[j];
    }
    return s;
}

/* -- tuner_forward ---------------------------------------------------------------------------- */

/* tuner_forward(layout, constants, params, tuner_input, trace, gains)
 * trace (axes, 7 + 2 h + 3) receives [x, h1, h2, tanh(out)], gains (axes, 3) K_dom tanh(out). */
static PyObject *tuner_forward(PyObject *self, PyObject *const *args, Py_ssize_t nargs) {
    (void)self;
    Shape s;
    if (check_arity("tuner_forward", nargs, 6) < 0 || read_shape(args[0], &s) < 0) {
        return NULL;
    }
    const Py_ssize_t n = s.axes;
    Buffer b[5];
    memset(b, 0, sizeof b);
    PyObject *result = NULL;
    if (take_buffer(args[1], &b[0], "constants", 'd', n * CONST_SIZE, false) < 0 ||
        take_buffer(args[2], &b[1], "params", 'd', n * s.params, false) < 0 ||
        take_buffer(args[3], &b[2], "tuner_input", 'd', n * TUNER_INPUTS, false) < 0 ||
        take_buffer(args[4], &b[3], "trace", 'd', n * s.trace_width, true) < 0 ||
        take_buffer(args[5], &b[4], "gains", 'd', n * GAINS, true) < 0 || refuse_overlaps(b, 5) < 0) {
        goto done;
    }
    const double *constants = b[0].view.buf, *params = b[1].view.buf, *x = b[2].view.buf;
    double *trace = b[3].view.buf, *gains = b[4].view.buf;
    const Py_ssize_t h = s.tuner_hidden;
    for (Py_ssize_t a = 0; a < n; a++) {
        double *t = trace + a * s.trace_width;
        double *h1 = t + TUNER_INPUTS, *h2 = h1 + h, *squashed = h2 + h;
        double out[GAINS];
        memcpy(t, x + a * TUNER_INPUTS, TUNER_INPUTS * sizeof(double));
        mlp_forward(params + a * s.params, s.tuner, t, h1, h2, out);
        for (int j = 0; j < GAINS; j++) {
            squashed[j] = tanh(out[j]);
            gains[a * GAINS + j] = constants[a * CONST_SIZE + CONST_DYNAMIC_DOMAIN + j] * squashed[j];
        }
    }
    result = Py_NewRef(Py_None);
done:
    release_buffers(b, 5);
    return result;
}

/* -- gradients -------------------------------------------------------------------------------- */

typedef struct {
    const double *trace, *gain_slope, *z, *next_z, *measured, *reference, *previous_estimate_error, *noise;
} TransitionRow;

/* The loss of one axis and its gradient into grad_row (every parameter written, the masked ones
 * zeroed); the statistics estimate, mean, sigma (physical units), value, reward, TD error, loss. */
static void axis_gradient(const Shape *s, const double *c, bool reference_loss, const double *row,
                          const double *mask, const TransitionRow *tr, double *grad_row, double stats[STATS]) {
    const Py_ssize_t h = s->tuner_hidden;
    const double scale = c[CONST_STATE_SCALE];
    double h1[MAX_HIDDEN], h2[MAX_HIDDEN], out[IDENTIFIER_OUTPUTS];
    double next_h1[MAX_HIDDEN], next_h2[MAX_HIDDEN], next_out[IDENTIFIER_OUTPUTS];
    mlp_forward(row, s->identifier, tr->z, h1, h2, out);
    mlp_forward(row, s->identifier, tr->next_z, next_h1, next_h2, next_out);

    const double mean = out[0], spread_tanh = tanh(out[1]), value = out[2];
    const double sigma_domain = c[CONST_SIGMA_DOMAIN_SCALED];
    const double sigma = sigma_domain * (1.0 + spread_tanh);
    const double noise = *tr->noise;
    const double estimate = mean + sigma * noise;
    const double measured = *tr->measured / scale;
    const double est_error = estimate - measured;
    const double track_error = estimate - *tr->reference / scale;
    const double effort = tr->z[0];
    const double est_change = est_error - *tr->previous_estimate_error;
    const double est_error_sq = est_error * est_error;
    /* Squares first, then their weights, in the order learner.py writes them (the same rounding). */
    const double reward = -(c[CONST_R_ESTIMATE] * est_error_sq + c[CONST_R_ESTIMATE_RATE] * (est_change * est_change) +
                            c[CONST_R_EFFORT] * (effort * effort) + c[CONST_R_TRACKING] * (track_error * track_error));
    const double td_error = reward + c[CONST_GAMMA] * next_out[2] - value;
    const double td_error_sq = td_error * td_error;
    const double weight = c[CONST_ETA] + fabs(td_error);
    const double w_estimate = c[CONST_W_ESTIMATE], w_critic = c[CONST_W_CRITIC];
    const double spread_weight = c[CONST_SPREAD_WEIGHT];

    double loss, d_out[IDENTIFIER_OUTPUTS], d_sigma;
    if (reference_loss) {
        const double match = c[CONST_SIGMA_MATCH_WEIGHT];
        const double mean_error = mean - measured;
        const double mismatch = sigma - fabs(mean_error);
        const double matched = match * mismatch;
        loss = w_estimate * (mean_error * mean_error) * weight + matched * matched + spread_weight * sigma +
               w_critic * td_error_sq;
        const double d_mismatch = 2.0 * (match * match) * mismatch;
        const double sign = (mean_error > 0.0) - (mean_error < 0.0);
        d_out[0] = 2.0 * w_estimate * weight * mean_error - d_mismatch * sign;
        d_sigma = d_mismatch + spread_weight;
    } else {
        loss = w_estimate * est_error_sq * weight + spread_weight * sigma + w_critic * td_error_sq;
        const double d_estimate = 2.0 * w_estimate * weight * est_error;
        d_out[0] = d_estimate;
        d_sigma = d_estimate * noise + spread_weight;
    }
    d_out[1] = d_sigma * sigma_domain * (1.0 - spread_tanh * spread_tanh);
    d_out[2] = -2.0 * w_critic * td_error;
    const double d_z_command = mlp_backward(row, grad_row, s->identifier, tr->z, h1, h2, d_out, true);

    /* Through u only: du/dK_d is the error of each term (zero where the command saturates). */
    const double d_command = d_z_command / c[CONST_COMMAND_SCALE];
    const double *t = tr->trace;
    const double *t_h1 = t + TUNER_INPUTS, *t_h2 = t_h1 + h, *squashed = t_h2 + h;
    double d_tuner_out[GAINS];
    for (int j = 0; j < GAINS; j++) {
        d_tuner_out[j] = d_command * tr->gain_slope[j] * c[CONST_DYNAMIC_DOMAIN + j] * (1.0 - squashed[j] * squashed[j]);
    }
    mlp_backward(row, grad_row, s->tuner, t, t_h1, t_h2, d_tuner_out, false);
    for (Py_ssize_t p = 0; p < s->params; p++) {
        grad_row[p] *= mask[p];
    }

    stats[0] = estimate * scale;
    stats[1] = mean * scale;
    stats[2] = sigma * scale;
    stats[3] = value;
    stats[4] = reward;
    stats[5] = td_error;
    stats[6] = loss;
}

/* -- Adam ------------------------------------------------------------------------------------- */

typedef struct {
    double *params, *m, *v, *v_max;
    int64_t *steps, *skipped;
    double beta1, beta2, epsilon;
    bool amsgrad;
} Optimiser;

/* One Adam (or AMSGrad) step of axis a if `ok`, as torch's Adam (bias corrections folded into the
 * step size and epsilon). An axis that is not ok, or whose new weights would not be finite, keeps its
 * weights and moments and is counted in `skipped`. Returns whether it stepped. `scratch` holds three
 * parameter rows (the new weights, m and v, committed only when all are good). */
static bool adam_axis(const Optimiser *o, Py_ssize_t a, Py_ssize_t n_params, double learning_rate,
                      const double *grad_row, bool ok, double *scratch) {
    double *new_p = scratch, *new_m = scratch + n_params, *new_v = scratch + 2 * n_params;
    double *p = o->params + a * n_params, *m = o->m + a * n_params, *v = o->v + a * n_params;
    double *v_max = o->v_max + a * n_params;
    if (ok) {
        const double b1 = o->beta1, b2 = o->beta2;
        const double t = (double)(o->steps[a] + 1);
        const double root_c2 = sqrt(1.0 - pow(b2, t));
        const double step_size = learning_rate * root_c2 / (1.0 - pow(b1, t));
        const double epsilon = o->epsilon * root_c2;
        double total = 0.0;
        for (Py_ssize_t i = 0; i < n_params; i++) {
            const double gi = grad_row[i];
            new_m[i] = m[i] * b1 + gi * (1.0 - b1);
            new_v[i] = v[i] * b2 + gi * gi * (1.0 - b2);
            const double denominator_v = (o->amsgrad && v_max[i] > new_v[i]) ? v_max[i] : new_v[i];
            new_p[i] = p[i] - new_m[i] * step_size / (sqrt(denominator_v) + epsilon);
            total += new_p[i];
        }
        ok = isfinite(total);
    }
    if (!ok) {
        o->skipped[a] += 1;
        return false;
    }
    memcpy(p, new_p, (size_t)n_params * sizeof(double));
    memcpy(m, new_m, (size_t)n_params * sizeof(double));
    memcpy(v, new_v, (size_t)n_params * sizeof(double));
    if (o->amsgrad) {
        for (Py_ssize_t i = 0; i < n_params; i++) {
            if (new_v[i] > v_max[i]) {
                v_max[i] = new_v[i];
            }
        }
    }
    o->steps[a] += 1;
    return true;
}

enum { OPTIMISER_ARGS = 10, OPTIMISER_BUFFERS = 6 };

/* params, adam_m, adam_v, adam_v_max, adam_steps, skipped_updates, beta1, beta2, epsilon, amsgrad */
static int take_optimiser(PyObject *const *args, Buffer *b, const Shape *s, Optimiser *o) {
    const Py_ssize_t n = s->axes, count = n * s->params;
    if (take_buffer(args[0], &b[0], "params", 'd', count, true) < 0 ||
        take_buffer(args[1], &b[1], "adam_m", 'd', count, true) < 0 ||
        take_buffer(args[2], &b[2], "adam_v", 'd', count, true) < 0 ||
        take_buffer(args[3], &b[3], "adam_v_max", 'd', count, true) < 0 ||
        take_buffer(args[4], &b[4], "adam_steps", 'q', n, true) < 0 ||
        take_buffer(args[5], &b[5], "skipped_updates", 'q', n, true) < 0) {
        return -1;
    }
    const double beta1 = PyFloat_AsDouble(args[6]), beta2 = PyFloat_AsDouble(args[7]);
    const double epsilon = PyFloat_AsDouble(args[8]);
    const int amsgrad = PyObject_IsTrue(args[9]);
    if (PyErr_Occurred() || amsgrad < 0) {
        return -1;
    }
    *o = (Optimiser){b[0].view.buf, b[1].view.buf, b[2].view.buf, b[3].view.buf, b[4].view.buf, b[5].view.buf,
                     beta1, beta2, epsilon, amsgrad != 0};
    return 0;
}

/* adam(layout, constants, <optimiser>, grads, ok, scratch)
 * ok (axes,) bool: in, the axes to step; out, the axes that stepped. */
static PyObject *adam(PyObject *self, PyObject *const *args, Py_ssize_t nargs) {
    (void)self;
    Shape s;
    if (check_arity("adam", nargs, 2 + OPTIMISER_ARGS + 3) < 0 || read_shape(args[0], &s) < 0) {
        return NULL;
    }
    const Py_ssize_t n = s.axes;
    Buffer b[OPTIMISER_BUFFERS + 4];
    memset(b, 0, sizeof b);
    Buffer *extra = b + OPTIMISER_BUFFERS;
    PyObject *result = NULL;
    Optimiser o;
    if (take_buffer(args[1], &extra[0], "constants", 'd', n * CONST_SIZE, false) < 0 ||
        take_optimiser(args + 2, b, &s, &o) < 0 ||
        take_buffer(args[2 + OPTIMISER_ARGS], &extra[1], "grads", 'd', n * s.params, false) < 0 ||
        take_buffer(args[3 + OPTIMISER_ARGS], &extra[2], "ok", '?', n, true) < 0 ||
        take_buffer(args[4 + OPTIMISER_ARGS], &extra[3], "scratch", 'd', 3 * s.params, true) < 0 ||
        refuse_overlaps(b, OPTIMISER_BUFFERS + 4) < 0) {
        goto done;
    }
    const double *constants = extra[0].view.buf, *grads = extra[1].view.buf;
    bool *ok = extra[2].view.buf;
    for (Py_ssize_t a = 0; a < n; a++) {
        ok[a] = adam_axis(&o, a, s.params, constants[a * CONST_SIZE + CONST_LEARNING_RATE], grads + a * s.params,
                          ok[a], extra[3].view.buf);
    }
    result = Py_NewRef(Py_None);
done:
    release_buffers(b, OPTIMISER_BUFFERS + 4);
    return result;
}

/* -- gradients ------------------------------------------------------------------------------ */

/* gradients(layout, constants, params, mask, reference_loss, trace, gain_slope, identifier_input,
 *           next_identifier_input, measured, reference, previous_estimate_error, noise, grads, stats)
 * grads (axes, params) and stats (7, axes: estimate, mean, sigma, value, reward, TD error, loss) are
 * written; nothing else is. */
static PyObject *gradients(PyObject *self, PyObject *const *args, Py_ssize_t nargs) {
    (void)self;
    Shape s;
    if (check_arity("gradients", nargs, 15) < 0 || read_shape(args[0], &s) < 0) {
        return NULL;
    }
    const int reference_loss = PyObject_IsTrue(args[4]);
    if (reference_loss < 0) {
        return NULL;
    }
    const Py_ssize_t n = s.axes;
    enum { CONSTANTS, PARAMS, MASK, TRACE, SLOPE, Z, NEXT_Z, MEASURED, REFERENCE, PREVIOUS, NOISE, GRADS, OUT, COUNT };
    Buffer b[COUNT];
    memset(b, 0, sizeof b);
    PyObject *result = NULL;
    if (take_buffer(args[1], &b[CONSTANTS], "constants", 'd', n * CONST_SIZE, false) < 0 ||
        take_buffer(args[2], &b[PARAMS], "params", 'd', n * s.params, false) < 0 ||
        take_buffer(args[3], &b[MASK], "mask", 'd', s.params, false) < 0 ||
        take_buffer(args[5], &b[TRACE], "trace", 'd', n * s.trace_width, false) < 0 ||
        take_buffer(args[6], &b[SLOPE], "gain_slope", 'd', n * GAINS, false) < 0 ||
        take_buffer(args[7], &b[Z], "identifier_input", 'd', n * IDENTIFIER_INPUTS, false) < 0 ||
        take_buffer(args[8], &b[NEXT_Z], "next_identifier_input", 'd', n * IDENTIFIER_INPUTS, false) < 0 ||
        take_buffer(args[9], &b[MEASURED], "measured", 'd', n, false) < 0 ||
        take_buffer(args[10], &b[REFERENCE], "reference", 'd', n, false) < 0 ||
        take_buffer(args[11], &b[PREVIOUS], "previous_estimate_error", 'd', n, false) < 0 ||
        take_buffer(args[12], &b[NOISE], "noise", 'd', n, false) < 0 ||
        take_buffer(args[13], &b[GRADS], "grads", 'd', n * s.params, true) < 0 ||
        take_buffer(args[14], &b[OUT], "stats", 'd', STATS * n, true) < 0 || refuse_overlaps(b, COUNT) < 0) {
        goto done;
    }
#define AT(index, width) ((const double *)b[index].view.buf + a * (width))
    for (Py_ssize_t a = 0; a < n; a++) {
        const TransitionRow row = {
            AT(TRACE, s.trace_width), AT(SLOPE, GAINS), AT(Z, IDENTIFIER_INPUTS), AT(NEXT_Z, IDENTIFIER_INPUTS),
            AT(MEASURED, 1),          AT(REFERENCE, 1), AT(PREVIOUS, 1),          AT(NOISE, 1),
        };
        double axis_stats[STATS];
        axis_gradient(&s, AT(CONSTANTS, CONST_SIZE), reference_loss != 0, AT(PARAMS, s.params), b[MASK].view.buf,
                      &row, (double *)b[GRADS].view.buf + a * s.params, axis_stats);
        double *stats = b[OUT].view.buf;
        for (int k = 0; k < STATS; k++) {
            stats[k * n + a] = axis_stats[k];
        }
    }
#undef AT
    result = Py_NewRef(Py_None);
done:
    release_buffers(b, COUNT);
    return result;
}

/* -- module ----------------------------------------------------------------------------------- */

static PyObject *sizes(PyObject *self, PyObject *unused) {
    (void)self;
    (void)unused;
    return Py_BuildValue("{s:i,s:i,s:i,s:i,s:i}", "layout", LAYOUT_SIZE, "constants", CONST_SIZE, "stats", STATS,
                         "tuner_inputs", TUNER_INPUTS, "max_hidden", MAX_HIDDEN);
}

static PyMethodDef methods[] = {
    {"tuner_forward", (PyCFunction)(void (*)(void))tuner_forward, METH_FASTCALL,
     "tuner_forward(layout, constants, params, tuner_input, trace, gains): the self-tuning net's forward pass."},
    {"gradients", (PyCFunction)(void (*)(void))gradients, METH_FASTCALL,
     "gradients(layout, constants, params, mask, reference_loss, trace, gain_slope, identifier_input, "
     "next_identifier_input, measured, reference, previous_estimate_error, noise, grads, stats)."},
    {"adam", (PyCFunction)(void (*)(void))adam, METH_FASTCALL,
     "adam(layout, constants, params, adam_m, adam_v, adam_v_max, adam_steps, skipped_updates, beta1, beta2, "
     "epsilon, amsgrad, grads, ok, scratch)."},
    {"sizes", sizes, METH_NOARGS, "The sizes of the layout, constants and stats arrays this build expects."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "_kernel", "The A2CPID learner's per-step arithmetic (see learner.py).", -1, methods,
    NULL, NULL, NULL, NULL,
};

PyMODINIT_FUNC PyInit__kernel(void) { return PyModule_Create(&module); }
