/* A second copy of CasADi's generated functions, compiled for processors with AVX.
 *
 * The generated functions are long straight-line scalar code. Compiled for AVX (VEX encoding, no
 * fused multiply-add) they run a fifth faster and give the same bits, so a model calls the copy
 * when the processor has AVX and the portable functions otherwise (docs/design.md). The
 * copy is `<generated>_avx.c`, which build.py writes beside the generated C: it includes that C
 * with every exported name and internal prefix renamed, under `#pragma GCC target("avx")`.
 *
 * Where there is no copy: other compilers than gcc (the pragma is gcc's), other processors, and
 * Windows, where mingw-w64's gcc does not align the stack for AVX's 32-byte spills.
 */
#ifndef GENERATED_AVX_H
#define GENERATED_AVX_H

#if defined(__GNUC__) && !defined(__clang__) && !defined(__INTEL_COMPILER) && defined(__x86_64__) && \
    !defined(_WIN32)
#define GENERATED_AVX_COPY 1
#define PROCESSOR_HAS_AVX() __builtin_cpu_supports("avx")
#else
#define GENERATED_AVX_COPY 0
#define PROCESSOR_HAS_AVX() 0
#endif

#endif
