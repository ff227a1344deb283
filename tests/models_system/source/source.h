/* Test source: counts its doSteps (data of one instance, see model.h). */
#ifndef SYS_SOURCE_H
#define SYS_SOURCE_H
typedef struct { double value, count, flag; } ModelData;   /* Real s, Integer, Boolean */
#endif
