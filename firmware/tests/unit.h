/* A minimal test runner: CHECK records a failure with file, line and the values, RUN runs one test.
 * The exit status is the number of failed checks, so `make test-*` and QEMU's semihosting exit fail. */
#ifndef RIP_UNIT_H
#define RIP_UNIT_H

#include <math.h>
#include <stdio.h>

extern int unit_failures;
extern int unit_checks;

#define CHECK(condition)                                                          \
    do {                                                                          \
        unit_checks++;                                                            \
        if (!(condition)) {                                                       \
            unit_failures++;                                                      \
            printf("FAIL %s:%d: %s\n", __FILE__, __LINE__, #condition);           \
        }                                                                         \
    } while (0)

#define CHECK_INT(actual, expected)                                                                     \
    do {                                                                                                \
        long long unit_a = (long long)(actual), unit_e = (long long)(expected);                        \
        unit_checks++;                                                                                  \
        if (unit_a != unit_e) {                                                                         \
            unit_failures++;                                                                            \
            printf("FAIL %s:%d: %s = %lld, expected %lld\n", __FILE__, __LINE__, #actual, unit_a, unit_e); \
        }                                                                                               \
    } while (0)

#define CHECK_NEAR(actual, expected, tolerance)                                                       \
    do {                                                                                              \
        double unit_a = (double)(actual), unit_e = (double)(expected);                                \
        unit_checks++;                                                                                \
        if (!(fabs(unit_a - unit_e) <= (tolerance))) {                                                \
            unit_failures++;                                                                          \
            printf("FAIL %s:%d: %s = %.9g, expected %.9g +- %g\n", __FILE__, __LINE__, #actual, unit_a, \
                   unit_e, (double)(tolerance));                                                      \
        }                                                                                             \
    } while (0)

#define RUN(test)                                   \
    do {                                            \
        int unit_before = unit_failures;            \
        test();                                     \
        printf("%s %s\n", unit_failures == unit_before ? "ok  " : "FAIL", #test); \
    } while (0)

#endif
