/* Clocks for timings: wall (monotonic) and CPU seconds of the process. */
#ifndef RT_CLOCK_H
#define RT_CLOCK_H

/* Seconds on the monotonic clock (differences only). */
double rt_now(void);
/* CPU seconds of the whole process (every thread, an OpenCL CPU device's workers too). */
double rt_cpu_now(void);

#endif
