/* Portability of the Linux binary across glibc versions.
 *
 * glibc 2.27/2.29 added new symbol versions of exp, log, pow, exp2 and log2; a binary
 * linked on a recent system then refuses to load on an older one ("version GLIBC_2.29
 * not found"). Binding these calls to the original x86-64 versions keeps the FMU
 * loadable on any glibc >= 2.14 (the memcpy baseline) at identical results for finite
 * arguments. `smarobot export` compiles with -DSMAROBOT_PIN_GLIBC (and links libm); a
 * rebuild from sources/ by another tool leaves it off, because a versioned reference
 * needs libm on the link line, which not every build script (e.g. fmpy's CMake) has.
 */
#ifndef SMAROBOT_GLIBC_COMPAT_H
#define SMAROBOT_GLIBC_COMPAT_H
#include <math.h>
#if defined(SMAROBOT_PIN_GLIBC) && defined(__GLIBC__) && defined(__x86_64__)
__asm__(".symver exp,exp@GLIBC_2.2.5");
__asm__(".symver log,log@GLIBC_2.2.5");
__asm__(".symver pow,pow@GLIBC_2.2.5");
__asm__(".symver exp2,exp2@GLIBC_2.2.5");
__asm__(".symver log2,log2@GLIBC_2.2.5");
#endif
#endif
