/* vegbake.bake.ao._embree3: the AO bake's rays cast by Embree 3 in packets, GIL released.
 *
 * Optional compiled path of vegbake/bake/ao/cast.py (docs/ao.md, "Casting"); the pure Python
 * path (embreex, one call per ray batch plus numpy) is used when this module is absent.
 * It does a whole chunk of points at once: the cosine-weighted directions of the shifted
 * base set, the roulette through leaf layers and the per-point histogram of "layers
 * passed" (row 0: blocked, row k + 1: escaped after k leaves), the same estimator as
 * cast.trace + cast._chunk.  Every ray is one occlusion query in a 16-ray packet
 * (rtcOccluded16); the leaf layers are passed inside it by the geometry's occlusion filter
 * (occ_filter), which draws the roulette at each leaf and lets the traversal go on through
 * the leaves a ray passes, instead of restarting an intersection query at each leaf
 * (measured: 13-15 % less CPU time with the roulette, 1.6x less with the product, same
 * values).  Later roulette draws come from a counter-based hash of (seed, ray, draw), so
 * the result depends on the inputs and the seed only, never on threads.
 *
 * On request (want, stride, hits) every stride-th ray of the marked points records the leaf it
 * meets first, for the inter-leaf bounce (vegbake/bake/bounce.py), with the same AO counts
 * (see hit_flush).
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

static void occ_filter(const struct RTCFilterFunctionNArguments *a);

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
    rtcSetGeometryOccludedFilterFunction(g, occ_filter);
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

#define P 16

/* The leaf layers inside one occlusion query: Embree calls occ_filter for every triangle a
 * packet's ray meets within [0, tfar], in traversal order; a bark hit, or a leaf whose
 * roulette draw stops the ray, stands (the ray is occluded, traversal ends); a leaf the ray
 * passes is rejected (traversal goes on) and counted.  Each leaf a ray crosses is met once
 * (no spatial splits at the default build quality), and the draws are independent, so the
 * order of the hits does not matter to the estimate.  Ctx's first member is Embree's
 * context, so the filter finds the packet's state from args->context. */
typedef struct {
    struct RTCIntersectContext ctx;
    unsigned n_bark;
    int mode, max_layers;
    double tau;
    uint64_t seed;
    double first[P];
    uint64_t ray[P];
    int k[P], draws[P], pending[P];
} Ctx;

static void occ_filter(const struct RTCFilterFunctionNArguments *a) {
    Ctx *c = (Ctx *)a->context;
    const unsigned N = a->N;
    for (unsigned i = 0; i < N; i++) {
        if (a->valid[i] != -1) continue;
        unsigned id = ((unsigned *)a->ray)[10 * N + i];  /* RTCRayN_id */
        unsigned prim = ((unsigned *)a->hit)[5 * N + i];  /* RTCHitN_primID */
        if (id >= P || prim < c->n_bark || c->mode == 2) continue;  /* bark: the hit stands */
        if (c->mode == 0) {
            double u = c->pending[id] ? c->first[id] : uniform(c->seed, c->ray[id], (uint64_t)c->draws[id]++);
            c->pending[id] = 0;
            if (u >= c->tau) continue;  /* the roulette stops the ray at this leaf */
        }
        if (++c->k[id] > c->max_layers) continue;  /* more layers than allowed: blocked */
        a->valid[i] = 0;  /* the ray goes on through this leaf */
    }
}

/* One packet of occlusion queries through the leaf filter, with each lane's point. */
typedef struct {
    struct RTCRay16 ray __attribute__((aligned(64)));
    int valid[P] __attribute__((aligned(64)));
    Ctx fc;
    int opt[P], n;
} OccPacket;

/* One packet of first-hit queries (the rays whose first hit is recorded), with what each lane needs
 * to finish its AO ray: its point, its slot of the hits record, its ray index and first draw. */
typedef struct {
    struct RTCRayHit16 rh __attribute__((aligned(64)));
    int valid[P] __attribute__((aligned(64)));
    int opt[P], n;
    int64_t slot[P];
    uint64_t ray[P];
    double first[P];
} HitPacket;

static void occ_init(OccPacket *b, const Ctx *proto) {
    b->fc = *proto;
    rtcInitIntersectContext(&b->fc.ctx);
    b->n = 0;
}

/* Queue an occlusion ray (the AO estimator's query) of point i, ray index ray, first draw first. */
static inline int occ_push(OccPacket *b, const float *o, float dx, float dy, float dz, float maxd, int i,
                           uint64_t ray, double first, int mode) {
    int q = b->n++;
    b->ray.org_x[q] = o[0]; b->ray.org_y[q] = o[1]; b->ray.org_z[q] = o[2];
    b->ray.dir_x[q] = dx; b->ray.dir_y[q] = dy; b->ray.dir_z[q] = dz;
    b->ray.tnear[q] = 0.f; b->ray.tfar[q] = maxd; b->ray.time[q] = 0.f;
    b->ray.mask[q] = 0xFFFFFFFFu; b->ray.flags[q] = 0; b->ray.id[q] = (unsigned)q;
    b->valid[q] = -1;
    b->opt[q] = i;
    b->fc.ray[q] = ray;
    b->fc.k[q] = 0; b->fc.draws[q] = 0; b->fc.pending[q] = mode == 0;
    b->fc.first[q] = first;
    return b->n == P;
}

static void occ_flush(OccPacket *b, RTCScene scene, int64_t *counts, int rows, long *queries) {
    if (!b->n) return;
    for (int z = b->n; z < P; z++) b->valid[z] = 0;
    rtcOccluded16(b->valid, scene, &b->fc.ctx, &b->ray);
    *queries += b->n;
    for (int z = 0; z < b->n; z++)  /* tfar = -inf marks an occluded ray */
        counts[(int64_t)b->opt[z] * rows + (b->ray.tfar[z] < 0.f ? 0 : b->fc.k[z] + 1)]++;
    b->n = 0;
}

/* The recorded rays: a first-hit query each gives the hit (leaf index into hits, -1 for bark or none)
 * and, with it, the AO ray's outcome wherever the first hit decides it: no hit, escaped through no
 * leaf; bark first, blocked (bark anywhere blocks); a leaf first that the ray does not pass (its
 * first draw >= tau, or opaque leaves), blocked.  The rest (a leaf first that the ray passes: with
 * the product model, which records every stride-th ray) is cast again as the estimator's own
 * occlusion query (into cont), so every ray's outcome, draws included, is the one the unrecorded
 * path gives: the same AO bits.  With the roulette only the rays whose first draw stops them at
 * their first leaf are recorded (the others are marked -2 and cast as usual): for those the
 * first-hit query is the whole AO query, about 1.2x an occlusion query's cost. */
static void hit_flush(HitPacket *h, OccPacket *cont, RTCScene scene, int64_t *counts, int rows,
                      int32_t *hits, unsigned n_bark, int mode, double tau, float maxd, long *queries) {
    if (!h->n) return;
    for (int z = h->n; z < P; z++) h->valid[z] = 0;
    struct RTCIntersectContext ctx;
    rtcInitIntersectContext(&ctx);
    rtcIntersect16(h->valid, scene, &ctx, &h->rh);
    *queries += h->n;
    for (int z = 0; z < h->n; z++) {
        int none = h->rh.hit.geomID[z] == RTC_INVALID_GEOMETRY_ID;
        unsigned prim = h->rh.hit.primID[z];
        int leaf = !none && prim >= n_bark;
        hits[h->slot[z]] = leaf ? (int32_t)(prim - n_bark) : -1;
        int64_t row = (int64_t)h->opt[z] * rows;
        if (none) { counts[row + 1]++; continue; }
        if (!leaf || mode == 2 || (mode == 0 && h->first[z] >= tau)) { counts[row]++; continue; }
        const float o[3] = {h->rh.ray.org_x[z], h->rh.ray.org_y[z], h->rh.ray.org_z[z]};
        if (occ_push(cont, o, h->rh.ray.dir_x[z], h->rh.ray.dir_y[z], h->rh.ray.dir_z[z], maxd, h->opt[z],
                     h->ray[z], h->first[z], mode))
            occ_flush(cont, scene, counts, rows, queries);
    }
    h->n = 0;
}

/* cast(scene, origins f32 (p,3), frames f32 (p,9) [t, bt, n], vshift f32 (p,), u0 f32 (r,), cb f32 (r,),
 *      sb f32 (r,), rshift f64 (p,) or None, rstep, seed, tau, maxd, bias, max_layers, mode, n_bark,
 *      counts int64 (p, rows) out, rows >= max_layers + 2[, want u8 (p,) or None, stride, hits int32 out])
 *      -> queries
 * mode: 0 stochastic, 1 product, 2 opaque (occlusion only).  With want: the rays j = 0, stride, 2 stride...
 * of every point with want[i] != 0 record their first hit into hits (row per wanted point, in point
 * order, ceil(r / stride) each; the leaf's index counted from n_bark, -1 for bark or none, -2 for a
 * stochastic ray whose first draw passes its first leaf, not recorded); the counts are the same as
 * without. */
static PyObject *cast(PyObject *self, PyObject *args) {
    PyObject *cap, *oo, *fo, *vso, *u0o, *cbo, *sbo, *rso, *co, *wo = Py_None, *ho = Py_None;
    double rstep, tau, maxd_d, bias_d;
    unsigned long long seed;
    int max_layers, mode, rows, stride = 0;
    unsigned long n_bark_l;
    if (!PyArg_ParseTuple(args, "OOOOOOOOdKdddiikOi|OiO", &cap, &oo, &fo, &vso, &u0o, &cbo, &sbo, &rso, &rstep,
                          &seed, &tau, &maxd_d, &bias_d, &max_layers, &mode, &n_bark_l, &co, &rows, &wo, &stride,
                          &ho))
        return NULL;
    Scene *s = (Scene *)PyCapsule_GetPointer(cap, "vegbake.ao.scene");
    if (!s) return NULL;
    if (max_layers < 0 || rows < max_layers + 2) { PyErr_SetString(PyExc_ValueError, "max_layers out of range"); return NULL; }
    int have_w = wo != Py_None;
    if (have_w && (stride < 1 || ho == Py_None)) { PyErr_SetString(PyExc_ValueError, "want needs stride >= 1 and hits"); return NULL; }
    Py_buffer ob, fb, vsb, u0b, cbb, sbb, rsb, cb, wb, hb;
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
    Py_ssize_t per = have_w ? (r + stride - 1) / stride : 0, n_want = 0;
    if (have_w) {
        if (get_buf(wo, &wb, "B?", 1, p, 0, "want") < 0) goto e8;
        for (Py_ssize_t i = 0; i < p; i++) n_want += ((const unsigned char *)wb.buf)[i] != 0;
        if (get_buf(ho, &hb, "iI", 4, n_want * per, 1, "hits") < 0) { PyBuffer_Release(&wb); goto e8; }
    }

    long queries = 0;
    const float *origins = (const float *)ob.buf, *frames = (const float *)fb.buf, *vshift = (const float *)vsb.buf;
    const float *u0 = (const float *)u0b.buf, *cbase = (const float *)cbb.buf, *sbase = (const float *)sbb.buf;
    const double *rshift = have_rs ? (const double *)rsb.buf : NULL;
    const unsigned char *want = have_w ? (const unsigned char *)wb.buf : NULL;
    int32_t *hits = have_w ? (int32_t *)hb.buf : NULL;
    int64_t *counts = (int64_t *)cb.buf;
    const float maxd = (float)maxd_d;
    (void)bias_d;  /* no restarts past a leaf here: the bias only offsets the origins (in numpy) */
    const unsigned n_bark = (unsigned)n_bark_l;
    const float vmax = 1.0f - 5.9604645e-08f;  /* 1 - 2^-24 */
    Py_BEGIN_ALLOW_THREADS
    OccPacket occ_b __attribute__((aligned(64))), cont_b __attribute__((aligned(64)));
    HitPacket hit_b __attribute__((aligned(64)));
    OccPacket *occ = &occ_b, *cont = &cont_b;
    HitPacket *hp = &hit_b;
    {
        memset(counts, 0, sizeof(int64_t) * p * rows);
        Ctx proto;
        memset(&proto, 0, sizeof proto);
        proto.n_bark = n_bark; proto.mode = mode; proto.max_layers = max_layers; proto.tau = tau; proto.seed = seed;
        occ_init(occ, &proto);
        occ_init(cont, &proto);
        hp->n = 0;
        Py_ssize_t w = 0;
        for (Py_ssize_t i = 0; i < p; i++) {
            const float *T = frames + 9 * i, *B = T + 3, *N = T + 6, *O = origins + 3 * i;
            float sh = vshift[i];
            int rec = want && want[i];
            for (Py_ssize_t j = 0; j < r; j++) {
                float v = u0[j] + sh;
                v -= floorf(v);
                if (v > vmax) v = vmax;
                float ct = sqrtf(1.0f - v), st = sqrtf(v);
                float lx = st * cbase[j], ly = st * sbase[j];
                float dx = lx * T[0] + ly * B[0] + ct * N[0];
                float dy = lx * T[1] + ly * B[1] + ct * N[1];
                float dz = lx * T[2] + ly * B[2] + ct * N[2];
                uint64_t ray = (uint64_t)(i * r + j);
                double first = 0.0;
                if (mode == 0) {
                    first = rshift ? (double)j * rstep + rshift[i]
                                   : uniform(seed ^ 0x5bd1e995ULL, ray, 0xFFFFFFFFULL);
                    first -= floor(first);
                }
                if (rec && j % stride == 0 && mode == 0 && first < tau) {
                    /* the roulette lets this ray through its first leaf: not recorded (-2), cast as usual */
                    hits[(int64_t)w * per + j / stride] = -2;
                    if (occ_push(occ, O, dx, dy, dz, maxd, (int)i, ray, first, mode))
                        occ_flush(occ, s->scene, counts, rows, &queries);
                } else if (rec && j % stride == 0) {
                    int q = hp->n++;
                    hp->rh.ray.org_x[q] = O[0]; hp->rh.ray.org_y[q] = O[1]; hp->rh.ray.org_z[q] = O[2];
                    hp->rh.ray.dir_x[q] = dx; hp->rh.ray.dir_y[q] = dy; hp->rh.ray.dir_z[q] = dz;
                    hp->rh.ray.tnear[q] = 0.f; hp->rh.ray.tfar[q] = maxd; hp->rh.ray.time[q] = 0.f;
                    hp->rh.ray.mask[q] = 0xFFFFFFFFu; hp->rh.ray.flags[q] = 0; hp->rh.ray.id[q] = (unsigned)q;
                    hp->rh.hit.geomID[q] = RTC_INVALID_GEOMETRY_ID; hp->rh.hit.primID[q] = RTC_INVALID_GEOMETRY_ID;
                    hp->valid[q] = -1;
                    hp->opt[q] = (int)i; hp->slot[q] = (int64_t)w * per + j / stride;
                    hp->ray[q] = ray; hp->first[q] = first;
                    if (hp->n == P) hit_flush(hp, cont, s->scene, counts, rows, hits, n_bark, mode, tau, maxd, &queries);
                } else if (occ_push(occ, O, dx, dy, dz, maxd, (int)i, ray, first, mode)) {
                    occ_flush(occ, s->scene, counts, rows, &queries);
                }
            }
            w += rec;
        }
        hit_flush(hp, cont, s->scene, counts, rows, hits, n_bark, mode, tau, maxd, &queries);
        occ_flush(occ, s->scene, counts, rows, &queries);
        occ_flush(cont, s->scene, counts, rows, &queries);
    }
    Py_END_ALLOW_THREADS
    if (have_w) { PyBuffer_Release(&hb); PyBuffer_Release(&wb); }
    PyBuffer_Release(&cb);
    if (have_rs) PyBuffer_Release(&rsb);
    PyBuffer_Release(&sbb); PyBuffer_Release(&cbb); PyBuffer_Release(&u0b);
    PyBuffer_Release(&vsb); PyBuffer_Release(&fb); PyBuffer_Release(&ob);
    return PyLong_FromLong(queries);
e8: PyBuffer_Release(&cb);
e7: if (have_rs) PyBuffer_Release(&rsb);
e6: PyBuffer_Release(&sbb);
e5: PyBuffer_Release(&cbb);
e4: PyBuffer_Release(&u0b);
e3: PyBuffer_Release(&vsb);
e2: PyBuffer_Release(&fb);
e1: PyBuffer_Release(&ob);
    return NULL;
}

/* first_hit(scene, origins f32 (r, 3), dirs f32 (r, 3), tfar, prim int32 (r,) out): the primitive each
 * ray meets first within [0, tfar] (-1: none), by rtcIntersect16 packets, GIL released.  The inter-leaf
 * bounce bake (vegbake/bake/bounce.py) needs the leaf a ray sees; the occlusion filter does not apply
 * to intersection queries. */
static PyObject *first_hit(PyObject *self, PyObject *args) {
    PyObject *cap, *oo, *dd, *po;
    double tfar_d;
    if (!PyArg_ParseTuple(args, "OOOdO", &cap, &oo, &dd, &tfar_d, &po)) return NULL;
    Scene *s = (Scene *)PyCapsule_GetPointer(cap, "vegbake.ao.scene");
    if (!s) return NULL;
    Py_buffer ob, db, pb;
    if (get_buf(oo, &ob, "f", 4, -1, 0, "origins") < 0) return NULL;
    Py_ssize_t r = ob.len / 12;
    if (get_buf(dd, &db, "f", 4, 3 * r, 0, "dirs") < 0) { PyBuffer_Release(&ob); return NULL; }
    if (get_buf(po, &pb, "iI", 4, r, 1, "prim") < 0) { PyBuffer_Release(&db); PyBuffer_Release(&ob); return NULL; }
    const float *O = (const float *)ob.buf, *D = (const float *)db.buf;
    int *prim = (int *)pb.buf;
    const float tfar = (float)tfar_d;
    Py_BEGIN_ALLOW_THREADS
    struct RTCRayHit16 rh __attribute__((aligned(64)));
    int valid[P] __attribute__((aligned(64)));
    struct RTCIntersectContext ctx;
    rtcInitIntersectContext(&ctx);
    for (Py_ssize_t a = 0; a < r; a += P) {
        int n = (int)(r - a < P ? r - a : P);
        for (int q = 0; q < P; q++) {
            valid[q] = q < n ? -1 : 0;
            if (q >= n) continue;
            const float *o = O + 3 * (a + q), *d = D + 3 * (a + q);
            rh.ray.org_x[q] = o[0]; rh.ray.org_y[q] = o[1]; rh.ray.org_z[q] = o[2];
            rh.ray.dir_x[q] = d[0]; rh.ray.dir_y[q] = d[1]; rh.ray.dir_z[q] = d[2];
            rh.ray.tnear[q] = 0.f; rh.ray.tfar[q] = tfar; rh.ray.time[q] = 0.f;
            rh.ray.mask[q] = 0xFFFFFFFFu; rh.ray.flags[q] = 0; rh.ray.id[q] = (unsigned)q;
            rh.hit.geomID[q] = RTC_INVALID_GEOMETRY_ID; rh.hit.primID[q] = RTC_INVALID_GEOMETRY_ID;
        }
        rtcIntersect16(valid, s->scene, &ctx, &rh);
        for (int q = 0; q < n; q++)
            prim[a + q] = rh.hit.geomID[q] == RTC_INVALID_GEOMETRY_ID ? -1 : (int)rh.hit.primID[q];
    }
    Py_END_ALLOW_THREADS
    PyBuffer_Release(&pb); PyBuffer_Release(&db); PyBuffer_Release(&ob);
    Py_RETURN_NONE;
}

static PyMethodDef methods[] = {
    {"new_scene", new_scene, METH_VARARGS, "new_scene(vertices, faces, quality=1) -> Embree 3 scene capsule"},
    {"cast", cast, METH_VARARGS, "cast(...) -> queries; fills counts (see vegbake/bake/ao/fast.py)"},
    {"first_hit", first_hit, METH_VARARGS, "first_hit(scene, origins, dirs, tfar, prim) -> None; fills prim"},
    {NULL, NULL, 0, NULL}};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_embree3", "Embree 3 packet casting for the AO bake",
                                    -1, methods};

PyMODINIT_FUNC PyInit__embree3(void) {
    PyObject *m = PyModule_Create(&module);
    if (m) PyModule_AddIntConstant(m, "RTC_VERSION", RTC_VERSION);
    if (m) PyModule_AddIntConstant(m, "CAST_HITS", 1);  /* cast() records first hits (want, stride, hits) */
    return m;
}
