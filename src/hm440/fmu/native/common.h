/* common.h: what every native source file shares.
 *
 * Floating point: the native models compute what the Python model computes,
 * operation by operation, and the tests compare them to the last digits.
 * That needs IEEE double arithmetic as written: no contraction of a*b+c into
 * a fused multiply-add (clang contracts by default on some targets), no
 * -ffast-math.  Compile with -ffp-contract=off where the pragma below is not
 * honoured (GCC ignores it; its default on x86-64 has no FMA to contract to).
 */
#ifndef HM440_COMMON_H
#define HM440_COMMON_H

/* MinGW-w64: C99's printf family (%zu, %g as everywhere else) */
#if defined(__MINGW32__) && !defined(__USE_MINGW_ANSI_STDIO)
#define __USE_MINGW_ANSI_STDIO 1
#endif
#if defined(__MINGW32__)
#define HM440_PRINTF(a, b) __attribute__((format(gnu_printf, a, b)))
#elif defined(__GNUC__)
#define HM440_PRINTF(a, b) __attribute__((format(printf, a, b)))
#else
#define HM440_PRINTF(a, b)
#endif

#if defined(__clang__)
#pragma clang fp contract(off)
#elif defined(_MSC_VER)
#pragma fp_contract(off)
#endif
#if defined(__FAST_MATH__)
#error "the HM440 models must not be compiled with -ffast-math"
#endif

#include <math.h>

/* Python's max(a, b) and min(a, b) of two floats: the first unless the
 * second is strictly larger (smaller); fmax/fmin may pick either of 0.0 and
 * -0.0 */
static inline double py_max(double a, double b) { return b > a ? b : a; }
static inline double py_min(double a, double b) { return b < a ? b : a; }
/* math.copysign(1.0, x) */
static inline double sign_of(double x) { return copysign(1.0, x); }

#endif
