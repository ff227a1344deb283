/* Test sink: shows the inputs its last doStep had (data of one instance, see model.h). */
#ifndef SYS_SINK_H
#define SYS_SINK_H
typedef struct { double x, n, b, p, x_seen, n_seen, b_seen, p_seen; } ModelData;
#endif
