/* The inner loops of senone scoring (usdface.speech.acoustic_model), in C.
 *
 * Scoring a frame under a codebook's 128 densities needs exp(d - max d) for
 * each log density d (numpy's exp is scalar on many builds, and was most of
 * the scoring time), then for each senone the dot product of those with its
 * mixture weights (one small matrix product per codebook from numpy, each
 * paying Python's overhead). This file is compiled with -ffast-math so that
 * the loops vectorise, expf through glibc's vector version (libmvec), with an
 * AVX2 clone picked at run time where the CPU has it. Its inputs are finite log densities, so the
 * finite-math assumption holds; nothing else lives in this file. Terms more
 * than 87 nats below the peak are taken at exp(-87), not flushed to zero or
 * made subnormal.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <stdint.h>
#include <string.h>

#if defined(__GNUC__) && !defined(__clang__) && defined(__x86_64__)
#define CLONES __attribute__((target_clones("avx2", "default")))
#else
#define CLONES
#endif

CLONES static void relative_exp(float *restrict values, float *restrict peaks, Py_ssize_t rows, Py_ssize_t width) {
    for (Py_ssize_t r = 0; r < rows; r++) {
        float *row = values + r * width;
        float peak = row[0];
        for (Py_ssize_t i = 1; i < width; i++)
            peak = row[i] > peak ? row[i] : peak;
        for (Py_ssize_t i = 0; i < width; i++) {
            /* below -87 expf leaves the vector path (and float32's normal range); such a term is
             * under 1e-37 of the row's largest, which the mixture cannot tell from zero */
            const float below = row[i] - peak;
            row[i] = expf(below > -87.0f ? below : -87.0f);
        }
        peaks[r] = peak;
    }
}

static PyObject *exp_below_peak(PyObject *self, PyObject *args) {
    PyObject *values_obj, *peaks_obj;
    if (!PyArg_ParseTuple(args, "OO", &values_obj, &peaks_obj))
        return NULL;
    Py_buffer values, peaks;
    const int flags = PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | PyBUF_WRITABLE;
    if (PyObject_GetBuffer(values_obj, &values, flags) < 0)
        return NULL;
    if (PyObject_GetBuffer(peaks_obj, &peaks, flags) < 0) {
        PyBuffer_Release(&values);
        return NULL;
    }
    PyObject *result = NULL;
    if (strcmp(values.format, "f") != 0 || strcmp(peaks.format, "f") != 0 || values.ndim < 1) {
        PyErr_SetString(PyExc_TypeError, "values and peaks must be float32 arrays");
    } else {
        const Py_ssize_t width = values.shape[values.ndim - 1];
        const Py_ssize_t rows = width ? values.len / values.itemsize / width : 0;
        if (peaks.len / peaks.itemsize != rows) {
            PyErr_SetString(PyExc_ValueError, "peaks must hold one value per row of values");
        } else {
            if (width) {
                Py_BEGIN_ALLOW_THREADS relative_exp(values.buf, peaks.buf, rows, width);
                Py_END_ALLOW_THREADS
            }
            result = Py_NewRef(Py_None);
        }
    }
    PyBuffer_Release(&peaks);
    PyBuffer_Release(&values);
    return result;
}

CLONES static void mix_rows(const float *restrict dens, Py_ssize_t frames, Py_ssize_t books, Py_ssize_t width,
                            const int32_t *restrict senone_books, const int32_t *restrict senone_rows,
                            Py_ssize_t senones, const float *restrict weights, float *restrict out, int accumulate) {
    for (Py_ssize_t f = 0; f < frames; f++) {
        const float *frame = dens + f * books * width;
        float *row = out + f * senones;
        for (Py_ssize_t s = 0; s < senones; s++) {
            const float *terms = frame + (Py_ssize_t)senone_books[s] * width;
            const float *w = weights + (Py_ssize_t)senone_rows[s] * width;
            float sum = 0.0f;
            for (Py_ssize_t k = 0; k < width; k++)
                sum += terms[k] * w[k];
            row[s] = accumulate ? row[s] * sum : sum;
        }
    }
}

#if defined(__GNUC__) && !defined(__clang__) && defined(__x86_64__)
#include <immintrin.h>
#define INTERLEAVED 1

/* mix_rows's AVX2 clone, four senones at a time: each dot product takes the very steps the clone's loop
 * takes (one accumulator, a multiply then an add per 8 densities in order, then the same horizontal sum),
 * so the result is the same to the bit, but four independent sums fill the adder's latency where one waits. */
__attribute__((target("avx2"))) static inline float horizontal(__m256 sum) {
    const __m128 s = _mm_add_ps(_mm256_extractf128_ps(sum, 1), _mm256_castps256_ps128(sum));
    const __m128 u = _mm_add_ps(_mm_movehl_ps(s, s), s);
    return _mm_cvtss_f32(_mm_add_ps(_mm_shuffle_ps(u, u, 0x55), u));
}

__attribute__((target("avx2"))) static void mix_rows_interleaved(
    const float *restrict dens, Py_ssize_t frames, Py_ssize_t books, Py_ssize_t width, const int32_t *restrict senone_books,
    const int32_t *restrict senone_rows, Py_ssize_t senones, const float *restrict weights, float *restrict out, int accumulate) {
    for (Py_ssize_t f = 0; f < frames; f++) {
        const float *frame = dens + f * books * width;
        float *row = out + f * senones;
        Py_ssize_t s = 0;
        for (; s + 4 <= senones; s += 4) {
            const float *t0 = frame + (Py_ssize_t)senone_books[s] * width, *w0 = weights + (Py_ssize_t)senone_rows[s] * width;
            const float *t1 = frame + (Py_ssize_t)senone_books[s + 1] * width, *w1 = weights + (Py_ssize_t)senone_rows[s + 1] * width;
            const float *t2 = frame + (Py_ssize_t)senone_books[s + 2] * width, *w2 = weights + (Py_ssize_t)senone_rows[s + 2] * width;
            const float *t3 = frame + (Py_ssize_t)senone_books[s + 3] * width, *w3 = weights + (Py_ssize_t)senone_rows[s + 3] * width;
            __m256 a0 = _mm256_setzero_ps(), a1 = _mm256_setzero_ps(), a2 = _mm256_setzero_ps(), a3 = _mm256_setzero_ps();
            for (Py_ssize_t k = 0; k < width; k += 8) {
                a0 = _mm256_add_ps(a0, _mm256_mul_ps(_mm256_loadu_ps(w0 + k), _mm256_loadu_ps(t0 + k)));
                a1 = _mm256_add_ps(a1, _mm256_mul_ps(_mm256_loadu_ps(w1 + k), _mm256_loadu_ps(t1 + k)));
                a2 = _mm256_add_ps(a2, _mm256_mul_ps(_mm256_loadu_ps(w2 + k), _mm256_loadu_ps(t2 + k)));
                a3 = _mm256_add_ps(a3, _mm256_mul_ps(_mm256_loadu_ps(w3 + k), _mm256_loadu_ps(t3 + k)));
            }
            const float sums[4] = {horizontal(a0), horizontal(a1), horizontal(a2), horizontal(a3)};
            for (int j = 0; j < 4; j++)
                row[s + j] = accumulate ? row[s + j] * sums[j] : sums[j];
        }
        for (; s < senones; s++) {
            const float *t = frame + (Py_ssize_t)senone_books[s] * width, *w = weights + (Py_ssize_t)senone_rows[s] * width;
            __m256 a = _mm256_setzero_ps();
            for (Py_ssize_t k = 0; k < width; k += 8)
                a = _mm256_add_ps(a, _mm256_mul_ps(_mm256_loadu_ps(w + k), _mm256_loadu_ps(t + k)));
            const float sum = horizontal(a);
            row[s] = accumulate ? row[s] * sum : sum;
        }
    }
}
#endif

static int get(PyObject *object, Py_buffer *view, const char *format, int writable, const char *name) {
    int flags = PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | (writable ? PyBUF_WRITABLE : 0);
    if (PyObject_GetBuffer(object, view, flags) < 0)
        return -1;
    const char *have = view->format[0] == '@' || view->format[0] == '=' ? view->format + 1 : view->format;
    if (strcmp(have, format) != 0 && !(format[0] == 'i' && strcmp(have, "l") == 0 && view->itemsize == 4)) {
        PyErr_Format(PyExc_TypeError, "%s must be a %s array", name, format[0] == 'f' ? "float32" : "int32");
        PyBuffer_Release(view);
        return -1;
    }
    return 0;
}

static PyObject *mix(PyObject *self, PyObject *args) {
    PyObject *objects[5];
    int accumulate;
    if (!PyArg_ParseTuple(args, "OOOOOp", &objects[0], &objects[1], &objects[2], &objects[3], &objects[4], &accumulate))
        return NULL;
    static const char *names[5] = {"terms", "senone_books", "senone_rows", "weights", "out"};
    static const char *formats[5] = {"f", "i", "i", "f", "f"};
    Py_buffer views[5];
    int got = 0;
    PyObject *result = NULL;
    for (; got < 5; got++)
        if (get(objects[got], &views[got], formats[got], got == 4, names[got]) < 0)
            goto done;
    const Py_buffer *dens = &views[0], *books = &views[1], *rows = &views[2], *weights = &views[3], *out = &views[4];
    if (dens->ndim != 3 || weights->ndim != 2 || out->ndim != 2 || books->ndim != 1 || rows->ndim != 1) {
        PyErr_SetString(PyExc_ValueError, "terms must be 3-d, weights and out 2-d, the senone arrays 1-d");
        goto done;
    }
    const Py_ssize_t frames = dens->shape[0], n_books = dens->shape[1], width = dens->shape[2];
    const Py_ssize_t senones = books->shape[0], n_rows = weights->shape[0];
    if (rows->shape[0] != senones || weights->shape[1] != width || out->shape[0] != frames || out->shape[1] != senones) {
        PyErr_SetString(PyExc_ValueError, "terms, weights, the senone arrays and out disagree in shape");
        goto done;
    }
    const int32_t *book = books->buf, *row = rows->buf;
    for (Py_ssize_t s = 0; s < senones; s++)
        if (book[s] < 0 || book[s] >= n_books || row[s] < 0 || row[s] >= n_rows) {
            PyErr_SetString(PyExc_IndexError, "a senone's codebook or weight row is out of range");
            goto done;
        }
#ifdef INTERLEAVED
    /* the width is a multiple of 8 (the codebooks' 128 densities) where the clone's loop has no scalar tail */
    const int interleaved = width > 0 && width % 8 == 0 && __builtin_cpu_supports("avx2");
#else
    const int interleaved = 0;
#endif
    Py_BEGIN_ALLOW_THREADS
#ifdef INTERLEAVED
    if (interleaved)
        mix_rows_interleaved(dens->buf, frames, n_books, width, book, row, senones, weights->buf, out->buf, accumulate);
    else
#endif
        mix_rows(dens->buf, frames, n_books, width, book, row, senones, weights->buf, out->buf, accumulate);
    Py_END_ALLOW_THREADS result = Py_NewRef(Py_None);
    (void)interleaved;
done:
    while (got-- > 0)
        PyBuffer_Release(&views[got]);
    return result;
}

static PyMethodDef methods[] = {
    {"exp_below_peak", exp_below_peak, METH_VARARGS,
     "exp_below_peak(values, peaks)\n\n"
     "In place, each row of values (float32, last axis) becomes exp(value - the row's largest value);\n"
     "the largest values are written to peaks (float32, one per row)."},
    {"mix", mix, METH_VARARGS,
     "mix(terms, senone_books, senone_rows, weights, out, accumulate)\n\n"
     "out[f, s] (float32, frames x senones) = the dot product of terms[f, senone_books[s]] (float32, frames x\n"
     "codebooks x densities) with weights[senone_rows[s]] (float32, rows x densities); with accumulate,\n"
     "out is multiplied by it instead. The senone arrays are int32."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_scoring",
                                    "The inner loops of senone scoring, in C.", -1, methods};

PyMODINIT_FUNC PyInit__scoring(void) { return PyModule_Create(&module); }
