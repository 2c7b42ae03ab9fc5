/*
 * glibc_compat.h -- bind exp, log and pow to their pre-2.29 glibc symbol versions.
 *
 * glibc 2.29 added new versions of exp, log, pow, exp2 and log2; a library linked against a newer
 * glibc then refuses to load on glibc 2.28 (RHEL 8, Ubuntu 18.04). The old versions are still
 * exported by every newer glibc and compute the same values (they add only the SVID errno
 * handling), so binding them keeps the FMUs loadable on those systems. Include this after
 * <math.h> (which defines __GLIBC__) in every translation unit that calls these functions.
 * Other C libraries and platforms are left alone; define PNEUMO_NO_GLIBC_COMPAT to opt out.
 */
#ifndef PNEUMO_GLIBC_COMPAT_H
#define PNEUMO_GLIBC_COMPAT_H
#if defined(__GLIBC__) && defined(__x86_64__) && defined(__GNUC__) && !defined(PNEUMO_NO_GLIBC_COMPAT)
__asm__(".symver exp,exp@GLIBC_2.2.5");
__asm__(".symver log,log@GLIBC_2.2.5");
__asm__(".symver pow,pow@GLIBC_2.2.5");
__asm__(".symver exp2,exp2@GLIBC_2.2.5");
__asm__(".symver log2,log2@GLIBC_2.2.5");
#endif
#endif
