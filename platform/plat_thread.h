/* plat_thread — thread scheduling hints for the engine's helper threads.
 *
 * The tile loaders share the cores with the render workers; a frame must
 * never wait for them. plat_thread_background lowers the calling thread to
 * the lowest normal priority (Linux: nice 19 for this thread only), so on a
 * machine with as many busy render threads as cores the loaders take the
 * gaps instead of preempting a frame. Best effort: returns 0 when applied,
 * -1 when the OS refused (the thread keeps running at its old priority). */
#ifndef VF_PLAT_THREAD_H
#define VF_PLAT_THREAD_H

int plat_thread_background(void);

#endif
