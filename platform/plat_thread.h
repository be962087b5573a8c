/* plat_thread — thread scheduling hints for the engine's helper threads.
 *
 * plat_thread_background: the tile loaders share the cores with the render
 * workers, and a frame must never wait for them. This puts the calling
 * thread in the lowest class the OS has (Linux: SCHED_IDLE, which the
 * scheduler preempts at once for any normal thread that wakes on its core;
 * where that is refused, nice 19 for this thread only). Returns 0 when
 * applied, -1 when the OS refused both (the thread keeps its priority).
 *
 * plat_thread_pin: binds a thread to one CPU of the process's allowed set
 * (sched_getaffinity order; slot taken modulo the set's size, so slot 0 is
 * the first allowed CPU). Render workers pinned to distinct CPUs cannot be
 * stacked on the caller's CPU by the OS's wake-up placement while a
 * low-priority thread holds the other one: measured on a 2-CPU VM whose
 * kernel sees no shared cache (so it never searches for an idle CPU at
 * wake-up), 80 % of a streamed frame's jobs ran with both render threads on
 * one CPU, at half speed, until the workers were pinned (docs/performance.md).
 * Returns 0 when applied, -1 when the OS refused or has no such call. */
#ifndef VF_PLAT_THREAD_H
#define VF_PLAT_THREAD_H

#include <pthread.h>

int plat_thread_background(void);

int plat_thread_pin(pthread_t th, unsigned slot);

/* The calling thread: plat_thread_pin(pthread_self(), slot). */
int plat_thread_pin_self(unsigned slot);

#endif
