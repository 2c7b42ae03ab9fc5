/*
 * glibc_compat.h -- bind exp, log and pow to symbols every glibc since 2.15 exports.
 *
 * glibc 2.29 added new versions of exp, log, pow, exp2 and log2; a library linked against a newer
 * glibc then refuses to load on glibc 2.28 (RHEL 8, Ubuntu 18.04). Include this after <math.h>
 * (which defines __GLIBC__) in every translation unit that calls these functions. Other C
 * libraries and platforms are left alone; define PNEUMO_NO_GLIBC_COMPAT to opt out.
 *
 * exp, log and pow (the ones the plant model calls, 14 exp and 8 log per fine step of paper-fig7)
 * go to __exp_finite, __log_finite and __pow_finite (GLIBC_2.15, still exported by every newer
 * glibc for old binaries): the same implementation the versioned exp@GLIBC_2.2.5 calls (glibc's
 * __ieee754_exp, chosen for the CPU by the same ifunc), without the SVID wrapper around it, which
 * only sets errno and, for a log of a negative number, turns the NaN into a positive one. The
 * values are the same bits otherwise (tests/test_fmu_hygiene.py compares them); errno is read by
 * nothing here (the FMUs are built with -fno-math-errno), and the wrapper cost 17 instructions a
 * call, 5 % of a fine step. exp2 and log2 keep the pre-2.29 versions of the old binding.
 */
#ifndef PNEUMO_GLIBC_COMPAT_H
#define PNEUMO_GLIBC_COMPAT_H
#if defined(__GLIBC__) && defined(__x86_64__) && defined(__GNUC__) && !defined(PNEUMO_NO_GLIBC_COMPAT)
__asm__(".symver exp,__exp_finite@GLIBC_2.15");
__asm__(".symver log,__log_finite@GLIBC_2.15");
__asm__(".symver pow,__pow_finite@GLIBC_2.15");
__asm__(".symver exp2,exp2@GLIBC_2.2.5");
__asm__(".symver log2,log2@GLIBC_2.2.5");
#endif
#endif
