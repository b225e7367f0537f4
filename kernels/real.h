/* Arithmetic precision of the kernels: `real` is float unless the program
 * is built with -DRT_DOUBLE (--precision double). Scene buffers stay float;
 * values are widened on load. */
#ifndef RT_REAL_H
#define RT_REAL_H

#ifdef RT_DOUBLE
#pragma OPENCL EXTENSION cl_khr_fp64 : enable
typedef double real;
typedef double2 real2;
typedef double3 real3;
typedef double4 real4;
#define R(x) ((real)(x))
#define RT_REAL_MAX DBL_MAX
#define RT_INF ((real)INFINITY)
#else
typedef float real;
typedef float2 real2;
typedef float3 real3;
typedef float4 real4;
#define R(x) ((real)(x))
#define RT_REAL_MAX FLT_MAX
#define RT_INF ((real)INFINITY)
#endif

#define RT_PI R(3.14159265358979323846)

#ifdef RT_FORCE_INLINE
#define RT_INLINE inline __attribute__((always_inline))
#else
#define RT_INLINE inline
#endif

/* The intersection path of one ray (traversal step, primitive dispatch, the
 * common shapes): always inlined. The compiler inlines a static function
 * used once whatever its size, but in the generic program most of these
 * have several callers (each hierarchy kind, packets, CSG) and stayed
 * calls, 1.3x the intersection time of a specialised program. Not forced
 * without optimisation (-cl-opt-disable, as tests/oclgrind.sh builds): the
 * forced inliner then emits llvm.experimental.noalias.scope.decl, which
 * Oclgrind cannot run. */
#ifdef __OPTIMIZE__
#define RT_HOT inline __attribute__((always_inline))
#else
#define RT_HOT inline
#endif
/* The rare, large hit tests (cylinder, cone, torus, CSG objects), in the
 * generic program: not inlined. Their setup depends on the ray alone, and
 * inlined into a loop over primitives it is hoisted out of the loop, so
 * every ray of every scene paid for it, with such objects or without (an
 * eighth of the render of a two-object scene). A specialised program holds
 * them only where the scene has them. */
#ifdef RT_GENERIC
#define RT_RARE __attribute__((noinline))
#else
#define RT_RARE
#endif

static RT_INLINE real3 ld3(const __global float *p) { return (real3)(p[0], p[1], p[2]); }

#endif
