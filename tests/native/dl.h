/* The tests' C hosts on POSIX and on Windows (cross-compiled for win64, run under wine):
 * dlopen, dlsym, dlerror, dlclose and a monotonic clock in seconds. */
#ifndef DOBGUARD_TEST_DL_H
#define DOBGUARD_TEST_DL_H

#include <stdio.h>
#include <string.h>

#if defined(__GNUC__) || defined(__clang__)
#define DL_UNUSED __attribute__((unused))
#else
#define DL_UNUSED
#endif

#ifdef _WIN32
#include <windows.h>
#define RTLD_NOW 0
#define RTLD_LOCAL 0
static DL_UNUSED void *dlopen(const char *path, int flags)
{
    (void)flags;
    return (void *)LoadLibraryA(path);
}
static DL_UNUSED void *dlsym(void *lib, const char *name)
{
    /* a function pointer into an object pointer, as POSIX's dlsym hands it */
    FARPROC f = GetProcAddress((HMODULE)lib, name);
    void *p;
    memcpy(&p, &f, sizeof p);
    return p;
}
static DL_UNUSED const char *dlerror(void)
{
    static char text[64];
    snprintf(text, sizeof text, "Windows error %lu", (unsigned long)GetLastError());
    return text;
}
static DL_UNUSED int dlclose(void *lib) { return FreeLibrary((HMODULE)lib) ? 0 : 1; }
static DL_UNUSED double seconds_now(void)
{
    LARGE_INTEGER f, c;
    QueryPerformanceFrequency(&f);
    QueryPerformanceCounter(&c);
    return (double)c.QuadPart / (double)f.QuadPart;
}
#else
#include <dlfcn.h>
#include <time.h>
static DL_UNUSED double seconds_now(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}
#endif

#endif
