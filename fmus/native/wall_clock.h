/* The wall clock of the controllers' diagnostics (compute_time, solve_time): a monotonic
 * clock in seconds, as Python's time.perf_counter (CLOCK_MONOTONIC; on Windows, as there,
 * QueryPerformanceCounter). Header-only: shared by controller.c and tube_mpc.c. */
#ifndef WALL_CLOCK_H
#define WALL_CLOCK_H

#ifdef _WIN32
#ifndef WIN32_LEAN_AND_MEAN
#define WIN32_LEAN_AND_MEAN
#endif
#ifndef NOMINMAX
#define NOMINMAX
#endif
#include <windows.h>

static inline double wall_clock_seconds(void)
{
    LARGE_INTEGER now, frequency;
    QueryPerformanceCounter(&now);
    QueryPerformanceFrequency(&frequency);
    return (double)now.QuadPart / (double)frequency.QuadPart;
}
#else
#include <time.h>

static inline double wall_clock_seconds(void)
{
    struct timespec now;
    clock_gettime(CLOCK_MONOTONIC, &now);
    return (double)now.tv_sec + 1e-9 * (double)now.tv_nsec;
}
#endif

#endif
