/* The glibc a native FMU needs on Linux x86-64: 2.17 for every FMU (docs/other-tools.md).
 *
 * glibc 2.29 gave exp, exp2, log, log2 and pow new symbol versions (GLIBC_2.29) when it
 * dropped their SVID error handling; a binary linked against it needs 2.29 for them. The
 * versions of glibc 2.2.5, which every x86-64 glibc keeps, compute the same values (the same
 * code behind a wrapper that sets errno: the sign of the NaN of log of a negative number aside,
 * which no FMU computes). The hidden definitions below bind every call of the FMU to those, so
 * the newest version an FMU needs is clock_gettime's GLIBC_2.17. Compiled elsewhere (another C
 * library, Windows) this file is empty. */
#include <limits.h>  /* __GLIBC__ */

#if defined(__GLIBC__) && defined(__x86_64__)

#define GLIBC_2_2_5(name, parameters, arguments)                                             \
    double glibc_2_2_5_##name parameters;                                                    \
    __asm__(".symver glibc_2_2_5_" #name ", " #name "@GLIBC_2.2.5");                         \
    __attribute__((visibility("hidden"))) double name parameters { return glibc_2_2_5_##name arguments; }

GLIBC_2_2_5(exp, (double x), (x))
GLIBC_2_2_5(exp2, (double x), (x))
GLIBC_2_2_5(log, (double x), (x))
GLIBC_2_2_5(log2, (double x), (x))
GLIBC_2_2_5(pow, (double x, double y), (x, y))

#endif
