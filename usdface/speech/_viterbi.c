/* The Viterbi search of usdface.speech.viterbi, frame by frame in C.
 *
 * One call searches a whole graph: arcs sorted by target (each state's arcs
 * in are sources[starts[s]:starts[s + 1]]), per-state log probabilities of
 * starting and ending, and acoustic scores fetched from Python a block at a
 * time. fetch(frame, first, last) returns (scores, first_frame, first_state):
 * a C-contiguous float32 array of frames x states holding at least states
 * first..last-1 of that frame. The search asks again whenever a frame needs
 * states or a frame the last block does not hold, so Python decides what is
 * scored (the band of states within the beam).
 *
 * Each frame's scores are kept less their best (the sum of those is added
 * back at the end); the window of states each frame updated is kept in
 * float32 for the walk back. Sums are in double; ties go to the first state
 * or arc, so the path does not depend on how the loops are compiled.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

typedef struct {
    Py_buffer view;
    int held;
    int64_t first_frame, frames, first_state, width;
} Block;

static void release(Block *block) {
    if (block->held) {
        PyBuffer_Release(&block->view);
        block->held = 0;
    }
}

/* Make `block` hold states first..last-1 of `frame`; 0 on success, -1 with a Python error set. */
static int fetch_block(PyObject *fetch, Block *block, int64_t frame, int64_t first, int64_t last) {
    if (block->held && frame >= block->first_frame && frame < block->first_frame + block->frames &&
        first >= block->first_state && last <= block->first_state + block->width)
        return 0;
    release(block);
    PyObject *result = PyObject_CallFunction(fetch, "LLL", (long long)frame, (long long)first, (long long)last);
    if (result == NULL)
        return -1;
    PyObject *array;
    long long first_frame, first_state;
    if (!PyArg_ParseTuple(result, "OLL", &array, &first_frame, &first_state)) {
        Py_DECREF(result);
        return -1;
    }
    int status = PyObject_GetBuffer(array, &block->view, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT);
    Py_DECREF(result);
    if (status < 0)
        return -1;
    block->held = 1;
    if (block->view.ndim != 2 || block->view.itemsize != 4 || strcmp(block->view.format, "f") != 0) {
        PyErr_SetString(PyExc_TypeError, "scores must be a 2-d float32 array");
        return -1;
    }
    block->first_frame = first_frame;
    block->first_state = first_state;
    block->frames = block->view.shape[0];
    block->width = block->view.shape[1];
    if (frame < first_frame || frame >= first_frame + block->frames || first < first_state ||
        last > first_state + block->width) {
        PyErr_SetString(PyExc_ValueError, "fetched scores do not hold the frame and states asked for");
        return -1;
    }
    return 0;
}

static const float *scores_of(const Block *block, int64_t frame, int64_t first) {
    return (const float *)block->view.buf + (frame - block->first_frame) * block->width + (first - block->first_state);
}

/* The span of window[0:n] above -beam, as [*low, *high) from `first`. */
static void alive(const double *window, int64_t n, int64_t first, double beam, int64_t *low, int64_t *high) {
    int64_t a = 0, b = n;
    while (a < n && !(window[a] > -beam))
        a++;
    while (b > a && !(window[b - 1] > -beam))
        b--;
    *low = first + a;
    *high = first + b;
}

/* Whether a buffer's format is `wanted`: 'd' (float64) or 'q' (int64, which numpy may call 'l'). */
static int format_is(const Py_buffer *view, char wanted) {
    const char *format = view->format;
    if (*format == '@' || *format == '=')
        format++;
    if (format[0] == '\0' || format[1] != '\0' || view->itemsize != 8)
        return 0;
    return format[0] == wanted || (wanted == 'q' && format[0] == 'l');
}

static int buffer_of(PyObject *object, Py_buffer *view, char format, Py_ssize_t length, int writable,
                     const char *name) {
    int flags = PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | (writable ? PyBUF_WRITABLE : 0);
    if (PyObject_GetBuffer(object, view, flags) < 0)
        return -1;
    if (view->ndim != 1 || !format_is(view, format) || (length >= 0 && view->shape[0] != length)) {
        PyErr_Format(PyExc_TypeError, "%s: expected a 1-d %s array of length %zd", name,
                     format == 'd' ? "float64" : "int64", length);
        PyBuffer_Release(view);
        return -1;
    }
    return 0;
}

static PyObject *viterbi(PyObject *self, PyObject *args) {
    PyObject *sources_obj, *log_probs_obj, *bounds_obj, *initial_obj, *final_obj, *fetch, *path_obj;
    long long frames_ll, reach_ll;
    double beam;
    int forward;
    if (!PyArg_ParseTuple(args, "OOOOOLdpLOO", &sources_obj, &log_probs_obj, &bounds_obj, &initial_obj, &final_obj,
                          &frames_ll, &beam, &forward, &reach_ll, &fetch, &path_obj))
        return NULL;
    enum { INITIAL, FINAL, BOUNDS, SOURCES, LOG_PROBS, PATH, VIEWS };
    Py_buffer views[VIEWS];
    int got = 0; /* views[0:got] are held */
    PyObject *result = NULL;
    double *delta = NULL, *window = NULL;
    float *history = NULL;
    int64_t *window_first = NULL, *window_at = NULL;
    Block block = {0};
    if (buffer_of(initial_obj, &views[INITIAL], 'd', -1, 0, "initial") < 0)
        goto done;
    got++;
    const int64_t states = views[INITIAL].shape[0], frames = frames_ll, reach = reach_ll;
    if (buffer_of(final_obj, &views[FINAL], 'd', states, 0, "final") < 0)
        goto done;
    got++;
    if (buffer_of(bounds_obj, &views[BOUNDS], 'q', states + 1, 0, "bounds") < 0)
        goto done;
    got++;
    const int64_t *bounds = views[BOUNDS].buf;
    const int64_t arcs = bounds[states];
    if (buffer_of(sources_obj, &views[SOURCES], 'q', arcs, 0, "sources") < 0)
        goto done;
    got++;
    if (buffer_of(log_probs_obj, &views[LOG_PROBS], 'd', arcs, 0, "log_probs") < 0)
        goto done;
    got++;
    if (buffer_of(path_obj, &views[PATH], 'q', frames, 1, "path") < 0)
        goto done;
    got++;
    const int64_t *sources = views[SOURCES].buf;
    const double *log_probs = views[LOG_PROBS].buf, *initial = views[INITIAL].buf, *final = views[FINAL].buf;
    int64_t *path = views[PATH].buf;
    if (frames <= 0 || states <= 0) {
        PyErr_SetString(PyExc_ValueError, "no frames or no states to search");
        goto done;
    }
    delta = malloc(sizeof(double) * states);
    window = malloc(sizeof(double) * states);
    window_first = malloc(sizeof(int64_t) * frames);
    window_at = malloc(sizeof(int64_t) * (frames + 1));
    size_t capacity = (size_t)states * 64, used = 0;
    history = malloc(sizeof(float) * capacity);
    if (!delta || !window || !window_first || !window_at || !history) {
        PyErr_NoMemory();
        goto done;
    }
    for (int64_t s = 0; s < states; s++)
        delta[s] = -INFINITY;
    int64_t first = states, last = 0;
    for (int64_t s = 0; s < states; s++)
        if (isfinite(initial[s])) {
            if (s < first)
                first = s;
            last = s + 1;
        }
    if (first >= last) {
        PyErr_SetString(PyExc_ValueError, "search graph has no start");
        goto done;
    }
    if (fetch_block(fetch, &block, 0, first, last) < 0)
        goto done;
    const float *row = scores_of(&block, 0, first);
    double best = -INFINITY, offset;
    for (int64_t s = first; s < last; s++) {
        delta[s] = initial[s] + (double)row[s - first];
        if (delta[s] > best)
            best = delta[s];
    }
    offset = best;
    for (int64_t s = first; s < last; s++)
        delta[s] -= best;
    int64_t low, high;
    for (int64_t t = 0;; t++) {
        /* keep frame t's window (delta[first:last]) for the walk back */
        int64_t width = last - first;
        if (used + (size_t)width > capacity) {
            while (used + (size_t)width > capacity)
                capacity *= 2;
            float *grown = realloc(history, sizeof(float) * capacity);
            if (!grown) {
                PyErr_NoMemory();
                goto done;
            }
            history = grown;
        }
        window_first[t] = first;
        window_at[t] = (int64_t)used;
        for (int64_t s = first; s < last; s++)
            history[used++] = (float)delta[s];
        window_at[t + 1] = (int64_t)used;
        if (forward)
            alive(delta + first, width, first, beam, &low, &high);
        else
            low = 0, high = states;
        if (t + 1 == frames)
            break;
        int64_t next_first = low, next_last = high + reach < states ? high + reach : states;
        if (fetch_block(fetch, &block, t + 1, next_first, next_last) < 0)
            goto done;
        row = scores_of(&block, t + 1, next_first);
        best = -INFINITY;
        for (int64_t s = next_first; s < next_last; s++) {
            double top = -INFINITY;
            for (int64_t a = bounds[s]; a < bounds[s + 1]; a++) {
                double value = delta[sources[a]] + log_probs[a];
                if (value > top)
                    top = value;
            }
            top += (double)row[s - next_first];
            window[s - next_first] = top;
            if (top > best)
                best = top;
        }
        if (!isfinite(best)) {
            result = PyFloat_FromDouble(-INFINITY);
            goto done;
        }
        offset += best;
        for (int64_t s = first; s < last; s++)
            delta[s] = -INFINITY;
        first = next_first, last = next_last;
        for (int64_t s = first; s < last; s++)
            delta[s] = window[s - first] - best;
    }
    int64_t state = 0;
    best = -INFINITY;
    for (int64_t s = 0; s < states; s++) {
        double value = delta[s] + final[s];
        if (value > best) {
            best = value;
            state = s;
        }
    }
    if (!isfinite(best)) {
        result = PyFloat_FromDouble(-INFINITY);
        goto done;
    }
    path[frames - 1] = state;
    for (int64_t t = frames - 1; t > 0; t--) {
        const float *kept = history + window_at[t - 1];
        const int64_t kept_first = window_first[t - 1], kept_width = window_at[t] - window_at[t - 1];
        double top = -INFINITY;
        int64_t chosen = sources[bounds[state]];
        for (int64_t a = bounds[state]; a < bounds[state + 1]; a++) {
            int64_t source = sources[a] - kept_first;
            double value = (source >= 0 && source < kept_width ? (double)kept[source] : -INFINITY) + log_probs[a];
            if (value > top) {
                top = value;
                chosen = sources[a];
            }
        }
        state = chosen;
        path[t - 1] = state;
    }
    result = PyFloat_FromDouble(best + offset);
done:
    release(&block);
    free(delta);
    free(window);
    free(history);
    free(window_first);
    free(window_at);
    while (got-- > 0)
        PyBuffer_Release(&views[got]);
    return result;
}

static PyMethodDef methods[] = {
    {"viterbi", viterbi, METH_VARARGS,
     "viterbi(sources, log_probs, bounds, initial, final, frames, beam, forward, reach, fetch, path) -> total\n\n"
     "The best path through the graph, written into path (int64, one state per frame); returns its log\n"
     "score, or -inf when no path fits the frames."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_viterbi", "The Viterbi search's frame loop, in C.", -1,
                                    methods};

PyMODINIT_FUNC PyInit__viterbi(void) { return PyModule_Create(&module); }
