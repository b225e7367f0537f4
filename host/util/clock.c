#define _POSIX_C_SOURCE 200809L
#include "util/clock.h"

#include <time.h>

static double seconds(clockid_t id)
{
    struct timespec ts;
    clock_gettime(id, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

double rt_now(void) { return seconds(CLOCK_MONOTONIC); }
double rt_cpu_now(void) { return seconds(CLOCK_PROCESS_CPUTIME_ID); }
