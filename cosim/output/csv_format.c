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

/* the bytes a value may take in the output (its text is at most 17, "-1.234567891e-100"; the
 * formatter copies a whole HC_CSV_VALUE_MAX block, the text's tail being scratch) */
#define HC_CSV_VALUE_MAX 32

static const char PAIRS[201] = "00010203040506070809101112131415161718192021222324252627282930313233343536373839"
                               "40414243444546474849505152535455565758596061626364656667686970717273747576777879"
                               "8081828384858687888990919293949596979899";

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
    /* the ten digits of D in pairs; the text is built in buf with fixed-size copies (their
     * bytes past the text are scratch) and leaves as one 32-byte copy (HC_CSV_VALUE_MAX) */
    char dig[32] = {0}, buf[48];
    const uint32_t top = (uint32_t)(D / 100000000), low = (uint32_t)(D - (long long)top * 100000000);
    const uint32_t four = low / 10000, last = low % 10000;
    memcpy(dig, PAIRS + 2 * top, 2);
    memcpy(dig + 2, PAIRS + 2 * (four / 100), 2);
    memcpy(dig + 4, PAIRS + 2 * (four % 100), 2);
    memcpy(dig + 6, PAIRS + 2 * (last / 100), 2);
    memcpy(dig + 8, PAIRS + 2 * (last % 100), 2);
    int nd = 10;
    while (nd > 1 && dig[nd - 1] == '0') nd--;
    char *q = buf;
    if (x < 0) *q++ = '-';
    if (e >= 0 && e < 10) { /* the integer part is e + 1 digits of D (its zeros included) */
        memcpy(q, dig, 16);
        q += e + 1;
        if (nd > e + 1) {
            *q = '.';
            memcpy(q + 1, dig + e + 1, 16);
            q += nd - e;
        }
    } else if (e < 0 && e >= -4) { /* 0.000ddd: -e - 1 zeros after the point */
        memcpy(q, "0.000000", 8);
        q += 1 - e;
        memcpy(q, dig, 16);
        q += nd;
    } else {
        *q = dig[0];
        q[1] = '.';
        memcpy(q + 2, dig + 1, 8);
        q[10] = dig[9];
        q += nd > 1 ? nd + 1 : 1;
        *q++ = 'e';
        *q++ = e < 0 ? '-' : '+';
        const int ae = e < 0 ? -e : e;
        if (ae >= 100) *q++ = (char)('0' + ae / 100);
        memcpy(q, PAIRS + 2 * (ae % 100), 2);
        q += 2;
    }
    memcpy(out, buf, HC_CSV_VALUE_MAX);
    return (int)(q - buf);
}

/* n_rows rows of n_cols values (row-major) into out, which holds at least
 * n_rows * (n_cols * HC_CSV_VALUE_MAX + 1) bytes; the number of bytes written. A value and its
 * separator take at most 18 bytes, so the 32-byte copy of the last value ends inside out. */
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
