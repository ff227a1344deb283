/* Test feedthrough of tests/test_ssp_import.py (data of one instance, see model.h). */
#ifndef SSP_FEEDTHROUGH_H
#define SSP_FEEDTHROUGH_H
typedef struct { double u, y, w; } ModelData;
#endif
