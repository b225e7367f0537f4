#define _POSIX_C_SOURCE 200809L
#include "api/choice.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

void rt_program_store_clear(rt_program_store *st)
{
    for (int i = 0; i < st->n; i++) rt_cl_program_release(&st->p[i]);
    memset(st, 0, sizeof *st);
}

static int store_find(rt_program_store *st, const rt_kernel_config *c)
{
    char opts[4096];
    if (!st || rt_cl_config_options(c, opts, sizeof opts)) return -1;
    for (int i = 0; i < st->n; i++)
        if (!strcmp(st->options[i], opts)) return i;
    return -1;
}

/* Keeps p (just built or loaded) in the store, dropping the least recently
 * used program when full: never the one rendering now, which was used last. */
static void store_keep(rt_program_store *st, const rt_cl_program *p)
{
    char opts[4096];
    if (!st || rt_cl_config_options(&p->config, opts, sizeof opts)) return;
    int i = st->n;
    if (i == RT_PROGRAMS_KEPT) {
        i = 0;
        for (int j = 1; j < st->n; j++)
            if (st->used[j] < st->used[i]) i = j;
        rt_cl_program_release(&st->p[i]);
    } else {
        st->n++;
    }
    st->p[i] = *p;
    snprintf(st->options[i], sizeof st->options[i], "%s", opts);
    st->used[i] = ++st->clock;
}

/* c's program into *p: the one kept in the store, else built (or loaded
 * from the binary cache) and kept. */
static int build(rt_program_store *st, rt_cl *cl, const rt_kernel_config *c, rt_cl_program *p, int *kept, char *err,
                 size_t errlen)
{
    int i = store_find(st, c);
    *kept = i >= 0;
    if (i >= 0) {
        *p = st->p[i];
        p->build_seconds = 0;
        p->warning[0] = 0;
        st->used[i] = ++st->clock;
        return 0;
    }
    if (rt_cl_build(cl, c, p, err, errlen)) return 1;
    if (p->warning[0]) fprintf(stderr, "rt: warning: %s\n", p->warning);
    store_keep(st, p);
    return 0;
}

static int same_program(const rt_kernel_config *a, const rt_kernel_config *b)
{
    char x[2048], y[2048];
    return !rt_cl_config_defines(a, x, sizeof x) && !rt_cl_config_defines(b, y, sizeof y) && !strcmp(x, y);
}

static const char *bucket_name(const rt_kernel_config *generic, int i)
{
    rt_kernel_config b[RT_BUCKETS_MAX];
    const char *name[RT_BUCKETS_MAX];
    int n = rt_kernel_config_buckets(1, generic->double_precision, b, name, RT_BUCKETS_MAX);
    return i < n ? name[i] : "?";
}

/* The smallest bucket (rt_kernel_config_buckets) that covers special
 * (and, with ready, is kept in the store or in the binary cache: no build)
 * into *out: its index, or -1 if none. */
static int find_bucket(rt_cl *cl, rt_program_store *store, const rt_kernel_config *generic,
                       const rt_kernel_config *special, int ready, rt_kernel_config *out)
{
    rt_kernel_config b[RT_BUCKETS_MAX];
    int n = rt_kernel_config_buckets(cl->is_cpu, generic->double_precision, b, NULL, RT_BUCKETS_MAX);
    for (int i = 0; i < n; i++)
        if (rt_kernel_config_covers(&b[i], special) &&
            (!ready || store_find(store, &b[i]) >= 0 || rt_cl_cached(cl, &b[i]))) {
            *out = b[i];
            return i;
        }
    return -1;
}

int rt_program_open(rt_program_choice *pc, rt_cl *cl, rt_program_store *store, rt_kernel_mode mode,
                    const rt_kernel_config *generic, const rt_kernel_config *special, const char *unfit, char *err,
                    size_t errlen)
{
    memset(pc, 0, sizeof *pc);
    pc->cl = cl;
    pc->store = store;
    pc->special = *special;
    snprintf(pc->name, sizeof pc->name, "generic");
    pc->gain = RT_SPECIALISED_GAIN;
    const rt_kernel_config *c = generic;
    if (mode == RT_KERNEL_SPECIALISED) {
        c = special;
        snprintf(pc->why, sizeof pc->why, "specialised (--kernel specialised)");
    } else if (unfit) {
        c = special;
        snprintf(pc->why, sizeof pc->why, "specialised (%s)", unfit);
    } else if (mode == RT_KERNEL_GENERIC) {
        snprintf(pc->why, sizeof pc->why, "generic (--kernel generic)");
    } else if (mode == RT_KERNEL_BUCKET) {
        int b = find_bucket(cl, NULL, generic, special, 0, &pc->bucket);
        if (b >= 0) {
            c = &pc->bucket;
            snprintf(pc->why, sizeof pc->why, "bucket %s (--kernel bucket)", bucket_name(generic, b));
        } else {
            snprintf(pc->why, sizeof pc->why, "generic (--kernel bucket: no bucket holds the scene)");
        }
    } else if (same_program(generic, special)) {
        snprintf(pc->why, sizeof pc->why, "generic (auto: the scene needs all of it)");
    } else if (store_find(store, special) >= 0) {
        c = special;
        snprintf(pc->why, sizeof pc->why, "specialised (auto: kept from an earlier render)");
    } else if (rt_cl_cached(cl, special)) {
        c = special;
        snprintf(pc->why, sizeof pc->why, "specialised (auto: cached)");
    } else {
        pc->pending = 1;
        pc->past = rt_cl_note_use(cl, special);
        int b = find_bucket(cl, store, generic, special, 1, &pc->bucket);
        if (b >= 0) {
            c = &pc->bucket;
            snprintf(pc->name, sizeof pc->name, "bucket %s", bucket_name(generic, b));
            pc->gain = RT_BUCKET_GAIN;
            snprintf(pc->note, sizeof pc->note, "the smallest prebuilt program that holds the scene; ");
        }
        snprintf(pc->why, sizeof pc->why, "%s (auto: %sthe render ended before the model decided)", pc->name,
                 pc->note);
    }
    pc->generic_now = c != special;
    return build(store, cl, c, &pc->cur, &pc->kept, err, errlen);
}

struct rt_program_build {
    rt_kernel_config config;
    char device[256];
    int has_device;
    atomic_int state; /* 0 building, 1 in the cache, 2 failed */
    atomic_int refs;  /* the thread and the choice: the last one frees it */
    char err[512];
};

static void build_unref(rt_program_build *b)
{
    if (atomic_fetch_sub(&b->refs, 1) == 1) free(b);
}

static void *build_thread(void *arg)
{
    rt_program_build *b = arg;
    rt_cl cl;
    rt_cl_program p;
    int r = rt_cl_open(&cl, b->has_device ? b->device : NULL, b->err, sizeof b->err);
    if (!r) {
        r = rt_cl_build(&cl, &b->config, &p, b->err, sizeof b->err);
        if (!r) rt_cl_program_release(&p);
        rt_cl_close(&cl);
    }
    atomic_store(&b->state, r ? 2 : 1);
    build_unref(b);
    return NULL;
}

/* Starts the specialised build; 0, or -1 with nothing started. */
static int start_build(rt_program_choice *pc)
{
    rt_program_build *b = calloc(1, sizeof *b);
    if (!b) return -1;
    b->config = pc->special;
    if (pc->device) {
        snprintf(b->device, sizeof b->device, "%s", pc->device);
        b->has_device = 1;
    }
    atomic_init(&b->state, 0);
    atomic_init(&b->refs, 2);
    pthread_attr_t at;
    pthread_t t;
    int ok = pthread_attr_init(&at) == 0;
    ok = ok && pthread_attr_setdetachstate(&at, PTHREAD_CREATE_DETACHED) == 0 &&
         pthread_create(&t, &at, build_thread, b) == 0;
    pthread_attr_destroy(&at);
    if (!ok) {
        free(b);
        return -1;
    }
    pc->build = b;
    pc->build_started = 1;
    return 0;
}

/* A number from the environment (a test hook), else def. */
static double env_number(const char *name, double def)
{
    const char *e = getenv(name);
    return e && *e ? atof(e) : def;
}

void rt_program_consider(rt_program_choice *pc, double remaining)
{
    if (!pc->pending) return;
    pc->pending = 0;
    double gain = env_number("RT_TEST_GAIN", pc->gain);
    double rate;
    int nbuilds;
    double measured = rt_cl_build_estimate(pc->cl, &pc->special, &rate, &nbuilds);
    double cost = env_number("RT_TEST_BUILD_SECONDS", measured >= 0 ? measured : RT_DEFAULT_BUILD_SECONDS);
    /* how the build was priced, for --stats */
    char basis[128] = "";
    if (getenv("RT_TEST_BUILD_SECONDS") && *getenv("RT_TEST_BUILD_SECONDS"))
        snprintf(basis, sizeof basis, " (RT_TEST_BUILD_SECONDS)");
    else if (rate > 0)
        snprintf(basis, sizeof basis, " (est.: %.3g units of compile cost at %.3g s, the median of %d builds)",
                 rt_cl_config_weight(&pc->special), rate, nbuilds);
    else if (measured >= 0)
        snprintf(basis, sizeof basis, " (the last specialised build's)");
    else
        snprintf(basis, sizeof basis, " (assumed: none measured)");
    /* this render's rest, and as many whole renders to come as came before
     * (interactive: RT_INTERACTIVE_RENDERS more) */
    int future = pc->past + (pc->eager ? RT_INTERACTIVE_RENDERS : 0);
    double saved = gain > 1 ? remaining * (1 - 1 / gain) * (1 + future) : 0;
    if (saved <= cost) {
        snprintf(pc->why, sizeof pc->why,
                 "%s (auto: %s%.3g s left, %d renders to come, would save %.3g s at %.2fx, less than a %.3g s "
                 "build%s)",
                 pc->name, pc->note, remaining, future, saved, gain, cost, basis);
        return;
    }
    if (!rt_cl_cache_enabled()) {
        snprintf(pc->why, sizeof pc->why, "%s (auto: %sspecialising pays, but there is no cache to build into)",
                 pc->name, pc->note);
        return;
    }
    if (start_build(pc)) {
        snprintf(pc->why, sizeof pc->why, "%s (auto: %sspecialising pays, but no thread to build it)", pc->name,
                 pc->note);
        return;
    }
    snprintf(pc->why, sizeof pc->why,
             "%s, then specialised (auto: %s%.3g s left, %d renders to come, saves %.3g s at %.2fx, more than a "
             "%.3g s build%s)",
             pc->name, pc->note, remaining, future, saved, gain, cost, basis);
}

int rt_program_take_over(rt_program_choice *pc, int launch)
{
    rt_program_build *b = pc->build;
    if (b && env_number("RT_TEST_WAIT_BUILD", 0) > 0) { /* test hook: the take-over mid-render, however slow the build */
        struct timespec nap = {0, 10 * 1000 * 1000};
        while (atomic_load(&b->state) == 0) nanosleep(&nap, NULL);
    }
    if (!b || atomic_load(&b->state) == 0) return 0;
    pc->build = NULL;
    size_t n = strlen(pc->why);
    int failed = atomic_load(&b->state) == 2;
    if (failed) snprintf(pc->why + n, sizeof pc->why - n, "; its build failed: %.200s", b->err);
    build_unref(b);
    if (failed) return 0;
    rt_cl_program next;
    char err[512];
    int kept;
    if (build(pc->store, pc->cl, &pc->special, &next, &kept, err, sizeof err)) { /* a load from the cache */
        snprintf(pc->why + n, sizeof pc->why - n, "; its load failed: %.200s", err);
        return 0;
    }
    if (!pc->store) rt_cl_program_release(&pc->cur); /* else the generic one stays kept */
    pc->cur = next;
    pc->generic_now = 0;
    snprintf(pc->why + n, sizeof pc->why - n, "; specialised from launch %d", launch + 1);
    return 1;
}

int rt_program_close(rt_program_choice *pc, int wait)
{
    int running = 0;
    if (pc->build) {
        size_t n = strlen(pc->why);
        struct timespec t0, t1, nap = {0, 10 * 1000 * 1000};
        clock_gettime(CLOCK_MONOTONIC, &t0);
        while (wait && atomic_load(&pc->build->state) == 0) nanosleep(&nap, NULL);
        clock_gettime(CLOCK_MONOTONIC, &t1);
        running = atomic_load(&pc->build->state) == 0;
        if (running)
            snprintf(pc->why + n, sizeof pc->why - n, "; interrupted, the build goes on");
        else
            snprintf(pc->why + n, sizeof pc->why - n, "; waited %.2f s for its build after the render (cached now)",
                     (double)(t1.tv_sec - t0.tv_sec) + 1e-9 * (double)(t1.tv_nsec - t0.tv_nsec));
        build_unref(pc->build);
        pc->build = NULL;
    }
    if (!pc->store) rt_cl_program_release(&pc->cur);
    memset(&pc->cur, 0, sizeof pc->cur);
    return running;
}
