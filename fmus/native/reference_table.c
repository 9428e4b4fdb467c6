/* The Reference's tabulated trajectory (reference_table.h): a mirror of
 * fmus/runtime/reference_table.py, check by check and operation by operation.
 *
 * The Python decodes the file as UTF-8 (invalid bytes replaced) before it parses it; the C
 * parses the bytes: every character the format names is ASCII, and the replacement only
 * shows in the quoted fields of messages, which quote() decodes the same way (a maximal
 * invalid subpart becomes U+FFFD, as CPython's decoder does) so that they count the same
 * characters. Numbers are read by strtod in the C locale (correctly rounded, as float()).
 * It is over 400 lines because it is the whole Python module in C: the parser with every
 * check and message, the file reading, the spline and the segments.
 */
#include "reference_table.h"

#include <errno.h>
#include <locale.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "runtime_data.h"

/* The most and fewest data rows, the most bytes (TABLE_MAX_ROWS, TABLE_MIN_ROWS, TABLE_MAX_BYTES),
 * the columns (TABLE_COLUMN_NAMES_VALUES: the TABLE_REQUIRED_COLUMN_COUNT required ones, then the
 * derivatives), the characters of a field a message quotes (TABLE_SHOWN) and the messages
 * (TABLE_MESSAGE_*) are reference_table.py's, in runtime_data.h: the builder writes it from the
 * Python (fmus/builder/native_data.py). */
#define N_COLUMNS TABLE_COLUMN_COUNT
#define N_REQUIRED TABLE_REQUIRED_COLUMN_COUNT

/* REQUIRED_COLUMNS then DERIVATIVE_COLUMNS: t, x, y, vx, vy, ax, ay (the order the parser's indices take) */
static const char *const COLUMN_NAMES[N_COLUMNS] = TABLE_COLUMN_NAMES_VALUES;
_Static_assert(N_COLUMNS == 7 && N_REQUIRED == 3, "the columns t, x, y, vx, vy, ax, ay");

typedef struct {
    const char *start;
    size_t length;
} Field;

static int fail(char *error, size_t size, const char *name, long line, const char *format, ...)
    __attribute__((format(printf, 5, 6)));

static int fail(char *error, size_t size, const char *name, long line, const char *format, ...)
{
    if (error && size) {
        int used = line > 0 ? snprintf(error, size, TABLE_MESSAGE_ROW, name, line)
                            : snprintf(error, size, TABLE_MESSAGE_TABLE, name);
        if (used >= 0 && (size_t)used < size) {
            va_list args;
            va_start(args, format);
            vsnprintf(error + used, size - (size_t)used, format, args);
            va_end(args);
        }
    }
    return REFERENCE_TABLE_INVALID;
}

static int is_blank(char c) { return c == ' ' || c == '\t' || c == '\r'; }
static int is_digit(char c) { return c >= '0' && c <= '9'; }

/* `field` trimmed of blanks (str.strip(_BLANKS)). */
static Field trimmed(const char *start, size_t length)
{
    while (length && is_blank(*start)) start++, length--;
    while (length && is_blank(start[length - 1])) length--;
    return (Field){start, length};
}

static int equals(Field f, const char *text) { return strlen(text) == f.length && !memcmp(f.start, text, f.length); }

/* The length of the UTF-8 sequence at s[0..n) that CPython's decoder takes as one character, and
 * whether it is valid; an invalid maximal subpart is one replacement character. */
static size_t utf8_unit(const unsigned char *s, size_t n, int *valid)
{
    unsigned char c = s[0];
    size_t need;
    unsigned char low = 0x80, high = 0xBF;
    *valid = 1;
    if (c < 0x80) return 1;
    if (c >= 0xC2 && c <= 0xDF) need = 1;
    else if (c == 0xE0) need = 2, low = 0xA0;
    else if ((c >= 0xE1 && c <= 0xEC) || c == 0xEE || c == 0xEF) need = 2;
    else if (c == 0xED) need = 2, high = 0x9F;
    else if (c == 0xF0) need = 3, low = 0x90;
    else if (c >= 0xF1 && c <= 0xF3) need = 3;
    else if (c == 0xF4) need = 3, high = 0x8F;
    else {
        *valid = 0;
        return 1;
    }
    size_t k = 1;
    for (; k <= need; k++) {
        if (k >= n || s[k] < low || s[k] > high) {
            *valid = 0;
            return k;
        }
        low = 0x80, high = 0xBF;
    }
    return k;
}

/* _shown: the field in quotes, its first TABLE_SHOWN characters and "..." if it has more. */
static const char *quote(Field f, char *out, size_t size)
{
    size_t used = 0, characters = 0, k = 0;
    const unsigned char *s = (const unsigned char *)f.start;
    out[used++] = '"';
    while (k < f.length && characters < TABLE_SHOWN) {
        int valid;
        size_t unit = utf8_unit(s + k, f.length - k, &valid);
        const unsigned char *bytes = valid ? s + k : (const unsigned char *)"\xEF\xBF\xBD";
        size_t count = valid ? unit : 3;
        if (used + count + 5 > size) break;
        memcpy(out + used, bytes, count);
        used += count, k += unit, characters++;
    }
    if (k < f.length) {
        memcpy(out + used, "...", 3);
        used += 3;
    }
    out[used++] = '"';
    out[used] = '\0';
    return out;
}

/* _NUMBER.fullmatch: [+-]?([0-9]+\.?[0-9]*|\.[0-9]+)([eE][+-]?[0-9]+)? */
static int is_number(Field f)
{
    const char *s = f.start;
    size_t n = f.length, i = 0;
    if (i < n && (s[i] == '+' || s[i] == '-')) i++;
    if (i < n && is_digit(s[i])) {
        while (i < n && is_digit(s[i])) i++;
        if (i < n && s[i] == '.') i++;
        while (i < n && is_digit(s[i])) i++;
    } else if (i + 1 < n && s[i] == '.' && is_digit(s[i + 1])) {
        for (i++; i < n && is_digit(s[i]);) i++;
    } else {
        return 0;
    }
    if (i < n && (s[i] == 'e' || s[i] == 'E')) {
        size_t j = i + 1;
        if (j < n && (s[j] == '+' || s[j] == '-')) j++;
        if (!(j < n && is_digit(s[j]))) return 0;
        while (j < n && is_digit(s[j])) j++;
        i = j;
    }
    return i == n;
}

/* float(field) of a field is_number() accepts (or NaN if out of memory). */
static double decimal(Field f)
{
    char local[128], *text = f.length < sizeof local ? local : malloc(f.length + 1);
    if (!text) return NAN;
    memcpy(text, f.start, f.length);
    text[f.length] = '\0';
    double value = strtod(text, NULL);
    if (text != local) free(text);
    return value;
}

/* end_slopes: second-order one-sided differences at both ends. */
static void end_slopes(const double *t, const double *p, int n, double *start, double *end)
{
    double h0 = t[1] - t[0];
    double h1 = t[2] - t[1];
    double d0 = (p[1] - p[0]) / h0;
    double d1 = (p[2] - p[1]) / h1;
    double ha = t[n - 2] - t[n - 3];
    double hb = t[n - 1] - t[n - 2];
    double da = (p[n - 2] - p[n - 3]) / ha;
    double db = (p[n - 1] - p[n - 2]) / hb;
    *start = d0 - h0 * (d1 - d0) / (h0 + h1);
    *end = db + hb * (db - da) / (ha + hb);
}

/* clamped_spline: the knots' velocities into c and accelerations into r. */
static void clamped_spline(const double *t, const double *p, int n, double start, double end, double *c, double *r)
{
    double h = t[1] - t[0];
    double d = (p[1] - p[0]) / h;
    c[0] = h / (2.0 * h);
    r[0] = 6.0 * (d - start) / (2.0 * h);
    for (int i = 1; i < n; i++) {
        double sub = t[i] - t[i - 1];
        double d_before = (p[i] - p[i - 1]) / sub;
        double sup, diag, rhs;
        if (i < n - 1) {
            sup = t[i + 1] - t[i];
            diag = 2.0 * (sub + sup);
            rhs = 6.0 * ((p[i + 1] - p[i]) / sup - d_before);
        } else {
            sup = 0.0;
            diag = 2.0 * sub;
            rhs = 6.0 * (end - d_before);
        }
        double m = diag - sub * c[i - 1];
        c[i] = sup / m;
        r[i] = (rhs - sub * r[i - 1]) / m;
    }
    for (int i = n - 2; i >= 0; i--) r[i] = r[i] - c[i] * r[i + 1];
    c[0] = start;
    for (int i = 1; i < n - 1; i++) {
        h = t[i + 1] - t[i];
        c[i] = (p[i + 1] - p[i]) / h - h * (2.0 * r[i] + r[i + 1]) / 6.0;
    }
    c[n - 1] = end;
}

/* quintic_segment: (p, v, a) at tau on the quintic Hermite segment of duration h. */
static void quintic_segment(double h, double tau, double p0, double v0, double a0, double p1, double v1, double a1,
                            double out[3])
{
    double dp = p1 - p0;
    double hv0 = h * v0;
    double hv1 = h * v1;
    double h2 = h * h;
    double ha0 = h2 * a0;
    double ha1 = h2 * a1;
    double c3 = 10.0 * dp - 6.0 * hv0 - 4.0 * hv1 - 1.5 * ha0 + 0.5 * ha1;
    double c4 = -15.0 * dp + 8.0 * hv0 + 7.0 * hv1 + 1.5 * ha0 - ha1;
    double c5 = 6.0 * dp - 3.0 * hv0 - 3.0 * hv1 - 0.5 * ha0 + 0.5 * ha1;
    double h3 = h2 * h;
    double k3 = c3 / h3;
    double k4 = c4 / (h3 * h);
    double k5 = c5 / (h3 * h2);
    out[0] = p0 + tau * (v0 + tau * (0.5 * a0 + tau * (k3 + tau * (k4 + tau * k5))));
    out[1] = v0 + tau * (a0 + tau * (3.0 * k3 + tau * (4.0 * k4 + tau * (5.0 * k5))));
    out[2] = a0 + tau * (6.0 * k3 + tau * (12.0 * k4 + tau * (20.0 * k5)));
}

void reference_table_free(ReferenceTable *table)
{
    if (!table) return;
    free(table->t);  /* one block holds every column */
    memset(table, 0, sizeof *table);
}

/* _header: the columns' indices in COLUMN_NAMES, checked; their count, or INVALID. */
static int header(const Field *fields, int n, int columns[N_COLUMNS], const char *name, long line, char *error,
                  size_t size)
{
    char shown[4 * TABLE_SHOWN + 8];
    int seen[N_COLUMNS] = {0};
    for (int k = 0; k < n; k++) {
        int column = -1;
        for (int c = 0; c < N_COLUMNS; c++)
            if (equals(fields[k], COLUMN_NAMES[c])) column = c;
        if (column < 0)
            return fail(error, size, name, line, TABLE_MESSAGE_UNKNOWN_COLUMN,
                        quote(fields[k], shown, sizeof shown));
        if (seen[column])
            return fail(error, size, name, line, TABLE_MESSAGE_TWICE, quote(fields[k], shown, sizeof shown));
        seen[column] = 1;
        columns[k] = column;
    }
    char list[64] = "";
    int missing = 0, absent = 0;
    for (int c = 0; c < N_REQUIRED; c++)
        if (!seen[c]) {
            strcat(list, missing++ ? ", " : "");
            strcat(list, COLUMN_NAMES[c]);
        }
    if (missing)
        return fail(error, size, name, line, TABLE_MESSAGE_MISSING, missing > 1 ? "s" : "", list);
    for (int c = N_REQUIRED; c < N_COLUMNS; c++)
        if (!seen[c]) {
            strcat(list, absent++ ? ", " : "");
            strcat(list, COLUMN_NAMES[c]);
        }
    if (absent && absent < N_COLUMNS - N_REQUIRED)
        return fail(error, size, name, line, TABLE_MESSAGE_DERIVATIVES, list);
    return n;
}

/* The fields of a line (split at ','), trimmed; their number (at most `max` are kept). */
static int split(const char *line, size_t length, Field *fields, int max)
{
    int n = 0;
    const char *start = line, *end = line + length;
    for (const char *c = line;; c++) {
        if (c == end || *c == ',') {
            if (n < max) fields[n] = trimmed(start, (size_t)(c - start));
            n++;
            if (c == end) break;
            start = c + 1;
        }
    }
    return n;
}

static int parse(const char *text, size_t length, const char *name, ReferenceTable *table, char *error, size_t size)
{
    char shown[4 * TABLE_SHOWN + 8], before[4 * TABLE_SHOWN + 8];
    if (memchr(text, '\0', length)) return fail(error, size, name, 0, TABLE_MESSAGE_NUL);
    if (length >= 3 && !memcmp(text, "\xEF\xBB\xBF", 3)) text += 3, length -= 3;
    size_t lines = 1;
    for (size_t k = 0; k < length; k++) lines += text[k] == '\n';
    size_t capacity = lines < TABLE_MAX_ROWS ? lines : TABLE_MAX_ROWS;
    double *block = malloc(N_COLUMNS * capacity * sizeof *block);
    if (!block) return fail(error, size, name, 0, "out of memory for %zu rows", capacity);
    double *values[N_COLUMNS];
    for (int c = 0; c < N_COLUMNS; c++) values[c] = block + (size_t)c * capacity;
    int columns[N_COLUMNS], n_columns = -1, rows = 0, status = REFERENCE_TABLE_READ;
    Field fields[N_COLUMNS + 1], previous = {"", 0};
    size_t position = 0;
    int last = 0;
    for (long number = 0; !last && status == REFERENCE_TABLE_READ; number++) {  /* text.split("\n") */
        const char *raw = text + position, *stop = memchr(raw, '\n', length - position);
        if (!stop) stop = text + length, last = 1;
        Field line = trimmed(raw, (size_t)(stop - raw));
        position = (size_t)(stop - text) + !last;
        if (!line.length || line.start[0] == '#') continue;
        int n = split(line.start, line.length, fields, N_COLUMNS + 1);
        if (n_columns < 0) {
            if (n > N_COLUMNS + 1) n = N_COLUMNS + 1;  /* an eighth name is unknown or twice */
            n_columns = header(fields, n, columns, name, number + 1, error, size);
            if (n_columns < 0) status = REFERENCE_TABLE_INVALID;
            continue;
        }
        if (n != n_columns) {
            status = fail(error, size, name, number + 1, TABLE_MESSAGE_FIELDS, n, n_columns);
            break;
        }
        if (rows == TABLE_MAX_ROWS) {
            status = fail(error, size, name, number + 1, TABLE_MESSAGE_TOO_MANY_ROWS, TABLE_MAX_ROWS);
            break;
        }
        int time_field = 0;
        for (int k = 0; k < n_columns && status == REFERENCE_TABLE_READ; k++) {
            double value = is_number(fields[k]) ? decimal(fields[k]) : NAN;
            if (!isfinite(value))
                status = fail(error, size, name, number + 1, TABLE_MESSAGE_NOT_NUMBER,
                              COLUMN_NAMES[columns[k]], quote(fields[k], shown, sizeof shown));
            values[columns[k]][rows] = value;
            if (columns[k] == 0) time_field = k;
        }
        if (status != REFERENCE_TABLE_READ) break;
        rows++;
        if (rows > 1 && !(values[0][rows - 1] > values[0][rows - 2])) {
            status = fail(error, size, name, number + 1, TABLE_MESSAGE_TIME_ORDER,
                          quote(fields[time_field], shown, sizeof shown), quote(previous, before, sizeof before));
            break;
        }
        if (rows > 1 && values[0][rows - 1] - values[0][rows - 2] < TABLE_MIN_SPACING) {
            status = fail(error, size, name, number + 1, TABLE_MESSAGE_TIME_SPACING,
                          quote(fields[time_field], shown, sizeof shown), TABLE_MIN_SPACING,
                          quote(previous, before, sizeof before));
            break;
        }
        previous = fields[time_field];
    }
    if (status == REFERENCE_TABLE_READ && n_columns < 0)
        status = fail(error, size, name, 0, TABLE_MESSAGE_NO_HEADER);
    if (status == REFERENCE_TABLE_READ && rows < TABLE_MIN_ROWS)
        status = fail(error, size, name, 0, TABLE_MESSAGE_TOO_FEW_ROWS, rows, TABLE_MIN_ROWS);
    if (status != REFERENCE_TABLE_READ) {
        free(block);
        return status;
    }
    table->rows = rows;
    table->t = values[0], table->x = values[1], table->y = values[2];
    table->vx = values[3], table->vy = values[4], table->ax = values[5], table->ay = values[6];
    if (n_columns == 3) {  /* TableReference: the clamped spline's knot derivatives */
        double start, stop;
        end_slopes(table->t, table->x, rows, &start, &stop);
        clamped_spline(table->t, table->x, rows, start, stop, table->vx, table->ax);
        end_slopes(table->t, table->y, rows, &start, &stop);
        clamped_spline(table->t, table->y, rows, start, stop, table->vy, table->ay);
    }
    return REFERENCE_TABLE_READ;
}

int reference_table_parse(char *text, size_t length, const char *name, ReferenceTable *table, char *error,
                          size_t size)
{
    memset(table, 0, sizeof *table);
    if (error && size) error[0] = '\0';
#ifdef _WIN32
    return parse(text, length, name, table, error, size);
#else
    /* float() ignores the locale; strtod follows the thread's: read in the C locale */
    locale_t c_numbers = newlocale(LC_NUMERIC_MASK, "C", (locale_t)0);
    locale_t before = c_numbers ? uselocale(c_numbers) : (locale_t)0;
    int status = parse(text, length, name, table, error, size);
    if (c_numbers) {
        uselocale(before);
        freelocale(c_numbers);
    }
    return status;
#endif
}

int reference_table_read(const char *path, ReferenceTable *table, char *error, size_t size)
{
    memset(table, 0, sizeof *table);
    if (error && size) error[0] = '\0';
    FILE *file = fopen(path, "rb");
    if (!file) {
        if (errno == ENOENT || errno == ENOTDIR) return REFERENCE_TABLE_ABSENT;
        return fail(error, size, path, 0, TABLE_MESSAGE_UNREADABLE);
    }
    size_t used = 0, capacity = 0;
    char *data = NULL;
    int unreadable = 0;
    while (used <= (size_t)TABLE_MAX_BYTES) {  /* file.read(MAX_BYTES + 1) */
        if (used == capacity) {
            size_t more = capacity ? 2 * capacity : 65536;
            if (more > (size_t)TABLE_MAX_BYTES + 1) more = (size_t)TABLE_MAX_BYTES + 1;
            char *grown = realloc(data, more);
            if (!grown) {
                unreadable = 1;
                break;
            }
            data = grown, capacity = more;
        }
        size_t got = fread(data + used, 1, capacity - used, file);
        used += got;
        if (got == 0) break;
    }
    unreadable = unreadable || ferror(file);
    fclose(file);
    if (unreadable) {
        free(data);
        return fail(error, size, path, 0, TABLE_MESSAGE_UNREADABLE);
    }
    if (used > (size_t)TABLE_MAX_BYTES) {
        free(data);
        return fail(error, size, path, 0, TABLE_MESSAGE_TOO_LARGE, TABLE_MAX_BYTES);
    }
    int status = reference_table_parse(data ? data : (char *)"", used, path, table, error, size);
    free(data);
    return status;
}

void reference_table_sample(const ReferenceTable *table, double t, double out[6])
{
    const double *times = table->t, *px = table->x, *py = table->y;
    int n = table->rows;
    if (t < times[0]) {
        out[0] = px[0], out[1] = py[0], out[2] = 0.0, out[3] = 0.0, out[4] = 0.0, out[5] = 0.0;
        return;
    }
    if (t > times[n - 1]) {
        out[0] = px[n - 1], out[1] = py[n - 1], out[2] = 0.0, out[3] = 0.0, out[4] = 0.0, out[5] = 0.0;
        return;
    }
    int lo = 0, hi = n - 1;
    while (hi - lo > 1) {
        int mid = (lo + hi) / 2;
        if (t < times[mid]) hi = mid;
        else lo = mid;
    }
    double h = times[hi] - times[lo], tau = t - times[lo];
    double x[3], y[3];
    quintic_segment(h, tau, px[lo], table->vx[lo], table->ax[lo], px[hi], table->vx[hi], table->ax[hi], x);
    quintic_segment(h, tau, py[lo], table->vy[lo], table->ay[lo], py[hi], table->vy[hi], table->ay[hi], y);
    out[0] = x[0], out[1] = y[0], out[2] = x[1], out[3] = y[1], out[4] = x[2], out[5] = y[2];
}
