/* Rows of doubles as CSV text, each value as C's and Python's "%.10g" writes it, byte for byte
 * (cosim/output/results.py: ResultsWriter; tests/test_results_formats.py holds the two equal).
 *
 * A value is rounded to 10 significant digits D * 10^(e-9), 1e9 <= D < 1e10. The fast path
 * scales |x| by one exact power of ten (10^k is exact in binary64 for |k| <= 22), one correctly
 * rounded operation: the scaled m carries a relative error <= 2^-53, so |m - m_exact| < 2e-6
 * for m < 1e10 (two for 22 < k <= 44: < 5e-6). Rounding m to the nearest integer then gives
 * the correctly rounded D unless m is within 1e-5 of a half-integer; those values, and the
 * ones whose k is outside [-22, 44], take snprintf's exact conversion (glibc rounds exactly,
 * half to even, as Python's dtoa does). The text follows C99 7.19.6.1 for %g: fixed notation
 * for -4 <= e < 10, else d.ddde+XX, trailing zeros and a bare point removed. Python writes
 * every NaN as "nan". */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

static const double P10[23] = {1e0,  1e1,  1e2,  1e3,  1e4,  1e5,  1e6,  1e7,  1e8,  1e9,  1e10, 1e11,
                               1e12, 1e13, 1e14, 1e15, 1e16, 1e17, 1e18, 1e19, 1e20, 1e21, 1e22};

/* |x| * 10^k with one rounding, or two for 22 < k <= 44 (values below 1e-13, the rates and
 * flows of a machine at rest: their relative error 2^-52 leaves |m - m_exact| < 5e-6, still
 * inside the tie guard below), or -1 when 10^|k| is not exact */
static double scaled(double a, int k) {
    if (k > 22 && k <= 44) return a * P10[22] * P10[k - 22];
    if (k > 22 || k < -22) return -1.0;
    return k >= 0 ? a * P10[k] : a / P10[-k];
}

static int exact(double x, char *out) { return snprintf(out, 32, "%.10g", x); }

static int format_g10(double x, char *out) {
    if (x != x) return (int)(memcpy(out, "nan", 3), 3);
    if (isinf(x)) return x > 0 ? (int)(memcpy(out, "inf", 3), 3) : (int)(memcpy(out, "-inf", 4), 4);
    if (x == 0.0) return signbit(x) ? (int)(memcpy(out, "-0", 2), 2) : (int)(memcpy(out, "0", 1), 1);
    const double a = fabs(x);
    if (a < 1e-300) return exact(x, out);
    /* a in [2^(b2-1), 2^b2) (a normal number: its biased exponent field less 1022, as frexp
     * gives it); e is floor((b2-1) log10 2) or one more: 78913 / 2^18 is log10 2 to within
     * 2e-7, exact in the floor for |b2| <= 1650 (the integers' rounding, Ryu's table) */
    uint64_t bits;
    memcpy(&bits, &a, sizeof bits);
    const int b2 = (int)((bits >> 52) & 0x7ff) - 1022;
    const int t = (b2 - 1) * 78913;
    int e = t >= 0 ? t >> 18 : -((-t + (1 << 18) - 1) >> 18);
    double m = scaled(a, 9 - e);
    if (m >= 0.0 && m < 1e9) m = scaled(a, 9 - --e);
    else if (m >= 1e10) m = scaled(a, 9 - ++e);
    /* after the adjustment m_exact lies in [1e9, 1e10): a computed m below 1e9 - 0.25 or at
     * 1e10 is a case for the exact conversion (rare: |x| within an ulp of a power of ten) */
    if (m < 1e9 - 0.25 || m >= 1e10) return exact(x, out);
    /* m in [1e9, 1e10): the truncation is the floor, and m + 0.5 is exact away from the ties */
    const long long whole = (long long)m;
    const double frac = m - (double)whole;
    if (fabs(frac - 0.5) < 1e-5) return exact(x, out);
    long long D = frac < 0.5 ? whole : whole + 1;
    if (D >= 10000000000LL) {  /* 9.9999999995… rounds up to the next power of ten */
        D /= 10;
        e++;
    }
    char dig[10];
    unsigned hi = (unsigned)(D / 100000), lo = (unsigned)(D % 100000);
    for (int i = 4; i >= 0; i--) {
        dig[i] = (char)('0' + hi % 10);
        dig[i + 5] = (char)('0' + lo % 10);
        hi /= 10;
        lo /= 10;
    }
    int nd = 10;
    while (nd > 1 && dig[nd - 1] == '0') nd--;
    char *p = out;
    if (x < 0) *p++ = '-';
    if (e >= -4 && e < 10) {
        if (e >= 0) {
            for (int i = 0; i <= e; i++) *p++ = i < nd ? dig[i] : '0';
            if (nd > e + 1) {
                *p++ = '.';
                for (int i = e + 1; i < nd; i++) *p++ = dig[i];
            }
        } else {
            *p++ = '0';
            *p++ = '.';
            for (int i = 0; i < -e - 1; i++) *p++ = '0';
            for (int i = 0; i < nd; i++) *p++ = dig[i];
        }
    } else {
        *p++ = dig[0];
        if (nd > 1) {
            *p++ = '.';
            for (int i = 1; i < nd; i++) *p++ = dig[i];
        }
        *p++ = 'e';
        *p++ = e < 0 ? '-' : '+';
        int ae = e < 0 ? -e : e;
        if (ae >= 100) *p++ = (char)('0' + ae / 100);
        *p++ = (char)('0' + (ae / 10) % 10);
        *p++ = (char)('0' + ae % 10);
    }
    return (int)(p - out);
}

/* n_rows rows of n_cols values (row-major) into out, which holds at least
 * n_rows * (n_cols * HC_CSV_VALUE_MAX + 1) bytes; the number of bytes written */
#define HC_CSV_VALUE_MAX 32
long hc_format_csv(const double *values, long n_rows, long n_cols, char *out) {
    char *p = out;
    for (long r = 0; r < n_rows; r++) {
        const double *row = values + r * n_cols;
        for (long c = 0; c < n_cols; c++) {
            p += format_g10(row[c], p);
            *p++ = c + 1 < n_cols ? ',' : '\n';
        }
    }
    return (long)(p - out);
}
