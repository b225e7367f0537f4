/* Which kernel program renders a session (--kernel auto|generic|specialised).
 *
 * The generic program holds every feature and is built once per device and
 * precision (rt --warm-cache, ./setup.sh), so a scene never waits for a
 * compiler. A specialised program, the least code for the scene, renders
 * the same bits faster (bench/REPORT.md section 9: 1.12x in the median),
 * after a build of seconds. Between them, the buckets (api/features.h
 * rt_kernel_config_buckets): a few feature classes of small scenes, built
 * with the generic program, each within a few percent of a specialised
 * program of a scene it holds. Auto: a cached specialised program is free,
 * so it is used; else the smallest cached bucket that holds the scene, else
 * the generic program starts, and after its first launches the
 * cost model weighs the render time left times the gain, for this render
 * and as many more as there were before it (renders of the same feature
 * set are counted beside the cache: a scene rendered again and again
 * will be again), against the specialised build's estimated time (its
 * compile cost, cl/cl.h rt_cl_config_weight, times the seconds a unit took
 * in this device's recent builds, rt_cl_build_estimate); if it pays, the specialised
 * program is built on a thread while the generic one renders, and takes
 * over at a launch boundary (images are identical, so the switch is not
 * seen). */
#ifndef RT_API_CHOICE_H
#define RT_API_CHOICE_H

#include <pthread.h>
#include <stdatomic.h>

#include "api/features.h"
#include "api/options.h"
#include "cl/cl.h"

/* Render-time gain of a specialised program over the generic one assumed
 * by the cost model: about the measured median (bench/REPORT.md section 9:
 * 1.19x in CPU seconds at 160x120, 1.12x in render time at 480x360);
 * RT_TEST_GAIN sets it. */
#define RT_SPECIALISED_GAIN 1.17
/* The same for a specialised program over the smallest bucket that holds
 * the scene (rt_kernel_config_buckets): what remains of the gain once
 * the generic program's run-time dispatch is gone. */
#define RT_BUCKET_GAIN 1.03
#define RT_BUCKETS_MAX 8
/* Renders of the same scene to come that an interactive session (the view)
 * counts on */
#define RT_INTERACTIVE_RENDERS 10
/* Build seconds assumed before a specialised build was measured on the device */
#define RT_DEFAULT_BUILD_SECONDS 10.0

/* A build on its own thread, in its own context, into the binary cache:
 * the render loads it from there when done, and a render that ends first
 * (or is interrupted) leaves the thread to finish on its own, never waits. */
typedef struct rt_program_build rt_program_build;

/* The programs a session keeps on its device between renders, keyed by
 * their full build options (the generic and the specialised one, and a
 * few more for changed options), so that a render with an unchanged
 * configuration builds nothing, with or without the binary cache. They
 * belong to the device's context: cleared when it is closed. */
#define RT_PROGRAMS_KEPT 4
typedef struct rt_program_store {
    rt_cl_program p[RT_PROGRAMS_KEPT];
    char options[RT_PROGRAMS_KEPT][4096];
    unsigned long used[RT_PROGRAMS_KEPT]; /* last use, for dropping the least recent */
    unsigned long clock;
    int n;
} rt_program_store;

/* Releases every kept program. */
void rt_program_store_clear(rt_program_store *st);

typedef struct rt_program_choice {
    rt_cl *cl;
    rt_program_store *store;  /* where programs come from and go back to (owned by the session) */
    const char *device;       /* --device: the build thread opens its own context */
    rt_cl_program cur;        /* renders the next launch */
    rt_kernel_config special; /* the scene's specialised configuration */
    int pending;              /* auto: the model decides after a launch (rt_program_consider) */
    int eager;                /* interactive: the scene renders again and again */
    int past;                 /* earlier renders that could have used the specialised program */
    rt_program_build *build; /* the specialised build, while it runs */
    int build_started;        /* this render started that build (a real one, not a cache load) */
    int generic_now;          /* cur is the generic program or a bucket (prebuilt, not the scene's own) */
    rt_kernel_config bucket;  /* the bucket rendering, if one does */
    char name[32];            /* "generic" or "bucket NAME": what renders until a specialised take-over */
    char note[64];            /* why a bucket: the start of the model's reason */
    double gain;              /* the specialised program's assumed gain over it */
    int kept;                 /* cur came from the store: nothing was built or loaded */
    char why[512];            /* for --stats: which program and why */
} rt_program_choice;

/* Takes from the store, else builds (or loads) and keeps there, the
 * program that renders first. generic and special are the device's
 * configurations; unfit: why the generic program cannot render the scene
 * (rt_kernel_generic_unfit), or NULL. Returns 0, or 1 with a message. */
int rt_program_open(rt_program_choice *pc, rt_cl *cl, rt_program_store *store, rt_kernel_mode mode,
                    const rt_kernel_config *generic,
                    const rt_kernel_config *special, const char *unfit, char *err, size_t errlen);

/* Auto mode, after a launch: remaining, the estimated seconds the generic
 * program needs for the rest of the render; decides once whether the
 * specialised program is worth building (and starts building it). */
void rt_program_consider(rt_program_choice *pc, double remaining);

/* At a launch boundary: 1 if the specialised program is ready and now in
 * pc->cur (its kernel's arguments must be set again), else 0.
 * RT_TEST_WAIT_BUILD=1 (a test hook) waits here for a build that runs, so
 * that it takes over mid-render however long it takes. */
int rt_program_take_over(rt_program_choice *pc, int launch);

/* Leaves the program in the store. A specialised build still running: waited for
 * (the model started it for the renders to come, which find it cached),
 * or with wait 0 (an interrupted render) left running on its own; returns
 * 1 then (the process should leave with _exit: the thread is inside the
 * driver), else 0. */
int rt_program_close(rt_program_choice *pc, int wait);

#endif
