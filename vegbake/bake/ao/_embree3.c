/* vegbake.bake.ao._embree3: the AO bake's rays cast by Embree 3 in packets, GIL released.
 *
 * Optional compiled path of vegbake/bake/ao/cast.py (docs/ao.md, "Casting"); the pure Python
 * path (embreex, one call per ray batch plus numpy) is used when this module is absent.
 * It does a whole chunk of points at once: the cosine-weighted directions of the shifted
 * base set, the roulette through leaf layers and the per-point histogram of "layers
 * passed" (row 0: blocked, row k + 1: escaped after k leaves), the same estimator as
 * cast.trace + cast._chunk.  Rays that will not pass their first leaf take Embree's
 * occlusion query in 16-ray packets (rtcOccluded16); the others are traced leaf by leaf
 * with rtcIntersect16.  Later roulette draws come from a counter-based hash of (seed, ray,
 * draw), so the result depends on the inputs and the seed only, never on threads.
 *
 * Built by setup.py against Debian's libembree-dev (Embree 3.13); only the buffer protocol
 * is used (no numpy headers).
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <embree3/rtcore.h>
#include <math.h>
#include <stdint.h>
#include <string.h>
#include <stdlib.h>

static RTCDevice g_device = NULL;
/* occlusion query of the rays that stop at their first leaf: 16 = rtcOccluded16 packets (default),
 * 1 = rtcOccluded1 per ray, 0 = one rtcOccluded1M stream per 16 rays; measured alike (docs/ao.md) */
static int g_method = 16;

typedef struct {
    RTCScene scene;
} Scene;

static void scene_free(PyObject *cap) {
    Scene *s = (Scene *)PyCapsule_GetPointer(cap, "vegbake.ao.scene");
    if (s) {
        if (s->scene) rtcReleaseScene(s->scene);
        free(s);
    }
}

static int get_buf(PyObject *obj, Py_buffer *b, const char *fmt, Py_ssize_t itemsize, Py_ssize_t n,
                   int writable, const char *name) {
    if (PyObject_GetBuffer(obj, b, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | (writable ? PyBUF_WRITABLE : 0)) < 0)
        return -1;
    if (b->itemsize != itemsize || (fmt && b->format && strchr(fmt, b->format[0]) == NULL)) {
        PyErr_Format(PyExc_TypeError, "%s: wrong dtype (format %s)", name, b->format ? b->format : "?");
        PyBuffer_Release(b);
        return -1;
    }
    if (n >= 0 && b->len / itemsize != n) {
        PyErr_Format(PyExc_ValueError, "%s: expected %zd items, got %zd", name, n, b->len / itemsize);
        PyBuffer_Release(b);
        return -1;
    }
    return 0;
}

/* new_scene(vertices float32 (v, 3), faces int32/uint32 (f, 3)) -> capsule */
static PyObject *new_scene(PyObject *self, PyObject *args) {
    PyObject *vo, *fo;
    int quality = 1;
    if (!PyArg_ParseTuple(args, "OO|i", &vo, &fo, &quality)) return NULL;
    Py_buffer vb, fb;
    if (get_buf(vo, &vb, "f", 4, -1, 0, "vertices") < 0) return NULL;
    if (get_buf(fo, &fb, "iIl", 4, -1, 0, "faces") < 0) { PyBuffer_Release(&vb); return NULL; }
    size_t nv = vb.len / 12, nf = fb.len / 12;
    if (!g_device) {
        g_device = rtcNewDevice(NULL);
        if (!g_device) {
            PyBuffer_Release(&vb); PyBuffer_Release(&fb);
            PyErr_SetString(PyExc_RuntimeError, "Embree 3: rtcNewDevice failed");
            return NULL;
        }
    }
    Scene *s = (Scene *)calloc(1, sizeof(Scene));
    Py_BEGIN_ALLOW_THREADS
    s->scene = rtcNewScene(g_device);
    rtcSetSceneBuildQuality(s->scene, quality == 2 ? RTC_BUILD_QUALITY_HIGH :
                            quality == 0 ? RTC_BUILD_QUALITY_LOW : RTC_BUILD_QUALITY_MEDIUM);
    RTCGeometry g = rtcNewGeometry(g_device, RTC_GEOMETRY_TYPE_TRIANGLE);
    float *v = (float *)rtcSetNewGeometryBuffer(g, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3,
                                                3 * sizeof(float), nv);
    unsigned *f = (unsigned *)rtcSetNewGeometryBuffer(g, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3,
                                                      3 * sizeof(unsigned), nf);
    if (v && f) {
        memcpy(v, vb.buf, nv * 12);
        memcpy(f, fb.buf, nf * 12);
    }
    rtcSetGeometryBuildQuality(g, quality == 2 ? RTC_BUILD_QUALITY_HIGH :
                               quality == 0 ? RTC_BUILD_QUALITY_LOW : RTC_BUILD_QUALITY_MEDIUM);
    rtcCommitGeometry(g);
    rtcAttachGeometry(s->scene, g);
    rtcReleaseGeometry(g);
    rtcCommitScene(s->scene);
    Py_END_ALLOW_THREADS
    PyBuffer_Release(&vb);
    PyBuffer_Release(&fb);
    if (rtcGetDeviceError(g_device) != RTC_ERROR_NONE) {
        rtcReleaseScene(s->scene);
        free(s);
        PyErr_SetString(PyExc_RuntimeError, "Embree 3: building the scene failed");
        return NULL;
    }
    return PyCapsule_New(s, "vegbake.ao.scene", scene_free);
}

static inline uint64_t mix64(uint64_t z) {  /* splitmix64's finaliser */
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
    return z ^ (z >> 31);
}

static inline double uniform(uint64_t seed, uint64_t ray, uint64_t draw) {
    uint64_t z = mix64(seed + 0x9E3779B97F4A7C15ULL * (ray + 1)) ^ (0xD6E8FEB86659FD93ULL * (draw + 1));
    return (double)(mix64(z) >> 11) * (1.0 / 9007199254740992.0);
}

#define BLOCKED (-1)
#define P 16

/* One packet of up to 16 rays traced leaf by leaf; layers[] out. */
static void trace_packet(RTCScene scene, struct RTCIntersectContext *ctx, int count, const float *org, const float *dir,
                         const uint64_t *ray_id, int stochastic_first, int stochastic, double tau, float maxd,
                         float bias, int max_layers, unsigned n_bark, uint64_t seed, int *layers, long *queries) {
    struct RTCRayHit16 rh __attribute__((aligned(64)));
    int valid[P] __attribute__((aligned(64)));
    float ox[P], oy[P], oz[P], rem[P];
    unsigned last[P];
    int k[P], pending[P], draws[P];
    for (int i = 0; i < P; i++) {
        valid[i] = 0;
        if (i < count) {
            valid[i] = -1;
            ox[i] = org[3 * i]; oy[i] = org[3 * i + 1]; oz[i] = org[3 * i + 2];
            rem[i] = maxd; last[i] = 0xFFFFFFFFu; k[i] = 0; pending[i] = stochastic_first; draws[i] = 0;
            layers[i] = 0;
        }
    }
    for (int it = 0; it < 2 * max_layers + 2; it++) {
        int live = 0;
        for (int i = 0; i < P; i++) {
            if (!valid[i]) { rh.ray.tnear[i] = 0.f; rh.ray.tfar[i] = -1.f; continue; }
            live++;
            rh.ray.org_x[i] = ox[i]; rh.ray.org_y[i] = oy[i]; rh.ray.org_z[i] = oz[i];
            rh.ray.dir_x[i] = dir[3 * i]; rh.ray.dir_y[i] = dir[3 * i + 1]; rh.ray.dir_z[i] = dir[3 * i + 2];
            rh.ray.tnear[i] = 0.f; rh.ray.tfar[i] = rem[i]; rh.ray.time[i] = 0.f;
            rh.ray.mask[i] = 0xFFFFFFFFu; rh.ray.flags[i] = 0; rh.ray.id[i] = i;
            rh.hit.geomID[i] = RTC_INVALID_GEOMETRY_ID; rh.hit.primID[i] = RTC_INVALID_GEOMETRY_ID;
            rh.hit.instID[0][i] = RTC_INVALID_GEOMETRY_ID;
        }
        if (!live) return;
        rtcIntersect16(valid, scene, ctx, &rh);
        *queries += live;
        for (int i = 0; i < P; i++) {
            if (!valid[i]) continue;
            if (rh.hit.geomID[i] == RTC_INVALID_GEOMETRY_ID) { layers[i] = k[i]; valid[i] = 0; continue; }
            unsigned prim = rh.hit.primID[i];
            if (prim < n_bark) { layers[i] = BLOCKED; valid[i] = 0; continue; }
            int isnew = prim != last[i];
            int survive = 1;
            if (pending[i]) pending[i] = 0;
            else if (stochastic && isnew) survive = uniform(seed, ray_id[i], (uint64_t)draws[i]++) < tau;
            int kk = k[i] + isnew;
            if (!survive || kk > max_layers) { layers[i] = BLOCKED; valid[i] = 0; continue; }
            k[i] = kk;
            float step = rh.ray.tfar[i] + bias;
            ox[i] += dir[3 * i] * step; oy[i] += dir[3 * i + 1] * step; oz[i] += dir[3 * i + 2] * step;
            rem[i] -= step;
            last[i] = prim;
            if (!(rem[i] > 0.f)) { layers[i] = k[i]; valid[i] = 0; }
        }
    }
    for (int i = 0; i < P; i++)
        if (valid[i]) layers[i] = BLOCKED;
}

/* cast(scene, origins f32 (p,3), frames f32 (p,9) [t, bt, n], vshift f32 (p,), u0 f32 (r,), cb f32 (r,),
 *      sb f32 (r,), rshift f64 (p,) or None, rstep, seed, tau, maxd, bias, max_layers, mode, n_bark,
 *      counts int64 (p, rows) out, rows >= max_layers + 2) -> queries
 * mode: 0 stochastic, 1 product, 2 opaque (occlusion only). */
static PyObject *cast(PyObject *self, PyObject *args) {
    PyObject *cap, *oo, *fo, *vso, *u0o, *cbo, *sbo, *rso, *co;
    double rstep, tau, maxd_d, bias_d;
    unsigned long long seed;
    int max_layers, mode, rows;
    unsigned long n_bark_l;
    if (!PyArg_ParseTuple(args, "OOOOOOOOdKdddiikOi", &cap, &oo, &fo, &vso, &u0o, &cbo, &sbo, &rso, &rstep, &seed,
                          &tau, &maxd_d, &bias_d, &max_layers, &mode, &n_bark_l, &co, &rows))
        return NULL;
    Scene *s = (Scene *)PyCapsule_GetPointer(cap, "vegbake.ao.scene");
    if (!s) return NULL;
    if (max_layers < 0 || rows < max_layers + 2) { PyErr_SetString(PyExc_ValueError, "max_layers out of range"); return NULL; }
    Py_buffer ob, fb, vsb, u0b, cbb, sbb, rsb, cb;
    int have_rs = rso != Py_None;
    if (get_buf(oo, &ob, "f", 4, -1, 0, "origins") < 0) return NULL;
    Py_ssize_t p = ob.len / 12;
    if (get_buf(fo, &fb, "f", 4, 9 * p, 0, "frames") < 0) goto e1;
    if (get_buf(vso, &vsb, "f", 4, p, 0, "vshift") < 0) goto e2;
    if (get_buf(u0o, &u0b, "f", 4, -1, 0, "u0") < 0) goto e3;
    Py_ssize_t r = u0b.len / 4;
    if (get_buf(cbo, &cbb, "f", 4, r, 0, "cb") < 0) goto e4;
    if (get_buf(sbo, &sbb, "f", 4, r, 0, "sb") < 0) goto e5;
    if (have_rs && get_buf(rso, &rsb, "d", 8, p, 0, "rshift") < 0) goto e6;
    if (get_buf(co, &cb, "lq", 8, p * rows, 1, "counts") < 0) goto e7;

    long queries = 0;
    const float *origins = (const float *)ob.buf, *frames = (const float *)fb.buf, *vshift = (const float *)vsb.buf;
    const float *u0 = (const float *)u0b.buf, *cbase = (const float *)cbb.buf, *sbase = (const float *)sbb.buf;
    const double *rshift = have_rs ? (const double *)rsb.buf : NULL;
    int64_t *counts = (int64_t *)cb.buf;
    const float maxd = (float)maxd_d, bias = (float)bias_d;
    const unsigned n_bark = (unsigned)n_bark_l;
    const float vmax = 1.0f - 5.9604645e-08f;  /* 1 - 2^-24 */
    Py_BEGIN_ALLOW_THREADS
    struct RTCIntersectContext ctx;
    rtcInitIntersectContext(&ctx);
    struct RTCRay16 occ __attribute__((aligned(64)));
    int valid[P] __attribute__((aligned(64)));
    float torg[3 * P], tdir[3 * P];  /* the trace queue */
    uint64_t tid[P];
    int tpt[P], tlay[P], nt = 0;
    float oorg[3 * P], odir[3 * P];
    int opt[P], no = 0;
    memset(counts, 0, sizeof(int64_t) * p * rows);
    for (Py_ssize_t i = 0; i < p; i++) {
        const float *T = frames + 9 * i, *B = T + 3, *N = T + 6, *O = origins + 3 * i;
        float sh = vshift[i];
        for (Py_ssize_t j = 0; j < r; j++) {
            float v = u0[j] + sh;
            v -= floorf(v);
            if (v > vmax) v = vmax;
            float ct = sqrtf(1.0f - v), st = sqrtf(v);
            float lx = st * cbase[j], ly = st * sbase[j];
            float d0 = lx * T[0] + ly * B[0] + ct * N[0];
            float d1 = lx * T[1] + ly * B[1] + ct * N[1];
            float d2 = lx * T[2] + ly * B[2] + ct * N[2];
            int to_trace;
            if (mode == 2) to_trace = 0;
            else if (mode == 1) to_trace = 1;
            else {
                double first = (double)j * rstep + (rshift ? rshift[i] : 0.0);
                if (!rshift) first = uniform(seed ^ 0x5bd1e995ULL, (uint64_t)(i * r + j), 0xFFFFFFFFULL);
                first -= floor(first);
                to_trace = first < tau;
            }
            if (to_trace) {
                torg[3 * nt] = O[0]; torg[3 * nt + 1] = O[1]; torg[3 * nt + 2] = O[2];
                tdir[3 * nt] = d0; tdir[3 * nt + 1] = d1; tdir[3 * nt + 2] = d2;
                tid[nt] = (uint64_t)(i * r + j); tpt[nt] = (int)i; nt++;
                if (nt == P) {
                    trace_packet(s->scene, &ctx, nt, torg, tdir, tid, mode == 0, mode == 0, tau, maxd, bias,
                                 max_layers, n_bark, seed, tlay, &queries);
                    for (int q = 0; q < nt; q++) counts[(int64_t)tpt[q] * rows + tlay[q] + 1]++;
                    nt = 0;
                }
            } else {
                oorg[3 * no] = O[0]; oorg[3 * no + 1] = O[1]; oorg[3 * no + 2] = O[2];
                odir[3 * no] = d0; odir[3 * no + 1] = d1; odir[3 * no + 2] = d2;
                opt[no] = (int)i; no++;
            }
            if (no == P || (i == p - 1 && j == r - 1 && no > 0)) {
                for (int q = 0; q < P; q++) {
                    if (q < no) {
                        valid[q] = -1;
                        occ.org_x[q] = oorg[3 * q]; occ.org_y[q] = oorg[3 * q + 1]; occ.org_z[q] = oorg[3 * q + 2];
                        occ.dir_x[q] = odir[3 * q]; occ.dir_y[q] = odir[3 * q + 1]; occ.dir_z[q] = odir[3 * q + 2];
                        occ.tnear[q] = 0.f; occ.tfar[q] = maxd; occ.time[q] = 0.f;
                        occ.mask[q] = 0xFFFFFFFFu; occ.flags[q] = 0; occ.id[q] = q;
                    } else {
                        valid[q] = 0;
                    }
                }
                if (g_method == 16) {
                    rtcOccluded16(valid, s->scene, &ctx, &occ);
                    for (int q = 0; q < no; q++)  /* tfar = -inf marks an occluded ray */
                        counts[(int64_t)opt[q] * rows + (occ.tfar[q] < 0.f ? 0 : 1)]++;
                } else {
                    struct RTCRay one[P];
                    for (int q = 0; q < no; q++) {
                        one[q].org_x = oorg[3 * q]; one[q].org_y = oorg[3 * q + 1]; one[q].org_z = oorg[3 * q + 2];
                        one[q].dir_x = odir[3 * q]; one[q].dir_y = odir[3 * q + 1]; one[q].dir_z = odir[3 * q + 2];
                        one[q].tnear = 0.f; one[q].tfar = maxd; one[q].time = 0.f;
                        one[q].mask = 0xFFFFFFFFu; one[q].flags = 0; one[q].id = q;
                        if (g_method == 1) rtcOccluded1(s->scene, &ctx, &one[q]);
                    }
                    if (g_method == 0) rtcOccluded1M(s->scene, &ctx, one, no, sizeof(struct RTCRay));
                    for (int q = 0; q < no; q++)
                        counts[(int64_t)opt[q] * rows + (one[q].tfar < 0.f ? 0 : 1)]++;
                }
                queries += no;
                no = 0;
            }
        }
    }
    if (nt) {
        trace_packet(s->scene, &ctx, nt, torg, tdir, tid, mode == 0, mode == 0, tau, maxd, bias, max_layers, n_bark,
                     seed, tlay, &queries);
        for (int q = 0; q < nt; q++) counts[(int64_t)tpt[q] * rows + tlay[q] + 1]++;
    }
    Py_END_ALLOW_THREADS
    PyBuffer_Release(&cb);
    if (have_rs) PyBuffer_Release(&rsb);
    PyBuffer_Release(&sbb); PyBuffer_Release(&cbb); PyBuffer_Release(&u0b);
    PyBuffer_Release(&vsb); PyBuffer_Release(&fb); PyBuffer_Release(&ob);
    return PyLong_FromLong(queries);
e7: if (have_rs) PyBuffer_Release(&rsb);
e6: PyBuffer_Release(&sbb);
e5: PyBuffer_Release(&cbb);
e4: PyBuffer_Release(&u0b);
e3: PyBuffer_Release(&vsb);
e2: PyBuffer_Release(&fb);
e1: PyBuffer_Release(&ob);
    return NULL;
}

static PyObject *set_method(PyObject *self, PyObject *args) {
    if (!PyArg_ParseTuple(args, "i", &g_method)) return NULL;
    Py_RETURN_NONE;
}

static PyMethodDef methods[] = {
    {"set_method", set_method, METH_VARARGS, "set_method(16 | 1 | 0): occlusion packets, single rays or streams"},
    {"new_scene", new_scene, METH_VARARGS, "new_scene(vertices, faces, quality=1) -> Embree 3 scene capsule"},
    {"cast", cast, METH_VARARGS, "cast(...) -> queries; fills counts (see vegbake/bake/ao/fast.py)"},
    {NULL, NULL, 0, NULL}};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_embree3", "Embree 3 packet casting for the AO bake",
                                    -1, methods};

PyMODINIT_FUNC PyInit__embree3(void) {
    PyObject *m = PyModule_Create(&module);
    if (m) PyModule_AddIntConstant(m, "RTC_VERSION", RTC_VERSION);
    return m;
}
