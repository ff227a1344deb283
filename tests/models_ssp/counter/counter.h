/* Test counter of tests/test_ssp_import.py (data of one instance, see model.h). */
#ifndef SSP_COUNTER_H
#define SSP_COUNTER_H
typedef struct { double slope, y, n; } ModelData;   /* Real parameter, Real and Integer outputs */
#endif
